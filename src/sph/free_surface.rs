//! Free-surface detection (spec §6): λ thresholds, Marrone's scan-region test and the free-surface
//! region (free-surface particles and every particle within one support of one).
//!
//! λ_i ≤ 0.2: free surface; λ_i > 0.75: interior; in between, i is a free-surface particle unless some
//! neighbour j lies in the scan region (Marrone et al. 2010) of axis n_i and vertex r_i, with
//! T = r_i + h n_i and r_jT = r_j − T:
//! |r_ji| ≥ √2 h and |r_jT| < h, or |r_ji| < √2 h and |n_i·r_jT| + |τ_i·r_jT| < h.

use rayon::prelude::*;

use super::kernel::WendlandC2;
use super::neighbors::{Metric, NeighbourList};
use crate::math::{Matrix, Real, Vector};

/// λ at or below which a particle is free surface without further test.
pub const LAMBDA_SURFACE: Real = 0.2;
/// λ above which a particle is interior without further test.
pub const LAMBDA_INTERIOR: Real = 0.75;

/// Where a particle stands with respect to the free surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SurfaceClass {
    /// Far from any free surface.
    #[default]
    Interior,
    /// Within one support of a free-surface particle.
    NearSurface,
    /// On the free surface.
    Surface,
}

/// The unit normal from ν_i, or zero where ν_i vanishes.
#[inline]
pub fn unit_normal(nu: Vector) -> Vector {
    let n = nu.norm();
    if n > 1e-12 && n.is_finite() {
        nu / n
    } else {
        Vector::zeros()
    }
}

/// Marrone's scan-region test: true when no neighbour lies in the cone of axis `n` at i.
fn scan_region_is_empty<M: Metric>(
    h: Real,
    metric: &M,
    list: &NeighbourList,
    pos: &[Vector],
    i: usize,
    n: Vector,
) -> bool {
    let tau = Vector::new(-n.y, n.x);
    let near2 = 2.0 * h * h;
    let support2 = 4.0 * h * h;
    for (_, r_ji, r2) in list.within(i, pos, metric, support2) {
        let r_jt = r_ji - n * h;
        let blocked = if r2 >= near2 {
            r_jt.norm_squared() < h * h
        } else {
            n.dot(&r_jt).abs() + tau.dot(&r_jt).abs() < h
        };
        if blocked {
            return false;
        }
    }
    true
}

/// What free-surface detection reads: positions and volumes, and from the renormalisation pass
/// λ_i, ν_i and L_i.
#[derive(Debug, Clone, Copy)]
pub struct SurfaceInputs<'a> {
    /// Positions.
    pub pos: &'a [Vector],
    /// Volumes V_j.
    pub volume: &'a [Real],
    /// λ_i.
    pub lambda: &'a [Real],
    /// ν_i = −L_i Σ_j ∇_i W_ij V_j (not normalised).
    pub nu: &'a [Vector],
    /// L_i.
    pub l: &'a [Matrix],
}

/// What free-surface detection writes, per particle.
#[derive(Debug)]
pub struct SurfaceOutputs<'a> {
    /// True on the free surface.
    pub surface: &'a mut [bool],
    /// The class of every particle.
    pub class: &'a mut [SurfaceClass],
    /// Unit normal n_i = ⟨∇λ⟩_i/|⟨∇λ⟩_i| in the free-surface region (ν_i where ⟨∇λ⟩_i vanishes),
    /// zero elsewhere.
    pub normal: &'a mut [Vector],
    /// How many leading particles to classify (the fluid; ghosts after them keep their entries:
    /// not surface, interior).
    pub n_fluid: usize,
}

/// The `free_surface_detection` pass: classifies every particle from λ_i and ν_i (from the
/// renormalisation pass), marks the free-surface region, and gives every particle of that region the
/// unit normal of ⟨∇λ⟩_i = −Σ_j (λ_j − λ_i) L_i ∇_i W_ij V_j (spec §6), which stays meaningful one
/// support below the surface where ν_i is round-off. Returns the number of surface particles.
pub fn detect<M: Metric>(
    kernel: &WendlandC2,
    metric: &M,
    list: &NeighbourList,
    input: SurfaceInputs<'_>,
    out: SurfaceOutputs<'_>,
) -> usize {
    let h = kernel.h;
    let SurfaceInputs {
        pos,
        volume,
        lambda,
        nu,
        l,
    } = input;
    // Entries from `n` on are ghosts: neighbours only, never free surface (spec §6).
    let n_fluid = out.n_fluid;
    let n = n_fluid;
    out.surface[..n]
        .par_iter_mut()
        .enumerate()
        .with_min_len(512)
        .for_each(|(i, s)| {
            let li = lambda[i];
            *s = if li <= LAMBDA_SURFACE {
                true
            } else if li > LAMBDA_INTERIOR {
                false
            } else {
                let n = unit_normal(nu[i]);
                n == Vector::zeros() || scan_region_is_empty(h, metric, list, pos, i, n)
            };
        });
    let support2 = kernel.support() * kernel.support();
    let surface_ro: &[bool] = out.surface;
    let count = out.class[..n]
        .par_iter_mut()
        .enumerate()
        .with_min_len(512)
        .map(|(i, c)| {
            if surface_ro[i] {
                *c = SurfaceClass::Surface;
                return 1usize;
            }
            // The flag first: most neighbours are not free surface, and only those that are
            // need the distance.
            let ri = pos[i];
            let near = list.of(i).iter().any(|&j| {
                let j = j as usize;
                surface_ro[j] && metric.delta(pos[j], ri).norm_squared() < support2
            });
            *c = if near {
                SurfaceClass::NearSurface
            } else {
                SurfaceClass::Interior
            };
            0
        })
        .sum();
    let class_ro: &[SurfaceClass] = out.class;
    out.normal[..n]
        .par_iter_mut()
        .enumerate()
        .with_min_len(512)
        .for_each(|(i, n)| {
            if class_ro[i] == SurfaceClass::Interior && lambda[i] > LAMBDA_INTERIOR {
                *n = Vector::zeros();
                return;
            }
            let mut g = Vector::zeros();
            // Ghosts (j ≥ n_fluid) do not enter ⟨∇λ⟩: next to a wall that rises above the water
            // their λ = 1 would tilt the surface normal towards the wall, and the tangential shift
            // would then walk surface particles up into it.
            for (j, r_ji, r2) in list.within(i, pos, metric, support2) {
                if j >= n_fluid {
                    break;
                }
                // ∇_i W_ij V_j = (−W'/r) r_ji V_j.
                g += r_ji
                    * (kernel.neg_derivative_over_r(r2.sqrt())
                        * volume[j]
                        * (lambda[j] - lambda[i]));
            }
            let grad_lambda = -(l[i] * g);
            let unit = unit_normal(grad_lambda);
            *n = if unit == Vector::zeros() {
                unit_normal(nu[i])
            } else {
                unit
            };
        });
    count
}
