//! The solver: owns the particles, the compiled pipeline and every scratch buffer, and advances the
//! fluid with the chosen integrator (spec §11), undoing any step that breaks a stability guard.
//!
//! Data flow of one step (RK4):
//! 1. Δt from the acoustic, viscous and force limits; copy (r, u, ρ, rates) to the start state;
//! 2. four stages, each: neighbour list (rebuilt only when the skin bound fails) → equation of state
//!    and volumes → renormalisation → (first stage: free-surface detection) → continuity + momentum →
//!    stage update;
//! 3. particle shifting at the end positions;
//! 4. stability guards: on failure the start state is restored bit for bit and the error names step,
//!    time, particle and quantity;
//! 5. every `reorder_interval` successful steps, the particles are sorted cell by cell (locality).

pub mod boundary;
pub mod deformation;
pub mod integrator;
pub mod pipeline;
pub mod timestep;

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

pub use boundary::Boundary;
pub use deformation::{DeformationState, Propulsion};
pub use integrator::Integrator;
pub use pipeline::{
    Executor, PassInfo, PassSchedule, Pipeline, RelaxationZone, Schedule, SolidPasses,
};

use crate::body::{BodyLoads, BodyState, SolidSetup, UndulationInput};
use crate::sph::ghosts::{
    ghost_density_extension, ghost_loads, ghost_pressure, GhostInputs, GhostValues,
};
use crate::sph::renormalisation::renormalise_first;
use crate::sph::support_pairs::SupportPairs;

use crate::math::{Real, Vector};
use crate::sph::diagnostics::{self, FluidDiagnostics, GuardLimits, GuardQuantity};
use crate::sph::free_surface::{self, SurfaceClass};
use crate::sph::kernel::WendlandC2;
use crate::sph::neighbors::{
    Metric, NeighbourError, NeighbourList, OpenMetric, PeriodicMetric, SearchBox,
};
use crate::sph::particles::{ParticleSet, PermuteScratch};
use crate::sph::rates::{fluid_rates, RateInputs};
use crate::sph::renormalisation::Renormalisation;
use crate::sph::shifting::{shift_displacements, SurfaceInputs};
use crate::sph::visibility::{stand_in_loads, tag_across_midlines};
use crate::sph::{eos, FluidParams};
use timestep::{stable_time_step, StepLimit};

/// Everything the solver needs besides the particles.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    /// Fluid constants and resolution.
    pub fluid: FluidParams,
    /// The compiled pipeline.
    pub pipeline: Pipeline,
    /// Acoustic CFL number.
    pub cfl: Real,
    /// The domain box (cells cover it; closed axes bound the particles).
    pub domain: SearchBox,
    /// Largest |ρ/ρ0 − 1| before a step is rejected.
    pub max_density_deviation: Real,
    /// Verlet skin as a fraction of the support radius 2h.
    pub skin_fraction: Real,
    /// Steps between cell reorderings of the particle arrays.
    pub reorder_interval: u64,
    /// The solids, with their ghosts at t = 0 (spec §7–9); empty without solids.
    pub solids: Vec<SolidSetup>,
    /// Accelerations below this never count towards the added-mass watch (m/s²).
    pub added_mass_floor: Real,
}

/// Errors of building a solver.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum SolverError {
    /// The neighbour search cannot cover the domain.
    #[error(transparent)]
    Neighbours(#[from] NeighbourError),
    /// No particles.
    #[error("the scene has no fluid particles")]
    NoParticles,
    /// A saved state whose particle arrays have different lengths, or whose solids do not match.
    #[error("the saved state's particle arrays have different lengths, or its solids do not match the scene's")]
    InconsistentState,
}

/// A step that could not be completed; the solver is back at its state before the step.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum StepError {
    /// A stability guard tripped.
    #[error(
        "step {step} at t = {time:.6e}: particle {particle} at ({x:.6e}, {y:.6e}): {quantity} \
         (value {value:.6e}, limit {limit:.6e}); the step was undone and the state is that of t = {time:.6e}",
        quantity = .quantity.name()
    )]
    Unstable {
        /// The step that failed (1-based count of the step being attempted).
        step: u64,
        /// Time at the start of the failed step (the state the solver holds now).
        time: Real,
        /// The particle's stable id.
        particle: u32,
        /// Its position at the start of the step.
        x: Real,
        /// Its position at the start of the step.
        y: Real,
        /// What went out of bounds.
        quantity: GuardQuantity,
        /// The offending value.
        value: Real,
        /// The bound.
        limit: Real,
    },
    /// The requested step size is not usable.
    #[error("time step {dt} is not finite and positive")]
    BadTimeStep {
        /// The rejected step size.
        dt: Real,
    },
    /// A free solid's acceleration alternated in sign and grew step after step: the explicit
    /// fluid–solid coupling is unstable for this light a solid (spec §9), or its state went
    /// non-finite.
    #[error(
        "step {step} at t = {time:.6e}: solid `{body}`: {dof} acceleration {value:.6e} alternated in sign \
         and grew for {flips} steps in a row (added-mass instability: the solid is too light for explicit \
         coupling; raise its density, or lower the step); the step was undone and the state is that of \
         t = {time:.6e}",
        flips = boundary::ADDED_MASS_FLIPS
    )]
    AddedMass {
        /// The step that failed.
        step: u64,
        /// Time at the start of the failed step.
        time: Real,
        /// The solid's name.
        body: String,
        /// `x`, `y` or `angle`.
        dof: &'static str,
        /// The last acceleration.
        value: Real,
    },
}

