//! Turns a scene into particles and a solver configuration with the pipeline it needs.

use super::packing::{pack, FrozenSolids, PackingReport, BAND};
use super::vortex::TaylorVortex;
use super::{InitialFlow, Region, Scene};
use crate::body::ghost_layout::{naca_thin_rear, segment_distance};
use crate::math::{Real, Rotation, Vector, PI};
use crate::solver::{Pipeline, RelaxationZone, SolidPasses, SolverConfig};
use crate::sph::eos;
use crate::sph::momentum::TensileControl;
use crate::sph::neighbors::{PeriodicMetric, SearchBox};
use crate::sph::particles::ParticleSet;
use crate::sph::rates::RateTerms;
use crate::sph::renormalisation::GradientLambda;
use crate::sph::shifting::ShiftingParams;
use crate::sph::FluidParams;

/// The frame the fluid's lattice is laid out in: the world, anchored at `resolution.origin`; or,
/// in a scene with a turned wall enclosure on body-fitted ghosts, the enclosure's own frame,
/// anchored at its fluid box's lower corner, so that the fluid starts conforming to the walls as it
/// does in an upright tank (the ghosts are that frame's lattice, `body::ghost_layout`).
#[derive(Debug, Clone, Copy)]
struct LatticeFrame {
    /// Lattice points are anchor + (i + ½, j + ½) Δx in the frame.
    anchor: Vector,
    /// The turned enclosure whose frame it is.
    walls: Option<crate::body::Walls>,
}

impl LatticeFrame {
    fn to_frame(self, x: Vector) -> Vector {
        self.walls.map_or(x, |w| w.to_frame(x))
    }

    fn to_world(self, q: Vector) -> Vector {
        self.walls.map_or(q, |w| w.to_world(q))
    }

    /// Whether a world point is a lattice point.
    fn contains(&self, x: Vector, dx: Real) -> bool {
        let q = self.to_frame(x) - self.anchor;
        let off = |v: Real| {
            let f = v / dx - 0.5;
            (f - f.round()).abs() < 1e-6
        };
        off(q.x) && off(q.y)
    }
}

/// Whether a solid's ghosts all sit on the fluid lattice with the lattice volume Δx²: the fluid
/// next to it conforms as placed, and the packing leaves it alone.
fn ghosts_on_the_lattice(setup: &crate::body::SolidSetup, frame: &LatticeFrame, dx: Real) -> bool {
    setup.ghosts.iter().all(|g| frame.contains(*g, dx))
        && setup
            .ghost_volumes
            .iter()
            .all(|v| (v - dx * dx).abs() < 1e-9 * dx * dx)
}

/// The signed distance from `x` to the nearest surface of `solids` (negative inside one).
fn nearest_surface<'a>(solids: impl Iterator<Item = &'a super::bodies::Placed>, x: Vector) -> Real {
    solids
        .map(|s| s.signed_distance(x))
        .fold(Real::INFINITY, Real::min)
}

/// Whether `x` lies inside `region`.
fn region_contains(region: &Region, x: Vector) -> bool {
    match region {
        Region::Rectangle { min, max } => {
            x.x > min[0] && x.x < max[0] && x.y > min[1] && x.y < max[1]
        }
        Region::Circle { center, radius } => {
            (x - Vector::new(center[0], center[1])).norm() < *radius
        }
    }
}

impl Scene {
    /// The scene's `[[probe]]`s for `solver`, built from this scene and still at t = 0 (a probe
    /// on a body keeps its offset from the body's centre at that time).
    pub fn probes(&self, solver: &crate::solver::Solver) -> Vec<crate::solver::probes::Probe> {
        use super::ProbeQuantity;
        self.probe
            .iter()
            .map(|p| {
                let solid = p
                    .body
                    .as_ref()
                    .and_then(|b| self.body.iter().position(|d| &d.name == b));
                crate::solver::probes::Probe::new(
                    p.name.clone(),
                    Vector::new(p.point[0], p.point[1]),
                    solid,
                    solver,
                    p.quantities.contains(&ProbeQuantity::Pressure),
                    p.quantities.contains(&ProbeQuantity::Velocity),
                )
            })
            .collect()
    }

    /// The fluid constants at this scene's resolution.
    pub fn fluid_params(&self) -> FluidParams {
        let f = &self.fluid;
        FluidParams::new(f.density, f.sound_speed, f.viscosity, self.dx())
            .with_background_pressure(f.background_pressure)
            .with_artificial_viscosity(self.numerics.artificial_viscosity)
    }

