//! Particle shifting (spec §5), once per completed time step, positions only.
//!
//! δr_i = −C (Δt U_max/h) (2h)² Σ_j [1 + R (W_ij/W(Δx))ⁿ] ∇_i W_ij m_j/(ρ_i + ρ_j),  R = 0.2, n = 4,
//! then by λ_i: δr̂ = 0 for λ_i < 0.4; δr̂ = (I − n_i⊗n_i) δr for 0.4 ≤ λ_i ≤ 0.75 or within one support
//! of a free-surface particle; δr̂ = δr otherwise; finally |δr̂| ≤ `limit`·Δx (a safeguard, counted).
//!
//! C is a configurable strength (`numerics.shifting_coefficient`). The spec's literal law is C = 1;
//! C = 2 weights the sum by 2m_j/(ρ_i + ρ_j) ≈ V_j, the volume weighting of Sun et al. 2017. The default
//! is C = 3, chosen by measurement: with C = 1 the Taylor–Green vortex at 50 particles per box loses 17 %
//! of its energy to a particle-disorder transient near t = 0.3, with C = 2 still 6 %, with C = 3 2 %
//! (table in docs/ARCHITECTURE.md, "Choices").

use rayon::prelude::*;

use super::free_surface::SurfaceClass;
use super::kernel::WendlandC2;
use super::lanes::{
    chunk_indices, compact_within, gather_records, keep, pack_records, valid, LaneVector, Lanes,
    Record, WIDTH,
};
use super::neighbors::{Metric, NeighbourList};
use super::support_pairs::SupportPairs;
use crate::math::{Real, Vector};

/// Parameters of the shifting law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftingParams {
    /// Strength C multiplying the spec's law (2 = volume weighting V_j).
    pub coefficient: Real,
    /// R of the anti-clustering term (0.2).
    pub r: Real,
    /// Exponent n of the anti-clustering term (4).
    pub n: i32,
    /// U_max in the magnitude factor: the scene's reference velocity.
    pub u_max: Real,
    /// Use the current maximum particle speed as U_max instead (spec §5's option).
    pub use_max_speed: bool,
    /// Largest |δr̂| in units of Δx (safeguard).
    pub limit: Real,
    /// Whether the free-surface treatment applies (only in scenes with a free surface).
    pub free_surface: bool,
}

/// xⁿ lane by lane for a small non-negative n by repeated squaring (`powi` is a libm call on the
/// hot path).
#[inline(always)]
fn integer_power_lanes(x: Lanes, n: i32) -> Lanes {
    let (mut base, mut e, mut out) = (x, n.max(0) as u32, Lanes::ONE);
    while e > 0 {
        if e & 1 == 1 {
            out *= base;
        }
        base *= base;
        e >>= 1;
    }
    out
}

/// Free-surface inputs of the shifting pass: λ_i, ν_i and the class of every particle.
#[derive(Debug, Clone, Copy)]
pub struct SurfaceInputs<'a> {
    /// λ_i.
    pub lambda: &'a [Real],
    /// Unit normals from free-surface detection (zero where undefined).
    pub normal: &'a [Vector],
    /// Classes from free-surface detection.
    pub class: &'a [SurfaceClass],
}

/// Projects δr by the free-surface rule for a particle of smallest eigenvalue λ, class c and unit
/// normal n (zero where no normal is defined).
///
/// Without a normal, a surface particle (λ ≤ 0.75) is not shifted, and a particle with λ > 0.75 keeps
/// its full shift (its neighbourhood is complete enough that the plain law is safe).
#[inline]
pub fn surface_treatment(dr: Vector, lambda: Real, class: SurfaceClass, n: Vector) -> Vector {
    if lambda < 0.4 {
        return Vector::zeros();
    }
    if lambda <= 0.75 || class != SurfaceClass::Interior {
        if n == Vector::zeros() {
            return if lambda > 0.75 { dr } else { Vector::zeros() };
        }
        return dr - n * n.dot(&dr);
    }
    dr
}

/// Removes the part of a shift that points into a solid: `wall` = Σ_{ghost j} ∇_i W_ij V_j points
/// from i towards the ghosts, and a particle is never shifted that way (the wall condition keeps
/// fluid Δx/2 clear of the surface; a choice: the spec's law has no wall treatment).
#[inline]
pub fn away_from_walls(dr: Vector, wall: Vector) -> Vector {
    let len = wall.norm();
    if len == 0.0 || !len.is_finite() {
        return dr;
    }
    let n = wall / len;
    let into = dr.dot(&n);
    if into > 0.0 {
        dr - n * into
    } else {
        dr
    }
}

