//! One FMU instance (FMI 3.0 §4.2, Co-Simulation without event mode) as a state machine over a
//! [`Simulation`]: Instantiated → Initialization Mode → Step Mode → Terminated, and `fmi3Reset` back
//! to Instantiated.
//!
//! Parameters and inputs set before the end of initialization are held as pending values; the
//! simulation is built from the scene with the parameters that differ from their start values (as
//! the gRPC `Init` builds it) when it is first needed: at `fmi3ExitInitializationMode`, or when an
//! output is read in Initialization Mode. `fmi3DoStep` is [`Simulation::step`] to exactly the
//! communication point; a guard trip is `fmi3Discard` with the state of the step's start. Every
//! refusal leaves the instance as it was, so the master may go on after an `fmi3Error` (the
//! standard asks only that it may free or reset the instance).

use std::path::Path;

use super::model_description::instantiation_token;
use super::{FmiError, FmiStatus};
use crate::math::Real;
use crate::scene::Scene;
use crate::session::{
    Causality, HeldState, SessionError, Simulation, StepStatus, Variable, VariableTable,
};

/// The scene file inside the FMU's `resources/`.
pub const SCENE_RESOURCE: &str = "scene.toml";

/// The FMI 3.0 Co-Simulation states this FMU passes through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// After `fmi3InstantiateCoSimulation` or `fmi3Reset`.
    Instantiated,
    /// Between `fmi3EnterInitializationMode` and `fmi3ExitInitializationMode`.
    Initialization,
    /// Communication steps.
    Step,
    /// After `fmi3Terminate`: values can be read, nothing advanced.
    Terminated,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Self::Instantiated => "Instantiated",
            Self::Initialization => "Initialization Mode",
            Self::Step => "Step Mode",
            Self::Terminated => "Terminated",
        }
    }
}

/// An FMU state (`fmi3FMUState`): held in memory by `fmi3GetFMUState`, or the versioned snapshot
/// bytes that `fmi3DeserializeFMUState` read.
#[derive(Debug, Clone)]
pub enum FmuState {
    /// From [`FmuInstance::get_state`].
    Held(Box<HeldState>),
    /// From [`FmuInstance::deserialize`]: bytes in the `ExportState` format.
    Serialized(Vec<u8>),
}

/// The outcome of a completed or discarded `fmi3DoStep`.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// `Ok` or `Discard`.
    pub status: FmiStatus,
    /// The time the instance is at after the call (the step's start after a discard).
    pub last_successful_time: Real,
    /// The guard's diagnostic of a discard, or a summary of a completed step.
    pub message: String,
}

/// One instance of a scene's FMU.
#[derive(Debug)]
pub struct FmuInstance {
    name: String,
    source: String,
    variables: VariableTable,
    /// The values of parameters and inputs the simulation is (to be) built with.
    pending: Vec<Real>,
    sim: Option<Simulation>,
    mode: Mode,
}

impl FmuInstance {
    /// `fmi3InstantiateCoSimulation`: the scene from `resources/scene.toml` under `resource_dir`,
    /// refused where `token` is not the one that `modelDescription.xml` of that scene carries.
    pub fn instantiate(name: &str, token: &str, resource_dir: &Path) -> Result<Self, FmiError> {
        let path = resource_dir.join(SCENE_RESOURCE);
        let source = std::fs::read_to_string(&path)
            .map_err(|e| FmiError::error(format!("reading the scene {}: {e}", path.display())))?;
        let expected = instantiation_token(&source);
        if token != expected {
            return Err(FmiError::error(format!(
                "instantiation token {token:?} is not this FMU's {expected:?} (modelDescription.xml and \
                 resources/{SCENE_RESOURCE} come from different builds)"
            )));
        }
        Self::from_source(name, &source)
    }

