//! The swimming validation cases (spec §10, issue 5): `fish_free`, the saithe foil swimming from
//! rest with its surge free, and `fish_tethered`, the same foil held in a uniform stream.
//!
//! Both are measured over whole undulation periods, from the phase the solver integrates: a period
//! is the time between two passes of φ through 2π k.

use crate::math::Real;
use crate::scene::Scene;
use crate::solver::refined::RefinedSolver;
use crate::solver::{Solver, StepError};

use super::solid_cases::Metrics;

/// Samples per undulation period.
const SAMPLES_PER_PERIOD: usize = 40;

/// Per complete period: its mean surge speed (along the heading), mean force along the heading
/// and mean power.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodMean {
    /// ⟨V·e⟩.
    pub speed: Real,
    /// ⟨F·e⟩.
    pub thrust: Real,
    /// ⟨P⟩.
    pub power: Real,
}

/// The sums of the period being sampled, closed into a [`PeriodMean`] when the phase passes 2π k.
#[derive(Debug, Default)]
struct PeriodSums {
    out: Vec<PeriodMean>,
    cycle: Option<Real>,
    sum: PeriodMean,
    n: usize,
}

impl PeriodSums {
    /// Samples solid 0 of `s` (which must undulate).
    fn sample(&mut self, s: &Solver) {
        let (Some(w), Some(b)) = (s.swimming(0), s.boundary()) else {
            return;
        };
        let st = &b.solids[0];
        let k = (w.phase_total / (2.0 * crate::math::PI)).floor();
        match self.cycle {
            Some(c) if k > c => {
                if self.n > 0 {
                    let m = self.n as Real;
                    self.out.push(PeriodMean {
                        speed: self.sum.speed / m,
                        thrust: self.sum.thrust / m,
                        power: self.sum.power / m,
                    });
                }
                self.sum = PeriodMean::default();
                self.n = 0;
                self.cycle = Some(k);
            }
            None => self.cycle = Some(k),
            _ => {}
        }
        self.sum.speed += st.state.vel.dot(&w.heading);
        self.sum.thrust += w.thrust;
        self.sum.power += st.loads.power;
        self.n += 1;
    }

    /// The complete periods; the first began before the first sample, so it is dropped.
    fn finish(mut self) -> Vec<PeriodMean> {
        if !self.out.is_empty() {
            self.out.remove(0);
        }
        self.out
    }
}

/// Samples over the run: [`SAMPLES_PER_PERIOD`] per undulation period of solid 0.
fn sample_count(scene: &Scene) -> usize {
    let frequency = scene
        .body
        .first()
        .and_then(|b| b.undulation.as_ref())
        .map_or(1.0, |u| u.frequency);
    ((scene.time.end * frequency).ceil() as usize).max(1) * SAMPLES_PER_PERIOD
}

/// Runs `solver` to the scene's end and returns the means over each complete period of solid 0
/// (which must undulate).
pub fn period_means(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
) -> Result<Vec<PeriodMean>, StepError> {
    let mut sums = PeriodSums::default();
    super::solid_cases::run_sampled(solver, scene.time.end, sample_count(scene), progress, |s| {
        sums.sample(s)
    })?;
    Ok(sums.finish())
}

/// [`period_means`] of a refined scene: the fish sits in the finest level, so its state and loads
/// are that level's.
pub fn period_means_refined(
    scene: &Scene,
    refined: &mut RefinedSolver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
) -> Result<Vec<PeriodMean>, StepError> {
    let (end, n) = (scene.time.end, sample_count(scene));
    let mut sums = PeriodSums::default();
    for k in 1..=n {
        let t = end * k as Real / n as Real;
        refined.advance_to(t, |r| progress(&r.levels()[0], end))?;
        sums.sample(&refined.levels()[0]);
    }
    Ok(sums.finish())
}

/// A swimming body's length L: a `naca` body's chord (1 for other shapes).
pub fn body_length(body: &crate::scene::BodyDecl) -> Real {
    match &body.shape {
        crate::scene::ShapeDecl::Naca { chord, .. } => *chord,
        _ => 1.0,
    }
}

/// The swimming constants of solid 0: (L, f, λ L, h_max L).
fn kinematics(scene: &Scene) -> (Real, Real, Real, Real) {
    let b = scene.body.first();
    let length = b.map_or(1.0, body_length);
    let u = b.and_then(|b| b.undulation.as_ref());
    let f = u.map_or(1.0, |u| u.frequency);
    let lam = u.map_or(1.0, |u| u.wavelength) * length;
    let amp = u.map_or(0.0, |u| u.amplitude) * length;
    (length, f, lam, amp)
}

