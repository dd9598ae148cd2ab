//! One simulation as a co-simulation unit: scene + solver + variables + snapshots (DESIGN layer 5).
//!
//! A communication step `step(t, h, inputs)` checks everything before touching the state: `t` must be
//! the session time bit for bit, `h` finite and > 0, every input an INPUT variable with a finite value
//! in [min, max]. Then the inputs are applied, the solver sub-steps with its stable time step to exactly
//! t + h, and on a guard failure the whole communication step is undone: particles, clock and inputs
//! are back at t, bit for bit, and the outcome is [`StepOutcome::Discard`] with the diagnostic.

use std::collections::BTreeMap;
use std::time::Instant;

use super::engine::{Engine, EngineState};
use super::snapshot::{self, ExportedState};
use super::variables::{Binding, BodyQuantity, Causality, EngineOutput, Variable, VariableTable};
use super::SessionError;
use crate::math::{Real, Vector};
use crate::report::picture::{default_window, frame_size, vorticity, vorticity_rgb_levels, View};
use crate::scene::{Scene, VariableTarget};
use crate::solver::probes::{Probe, ProbeReading};
use crate::solver::{Solver, StepError};
use crate::sph::diagnostics::FluidDiagnostics;
use crate::sph::eos;

/// Particle field names [`Simulation::fields`] knows, in their fixed order.
pub const FIELD_NAMES: &[&str] = &["x", "y", "u", "v", "pressure", "density", "kind", "level"];

/// The fluid's health after a step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepDiagnostics {
    /// max |u| / c0.
    pub max_speed_over_c0: Real,
    /// max |ρ/ρ0 − 1|.
    pub max_density_deviation: Real,
    /// ½ Σ m |u|².
    pub kinetic_energy: Real,
    /// max |u|.
    pub max_speed: Real,
    /// Size of the last solver sub-step.
    pub time_step: Real,
    /// Free-surface particles at the last detection.
    pub free_surface_particles: u64,
    /// The guard that tripped (DISCARD), empty otherwise.
    pub guard: String,
}

/// Whether a communication step completed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// Completed; the session is at t + h.
    Ok,
    /// A guard tripped; the session is back at t.
    Discard,
}

/// The result of a communication step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    /// OK or DISCARD.
    pub status: StepStatus,
    /// The diagnostic of a DISCARD (empty on OK).
    pub message: String,
    /// Solver sub-steps completed (on DISCARD: before the failure, all undone).
    pub substeps: u64,
    /// Wall seconds spent.
    pub wall_seconds: Real,
    /// Diagnostics at the session's time after the call.
    pub diagnostics: StepDiagnostics,
}

/// A picture of a session ([`Simulation::render`]).
#[derive(Debug, Clone)]
pub struct Picture {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// `width` × `height` × 3 bytes, rows top to bottom.
    pub rgb: Vec<u8>,
    /// The vorticity at the ends of the colour map, 1/s.
    pub scale: Real,
}

impl Picture {
    /// As PNG.
    pub fn png(&self) -> Vec<u8> {
        crate::report::plots::png(self.width, self.height, self.rgb.clone())
    }
}

/// Requested particle fields, in particle-id order, every `stride`-th particle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FieldArrays {
    /// Number of particles sent.
    pub count: usize,
    /// Positions x (m), if requested.
    pub x: Vec<Real>,
    /// Positions y (m), if requested.
    pub y: Vec<Real>,
    /// Velocities x (m/s), if requested.
    pub u: Vec<Real>,
    /// Velocities y (m/s), if requested.
    pub v: Vec<Real>,
    /// Pressure from the equation of state (Pa), if requested.
    pub pressure: Vec<Real>,
    /// Density (kg/m³), if requested.
    pub density: Vec<Real>,
    /// Particle kind codes (0 fluid), if requested.
    pub kind: Vec<u32>,
    /// Refinement levels (0 the finest), if requested.
    pub level: Vec<u32>,
}

#[derive(Debug, Clone)]
struct SavedState {
    solver: EngineState,
    values: Vec<Real>,
}

/// A state of a simulation held by its caller ([`Simulation::hold`]), e.g. an FMI FMU state.
#[derive(Debug, Clone)]
pub struct HeldState(SavedState);

/// A scene running as a co-simulation unit.
#[derive(Debug)]
pub struct Simulation {
    /// The scene TOML (overrides applied, `Init` parameters not: they are in `values`).
    source: String,
    scene: Scene,
    variables: VariableTable,
    /// Current value of every variable (outputs: refreshed after each step).
    values: Vec<Real>,
    gravity: Vector,
    solver: Engine,
    /// The state at the start of the current communication step (buffers reused).
    rollback: EngineState,
    /// The variable values at the start of the current communication step (buffer reused).
    rollback_values: Vec<Real>,
    saved: BTreeMap<u64, SavedState>,
    next_state: u64,
    /// The state as `new` made it, for [`Self::reset`].
    initial: SavedState,
    /// The scene's probes, and their readings at the last refresh of the outputs.
    probes: Vec<Probe>,
    readings: Vec<ProbeReading>,
    /// Set when a step failed in a way that leaves the state unknown; every later step is refused.
    broken: Option<String>,
    /// The most particles the scene may hold (a refined scene's count changes as it steps).
    max_particles: u64,
}

