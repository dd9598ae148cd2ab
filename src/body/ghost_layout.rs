//! Body-fitted ghost layouts (spec §7, ARCHITECTURE "Ghost layouts"): ghosts laid out in each
//! solid's own coordinates, in layers parallel to its surface at depths (m + ½)Δx, m = 0, 1, … down
//! to the ghost depth, spaced about Δx along the surface. The outermost layer lies Δx/2 inside the
//! surface and the fluid keeps Δx/2 outside it, so the fluid–ghost interface is the surface itself
//! at any angle and any placement on the fluid's lattice. Each ghost carries the volume of the
//! piece of its layer it stands for.
//!
//! The lattice layout ([`Shape::ghost_lattice`], [`Walls::ghost_lattice`]) instead thickens a
//! surface that falls between lattice rows by anything between 0 and Δx.

use super::shape::{naca_half_thickness, Shape, Walls};
use crate::math::{Real, Rotation, Vector, PI};

/// Ghosts of one solid at t = 0: world positions and the volume each stands for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ghosts {
    /// Positions.
    pub pos: Vec<Vector>,
    /// Volumes V_j (per unit depth).
    pub volume: Vec<Real>,
}

impl Ghosts {
    /// Ghosts of equal volume `volume` (the lattice layout: Δx²).
    pub fn uniform(pos: Vec<Vector>, volume: Real) -> Self {
        let volume = vec![volume; pos.len()];
        Self { pos, volume }
    }

    fn push(&mut self, p: Vector, v: Real) {
        self.pos.push(p);
        self.volume.push(v);
    }

    /// Number of ghosts.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Σ V_j.
    pub fn total_volume(&self) -> Real {
        self.volume.iter().sum()
    }
}

/// n = max(1, round(ℓ/Δx)) pieces of a length ℓ and their size ℓ/n (about Δx).
fn pieces(length: Real, dx: Real) -> (usize, Real) {
    let n = ((length / dx).round() as usize).max(1);
    (n, length / n as Real)
}

/// The ghost columns of a NACA profile of chord c: the chord positions s = (k + ½)Δx < c
/// ([`Shape::body_fitted_ghosts`]).
fn naca_columns(chord: Real, dx: Real) -> impl Iterator<Item = Real> {
    (0..(chord / dx).ceil() as usize)
        .map(move |k| (k as Real + 0.5) * dx)
        .take_while(move |s| *s < chord)
}

/// Whether a NACA column of half-thickness y_t is thinner than Δx and holds one midline ghost.
fn is_midline_column(y_t: Real, dx: Real) -> bool {
    y_t < 0.5 * dx
}

/// The rear of a NACA profile thinner than Δx, as the body-frame chord interval [s₀, c] from
/// the first midline column past 0.3 c ([`Shape::body_fitted_ghosts`]) to the trailing edge;
/// `None` for other shapes and for a profile thick enough to the trailing edge.
pub fn naca_thin_rear(shape: &Shape, dx: Real) -> Option<(Real, Real)> {
    let Shape::Naca {
        chord,
        thickness,
        closed_trailing_edge,
        ..
    } = shape
    else {
        return None;
    };
    naca_columns(*chord, dx)
        .find(|s| {
            *s > 0.3 * chord
                && is_midline_column(
                    naca_half_thickness(s / chord, *chord, *thickness, *closed_trailing_edge),
                    dx,
                )
        })
        .map(|start| (start, *chord))
}

