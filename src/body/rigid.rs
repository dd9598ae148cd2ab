//! Rigid-body dynamics in 2D (spec §9): three degrees of freedom (x, y, θ) of a solid's centre of
//! mass, each free, fixed, prescribed by a function of time, or driven by a co-simulation input.
//!
//! M dV_c/dt = M f + F_s,   I_c dω_c/dt = T_s,   dr_c/dt = V_c,   dθ/dt = ω_c.
//!
//! The solver integrates the free DOFs in the same Runge–Kutta stages as the fluid; a prescribed or
//! input DOF is set from its law at each stage time. Nothing here knows of particles.

use serde::{Deserialize, Serialize};

use crate::math::{Real, Vector, PI};

/// A prescribed motion of one DOF: q(t) = q0 + v t + A [sin(2π f t + φ) − sin φ], so q(0) = q0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Constant rate v (m/s or rad/s).
    pub velocity: Real,
    /// Oscillation amplitude A.
    pub amplitude: Real,
    /// Oscillation frequency f (Hz).
    pub frequency: Real,
    /// Phase φ (rad).
    pub phase: Real,
}

impl Motion {
    /// (q − q0, dq/dt, d²q/dt²) at time t.
    pub fn eval(&self, t: Real) -> (Real, Real, Real) {
        let w = 2.0 * PI * self.frequency;
        let arg = w * t + self.phase;
        (
            self.velocity * t + self.amplitude * (arg.sin() - self.phase.sin()),
            self.velocity + self.amplitude * w * arg.cos(),
            -self.amplitude * w * w * arg.sin(),
        )
    }
}

/// How one degree of freedom moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dof {
    /// Moved by the fluid force (and the body force) alone.
    Free,
    /// Held at its initial value.
    Fixed,
    /// Follows a function of time.
    Prescribed(Motion),
    /// Moves at a rate the co-simulation master sets at every step (held within a step).
    Input,
}

impl Dof {
    /// Whether the fluid moves this DOF.
    pub fn is_free(&self) -> bool {
        matches!(self, Dof::Free)
    }
}

/// The wall condition a solid imposes on the fluid (spec §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallCondition {
    /// No viscous term between fluid and ghosts.
    FreeSlip,
    /// Viscous term against u_j = 2 u_solid − ũ_j (Adami et al. 2012).
    NoSlip,
}

/// How a solid's ghosts present the pressure to a fluid neighbour (spec §7 and a choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GhostPressure {
    /// One pressure per ghost, the Shepard sum over its fluid neighbours (spec §7).
    #[default]
    Shepard,
    /// Per pair, the fluid particle's own pressure extended to the ghost,
    /// p_ji = p_i + ρ_i (a_j − f)·r_ij: one-sided, for bodies thinner than the support (a fish's
    /// tail), where a Shepard sum would average the pressures of both sides.
    Mirror,
}

/// The state of a solid's centre of mass: position, angle, their rates and the accelerations of the
/// last evaluation (the ghosts' a_j needs them, spec §7).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyState {
    /// Centre r_c.
    pub pos: Vector,
    /// Angle θ (rad, counter-clockwise).
    pub angle: Real,
    /// Velocity V_c.
    pub vel: Vector,
    /// Angular velocity ω_c.
    pub omega: Real,
    /// dV_c/dt at the last evaluation.
    pub acc: Vector,
    /// dω_c/dt at the last evaluation.
    pub alpha: Real,
}

impl BodyState {
    /// The DOF k (0 = x, 1 = y, 2 = θ): (value, rate, acceleration).
    pub fn dof(&self, k: usize) -> (Real, Real, Real) {
        match k {
            0 => (self.pos.x, self.vel.x, self.acc.x),
            1 => (self.pos.y, self.vel.y, self.acc.y),
            _ => (self.angle, self.omega, self.alpha),
        }
    }

    /// Sets DOF k.
    pub fn set_dof(&mut self, k: usize, (q, v, a): (Real, Real, Real)) {
        match k {
            0 => (self.pos.x, self.vel.x, self.acc.x) = (q, v, a),
            1 => (self.pos.y, self.vel.y, self.acc.y) = (q, v, a),
            _ => (self.angle, self.omega, self.alpha) = (q, v, a),
        }
    }

    /// Velocity of the material point at `r` (world): V_c + ω × (r − r_c).
    pub fn point_velocity(&self, arm: Vector) -> Vector {
        self.vel + Vector::new(-self.omega * arm.y, self.omega * arm.x)
    }

    /// Acceleration of the material point at arm `r − r_c`: a_c + α × r − ω² r.
    pub fn point_acceleration(&self, arm: Vector) -> Vector {
        self.acc + Vector::new(-self.alpha * arm.y, self.alpha * arm.x)
            - arm * (self.omega * self.omega)
    }
}