impl Simulation {
    /// Builds a simulation from scene TOML and `Init` parameter overrides by name. Each override must
    /// name a PARAMETER variable and lie within its range (INVALID_ARGUMENT otherwise). A scene with
    /// more than `max_particles` fluid particles is RESOURCE_EXHAUSTED (checked before the solver is
    /// built).
    pub fn new(
        source: &str,
        parameters: &[(String, Real)],
        max_particles: u64,
    ) -> Result<Self, SessionError> {
        let mut scene = Scene::from_toml(source)?;
        let declared = VariableTable::for_scene(&scene);
        for (name, value) in parameters {
            let var = declared.by_name(name).ok_or_else(|| {
                SessionError::InvalidArgument(format!(
                    "parameters: `{name}` is not a variable of scene `{}` (its parameters: {})",
                    scene.name,
                    names_of(&declared, Causality::Parameter)
                ))
            })?;
            if var.causality != Causality::Parameter {
                return Err(SessionError::InvalidArgument(format!(
                    "parameters: `{name}` is an {}, not a parameter",
                    causality_name(var.causality)
                )));
            }
            declared
                .check_value(var, *value)
                .map_err(|m| SessionError::InvalidArgument(format!("parameters: {m}")))?;
            if let Binding::Declared(t) = var.binding {
                t.apply_to_scene(&mut scene, *value);
            }
        }
        if !parameters.is_empty() {
            scene.validate()?;
        }
        let solver = Engine::of_scene(&scene, max_particles)?;
        let variables = VariableTable::for_scene(&scene);
        let values = variables.all().iter().map(|v| v.start).collect();
        let gravity = Vector::new(scene.fluid.gravity[0], scene.fluid.gravity[1]);
        let rollback = solver.state();
        let initial = SavedState {
            solver: solver.state(),
            values: Vec::new(),
        };
        let probes = scene.probes(solver.finest());
        let readings = vec![ProbeReading::default(); probes.len()];
        let mut sim = Self {
            source: source.to_string(),
            scene,
            variables,
            values,
            gravity,
            solver,
            rollback,
            rollback_values: Vec::new(),
            saved: BTreeMap::new(),
            next_state: 1,
            initial,
            probes,
            readings,
            broken: None,
            max_particles,
        };
        sim.apply_all();
        sim.refresh_outputs();
        sim.initial.values.clone_from(&sim.values);
        for (v, &x) in sim.variables.vars_mut().iter_mut().zip(&sim.values) {
            if v.causality == Causality::Output {
                v.start = x;
            }
        }
        Ok(sim)
    }

    /// The scene (with `Init` parameters applied).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The variables.
    pub fn variables(&self) -> &VariableTable {
        &self.variables
    }

    /// Session time.
    pub fn time(&self) -> Real {
        self.solver.time()
    }

    /// Fluid particles the scene holds now (a refined scene's on all levels: the count changes
    /// as it steps).
    pub fn fluid_particles(&self) -> usize {
        self.solver.particle_count()
    }

    /// Number of ghost particles of the scene's solids (all levels).
    pub fn ghost_particles(&self) -> usize {
        self.solver.ghost_count()
    }

