//! The validation cases of `sph-cosim validate` (spec §12), each compared with its reference.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Serialize;

use super::probes::{ProbeRecorder, ProbeSeries};

use super::{cylinder, fish, school, solid_cases, surface, vortex, wall_pressure};
use crate::math::{Real, Vector, PI};
use crate::scene::{Region, Scene, SceneError};
use crate::solver::{Integrator, Solver, SolverError, StepError};

/// The cases `validate` knows, with the reference each compares against.
pub const CASES: &[(&str, &str)] = &[
    (
        "taylor_green",
        "analytic Taylor-Green decay u ~ U exp(-8 pi^2 nu t / L^2), E/E0 = exp(-16 pi^2 nu t / L^2) (Taylor & Green 1937)",
    ),
    (
        "vortex_advection",
        "Taylor vortex carried by a uniform stream, an exact Navier-Stokes solution: omega_c(t) = omega_c(0) (s0/s)^4, s^2 = s0^2 + 2 nu t, core circulation 2 pi omega_c s^2 / e, centre c0 + U t (Taylor 1918)",
    ),
    (
        "elliptical_drop",
        "incompressible elliptical-drop ODE dA/dt = A^2 (a^4-1)/(a^4+1), da/dt = -a A (Monaghan 1994, J. Comput. Phys. 110:399)",
    ),
    (
        "hydrostatic",
        "hydrostatic bottom pressure rho0 g H and fluid at rest",
    ),
    (
        "dam_break",
        "surge-front position Z(T) of a collapsing column, n^2 = 2 (Martin & Moyce 1952, Phil. Trans. R. Soc. A 244:312)",
    ),
    (
        "dam_break_cl",
        "wall pressure of a dam break, H x 2H column in a 5.366 H tank: impact time, first peak and plateau at sensor P1 (Buchner 2002, PhD thesis TU Delft; geometry of Colagrossi & Landrini 2003, J. Comput. Phys. 191:448)",
    ),
    (
        "cavity",
        "centre-line velocities of the lid-driven cavity (Ghia, Ghia & Shin 1982, J. Comput. Phys. 48:387)",
    ),
    (
        "floating_body",
        "Archimedes: equilibrium draft rho_s/rho_f * height of a floating box",
    ),
    (
        "cylinder_re100",
        "cylinder at Re 100: Cd 1.350, Cl amplitude 0.339, St 0.164 (Liu, Zheng & Sung 1998, J. Comput. Phys. 139:35)",
    ),
    (
        "cylinder_re100_unbounded",
        "cylinder at Re 100 with refinement, blockage D/20: Cd 1.350, Cl amplitude 0.339, St 0.164 (Liu, Zheng & Sung 1998, J. Comput. Phys. 139:35, unbounded)",
    ),
    (
        "fish_free",
        "self-propelled undulating NACA0012 (spec 10, saithe kinematics): periodic cruise, slip ratio and Strouhal number against the published range (docs/swimming.md)",
    ),
    (
        "fish_tethered",
        "undulating NACA0012 held in a uniform stream: mean thrust and power coefficients",
    ),
    (
        "fish_control",
        "the control fish (L = 1, T = 1, Re_w 500): periodic cruise and its slip ratio against fish_free's 0.176 at 40 per L at the same Re_w (docs/swimming.md)",
    ),
    (
        "fish_surface",
        "the control fish at depth d under a free surface (surge free, g = 0.5 L/T^2): its cruise against the deep-water cruise of the same scene, and the surface elevation it raises (docs/swimming.md)",
    ),
    (
        "school_pair",
        "a leader and a follower towed at 0.14 L/T, sway and yaw held, against an isolated fish of the follower's kinematics: the follower saves or pays power by its timing against the oncoming vortices (Maertens, Gao & Triantafyllou 2017, J. Fluid Mech. 813:301; Novati et al. 2017, Bioinspir. Biomim. 12:036001; docs/swimming.md)",
    ),
];

/// Options of one validation run.
#[derive(Debug, Clone, Default)]
pub struct ValidationOptions {
    /// Particles across the case's reference length (the scene's own by default).
    pub resolution: Option<u32>,
    /// Integrator (the scene's own by default).
    pub integrator: Option<Integrator>,
    /// Further `key=value` scene overrides.
    pub overrides: Vec<String>,
}