    /// An instance of scene TOML `source` (what [`Self::instantiate`] reads from the resources).
    pub fn from_source(name: &str, source: &str) -> Result<Self, FmiError> {
        let scene = Scene::from_toml(source)
            .map_err(|e| FmiError::error(format!("the FMU's scene: {e}")))?;
        let variables = VariableTable::for_scene(&scene);
        let pending = variables.all().iter().map(|v| v.start).collect();
        Ok(Self {
            name: name.to_string(),
            source: source.to_string(),
            variables,
            pending,
            sim: None,
            mode: Mode::Instantiated,
        })
    }

    /// The instance name the master gave.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The current state.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The simulation, once built.
    pub fn simulation(&self) -> Option<&Simulation> {
        self.sim.as_ref()
    }

    fn require(&self, allowed: &[Mode], call: &str) -> Result<(), FmiError> {
        if allowed.contains(&self.mode) {
            return Ok(());
        }
        Err(FmiError::error(format!(
            "{call} is not allowed in {}",
            self.mode.name()
        )))
    }

    /// `fmi3EnterInitializationMode`. The scenes start at t = 0, so `start_time` must be 0.
    pub fn enter_initialization_mode(&mut self, start_time: Real) -> Result<(), FmiError> {
        self.require(&[Mode::Instantiated], "fmi3EnterInitializationMode")?;
        if start_time != 0.0 {
            return Err(FmiError::error(format!(
                "startTime {start_time} is not supported: the scene starts at t = 0"
            )));
        }
        self.mode = Mode::Initialization;
        Ok(())
    }

    /// `fmi3ExitInitializationMode`: builds the simulation (if not yet built) and enters Step Mode.
    pub fn exit_initialization_mode(&mut self) -> Result<(), FmiError> {
        self.require(&[Mode::Initialization], "fmi3ExitInitializationMode")?;
        self.engine()?;
        self.mode = Mode::Step;
        Ok(())
    }

    /// `fmi3EnterStepMode`: this FMU has no event mode, so it is in Step Mode already.
    pub fn enter_step_mode(&mut self) -> Result<(), FmiError> {
        self.require(&[Mode::Step], "fmi3EnterStepMode")
    }

    /// The simulation, built from the pending values where it is not yet.
    fn engine(&mut self) -> Result<&mut Simulation, FmiError> {
        if self.sim.is_none() {
            let changed = |v: &&Variable| {
                self.pending[v.value_reference as usize].to_bits() != v.start.to_bits()
            };
            let parameters: Vec<(String, Real)> = self
                .variables
                .all()
                .iter()
                .filter(|v| v.causality == Causality::Parameter)
                .filter(changed)
                .map(|v| (v.name.clone(), self.pending[v.value_reference as usize]))
                .collect();
            let inputs: Vec<(u32, Real)> = self
                .variables
                .all()
                .iter()
                .filter(|v| v.causality == Causality::Input)
                .filter(changed)
                .map(|v| (v.value_reference, self.pending[v.value_reference as usize]))
                .collect();
            let mut sim = Simulation::new(&self.source, &parameters, u64::MAX)?;
            sim.set(&inputs)?;
            self.sim = Some(sim);
        }
        self.sim
            .as_mut()
            .ok_or_else(|| FmiError::error("the simulation could not be built"))
    }

    fn variable(&self, vr: u32) -> Result<&Variable, FmiError> {
        self.variables.get(vr).ok_or_else(|| {
            FmiError::error(format!(
                "value reference {vr} is not a variable of this FMU (it has 0..{})",
                self.variables.len()
            ))
        })
    }

