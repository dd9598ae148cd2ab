//! Time integrators (spec §11): classic RK4, and a drift–kick–drift leapfrog scheme with one right-hand side per
//! step for comparison.

use serde::{Deserialize, Serialize};

use crate::math::Real;

/// The time integrator of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Classic fourth-order Runge–Kutta, four right-hand sides per step, default CFL 1.0.
    #[default]
    Rk4,
    /// Second-order drift–kick–drift leapfrog (position Verlet), one right-hand side per step:
    /// r½ = r + Δt/2 u; evaluate a½, Dρ½ at r½; u' = u + Δt a½; r' = r½ + Δt/2 u'; ρ' = ρ + Δt Dρ½.
    /// The velocity-dependent terms (viscosity, the continuity divergence) and the δ-term need u and ρ at
    /// the midpoint too: they are predicted there with the previous step's midpoint rates,
    /// u½ = u + Δt/2 a_prev, ρ½ = ρ + Δt/2 Dρ_prev (so, strictly, a midpoint predictor–corrector; for
    /// forces that depend on positions only it is exactly symplectic position Verlet). The first step
    /// uses the rates evaluated at t = 0. Default CFL 0.35 (the inviscid elliptical drop at 40 particles
    /// per diameter broke the density guard at 0.5 and ran at 0.4).
    Leapfrog,
}

impl Integrator {
    /// Every integrator, for reports and `--integrator` help.
    pub const ALL: [Integrator; 2] = [Integrator::Rk4, Integrator::Leapfrog];

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rk4 => "rk4",
            Self::Leapfrog => "leapfrog",
        }
    }

    /// Parses a command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == s)
    }

    /// Right-hand-side evaluations per step.
    pub fn stages(self) -> usize {
        match self {
            Self::Rk4 => 4,
            Self::Leapfrog => 1,
        }
    }

    /// The acoustic CFL number used when the scene gives none.
    pub fn default_cfl(self) -> Real {
        match self {
            Self::Rk4 => 1.0,
            Self::Leapfrog => 0.35,
        }
    }

    /// A one-line description.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Rk4 => "classic RK4, 4 right-hand sides per step",
            Self::Leapfrog => "drift-kick-drift leapfrog (2nd order), 1 right-hand side per step",
        }
    }
}

/// RK4 weights b_s of the four stages.
pub const RK4_WEIGHTS: [Real; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
/// RK4 nodes c_{s+1}: where stage s+1 is evaluated, as a fraction of Δt.
pub const RK4_NODES: [Real; 3] = [0.5, 0.5, 1.0];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for i in Integrator::ALL {
            assert_eq!(Integrator::from_name(i.name()), Some(i));
        }
        assert_eq!(Integrator::from_name("euler"), None);
    }
}
