//! Stability guards and fluid diagnostics, checked after every step (issue: stability guards).
//!
//! A step is rejected when any particle has a non-finite position, velocity or density, a speed
//! |u| ≥ c0, a density deviation |ρ/ρ0 − 1| above the scene's limit, or a position outside the domain
//! on a closed axis.

use rayon::prelude::*;

use crate::math::{Real, Vector};

/// The limits the guards enforce.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardLimits {
    /// Speed of sound: |u| must stay below it.
    pub c0: Real,
    /// Reference density ρ0.
    pub rho0: Real,
    /// Largest allowed |ρ/ρ0 − 1|.
    pub max_density_deviation: Real,
    /// Domain box lower corner.
    pub min: Vector,
    /// Domain box upper corner.
    pub max: Vector,
    /// Axes on which leaving the box is an error (the closed ones).
    pub closed: [bool; 2],
}

/// The quantity a guard found out of bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuardQuantity {
    /// Position is NaN or infinite.
    NonFinitePosition,
    /// Velocity is NaN or infinite.
    NonFiniteVelocity,
    /// Density is NaN or infinite.
    NonFiniteDensity,
    /// |u| ≥ c0.
    Speed,
    /// |ρ/ρ0 − 1| above the limit.
    DensityDeviation,
    /// Outside the domain on a closed axis.
    Position,
    /// More neighbours than the neighbour list holds (particles collapsed onto each other).
    NeighbourCount,
}

impl GuardQuantity {
    /// A short name for messages and diagnostics.
    pub fn name(self) -> &'static str {
        match self {
            Self::NonFinitePosition => "non-finite position",
            Self::NonFiniteVelocity => "non-finite velocity",
            Self::NonFiniteDensity => "non-finite density",
            Self::Speed => "speed |u| reached the speed of sound c0",
            Self::DensityDeviation => "density deviation |rho/rho0 - 1| above the limit",
            Self::Position => "particle left the domain",
            Self::NeighbourCount => "too many neighbours (particles collapsed onto each other)",
        }
    }
}

/// The first particle (lowest index) that broke a guard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardViolation {
    /// Index in the particle arrays at the time of the check.
    pub index: usize,
    /// What was out of bounds.
    pub quantity: GuardQuantity,
    /// The offending value (speed, deviation, or the coordinate).
    pub value: Real,
    /// The bound it broke.
    pub limit: Real,
}

fn violation(g: &GuardLimits, i: usize, x: Vector, u: Vector, rho: Real) -> Option<GuardViolation> {
    let v = |quantity, value, limit| {
        Some(GuardViolation {
            index: i,
            quantity,
            value,
            limit,
        })
    };
    if !(x.x.is_finite() && x.y.is_finite()) {
        return v(GuardQuantity::NonFinitePosition, Real::NAN, 0.0);
    }
    if !(u.x.is_finite() && u.y.is_finite()) {
        return v(GuardQuantity::NonFiniteVelocity, Real::NAN, 0.0);
    }
    if !rho.is_finite() {
        return v(GuardQuantity::NonFiniteDensity, rho, 0.0);
    }
    let speed = u.norm();
    if speed >= g.c0 {
        return v(GuardQuantity::Speed, speed, g.c0);
    }
    let dev = (rho / g.rho0 - 1.0).abs();
    if dev > g.max_density_deviation {
        return v(
            GuardQuantity::DensityDeviation,
            dev,
            g.max_density_deviation,
        );
    }
    for k in 0..2 {
        if g.closed[k] && !(g.min[k]..=g.max[k]).contains(&x[k]) {
            let bound = if x[k] < g.min[k] { g.min[k] } else { g.max[k] };
            return v(GuardQuantity::Position, x[k], bound);
        }
    }
    None
}

/// Checks every particle; returns the violation of the lowest index, if any.
pub fn check(
    g: &GuardLimits,
    pos: &[Vector],
    vel: &[Vector],
    rho: &[Real],
) -> Option<GuardViolation> {
    let first = (0..pos.len())
        .into_par_iter()
        .with_min_len(2048)
        .position_first(|i| violation(g, i, pos[i], vel[i], rho[i]).is_some())?;
    violation(g, first, pos[first], vel[first], rho[first])
}