    /// `fmi3GetFloat64`. Outputs are calculated: available from Initialization Mode on (the time,
    /// the independent variable, is 0 before).
    pub fn get_float64(&mut self, vrs: &[u32], values: &mut [Real]) -> Result<(), FmiError> {
        if vrs.len() != values.len() {
            return Err(FmiError::error(format!(
                "fmi3GetFloat64: {} value references but room for {} values",
                vrs.len(),
                values.len()
            )));
        }
        let mut needs_engine = false;
        for &vr in vrs {
            let v = self.variable(vr)?;
            if v.causality == Causality::Output && !v.is_time() {
                needs_engine = true;
            }
        }
        if needs_engine && self.mode == Mode::Instantiated {
            return Err(FmiError::error(
                "fmi3GetFloat64: outputs are calculated; read them from Initialization Mode on",
            ));
        }
        if needs_engine {
            self.engine()?;
        }
        match &self.sim {
            Some(sim) => {
                for (out, (_, x)) in values.iter_mut().zip(sim.get(vrs)?) {
                    *out = x;
                }
            }
            None => {
                // Only parameters, inputs and the time (0 before the start) get here.
                for (out, &vr) in values.iter_mut().zip(vrs) {
                    let time = self.variables.get(vr).is_some_and(Variable::is_time);
                    *out = if time { 0.0 } else { self.pending[vr as usize] };
                }
            }
        }
        Ok(())
    }

    /// `fmi3SetFloat64`, all or nothing. Before Step Mode: parameters and inputs (a changed fixed
    /// parameter rebuilds the simulation); in Step Mode: inputs (from the next step's start) and
    /// tunable parameters (at once). A value outside its variable's range is refused.
    pub fn set_float64(&mut self, vrs: &[u32], values: &[Real]) -> Result<(), FmiError> {
        if vrs.len() != values.len() {
            return Err(FmiError::error(format!(
                "fmi3SetFloat64: {} value references but {} values",
                vrs.len(),
                values.len()
            )));
        }
        let pairs: Vec<(u32, Real)> = vrs.iter().copied().zip(values.iter().copied()).collect();
        match self.mode {
            Mode::Instantiated | Mode::Initialization => {
                let mut rebuild = false;
                for &(vr, x) in &pairs {
                    let v = self.variable(vr)?;
                    match v.causality {
                        Causality::Output if v.is_time() => {
                            return Err(FmiError::error(
                                "fmi3SetFloat64: `time` is the independent variable and cannot be set",
                            ))
                        }
                        Causality::Output => {
                            return Err(FmiError::error(format!(
                                "fmi3SetFloat64: `{}` (value reference {vr}) is an output and cannot be set",
                                v.name
                            )))
                        }
                        Causality::Parameter if !v.tunable => {
                            rebuild |= self.pending[vr as usize].to_bits() != x.to_bits();
                        }
                        _ => {}
                    }
                    self.variables
                        .check_value(v, x)
                        .map_err(|m| FmiError::error(format!("fmi3SetFloat64: {m}")))?;
                }
                if rebuild {
                    self.sim = None;
                }
                if let Some(sim) = &mut self.sim {
                    // Fixed parameters reach here only unchanged: the built simulation has them.
                    let live: Vec<(u32, Real)> = pairs
                        .iter()
                        .copied()
                        .filter(|&(vr, _)| {
                            self.variables
                                .get(vr)
                                .is_some_and(|v| v.causality != Causality::Parameter || v.tunable)
                        })
                        .collect();
                    sim.set(&live)?;
                }
                for (vr, x) in pairs {
                    self.pending[vr as usize] = x;
                }
                Ok(())
            }
            Mode::Step => {
                let sim = self.engine()?;
                sim.set(&pairs)
                    .map_err(|e| FmiError::error(format!("fmi3SetFloat64: {e}")))
            }
            Mode::Terminated => Err(FmiError::error(
                "fmi3SetFloat64 is not allowed in Terminated",
            )),
        }
    }

