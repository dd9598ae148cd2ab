//! Solid shapes in their body frame (spec §7, §10): circle, box, polygon and NACA 4-digit symmetric
//! profile, with the signed distance that places fluid and ghost particles, and the area, centroid
//! and second moment of area that give a rigid body's mass and inertia (spec §9).
//!
//! Body frame: the shape's reference point is the origin. A NACA profile has its leading edge at the
//! origin and its chord along +x.

use crate::math::{Real, Rotation, Vector, PI};

/// The fluid keeps this far from a solid's surface, in units of Δx (spec §7: Δx/2); the lattice
/// points closer than that (outside the solid) are ghosts.
pub const FLUID_CLEARANCE: Real = 0.5 * (1.0 - 1e-9);

/// A solid's outline in its body frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A disc of this radius centred at the origin.
    Circle {
        /// Radius.
        radius: Real,
    },
    /// An axis-aligned rectangle centred at the origin.
    Box {
        /// Half of the width (x) and of the height (y).
        half: Vector,
    },
    /// A simple polygon (vertices in order, either orientation, not self-intersecting).
    Polygon {
        /// The vertices.
        vertices: Vec<Vector>,
    },
    /// A symmetric NACA 00tt profile (spec §10) as a polygon through its surface points.
    Naca {
        /// Chord c.
        chord: Real,
        /// Thickness ratio t (0.12 for NACA0012).
        thickness: Real,
        /// Closed trailing edge (last coefficient −0.1036 instead of −0.1015).
        closed_trailing_edge: bool,
        /// The outline, from the trailing edge over the upper side to the leading edge and back.
        outline: Vec<Vector>,
    },
}

/// Half-thickness of a NACA 00tt profile at ξ = x/c (spec §10):
/// y_t = 5 t c [0.2969 √ξ − 0.1260 ξ − 0.3516 ξ² + 0.2843 ξ³ − a₄ ξ⁴], a₄ = 0.1015 (0.1036 closed).
pub fn naca_half_thickness(xi: Real, chord: Real, thickness: Real, closed: bool) -> Real {
    let xi = xi.clamp(0.0, 1.0);
    let a4 = if closed { 0.1036 } else { 0.1015 };
    5.0 * thickness
        * chord
        * (0.2969 * xi.sqrt() - 0.1260 * xi - 0.3516 * xi * xi + 0.2843 * xi.powi(3)
            - a4 * xi.powi(4))
}

impl Shape {
    /// A NACA 00tt profile with `points` surface points per side, cosine-spaced along the chord (dense
    /// at both edges).
    pub fn naca(chord: Real, thickness: Real, closed_trailing_edge: bool, points: usize) -> Self {
        let n = points.max(8);
        let xi = |k: usize| 0.5 * (1.0 - (PI * k as Real / n as Real).cos());
        let y = |x: Real| naca_half_thickness(x, chord, thickness, closed_trailing_edge);
        let mut outline = Vec::with_capacity(2 * n);
        // Upper side from the trailing edge (k = n) to the leading edge (k = 0), then the lower side.
        for k in (0..=n).rev() {
            let x = xi(k);
            outline.push(Vector::new(x * chord, y(x)));
        }
        for k in 1..n {
            let x = xi(k);
            outline.push(Vector::new(x * chord, -y(x)));
        }
        Shape::Naca {
            chord,
            thickness,
            closed_trailing_edge,
            outline,
        }
    }

    /// The polygon of a polygonal shape (polygon or NACA outline).
    fn polygon(&self) -> Option<&[Vector]> {
        match self {
            Shape::Polygon { vertices } => Some(vertices),
            Shape::Naca { outline, .. } => Some(outline),
            _ => None,
        }
    }

    /// The closed outline in the body frame, first point repeated last: a circle by segments
    /// about `spacing` long (at least 32), the box's corners, the polygon's vertices, the NACA
    /// profile's surface points.
    pub fn outline(&self, spacing: Real) -> Vec<Vector> {
        let mut points = match self {
            Shape::Circle { radius } => {
                let n = ((2.0 * PI * radius / spacing.max(Real::MIN_POSITIVE)).ceil() as usize)
                    .clamp(32, 4096);
                (0..n)
                    .map(|k| {
                        let a = 2.0 * PI * k as Real / n as Real;
                        Vector::new(radius * a.cos(), radius * a.sin())
                    })
                    .collect()
            }
            Shape::Box { half } => vec![
                Vector::new(-half.x, -half.y),
                Vector::new(half.x, -half.y),
                Vector::new(half.x, half.y),
                Vector::new(-half.x, half.y),
            ],
            Shape::Polygon { vertices } => vertices.clone(),
            Shape::Naca { outline, .. } => outline.clone(),
        };
        if let Some(&first) = points.first() {
            points.push(first);
        }
        points
    }