/// Counters and timers since the solver was built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SolverStats {
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Pairs within the support visited by the right-hand-side neighbour loops.
    pub rhs_pairs: u64,
    /// Wall seconds in right-hand-side evaluations, neighbour-list builds excluded.
    pub rhs_seconds: Real,
    /// Wall seconds building neighbour lists.
    pub neighbour_seconds: Real,
    /// Neighbour-list builds.
    pub neighbour_builds: u64,
    /// Pairs visited by the shifting pass.
    pub shift_pairs: u64,
    /// Particle-shifts clipped by the safeguard |δr̂| ≤ limit·Δx.
    pub shift_limit_hits: u64,
    /// Shifts computed (particles × steps).
    pub shifts: u64,
    /// Free-surface particles at the last detection.
    pub surface_particles: u64,
    /// Wall seconds in the solid passes (ghost kinematics, ghost pressure, body forces and
    /// dynamics), inside `rhs_seconds`.
    pub ghost_seconds: Real,
    /// Wall seconds in the equation of state, inside `rhs_seconds`.
    pub eos_seconds: Real,
    /// Wall seconds in the renormalisation pass, inside `rhs_seconds`.
    pub renormalisation_seconds: Real,
    /// Wall seconds in free-surface detection, inside `rhs_seconds`.
    pub free_surface_seconds: Real,
    /// Wall seconds in the continuity and momentum pass, inside `rhs_seconds`.
    pub rates_seconds: Real,
    /// Pairs within the support visited by the continuity and momentum loop (the main pass).
    pub rates_pairs: u64,
    /// Wall seconds in particle shifting.
    pub shift_seconds: Real,
    /// Fluid–ghost pairs visited by the ghost passes.
    pub ghost_pairs: u64,
    /// Fluid–ghost pairs within the support, summed over right-hand sides (each pair once; the
    /// renormalisation and rates loops each visit it once more from the fluid side).
    pub fluid_ghost_pairs: u64,
    /// Tagged neighbour-list entries across a midline (`sph::visibility`; each pair twice, once per
    /// row, pairs in the skin included), summed over the evaluations.
    pub midline_pairs: u64,
}

/// Everything a run needs to continue exactly from where it was: the particles (their rates
/// included: the force limit and the leapfrog read them), the clock, and the reorder counter.
/// Neighbour lists are not part of it: their canonical order makes results independent of when they
/// are rebuilt.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SolverState {
    /// The particles.
    pub particles: ParticleSet,
    /// Simulated time.
    pub time: Real,
    /// Completed steps.
    pub steps: u64,
    /// Steps since the last cell reordering.
    pub since_reorder: u64,
    /// The solids' states, in scene order.
    pub bodies: Vec<BodyState>,
    /// The loads on the solids at the last evaluation (outputs), in scene order.
    pub loads: Vec<BodyLoads>,
    /// The deforming solids' undulation, recoil angle and period averages, in scene order.
    pub deformations: Vec<DeformationState>,
}

/// What an undulating solid reports besides its pose and loads (spec §10, issue 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Swimming {
    /// The fluid's force along the heading, F·e (N/m): thrust minus drag.
    pub thrust: Real,
    /// The phase φ mod 2π.
    pub phase: Real,
    /// The phase φ itself (it grows by 2π a period).
    pub phase_total: Real,
    /// The heading e (unit, from the tail to the head).
    pub heading: Vector,
    /// The inputs' current (ramped) values: amplitude, frequency, wavelength, bias.
    pub inputs: [Real; 4],
    /// Period averages of the last complete period.
    pub propulsion: Propulsion,
}

/// What one completed step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The step size taken.
    pub dt: Real,
    /// The limit that set the stable step.
    pub limit: StepLimit,
}

#[derive(Debug, Clone, Copy, Default)]
struct StartState {
    pos: Vector,
    vel: Vector,
    rho: Real,
    acc: Vector,
    drho: Real,
}

#[derive(Debug, Clone, Copy, Default)]
struct RkSum {
    pos: Vector,
    vel: Vector,
    rho: Real,
}

/// Scratch buffers, sized once per particle count.
#[derive(Debug, Default, Clone)]
struct Workspace {
    pressure: Vec<Real>,
    volume: Vec<Real>,
    renorm: Renormalisation,
    surface: Vec<bool>,
    class: Vec<SurfaceClass>,
    surface_lambda: Vec<Real>,
    surface_normal: Vec<Vector>,
    shift: Vec<Vector>,
    flags_scratch: Vec<bool>,
    start: Vec<StartState>,
    sum: Vec<RkSum>,
    permute: PermuteScratch,
    /// Fluid then ghosts (only with solids): positions, velocities, densities, masses.
    all_pos: Vec<Vector>,
    all_vel: Vec<Vector>,
    all_rho: Vec<Real>,
    all_mass: Vec<Real>,
    /// Per ghost: ρ^δ_j and ⟨∇ρ⟩^δ_j of the δ-term across solids (with the gradient correction).
    ghost_delta_rho: Vec<Real>,
    ghost_delta_grad: Vec<Vector>,
    /// Fluid particles within reach of a midline (`sph::visibility`).
    near_midline: Vec<u32>,
    /// This stage's pairs within the support, from the renormalisation pass for the main pass.
    support: SupportPairs,
}

impl Workspace {
    /// Sizes the buffers for `n` fluid particles followed by `ghosts` ghosts of mass `ghost_mass`
    /// and density ρ0 (their entries of λ stay 1 and of the surface flags false: ghosts are
    /// neighbours only).
    fn resize(
        &mut self,
        n: usize,
        ghosts: usize,
        free_surface: bool,
        rho0: Real,
        ghost_mass: Real,
    ) {
        let total = n + ghosts;
        self.pressure.resize(total, 0.0);
        self.volume.resize(total, 0.0);
        self.renorm.resize(total, free_surface);
        let fs = if free_surface { total } else { 0 };
        self.surface.resize(fs, false);
        self.class.resize(fs, SurfaceClass::Interior);
        self.surface_lambda.resize(fs, 1.0);
        self.surface_normal.resize(fs, Vector::zeros());
        self.shift.resize(n, Vector::zeros());
        self.start.resize(n, StartState::default());
        self.sum.resize(n, RkSum::default());
        let all = if ghosts > 0 { total } else { 0 };
        self.all_pos.resize(all, Vector::zeros());
        self.all_vel.resize(all, Vector::zeros());
        self.all_rho.resize(all, rho0);
        self.all_mass.resize(all, ghost_mass);
        self.ghost_delta_rho.resize(ghosts, rho0);
        self.ghost_delta_grad.resize(ghosts, Vector::zeros());
    }
}

#[derive(Debug, Clone, Copy)]
enum MetricKind {
    Open(OpenMetric),
    Periodic(PeriodicMetric),
}

/// The δ+-SPH solver of one simulation.
#[derive(Debug, Clone)]
pub struct Solver {
    config: SolverConfig,
    kernel: WendlandC2,
    guards: GuardLimits,
    metric: MetricKind,
    particles: ParticleSet,
    time: Real,
    steps: u64,
    list: NeighbourList,
    work: Workspace,
    stats: SolverStats,
    since_reorder: u64,
    /// A neighbour-list overflow seen during the current step: (index, neighbour count).
    step_overflow: Option<(usize, usize)>,
    /// Size of the last completed step.
    last_dt: Real,
    /// The solids and their ghosts, if any.
    boundary: Option<Boundary>,
    /// Σ m_i/ρ_i of the initial particles: the volume a confined fluid keeps.
    initial_volume: Real,
    /// The executors the pipeline compiles to, in order (`Pipeline::schedule`).
    schedule: Schedule,
}