impl ValidationOptions {
    /// The options as scene overrides (`key=value`), the further overrides last.
    pub fn scene_overrides(&self) -> Vec<String> {
        let mut o = Vec::new();
        if let Some(n) = self.resolution {
            o.push(format!("resolution.particles={n}"));
        }
        if let Some(i) = self.integrator {
            o.push(format!("numerics.integrator=\"{}\"", i.name()));
        }
        o.extend(self.overrides.iter().cloned());
        o
    }
}

/// The result of a validation run (the `--json` contract: `case`, `resolution`, `integrator`,
/// `particles`, `steps`, `wall_seconds`, `passes`, `metrics`, `reference`, and more).
#[derive(Debug, Clone, Serialize)]
pub struct ValidationReport {
    /// Case name.
    pub case: String,
    /// Particles across the reference length.
    pub resolution: u32,
    /// Integrator name.
    pub integrator: String,
    /// Fluid particles.
    pub particles: usize,
    /// Time steps taken.
    pub steps: u64,
    /// Wall-clock seconds of the whole run (set-up included).
    pub wall_seconds: Real,
    /// The pipeline's passes.
    pub passes: Vec<String>,
    /// Named error metrics.
    pub metrics: BTreeMap<String, Real>,
    /// The scene's probes' time series by name (`[[probe]]`; absent without probes).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub probes: BTreeMap<String, ProbeSeries>,
    /// The case's plot as PNG (`dam_break_cl`: its wall pressure against the experiment); written
    /// by `validate --plot FILE`, not part of the JSON.
    #[serde(skip)]
    pub plot: Option<Vec<u8>>,
    /// The reference compared against.
    pub reference: String,
    /// Simulated end time.
    pub end_time: Real,
    /// Rayon threads.
    pub threads: usize,
    /// Pairs within the support per second per thread in the right-hand-side loops.
    pub pair_interactions_per_second_per_core: Real,
    /// Particles × steps per wall second.
    pub particle_steps_per_second: Real,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Shifts clipped by the safeguard, as a fraction of all shifts.
    pub shift_limit_hit_fraction: Real,
    /// Steps the crowded time step shortened (`numerics.crowding_time_step`).
    pub crowded_steps: u64,
    /// Wall seconds per pass group: `neighbour_search`, `equation_of_state`, `solids` (ghost
    /// kinematics and combined arrays, ghost pressure, body forces and dynamics), `renormalisation`,
    /// `free_surface_detection`, `rates` (continuity and momentum), `particle_shifting`, and `rest`
    /// (stage updates, guards, reordering, sampling).
    pub pass_seconds: BTreeMap<String, Real>,
    /// The solid passes' share of the step cost: `solids` over everything but `rest`.
    pub solid_pass_fraction: Real,
    /// Fluid–ghost pairs as a fraction of the fluid loops' pair visits.
    pub ghost_pair_fraction: Real,
    /// What the ghosts cost: the solid passes, `ghost_pair_fraction` of the two fluid pair loops
    /// (renormalisation, rates) and the ghosts' share of the neighbour search by particle count,
    /// over everything but `rest` (an estimate: a ghost visit costs what a fluid one does).
    pub solid_cost_fraction: Real,
}

/// Errors of a validation run.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// No such case.
    #[error("unknown validation case `{0}` (cases: {1})")]
    UnknownCase(String, String),
    /// The scene is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The solver could not be built.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// The run broke a stability guard.
    #[error(transparent)]
    Step(#[from] StepError),
    /// The scene does not fit the case.
    #[error("{0}")]
    Case(String),
}