    /// Signed distance from `p` (body frame) to the outline: negative inside, positive outside.
    pub fn signed_distance(&self, p: Vector) -> Real {
        match self {
            Shape::Circle { radius } => p.norm() - radius,
            Shape::Box { half } => {
                let q = Vector::new(p.x.abs() - half.x, p.y.abs() - half.y);
                let outside = Vector::new(q.x.max(0.0), q.y.max(0.0)).norm();
                outside + q.x.max(q.y).min(0.0)
            }
            Shape::Polygon { vertices }
            | Shape::Naca {
                outline: vertices, ..
            } => polygon_signed_distance(vertices, p),
        }
    }

    /// Whether `p` (body frame) is inside the solid.
    pub fn contains(&self, p: Vector) -> bool {
        self.signed_distance(p) < 0.0
    }

    /// Area A (per unit depth, the volume of the 2D solid).
    pub fn area(&self) -> Real {
        match self {
            Shape::Circle { radius } => PI * radius * radius,
            Shape::Box { half } => 4.0 * half.x * half.y,
            _ => self
                .polygon()
                .map(|v| polygon_moments(v).0.abs())
                .unwrap_or(0.0),
        }
    }

    /// Centroid (body frame).
    pub fn centroid(&self) -> Vector {
        match self {
            Shape::Circle { .. } | Shape::Box { .. } => Vector::zeros(),
            _ => self
                .polygon()
                .map(|v| polygon_moments(v).1)
                .unwrap_or_else(Vector::zeros),
        }
    }

    /// Polar second moment of area about the centroid, J = ∫(x² + y²) dA; a uniform body of density ρ
    /// has moment of inertia I = ρ J (spec §9).
    pub fn polar_moment(&self) -> Real {
        match self {
            Shape::Circle { radius } => 0.5 * PI * radius.powi(4),
            Shape::Box { half } => {
                let (w, h) = (2.0 * half.x, 2.0 * half.y);
                w * h * (w * w + h * h) / 12.0
            }
            _ => self.polygon().map(|v| polygon_moments(v).2).unwrap_or(0.0),
        }
    }

    /// Half the size of an axis-aligned box around the shape, and its centre (body frame).
    pub fn bounds(&self) -> (Vector, Vector) {
        match self {
            Shape::Circle { radius } => (Vector::zeros(), Vector::new(*radius, *radius)),
            Shape::Box { half } => (Vector::zeros(), *half),
            _ => {
                let v = self.polygon().unwrap_or(&[]);
                let lo = v
                    .iter()
                    .fold(Vector::repeat(Real::INFINITY), |a, p| a.inf(p));
                let hi = v
                    .iter()
                    .fold(Vector::repeat(Real::NEG_INFINITY), |a, p| a.sup(p));
                (0.5 * (lo + hi), 0.5 * (hi - lo))
            }
        }
    }