    /// The active solver passes, in order.
    pub fn passes(&self) -> Vec<&'static str> {
        self.solver.pipeline().pass_names()
    }

    /// The solver, read-only (benchmarks, diagnostics): a refined scene's finest level.
    pub fn solver(&self) -> &Solver {
        self.solver.finest()
    }

    /// The engine, read-only: the solver or a refined scene's levels.
    pub fn engine(&self) -> &Engine {
        &self.solver
    }

    /// A suggested communication step: about ten stable solver steps, rounded down to 1, 2 or 5
    /// times a power of ten.
    pub fn suggested_step(&self) -> Real {
        let dt = self.solver.stable_dt();
        let target = 10.0 * dt;
        let decade = Real::powi(10.0, target.log10().floor() as i32);
        let mantissa = target / decade;
        let m = if mantissa >= 5.0 {
            5.0
        } else if mantissa >= 2.0 {
            2.0
        } else {
            1.0
        };
        m * decade
    }

    /// One communication step from `current_time` to `current_time + step_size` with `inputs`
    /// (value reference, value) applied from its start. Refuses bad requests without changing
    /// anything; undoes the whole step on a numerical failure (DISCARD). `max_substeps` bounds the
    /// work of one call (RESOURCE_EXHAUSTED when the step would need more). When `cancelled()` turns
    /// true (asked after every solver step) the step is undone and the result is CANCELLED.
    pub fn step(
        &mut self,
        current_time: Real,
        step_size: Real,
        inputs: &[(u32, Real)],
        max_substeps: u64,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<StepOutcome, SessionError> {
        if let Some(why) = &self.broken {
            return Err(SessionError::FailedPrecondition(format!(
                "the session is unusable after an internal error ({why}); terminate it"
            )));
        }
        let now = self.time();
        if current_time.to_bits() != now.to_bits() {
            return Err(SessionError::FailedPrecondition(format!(
                "current_time {current_time:?} is not the session time {now:?}"
            )));
        }
        if !(step_size.is_finite() && step_size > 0.0) {
            return Err(SessionError::InvalidArgument(format!(
                "step_size {step_size} must be finite and > 0"
            )));
        }
        let t_end = now + step_size;
        if t_end <= now {
            return Err(SessionError::InvalidArgument(format!(
                "step_size {step_size:e} is too small to advance the time {now:?} in double precision"
            )));
        }
        self.check_writes(inputs, |v| match v.causality {
            Causality::Input => Ok(()),
            c => Err(format!(
                "inputs: `{}` (value reference {}) is an {}, not an input",
                v.name,
                v.value_reference,
                causality_name(c)
            )),
        })?;
        let stable = self.solver.stable_dt();
        let estimate = (step_size / stable).ceil();
        if estimate > max_substeps as Real {
            return Err(SessionError::ResourceExhausted(format!(
                "step_size {step_size:e} needs about {estimate:.0} solver steps of {stable:.3e} s, \
                 above this server's limit of {max_substeps} per call"
            )));
        }

        let start = Instant::now();
        self.solver.save_into(&mut self.rollback);
        self.rollback_values.clone_from(&self.values);
        for &(vr, x) in inputs {
            self.values[vr as usize] = x;
        }
        self.apply_all();
        let mut substeps = 0u64;
        let result = self.solver.advance_while(t_end, || {
            substeps += 1;
            !cancelled()
        });
        let outcome = match result {
            Ok((_, false)) => {
                self.roll_back("cancel")?;
                return Err(SessionError::Cancelled(format!(
                    "step from t = {now:?} cancelled after {substeps} solver steps (caller gone or server \
                     shutting down); the session is back at t = {now:?}"
                )));
            }
            Ok((_, true)) if self.fluid_particles() as u64 > self.max_particles => {
                let held = self.fluid_particles();
                self.roll_back("particle limit")?;
                return Err(SessionError::ResourceExhausted(format!(
                    "step from t = {now:?} by {step_size:e} undone: the refined scene grew to {held} \
                     particles, above this server's limit of {} per session; the session is back at \
                     t = {now:?}",
                    self.max_particles
                )));
            }
            Ok((_, true)) => {
                let diagnostics = self.refresh_outputs();
                StepOutcome {
                    status: StepStatus::Ok,
                    message: String::new(),
                    substeps,
                    wall_seconds: start.elapsed().as_secs_f64(),
                    diagnostics,
                }
            }
            Err(e) => {
                let guard = match &e {
                    StepError::Unstable { quantity, .. } => quantity.name().to_string(),
                    StepError::BadTimeStep { .. } => "time_step".to_string(),
                    StepError::AddedMass { .. } => "added_mass".to_string(),
                    StepError::SolidsTooClose { .. } => "solid_proximity".to_string(),
                    StepError::Refinement { .. } => "refinement".to_string(),
                };
                let message = format!(
                    "step from t = {now:?} by {step_size:e} discarded after {substeps} of its solver steps: {e}; \
                     the session is back at t = {now:?}"
                );
                let mut diagnostics = self.roll_back(&e.to_string())?;
                diagnostics.guard = guard;
                StepOutcome {
                    status: StepStatus::Discard,
                    message,
                    substeps,
                    wall_seconds: start.elapsed().as_secs_f64(),
                    diagnostics,
                }
            }
        };
        Ok(outcome)
    }

    /// Marks the session unusable (after a fault outside the engine's guards, e.g. a panic).
    pub fn mark_broken(&mut self, why: String) {
        self.broken = Some(why);
    }

    /// Values of all OUTPUT variables, in value-reference order.
    pub fn outputs(&self) -> Vec<(u32, Real)> {
        self.variables
            .all()
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .map(|v| (v.value_reference, self.values[v.value_reference as usize]))
            .collect()
    }

    /// Values by value reference (all variables when `vrs` is empty).
    pub fn get(&self, vrs: &[u32]) -> Result<Vec<(u32, Real)>, SessionError> {
        if vrs.is_empty() {
            return Ok(self
                .variables
                .all()
                .iter()
                .map(|v| (v.value_reference, self.values[v.value_reference as usize]))
                .collect());
        }
        vrs.iter()
            .map(|&vr| {
                self.variables
                    .get(vr)
                    .map(|v| (vr, self.values[v.value_reference as usize]))
                    .ok_or_else(|| self.unknown_reference(vr))
            })
            .collect()
    }

    /// Writes inputs and tunable parameters, all or nothing. Inputs apply from the start of the next
    /// step; parameters at once.
    pub fn set(&mut self, values: &[(u32, Real)]) -> Result<(), SessionError> {
        self.check_writes(values, |v| match v.causality {
            Causality::Input => Ok(()),
            Causality::Parameter if v.tunable => Ok(()),
            Causality::Parameter => Err(format!(
                "`{}` (value reference {}) is a parameter fixed at Init; scene `{}` does not allow changing it",
                v.name, v.value_reference, self.scene.name
            )),
            Causality::Output => Err(format!(
                "`{}` (value reference {}) is an output and cannot be set",
                v.name, v.value_reference
            )),
        })?;
        for &(vr, x) in values {
            self.values[vr as usize] = x;
        }
        self.apply_all();
        Ok(())
    }

    /// Saves the state in memory (at most `max_saved` per session) and returns its id.
    pub fn save(&mut self, max_saved: usize) -> Result<String, SessionError> {
        if self.saved.len() >= max_saved {
            return Err(SessionError::ResourceExhausted(format!(
                "the session holds {} saved states, this server's limit; restore or terminate to free them",
                self.saved.len()
            )));
        }
        let id = self.next_state;
        self.next_state += 1;
        self.saved.insert(id, self.hold().0);
        Ok(format!("state-{id}"))
    }

    /// Restores a state saved on this session; returns the time it holds.
    pub fn restore(&mut self, state_id: &str) -> Result<Real, SessionError> {
        let key = self.saved_key(state_id)?;
        self.put_back(Some(key), "restore")
    }

    /// The key of a state saved on this session (NOT_FOUND for one never saved here, or freed).
    fn saved_key(&self, state_id: &str) -> Result<u64, SessionError> {
        state_id
            .strip_prefix("state-")
            .and_then(|k| k.parse::<u64>().ok())
            .filter(|k| self.saved.contains_key(k))
            .ok_or_else(|| {
                SessionError::NotFound(format!(
                    "no saved state `{state_id}` in this session (never saved here, or freed)"
                ))
            })
    }

    /// Puts back saved state `key`, or the state `new` made (`None`): the solver's state and every
    /// variable's value, then the outputs; a broken session is usable again. Returns the time.
    fn put_back(&mut self, key: Option<u64>, what: &str) -> Result<Real, SessionError> {
        let saved = match key {
            Some(k) => self.saved.get(&k),
            None => Some(&self.initial),
        }
        .ok_or_else(|| SessionError::Internal(format!("{what}: the state went missing")))?;
        self.solver
            .restore(&saved.solver)
            .map_err(|e| SessionError::Internal(format!("{what}: {e}")))?;
        self.values.clone_from(&saved.values);
        Ok(self.settle_after_put_back())
    }

    /// After the solver's state and the values were put back: the variables applied, the outputs
    /// refreshed, a broken session usable again. Returns the time.
    fn settle_after_put_back(&mut self) -> Real {
        self.apply_all();
        self.refresh_outputs();
        self.broken = None;
        self.time()
    }

    /// Frees a state saved on this session; returns how many it still holds.
    pub fn free_state(&mut self, state_id: &str) -> Result<usize, SessionError> {
        let key = self.saved_key(state_id)?;
        self.saved.remove(&key);
        Ok(self.saved.len())
    }

    /// The whole state, held outside the simulation (FMI's fmi3GetFMUState): the solver's state and
    /// every variable's value. [`Self::put_back_held`] returns to it; it counts against no limit.
    pub fn hold(&self) -> HeldState {
        HeldState(SavedState {
            solver: self.solver.state(),
            values: self.values.clone(),
        })
    }

    /// Returns to a state made by [`Self::hold`] on a simulation of the same scene with the same
    /// fixed parameters (FAILED_PRECONDITION otherwise, the simulation unchanged): as
    /// [`Self::restore`], bit for bit. Returns the time.
    pub fn put_back_held(&mut self, held: &HeldState) -> Result<Real, SessionError> {
        let saved = &held.0;
        if saved.values.len() != self.values.len() || !self.same_scene_shape(&saved.solver) {
            return Err(SessionError::FailedPrecondition(
                "the held state belongs to another scene".to_string(),
            ));
        }
        self.check_fixed_parameters(&saved.values)?;
        self.solver
            .restore(&saved.solver)
            .map_err(|e| SessionError::Internal(format!("put back: {e}")))?;
        self.values.clone_from(&saved.values);
        Ok(self.settle_after_put_back())
    }

    /// A held state as the versioned bytes of [`Self::export`] (FMI's fmi3SerializeFMUState).
    pub fn export_held(&self, held: &HeldState) -> Vec<u8> {
        self.encode_state(&held.0.values, held.0.solver.clone())
    }

    /// The versioned bytes of this scene with the non-output `values` and the solver state.
    fn encode_state(&self, values: &[Real], solver: EngineState) -> Vec<u8> {
        let values = self
            .variables
            .all()
            .iter()
            .filter(|v| v.causality != Causality::Output)
            .filter_map(|v| {
                let x = values.get(v.value_reference as usize)?;
                Some((v.value_reference, *x))
            })
            .collect();
        snapshot::encode(&ExportedState {
            producer: format!("{} {}", env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION")),
            scene: self.source.clone(),
            values,
            solver,
        })
    }

    /// Returns in place to bytes made by [`Self::export`] of a simulation of the same scene text
    /// with the same fixed parameters, without rebuilding the scene: the same state as
    /// [`Self::import`] makes, bit for bit. FAILED_PRECONDITION (nothing changed) where the scene or
    /// a fixed parameter differs, so that the caller can [`Self::import`] instead; INVALID_ARGUMENT
    /// for bytes that are not a state. Returns the time.
    pub fn restore_exported(&mut self, bytes: &[u8]) -> Result<Real, SessionError> {
        let state = snapshot::decode(bytes)
            .map_err(|e| SessionError::InvalidArgument(format!("state: {e}")))?;
        if state.scene != self.source {
            return Err(SessionError::FailedPrecondition(
                "state: made from another scene text".to_string(),
            ));
        }
        if !self.same_scene_shape(&state.solver) {
            return Err(SessionError::FailedPrecondition(format!(
                "state: holds {} particles but this simulation has {}",
                state.solver.particle_count(),
                self.fluid_particles()
            )));
        }
        let mut values = self.initial.values.clone();
        for &(vr, x) in &state.values {
            stored_variable(&self.variables, vr)?;
            values[vr as usize] = x;
        }
        self.check_fixed_parameters(&values)?;
        self.solver
            .restore(&state.solver)
            .map_err(|e| SessionError::InvalidArgument(format!("state: {e}")))?;
        self.values = values;
        Ok(self.settle_after_put_back())
    }

    /// FAILED_PRECONDITION where `values` holds a fixed (not tunable) parameter that differs, bit for
    /// bit, from this simulation's: such a state needs a simulation built with it.
    fn check_fixed_parameters(&self, values: &[Real]) -> Result<(), SessionError> {
        for v in self.variables.all() {
            let k = v.value_reference as usize;
            if v.causality == Causality::Parameter
                && !v.tunable
                && values.get(k).map(|x| x.to_bits()) != self.values.get(k).map(|x| x.to_bits())
            {
                return Err(SessionError::FailedPrecondition(format!(
                    "the state has another value of the fixed parameter `{}`",
                    v.name
                )));
            }
        }
        Ok(())
    }

    /// Puts the session back to the state `new` made (FMI's fmi3Reset): the solver's state and
    /// every variable's value; saved states stay. Returns the time (the scene's start).
    pub fn reset(&mut self) -> Result<Real, SessionError> {
        self.put_back(None, "reset")
    }

    /// The whole state as versioned bytes ([`snapshot`]).
    pub fn export(&self) -> Vec<u8> {
        self.encode_state(&self.values, self.solver.state())
    }

    /// The state of a solver run outside a session (`run --checkpoint`) as the same versioned bytes
    /// as [`Self::export`], with no variable values: the scene's own. [`Self::import`] and
    /// `ImportState` read it like any export.
    pub fn export_run(source: &str, engine: EngineState) -> Vec<u8> {
        snapshot::encode(&ExportedState {
            producer: format!("{} {}", env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION")),
            scene: source.to_string(),
            values: Vec::new(),
            solver: engine,
        })
    }

    /// The scene TOML this simulation was made from (overrides applied; `Init` parameters are in
    /// the variable values).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The scene (parameters applied) and the engine, for a run that goes on outside the session
    /// (`run --resume`). The engine holds the variables' effects (inputs applied).
    pub fn into_scene_and_engine(self) -> (Scene, Engine) {
        (self.scene, self.solver)
    }

    /// Whether `state` can be this simulation's: a uniform scene's holds its particle count (it
    /// never changes), a refined scene's the same levels (their counts change as it steps).
    fn same_scene_shape(&self, state: &EngineState) -> bool {
        match (&self.solver, state) {
            (Engine::Uniform(_), EngineState::Uniform(s)) => {
                s.particles.len() == self.fluid_particles()
            }
            (Engine::Refined(r), EngineState::Refined(s)) => s.levels.len() == r.levels().len(),
            _ => false,
        }
    }

    /// A new simulation from bytes made by [`Self::export`]; it continues bit for bit.
    pub fn import(bytes: &[u8], max_particles: u64) -> Result<Self, SessionError> {
        let state = snapshot::decode(bytes)
            .map_err(|e| SessionError::InvalidArgument(format!("state: {e}")))?;
        let probe = Scene::from_toml(&state.scene)
            .map_err(|e| SessionError::InvalidArgument(format!("state: its scene: {e}")))?;
        let table = VariableTable::for_scene(&probe);
        let mut parameters = Vec::new();
        let mut inputs = Vec::new();
        for &(vr, x) in &state.values {
            let v = stored_variable(&table, vr)?;
            match v.causality {
                Causality::Parameter => parameters.push((v.name.clone(), x)),
                _ => inputs.push((vr, x)),
            }
        }
        let mut sim = Self::new(&state.scene, &parameters, max_particles)?;
        if !sim.same_scene_shape(&state.solver) {
            return Err(SessionError::InvalidArgument(format!(
                "state: holds {} particles but its scene makes {}",
                state.solver.particle_count(),
                sim.fluid_particles()
            )));
        }
        if state.solver.particle_count() as u64 > max_particles {
            return Err(SessionError::ResourceExhausted(format!(
                "state: holds {} particles, above this server's limit of {max_particles} per session",
                state.solver.particle_count()
            )));
        }
        sim.check_writes(&inputs, |_| Ok(()))
            .map_err(|e| SessionError::InvalidArgument(format!("state: {e}")))?;
        for (vr, x) in inputs {
            sim.values[vr as usize] = x;
        }
        sim.solver
            .restore(&state.solver)
            .map_err(|e| SessionError::InvalidArgument(format!("state: {e}")))?;
        sim.apply_all();
        sim.refresh_outputs();
        Ok(sim)
    }

    /// Diagnostics now.
    pub fn diagnostics(&self) -> StepDiagnostics {
        self.step_diagnostics(self.solver.diagnostics())
    }

    fn step_diagnostics(&self, d: FluidDiagnostics) -> StepDiagnostics {
        StepDiagnostics {
            max_speed_over_c0: d.max_speed / self.solver.config().fluid.c0,
            max_density_deviation: d.max_density_deviation,
            kinetic_energy: d.kinetic_energy,
            max_speed: d.max_speed,
            time_step: self.solver.last_dt(),
            free_surface_particles: self.solver.surface_particles(),
            guard: String::new(),
        }
    }

    /// The vorticity picture of the session now ([`crate::report::picture`]), `width` pixels across
    /// (0: 640; 200 to 2048), of the window (centre, half-size) or, by default,
    /// [`default_window`]: RGB rows and the colour scale.
    pub fn render(
        &self,
        width: u32,
        window: Option<(Vector, Vector)>,
    ) -> Result<Picture, SessionError> {
        let width = if width == 0 { 640 } else { width };
        if !(200..=2048).contains(&width) {
            return Err(SessionError::InvalidArgument(format!(
                "render: width {width} is outside 200..=2048 pixels"
            )));
        }
        let (centre, half, length) = default_window(&self.scene, self.solver.finest());
        let (centre, half) = match window {
            None => (centre, half),
            Some((c, h)) => {
                if !(c.x.is_finite() && c.y.is_finite() && h.x.is_finite() && h.y.is_finite())
                    || h.x <= 0.0
                    || h.y <= 0.0
                {
                    return Err(SessionError::InvalidArgument(format!(
                        "render: the window needs a finite centre and half-sizes > 0 (got centre ({}, {}), half-sizes ({}, {}))",
                        c.x, c.y, h.x, h.y
                    )));
                }
                (c, h)
            }
        };
        let view = View {
            min: centre - half,
            max: centre + half,
            length,
            scale: 1.0,
            title: format!("{}: vorticity", self.scene.name),
        };
        let (w, h) = frame_size(&view, width as usize);
        if h > 4096 {
            return Err(SessionError::InvalidArgument(format!(
                "render: the window's height over width {} makes the picture {h} pixels high (at most 4096)",
                half.y / half.x
            )));
        }
        let (view, rgb) = self.vorticity_frame(centre, half, width as usize, None);
        Ok(Picture {
            width: w,
            height: h,
            rgb,
            scale: view.scale,
        })
    }

    /// The vorticity frame of the window `half` either side of `centre`, `width` pixels across,
    /// at colour scale `scale` (else the 99th percentile of |ω| over the fluid): the view and its
    /// RGB rows ([`crate::report::picture`]). A refined scene's pixels each show the finest level
    /// wanted at their point.
    pub fn vorticity_frame(
        &self,
        centre: Vector,
        half: Vector,
        width: usize,
        scale: Option<Real>,
    ) -> (View, Vec<u8>) {
        let (_, _, length) = default_window(&self.scene, self.solver.finest());
        let levels = self.solver.levels();
        let omegas: Vec<Vec<Real>> = levels.iter().map(|(s, _)| vorticity(s)).collect();
        // The colour scale from the fluid each level represents (its owners).
        let owned: Vec<Real> = levels
            .iter()
            .zip(&omegas)
            .flat_map(|(&(_, owners), w)| w[..owners].iter().copied())
            .collect();
        let mut view = View::around(
            centre,
            half,
            length,
            &owned,
            &format!("{}: vorticity", self.scene.name),
        );
        if let Some(s) = scale {
            view.scale = s;
        }
        let layers: Vec<(&Solver, &[Real])> = levels
            .iter()
            .zip(&omegas)
            .map(|(&(s, _), w)| (s, w.as_slice()))
            .collect();
        let rgb = vorticity_rgb_levels(
            &layers,
            &|x| self.solver.refined().map_or(0, |r| r.level_at(x)),
            &view,
            width,
        );
        (view, rgb)
    }

    /// Particle fields by name (all of [`FIELD_NAMES`] when `names` is empty), in particle-id order,
    /// every `stride`-th particle (0 means 1). A refined scene sends every level's owners, the
    /// finest level first (their count changes as the scene steps).
    pub fn fields(&self, names: &[String], stride: usize) -> Result<FieldArrays, SessionError> {
        if let Some(bad) = names.iter().find(|n| !FIELD_NAMES.contains(&n.as_str())) {
            return Err(SessionError::InvalidArgument(format!(
                "fields: unknown field `{bad}` (known: {})",
                FIELD_NAMES.join(", ")
            )));
        }
        let want = |f: &str| names.is_empty() || names.iter().any(|n| n == f);
        // Each level's owners (a uniform scene's every particle): the fluid, each piece of it
        // once; a refined level's ids carry the level in their top bits, so id order is level
        // by level, the finest first.
        let levels = self.solver.levels();
        let mut order: Vec<(u32, usize, usize)> = levels
            .iter()
            .enumerate()
            .flat_map(|(l, &(s, owners))| {
                let ids = &s.particles().id;
                (0..owners).map(move |k| (ids[k], l, k))
            })
            .collect();
        order.sort_unstable_by_key(|&(id, l, _)| (l, id));
        let picked: Vec<(usize, usize)> = order
            .into_iter()
            .step_by(stride.max(1))
            .map(|(_, l, k)| (l, k))
            .collect();
        let fluid = self.solver.config().fluid;
        let collect = |on: bool, f: &dyn Fn(&crate::sph::particles::ParticleSet, usize) -> Real| {
            if on {
                picked
                    .iter()
                    .map(|&(l, k)| f(levels[l].0.particles(), k))
                    .collect()
            } else {
                Vec::new()
            }
        };
        Ok(FieldArrays {
            count: picked.len(),
            x: collect(want("x"), &|p, k| p.pos[k].x),
            y: collect(want("y"), &|p, k| p.pos[k].y),
            u: collect(want("u"), &|p, k| p.vel[k].x),
            v: collect(want("v"), &|p, k| p.vel[k].y),
            pressure: collect(want("pressure"), &|p, k| eos::pressure(&fluid, p.rho[k])),
            density: collect(want("density"), &|p, k| p.rho[k]),
            kind: if want("kind") {
                vec![0; picked.len()]
            } else {
                Vec::new()
            },
            level: if want("level") {
                picked.iter().map(|&(l, _)| l as u32).collect()
            } else {
                Vec::new()
            },
        })
    }

    fn unknown_reference(&self, vr: u32) -> SessionError {
        SessionError::InvalidArgument(format!(
            "value reference {vr} is not a variable of this session (it has 0..{})",
            self.variables.len()
        ))
    }

    /// Checks (value reference, value) writes: known, allowed by `allowed`, finite, in range, each
    /// reference at most once.
    fn check_writes(
        &self,
        writes: &[(u32, Real)],
        allowed: impl Fn(&Variable) -> Result<(), String>,
    ) -> Result<(), SessionError> {
        for (k, &(vr, x)) in writes.iter().enumerate() {
            let v = self
                .variables
                .get(vr)
                .ok_or_else(|| self.unknown_reference(vr))?;
            allowed(v).map_err(SessionError::InvalidArgument)?;
            self.variables
                .check_value(v, x)
                .map_err(SessionError::InvalidArgument)?;
            if writes[..k].iter().any(|&(o, _)| o == vr) {
                return Err(SessionError::InvalidArgument(format!(
                    "`{}` (value reference {vr}) is given twice",
                    v.name
                )));
            }
        }
        Ok(())
    }

    /// Pushes every parameter and input value into the solver (every level of a refined scene).
    fn apply_all(&mut self) {
        let mut force = Vector::zeros();
        let values = &self.values;
        let solver = &mut self.solver;
        for v in self.variables.all() {
            let x = values[v.value_reference as usize];
            match v.binding {
                Binding::Declared(VariableTarget::Viscosity) => solver.set(|s| s.set_viscosity(x)),
                Binding::Declared(VariableTarget::SoundSpeed) => {
                    solver.set(|s| s.set_sound_speed(x))
                }
                Binding::Declared(VariableTarget::MaxDensityDeviation) => {
                    solver.set(|s| s.set_max_density_deviation(x))
                }
                Binding::Declared(VariableTarget::BodyForceX) => force.x = x,
                Binding::Declared(VariableTarget::BodyForceY) => force.y = x,
                Binding::BodyInput { solid, dof } => {
                    solver.set(|s| s.set_body_input(solid as usize, dof as usize, x))
                }
                Binding::Undulation { solid, input } => {
                    solver.set(|s| s.set_undulation_input(solid as usize, input, x))
                }
                Binding::Declared(_) | Binding::Output(_) => {}
            }
        }
        let f = self.gravity + force;
        solver.set(|s| s.set_body_force(f));
    }

    /// Puts back the state and the variable values of the start of the communication step (after
    /// a guard failure or a cancel); returns the diagnostics there. A failed restore marks the
    /// session broken.
    fn roll_back(&mut self, why: &str) -> Result<StepDiagnostics, SessionError> {
        self.values.clone_from(&self.rollback_values);
        self.apply_all();
        if let Err(err) = self.solver.restore(&self.rollback) {
            self.broken = Some(err.to_string());
            return Err(SessionError::Internal(format!(
                "rollback failed after `{why}`: {err}"
            )));
        }
        Ok(self.refresh_outputs())
    }

    /// Recomputes the output values from the solver (one pass over the particles) and returns the
    /// step diagnostics of the same pass.
    fn refresh_outputs(&mut self) -> StepDiagnostics {
        let d = self.solver.diagnostics();
        let t = self.solver.time();
        for (probe, reading) in self.probes.iter().zip(&mut self.readings) {
            let at = probe.point(self.solver.finest());
            *reading = probe.read(self.solver.solver_at(at));
        }
        for v in self.variables.all() {
            if let Binding::Output(o) = v.binding {
                self.values[v.value_reference as usize] = match o {
                    EngineOutput::Time => t,
                    EngineOutput::KineticEnergy => d.kinetic_energy,
                    EngineOutput::MaxSpeed => d.max_speed,
                    EngineOutput::MaxDensityDeviation => d.max_density_deviation,
                    EngineOutput::Body { solid, quantity } => {
                        let swimming = self.solver.swimming(solid as usize);
                        self.solver
                            .finest()
                            .boundary()
                            .and_then(|b| b.solids.get(solid as usize))
                            .map_or(Real::NAN, |s| {
                                body_value(&s.state, &s.loads, swimming.as_ref(), quantity)
                            })
                    }
                    EngineOutput::Probe { probe, quantity } => self
                        .readings
                        .get(probe as usize)
                        .map_or(Real::NAN, |r| quantity.of(r)),
                };
            }
        }
        self.step_diagnostics(d)
    }

    /// The state and loads of solid k now (`None` past the last solid).
    pub fn body_report(&self, k: usize) -> Option<BodyReport> {
        let b = self.solver.finest().boundary()?;
        let s = b.solids.get(k)?;
        Some(BodyReport {
            name: s.body.name.clone(),
            state: s.state,
            loads: s.loads,
            swimming: self.solver.swimming(k),
        })
    }

    /// Every solid's state and loads, in scene order.
    pub fn body_reports(&self) -> Vec<BodyReport> {
        let n = self
            .solver
            .finest()
            .boundary()
            .map_or(0, |b| b.solids.len());
        (0..n).filter_map(|k| self.body_report(k)).collect()
    }
}

/// A solid's pose, velocities and loads, as the interface reports them.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyReport {
    /// The solid's name.
    pub name: String,
    /// Pose and velocities of the centre of mass.
    pub state: crate::body::BodyState,
    /// Force, torque and power at the last evaluation.
    pub loads: crate::body::BodyLoads,
    /// An undulating body's thrust, phase, inputs and period averages.
    pub swimming: Option<crate::solver::Swimming>,
}

impl BodyReport {
    /// The value of one output quantity.
    pub fn value(&self, q: BodyQuantity) -> Real {
        body_value(&self.state, &self.loads, self.swimming.as_ref(), q)
    }
}

/// The value of one body output quantity from a solid's state and loads.
fn body_value(
    s: &crate::body::BodyState,
    l: &crate::body::BodyLoads,
    swimming: Option<&crate::solver::Swimming>,
    q: BodyQuantity,
) -> Real {
    let swim = |f: fn(&crate::solver::Swimming) -> Real| swimming.map_or(Real::NAN, f);
    match q {
        BodyQuantity::X => s.pos.x,
        BodyQuantity::Y => s.pos.y,
        BodyQuantity::Angle => s.angle,
        BodyQuantity::Vx => s.vel.x,
        BodyQuantity::Vy => s.vel.y,
        BodyQuantity::Omega => s.omega,
        BodyQuantity::Fx => l.force.x,
        BodyQuantity::Fy => l.force.y,
        BodyQuantity::Torque => l.torque,
        BodyQuantity::Power => l.power,
        BodyQuantity::FxPressure => l.pressure_force.x,
        BodyQuantity::FyPressure => l.pressure_force.y,
        BodyQuantity::FxViscous => l.viscous_force.x,
        BodyQuantity::FyViscous => l.viscous_force.y,
        BodyQuantity::TorquePressure => l.pressure_torque,
        BodyQuantity::TorqueViscous => l.viscous_torque,
        BodyQuantity::Thrust => swim(|w| w.thrust),
        BodyQuantity::Phase => swim(|w| w.phase),
        BodyQuantity::FroudeEfficiency => swim(|w| w.propulsion.froude_efficiency),
        BodyQuantity::MeanPressureThrust => swim(|w| w.propulsion.mean_thrust),
        BodyQuantity::MeanPower => swim(|w| w.propulsion.mean_power),
        BodyQuantity::MeanSpeed => swim(|w| w.propulsion.mean_speed),
    }
}

/// The variable of a value in an exported state: INVALID_ARGUMENT for a reference the scene does
/// not have, or an output (a state holds parameters and inputs only).
fn stored_variable(table: &VariableTable, vr: u32) -> Result<&Variable, SessionError> {
    let v = table.get(vr).ok_or_else(|| {
        SessionError::InvalidArgument(format!(
            "state: value reference {vr} is not a variable of its scene"
        ))
    })?;
    if v.causality == Causality::Output {
        return Err(SessionError::InvalidArgument(format!(
            "state: holds a value for the output `{}`",
            v.name
        )));
    }
    Ok(v)
}

fn causality_name(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
    }
}

fn names_of(t: &VariableTable, c: Causality) -> String {
    let v: Vec<&str> = t
        .all()
        .iter()
        .filter(|v| v.causality == c)
        .map(|v| v.name.as_str())
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}
