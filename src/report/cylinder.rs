//! `cylinder_re100`: drag, lift and shedding frequency of a cylinder in a free stream (spec §12),
//! from the force history the solver reports (spec §8).

use super::solid_cases::Metrics;
use crate::body::BodyLoads;
use crate::math::{Real, Vector};
use crate::scene::{Scene, ShapeDecl};
use crate::solver::refined::RefinedSolver;
use crate::solver::{Solver, StepError};

/// Liu, Zheng & Sung 1998 (J. Comput. Phys. 139:35), unbounded cylinder at Re = 100: mean drag,
/// lift amplitude and Strouhal number, the values the case file cites.
pub const LIU_1998: Shedding = Shedding {
    cd_mean: 1.350,
    cl_amplitude: 0.339,
    strouhal: 0.164,
    cd_pressure: Real::NAN,
    cd_viscous: Real::NAN,
    cl_mean: 0.0,
    periods: 0,
};

/// Force coefficients of one step: C = F / (½ ρ U² D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSample {
    /// Time.
    pub t: Real,
    /// Drag coefficient (along the stream).
    pub cd: Real,
    /// Lift coefficient (across it).
    pub cl: Real,
    /// Pressure part of the drag.
    pub cd_pressure: Real,
    /// Viscous part of the drag.
    pub cd_viscous: Real,
}

/// What a lift history says about vortex shedding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shedding {
    /// Mean drag over whole shedding periods.
    pub cd_mean: Real,
    /// Lift amplitude, √2 × the RMS of the smoothed lift about its mean (a sine's amplitude).
    pub cl_amplitude: Real,
    /// f D / U from the upward zero crossings of the lift (0 without two of them).
    pub strouhal: Real,
    /// Mean pressure drag.
    pub cd_pressure: Real,
    /// Mean viscous drag.
    pub cd_viscous: Real,
    /// Mean lift.
    pub cl_mean: Real,
    /// Whole periods the means are taken over (0: the whole record, no shedding found).
    pub periods: usize,
}

/// Centred moving average of `values` over a time window `width` (samples at times `t`).
fn smooth(t: &[Real], values: &[Real], width: Real) -> Vec<Real> {
    let mut prefix = Vec::with_capacity(values.len() + 1);
    prefix.push(0.0);
    for v in values {
        prefix.push(prefix[prefix.len() - 1] + v);
    }
    let (mut lo, mut hi) = (0usize, 0usize);
    t.iter()
        .map(|&ti| {
            while t[lo] < ti - 0.5 * width {
                lo += 1;
            }
            while hi < t.len() && t[hi] <= ti + 0.5 * width {
                hi += 1;
            }
            (prefix[hi] - prefix[lo]) / (hi - lo) as Real
        })
        .collect()
}