/// Whole-fluid diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FluidDiagnostics {
    /// max_i |u_i|.
    pub max_speed: Real,
    /// max_i |ρ_i/ρ0 − 1|.
    pub max_density_deviation: Real,
    /// Σ ½ m_i |u_i|².
    pub kinetic_energy: Real,
    /// The fluid's momentum Σ m_i u_i (per unit depth).
    pub momentum: Vector,
}

/// Computes [`FluidDiagnostics`] sequentially, so the energy sum has one fixed order and the result
/// is bit-identical whatever the thread count (a parallel float sum depends on the splitting).
pub fn fluid_diagnostics(
    rho0: Real,
    vel: &[Vector],
    rho: &[Real],
    mass: &[Real],
) -> FluidDiagnostics {
    let (max_speed2, max_dev, ke, momentum) = vel.iter().zip(rho).zip(mass).fold(
        (0.0, 0.0, 0.0, Vector::zeros()),
        |(s, d, e, p): (Real, Real, Real, Vector), ((u, &r), &m)| {
            let u2 = u.norm_squared();
            (
                s.max(u2),
                d.max((r / rho0 - 1.0).abs()),
                e + 0.5 * m * u2,
                p + u * m,
            )
        },
    );
    FluidDiagnostics {
        max_speed: max_speed2.sqrt(),
        max_density_deviation: max_dev,
        kinetic_energy: ke,
        momentum,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> GuardLimits {
        GuardLimits {
            c0: 10.0,
            rho0: 1.0,
            max_density_deviation: 0.1,
            min: Vector::new(0.0, 0.0),
            max: Vector::new(1.0, 1.0),
            closed: [false, true],
        }
    }

    #[test]
    fn each_guard_trips_and_reports_the_first_particle() {
        let g = limits();
        let pos = vec![Vector::new(0.5, 0.5); 4];
        let vel = vec![Vector::zeros(); 4];
        let rho = vec![1.0; 4];
        assert_eq!(check(&g, &pos, &vel, &rho), None);

        let mut v2 = vel.clone();
        v2[2] = Vector::new(10.0, 0.0);
        v2[3] = Vector::new(Real::NAN, 0.0);
        let hit = check(&g, &pos, &v2, &rho).unwrap();
        assert_eq!((hit.index, hit.quantity), (2, GuardQuantity::Speed));

        let mut r2 = rho.clone();
        r2[1] = 1.2;
        assert_eq!(
            check(&g, &pos, &vel, &r2).unwrap().quantity,
            GuardQuantity::DensityDeviation
        );

        let mut p2 = pos.clone();
        p2[0].y = 1.5;
        p2[1].x = 7.0; // x is open: allowed
        let hit = check(&g, &p2, &vel, &rho).unwrap();
        assert_eq!(
            (hit.index, hit.quantity, hit.limit),
            (0, GuardQuantity::Position, 1.0)
        );

        p2[0].y = Real::INFINITY;
        assert_eq!(
            check(&g, &p2, &vel, &rho).unwrap().quantity,
            GuardQuantity::NonFinitePosition
        );
    }

    /// Speed, density deviation, kinetic energy and momentum of three particles, by hand.
    #[test]
    fn fluid_diagnostics_sum_energy_and_momentum() {
        let vel = [
            Vector::new(1.0, 0.0),
            Vector::new(0.0, -2.0),
            Vector::new(-0.5, 0.5),
        ];
        let d = fluid_diagnostics(1000.0, &vel, &[1000.0, 1020.0, 990.0], &[1.0, 2.0, 4.0]);
        assert_eq!(d.max_speed, 2.0);
        assert!((d.max_density_deviation - 0.02).abs() < 1e-15);
        assert_eq!(d.kinetic_energy, 0.5 + 4.0 + 1.0);
        assert_eq!(d.momentum, Vector::new(-1.0, -2.0));
    }
}