/// Runs a validation case; `progress` is called after each step with the solver and the end time.
pub fn run_case(
    case: &str,
    options: &ValidationOptions,
    mut progress: impl FnMut(&Solver, Real) + Send,
) -> Result<ValidationReport, ValidationError> {
    let Some(&(name, reference)) = CASES.iter().find(|(n, _)| *n == case) else {
        let names: Vec<&str> = CASES.iter().map(|c| c.0).collect();
        return Err(ValidationError::UnknownCase(
            case.to_string(),
            names.join(", "),
        ));
    };
    let start = Instant::now();
    let overrides = match name {
        // The formation first: the user's overrides may change it.
        "school_pair" => [school::formation(), options.scene_overrides()].concat(),
        _ => options.scene_overrides(),
    };
    let scene = Scene::load(name, &overrides)?;
    if !scene.refinement.is_empty() {
        return refined_case(name, reference, &scene, start, progress);
    }
    let mut solver = Solver::new(scene.solver_config(), scene.particles())?;
    let mut metrics = BTreeMap::new();
    let mut recorder = ProbeRecorder::new(&scene, &solver);
    let mut progress = |s: &Solver, end: Real| {
        recorder.sample(s);
        progress(s, end)
    };
    let mut case_plot = None;
    match name {
        "hydrostatic" => {
            solid_cases::hydrostatic(&scene, &mut solver, &mut progress, &mut metrics)?
        }
        "dam_break" => solid_cases::dam_break(&scene, &mut solver, &mut progress, &mut metrics)?,
        "dam_break_cl" => {
            let end = scene.time.end;
            solver.advance_to(end, |s| progress(s, end))?;
            metrics.insert(
                "max_density_deviation".into(),
                solver.diagnostics().max_density_deviation,
            );
        }
        "cavity" => solid_cases::cavity(&scene, &mut solver, &mut progress, &mut metrics)?,
        "floating_body" => {
            solid_cases::floating_body(&scene, &mut solver, &mut progress, &mut metrics)?
        }
        "cylinder_re100" | "cylinder_re100_unbounded" => {
            cylinder::cylinder(&scene, &mut solver, &mut progress, &mut metrics)?
        }
        "fish_tethered" => fish::fish_tethered(&scene, &mut solver, &mut progress, &mut metrics)?,
        "fish_control" => fish::fish_control(&scene, &mut solver, &mut progress, &mut metrics)?,
        "fish_surface" => {
            fish::fish_free(&scene, &mut solver, &mut progress, &mut metrics)?;
            let profile = surface::elevation(&scene, &solver);
            surface::metrics(&scene, &profile, &mut metrics);
            case_plot = Some(surface::plot(&scene, &solver, &profile));
        }
        "school_pair" => {
            let alone = school::isolated(&Scene::load_source(name, &overrides)?)?;
            school::school_pair(&scene, &mut solver, &alone, &mut progress, &mut metrics)?
        }
        "fish_free" => {
            let u = fish::fish_free(&scene, &mut solver, &mut progress, &mut metrics)?;
            // The same case at 2/3 of the resolution: the change of the cruise speed between the
            // two (`speed_change_per_resolution`).
            let coarse = ((scene.resolution.particles as Real) * 2.0 / 3.0)
                .round()
                .max(8.0) as u32;
            let mut o = options.clone();
            o.resolution = Some(coarse);
            let cs = Scene::load(name, &o.scene_overrides())?;
            let mut csolver = Solver::new(cs.solver_config(), cs.particles())?;
            let mut cm = BTreeMap::new();
            let uc = fish::fish_free(&cs, &mut csolver, &mut progress, &mut cm)?;
            metrics.insert("coarse_resolution".into(), coarse as Real);
            metrics.insert("coarse_cruise_speed".into(), uc);
            metrics.insert("speed_change_per_resolution".into(), ((u - uc) / u).abs());
        }
        _ => {
            // The case files' `time.end` (t = 1 and t = 0.0076); `--set time.end=...` shortens a
            // run (the report's quick plan).
            let end = scene.time.end;
            if name == "elliptical_drop" {
                drop_surface_metrics(&scene, &solver, &mut metrics);
            }
            let taylor = scene.taylor_vortex();
            if name == "vortex_advection" && taylor.is_none() {
                return Err(ValidationError::Case(
                    "vortex_advection needs initial.flow = \"taylor_vortex\"".into(),
                ));
            }
            solver.advance_to(end, |s| progress(s, end))?;
            match (name, taylor) {
                ("taylor_green", _) => taylor_green_metrics(&scene, &solver, &mut metrics),
                ("vortex_advection", Some(v)) => vortex::metrics(&scene, &v, &solver, &mut metrics)
                    .map_err(ValidationError::Case)?,
                _ => drop_metrics(&scene, &solver, &mut metrics),
            }
        }
    }
    let probes = recorder.series();
    let plot = match name {
        "dam_break_cl" => {
            wall_pressure::metrics(&scene, &probes, &mut metrics);
            Some(wall_pressure::plot(&scene, &probes))
        }
        _ => case_plot,
    };
    Ok(report_of(
        name, reference, &scene, &solver, metrics, probes, plot, start,
    ))
}

