//! What a simulation steps: one solver for a uniform scene, or the levels of a refined one
//! (`solver::refined`), behind one set of calls, so that every session request (step, set, save,
//! restore, export, fields, render) works the same on both.
//!
//! A refined scene's particle count changes as particles split and leave their levels; every
//! count here (the particle limits, the fields sent) is of the particles the scene holds now.

use super::SessionError;
use crate::math::{Real, Vector};
use crate::scene::Scene;
use crate::solver::refined::{RefinedSolver, RefinedState};
use crate::solver::{Boundary, Pipeline, Solver, SolverConfig, SolverState, StepError, Swimming};
use crate::sph::diagnostics::FluidDiagnostics;

/// A scene's solver: uniform or refined.
#[derive(Debug, Clone)]
pub enum Engine {
    /// Every particle at the scene's spacing.
    Uniform(Box<Solver>),
    /// Levels of spacing Δx_0 2^l (`[[refinement]]`).
    Refined(Box<RefinedSolver>),
}

/// A state of an [`Engine`], for its restore.
#[derive(Debug, Clone, PartialEq)]
pub enum EngineState {
    /// A uniform scene's.
    Uniform(SolverState),
    /// A refined scene's: every level, with the particles' roles.
    Refined(RefinedState),
}

impl EngineState {
    /// Particles the state holds (all levels).
    pub fn particle_count(&self) -> usize {
        match self {
            Self::Uniform(s) => s.particles.len(),
            Self::Refined(s) => s.particle_count(),
        }
    }
}

impl Engine {
    /// The engine of `scene`: refined where it declares `[[refinement]]`. More than
    /// `max_particles` particles (all levels) is RESOURCE_EXHAUSTED; a uniform scene's count is
    /// checked before its solver is built.
    pub fn of_scene(scene: &Scene, max_particles: u64) -> Result<Self, SessionError> {
        let too_many = |n: usize| {
            SessionError::ResourceExhausted(format!(
                "scene `{}` has {n} fluid particles, above this server's limit of {max_particles} per session",
                scene.name
            ))
        };
        if scene.refinement.is_empty() {
            let particles = scene.particles();
            if particles.len() as u64 > max_particles {
                return Err(too_many(particles.len()));
            }
            let solver = Solver::new(scene.solver_config(), particles)
                .map_err(|e| SessionError::InvalidArgument(format!("scene: {e}")))?;
            return Ok(Self::Uniform(Box::new(solver)));
        }
        // A refined scene's count is known once its levels are laid out; the finest level's
        // lattice over the whole fluid bounds the work of laying them out.
        let refined = scene.refined_solver()?;
        if refined.particle_count() as u64 > max_particles {
            return Err(too_many(refined.particle_count()));
        }
        Ok(Self::Refined(Box::new(refined)))
    }

    /// The finest level's solver (a uniform scene's only one): the solids, their loads and the
    /// swimming outputs are its.
    pub fn finest(&self) -> &Solver {
        match self {
            Self::Uniform(s) => s,
            Self::Refined(r) => &r.levels()[0],
        }
    }

    /// The refined solver, if the scene is refined.
    pub fn refined(&self) -> Option<&RefinedSolver> {
        match self {
            Self::Uniform(_) => None,
            Self::Refined(r) => Some(r),
        }
    }

    /// Simulated time.
    pub fn time(&self) -> Real {
        self.finest().time()
    }

    /// Particles the scene holds now (all levels, owners and companions).
    pub fn particle_count(&self) -> usize {
        match self {
            Self::Uniform(s) => s.particles().len(),
            Self::Refined(r) => r.particle_count(),
        }
    }

    /// Ghost particles of the solids (all levels).
    pub fn ghost_count(&self) -> usize {
        let ghosts = |s: &Solver| s.boundary().map_or(0, Boundary::len);
        match self {
            Self::Uniform(s) => ghosts(s),
            Self::Refined(r) => r.levels().iter().map(ghosts).sum(),
        }
    }

    /// The passes the scene runs.
    pub fn pipeline(&self) -> Pipeline {
        match self {
            Self::Uniform(s) => s.pipeline().clone(),
            Self::Refined(r) => r.pipeline(),
        }
    }