/// Shedding measures of a force record: the lift is smoothed over `smoothing` (a time, to remove
/// the acoustic noise of weakly compressible forces), its upward zero crossings about its mean
/// (with a hysteresis of a quarter of its RMS) mark the periods, and the means are taken over the
/// samples between the first and last crossing. `d_over_u` = D/U turns the frequency into St.
pub fn shedding(samples: &[ForceSample], smoothing: Real, d_over_u: Real) -> Shedding {
    let n = samples.len();
    if n == 0 {
        return Shedding {
            cd_mean: 0.0,
            cl_amplitude: 0.0,
            strouhal: 0.0,
            cd_pressure: 0.0,
            cd_viscous: 0.0,
            cl_mean: 0.0,
            periods: 0,
        };
    }
    let t: Vec<Real> = samples.iter().map(|s| s.t).collect();
    let cl: Vec<Real> = samples.iter().map(|s| s.cl).collect();
    let cl_s = smooth(&t, &cl, smoothing);
    let mean_all = cl_s.iter().sum::<Real>() / n as Real;
    let rms_all = (cl_s.iter().map(|c| (c - mean_all).powi(2)).sum::<Real>() / n as Real).sqrt();
    let mut crossings: Vec<(usize, Real)> = Vec::new();
    let mut armed = false;
    for k in 1..n {
        let (a, b) = (cl_s[k - 1] - mean_all, cl_s[k] - mean_all);
        if a < -0.25 * rms_all {
            armed = true;
        }
        if armed && a < 0.0 && b >= 0.0 {
            let tc = t[k - 1] + (t[k] - t[k - 1]) * (-a / (b - a));
            crossings.push((k, tc));
            armed = false;
        }
    }
    let (range, periods, strouhal) = match (crossings.first(), crossings.last()) {
        (Some(&(k0, t0)), Some(&(k1, t1))) if crossings.len() >= 2 && t1 > t0 => {
            let periods = crossings.len() - 1;
            (k0..k1, periods, periods as Real / (t1 - t0) * d_over_u)
        }
        _ => (0..n, 0, 0.0),
    };
    let m = range.len().max(1) as Real;
    let mean =
        |f: &dyn Fn(&ForceSample) -> Real| samples[range.clone()].iter().map(f).sum::<Real>() / m;
    let cl_mean = cl_s[range.clone()].iter().sum::<Real>() / m;
    let cl_rms = (cl_s[range.clone()]
        .iter()
        .map(|c| (c - cl_mean).powi(2))
        .sum::<Real>()
        / m)
        .sqrt();
    Shedding {
        cd_mean: mean(&|s| s.cd),
        cl_amplitude: std::f64::consts::SQRT_2 * cl_rms,
        strouhal,
        cd_pressure: mean(&|s| s.cd_pressure),
        cd_viscous: mean(&|s| s.cd_viscous),
        cl_mean,
        periods,
    }
}

/// What `cylinder_re100` records: the force coefficients of the scene's (first) circular body at
/// every step of the run's second half.
struct ForceRecord {
    body: usize,
    q: Real,
    from: Real,
    d_over_u: Real,
    u: Real,
    d: Real,
    samples: Vec<ForceSample>,
}

impl ForceRecord {
    /// The record of the scene's first circular body, `None` without one; q = ½ρU²D with U the
    /// stream's speed (the reference velocity without a stream).
    fn new(scene: &Scene) -> Option<Self> {
        let (body, radius) = scene
            .body
            .iter()
            .enumerate()
            .find_map(|(k, b)| match b.shape {
                ShapeDecl::Circle { radius } => Some((k, radius)),
                _ => None,
            })?;
        let u = scene
            .stream
            .as_ref()
            .map_or(scene.fluid.reference_velocity, |s| {
                Vector::new(s.velocity[0], s.velocity[1]).norm()
            });
        let d = 2.0 * radius;
        Some(Self {
            body,
            q: 0.5 * scene.fluid.density * u * u * d,
            from: 0.5 * scene.time.end,
            d_over_u: d / u,
            u,
            d,
            samples: Vec::new(),
        })
    }

    /// Records the loads at time t, from the second half of the run on.
    fn sample(&mut self, t: Real, loads: Option<BodyLoads>) {
        if let Some(l) = loads.filter(|_| t >= self.from) {
            let q = self.q;
            self.samples.push(ForceSample {
                t,
                cd: l.force.x / q,
                cl: l.force.y / q,
                cd_pressure: l.pressure_force.x / q,
                cd_viscous: l.viscous_force.x / q,
            });
        }
    }

    /// [`shedding`] of the record, with the relative differences from [`LIU_1998`].
    fn finish(&self, scene: &Scene, metrics: &mut Metrics) {
        let r = shedding(&self.samples, 0.25 * self.d_over_u, self.d_over_u);
        metrics.insert(
            "reynolds_number".into(),
            self.u * self.d / scene.fluid.viscosity,
        );
        metrics.insert("cd_mean".into(), r.cd_mean);
        metrics.insert("cl_amplitude".into(), r.cl_amplitude);
        metrics.insert("strouhal".into(), r.strouhal);
        metrics.insert("cd_pressure".into(), r.cd_pressure);
        metrics.insert("cd_viscous".into(), r.cd_viscous);
        metrics.insert("cl_mean".into(), r.cl_mean);
        metrics.insert("shedding_periods".into(), r.periods as Real);
        let rel = |a: Real, b: Real| (a - b).abs() / b;
        metrics.insert("cd_mean_rel_diff".into(), rel(r.cd_mean, LIU_1998.cd_mean));
        metrics.insert(
            "cl_amplitude_rel_diff".into(),
            rel(r.cl_amplitude, LIU_1998.cl_amplitude),
        );
        metrics.insert(
            "strouhal_rel_diff".into(),
            rel(r.strouhal, LIU_1998.strouhal),
        );
    }
}