    /// `fmi3DoStep` from `current` by `step`: lands exactly on `current + step`. `current` must be
    /// the instance's time (within rounding: a few units in the last place). A guard trip returns
    /// `Discard`, the instance back at `current` with the inputs of before the step.
    pub fn do_step(&mut self, current: Real, step: Real) -> Result<StepResult, FmiError> {
        self.require(&[Mode::Step], "fmi3DoStep")?;
        if !(step.is_finite() && step > 0.0) {
            return Err(FmiError::error(format!(
                "fmi3DoStep: communicationStepSize {step} must be finite and > 0"
            )));
        }
        let sim = self.engine()?;
        let now = sim.time();
        let slack = 4.0 * Real::EPSILON * now.abs().max(current.abs());
        if !current.is_finite() || (current - now).abs() > slack {
            return Err(FmiError::error(format!(
                "fmi3DoStep: currentCommunicationPoint {current:?} is not the FMU's time {now:?}"
            )));
        }
        let target = current + step;
        let outcome = sim.step(now, target - now, &[], u64::MAX, &|| false)?;
        let time = sim.time();
        Ok(match outcome.status {
            StepStatus::Ok => StepResult {
                status: FmiStatus::Ok,
                last_successful_time: time,
                message: format!(
                    "step to t = {time:?}: {} solver steps in {:.3} s",
                    outcome.substeps, outcome.wall_seconds
                ),
            },
            StepStatus::Discard => StepResult {
                status: FmiStatus::Discard,
                last_successful_time: time,
                message: outcome.message,
            },
        })
    }

    /// `fmi3GetFMUState`.
    pub fn get_state(&mut self) -> Result<FmuState, FmiError> {
        Ok(FmuState::Held(Box::new(self.engine()?.hold())))
    }

    /// `fmi3SetFMUState`: the instance continues from `state` bit for bit. A state of the same fixed
    /// parameters is put back in place; another is rebuilt from its bytes.
    pub fn set_state(&mut self, state: &FmuState) -> Result<(), FmiError> {
        let restored = match (&mut self.sim, state) {
            (Some(sim), FmuState::Held(h)) => match sim.put_back_held(h) {
                Err(SessionError::FailedPrecondition(_)) => {
                    Some(Simulation::import(&sim.export_held(h), u64::MAX)?)
                }
                r => {
                    r?;
                    None
                }
            },
            (Some(sim), FmuState::Serialized(bytes)) => match sim.restore_exported(bytes) {
                Err(SessionError::FailedPrecondition(_)) => {
                    Some(Simulation::import(bytes, u64::MAX)?)
                }
                r => {
                    r?;
                    None
                }
            },
            (None, FmuState::Serialized(bytes)) => Some(Simulation::import(bytes, u64::MAX)?),
            (None, FmuState::Held(_)) => {
                return Err(FmiError::error(
                    "fmi3SetFMUState: the state comes from another instance's simulation",
                ))
            }
        };
        if let Some(sim) = restored {
            self.sim = Some(sim);
        }
        if let Some(sim) = &self.sim {
            for (vr, x) in sim.get(&[])? {
                if self.variable(vr)?.causality != Causality::Output {
                    self.pending[vr as usize] = x;
                }
            }
        }
        Ok(())
    }

    /// `fmi3SerializeFMUState`: the state as the versioned bytes of `ExportState`.
    pub fn serialize(&self, state: &FmuState) -> Result<Vec<u8>, FmiError> {
        match state {
            FmuState::Serialized(bytes) => Ok(bytes.clone()),
            FmuState::Held(h) => match &self.sim {
                Some(sim) => Ok(sim.export_held(h)),
                None => Err(FmiError::error(
                    "fmi3SerializeFMUState: the instance has no simulation (reset since the state was taken)",
                )),
            },
        }
    }

    /// `fmi3DeserializeFMUState`: checks that the bytes are a state of this FMU's scene.
    pub fn deserialize(&self, bytes: &[u8]) -> Result<FmuState, FmiError> {
        let state = crate::session::snapshot::decode(bytes)
            .map_err(|e| FmiError::error(format!("fmi3DeserializeFMUState: {e}")))?;
        if state.scene != self.source {
            return Err(FmiError::error(
                "fmi3DeserializeFMUState: the state is of another scene than this FMU's",
            ));
        }
        Ok(FmuState::Serialized(bytes.to_vec()))
    }

    /// `fmi3Terminate`.
    pub fn terminate(&mut self) -> Result<(), FmiError> {
        self.require(&[Mode::Step, Mode::Initialization], "fmi3Terminate")?;
        self.mode = Mode::Terminated;
        Ok(())
    }