impl Solver {
    /// A solver for `particles`; evaluates the rates once at t = 0 (for the first time step, the
    /// drift–kick–drift leapfrog start and the initial free-surface detection).
    pub fn new(config: SolverConfig, mut particles: ParticleSet) -> Result<Self, SolverError> {
        if particles.is_empty() {
            return Err(SolverError::NoParticles);
        }
        particles.shrink_to_fit();
        let fluid = config.fluid;
        let kernel = WendlandC2::new(fluid.h);
        let boundary = Boundary::new(&config.solids);
        // On open axes the cells must also cover the ghosts (walls lie outside the fluid's box).
        let mut search = config.domain;
        if let Some(b) = &boundary {
            for g in &b.pos {
                for k in 0..2 {
                    if !search.periodic[k] {
                        search.min[k] = search.min[k].min(g[k] - fluid.dx);
                        search.max[k] = search.max[k].max(g[k] + fluid.dx);
                    }
                }
            }
        }
        let mut list = NeighbourList::new(
            kernel.support(),
            config.skin_fraction * kernel.support(),
            &search,
        )?;
        list.size_for_spacing(fluid.dx);
        let d = config.domain;
        let metric = if d.periodic == [false, false] {
            MetricKind::Open(OpenMetric)
        } else {
            MetricKind::Periodic(PeriodicMetric::new(d.min, d.max, d.periodic))
        };
        let guards = GuardLimits {
            c0: fluid.c0,
            rho0: fluid.rho0,
            max_density_deviation: config.max_density_deviation,
            min: d.min,
            max: d.max,
            closed: [!d.periodic[0], !d.periodic[1]],
        };
        let initial_volume = fluid_volume(&particles);
        let schedule = config.pipeline.schedule();
        let mut s = Self {
            config,
            kernel,
            guards,
            metric,
            particles,
            time: 0.0,
            steps: 0,
            list,
            work: Workspace::default(),
            stats: SolverStats::default(),
            since_reorder: 0,
            step_overflow: None,
            last_dt: 0.0,
            boundary,
            initial_volume,
            schedule,
        };
        s.size_workspace();
        let stand_ins = s
            .config
            .pipeline
            .solids
            .is_some_and(|g| g.midline_stand_ins);
        if let Some(b) = &mut s.boundary {
            b.set_kinematics(0.0);
            if stand_ins {
                b.enable_midline_stand_ins();
            }
        }
        s.reorder();
        s.evaluate_rates();
        Ok(s)
    }

    /// Current time.
    pub fn time(&self) -> Real {
        self.time
    }

    /// Completed steps.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The particles (order may change between steps; `id` is stable).
    pub fn particles(&self) -> &ParticleSet {
        &self.particles
    }

    /// The configuration.
    pub fn config(&self) -> &SolverConfig {
        &self.config
    }

    /// The stability limits, to relax or tighten between steps (a caller that got a
    /// [`StepError::Unstable`] can change them, or the step size, and go on).
    pub fn guard_limits_mut(&mut self) -> &mut GuardLimits {
        &mut self.guards
    }

    /// Sets the kinematic viscosity ν between steps (a tunable scene parameter): the viscous term and
    /// the viscous time-step limit follow it, and the laminar-viscosity pass exists only while ν > 0.
    pub fn set_viscosity(&mut self, nu: Real) {
        self.config.fluid.nu = nu;
        self.config.pipeline.terms.viscosity = nu > 0.0;
    }

    /// Sets the speed of sound c0 between steps (a tunable scene parameter): the equation of state
    /// (spec §2), the acoustic time-step limit and the |u| < c0 guard follow it.
    pub fn set_sound_speed(&mut self, c0: Real) {
        self.config.fluid.c0 = c0;
        self.guards.c0 = c0;
    }

    /// Sets the uniform body force per unit mass (gravity plus declared force inputs) between steps;
    /// the body-force pass exists only while it is non-zero.
    pub fn set_body_force(&mut self, f: Vector) {
        self.config.pipeline.terms.body_force = (f != Vector::zeros()).then_some(f);
    }

    /// Sets the density-deviation guard |ρ/ρ0 − 1| ≤ limit between steps.
    pub fn set_max_density_deviation(&mut self, limit: Real) {
        self.config.max_density_deviation = limit;
        self.guards.max_density_deviation = limit;
    }

    /// The size of the last completed step (0 before the first).
    pub fn last_dt(&self) -> Real {
        self.last_dt
    }

    /// Copies the state into `out`, reusing its buffers (no allocation once `out` has the size).
    pub fn save_into(&self, out: &mut SolverState) {
        out.particles.clone_from(&self.particles);
        out.time = self.time;
        out.steps = self.steps;
        out.since_reorder = self.since_reorder;
        out.bodies.clear();
        out.loads.clear();
        out.deformations.clear();
        if let Some(b) = &self.boundary {
            out.bodies.extend(b.states());
            out.loads.extend(b.solids.iter().map(|s| s.loads));
            out.deformations.extend(b.deformation_states());
        }
    }

    /// A copy of the state, for [`Self::restore`] (in-memory save points, rollbacks, checkpoints).
    pub fn state(&self) -> SolverState {
        let mut out = SolverState::default();
        self.save_into(&mut out);
        out
    }

    /// Sizes the scratch buffers for the particles and ghosts: a ghost's entries start at ρ0 and
    /// m = ρ0 Δx² (the ghost pass overwrites them at every stage).
    fn size_workspace(&mut self) {
        let f = &self.config.fluid;
        let ghosts = self.boundary.as_ref().map_or(0, Boundary::len);
        self.work.resize(
            self.particles.len(),
            ghosts,
            self.config.pipeline.free_surface,
            f.rho0,
            f.rho0 * f.dx * f.dx,
        );
    }

    /// The solids and their ghosts (`None` in a scene without solids).
    pub fn boundary(&self) -> Option<&Boundary> {
        self.boundary.as_ref()
    }

    /// The loads on solid k at the last evaluation (spec §8).
    pub fn body_loads(&self, k: usize) -> Option<BodyLoads> {
        self.boundary
            .as_ref()
            .and_then(|b| b.solids.get(k))
            .map(|s| s.loads)
    }