/// A case on a refined scene (`[[refinement]]`): so far `vortex_advection`, its figures read on
/// the level wanted at the vortex's exact centre at the end (that level's particles, buffer and
/// overlapped ones included); the cylinder cases and `fish_free` / `fish_control`, their bodies'
/// loads and states the finest level's (where the body sits; `fish_free` without its second run
/// at 2/3 of the resolution); with the refinement's counts beside them
/// (`refinement_levels`, `refinement_splits`, `refinement_removals`, `refinement_shepard_fills`,
/// `particles_all_levels`).
fn refined_case(
    name: &str,
    reference: &str,
    scene: &Scene,
    start: Instant,
    mut progress: impl FnMut(&Solver, Real) + Send,
) -> Result<ValidationReport, ValidationError> {
    let mut refined = scene.refined_solver()?;
    let mut metrics = BTreeMap::new();
    let mut plot = None;
    let level = match (name, scene.taylor_vortex()) {
        ("vortex_advection", Some(vortex)) => {
            let end = scene.time.end;
            refined.advance_to(end, |r| progress(&r.levels()[0], end))?;
            let level = refined.map().wanted_level(vortex.center_at(refined.time()));
            vortex::metrics(
                &scene.at_level(level),
                &vortex,
                &refined.levels()[level],
                &mut metrics,
            )
            .map_err(ValidationError::Case)?;
            plot = Some(vortex::interface_pressure(
                scene,
                &vortex,
                &refined,
                &mut metrics,
            ));
            level
        }
        ("cylinder_re100" | "cylinder_re100_unbounded", _) => {
            cylinder::cylinder_refined(scene, &mut refined, &mut progress, &mut metrics)?;
            0
        }
        ("fish_free" | "fish_control", _) => {
            fish::fish_free_refined(scene, &mut refined, &mut progress, &mut metrics)?;
            if name == "fish_control" {
                fish::slip_against_converged(&mut metrics);
            }
            0
        }
        ("fish_tethered", _) => {
            fish::fish_tethered_refined(scene, &mut refined, &mut progress, &mut metrics)?;
            0
        }
        _ => {
            return Err(ValidationError::Case(format!(
                "{name}: [[refinement]] is measured by vortex_advection, the cylinder cases, \
                 fish_free, fish_control and fish_tethered only so far"
            )))
        }
    };
    let solver = refined.levels()[level].clone();
    let r = refined.stats();
    metrics.insert("refinement_levels".into(), refined.levels().len() as Real);
    metrics.insert("measured_level".into(), level as Real);
    metrics.insert("refinement_splits".into(), r.splits as Real);
    metrics.insert("refinement_removals".into(), r.removals as Real);
    metrics.insert("refinement_shepard_fills".into(), r.shepard_fills as Real);
    metrics.insert(
        "particles_all_levels".into(),
        refined
            .levels()
            .iter()
            .map(|s| s.particles().len())
            .sum::<usize>() as Real,
    );
    Ok(report_of(
        name,
        reference,
        scene,
        &solver,
        metrics,
        BTreeMap::new(),
        plot,
        start,
    ))
}

/// The report of a finished run on `solver`.
#[allow(clippy::too_many_arguments)]
fn report_of(
    name: &str,
    reference: &str,
    scene: &Scene,
    solver: &Solver,
    metrics: BTreeMap<String, Real>,
    probes: BTreeMap<String, ProbeSeries>,
    plot: Option<Vec<u8>>,
    start: Instant,
) -> ValidationReport {
    let wall = start.elapsed().as_secs_f64();
    let stats = *solver.stats();
    let threads = rayon::current_num_threads();
    let n = solver.particles().len();
    ValidationReport {
        case: name.to_string(),
        resolution: scene.resolution.particles,
        integrator: scene.numerics.integrator.name().to_string(),
        particles: n,
        steps: solver.steps(),
        wall_seconds: wall,
        passes: solver
            .pipeline()
            .pass_names()
            .into_iter()
            .map(String::from)
            .collect(),
        metrics,
        probes,
        plot,
        reference: reference.to_string(),
        end_time: solver.time(),
        threads,
        pair_interactions_per_second_per_core: stats.rhs_pairs as Real
            / stats.rhs_seconds.max(1e-12)
            / threads as Real,
        particle_steps_per_second: (n as Real * solver.steps() as Real) / wall,
        rhs_evaluations: stats.rhs_evaluations,
        shift_limit_hit_fraction: stats.shift_limit_hits as Real / (stats.shifts.max(1)) as Real,
        crowded_steps: stats.crowded_steps,
        pass_seconds: pass_seconds(&stats, wall),
        solid_pass_fraction: {
            let passes = stats.rhs_seconds + stats.neighbour_seconds + stats.shift_seconds;
            stats.ghost_seconds / passes.max(1e-12)
        },
        ghost_pair_fraction: ghost_pair_fraction(&stats),
        solid_cost_fraction: {
            // The solid passes, the fluid loops' share of ghost neighbours and the ghosts' share
            // of the neighbour search (by particle count): an estimate of what the ghosts add, as
            // a fraction of the pass time.
            let passes = stats.rhs_seconds + stats.neighbour_seconds + stats.shift_seconds;
            let loops = stats.renormalisation_seconds + stats.rates_seconds;
            let ghosts = solver.boundary().map_or(0, |b| b.pos.len()) as Real;
            let search = ghosts / (ghosts + n as Real) * stats.neighbour_seconds;
            (stats.ghost_seconds + ghost_pair_fraction(&stats) * loops + search) / passes.max(1e-12)
        },
    }
}