    /// Ghost positions (spec §7): the points of the lattice (i + ½)Δx + `origin` that lie inside the
    /// solid placed at `position` with `angle`, no deeper than `depth` below its surface (use a depth
    /// of at least the support radius 2h; an infinite depth fills the whole interior), and the
    /// lattice points less than [`FLUID_CLEARANCE`]·Δx outside it, which the fluid does not take:
    /// a curved surface would otherwise leave holes in the support (9 % of it next to a disc of
    /// radius 6Δx, measured).
    pub fn ghost_lattice(
        &self,
        dx: Real,
        origin: Vector,
        position: Vector,
        angle: Real,
        depth: Real,
    ) -> Vec<Vector> {
        let rot = Rotation::new(angle);
        let to_body = |p: Vector| rot.apply_inverse(p - position);
        let to_world = |q: Vector| position + rot.apply(q);
        let (centre, half) = self.bounds();
        let reach = half.norm();
        let mid = to_world(centre);
        let i0 = ((mid.x - reach - origin.x) / dx - 0.5).floor() as i64;
        let i1 = ((mid.x + reach - origin.x) / dx + 0.5).ceil() as i64;
        let j0 = ((mid.y - reach - origin.y) / dx - 0.5).floor() as i64;
        let j1 = ((mid.y + reach - origin.y) / dx + 0.5).ceil() as i64;
        let mut out = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = origin + Vector::new((i as Real + 0.5) * dx, (j as Real + 0.5) * dx);
                let d = self.signed_distance(to_body(p));
                if d < FLUID_CLEARANCE * dx && d >= -depth {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// Signed distance to a simple polygon: the distance to the nearest edge, negative inside (even–odd
/// crossing rule).
fn polygon_signed_distance(v: &[Vector], p: Vector) -> Real {
    let n = v.len();
    if n < 3 {
        return Real::INFINITY;
    }
    let mut best = Real::INFINITY;
    let mut inside = false;
    for k in 0..n {
        let a = v[k];
        let b = v[(k + 1) % n];
        let e = b - a;
        let t = ((p - a).dot(&e) / e.norm_squared().max(Real::MIN_POSITIVE)).clamp(0.0, 1.0);
        best = best.min((p - (a + t * e)).norm());
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * e.x {
            inside = !inside;
        }
    }
    if inside {
        -best
    } else {
        best
    }
}

/// The area of the polygon `v` (vertices in order, either sense; the shoelace formula of
/// [`polygon_moments`]).
pub fn polygon_area(v: &[Vector]) -> Real {
    polygon_moments(v).0.abs()
}

/// Signed area, centroid and polar second moment about the centroid of a simple polygon (Green's
/// theorem; the signs follow the orientation, the moment is returned positive).
fn polygon_moments(v: &[Vector]) -> (Real, Vector, Real) {
    let n = v.len();
    let (mut a2, mut cx, mut cy, mut ixx, mut iyy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..n {
        let p = v[k];
        let q = v[(k + 1) % n];
        let cross = p.x * q.y - q.x * p.y;
        a2 += cross;
        cx += (p.x + q.x) * cross;
        cy += (p.y + q.y) * cross;
        ixx += (p.y * p.y + p.y * q.y + q.y * q.y) * cross;
        iyy += (p.x * p.x + p.x * q.x + q.x * q.x) * cross;
    }
    let area = 0.5 * a2;
    if area == 0.0 {
        return (0.0, Vector::zeros(), 0.0);
    }
    let c = Vector::new(cx / (6.0 * area), cy / (6.0 * area));
    // Moments about the origin, then moved to the centroid (parallel-axis theorem).
    let j_origin = (ixx + iyy) / 12.0;
    let j = j_origin.abs() - area.abs() * c.norm_squared();
    (area, c, j)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn square(side: Real) -> Shape {
        let h = 0.5 * side;
        Shape::Polygon {
            vertices: vec![
                Vector::new(-h, -h),
                Vector::new(h, -h),
                Vector::new(h, h),
                Vector::new(-h, h),
            ],
        }
    }

    #[test]
    fn naca0012_area_and_thickness() {
        // ∫ 2 y_t dξ = 10 t (0.2969·2/3 − 0.1260/2 − 0.3516/3 + 0.2843/4 − 0.1015/5) c² = 0.685 08 t c².
        let exact = 10.0
            * 0.12
            * (0.2969 * 2.0 / 3.0 - 0.1260 / 2.0 - 0.3516 / 3.0 + 0.2843 / 4.0 - 0.1015 / 5.0);
        let foil = Shape::naca(1.0, 0.12, false, 400);
        assert!(
            (foil.area() - exact).abs() < 1e-4 * exact,
            "{}",
            foil.area()
        );
        // Maximum thickness 0.12 c near 30 % chord.
        let ymax = (0..=1000)
            .map(|k| naca_half_thickness(k as Real / 1000.0, 1.0, 0.12, false))
            .fold(0.0, Real::max);
        assert!((2.0 * ymax - 0.12).abs() < 2e-4, "{ymax}");
        assert!(naca_half_thickness(1.0, 1.0, 0.12, true).abs() < 1e-15);
        assert!(foil.contains(Vector::new(0.3, 0.0)));
        assert!(!foil.contains(Vector::new(0.3, 0.07)));
        assert!(!foil.contains(Vector::new(-0.01, 0.0)));
        let c = foil.centroid();
        assert!(c.y.abs() < 1e-9 && c.x > 0.35 && c.x < 0.45, "{c:?}");
    }

    #[test]
    fn analytic_and_polygon_moments_agree() {
        let b = Shape::Box {
            half: Vector::new(0.5, 0.5),
        };
        let p = square(1.0);
        assert!((b.area() - p.area()).abs() < 1e-14);
        assert!((b.polar_moment() - p.polar_moment()).abs() < 1e-14);
        assert!((p.polar_moment() - 1.0 / 6.0).abs() < 1e-14);
        // A shifted polygon: same moment about its own centroid.
        let shifted = Shape::Polygon {
            vertices: match &p {
                Shape::Polygon { vertices } => vertices
                    .iter()
                    .map(|v| v + Vector::new(3.0, -2.0))
                    .collect(),
                _ => unreachable!(),
            },
        };
        assert!((shifted.polar_moment() - 1.0 / 6.0).abs() < 1e-12);
        assert!((shifted.centroid() - Vector::new(3.0, -2.0)).norm() < 1e-12);
        // A fine regular polygon approaches the disc.
        let n = 2000;
        let ring: Vec<Vector> = (0..n)
            .map(|k| {
                let a = 2.0 * PI * k as Real / n as Real;
                Vector::new(a.cos(), a.sin())
            })
            .collect();
        let disc = Shape::Circle { radius: 1.0 };
        let poly = Shape::Polygon { vertices: ring };
        assert!((poly.area() - disc.area()).abs() < 1e-5);
        assert!((poly.polar_moment() - disc.polar_moment()).abs() < 1e-5);
    }

    #[test]
    fn signed_distances() {
        let b = Shape::Box {
            half: Vector::new(1.0, 0.5),
        };
        assert!((b.signed_distance(Vector::new(0.0, 0.0)) + 0.5).abs() < 1e-15);
        assert!((b.signed_distance(Vector::new(2.0, 0.0)) - 1.0).abs() < 1e-15);
        assert!((b.signed_distance(Vector::new(2.0, 1.5)) - 2.0_f64.sqrt()).abs() < 1e-15);
        let sq = square(1.0);
        let bx = Shape::Box {
            half: Vector::new(0.5, 0.5),
        };
        for p in [
            Vector::new(0.1, 0.2),
            Vector::new(0.7, -0.1),
            Vector::new(-0.9, 0.9),
            Vector::new(0.0, -0.45),
        ] {
            assert!(
                (sq.signed_distance(p) - bx.signed_distance(p)).abs() < 1e-14,
                "{p:?}"
            );
        }
        let c = Shape::Circle { radius: 2.0 };
        assert!((c.signed_distance(Vector::new(3.0, 4.0)) - 3.0).abs() < 1e-15);
    }

    #[test]
    fn ghost_lattice_covers_the_support_of_every_nearby_fluid_point() {
        // For every lattice point outside the solid by at least Δx/2 (a fluid site), every lattice point
        // inside the solid within 2h of it must be a ghost when the depth is 2h.
        let dx = 0.05;
        let h = 2.0 * dx;
        let origin = Vector::new(-2.0, -2.0);
        for (shape, pos, angle) in [
            (Shape::Circle { radius: 0.5 }, Vector::new(0.03, -0.01), 0.0),
            (
                Shape::Box {
                    half: Vector::new(0.6, 0.3),
                },
                Vector::new(0.0, 0.0),
                0.3,
            ),
            (
                Shape::naca(1.0, 0.12, false, 200),
                Vector::new(-0.5, 0.0),
                -0.2,
            ),
        ] {
            let ghosts = shape.ghost_lattice(dx, origin, pos, angle, 2.0 * h);
            let all = shape.ghost_lattice(dx, origin, pos, angle, Real::INFINITY);
            assert!(!ghosts.is_empty() && ghosts.len() <= all.len());
            let (c, s) = (angle.cos(), angle.sin());
            let body = |p: Vector| {
                let d = p - pos;
                Vector::new(c * d.x + s * d.y, -s * d.x + c * d.y)
            };
            let key = |p: &Vector| ((p.x / dx).floor() as i64, (p.y / dx).floor() as i64);
            let ghost_set: std::collections::HashSet<_> = ghosts.iter().map(key).collect();
            for j in 0..80 {
                for i in 0..80 {
                    let p = origin + Vector::new((i as Real + 0.5) * dx, (j as Real + 0.5) * dx);
                    if shape.signed_distance(body(p)) < 0.5 * dx {
                        continue;
                    }
                    for q in &all {
                        if (q - p).norm() < 2.0 * h {
                            assert!(
                                ghost_set.contains(&key(q)),
                                "{shape:?}: {q:?} missing near {p:?}"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// A rectangular enclosure of walls around the fluid box [min, max]: each side present or not
/// (an open-top tank has left, right and bottom; a channel bottom and top). The walls are as thick
/// as the ghost depth and meet at filled corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walls {
    /// Lower corner of the fluid box.
    pub min: Vector,
    /// Upper corner of the fluid box.
    pub max: Vector,
    /// Which walls exist: left, right, bottom, top.
    pub sides: [bool; 4],
    /// The enclosure is turned by this angle (rad, counter-clockwise) about the box's centre.
    pub angle: Real,
}

impl Walls {
    /// How far `p` (world) is inside the fluid box from the nearest present wall (negative beyond
    /// a wall).
    pub fn clearance(&self, p: Vector) -> Real {
        self.frame_clearance(self.to_frame(p))
    }

    /// A world point in the enclosure's own frame (the box [min, max] before it was turned).
    pub fn to_frame(&self, p: Vector) -> Vector {
        if self.angle == 0.0 {
            return p;
        }
        let c = 0.5 * (self.min + self.max);
        c + Rotation::new(self.angle).apply_inverse(p - c)
    }

    /// A point of the enclosure's own frame in the world.
    pub fn to_world(&self, q: Vector) -> Vector {
        if self.angle == 0.0 {
            return q;
        }
        let c = 0.5 * (self.min + self.max);
        c + Rotation::new(self.angle).apply(q - c)
    }

    /// The walls that exist as world segments along the fluid box's sides (left, right, bottom,
    /// top; the surface the fluid meets).
    pub fn outline(&self) -> Vec<Vec<Vector>> {
        let (a, b) = (self.min, self.max);
        let corners = [
            [Vector::new(a.x, a.y), Vector::new(a.x, b.y)],
            [Vector::new(b.x, a.y), Vector::new(b.x, b.y)],
            [Vector::new(a.x, a.y), Vector::new(b.x, a.y)],
            [Vector::new(a.x, b.y), Vector::new(b.x, b.y)],
        ];
        corners
            .iter()
            .zip(self.sides)
            .filter(|(_, on)| *on)
            .map(|(side, _)| side.iter().map(|&q| self.to_world(q)).collect())
            .collect()
    }

    /// [`Self::clearance`] of a point in the enclosure's own frame.
    pub(crate) fn frame_clearance(&self, p: Vector) -> Real {
        let d = [
            p.x - self.min.x,
            self.max.x - p.x,
            p.y - self.min.y,
            self.max.y - p.y,
        ];
        d.iter()
            .zip(self.sides)
            .filter(|(_, on)| *on)
            .map(|(d, _)| *d)
            .fold(Real::INFINITY, Real::min)
    }

    /// The box that walls of thickness `depth` occupy together with the fluid box.
    pub(crate) fn outer(&self, depth: Real) -> (Vector, Vector) {
        let s = self.sides;
        let grow = |on: bool| if on { depth } else { 0.0 };
        (
            self.min - Vector::new(grow(s[0]), grow(s[2])),
            self.max + Vector::new(grow(s[1]), grow(s[3])),
        )
    }

    /// Ghost positions: the lattice points (i + ½)Δx + `origin` in the walls, `depth` thick
    /// (at least 2h).
    pub fn ghost_lattice(&self, dx: Real, origin: Vector, depth: Real) -> Vec<Vector> {
        let (lo, hi) = self.outer(depth);
        // The turned outer box's world bounds.
        let corners =
            [lo, Vector::new(hi.x, lo.y), hi, Vector::new(lo.x, hi.y)].map(|q| self.to_world(q));
        let wlo = corners
            .iter()
            .fold(Vector::repeat(Real::INFINITY), |a, p| a.inf(p));
        let whi = corners
            .iter()
            .fold(Vector::repeat(Real::NEG_INFINITY), |a, p| a.sup(p));
        let i0 = ((wlo.x - origin.x) / dx - 0.5).floor() as i64;
        let i1 = ((whi.x - origin.x) / dx + 0.5).ceil() as i64;
        let j0 = ((wlo.y - origin.y) / dx - 0.5).floor() as i64;
        let j1 = ((whi.y - origin.y) / dx + 0.5).ceil() as i64;
        let mut out = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = origin + Vector::new((i as Real + 0.5) * dx, (j as Real + 0.5) * dx);
                let q = self.to_frame(p);
                let inside_outer = q.x > lo.x && q.x < hi.x && q.y > lo.y && q.y < hi.y;
                if inside_outer && self.frame_clearance(q) < FLUID_CLEARANCE * dx {
                    out.push(p);
                }
            }
        }
        out
    }
}