    /// The pipeline: only the passes this scene needs.
    pub fn pipeline(&self) -> Pipeline {
        let n = &self.numerics;
        let f = &self.fluid;
        let free_surface = self.has_free_surface();
        let delta = (n.delta > 0.0).then_some(n.delta);
        let gradient_correction = delta.is_some() && n.density_gradient_correction;
        let g = Vector::new(f.gravity[0], f.gravity[1]);
        Pipeline {
            periodic: self.domain.periodic,
            renormalisation: gradient_correction || free_surface,
            density_gradient_lambda: n
                .density_gradient_lambda
                .filter(|_| gradient_correction)
                .map(|[plain, full]| GradientLambda { plain, full }),
            // RK4 only: leapfrog evaluates its rates at the half step, after the step is fixed.
            crowding_time_step: n.crowding_time_step
                && n.integrator == crate::solver::Integrator::Rk4
                && (gradient_correction || free_surface),
            free_surface,
            terms: RateTerms {
                delta,
                gradient_correction,
                tic: match (n.tic, n.tensile_control) {
                    (false, _) => TensileControl::Off,
                    (true, Some(t)) => t,
                    (true, None) if free_surface => TensileControl::PositivePart,
                    (true, None) => TensileControl::SurfaceSwitch,
                },
                viscosity: f.viscosity > 0.0 || n.artificial_viscosity > 0.0,
                body_force: (g != Vector::zeros()).then_some(g),
            },
            shifting: n.shifting.then_some(ShiftingParams {
                coefficient: n.shifting_coefficient,
                r: n.shifting_r,
                n: n.shifting_n,
                u_max: n.shifting_velocity.unwrap_or(f.reference_velocity),
                use_max_speed: n.shifting_use_max_speed,
                limit: n.shifting_limit,
                free_surface,
            }),
            integrator: n.integrator,
            solids: (!self.body.is_empty()).then(|| {
                let setups = self.solids();
                SolidPasses {
                    solids: setups.len(),
                    ghosts: setups.iter().map(|s| s.ghosts.len()).sum(),
                    moving: setups.iter().any(crate::body::SolidSetup::moves),
                    free: setups.iter().any(|s| s.body.has_free_dof()),
                    no_slip: setups
                        .iter()
                        .any(|s| s.body.wall == crate::body::WallCondition::NoSlip),
                    undulating: setups
                        .iter()
                        .filter(|s| s.body.undulation.is_some())
                        .count(),
                    mirrored: setups
                        .iter()
                        .filter(|s| s.body.ghost_pressure == crate::body::GhostPressure::Mirror)
                        .count(),
                    midline_stand_ins: n.midline_stand_ins
                        && setups.iter().any(|s| s.body.undulation.is_some()),
                    watched_pairs: crate::solver::proximity::watched_pairs(&setups).len(),
                }
            }),
            volume_constraint: n
                .volume_constraint
                .unwrap_or(!free_surface && !self.body.is_empty()),
            surface_density_floor: free_surface && n.surface_density_floor.unwrap_or(true),
            refinement: (!self.refinement.is_empty()).then(|| crate::solver::RefinementPasses {
                levels: self.refinement_levels(),
                regions: self.refinement.len(),
                finest_dx: self.finest_dx(),
                following: self
                    .followers()
                    .ok()
                    .and_then(|f| f.first().map(|f| f.heading)),
            }),
            relaxation: self.stream.as_ref().map(|z| RelaxationZone {
                x0: z.x0,
                x1: z.x1,
                velocity: Vector::new(z.velocity[0], z.velocity[1]),
                time: z.relaxation_time,
                ramp: z.ramp_time,
            }),
        }
    }

    /// The solver configuration.
    pub fn solver_config(&self) -> SolverConfig {
        let d = &self.domain;
        SolverConfig {
            fluid: self.fluid_params(),
            pipeline: self.pipeline(),
            cfl: self
                .numerics
                .cfl
                .unwrap_or(self.numerics.integrator.default_cfl()),
            domain: SearchBox {
                min: Vector::new(d.min[0], d.min[1]),
                max: Vector::new(d.max[0], d.max[1]),
                periodic: d.periodic,
            },
            max_density_deviation: self.fluid.max_density_deviation,
            skin_fraction: self.numerics.neighbour_skin,
            reorder_interval: self.numerics.reorder_interval,
            solids: self.solids(),
            added_mass_floor: self.added_mass_floor(),
        }
    }