/// The `particle_shifting` pass: writes δr̂_i into `shift` and returns (pairs, safeguard hits).
/// `fields` holds every particle's (x, y, m, ρ) ([`pack_shifting_fields`]). Entries j ≥
/// `shift.len()` are ghosts: they complete the support, and no shift points into them
/// ([`away_from_walls`]). Each row's pairs within the support are first compacted into `scratch`
/// ([`compact_within`]), then summed four at a time ([`super::lanes`]): the lanes' order then
/// depends on those pairs alone, not on when the list was built. Rows are in index order, fluid
/// first, so the wall sum runs over the row's tail.
#[allow(clippy::too_many_arguments)]
pub fn shift_displacements<M: Metric>(
    kernel: &WendlandC2,
    params: &ShiftingParams,
    dt: Real,
    dx: Real,
    metric: &M,
    list: &NeighbourList,
    fields: &[Record],
    surface: Option<SurfaceInputs<'_>>,
    shift: &mut [Vector],
    scratch: &mut SupportPairs,
) -> (u64, u64) {
    let h = kernel.h;
    let support2 = Lanes::splat(kernel.support() * kernel.support());
    let scale = params.coefficient * dt * params.u_max / h * (2.0 * h) * (2.0 * h);
    let n_fluid = shift.len();
    let w_dx = Lanes::splat(kernel.value(dx));
    let r_coeff = Lanes::splat(params.r);
    let limit = params.limit * dx;
    scratch.size_for(n_fluid, list.stride());
    shift
        .par_iter_mut()
        .zip(scratch.rows_mut())
        .enumerate()
        .with_min_len(256)
        .map(|(i, (out, row))| {
            let [xi, yi, _, rho_i] = fields[i];
            let ri = LaneVector::splat(Vector::new(xi, yi));
            let rho_i = Lanes::splat(rho_i);
            let pairs = compact_within(list.of(i), i, ri, fields, metric, support2, row.index);
            let within = &row.index[..pairs];
            let split = within.partition_point(|&j| (j as usize) < n_fluid);
            let mut sum = LaneVector::zeros();
            let mut wall = LaneVector::zeros();
            for (part, ghosts) in [(&within[..split], false), (&within[split..], true)] {
                for chunk in part.chunks(WIDTH) {
                    let j = chunk_indices(chunk, i);
                    let [x, y, m_j, rho_j] = gather_records(fields, j);
                    let r_ji = metric.delta_lanes(LaneVector { x, y }, ri);
                    let r = r_ji.norm_squared().sqrt();
                    let ratio = kernel.value_lanes(r) / w_dx;
                    let anti_clump = Lanes::ONE + r_coeff * integer_power_lanes(ratio, params.n);
                    let f = keep(valid(chunk.len()), kernel.neg_derivative_over_r_lanes(r));
                    sum += r_ji.scale(f * anti_clump * m_j / (rho_i + rho_j));
                    if ghosts {
                        wall += r_ji.scale(f * m_j / rho_j);
                    }
                }
            }
            let mut dr = sum.reduce_add() * (-scale);
            if let Some(s) = surface {
                dr = surface_treatment(dr, s.lambda[i], s.class[i], s.normal[i]);
            }
            dr = away_from_walls(dr, wall.reduce_add());
            let len = dr.norm();
            let mut hit = 0u64;
            if len > limit {
                dr *= limit / len;
                hit = 1;
            }
            *out = dr;
            (pairs as u64, hit)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// Packs (x, y, m, ρ) of every particle into `fields`, the records the shifting loop gathers.
pub fn pack_shifting_fields(fields: &mut Vec<Record>, pos: &[Vector], mass: &[Real], rho: &[Real]) {
    pack_records(fields, pos.len(), |k| [pos[k].x, pos[k].y, mass[k], rho[k]]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_power_matches_powi() {
        for n in 0..9 {
            let lanes = integer_power_lanes(Lanes::new([0.7, 0.3, 1.0, 0.0]), n).to_array();
            for (k, x) in [0.7f64, 0.3, 1.0, 0.0].into_iter().enumerate() {
                assert!((lanes[k] - x.powi(n)).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn surface_treatment_rules() {
        let dr = Vector::new(1.0, 1.0);
        let up = Vector::new(0.0, 1.0);
        assert_eq!(
            surface_treatment(dr, 0.3, SurfaceClass::Surface, up),
            Vector::zeros()
        );
        assert_eq!(
            surface_treatment(dr, 0.5, SurfaceClass::Surface, up),
            Vector::new(1.0, 0.0)
        );
        assert_eq!(
            surface_treatment(dr, 0.9, SurfaceClass::NearSurface, up),
            Vector::new(1.0, 0.0)
        );
        assert_eq!(surface_treatment(dr, 0.9, SurfaceClass::Interior, up), dr);
        let none = Vector::zeros();
        assert_eq!(
            surface_treatment(dr, 0.9, SurfaceClass::NearSurface, none),
            dr
        );
        assert_eq!(
            surface_treatment(dr, 0.6, SurfaceClass::Surface, none),
            none
        );
    }
}