/// What the fluid exerts on a solid, from its ghosts (spec §8): force and torque about r_c, with the
/// pressure and viscous parts, and the power the solid spends on the fluid.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyLoads {
    /// F_s = pressure + viscous.
    pub force: Vector,
    /// Pressure part of F_s.
    pub pressure_force: Vector,
    /// Viscous part of F_s.
    pub viscous_force: Vector,
    /// T_s about r_c.
    pub torque: Real,
    /// Pressure part of T_s.
    pub pressure_torque: Real,
    /// Viscous part of T_s.
    pub viscous_torque: Real,
    /// Power spent on the fluid, Σ (pair force on the fluid)·u_j (positive when the solid does work on
    /// the fluid; −(F_s·V_c + T_s ω_c) for a rigid body without surface velocity).
    pub power: Real,
}

/// A rigid solid's constants.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBody {
    /// Name (outputs are `<name>.x`, …).
    pub name: String,
    /// Mass M (per unit depth); infinite for walls.
    pub mass: Real,
    /// Moment of inertia I_c about the centre of mass.
    pub inertia: Real,
    /// x, y, θ.
    pub dofs: [Dof; 3],
    /// The wall condition.
    pub wall: WallCondition,
    /// How the ghosts' pressure is formed.
    pub ghost_pressure: GhostPressure,
    /// Added-mass estimate for the coupling's stability, [m_a along the body's x axis, m_a along
    /// its y axis, I_a] (kg/m, kg/m, kg m): zero for the plain explicit coupling of spec §9.
    pub added_mass: [Real; 3],
    /// A tangential "belt" velocity the ghosts carry without moving (a cavity lid).
    pub surface_velocity: Vector,
    /// The state at t = 0.
    pub initial: BodyState,
    /// A deforming (undulating) body's constants (spec §10); `None` for a rigid solid.
    pub undulation: Option<crate::body::Undulation>,
}

impl RigidBody {
    /// Whether any DOF is free (the solid then needs its loads at every stage).
    pub fn has_free_dof(&self) -> bool {
        self.dofs.iter().any(Dof::is_free)
    }

    /// Whether the solid never moves (all DOFs fixed).
    pub fn is_static(&self) -> bool {
        self.dofs.iter().all(|d| matches!(d, Dof::Fixed))
    }

    /// The accelerations of the free DOFs under `loads` and the body force f (spec §9):
    /// dV/dt = f + F/M, dω/dt = T/I (zero for DOFs that are not free).
    pub fn free_accelerations(&self, loads: &BodyLoads, body_force: Vector) -> (Vector, Real) {
        let a = body_force + loads.force / self.mass;
        let alpha = loads.torque / self.inertia;
        (
            Vector::new(
                if self.dofs[0].is_free() { a.x } else { 0.0 },
                if self.dofs[1].is_free() { a.y } else { 0.0 },
            ),
            if self.dofs[2].is_free() { alpha } else { 0.0 },
        )
    }

    /// Sets every DOF that is not free to its law at time t: fixed at the initial value, prescribed
    /// from its motion, input from the start-of-step value `start` moving at `input_rate`
    /// since `t_start`.
    pub fn apply_kinematic_dofs(
        &self,
        state: &mut BodyState,
        start: &BodyState,
        t: Real,
        t_start: Real,
        input_rate: [Real; 3],
    ) {
        for (k, dof) in self.dofs.iter().enumerate() {
            let (q0, _, _) = self.initial.dof(k);
            match dof {
                Dof::Free => {}
                Dof::Fixed => state.set_dof(k, (q0, 0.0, 0.0)),
                Dof::Prescribed(m) => {
                    let (dq, v, a) = m.eval(t);
                    state.set_dof(k, (q0 + dq, v, a));
                }
                Dof::Input => {
                    let (qs, _, _) = start.dof(k);
                    state.set_dof(k, (qs + input_rate[k] * (t - t_start), input_rate[k], 0.0));
                }
            }
        }
    }
}

/// Cross product of 2D vectors, a × b = a_x b_y − a_y b_x.
#[inline(always)]
pub fn cross(a: Vector, b: Vector) -> Real {
    a.x * b.y - a.y * b.x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_starts_at_zero_and_its_derivatives_are_consistent() {
        let m = Motion {
            velocity: 0.3,
            amplitude: 0.2,
            frequency: 1.5,
            phase: 0.7,
        };
        assert_eq!(m.eval(0.0).0, 0.0);
        let (t, e) = (0.37, 1e-6);
        let (q1, v1, _) = m.eval(t - e);
        let (q2, v2, _) = m.eval(t + e);
        let (_, v, a) = m.eval(t);
        assert!(((q2 - q1) / (2.0 * e) - v).abs() < 1e-7);
        assert!(((v2 - v1) / (2.0 * e) - a).abs() < 1e-5);
    }

    #[test]
    fn point_kinematics_of_a_spinning_body() {
        let s = BodyState {
            omega: 2.0,
            alpha: 0.0,
            ..Default::default()
        };
        let arm = Vector::new(1.0, 0.0);
        assert_eq!(s.point_velocity(arm), Vector::new(0.0, 2.0));
        // Centripetal: −ω² r.
        assert_eq!(s.point_acceleration(arm), Vector::new(-4.0, 0.0));
        assert_eq!(cross(Vector::new(1.0, 0.0), Vector::new(0.0, 1.0)), 1.0);
    }
}