    /// The acceleration scale below which the added-mass watch ignores a body's oscillation:
    /// a tenth of max(|g|, U_ref²/Δx).
    pub fn added_mass_floor(&self) -> Real {
        let f = &self.fluid;
        let g = Vector::new(f.gravity[0], f.gravity[1]).norm();
        0.1 * g.max(f.reference_velocity * f.reference_velocity / self.dx())
    }

    /// The height of the fluid's top along −g: max over the regions of −ĝ·x (0 without gravity).
    fn free_surface_level(&self) -> Real {
        let g = Vector::new(self.fluid.gravity[0], self.fluid.gravity[1]);
        let Some(up) = (g.norm() > 0.0).then(|| -g / g.norm()) else {
            return 0.0;
        };
        self.region
            .iter()
            .map(|r| match r {
                Region::Rectangle { min, max } => [
                    Vector::new(min[0], min[1]),
                    Vector::new(max[0], min[1]),
                    Vector::new(min[0], max[1]),
                    Vector::new(max[0], max[1]),
                ]
                .iter()
                .map(|c| up.dot(c))
                .fold(Real::NEG_INFINITY, Real::max),
                Region::Circle { center, radius } => {
                    up.dot(&Vector::new(center[0], center[1])) + radius
                }
            })
            .fold(Real::NEG_INFINITY, Real::max)
    }

    /// The scene's Taylor vortex (`initial.flow = "taylor_vortex"`), with its viscosity and box.
    pub fn taylor_vortex(&self) -> Option<TaylorVortex> {
        let InitialFlow::TaylorVortex {
            center,
            core_radius,
            peak_vorticity,
            stream,
        } = self.initial
        else {
            return None;
        };
        let d = &self.domain;
        Some(TaylorVortex {
            center: Vector::new(center[0], center[1]),
            core_radius,
            peak_vorticity,
            stream: Vector::new(stream[0], stream[1]),
            viscosity: self.fluid.viscosity,
            metric: PeriodicMetric::new(
                Vector::new(d.min[0], d.min[1]),
                Vector::new(d.max[0], d.max[1]),
                d.periodic,
            ),
        })
    }

    /// The initial velocity and (gauge) pressure at a point; the equation of state adds p_b.
    ///
    /// Fluid at rest under gravity starts hydrostatic (spec §2): p = ρ0 |g| (H − y), measured along −g
    /// from the top H of the fluid regions.
    pub fn initial_state(&self, x: Vector) -> (Vector, Real) {
        let f = &self.fluid;
        match &self.initial {
            InitialFlow::Rest => {
                let g = Vector::new(f.gravity[0], f.gravity[1]);
                let gn = g.norm();
                if gn > 0.0 {
                    let height = -g.dot(&x) / gn;
                    (
                        Vector::zeros(),
                        f.density * gn * (self.free_surface_level() - height),
                    )
                } else {
                    (Vector::zeros(), 0.0)
                }
            }
            InitialFlow::Uniform { velocity } => (Vector::new(velocity[0], velocity[1]), 0.0),
            InitialFlow::TaylorGreen => {
                let l = self.domain.max[0] - self.domain.min[0];
                let k = 2.0 * PI / l;
                let xr = x - Vector::new(self.domain.min[0], self.domain.min[1]);
                let u = f.reference_velocity;
                let vel = Vector::new(
                    -u * (k * xr.x).cos() * (k * xr.y).sin(),
                    u * (k * xr.x).sin() * (k * xr.y).cos(),
                );
                let p =
                    -0.25 * f.density * u * u * ((2.0 * k * xr.x).cos() + (2.0 * k * xr.y).cos());
                (vel, p)
            }
            InitialFlow::TaylorVortex { .. } => match self.taylor_vortex() {
                Some(v) => v.state(x, 0.0, f.density),
                None => (Vector::zeros(), 0.0),
            },
            InitialFlow::EllipticalDrop { strain_rate } => {
                let (c, r) = match self.region.first() {
                    Some(Region::Circle { center, radius }) => {
                        (Vector::new(center[0], center[1]), *radius)
                    }
                    _ => (Vector::zeros(), 1.0),
                };
                let d = x - c;
                let a = *strain_rate;
                (
                    Vector::new(-a * d.x, a * d.y),
                    0.5 * f.density * a * a * (r * r - d.norm_squared()),
                )
            }
        }
    }