/// The fraction of the fluid loops' pair visits (renormalisation and rates) that are fluid–ghost
/// pairs.
fn ghost_pair_fraction(s: &crate::solver::SolverStats) -> Real {
    2.0 * s.fluid_ghost_pairs as Real / (s.rhs_pairs.max(1)) as Real
}

/// The split of the run's wall time per pass group (see [`ValidationReport::pass_seconds`]).
fn pass_seconds(s: &crate::solver::SolverStats, wall: Real) -> BTreeMap<String, Real> {
    let groups = s.pass_seconds();
    let measured: Real = groups.iter().map(|(_, v)| v).sum();
    groups
        .into_iter()
        .chain([("rest", (wall - measured).max(0.0))])
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// Taylor–Green at time t: speed, L1 velocity and kinetic-energy errors against the exact decay.
fn taylor_green_metrics(scene: &Scene, solver: &Solver, metrics: &mut BTreeMap<String, Real>) {
    let l = scene.domain.max[0] - scene.domain.min[0];
    let nu = scene.fluid.viscosity;
    let u0 = scene.fluid.reference_velocity;
    let t = solver.time();
    let b = -8.0 * PI * PI * nu / (l * l);
    let decay = (b * t).exp();
    let p = solver.particles();
    let (mut err, mut norm, mut max_speed) = (0.0, 0.0, 0.0f64);
    for (x, u) in p.pos.iter().zip(&p.vel) {
        let (exact, _) = scene.initial_state(*x);
        let exact = exact * decay;
        err += (u - exact).norm();
        norm += exact.norm();
        max_speed = max_speed.max(u.norm());
    }
    let ke0: Real = scene.particles().kinetic_energy();
    let ke_ratio = p.kinetic_energy() / ke0;
    let exact_ratio = decay * decay;
    metrics.insert(
        "max_speed_rel_error".into(),
        (max_speed - u0 * decay).abs() / (u0 * decay),
    );
    metrics.insert("max_speed_sph".into(), max_speed);
    metrics.insert("max_speed_exact".into(), u0 * decay);
    metrics.insert("kinetic_energy_ratio_sph".into(), ke_ratio);
    metrics.insert("kinetic_energy_ratio_exact".into(), exact_ratio);
    metrics.insert("l1_velocity_rel_error".into(), err / norm);
    metrics.insert(
        "kinetic_energy_rel_error".into(),
        (ke_ratio - exact_ratio).abs() / exact_ratio,
    );
    // Decay rate from the energy: E ~ exp(2bt).
    metrics.insert(
        "decay_rate_rel_error".into(),
        (ke_ratio.ln() / (2.0 * t) - b).abs() / b.abs(),
    );
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
}

/// The exact semi-axis along y (1/a) of the incompressible drop at time t, by RK4 on its ODE.
pub fn drop_exact_semi_major(a0: Real, t_end: Real) -> Real {
    let f = |s: [Real; 2]| {
        let (big_a, a) = (s[0], s[1]);
        let a4 = a.powi(4);
        [big_a * big_a * (a4 - 1.0) / (a4 + 1.0), -a * big_a]
    };
    let n = 20_000;
    let dt = t_end / n as Real;
    let mut s = [a0, 1.0];
    let add = |s: [Real; 2], k: [Real; 2], c: Real| [s[0] + c * k[0], s[1] + c * k[1]];
    for _ in 0..n {
        let k1 = f(s);
        let k2 = f(add(s, k1, 0.5 * dt));
        let k3 = f(add(s, k2, 0.5 * dt));
        let k4 = f(add(s, k3, dt));
        for q in 0..2 {
            s[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q]);
        }
    }
    1.0 / s[1]
}