/// `cylinder_re100`: runs to the scene's end, records the force coefficients of the (first)
/// circular body at every step of the second half, and reports [`shedding`] with the relative
/// differences from [`LIU_1998`].
pub fn cylinder(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let end = scene.time.end;
    let Some(mut record) = ForceRecord::new(scene) else {
        return Ok(());
    };
    solver.advance_to(end, |s| {
        record.sample(s.time(), s.body_loads(record.body));
        progress(s, end)
    })?;
    record.finish(scene, metrics);
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(())
}

/// `cylinder_re100` on a refined scene: as [`cylinder`], the loads the finest level's (the
/// cylinder sits in it) and the largest density deviation over all levels' owners and
/// companions.
pub fn cylinder_refined(
    scene: &Scene,
    refined: &mut RefinedSolver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let end = scene.time.end;
    let Some(mut record) = ForceRecord::new(scene) else {
        return Ok(());
    };
    refined.advance_to(end, |r| {
        record.sample(r.time(), r.body_loads(record.body));
        progress(&r.levels()[0], end)
    })?;
    record.finish(scene, metrics);
    metrics.insert(
        "max_density_deviation".into(),
        refined.max_density_deviation(),
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::PI;

    /// A synthetic record: lift 0.33 sin(2π f t) with St = 0.165 (D/U = 1), drag 1.35 with a
    /// 2f ripple, both with a deterministic high-frequency "acoustic" noise of 20 % of the lift.
    fn record(periods: Real) -> Vec<ForceSample> {
        let f = 0.165;
        let dt = 0.01;
        let n = (periods / f / dt) as usize;
        (0..n)
            .map(|k| {
                let t = 30.0 + k as Real * dt;
                let noise = 0.066 * (2.0 * PI * 7.3 * t).sin() + 0.03 * (2.0 * PI * 13.1 * t).cos();
                ForceSample {
                    t,
                    cd: 1.35 + 0.02 * (4.0 * PI * f * t).sin() + noise,
                    cl: 0.33 * (2.0 * PI * f * t + 0.4).sin() + noise,
                    cd_pressure: 1.0,
                    cd_viscous: 0.35,
                }
            })
            .collect()
    }

    #[test]
    fn shedding_recovers_frequency_amplitude_and_mean_of_a_noisy_sine() {
        // The record starts just after an upward crossing (phase 5.01 × 2π) and ends at 10.31 × 2π:
        // crossings at 6, 7, 8, 9 and 10 × 2π bound four whole periods.
        let r = shedding(&record(5.3), 0.25, 1.0);
        assert_eq!(r.periods, 4);
        assert!((r.strouhal - 0.165).abs() < 0.002, "{r:?}");
        assert!((r.cl_amplitude - 0.33).abs() < 0.01, "{r:?}");
        assert!((r.cd_mean - 1.35).abs() < 0.005, "{r:?}");
        assert!(r.cl_mean.abs() < 0.01, "{r:?}");
        assert!((r.cd_pressure - 1.0).abs() < 1e-12 && (r.cd_viscous - 0.35).abs() < 1e-12);
    }

    #[test]
    fn a_steady_record_has_no_periods() {
        let rec: Vec<ForceSample> = (0..500)
            .map(|k| ForceSample {
                t: k as Real * 0.01,
                cd: 1.2,
                cl: 0.0,
                cd_pressure: 0.9,
                cd_viscous: 0.3,
            })
            .collect();
        let r = shedding(&rec, 0.25, 1.0);
        assert_eq!((r.periods, r.strouhal), (0, 0.0));
        assert!((r.cd_mean - 1.2).abs() < 1e-12 && r.cl_amplitude < 1e-12);
    }
}
