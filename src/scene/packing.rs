//! Fluid that starts conforming to the solids (ARCHITECTURE "Initial packing"): the lattice fluid
//! near a solid surface that falls between lattice rows leaves a gap of anything between Δx/2 and
//! 3Δx/2 to the body-fitted ghosts, so the first steps would be spent closing it, differently at
//! every placement. Before the run, the fluid particles near the solids are relaxed with the
//! solids frozen (a particle packing in the manner of Colagrossi et al. 2012, with the ghosts as
//! the wall): each takes steps down the gradient of its kernel sum,
//!
//!   Γ_i = Σ_j V_j W_ij (fluid V_j = Δx², ghosts their layout volumes),
//!   δr_i = −λ ∇Γ_i,   ∇Γ_i = Σ_j V_j ∇_i W_ij,   λ = κ / (Δx² · 5α/h²),
//!
//! where Δx² · 5α/h² is the stiffness of Γ_i against a small displacement of i alone from a
//! uniform lattice (−∇∇W(0) = 5α/h²), and κ = 0.4 < 1 keeps the simultaneous update stable.
//! Steps are capped at Δx/10 and the whole move at Δx; a particle keeps at least Δx/2 from every
//! solid surface. Relaxed are
//! the particles within [`BAND`] of a solid whose ghosts are off the fluid lattice (next to a
//! solid on the lattice, such as walls aligned with it, the fluid conforms as placed and is not
//! moved) and more than the support 2h from a free boundary of the fluid regions (a boundary
//! point neither by a solid nor on a periodic edge), whose support the packing would otherwise
//! pull outwards. An undulating body is packed as it lies at t = 0 (straight, its wave ramped
//! in), but for the band of [`BAND`] around the rear of a NACA profile thinner than Δx (from the
//! first midline ghost row past 0.3 c to the trailing edge, `body::ghost_layout::naca_thin_rear`),
//! where the fluid keeps its lattice: there the fluid on the two sides, which the solver keeps
//! apart (`sph::visibility`), would count in each other's kernel sums and push off the tail (by
//! up to 1.1 Δx at 20 per L, measured). Beside a section thinner than 2Δx the far side's fluid
//! still lies in the support (as in the solver's shifting), and the residual there stays about
//! half of its start (at the move's cap). The residual is max_i h |∇Γ_i| over the relaxed
//! particles (0 on a perfect lattice).

use serde::Serialize;

use crate::math::{Real, Vector};
use crate::sph::kernel::WendlandC2;
use crate::sph::neighbors::{Metric, NeighbourList, OpenMetric, PeriodicMetric, SearchBox};

/// Particles this close to a solid surface (in Δx) are relaxed: the kernel support (4Δx) and two
/// rows more, so that the seam with the untouched lattice lies outside the solid's reach.
pub const BAND: Real = 6.0;

/// Gain κ of the steps, against the single-particle stiffness.
const GAIN: Real = 0.4;

/// Largest step per iteration, in Δx.
const MAX_STEP: Real = 0.1;

/// Farthest a particle may move from its lattice point, in Δx: the packing closes gaps of at most
/// Δx, and a particle near a contact line cannot drift out of the fluid.
const MAX_MOVE: Real = 1.0;

/// Iterations at most.
pub const ITERATIONS: usize = 200;

/// The relaxation stops once the residual is below this; a lattice that starts below it already
/// conforms (walls on the lattice) and is left as it is.
const TOLERANCE: Real = 1e-3;

/// What the packing did.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PackingReport {
    /// Fluid particles relaxed.
    pub relaxed: usize,
    /// Iterations made.
    pub iterations: usize,
    /// max h |∇Γ_i| over the relaxed particles on the lattice, before the packing.
    pub residual_before: Real,
    /// The same after it.
    pub residual_after: Real,
    /// Largest distance a particle moved, in Δx.
    pub max_displacement: Real,
    /// The angle the fluid's lattice is turned by (rad; nonzero where it follows a turned wall
    /// enclosure, `scene::build`), 0 for the world lattice.
    pub lattice_angle: Real,
}

/// The solids as the packing sees them: ghosts with their volumes, and the signed distance to the
/// nearest solid surface (negative inside a solid).
pub struct FrozenSolids<'a> {
    /// Ghost positions.
    pub ghosts: &'a [Vector],
    /// Ghost volumes.
    pub volumes: &'a [Real],
    /// Signed distance of a point to the nearest solid surface.
    pub distance: &'a dyn Fn(Vector) -> Real,
}