    /// `fmi3Reset`: as just instantiated (the simulation is dropped, every value back at its start).
    pub fn reset(&mut self) {
        self.sim = None;
        self.pending = self.variables.all().iter().map(|v| v.start).collect();
        self.mode = Mode::Instantiated;
    }

    /// After a fault outside the engine's guards (a caught panic): every later step is refused
    /// until `fmi3Reset` or `fmi3SetFMUState`.
    pub fn mark_broken(&mut self, why: String) {
        if let Some(sim) = &mut self.sim {
            sim.mark_broken(why);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tiny() -> FmuInstance {
        let source =
            Scene::load_source("taylor_green", &["resolution.particles=12".to_string()]).unwrap();
        FmuInstance::from_source("tgv", &source).unwrap()
    }

    fn vr(i: &FmuInstance, name: &str) -> u32 {
        i.variables.by_name(name).unwrap().value_reference
    }

    fn outputs(i: &mut FmuInstance) -> Vec<u64> {
        let vrs: Vec<u32> = (0..i.variables.len() as u32).collect();
        let mut x = vec![0.0; vrs.len()];
        i.get_float64(&vrs, &mut x).unwrap();
        x.iter().map(|v| v.to_bits()).collect()
    }

    fn started() -> FmuInstance {
        let mut i = tiny();
        i.enter_initialization_mode(0.0).unwrap();
        i.exit_initialization_mode().unwrap();
        i
    }

    #[test]
    fn modes_follow_the_standard() {
        let mut i = tiny();
        assert!(i.do_step(0.0, 0.01).is_err());
        let ke = vr(&i, "kinetic_energy");
        let mut x = [0.0];
        assert!(
            i.get_float64(&[ke], &mut x).is_err(),
            "outputs before initialization"
        );
        assert!(i.enter_initialization_mode(1.0).is_err());
        i.enter_initialization_mode(0.0).unwrap();
        i.get_float64(&[ke], &mut x).unwrap();
        assert!(x[0] > 0.0);
        i.exit_initialization_mode().unwrap();
        let r = i.do_step(0.0, 0.01).unwrap();
        assert_eq!(r.status, FmiStatus::Ok);
        assert_eq!(r.last_successful_time, 0.01);
        assert!(i.do_step(0.0, 0.01).is_err(), "not the FMU's time");
        i.terminate().unwrap();
        assert!(i.do_step(0.01, 0.01).is_err());
        i.reset();
        assert_eq!(i.mode(), Mode::Instantiated);
    }

    #[test]
    fn a_parameter_set_before_initialization_builds_the_simulation_with_it() {
        let mut i = tiny();
        let nu = vr(&i, "nu");
        assert!(i.set_float64(&[nu], &[-1.0]).is_err(), "below min");
        assert!(i.set_float64(&[0], &[1.0]).is_err(), "time");
        i.set_float64(&[nu], &[0.02]).unwrap();
        i.enter_initialization_mode(0.0).unwrap();
        i.exit_initialization_mode().unwrap();
        let mut x = [0.0];
        i.get_float64(&[nu], &mut x).unwrap();
        assert_eq!(x[0], 0.02);
    }

    #[test]
    fn writes_in_initialization_mode_reach_a_simulation_built_early() {
        let source =
            Scene::load_source("fish_control", &["resolution.particles=8".to_string()]).unwrap();
        let mut i = FmuInstance::from_source("fish", &source).unwrap();
        i.enter_initialization_mode(0.0).unwrap();
        let (x, f) = (vr(&i, "fish.x"), vr(&i, "fish.frequency"));
        let mut v = [0.0];
        i.get_float64(&[x], &mut v).unwrap();
        assert!(
            i.simulation().is_some(),
            "reading an output builds the simulation"
        );
        i.set_float64(&[f], &[1.2]).unwrap();
        i.exit_initialization_mode().unwrap();
        i.get_float64(&[f], &mut v).unwrap();
        assert_eq!(v[0], 1.2);
    }

    #[test]
    fn a_fixed_parameter_rebuilds_before_initialization_and_travels_with_a_state() {
        let tgv =
            Scene::load_source("taylor_green", &["resolution.particles=12".to_string()]).unwrap();
        let source = tgv.replacen("tunable = true", "tunable = false", 1);
        assert_ne!(source, tgv, "nu made a fixed parameter");
        let mut a = FmuInstance::from_source("a", &source).unwrap();
        let nu = vr(&a, "nu");
        a.enter_initialization_mode(0.0).unwrap();
        let mut v = [0.0];
        a.get_float64(&[vr(&a, "kinetic_energy")], &mut v).unwrap();
        a.set_float64(&[nu], &[0.01]).unwrap();
        assert!(
            a.simulation().is_some(),
            "the same value keeps the simulation"
        );
        a.set_float64(&[nu], &[0.03]).unwrap();
        assert!(a.simulation().is_none(), "another value rebuilds it");
        a.exit_initialization_mode().unwrap();
        assert!(a.set_float64(&[nu], &[0.02]).is_err(), "fixed in Step Mode");
        a.do_step(0.0, 0.01).unwrap();
        let state = a.get_state().unwrap();
        let expected = {
            a.do_step(0.01, 0.01).unwrap();
            outputs(&mut a)
        };
        // An instance with the start value of nu takes the state with its nu (rebuilt).
        let mut b = FmuInstance::from_source("b", &source).unwrap();
        b.enter_initialization_mode(0.0).unwrap();
        b.exit_initialization_mode().unwrap();
        b.set_state(&FmuState::Serialized(a.serialize(&state).unwrap()))
            .unwrap();
        b.get_float64(&[nu], &mut v).unwrap();
        assert_eq!(v[0], 0.03);
        b.do_step(0.01, 0.01).unwrap();
        assert_eq!(outputs(&mut b), expected);
        // And a held state of nu = 0.03 put back on an instance of nu = 0.01 is rebuilt too.
        let mut c = FmuInstance::from_source("c", &source).unwrap();
        c.enter_initialization_mode(0.0).unwrap();
        c.exit_initialization_mode().unwrap();
        c.set_state(&state).unwrap();
        c.do_step(0.01, 0.01).unwrap();
        assert_eq!(outputs(&mut c), expected);
    }

    #[test]
    fn a_guard_trip_discards_and_the_instance_steps_on() {
        let mut i = started();
        i.do_step(0.0, 0.01).unwrap();
        let before = outputs(&mut i);
        let (c0, fx) = (vr(&i, "c0"), vr(&i, "force_x"));
        i.set_float64(&[c0, fx], &[0.5, 2.0]).unwrap();
        let r = i.do_step(0.01, 0.01).unwrap();
        assert_eq!(r.status, FmiStatus::Discard);
        assert_eq!(r.last_successful_time, 0.01);
        i.set_float64(&[c0, fx], &[10.0, 0.0]).unwrap();
        assert_eq!(outputs(&mut i), before);
        assert_eq!(i.do_step(0.01, 0.01).unwrap().status, FmiStatus::Ok);
    }

    #[test]
    fn states_replay_bit_for_bit_in_place_and_in_a_fresh_instance() {
        let mut a = started();
        let fx = vr(&a, "force_x");
        a.set_float64(&[fx], &[1.0]).unwrap();
        a.do_step(0.0, 0.01).unwrap();
        let s = a.get_state().unwrap();
        let run = |i: &mut FmuInstance| {
            let t = i.simulation().unwrap().time();
            i.do_step(t, 0.01).unwrap();
            i.set_float64(&[fx], &[-1.0]).unwrap();
            i.do_step(t + 0.01, 0.02).unwrap();
            outputs(i)
        };
        let first = run(&mut a);
        a.set_state(&s).unwrap();
        a.set_float64(&[fx], &[1.0]).unwrap();
        assert_eq!(run(&mut a), first);
        let bytes = a.serialize(&s).unwrap();
        let mut b = started();
        let s2 = b.deserialize(&bytes).unwrap();
        b.set_state(&s2).unwrap();
        assert_eq!(run(&mut b), first);
        assert!(b.deserialize(b"not a state").is_err());
    }
}