    /// Fluid particles on the lattice of spacing Δx inside the regions (a point inside several regions
    /// is placed once), those near a solid relaxed to conform to it ([`Self::particles_and_packing`]).
    /// Density from the initial pressure by the inverse equation of state; m = ρ Δx².
    pub fn particles(&self) -> ParticleSet {
        self.particles_and_packing().0
    }

    /// [`Self::particles`] and what the initial packing near the solids did (`scene::packing`).
    pub fn particles_and_packing(&self) -> (ParticleSet, PackingReport) {
        let dx = self.dx();
        let placed: Vec<_> = self.body.iter().map(|b| b.placed()).collect();
        if placed.is_empty() {
            let points = self.lattice_points(&placed);
            return (self.particle_set(points), PackingReport::default());
        }
        let setups = self.solids();
        let ghosts: Vec<Vector> = setups
            .iter()
            .flat_map(|s| s.ghosts.iter().copied())
            .collect();
        let volumes: Vec<Real> = setups
            .iter()
            .flat_map(|s| s.ghost_volumes.iter().copied())
            .collect();
        let distance = |x: Vector| nearest_surface(placed.iter(), x);
        // The band is measured from the solids whose ghosts are off the fluid's lattice
        // (`scene::packing`): next to a solid on the lattice the fluid conforms already.
        let frame = self.lattice_frame();
        let packed: Vec<bool> = setups
            .iter()
            .map(|s| !ghosts_on_the_lattice(s, &frame, dx))
            .collect();
        let fitted: Vec<_> = placed
            .iter()
            .zip(&packed)
            .filter(|(_, &p)| p)
            .map(|(s, _)| s)
            .collect();
        let fitted_distance = |x: Vector| nearest_surface(fitted.iter().copied(), x);
        // Beside the rear of a NACA profile thinner than Δx the fluid keeps its lattice
        // (`scene::packing`): the chord from the first midline row to the trailing edge.
        let thin_rears: Vec<(Vector, Vector)> = placed
            .iter()
            .zip(&packed)
            .filter_map(|(s, &p)| match s {
                super::bodies::Placed::Shape {
                    shape,
                    origin,
                    angle,
                } if p => {
                    let (start, end) = naca_thin_rear(shape, dx)?;
                    let rot = Rotation::new(*angle);
                    Some((
                        origin + rot.apply(Vector::new(start, 0.0)),
                        origin + rot.apply(Vector::new(end, 0.0)),
                    ))
                }
                _ => None,
            })
            .collect();
        let beside_thin_rear = |x: Vector| {
            thin_rears
                .iter()
                .any(|(a, b)| segment_distance(x, *a, *b) < BAND * dx)
        };
        // Next to a packed solid the lattice keeps every point outside it, not only those Δx/2
        // clear: a lattice cell belongs to the fluid where its centre does, so the fluid near
        // the surface has as many particles as its area holds. Dropping the points within Δx/2
        // would leave the packed band short by Δx/2 times the perimeter on average (3 % under-
        // dense beside a disc of 6 per radius, measured); the packing moves them out to Δx/2.
        let clearance = crate::body::shape::FLUID_CLEARANCE * dx;
        let points = self.lattice_points_where(&frame, &|x| {
            placed
                .iter()
                .zip(&packed)
                .all(|(s, &p)| s.signed_distance(x) >= if p { 0.0 } else { clearance })
        });
        let free = self.near_free_boundary(&points, &distance);
        // A point that is held keeps the Δx/2 clearance as placed.
        let (mut points, movable): (Vec<Vector>, Vec<bool>) = points
            .iter()
            .zip(&free)
            .map(|(x, f)| {
                (
                    *x,
                    !f && fitted_distance(*x) < BAND * dx && !beside_thin_rear(*x),
                )
            })
            .filter(|(x, m)| *m || self.clear_of_solids(*x, &placed))
            .unzip();
        let d = &self.domain;
        let mut report = pack(
            &mut points,
            &movable,
            &FrozenSolids {
                ghosts: &ghosts,
                volumes: &volumes,
                distance: &distance,
            },
            dx,
            SearchBox {
                min: Vector::new(d.min[0], d.min[1]),
                max: Vector::new(d.max[0], d.max[1]),
                periodic: d.periodic,
            },
        );
        // The packing ends every step Δx/2 clear of the solids; a point it did not move (a
        // lattice that conforms already) and that is closer goes.
        points.retain(|x| distance(*x) >= clearance * (1.0 - 1e-6));
        report.lattice_angle = frame.walls.map_or(0.0, |w| w.angle);
        (self.particle_set(points), report)
    }