    /// Sets the rate of an input DOF (x, y or θ: `dof` 0, 1, 2) of solid k, held from the next step on.
    /// Ignored for a DOF that is not an input.
    pub fn set_body_input(&mut self, k: usize, dof: usize, rate: Real) {
        if let Some(s) = self.boundary.as_mut().and_then(|b| b.solids.get_mut(k)) {
            if dof < 3 && matches!(s.body.dofs[dof], crate::body::Dof::Input) {
                s.input_rate[dof] = rate;
                // The rate is the DOF's velocity from now on (the ghosts' u_j at the next stage).
                let (q, _, _) = s.state.dof(dof);
                s.state.set_dof(dof, (q, rate, 0.0));
            }
        }
    }

    /// Sets input `which` of the undulating solid k to `value` from now on (ramped, spec §10).
    /// Ignored for a solid that does not undulate; the same value again changes nothing.
    pub fn set_undulation_input(&mut self, k: usize, which: UndulationInput, value: Real) {
        let t = self.time;
        if let Some(d) = self
            .boundary
            .as_mut()
            .and_then(|b| b.deform.get_mut(k))
            .and_then(Option::as_mut)
        {
            d.set_input(which, value, t);
        }
    }

    /// The swimming outputs of solid k, if it undulates.
    pub fn swimming(&self, k: usize) -> Option<Swimming> {
        let b = self.boundary.as_ref()?;
        let d = b.deform.get(k)?.as_ref()?;
        let s = b.solids.get(k)?;
        let e = d.heading(s.state.angle);
        let t = self.time;
        Some(Swimming {
            thrust: s.loads.force.dot(&e),
            phase: d.phase(t).rem_euclid(2.0 * crate::math::PI),
            phase_total: d.phase(t),
            heading: e,
            inputs: d.undulation.inputs(&d.state.undulation, t),
            propulsion: d.state.propulsion,
        })
    }

    /// Continues from a saved state; the next steps repeat those that followed the save bit for bit.
    /// The state must come from a solver of the same configuration (scene); its particle arrays must
    /// be consistent.
    pub fn restore(&mut self, state: &SolverState) -> Result<(), SolverError> {
        let p = &state.particles;
        let n = p.pos.len();
        if n == 0 {
            return Err(SolverError::NoParticles);
        }
        if [
            p.vel.len(),
            p.rho.len(),
            p.mass.len(),
            p.id.len(),
            p.acc.len(),
            p.drho.len(),
        ]
        .iter()
        .any(|&len| len != n)
        {
            return Err(SolverError::InconsistentState);
        }
        let solids = self.boundary.as_ref().map_or(0, |b| b.solids.len());
        let deforming = self.boundary.as_ref().map_or(0, Boundary::deforming);
        if state.bodies.len() != solids
            || state.loads.len() != solids
            || state.deformations.len() != deforming
        {
            return Err(SolverError::InconsistentState);
        }
        self.particles.clone_from(p);
        self.time = state.time;
        self.steps = state.steps;
        self.since_reorder = state.since_reorder;
        self.size_workspace();
        if let Some(b) = &mut self.boundary {
            b.set_states(&state.bodies, &state.deformations, state.time);
            for (s, l) in b.solids.iter_mut().zip(&state.loads) {
                s.loads = *l;
            }
        }
        self.step_overflow = None;
        self.list.invalidate();
        Ok(())
    }

    /// Forces a neighbour-list rebuild at the next evaluation. Results do not change (the lists are
    /// in canonical order): this is for callers that replace particle data, and for tests of that.
    pub fn invalidate_neighbours(&mut self) {
        self.list.invalidate();
    }