impl Shape {
    /// Body-fitted ghosts of the shape placed at `position` with `angle`, no deeper than `depth`
    /// (module doc):
    ///
    /// * circle of radius R: rings r_m = R − (m + ½)Δx of n_m = max(1, round(2π r_m/Δx)) ghosts,
    ///   alternate rings turned by half a spacing; V = (2π r_m/n_m) Δx;
    /// * box 2a × 2b: its own lattice x_i = −a + (i + ½)s_x, y_k = −b + (k + ½)s_y with
    ///   s = 2a/round(2a/Δx), 2b/round(2b/Δx), the points within `depth` of the surface; every
    ///   side's rows lie s/2 inside it and the corners are filled by the lattice; V = s_x s_y;
    /// * polygon: per edge and depth d_m, the edge offset inward by d_m and trimmed at both ends
    ///   on the bisectors of its corners (a corner of interior angle θ trims d_m cot(θ/2), so the
    ///   trapezoids of neighbouring edges meet without gap or overlap; a reflex corner lengthens
    ///   them), of length L_m = ℓ − d_m (cot θ_a/2 + cot θ_b/2), cut into n = round(L_m/Δx)
    ///   ghosts at the piece centres; V = (L_m/n) Δx, the trapezoid's area L_m Δx shared out. A
    ///   ghost nearer to a non-adjacent edge than its own depth belongs to that edge's layers (thin
    ///   parts) and is left out; of two at the same depth, the lower edge keeps it;
    /// * NACA 00tt: columns s = (k + ½)Δx along the chord, rows η = ±(y_t(s) − (m + ½)Δx) while
    ///   η > 0, one midline ghost where y_t < Δx/2; V = Δx².
    pub fn body_fitted_ghosts(
        &self,
        dx: Real,
        position: Vector,
        angle: Real,
        depth: Real,
    ) -> Ghosts {
        let rot = Rotation::new(angle);
        let mut out = Ghosts::default();
        let mut put = |q: Vector, v: Real| out.push(position + rot.apply(q), v);
        match self {
            Shape::Circle { radius } => circle_rings(*radius, dx, depth, &mut put),
            Shape::Box { half } => box_layers(*half, dx, depth, &mut put),
            Shape::Polygon { vertices } => polygon_layers(vertices, dx, depth, &mut put),
            Shape::Naca {
                chord,
                thickness,
                closed_trailing_edge,
                ..
            } => {
                for s in naca_columns(*chord, dx) {
                    let y_t =
                        naca_half_thickness(s / chord, *chord, *thickness, *closed_trailing_edge);
                    // Each ghost stands for its layer of the column: Δx thick, but the
                    // innermost row (the next would cross the midline) also takes the strip
                    // down to the midline, so the rows tile the column's section (to the
                    // kernel-support depth) at any y_t / Δx. The one midline row of a rear
                    // thinner than Δx keeps Δx² (a choice: a wall one row thick; with its
                    // true 2 y_t Δx the fluid of the two sides closed in on the thin tail and
                    // tripped the density guard there, docs/swimming.md).
                    if is_midline_column(y_t, dx) {
                        put(Vector::new(s, 0.0), dx * dx);
                        continue;
                    }
                    let mut m = 0usize;
                    loop {
                        let below = (m as Real + 0.5) * dx;
                        let eta = y_t - below;
                        if eta <= 0.0 || below > depth {
                            break;
                        }
                        let layer = if eta - dx <= 0.0 {
                            y_t - m as Real * dx
                        } else {
                            dx
                        };
                        put(Vector::new(s, eta), layer * dx);
                        put(Vector::new(s, -eta), layer * dx);
                        m += 1;
                    }
                }
            }
        }
        out
    }
}

/// The rings of a disc (see [`Shape::body_fitted_ghosts`]) in its body frame.
fn circle_rings(radius: Real, dx: Real, depth: Real, put: &mut impl FnMut(Vector, Real)) {
    let mut m = 0usize;
    loop {
        let below = (m as Real + 0.5) * dx;
        let r = radius - below;
        if r <= 0.0 || below > depth {
            break;
        }
        let n = ((2.0 * PI * r / dx).round() as usize).max(1);
        let step = 2.0 * PI / n as Real;
        let start = if m % 2 == 1 { 0.5 * step } else { 0.0 };
        let v = r * step * dx;
        for k in 0..n {
            let theta = start + k as Real * step;
            put(r * Vector::new(theta.cos(), theta.sin()), v);
        }
        m += 1;
    }
}

/// The box's own lattice within `depth` of its surface (see [`Shape::body_fitted_ghosts`]).
fn box_layers(half: Vector, dx: Real, depth: Real, put: &mut impl FnMut(Vector, Real)) {
    let (nx, sx) = pieces(2.0 * half.x, dx);
    let (ny, sy) = pieces(2.0 * half.y, dx);
    for k in 0..ny {
        let y = -half.y + (k as Real + 0.5) * sy;
        for i in 0..nx {
            let x = -half.x + (i as Real + 0.5) * sx;
            let below = (half.x - x.abs()).min(half.y - y.abs());
            if below <= depth {
                put(Vector::new(x, y), sx * sy);
            }
        }
    }
}

