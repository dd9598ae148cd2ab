//! Ghost-particle boundary values (spec §7), as functions over given fluid–ghost neighbour pairs.
//!
//! Groundwork for issue 4: the solver does not create ghosts yet. How the pairs are found (one list
//! over fluid and ghosts, or a second list) is left to that issue; these functions take the pairs
//! through a callback.

use rayon::prelude::*;

use super::kernel::WendlandC2;
use crate::math::{Real, Vector};

/// The fluid state the ghost values are interpolated from.
#[derive(Debug, Clone, Copy)]
pub struct FluidSample<'a> {
    /// Fluid positions r_i.
    pub pos: &'a [Vector],
    /// Fluid pressures p_i.
    pub pressure: &'a [Real],
    /// Fluid densities ρ_i.
    pub rho: &'a [Real],
}

/// The ghosts: positions r_j and accelerations a_j (from the solid's motion).
#[derive(Debug, Clone, Copy)]
pub struct GhostSample<'a> {
    /// Ghost positions r_j.
    pub pos: &'a [Vector],
    /// Ghost accelerations a_j.
    pub acc: &'a [Vector],
}

/// Ghost pressure by the Shepard sum with the body-force and ghost-acceleration term (spec §7):
///
///   p_j = Σ_i [p_i + ρ_i (a_j − f)·r_ij] W_ij / Σ_i W_ij,   r_ij = r_i − r_j,
///
/// over the fluid neighbours i of ghost j, which `neighbours(j, visit)` reports as `visit(i)`. A ghost
/// with no fluid neighbour is inactive: `pressure[j]` = 0 and `active[j]` = false. Returns the number
/// of active ghosts.
pub fn ghost_pressure(
    kernel: &WendlandC2,
    ghosts: GhostSample<'_>,
    body_force: Vector,
    fluid: FluidSample<'_>,
    neighbours: impl Fn(usize, &mut dyn FnMut(usize)) + Sync,
    pressure: &mut [Real],
    active: &mut [bool],
) -> usize {
    let support2 = kernel.support() * kernel.support();
    pressure
        .par_iter_mut()
        .zip(active.par_iter_mut())
        .enumerate()
        .map(|(j, (p_j, on))| {
            let rel = ghosts.acc[j] - body_force;
            let (mut num, mut den) = (0.0, 0.0);
            neighbours(j, &mut |i| {
                let r_ij = fluid.pos[i] - ghosts.pos[j];
                let r2 = r_ij.norm_squared();
                if r2 < support2 {
                    let w = kernel.value(r2.sqrt());
                    num += (fluid.pressure[i] + fluid.rho[i] * rel.dot(&r_ij)) * w;
                    den += w;
                }
            });
            *on = den > 0.0;
            *p_j = if *on { num / den } else { 0.0 };
            usize::from(*on)
        })
        .sum()
}

/// Ghost density from the inverse equation of state (spec §7): ρ_j = ρ0 + (p_j − p_b)/c0².
pub fn ghost_density(rho0: Real, c0: Real, background_pressure: Real, p: Real) -> Real {
    rho0 + (p - background_pressure) / (c0 * c0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fluid on a lattice above y = 0, ghosts below, every pair found by brute force.
    fn layout(
        dx: Real,
        rows_fluid: usize,
        rows_ghost: usize,
        cols: usize,
    ) -> (Vec<Vector>, Vec<Vector>) {
        let mut fluid = Vec::new();
        let mut ghosts = Vec::new();
        for i in 0..cols {
            let x = (i as Real + 0.5) * dx;
            for k in 0..rows_fluid {
                fluid.push(Vector::new(x, (k as Real + 0.5) * dx));
            }
            for k in 0..rows_ghost {
                ghosts.push(Vector::new(x, -(k as Real + 0.5) * dx));
            }
        }
        (fluid, ghosts)
    }

    /// Ghost pressures with every fluid particle offered as a neighbour (brute force); returns the
    /// pressures, the active flags and the active count.
    fn shepard(
        dx: Real,
        ghost_pos: &[Vector],
        ghost_acc: Vector,
        body_force: Vector,
        fluid_pos: &[Vector],
        pressure: &[Real],
        rho: Real,
    ) -> (Vec<Real>, Vec<bool>, usize) {
        let rhos = vec![rho; fluid_pos.len()];
        let mut p = vec![Real::NAN; ghost_pos.len()];
        let mut on = vec![false; ghost_pos.len()];
        let n = ghost_pressure(
            &WendlandC2::new(2.0 * dx),
            GhostSample {
                pos: ghost_pos,
                acc: &vec![ghost_acc; ghost_pos.len()],
            },
            body_force,
            FluidSample {
                pos: fluid_pos,
                pressure,
                rho: &rhos,
            },
            |_, visit| (0..fluid_pos.len()).for_each(visit),
            &mut p,
            &mut on,
        );
        (p, on, n)
    }

    #[test]
    fn hydrostatic_pressure_is_extended_exactly_into_the_wall() {
        // p_i = ρ g (H − y_i), f = (0, −g), a_j = 0: every term of the Shepard sum equals
        // ρ g (H − y_j), so the ghost pressure is the hydrostatic value at the ghost, to round-off.
        let (dx, rho, g, depth) = (0.05, 1000.0, 9.81, 1.0);
        let (fluid_pos, ghost_pos) = layout(dx, 20, 4, 12);
        let pressure: Vec<Real> = fluid_pos.iter().map(|p| rho * g * (depth - p.y)).collect();
        let f = Vector::new(0.0, -g);
        let (p, on, n) = shepard(
            dx,
            &ghost_pos,
            Vector::zeros(),
            f,
            &fluid_pos,
            &pressure,
            rho,
        );
        // The fourth row lies 2h from the first fluid row: W = 0 there, so it is inactive.
        assert_eq!(n, 36);
        for ((q, pj), _) in ghost_pos.iter().zip(&p).zip(&on).filter(|(_, &a)| a) {
            assert!(q.y > -3.0 * dx, "{q:?}");
            let exact = rho * g * (depth - q.y);
            assert!(
                (pj - exact).abs() < 1e-9 * exact,
                "{pj} vs {exact} at {q:?}"
            );
        }
        // An accelerating wall adds ρ a·r_ij: a wall accelerating upward at g doubles the gradient.
        let (p2, _, _) = shepard(
            dx,
            &ghost_pos,
            Vector::new(0.0, g),
            f,
            &fluid_pos,
            &pressure,
            rho,
        );
        for (((q, a), b), _) in ghost_pos
            .iter()
            .zip(&p2)
            .zip(&p)
            .zip(&on)
            .filter(|(_, &a)| a)
        {
            assert!(a > b, "{q:?}");
        }
        assert!((ghost_density(rho, 20.0, 0.0, 400.0) - (rho + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn a_ghost_without_fluid_neighbours_is_inactive() {
        let dx = 0.1;
        let (fluid_pos, _) = layout(dx, 3, 0, 3);
        let ghosts = vec![Vector::new(5.0, 5.0), Vector::new(0.15, -0.05)];
        let pressure = vec![1.0; fluid_pos.len()];
        let (p, on, n) = shepard(
            dx,
            &ghosts,
            Vector::zeros(),
            Vector::zeros(),
            &fluid_pos,
            &pressure,
            1.0,
        );
        assert_eq!(n, 1);
        assert_eq!((on[0], p[0]), (false, 0.0));
        assert!(on[1] && (p[1] - 1.0).abs() < 1e-14);
    }
}