/// `fish_free` at one resolution: `cruise_speed` (mean surge speed over the last complete period,
/// m/s) and `cruise_speed_body_lengths` (L/s), `slip_ratio` = U/(λ f), `strouhal` = f A/U with the
/// tail's peak-to-peak excursion A = 2 h_max, `reynolds` = U L/ν, and `period_speed_change`, the
/// relative change of the period mean over the last period (small once the cruise is periodic),
/// and `cruise_speed_last_half`, the mean over the later half of the complete periods.
pub fn fish_free(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<Real, StepError> {
    let periods = period_means(scene, solver, progress)?;
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(cruise_metrics(scene, &periods, metrics))
}

/// [`fish_free`] on a refined scene (the fish's state and loads the finest level's), the density
/// deviation the largest over all levels.
pub fn fish_free_refined(
    scene: &Scene,
    refined: &mut RefinedSolver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<Real, StepError> {
    let periods = period_means_refined(scene, refined, progress)?;
    metrics.insert(
        "max_density_deviation".into(),
        refined.max_density_deviation(),
    );
    Ok(cruise_metrics(scene, &periods, metrics))
}

/// The cruise figures of [`fish_free`] from the period means; returns the cruise speed.
fn cruise_metrics(scene: &Scene, periods: &[PeriodMean], metrics: &mut Metrics) -> Real {
    let (length, f, lam, amp) = kinematics(scene);
    let last = periods.last().copied().unwrap_or_default();
    let prev = periods
        .len()
        .checked_sub(2)
        .and_then(|k| periods.get(k))
        .copied()
        .unwrap_or_default();
    let u = last.speed;
    metrics.insert("cruise_speed".into(), u);
    metrics.insert("cruise_speed_body_lengths".into(), u / length);
    metrics.insert("slip_ratio".into(), u / (lam * f));
    metrics.insert(
        "strouhal".into(),
        if u > 0.0 {
            f * 2.0 * amp / u
        } else {
            Real::NAN
        },
    );
    metrics.insert("reynolds".into(), u * length / scene.fluid.viscosity);
    metrics.insert("period_speed_change".into(), ((u - prev.speed) / u).abs());
    metrics.insert("complete_periods".into(), periods.len() as Real);
    // The mean over the later half of the complete periods: where the period means wander (at
    // 20 per L by ±5 % over tens of periods, docs/swimming.md), a steadier figure than the last one.
    let half = &periods[periods.len() / 2..];
    if !half.is_empty() {
        metrics.insert(
            "cruise_speed_last_half".into(),
            half.iter().map(|p| p.speed).sum::<Real>() / half.len() as Real,
        );
    }
    metrics.insert("mean_power_last_period".into(), last.power);
    for (k, p) in periods.iter().enumerate() {
        metrics.insert(format!("period_{k:02}_speed"), p.speed);
    }
    u
}

/// The slip ratio U/(λ f) of `fish_free` at Re_w = λ f L/ν = 500, at its finest resolution run
/// with the current ghosts (0.176 at 40 per L, 0.173 at 30, still rising by under 2 % a step;
/// docs/swimming.md): the reference of `fish_control`, which swims at the same Re_w.
pub const CONVERGED_SLIP_RATIO: Real = 0.176;

/// `fish_control`: the metrics of [`fish_free`] (cruise over the last complete period, slip ratio,
/// Strouhal number, …) and `slip_ratio_rel_diff`, |U/(λ f) − s|/s against the converged slip ratio
/// s = [`CONVERGED_SLIP_RATIO`] of `fish_free` at the same Re_w.
pub fn fish_control(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    fish_free(scene, solver, progress, metrics)?;
    slip_against_converged(metrics);
    Ok(())
}

/// `slip_ratio_rel_diff` of `fish_control`: |U/(λ f) − s|/s, s = [`CONVERGED_SLIP_RATIO`].
pub fn slip_against_converged(metrics: &mut Metrics) {
    let slip = metrics.get("slip_ratio").copied().unwrap_or(Real::NAN);
    metrics.insert(
        "slip_ratio_rel_diff".into(),
        ((slip - CONVERGED_SLIP_RATIO) / CONVERGED_SLIP_RATIO).abs(),
    );
}

/// `fish_tethered`: the foil held in the stream U∞ of the scene's `[stream]`; over the last
/// complete period, `ct_mean` = ⟨F·e⟩/(½ ρ U∞² L) (net thrust: positive when the foil pulls
/// upstream) and `cp_mean` = ⟨P⟩/(½ ρ U∞³ L).
pub fn fish_tethered(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let periods = period_means(scene, solver, progress)?;
    tethered_metrics(scene, &periods, metrics);
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(())
}

/// [`fish_tethered`] on a refined scene (the foil's loads the finest level's), the density
/// deviation the largest over all levels.
pub fn fish_tethered_refined(
    scene: &Scene,
    refined: &mut RefinedSolver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let periods = period_means_refined(scene, refined, progress)?;
    tethered_metrics(scene, &periods, metrics);
    metrics.insert(
        "max_density_deviation".into(),
        refined.max_density_deviation(),
    );
    Ok(())
}

/// The coefficients of [`fish_tethered`] from the period means.
fn tethered_metrics(scene: &Scene, periods: &[PeriodMean], metrics: &mut Metrics) {
    let (length, _, _, _) = kinematics(scene);
    let u = scene.stream.as_ref().map_or(1.0, |s| {
        (s.velocity[0] * s.velocity[0] + s.velocity[1] * s.velocity[1]).sqrt()
    });
    let q = 0.5 * scene.fluid.density * u * u * length;
    let last = periods.last().copied().unwrap_or_default();
    metrics.insert("ct_mean".into(), last.thrust / q);
    metrics.insert("cp_mean".into(), last.power / (q * u));
    metrics.insert("complete_periods".into(), periods.len() as Real);
    for (k, p) in periods.iter().enumerate() {
        metrics.insert(format!("period_{k:02}_ct"), p.thrust / q);
    }
}