    /// The compiled pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.config.pipeline
    }

    /// The kernel.
    pub fn kernel(&self) -> &WendlandC2 {
        &self.kernel
    }

    /// Counters and timers.
    pub fn stats(&self) -> &SolverStats {
        &self.stats
    }

    /// Free-surface flags of the last detection, index-aligned with [`Self::particles`] (empty in a
    /// scene without a free surface). After a failed step they are those its attempt computed (the
    /// next step recomputes them before use).
    pub fn surface_flags(&self) -> &[bool] {
        &self.work.surface
    }

    /// Max |u|, max density deviation and kinetic energy now.
    pub fn diagnostics(&self) -> FluidDiagnostics {
        let p = &self.particles;
        diagnostics::fluid_diagnostics(self.config.fluid.rho0, &p.vel, &p.rho, &p.mass)
    }

    /// The stable time step now, and the limit that sets it.
    pub fn stable_dt(&self) -> (Real, StepLimit) {
        let f = &self.config.fluid;
        let a_max = crate::math::max_norm(&self.particles.acc);
        stable_time_step(self.config.cfl, f.h, f.c0, f.nu, a_max)
    }

    /// Evaluates the right-hand side at the current state (rates into `particles.acc/drho`).
    /// Returns the pairs visited. Used at start-up and by benchmarks.
    pub fn evaluate_rates(&mut self) -> u64 {
        match self.metric {
            MetricKind::Open(m) => self.rhs(&m, true, true),
            MetricKind::Periodic(m) => self.rhs(&m, true, true),
        }
    }

    /// One step of the stable size.
    pub fn step(&mut self) -> Result<StepInfo, StepError> {
        let (dt, limit) = self.stable_dt();
        self.step_dt(dt).map(|dt| StepInfo { dt, limit })
    }

    /// One step of size `dt` (at most the stable step is the caller's business). On a guard failure
    /// the state before the step is restored.
    pub fn step_dt(&mut self, dt: Real) -> Result<Real, StepError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::BadTimeStep { dt });
        }
        match self.metric {
            MetricKind::Open(m) => self.step_impl(&m, dt),
            MetricKind::Periodic(m) => self.step_impl(&m, dt),
        }
    }

    /// Advances to exactly `t_end` in equal sub-steps no larger than the stable one, calling
    /// `progress` after each step. Stops at the first failed step (state: its start).
    pub fn advance_to(
        &mut self,
        t_end: Real,
        mut progress: impl FnMut(&Solver) + Send,
    ) -> Result<u64, StepError> {
        self.advance_while(t_end, |s| {
            progress(s);
            true
        })
        .map(|(taken, _)| taken)
    }

    /// As [`Self::advance_to`], but `keep_going` is asked after every step and a `false` stops the
    /// advance there (at a completed step). Returns the steps taken and whether `t_end` was reached.
    pub fn advance_while(
        &mut self,
        t_end: Real,
        mut keep_going: impl FnMut(&Solver) -> bool + Send,
    ) -> Result<(u64, bool), StepError> {
        // The whole loop runs on a worker of the rayon pool, so the parallel loops inside are
        // spawned from a worker: called from outside, each would go through the pool's injector
        // queue, which allocates a block every few dozen jobs.
        rayon::scope(|_| {
            let mut taken = 0;
            while self.time < t_end {
                let (stable, _) = self.stable_dt();
                let remaining = t_end - self.time;
                let n = (remaining / stable).ceil().max(1.0);
                let dt = remaining / n;
                self.step_dt(dt)?;
                if n <= 1.0 {
                    self.time = t_end;
                }
                taken += 1;
                if !keep_going(self) && self.time < t_end {
                    return Ok((taken, false));
                }
            }
            Ok((taken, true))
        })
    }

    /// Sorts the particle arrays cell by cell (cache locality of the neighbour loops). Runs between
    /// steps only, so a failed step never changes the particle order. Ghosts keep their order.
    fn reorder(&mut self) {
        let order = self.list.cell_order(&self.particles.pos);
        self.particles.permute(order, &mut self.work.permute);
        if !self.work.surface.is_empty() {
            let w = &mut self.work;
            let n = order.len();
            w.flags_scratch.clear();
            w.flags_scratch
                .extend(order.iter().map(|&k| w.surface[k as usize]));
            w.surface[..n].copy_from_slice(&w.flags_scratch);
        }
        self.list.invalidate();
        self.since_reorder = 0;
    }

    /// With solids: places the ghosts (if any solid moves) and copies the fluid's positions,
    /// velocities, densities and masses in front of the ghosts' in the combined arrays.
    fn sync_combined(&mut self) {
        let Some(b) = &mut self.boundary else {
            return;
        };
        let t = Instant::now();
        if b.moving {
            b.place();
        }
        let p = &self.particles;
        let w = &mut self.work;
        let nf = p.len();
        w.all_pos[..nf].copy_from_slice(&p.pos);
        match (&self.metric, b.moving) {
            // A moving solid may cross a periodic edge: its ghosts take part wrapped into the box.
            (MetricKind::Periodic(m), true) => {
                for (x, g) in w.all_pos[nf..].iter_mut().zip(&b.pos) {
                    *x = m.wrap(*g);
                }
            }
            _ => w.all_pos[nf..].copy_from_slice(&b.pos),
        }
        w.all_vel[..nf].copy_from_slice(&p.vel);
        w.all_vel[nf..].copy_from_slice(&b.vel);
        w.all_rho[..nf].copy_from_slice(&p.rho);
        w.all_mass[..nf].copy_from_slice(&p.mass);
        // Part of the right-hand side's cost, and of the solids' share of it.
        let spent = t.elapsed().as_secs_f64();
        self.stats.ghost_seconds += spent;
        self.stats.rhs_seconds += spent;
    }

    fn ensure_list<M: Metric>(&mut self, metric: &M) {
        let pos = if self.boundary.is_some() {
            &self.work.all_pos
        } else {
            &self.particles.pos
        };
        if !self.list.is_valid_for(pos, metric) {
            let t = Instant::now();
            self.list.build(pos, metric);
            self.stats.neighbour_seconds += t.elapsed().as_secs_f64();
            self.stats.neighbour_builds += 1;
            if self.step_overflow.is_none() {
                self.step_overflow = self.list.overflow();
            }
        }
    }

    /// Tags the fluid pairs across the undulating solids' midlines for this stage, so that they
    /// interact as fluid–ghost pairs (`sph::visibility`; the midlines moved with the ghosts in
    /// [`Self::sync_combined`]).
    fn tag_midlines<M: Metric>(&mut self, metric: &M) {
        let Some(b) = &mut self.boundary else {
            return;
        };
        if b.midlines.is_empty() {
            return;
        }
        let t = Instant::now();
        b.midlines.wrap_into(metric);
        let reach = self.list.cutoff() + 2.0 * self.list.skin();
        let tagged = tag_across_midlines(
            &mut self.list,
            self.particles.len(),
            &self.work.all_pos,
            metric,
            &b.midlines,
            reach,
            &mut self.work.near_midline,
        );
        self.stats.midline_pairs += tagged as u64;
        let spent = t.elapsed().as_secs_f64();
        self.stats.ghost_seconds += spent;
        self.stats.rhs_seconds += spent;
    }

    /// One right-hand-side evaluation at the current (stage) state: the executors of the
    /// pipeline's schedule in order (`Pipeline::schedule`, the list `--explain` prints).
    /// `last_of_step` asks for the solids' loads even where no free DOF needs them (outputs).
    fn rhs<M: Metric>(&mut self, metric: &M, first_of_step: bool, last_of_step: bool) -> u64 {
        let mut pairs = 0;
        let mut renormalised = false;
        for k in 0..self.schedule.stage.len() {
            match self.schedule.stage[k] {
                Executor::SolidPlacement => self.sync_combined(),
                Executor::NeighbourSearch => self.ensure_list(metric),
                Executor::MidlineTags => self.tag_midlines(metric),
                Executor::EquationOfState => self.equation_of_state(),
                Executor::GhostPressure => self.ghost_pressure(metric),
                Executor::Renormalisation => {
                    pairs += self.renormalisation(metric);
                    renormalised = true;
                }
                Executor::GhostDensityExtension => self.ghost_density_extension(metric),
                Executor::FreeSurfaceDetection if first_of_step => self.free_surface(metric),
                Executor::Rates => pairs += self.rates(metric, renormalised),
                Executor::BodyLoads => self.solid_loads(metric, last_of_step),
                _ => {}
            }
        }
        self.stats.rhs_evaluations += 1;
        self.stats.rhs_pairs += pairs;
        pairs
    }

    /// The `equation_of_state` pass (spec §2): p_i and V_i of the fluid.
    fn equation_of_state(&mut self) {
        let t = Instant::now();
        let p = &self.particles;
        let nf = p.len();
        eos::pressures_and_volumes(
            &self.config.fluid,
            &p.rho,
            &p.mass,
            &mut self.work.pressure[..nf],
            &mut self.work.volume[..nf],
        );
        let spent = t.elapsed().as_secs_f64();
        self.stats.eos_seconds += spent;
        self.stats.rhs_seconds += spent;
    }

    /// The ghost pressure at the fluid's body-force floor (2 p_b with a free surface).
    fn ghost_floor(&self) -> Real {
        if self.config.pipeline.free_surface {
            2.0 * self.config.fluid.background_pressure
        } else {
            Real::NEG_INFINITY
        }
    }

    /// The `ghost_pressure` pass (spec §7): p_j, ρ_j, V_j, m_j and u_j^visc of every ghost.
    fn ghost_pressure<M: Metric>(&mut self, metric: &M) {
        let t = Instant::now();
        let Self {
            config,
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let Some(b) = boundary.as_mut() else {
            return;
        };
        let fluid = &config.fluid;
        let nf = p.len();
        let body_force = config
            .pipeline
            .terms
            .body_force
            .unwrap_or_else(Vector::zeros);
        let (pf, pg) = work.pressure.split_at_mut(nf);
        let (_, vg) = work.volume.split_at_mut(nf);
        let (_, mg) = work.all_mass.split_at_mut(nf);
        let (_, rg) = work.all_rho.split_at_mut(nf);
        let (_, ghost_pairs) = ghost_pressure(
            fluid,
            kernel,
            metric,
            list,
            body_force,
            if config.pipeline.free_surface {
                fluid.background_pressure
            } else {
                Real::NEG_INFINITY
            },
            GhostInputs {
                pos: &work.all_pos,
                vel: &work.all_vel,
                rho: &p.rho,
                pressure: pf,
                acc: &b.acc,
                ghost_volume: &b.volume,
                no_slip: &b.no_slip,
                mirror: &b.mirror,
                body_force,
                n_fluid: nf,
            },
            GhostValues {
                pressure: pg,
                rho: rg,
                volume: vg,
                mass: mg,
                visc_vel: &mut b.visc_vel,
                active: &mut b.active,
            },
        );
        stats.ghost_pairs += ghost_pairs;
        stats.fluid_ghost_pairs += ghost_pairs;
        let spent = t.elapsed().as_secs_f64();
        stats.ghost_seconds += spent;
        stats.rhs_seconds += spent;
    }

    /// The `renormalisation` pass (spec §3, §6): L_i, ⟨∇ρ⟩ᴸ_i, λ_i, ν_i, and this stage's pairs
    /// within the support for the rates loop. Returns the pairs visited.
    fn renormalisation<M: Metric>(&mut self, metric: &M) -> u64 {
        let t = Instant::now();
        let nf = self.particles.len();
        let Self {
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let (pos, rho): (&[Vector], &[Real]) = if boundary.is_some() {
            (&work.all_pos, &work.all_rho)
        } else {
            (&p.pos, &p.rho)
        };
        let pairs = renormalise_first(
            nf,
            kernel,
            metric,
            list,
            pos,
            rho,
            &work.volume,
            &mut work.renorm,
            Some(&mut work.support),
        );
        let spent = t.elapsed().as_secs_f64();
        stats.renormalisation_seconds += spent;
        stats.rhs_seconds += spent;
        pairs
    }

    /// The `ghost_density_extension` pass: ρ^δ_j and ⟨∇ρ⟩^δ_j of every ghost for the δ-term.
    fn ghost_density_extension<M: Metric>(&mut self, metric: &M) {
        let t = Instant::now();
        let nf = self.particles.len();
        let Self {
            config,
            kernel,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        if boundary.is_none() {
            return;
        }
        stats.ghost_pairs += ghost_density_extension(
            &config.fluid,
            kernel,
            metric,
            list,
            &work.all_pos,
            &work.all_rho,
            &work.renorm.grad_rho,
            nf,
            &mut work.ghost_delta_rho,
            &mut work.ghost_delta_grad,
        );
        let spent = t.elapsed().as_secs_f64();
        stats.ghost_seconds += spent;
        stats.rhs_seconds += spent;
    }

    /// The `free_surface_detection` pass (spec §6), at the first right-hand side of a step; λ and
    /// ν are kept for the end-of-step shifting.
    fn free_surface<M: Metric>(&mut self, metric: &M) {
        let t = Instant::now();
        let nf = self.particles.len();
        let Self {
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let pos: &[Vector] = if boundary.is_some() {
            &work.all_pos
        } else {
            &p.pos
        };
        let n = free_surface::detect(
            kernel,
            metric,
            list,
            free_surface::SurfaceInputs {
                pos,
                volume: &work.volume,
                lambda: &work.renorm.lambda,
                nu: &work.renorm.normal,
                l: &work.renorm.l,
            },
            free_surface::SurfaceOutputs {
                surface: &mut work.surface,
                class: &mut work.class,
                normal: &mut work.surface_normal,
                n_fluid: nf,
            },
        );
        stats.surface_particles = n as u64;
        work.surface_lambda.copy_from_slice(&work.renorm.lambda);
        let spent = t.elapsed().as_secs_f64();
        stats.free_surface_seconds += spent;
        stats.rhs_seconds += spent;
    }

    /// The fused `continuity` … `body_force` loop (spec §3–4): Du_i/Dt and Dρ_i/Dt. With
    /// `renormalised`, it reads this stage's pairs within the support from that pass. Returns the
    /// pairs visited.
    fn rates<M: Metric>(&mut self, metric: &M, renormalised: bool) -> u64 {
        let t = Instant::now();
        let ghost_floor = self.ghost_floor();
        let Self {
            config,
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let pipe = &config.pipeline;
        let (pos, vel, rho): (&[Vector], &[Vector], &[Real]) = if boundary.is_some() {
            (&work.all_pos, &work.all_vel, &work.all_rho)
        } else {
            (&p.pos, &p.vel, &p.rho)
        };
        let (ghost_visc_vel, ghost_no_slip, ghost_acc, ghost_mirror): (
            &[Vector],
            &[bool],
            &[Vector],
            &[bool],
        ) = match boundary.as_ref() {
            Some(b) => (&b.visc_vel, &b.no_slip, &b.acc, &b.mirror),
            None => (&[], &[], &[], &[]),
        };
        let input = RateInputs {
            pos,
            vel,
            rho,
            volume: &work.volume,
            pressure: &work.pressure,
            grad_rho: &work.renorm.grad_rho,
            surface_class: &work.class,
            ghost_visc_vel,
            ghost_no_slip,
            ghost_acc,
            ghost_mirror,
            ghost_delta_rho: &work.ghost_delta_rho,
            ghost_delta_grad: &work.ghost_delta_grad,
            ghost_pair_floor: ghost_floor,
            support: renormalised.then_some(&work.support),
        };
        let rate_pairs = fluid_rates(
            &config.fluid,
            kernel,
            &pipe.terms,
            metric,
            list,
            input,
            &mut p.acc,
            &mut p.drho,
        );
        stats.rates_pairs += rate_pairs;
        let spent = t.elapsed().as_secs_f64();
        stats.rates_seconds += spent;
        stats.rhs_seconds += spent;
        rate_pairs
    }

    /// The `body_forces` and `rigid_body_dynamics` passes (spec §8–9): every stage with a free
    /// DOF, else at the step's last stage (outputs).
    fn solid_loads<M: Metric>(&mut self, metric: &M, last_of_step: bool) {
        let t = Instant::now();
        let ghost_floor = self.ghost_floor();
        let Self {
            config,
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let Some(b) = boundary.as_mut() else {
            return;
        };
        if b.free || last_of_step {
            let nf = p.len();
            let body_force = config
                .pipeline
                .terms
                .body_force
                .unwrap_or_else(Vector::zeros);
            let inputs = GhostInputs {
                pos: &work.all_pos,
                vel: &work.all_vel,
                rho: &p.rho,
                pressure: &work.pressure,
                acc: &b.acc,
                ghost_volume: &b.volume,
                no_slip: &b.no_slip,
                mirror: &b.mirror,
                body_force,
                n_fluid: nf,
            };
            let visc = config.pipeline.terms.viscosity;
            let ghost_pairs = ghost_loads(
                &config.fluid,
                kernel,
                metric,
                list,
                visc,
                ghost_floor,
                inputs,
                &work.volume,
                &b.visc_vel,
                &mut b.loads,
            );
            // The stand-ins' share (sph::visibility), into the same loads.
            let stand_in_pairs = if b.midlines.is_empty() {
                0
            } else {
                stand_in_loads(
                    &config.fluid,
                    kernel,
                    metric,
                    list,
                    visc,
                    ghost_floor,
                    inputs,
                    &work.volume,
                    &b.visc_vel,
                    &mut b.loads,
                )
            };
            b.sum_loads();
            b.accelerate(body_force);
            stats.ghost_pairs += ghost_pairs + stand_in_pairs;
        }
        let spent = t.elapsed().as_secs_f64();
        stats.ghost_seconds += spent;
        stats.rhs_seconds += spent;
    }

    fn save_start(&mut self) {
        let p = &self.particles;
        self.work
            .start
            .par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .for_each(|(i, s)| {
                *s = StartState {
                    pos: p.pos[i],
                    vel: p.vel[i],
                    rho: p.rho[i],
                    acc: p.acc[i],
                    drho: p.drho[i],
                }
            });
        if let Some(b) = &mut self.boundary {
            b.save_start();
        }
    }

    fn restore_start(&mut self) {
        let start = &self.work.start;
        let p = &mut self.particles;
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.rho.par_iter_mut())
            .zip(p.acc.par_iter_mut())
            .zip(p.drho.par_iter_mut())
            .zip(start.par_iter())
            .with_min_len(4096)
            .for_each(|(((((x, u), r), a), d), s)| {
                *x = s.pos;
                *u = s.vel;
                *r = s.rho;
                *a = s.acc;
                *d = s.drho;
            });
        if let Some(b) = &mut self.boundary {
            b.restore_start(self.time);
        }
        self.list.invalidate();
    }

    fn step_impl<M: Metric>(&mut self, metric: &M, dt: Real) -> Result<Real, StepError> {
        self.save_start();
        self.step_overflow = None;
        match self.config.pipeline.integrator {
            Integrator::Rk4 => self.rk4(metric, dt),
            Integrator::Leapfrog => self.leapfrog(metric, dt),
        }
        for k in 0..self.schedule.end_of_step.len() {
            match self.schedule.end_of_step[k] {
                Executor::ParticleShifting => self.shift(metric, dt),
                Executor::RelaxationZone => {
                    if let Some(z) = self.config.pipeline.relaxation {
                        relax(&mut self.particles, &z, dt, self.time + dt);
                    }
                }
                Executor::VolumeConstraint => {
                    volume_constraint(&mut self.particles, self.initial_volume)
                }
                // The guards close the list: they decide below whether the step stands.
                _ => {}
            }
        }
        let p = &self.particles;
        let overflow =
            self.step_overflow
                .take()
                .map(|(index, count)| diagnostics::GuardViolation {
                    index,
                    quantity: GuardQuantity::NeighbourCount,
                    value: count as Real,
                    limit: crate::sph::neighbors::MAX_NEIGHBOURS as Real,
                });
        if let Some(v) = diagnostics::check(&self.guards, &p.pos, &p.vel, &p.rho).or(overflow) {
            let start = self.work.start[v.index];
            let particle = p.id[v.index];
            self.restore_start();
            return Err(StepError::Unstable {
                step: self.steps + 1,
                time: self.time,
                particle,
                x: start.pos.x,
                y: start.pos.y,
                quantity: v.quantity,
                value: v.value,
                limit: v.limit,
            });
        }
        let floor = self.config.added_mass_floor;
        if let Some((k, dof, value)) = self
            .boundary
            .as_mut()
            .and_then(|b| b.added_mass_check(floor))
        {
            let body = self
                .boundary
                .as_ref()
                .map(|b| b.solids[k].body.name.clone())
                .unwrap_or_default();
            self.restore_start();
            return Err(StepError::AddedMass {
                step: self.steps + 1,
                time: self.time,
                body,
                dof: ["x", "y", "angle"][dof.min(2)],
                value,
            });
        }
        self.time += dt;
        self.last_dt = dt;
        self.steps += 1;
        if let Some(b) = &mut self.boundary {
            let stream = self
                .config
                .pipeline
                .relaxation
                .map_or(Vector::zeros(), |z| z.target(self.time));
            b.after_step(self.time, dt, stream);
        }
        self.since_reorder += 1;
        if self.since_reorder >= self.config.reorder_interval {
            self.reorder();
        }
        Ok(dt)
    }

    fn rk4<M: Metric>(&mut self, metric: &M, dt: Real) {
        use integrator::{RK4_NODES, RK4_WEIGHTS};
        let t0 = self.time;
        for stage in 0..4 {
            self.rhs(metric, stage == 0, stage == 3);
            let w = RK4_WEIGHTS[stage];
            let Self {
                particles: p, work, ..
            } = self;
            let start = &work.start;
            let acc = &p.acc;
            let drho = &p.drho;
            let m = *metric;
            p.pos
                .par_iter_mut()
                .zip(p.vel.par_iter_mut())
                .zip(p.rho.par_iter_mut())
                .zip(work.sum.par_iter_mut())
                .enumerate()
                .with_min_len(2048)
                .for_each(|(i, (((x, u), r), s))| {
                    let k = RkSum {
                        pos: *u,
                        vel: acc[i],
                        rho: drho[i],
                    };
                    if stage == 0 {
                        *s = RkSum {
                            pos: k.pos * w,
                            vel: k.vel * w,
                            rho: k.rho * w,
                        };
                    } else {
                        s.pos += k.pos * w;
                        s.vel += k.vel * w;
                        s.rho += k.rho * w;
                    }
                    let s0 = start[i];
                    if stage < 3 {
                        let c = RK4_NODES[stage] * dt;
                        *x = m.wrap(s0.pos + k.pos * c);
                        *u = s0.vel + k.vel * c;
                        *r = s0.rho + k.rho * c;
                    } else {
                        *x = m.wrap(s0.pos + s.pos * dt);
                        *u = s0.vel + s.vel * dt;
                        *r = s0.rho + s.rho * dt;
                    }
                });
            if let Some(b) = &mut self.boundary {
                let c = if stage < 3 { RK4_NODES[stage] } else { 1.0 };
                b.rk_stage(stage == 0, stage == 3, w, c, dt, t0, t0 + c * dt);
            }
        }
    }

    fn leapfrog<M: Metric>(&mut self, metric: &M, dt: Real) {
        let half = 0.5 * dt;
        let m = *metric;
        let t0 = self.time;
        {
            let Self {
                particles: p, work, ..
            } = self;
            let start = &work.start;
            p.pos
                .par_iter_mut()
                .zip(p.vel.par_iter_mut())
                .zip(p.rho.par_iter_mut())
                .zip(start.par_iter())
                .with_min_len(2048)
                .for_each(|(((x, u), r), s)| {
                    *x = m.wrap(s.pos + s.vel * half);
                    *u = s.vel + s.acc * half;
                    *r = s.rho + s.drho * half;
                });
        }
        if let Some(b) = &mut self.boundary {
            b.leapfrog(false, dt, t0, t0 + half);
        }
        self.rhs(metric, true, true);
        if let Some(b) = &mut self.boundary {
            b.leapfrog(true, dt, t0, t0 + dt);
        }
        let Self {
            particles: p, work, ..
        } = self;
        let start = &work.start;
        let acc = &p.acc;
        let drho = &p.drho;
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.rho.par_iter_mut())
            .enumerate()
            .with_min_len(2048)
            .for_each(|(i, ((x, u), r))| {
                let s = start[i];
                let u1 = s.vel + acc[i] * dt;
                *x = m.wrap(s.pos + (s.vel + u1) * half);
                *u = u1;
                *r = s.rho + drho[i] * dt;
            });
    }

    fn shift<M: Metric>(&mut self, metric: &M, dt: Real) {
        self.sync_combined();
        self.ensure_list(metric);
        let t = Instant::now();
        let Self {
            config,
            kernel,
            particles: p,
            list,
            work,
            stats,
            boundary,
            ..
        } = self;
        let Some(mut params) = config.pipeline.shifting else {
            return;
        };
        if params.use_max_speed {
            params.u_max = crate::math::max_norm(&p.vel);
        }
        let surface = config.pipeline.free_surface.then_some(SurfaceInputs {
            lambda: &work.surface_lambda,
            normal: &work.surface_normal,
            class: &work.class,
        });
        let (pos, rho, mass): (&[Vector], &[Real], &[Real]) = if boundary.is_some() {
            (&work.all_pos, &work.all_rho, &work.all_mass)
        } else {
            (&p.pos, &p.rho, &p.mass)
        };
        let (pairs, hits) = shift_displacements(
            kernel,
            &params,
            dt,
            config.fluid.dx,
            metric,
            list,
            pos,
            rho,
            mass,
            surface,
            &mut work.shift,
        );
        stats.shift_pairs += pairs;
        stats.shift_limit_hits += hits;
        stats.shifts += p.len() as u64;
        let m = *metric;
        p.pos
            .par_iter_mut()
            .zip(work.shift.par_iter())
            .with_min_len(4096)
            .for_each(|(x, d)| *x = m.wrap(*x + d));
        stats.shift_seconds += t.elapsed().as_secs_f64();
    }
}

/// Σ_i m_i/ρ_i.
fn fluid_volume(p: &ParticleSet) -> Real {
    p.mass
        .par_iter()
        .zip(p.rho.par_iter())
        .with_min_len(4096)
        .map(|(m, r)| m / r)
        .sum()
}

/// The `volume_constraint` pass (a choice, not the spec's; ARCHITECTURE "Walls and bodies"):
/// ρ_i ← ρ_i · (Σ_j m_j/ρ_j)/A0, so that a confined fluid (solids, no free surface) keeps the
/// volume A0 it started with. Masses are untouched, and the rescaling is uniform, so no pressure
/// gradient changes. Without it the mean density of the lid-driven cavity drifted down by 0.17 %
/// per lid time (with δ = 0.1; in proportion to δ), a uniform pressure shift that no force
/// resists in a closed box: at Re 100 and resolution 50 it used up p_b = 2 by t ≈ 7, the
/// pressure went negative and the particles clumped in the corners (density guard).
fn volume_constraint(p: &mut ParticleSet, target: Real) {
    let factor = fluid_volume(p) / target;
    p.rho
        .par_iter_mut()
        .with_min_len(4096)
        .for_each(|r| *r *= factor);
}

/// The `relaxation_zone` pass: u ← u + (U∞ − u)(1 − e^{−Δt/τ}) w(x) for x0 ≤ x ≤ x1, with
/// w = sin²(π (x − x0)/(x1 − x0)), so the stream is forced smoothly (no jump at the band's edges).
fn relax(p: &mut ParticleSet, z: &RelaxationZone, dt: Real, t: Real) {
    let rate = 1.0 - (-dt / z.time).exp();
    let target = z.target(t);
    let width = z.x1 - z.x0;
    p.vel
        .par_iter_mut()
        .zip(p.pos.par_iter())
        .with_min_len(4096)
        .for_each(|(u, x)| {
            let s = (x.x - z.x0) / width;
            if (0.0..=1.0).contains(&s) {
                let w = (crate::math::PI * s).sin().powi(2);
                *u += (target - *u) * (rate * w);
            }
        });
}