fn drop_geometry(scene: &Scene) -> (Vector, Real, Real) {
    let (c, r) = match scene.region.first() {
        Some(Region::Circle { center, radius }) => (Vector::new(center[0], center[1]), *radius),
        _ => (Vector::zeros(), 1.0),
    };
    let a0 = match scene.initial {
        crate::scene::InitialFlow::EllipticalDrop { strain_rate } => strain_rate,
        _ => 0.0,
    };
    (c, r, a0)
}

/// At t = 0: free-surface flags inside the drop and detection on its boundary ring.
///
/// The boundary ring is read off the lattice: a particle with all 8 lattice neighbours (at Δx and
/// √2 Δx) is inside, and must not be flagged (`surface_flags_inside_t0`, expected 0); a particle missing
/// one of its 4 axis neighbours is exposed, and should be flagged (`surface_ring_detected_fraction_t0`).
fn drop_surface_metrics(scene: &Scene, solver: &Solver, metrics: &mut BTreeMap<String, Real>) {
    let p = solver.particles();
    let flags = solver.surface_flags();
    let dx = scene.dx();
    let (mut inside, mut exposed, mut exposed_flagged, mut flagged) =
        (0usize, 0usize, 0usize, 0usize);
    for (xi, &flag) in p.pos.iter().zip(flags) {
        let (mut axis, mut diagonal) = (0, 0);
        for x in &p.pos {
            let d = (x - xi).norm() / dx;
            if (0.9..1.1).contains(&d) {
                axis += 1;
            } else if (1.3..1.5).contains(&d) {
                diagonal += 1;
            }
        }
        flagged += usize::from(flag);
        if axis == 4 && diagonal == 4 {
            inside += usize::from(flag);
        }
        if axis < 4 {
            exposed += 1;
            exposed_flagged += usize::from(flag);
        }
    }
    metrics.insert("surface_flags_inside_t0".into(), inside as Real);
    metrics.insert("surface_flags_t0".into(), flagged as Real);
    metrics.insert(
        "surface_ring_detected_fraction_t0".into(),
        exposed_flagged as Real / exposed.max(1) as Real,
    );
}

/// At the end time: semi-major axis (along y) against the exact ODE. The SPH semi-axis is measured
/// from the second moment of the particle distribution, b = 2 √⟨(y − y_c)²⟩ (exact for a uniform
/// ellipse), and, as a second figure, from the outermost particle plus Δx/2.
fn drop_metrics(scene: &Scene, solver: &Solver, metrics: &mut BTreeMap<String, Real>) {
    let (c, r, a0) = drop_geometry(scene);
    let exact = r * drop_exact_semi_major(a0, solver.time());
    let p = solver.particles();
    let m_total: Real = p.mass.iter().sum();
    let centre = p
        .pos
        .iter()
        .zip(&p.mass)
        .fold(Vector::zeros(), |a, (x, m)| a + x * *m)
        / m_total;
    let second: Real = p
        .pos
        .iter()
        .zip(&p.mass)
        .map(|(x, m)| m * (x.y - centre.y).powi(2))
        .sum::<Real>()
        / m_total;
    let b_moment = 2.0 * second.sqrt();
    let b_extent = p.pos.iter().map(|x| (x.y - c.y).abs()).fold(0.0, Real::max) + 0.5 * scene.dx();
    metrics.insert("semi_major_exact".into(), exact);
    metrics.insert("semi_major_sph".into(), b_moment);
    metrics.insert(
        "semi_major_rel_error".into(),
        (b_moment - exact).abs() / exact,
    );
    metrics.insert(
        "semi_major_extent_rel_error".into(),
        (b_extent - exact).abs() / exact,
    );
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The drop ODE conserves the area (a · 1/a = 1 by construction) and starts with zero dA/dt; at
    /// small times the semi-axis grows like 1 + A0 t.
    #[test]
    fn drop_ode_early_growth() {
        let t = 1e-5;
        let b = drop_exact_semi_major(100.0, t);
        assert!((b - (100.0 * t).exp()).abs() < 1e-9, "{b}");
        assert!(drop_exact_semi_major(100.0, 0.0076) > 1.5);
    }
}