    /// The finest level's configuration (the fluid constants at the scene's spacing).
    pub fn config(&self) -> &SolverConfig {
        self.finest().config()
    }

    /// The stable step now (the least of all levels').
    pub fn stable_dt(&self) -> Real {
        match self {
            Self::Uniform(s) => s.stable_dt().0,
            Self::Refined(r) => r.stable_dt(),
        }
    }

    /// The size of the last completed step.
    pub fn last_dt(&self) -> Real {
        self.finest().last_dt()
    }

    /// Free-surface particles at the last detection (all levels).
    pub fn surface_particles(&self) -> u64 {
        match self {
            Self::Uniform(s) => s.stats().surface_particles,
            Self::Refined(r) => r.levels().iter().map(|s| s.stats().surface_particles).sum(),
        }
    }

    /// Max |u|, max density deviation and kinetic energy of the fluid (a refined scene's
    /// owners, each piece of fluid once).
    pub fn diagnostics(&self) -> FluidDiagnostics {
        match self {
            Self::Uniform(s) => s.diagnostics(),
            Self::Refined(r) => r.diagnostics(),
        }
    }

    /// A copy of the state.
    pub fn state(&self) -> EngineState {
        match self {
            Self::Uniform(s) => EngineState::Uniform(s.state()),
            Self::Refined(r) => EngineState::Refined(r.state()),
        }
    }

    /// Copies the state into `out`, reusing its buffers.
    pub fn save_into(&self, out: &mut EngineState) {
        match (self, out) {
            (Self::Uniform(s), EngineState::Uniform(o)) => s.save_into(o),
            (Self::Refined(r), EngineState::Refined(o)) => r.save_into(o),
            (_, o) => *o = self.state(),
        }
    }

    /// Goes back to a state of this scene (INVALID_ARGUMENT for one of another kind of scene or
    /// inconsistent arrays; nothing changed then).
    pub fn restore(&mut self, state: &EngineState) -> Result<(), SessionError> {
        // Each solver checks the state fits it (a refined one its levels) and changes nothing if not.
        let result = match (self, state) {
            (Self::Uniform(s), EngineState::Uniform(st)) => s.restore(st),
            (Self::Refined(r), EngineState::Refined(st)) => r.restore(st),
            _ => {
                return Err(SessionError::InvalidArgument(
                    "the state is of a scene with other refinement levels".to_string(),
                ))
            }
        };
        result.map_err(|e| SessionError::InvalidArgument(e.to_string()))
    }

    /// Advances to exactly `t_end`, asking `keep_going` after every step; stops at the first
    /// failed step (the state then is that step's start). Returns the steps taken and whether
    /// `t_end` was reached.
    pub fn advance_while(
        &mut self,
        t_end: Real,
        mut keep_going: impl FnMut() -> bool + Send,
    ) -> Result<(u64, bool), StepError> {
        match self {
            Self::Uniform(s) => s.advance_while(t_end, |_| keep_going()),
            Self::Refined(r) => r.advance_while(t_end, |_| keep_going()),
        }
    }

    /// Applies a between-steps setting to the solver, or to every level alike.
    pub fn set(&mut self, mut set: impl FnMut(&mut Solver)) {
        match self {
            Self::Uniform(s) => set(s),
            Self::Refined(r) => r.set_on_every_level(set),
        }
    }

    /// The swimming outputs of solid `k`, if it undulates.
    pub fn swimming(&self, k: usize) -> Option<Swimming> {
        self.finest().swimming(k)
    }

    /// The solver whose particles represent the fluid at `x`: a refined scene's finest level
    /// wanted there.
    pub fn solver_at(&self, x: Vector) -> &Solver {
        match self {
            Self::Uniform(s) => s,
            Self::Refined(r) => &r.levels()[r.level_at(x)],
        }
    }

    /// Every level's solver with the number of its particles that are owners (the fluid it
    /// represents; the rest are companions): a uniform scene's one solver, all owners.
    pub fn levels(&self) -> Vec<(&Solver, usize)> {
        match self {
            Self::Uniform(s) => vec![(s.as_ref(), s.particles().len())],
            Self::Refined(r) => r.levels_with_owners(),
        }
    }
}