    /// Particles at `points` with the scene's initial flow: density from the initial pressure by
    /// the inverse equation of state, m = ρ Δx².
    fn particle_set(&self, points: Vec<Vector>) -> ParticleSet {
        let dx = self.dx();
        let fluid = self.fluid_params();
        let mut out = ParticleSet::default();
        for x in points {
            let (u, p) = self.initial_state(x);
            // Gauge pressure p: the equation of state's p_b is on top of it.
            let rho = eos::density(&fluid, p + fluid.background_pressure);
            out.push(x, u, rho, rho * dx * dx);
        }
        out
    }

    /// The lattice points inside the regions and clear of the solids.
    fn lattice_points(&self, placed: &[super::bodies::Placed]) -> Vec<Vector> {
        self.lattice_points_where(&self.lattice_frame(), &|x| self.clear_of_solids(x, placed))
    }

    /// The points of the lattice in `frame` inside the regions for which `keep` holds (a point
    /// inside several regions is placed once).
    fn lattice_points_where(
        &self,
        frame: &LatticeFrame,
        keep: &dyn Fn(Vector) -> bool,
    ) -> Vec<Vector> {
        let dx = self.dx();
        let mut out = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for region in &self.region {
            // The region's bounds in the lattice frame.
            let (lo, hi, anchor) = match region {
                Region::Rectangle { min, max } => {
                    let corners = [[min[0], min[1]], [max[0], min[1]], *max, [min[0], max[1]]]
                        .map(|c| frame.to_frame(Vector::new(c[0], c[1])));
                    (
                        corners
                            .iter()
                            .fold(Vector::repeat(Real::INFINITY), |a, p| a.inf(p)),
                        corners
                            .iter()
                            .fold(Vector::repeat(Real::NEG_INFINITY), |a, p| a.sup(p)),
                        frame.anchor,
                    )
                }
                Region::Circle { center, radius } => {
                    let c = frame.to_frame(Vector::new(center[0], center[1]));
                    let r = Vector::new(*radius, *radius);
                    // Lattice symmetric about the centre.
                    (c - r, c + r, c)
                }
            };
            let i0 = ((lo.x - anchor.x) / dx - 0.5).floor() as i64;
            let i1 = ((hi.x - anchor.x) / dx + 0.5).ceil() as i64;
            let j0 = ((lo.y - anchor.y) / dx - 0.5).floor() as i64;
            let j1 = ((hi.y - anchor.y) / dx + 0.5).ceil() as i64;
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let q = anchor + Vector::new((i as Real + 0.5) * dx, (j as Real + 0.5) * dx);
                    let x = frame.to_world(q);
                    let key = (
                        (q.x / dx * 4.0).round() as i64,
                        (q.y / dx * 4.0).round() as i64,
                    );
                    if region_contains(region, x) && keep(x) && seen.insert(key) {
                        out.push(x);
                    }
                }
            }
        }
        out
    }

    /// The frame of the fluid's lattice ([`LatticeFrame`]): the first turned wall enclosure with
    /// body-fitted ghosts, else the world at [`Self::lattice_origin`].
    fn lattice_frame(&self) -> LatticeFrame {
        use super::bodies::{GhostLayout, Placed};
        self.body
            .iter()
            .find_map(|b| match b.placed() {
                Placed::Walls(w) if w.angle != 0.0 && b.ghost_layout == GhostLayout::Body => {
                    Some(LatticeFrame {
                        anchor: w.min,
                        walls: Some(w),
                    })
                }
                _ => None,
            })
            .unwrap_or(LatticeFrame {
                anchor: self.lattice_origin(),
                walls: None,
            })
    }

    /// Per point near a solid (within the packing band): whether it lies within the support 2h
    /// of a free boundary of the fluid regions, a point of a region's outline that is neither in a
    /// solid, nor 2Δx from a solid along the region's outward normal (a wall the region ends at),
    /// nor on a periodic edge of the domain, nor inside another region. Points farther from the
    /// solids are not packed and get `true`.
    fn near_free_boundary(
        &self,
        points: &[Vector],
        distance: &dyn Fn(Vector) -> Real,
    ) -> Vec<bool> {
        let dx = self.dx();
        let d = &self.domain;
        let on_periodic_edge = |p: Vector| {
            (0..2).any(|k| {
                d.periodic[k]
                    && ((p[k] - d.min[k]).abs() < 1e-9 * dx || (p[k] - d.max[k]).abs() < 1e-9 * dx)
            })
        };
        let mut samples = Vec::new();
        for (k, region) in self.region.iter().enumerate() {
            // Outline points with the region's outward normal.
            let outline: Vec<(Vector, Vector)> = match region {
                Region::Rectangle { min, max } => {
                    let (lo, hi) = (Vector::new(min[0], min[1]), Vector::new(max[0], max[1]));
                    let corners = [lo, Vector::new(hi.x, lo.y), hi, Vector::new(lo.x, hi.y)];
                    (0..4)
                        .flat_map(|e| {
                            let (a, b) = (corners[e], corners[(e + 1) % 4]);
                            let t = (b - a).normalize();
                            let out = Vector::new(t.y, -t.x);
                            let n = ((b - a).norm() / (0.5 * dx)).ceil().max(1.0) as usize;
                            (0..n).map(move |i| (a + (b - a) * (i as Real / n as Real), out))
                        })
                        .collect()
                }
                Region::Circle { center, radius } => {
                    let n = ((2.0 * PI * radius / (0.5 * dx)).ceil() as usize).max(8);
                    (0..n)
                        .map(|i| {
                            let t = 2.0 * PI * i as Real / n as Real;
                            let out = Vector::new(t.cos(), t.sin());
                            (Vector::new(center[0], center[1]) + *radius * out, out)
                        })
                        .collect()
                }
            };
            // Closed: inside a solid, or a solid 2Δx beyond it (a wall the region ends at).
            samples.extend(
                outline
                    .into_iter()
                    .filter(|&(p, out)| {
                        distance(p) >= 0.0
                            && distance(p + 2.0 * dx * out) >= 0.0
                            && !on_periodic_edge(p)
                            && !self
                                .region
                                .iter()
                                .enumerate()
                                .any(|(m, r)| m != k && region_contains(r, p))
                    })
                    .map(|(p, _)| p),
            );
        }
        let reach = 4.0 * dx;
        points
            .iter()
            .map(|&x| distance(x) >= BAND * dx || samples.iter().any(|s| (s - x).norm() < reach))
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::{naca_thin_rear, segment_distance, BAND};
    use crate::math::{Rotation, Vector};
    use crate::scene::bodies::Placed;
    use crate::scene::{Scene, BUILTIN_SCENES};

    /// The body-fitted layout (the default): every ghost lies inside its solid, the fluid Δx/2 or
    /// more outside the surface, so no fluid particle comes closer than Δx/2 to a ghost, for the
    /// fish, the cylinder (rings), the box and the tank (their own lattices) at any placement and
    /// angle on the fluid's lattice; the lattice layout stays selectable.
    #[test]
    fn body_fitted_ghosts_keep_the_fluid_clear() {
        let closest = |s: &Scene| {
            let p = s.particles();
            let ghosts: Vec<_> = s.solids().into_iter().flat_map(|g| g.ghosts).collect();
            p.pos
                .iter()
                .flat_map(|x| ghosts.iter().map(move |g| (x - g).norm()))
                .fold(f64::INFINITY, f64::min)
        };
        let cases: [(&str, [f64; 2], f64); 3] = [
            ("fish_free", [1.11, 0.0], std::f64::consts::PI),
            ("cylinder_re100", [3.0, 0.0], 0.0),
            ("floating_body", [2.0, 1.5], 0.0),
        ];
        for (name, at, angle) in cases {
            let dx = Scene::load(name, &[]).unwrap().dx();
            for (k, shift) in [0.0, 0.5, 0.23].into_iter().enumerate() {
                let turn = if name == "floating_body" {
                    [0.0, 0.35, std::f64::consts::FRAC_PI_4][k]
                } else {
                    0.0
                };
                let o = vec![
                    format!(
                        "body.position=[{},{}]",
                        at[0] + shift * dx / 3.0,
                        at[1] + shift * dx
                    ),
                    format!("body.angle={}", angle + turn),
                ];
                let s = Scene::load(name, &o).unwrap();
                let d = closest(&s);
                assert!(d >= 0.5 * dx * (1.0 - 1e-6), "{name} {o:?}: {d}");
            }
        }
        // The circle's rings lie Δx/2 inside its surface and further in.
        let c = Scene::load("cylinder_re100", &[]).unwrap();
        let r = 0.5 - 0.5 * c.dx();
        assert!(c.solids()[0]
            .ghosts
            .iter()
            .all(|g| ((g - nalgebra::Vector2::new(3.0, 0.0)).norm() - r) < 1e-9));
        let l = Scene::load("cylinder_re100", &["body.ghost_layout=\"lattice\"".into()]).unwrap();
        assert_ne!(l.solids()[0].ghosts.len(), c.solids()[0].ghosts.len());
    }

    /// The initial packing (`scene::packing`): next to a cylinder at three placements on the
    /// lattice and a box turned by 20° it cuts the residual h |∇Γ| at least fivefold, moves no
    /// particle by more than Δx, keeps the fluid Δx/2 clear of the surfaces, and leaves a lattice
    /// that already conforms (lattice-aligned walls, a turned tank whose walls the lattice turns
    /// with) untouched.
    #[test]
    fn the_fluid_near_a_solid_is_packed_to_conform() {
        let dx = Scene::load("cylinder_re100", &[]).unwrap().dx();
        for (k, shift) in [(0.0, 0.0), (1.0 / 3.0, 0.2), (0.5, 0.5)]
            .into_iter()
            .enumerate()
        {
            let o = vec![format!(
                "body.position=[{},{}]",
                3.0 + shift.0 * dx,
                shift.1 * dx
            )];
            let s = Scene::load("cylinder_re100", &o).unwrap();
            let (p, r) = s.particles_and_packing();
            assert!(r.relaxed > 0, "placement {k}: {r:?}");
            assert!(
                r.residual_after <= 0.2 * r.residual_before,
                "placement {k}: {r:?}"
            );
            assert!(r.max_displacement <= 1.0 + 1e-9, "placement {k}: {r:?}");
            let centre = nalgebra::Vector2::new(3.0 + shift.0 * dx, shift.1 * dx);
            let closest = p
                .pos
                .iter()
                .map(|x| (x - centre).norm() - 0.5)
                .fold(f64::INFINITY, f64::min);
            assert!(
                closest >= 0.5 * dx * (1.0 - 1e-6),
                "placement {k}: {closest}"
            );
        }
        // The box floats: its band meets the fluid held by the free surface, and the worst
        // residual is a particle between the two at its move's cap.
        let tilted = Scene::load("floating_body", &["body.angle=0.349".into()]).unwrap();
        let (_, r) = tilted.particles_and_packing();
        assert!(
            r.relaxed > 0 && r.residual_after <= 0.5 * r.residual_before,
            "{r:?}"
        );
        assert!(r.max_displacement <= 1.0 + 1e-9, "{r:?}");
        // A turned tank: the fluid's lattice turns with the walls, whose ghosts it continues, so
        // nothing is packed and the fluid keeps Δx/2 from every wall.
        let turned = Scene::load(
            "hydrostatic",
            &[
                "resolution.particles=10".into(),
                "body.angle=0.5235987755982988".into(),
                "region.min=[-0.7,-0.7]".into(),
                "region.max=[2.7,0.8]".into(),
                "domain.min=[-0.8,-0.8]".into(),
                "domain.max=[2.8,2.3]".into(),
            ],
        )
        .unwrap();
        let (p, r) = turned.particles_and_packing();
        assert_eq!(r.relaxed, 0, "{r:?}");
        let frame = turned.lattice_frame();
        assert!(frame.walls.is_some());
        assert!(turned.solids()[0]
            .ghosts
            .iter()
            .all(|g| frame.contains(*g, 0.1)));
        assert!(p.pos.iter().all(|x| frame.contains(*x, 0.1) && x.y < 0.8));
        let walls = turned.body[0].placed();
        assert!(p
            .pos
            .iter()
            .all(|x| walls.signed_distance(*x) >= 0.05 - 1e-9));
        for name in ["floating_body", "dam_break", "hydrostatic", "cavity"] {
            let s = Scene::load(name, &[]).unwrap();
            let (p, r) = s.particles_and_packing();
            assert_eq!(r.relaxed, 0, "{name}: {r:?}");
            let placed: Vec<_> = s.body.iter().map(|b| b.placed()).collect();
            assert_eq!(p.pos, s.lattice_points(&placed), "{name}");
        }
    }

    /// Beside the fish the fluid is packed to the body-fitted ghosts, but for the band around its
    /// rear thinner than Δx, where it keeps its lattice (`scene::packing`); every particle keeps
    /// Δx/2 from the profile.
    #[test]
    fn the_fluid_beside_a_fish_is_packed_but_at_its_thin_rear() {
        let dx = Scene::load("fish_free", &[]).unwrap().dx();
        for y in [0.0, dx / 3.0] {
            let s = Scene::load("fish_free", &[format!("body.position=[1.11,{y}]")]).unwrap();
            let (p, r) = s.particles_and_packing();
            assert!(r.relaxed > 0, "{r:?}");
            // Beside the section thinner than 2Δx the fluid of the far side lies in the support
            // (as in the solver's shifting): the worst residual stays there, capped by the move.
            assert!(r.residual_after <= 0.6 * r.residual_before, "{r:?}");
            let placed = s.body[0].placed();
            let Placed::Shape {
                shape,
                origin,
                angle,
            } = &placed
            else {
                panic!("the fish is a shape");
            };
            let rot = Rotation::new(*angle);
            let (start, end) = naca_thin_rear(shape, dx).unwrap();
            let (a, b) = (
                origin + rot.apply(Vector::new(start, 0.0)),
                origin + rot.apply(Vector::new(end, 0.0)),
            );
            let frame = s.lattice_frame();
            let mut beside = 0;
            let mut moved = 0;
            for x in &p.pos {
                assert!(placed.signed_distance(*x) >= 0.5 * dx * (1.0 - 1e-6));
                let on = frame.contains(*x, dx);
                // Held within BAND of the rear; a packed particle moves by Δx at most.
                if segment_distance(*x, a, b) < (BAND - 1.0) * dx {
                    assert!(on, "{x:?} beside the thin rear moved");
                    beside += 1;
                } else if !on {
                    moved += 1;
                }
            }
            assert!(
                beside > 0 && moved <= r.relaxed && moved > r.relaxed * 9 / 10,
                "{beside}, {moved}, {r:?}"
            );
        }
    }

    #[test]
    fn taylor_green_fills_the_box_exactly() {
        let s = Scene::from_toml(BUILTIN_SCENES[0].source).unwrap();
        let p = s.particles();
        let n = s.resolution.particles as usize;
        assert_eq!(p.len(), n * n);
        let volume: f64 = p.mass.iter().zip(&p.rho).map(|(m, r)| m / r).sum();
        assert!((volume - 1.0).abs() < 1e-12);
        let names = s.pipeline().pass_names();
        for absent in ["free_surface_detection", "body_force", "ghost_pressure"] {
            assert!(!names.contains(&absent), "{absent} in {names:?}");
        }
        assert!(names.contains(&"periodic_wrap"));
    }

    /// p_b adds to the initial pressure rather than cancelling it: the TGV starts with mean p = p_b.
    #[test]
    fn background_pressure_is_added_to_the_initial_pressure() {
        let src = crate::scene::apply_overrides(
            BUILTIN_SCENES[0].source,
            &["fluid.background_pressure=5.0".into()],
        )
        .unwrap();
        let s = Scene::from_toml(&src).unwrap();
        let f = s.fluid_params();
        let p = s.particles();
        let mean_p: f64 = p
            .rho
            .iter()
            .map(|&r| crate::sph::eos::pressure(&f, r))
            .sum::<f64>()
            / p.len() as f64;
        assert!((mean_p - 5.0).abs() < 1e-9, "mean pressure {mean_p}");
        let mean_rho: f64 = p.rho.iter().sum::<f64>() / p.len() as f64;
        assert!((mean_rho - 1.0).abs() < 1e-12);
    }

    /// Fluid at rest under gravity starts hydrostatic: p = ρ0 g (H − y).
    #[test]
    fn rest_under_gravity_starts_hydrostatic() {
        let src = crate::scene::apply_overrides(
            BUILTIN_SCENES[1].source,
            &[
                "initial.flow=\"rest\"".into(),
                "fluid.gravity=[0.0, -2.0]".into(),
            ],
        )
        .unwrap();
        let src = src.replace("strain_rate = 100.0\n", "");
        let s = Scene::from_toml(&src).unwrap();
        let f = s.fluid_params();
        for (x, &rho) in s.particles().pos.iter().zip(&s.particles().rho) {
            let expected = 1.0 * 2.0 * (1.0 - x.y);
            assert!((crate::sph::eos::pressure(&f, rho) - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn drop_is_symmetric_and_has_a_free_surface() {
        let s = Scene::from_toml(BUILTIN_SCENES[1].source).unwrap();
        let p = s.particles();
        let c = p.pos.iter().fold(crate::math::zero(), |a, x| a + x) / p.len() as f64;
        assert!(c.norm() < 1e-12);
        let names = s.pipeline().pass_names();
        assert!(names.contains(&"free_surface_detection"));
        assert!(!names.contains(&"periodic_wrap"));
    }
}