/// Distance from `p` to the segment a–b.
pub(crate) fn segment_distance(p: Vector, a: Vector, b: Vector) -> Real {
    let e = b - a;
    let t = ((p - a).dot(&e) / e.norm_squared().max(Real::MIN_POSITIVE)).clamp(0.0, 1.0);
    (p - (a + t * e)).norm()
}

/// The inward-offset layers of a simple polygon (see [`Shape::body_fitted_ghosts`]).
fn polygon_layers(vertices: &[Vector], dx: Real, depth: Real, put: &mut impl FnMut(Vector, Real)) {
    let n = vertices.len();
    if n < 3 {
        return;
    }
    // Counter-clockwise order, so that the inward normal of an edge with tangent t is (−t_y, t_x).
    let signed_area: Real = (0..n)
        .map(|k| {
            let (p, q) = (vertices[k], vertices[(k + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    let v: Vec<Vector> = if signed_area >= 0.0 {
        vertices.to_vec()
    } else {
        vertices.iter().rev().copied().collect()
    };
    let tangent = |k: usize| (v[(k + 1) % n] - v[k]).normalize();
    // cot(θ/2) at each vertex from its turn τ (θ = π − τ): cot(θ/2) = tan(τ/2).
    let trim: Vec<Real> = (0..n)
        .map(|k| {
            let (t_in, t_out) = (tangent((k + n - 1) % n), tangent(k));
            let turn = (t_in.x * t_out.y - t_in.y * t_out.x).atan2(t_in.dot(&t_out));
            (0.5 * turn).tan()
        })
        .collect();
    let mut m = 0usize;
    loop {
        let d = (m as Real + 0.5) * dx;
        if d > depth {
            break;
        }
        let mut any = false;
        for k in 0..n {
            let (a, b) = (v[k], v[(k + 1) % n]);
            let t = tangent(k);
            let normal = Vector::new(-t.y, t.x);
            let length = (b - a).norm() - d * (trim[k] + trim[(k + 1) % n]);
            if length <= 0.0 {
                continue;
            }
            let start = a + d * normal + d * trim[k] * t;
            let (count, step) = pieces(length, dx);
            for i in 0..count {
                let p = start + (i as Real + 0.5) * step * t;
                let taken = (0..n).any(|e| {
                    if e == k || e == (k + 1) % n || (e + 1) % n == k {
                        return false;
                    }
                    let gap = segment_distance(p, v[e], v[(e + 1) % n]) - d;
                    gap < -1e-9 * dx || (gap.abs() <= 1e-9 * dx && e < k)
                });
                if !taken {
                    put(p, step * dx);
                    any = true;
                }
            }
        }
        if !any {
            break;
        }
        m += 1;
    }
}

impl Walls {
    /// Body-fitted ghosts of the enclosure (module doc): the lattice of the fluid box's own frame,
    /// x_i = min_x + (i + ½)s_x, y_k = min_y + (k + ½)s_y with s = W/round(W/Δx), H/round(H/Δx),
    /// turned by the walls' angle about the box's centre, at the points in the walls (`depth`
    /// thick) and their filled corners; V = s_x s_y. Walls on the lattice with W and H multiples of
    /// Δx get the lattice layout's points.
    pub fn body_fitted_ghosts(&self, dx: Real, depth: Real) -> Ghosts {
        let size = self.max - self.min;
        let (nx, sx) = pieces(size.x, dx);
        let (ny, sy) = pieces(size.y, dx);
        let (kx, ky) = ((depth / sx).ceil() as i64, (depth / sy).ceil() as i64);
        let (lo, hi) = self.outer(depth);
        let mut out = Ghosts::default();
        for k in -ky..ny as i64 + ky {
            for i in -kx..nx as i64 + kx {
                let q = self.min + Vector::new((i as Real + 0.5) * sx, (k as Real + 0.5) * sy);
                let inside_outer = q.x > lo.x && q.x < hi.x && q.y > lo.y && q.y < hi.y;
                if inside_outer && self.frame_clearance(q) < 0.0 {
                    out.push(self.to_world(q), sx * sy);
                }
            }
        }
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Whether two point sets are the same up to order (within `tol`).
    fn same_points(a: &[Vector], b: &[Vector], tol: Real) -> bool {
        a.len() == b.len() && a.iter().all(|p| b.iter().any(|q| (p - q).norm() < tol))
    }

    /// The thin rear starts at the first midline column past the thickest section, and from
    /// there to the trailing edge every column is a midline row; only NACA profiles have one.
    #[test]
    fn the_thin_rear_starts_at_the_first_midline_column() {
        for (dx, t) in [(0.05, 0.12), (1.0 / 30.0, 0.12), (0.025, 0.12), (0.05, 0.2)] {
            let foil = Shape::naca(1.0, t, false, 200);
            let ghosts = foil.body_fitted_ghosts(dx, Vector::zeros(), 0.0, 4.0 * dx);
            let (start, end) = naca_thin_rear(&foil, dx).unwrap();
            assert_eq!(end, 1.0);
            let midline: Vec<Real> = ghosts
                .pos
                .iter()
                .filter(|g| g.y == 0.0 && g.x > 0.3)
                .map(|g| g.x)
                .collect();
            let first = midline.iter().copied().fold(Real::INFINITY, Real::min);
            assert!(
                (first - start).abs() < 1e-12,
                "dx {dx}: {first} against {start}"
            );
            let behind = ghosts.pos.iter().filter(|g| g.x >= start - 1e-12);
            assert!(behind.clone().all(|g| g.y == 0.0), "dx {dx}");
            assert_eq!(behind.count(), midline.len());
        }
        assert_eq!(naca_thin_rear(&Shape::Circle { radius: 0.5 }, 0.05), None);
    }

    /// The NACA layout: the outermost ghost of each column lies Δx/2 inside the surface, the
    /// rear thinner than Δx has one ghost per column on the midline, and the set moves rigidly with
    /// the body (no dependence on the fluid's lattice).
    #[test]
    fn body_fitted_naca_ghosts_conform_to_the_surface() {
        let (chord, t, dx) = (1.0, 0.12, 0.05);
        let foil = Shape::naca(chord, t, false, 200);
        let ghosts = foil.body_fitted_ghosts(dx, Vector::zeros(), 0.0, 4.0 * dx);
        let columns = (chord / dx).round() as usize;
        for k in 0..columns {
            let s = (k as Real + 0.5) * dx;
            let y_t = naca_half_thickness(s / chord, chord, t, false);
            let col: Vec<&Vector> = ghosts
                .pos
                .iter()
                .filter(|g| (g.x - s).abs() < 1e-12)
                .collect();
            let top = col.iter().map(|g| g.y).fold(Real::NEG_INFINITY, Real::max);
            if y_t < 0.5 * dx {
                assert_eq!(col.len(), 1, "column {k}");
                assert_eq!(top, 0.0);
            } else {
                assert!((top - (y_t - 0.5 * dx)).abs() < 1e-12, "column {k}: {top}");
                assert!(col.iter().all(|g| g.y.abs() > 0.0 && g.y.abs() <= y_t));
            }
        }
        // The volumes tile each column's section (the whole of it: 4Δx is deeper than y_t),
        // but a column thinner than Δx, whose one ghost keeps Δx².
        let mut tiled = 0;
        for k in 0..columns {
            let s = (k as Real + 0.5) * dx;
            let y_t = naca_half_thickness(s / chord, chord, t, false);
            let expected = if y_t < 0.5 * dx {
                dx * dx
            } else {
                tiled += 1;
                2.0 * y_t * dx
            };
            let v: Real = ghosts
                .pos
                .iter()
                .zip(&ghosts.volume)
                .filter(|(g, _)| (g.x - s).abs() < 1e-12)
                .map(|(_, v)| v)
                .sum();
            assert!(
                (v - expected).abs() < 1e-14,
                "column {k}: {v} against {expected}"
            );
        }
        assert!(tiled > columns / 2, "{tiled} of {columns} columns tiled");
        let shift = Vector::new(0.3217, -0.0411);
        let moved = foil.body_fitted_ghosts(dx, shift, 0.0, 4.0 * dx);
        assert_eq!(moved.len(), ghosts.len());
        for (a, b) in ghosts.pos.iter().zip(&moved.pos) {
            assert!((b - a - shift).norm() < 1e-12);
        }
    }

    /// A disc's rings: the outermost Δx/2 inside the surface, the rings Δx apart down to the
    /// depth, neighbours on a ring about Δx apart, the volumes sum to the annulus they stand for,
    /// and the set moves and turns rigidly with the body.
    #[test]
    fn body_fitted_circle_ghosts_lie_on_rings_inside_the_surface() {
        let (radius, dx, depth) = (0.5, 0.1, 0.4);
        let disc = Shape::Circle { radius };
        let g = disc.body_fitted_ghosts(dx, Vector::zeros(), 0.0, depth);
        let mut rings: Vec<(Real, usize)> = Vec::new();
        for p in &g.pos {
            let r = p.norm();
            match rings.iter_mut().find(|(q, _)| (q - r).abs() < 1e-9) {
                Some(ring) => ring.1 += 1,
                None => rings.push((r, 1)),
            }
        }
        rings.sort_by(|a, b| b.0.total_cmp(&a.0));
        let radii: Vec<Real> = rings.iter().map(|r| r.0).collect();
        let expect = [0.45, 0.35, 0.25, 0.15];
        assert_eq!(radii.len(), expect.len(), "{radii:?}");
        for ((r, n), e) in rings.iter().zip(expect) {
            assert!((r - e).abs() < 1e-12, "{r} vs {e}");
            let spacing = 2.0 * PI * r / *n as Real;
            assert!(
                (spacing / dx - 1.0).abs() < 0.06,
                "ring {r}: spacing {spacing}"
            );
        }
        // The volumes tile the annulus R − depth ... R exactly (each ring's strip is 2π r Δx).
        let annulus = PI * (radius * radius - (radius - depth).powi(2));
        assert!((g.total_volume() / annulus - 1.0).abs() < 1e-12);
        let (shift, turn) = (Vector::new(0.0317, -0.0123), 0.3);
        let moved = disc.body_fitted_ghosts(dx, shift, turn, depth);
        let rot = Rotation::new(turn);
        for (a, b) in g.pos.iter().zip(&moved.pos) {
            assert!((b - (shift + rot.apply(*a))).norm() < 1e-12);
        }
    }

    /// A box's own lattice: every side's outer row s/2 inside it, the corners filled once (the
    /// volumes tile the band of the given depth exactly), the spacing within Δx/2n of Δx, and it
    /// turns with the body; the same box as a polygon gets a layout of the same volume, no ghost
    /// outside the solid and none closer than Δx/2 to another.
    #[test]
    fn body_fitted_box_and_polygon_ghosts_fill_the_band_once() {
        let (dx, depth) = (0.1, 0.4);
        let half = Vector::new(0.53, 0.27);
        let bx = Shape::Box { half };
        let g = bx.body_fitted_ghosts(dx, Vector::zeros(), 0.0, depth);
        let (sx, sy) = (1.06 / 11.0, 0.54 / 5.0);
        // The whole box (its half-height is less than the depth).
        assert_eq!(g.len(), 11 * 5);
        let outer_x = g
            .pos
            .iter()
            .map(|p| p.x)
            .fold(Real::NEG_INFINITY, Real::max);
        let outer_y = g
            .pos
            .iter()
            .map(|p| p.y)
            .fold(Real::NEG_INFINITY, Real::max);
        assert!((outer_x - (half.x - 0.5 * sx)).abs() < 1e-12);
        assert!((outer_y - (half.y - 0.5 * sy)).abs() < 1e-12);
        assert!((g.total_volume() - bx.area()).abs() < 1e-12);
        let turn = 0.7;
        let rot = Rotation::new(turn);
        let p0 = Vector::new(0.21, -0.4);
        let t = bx.body_fitted_ghosts(dx, p0, turn, depth);
        for (a, b) in g.pos.iter().zip(&t.pos) {
            assert!((b - (p0 + rot.apply(*a))).norm() < 1e-12);
        }
        // A deep box: only the band is filled; its volume is the band's area.
        let big = Shape::Box {
            half: Vector::new(1.0, 0.8),
        };
        let band = big.body_fitted_ghosts(dx, Vector::zeros(), 0.0, depth);
        let band_area = 2.0 * 1.6 - (2.0 - 2.0 * depth) * (1.6 - 2.0 * depth);
        assert!((band.total_volume() - band_area).abs() < 1e-9);
        // The same box as a polygon, and a triangle and an L (a reflex corner).
        let polys = [
            vec![
                Vector::new(-1.0, -0.8),
                Vector::new(1.0, -0.8),
                Vector::new(1.0, 0.8),
                Vector::new(-1.0, 0.8),
            ],
            vec![
                Vector::new(0.0, 0.0),
                Vector::new(2.0, 0.0),
                Vector::new(0.4, 1.5),
            ],
            vec![
                Vector::new(0.0, 0.0),
                Vector::new(2.0, 0.0),
                Vector::new(2.0, 0.8),
                Vector::new(0.8, 0.8),
                Vector::new(0.8, 2.0),
                Vector::new(0.0, 2.0),
            ],
        ];
        for (k, vertices) in polys.into_iter().enumerate() {
            let shape = Shape::Polygon {
                vertices: vertices.clone(),
            };
            let g = shape.body_fitted_ghosts(dx, Vector::zeros(), 0.0, depth);
            // The band of the given depth inside the polygon, by a fine sampling.
            let (c, h) = shape.bounds();
            let fine = 0.004;
            let (mut band, mut y) = (0.0, c.y - h.y);
            while y < c.y + h.y {
                let mut x = c.x - h.x;
                while x < c.x + h.x {
                    let d = shape.signed_distance(Vector::new(x, y));
                    if d < 0.0 && d >= -depth {
                        band += fine * fine;
                    }
                    x += fine;
                }
                y += fine;
            }
            let v = g.total_volume();
            assert!((v / band - 1.0).abs() < 0.03, "polygon {k}: {v} vs {band}");
            // No ghost outside the solid; none on top of another (the tips of an acute corner's
            // trapezoids bring two within Δx sin(θ/2) of each other: 0.37 Δx at 43°).
            for (i, p) in g.pos.iter().enumerate() {
                assert!(
                    shape.signed_distance(*p) < 0.0,
                    "polygon {k}: {p:?} outside"
                );
                for q in &g.pos[..i] {
                    assert!((p - q).norm() > 0.3 * dx, "polygon {k}: {p:?} beside {q:?}");
                }
            }
            // The box's trapezoids tile its band exactly.
            if k == 0 {
                assert!((v - band_area).abs() < 1e-9, "{v} vs {band_area}");
            }
            // Either orientation gives the same layout.
            let reversed = Shape::Polygon {
                vertices: vertices.into_iter().rev().collect(),
            };
            let r = reversed.body_fitted_ghosts(dx, Vector::zeros(), 0.0, depth);
            assert!(same_points(&g.pos, &r.pos, 1e-9), "polygon {k}");
        }
    }

    /// Walls: on the lattice (sides multiples of Δx, aligned) the layout is the lattice layout's;
    /// turned by an angle, each wall's rows lie (k + ½)s beyond it in the walls' own frame and the
    /// set is the turned one.
    #[test]
    fn body_fitted_walls_match_the_lattice_when_aligned_and_turn_with_the_tank() {
        let dx = 0.1;
        let depth = 0.4;
        let w = Walls {
            min: Vector::new(0.0, 0.0),
            max: Vector::new(2.0, 1.5),
            sides: [true, true, true, false],
            angle: 0.0,
        };
        let lattice = w.ghost_lattice(dx, Vector::zeros(), depth);
        let fitted = w.body_fitted_ghosts(dx, depth);
        assert!(same_points(&lattice, &fitted.pos, 1e-9));
        assert!(fitted.volume.iter().all(|v| (v - dx * dx).abs() < 1e-15));
        let turn = PI / 6.0;
        let tilted = Walls { angle: turn, ..w };
        let t = tilted.body_fitted_ghosts(dx, depth);
        assert_eq!(t.len(), fitted.len());
        let c = 0.5 * (w.min + w.max);
        let rot = Rotation::new(turn);
        for (a, b) in fitted.pos.iter().zip(&t.pos) {
            assert!((b - (c + rot.apply(a - c))).norm() < 1e-12);
            assert!(tilted.clearance(*b) < 0.0);
        }
        // Not a multiple of Δx: the rows are s/2 beyond each wall.
        let odd = Walls {
            max: Vector::new(2.03, 1.5),
            ..w
        };
        let o = odd.body_fitted_ghosts(dx, depth);
        let s = 2.03 / 20.0;
        let right = o
            .pos
            .iter()
            .filter(|p| p.x > 2.03 && p.y > 0.0)
            .map(|p| p.x)
            .fold(Real::INFINITY, Real::min);
        assert!((right - (2.03 + 0.5 * s)).abs() < 1e-12, "{right}");
    }
}