/// Relaxes the particles of `pos` (fluid particles on the lattice) that `movable` flags (module
/// doc: near a solid, away from a free boundary); the others are held. Returns the report.
pub fn pack(
    pos: &mut [Vector],
    movable: &[bool],
    solids: &FrozenSolids<'_>,
    dx: Real,
    domain: SearchBox,
) -> PackingReport {
    if domain.periodic == [false, false] {
        pack_with(pos, movable, solids, dx, domain, &OpenMetric)
    } else {
        let metric = PeriodicMetric::new(domain.min, domain.max, domain.periodic);
        pack_with(pos, movable, solids, dx, domain, &metric)
    }
}

fn pack_with<M: Metric>(
    pos: &mut [Vector],
    movable: &[bool],
    solids: &FrozenSolids<'_>,
    dx: Real,
    mut domain: SearchBox,
    metric: &M,
) -> PackingReport {
    let mut report = PackingReport::default();
    let nf = pos.len();
    let movable: Vec<usize> = (0..nf).filter(|&i| movable[i]).collect();
    if movable.is_empty() || solids.ghosts.is_empty() {
        return report;
    }
    let kernel = WendlandC2::new(2.0 * dx);
    let stiffness = dx * dx * kernel.neg_derivative_over_r(0.0);
    let lambda = GAIN / stiffness;
    // On open axes the cells also cover the ghosts.
    for g in solids.ghosts {
        for k in 0..2 {
            if !domain.periodic[k] {
                domain.min[k] = domain.min[k].min(g[k] - dx);
                domain.max[k] = domain.max[k].max(g[k] + dx);
            }
        }
    }
    let Ok(mut list) = NeighbourList::new(kernel.support(), 0.5 * dx, &domain) else {
        return report;
    };
    list.size_for_spacing(dx);
    let mut all: Vec<Vector> = pos.iter().chain(solids.ghosts).copied().collect();
    let volume = |j: usize| {
        if j < nf {
            dx * dx
        } else {
            solids.volumes[j - nf]
        }
    };
    let start: Vec<Vector> = movable.iter().map(|&i| pos[i]).collect();
    let mut grad = vec![Vector::zeros(); movable.len()];
    let support2 = kernel.support() * kernel.support();
    let residual = |all: &[Vector], list: &NeighbourList, grad: &mut [Vector]| {
        let mut worst: Real = 0.0;
        for (g, &i) in grad.iter_mut().zip(&movable) {
            let mut sum = Vector::zeros();
            for &j in list.of(i) {
                let j = j as usize;
                if j == i {
                    continue;
                }
                let r_ij = metric.delta(all[i], all[j]);
                let r2 = r_ij.norm_squared();
                if r2 < support2 {
                    sum += kernel.gradient(r_ij, r2.sqrt()) * volume(j);
                }
            }
            *g = sum;
            worst = worst.max(kernel.h * sum.norm());
        }
        worst
    };
    list.build(&all, metric);
    report.residual_before = residual(&all, &list, &mut grad);
    report.residual_after = report.residual_before;
    if report.residual_before < TOLERANCE {
        return report;
    }
    report.relaxed = movable.len();
    let clearance = crate::body::shape::FLUID_CLEARANCE * dx;
    for it in 0..ITERATIONS {
        for (k, (g, &i)) in grad.iter().zip(&movable).enumerate() {
            let mut step = -lambda * g;
            let len = step.norm();
            if len > MAX_STEP * dx {
                step *= MAX_STEP * dx / len;
            }
            let mut x = all[i] + step;
            let moved = metric.delta(x, start[k]);
            if moved.norm() > MAX_MOVE * dx {
                x = start[k] + moved * (MAX_MOVE * dx / moved.norm());
            }
            // Keep Δx/2 from the solids: back out along the distance's gradient.
            let d = (solids.distance)(x);
            if d < clearance {
                let e = 1e-3 * dx;
                let n = Vector::new(
                    (solids.distance)(x + Vector::new(e, 0.0))
                        - (solids.distance)(x - Vector::new(e, 0.0)),
                    (solids.distance)(x + Vector::new(0.0, e))
                        - (solids.distance)(x - Vector::new(0.0, e)),
                );
                if n.norm() > 0.0 {
                    x += n.normalize() * (clearance - d);
                }
            }
            all[i] = metric.wrap(x);
        }
        report.iterations = it + 1;
        if !list.is_valid_for(&all, metric) {
            list.build(&all, metric);
        }
        report.residual_after = residual(&all, &list, &mut grad);
        if report.residual_after < TOLERANCE {
            break;
        }
    }
    for (k, &i) in movable.iter().enumerate() {
        report.max_displacement = report
            .max_displacement
            .max(metric.delta(all[i], start[k]).norm() / dx);
        pos[i] = all[i];
    }
    report
}
