//! The solids of a solver: their ghost particles (spec §7), the loads on them (spec §8) and their
//! rigid-body states integrated with the fluid (spec §9).
//!
//! Ghosts are stored solid by solid. Each keeps its offset from the solid's centre at t = 0; every
//! right-hand side places it at r_c + R(θ − θ0) offset with the solid's velocity and acceleration
//! there.

use std::ops::Range;

use rayon::prelude::*;

use crate::body::rigid::cross;
use crate::body::{BodyLoads, BodyState, GhostPressure, RigidBody, SolidSetup, WallCondition};
use crate::math::{perp, Real, Rotation, Vector};
use crate::sph::ghosts::GhostLoad;
use crate::sph::visibility::Midlines;

use super::deformation::{Deformation, DeformationState};

/// Sign-alternating growing accelerations in a row that count as the added-mass instability.
pub const ADDED_MASS_FLIPS: u32 = 6;
/// Growth factor between successive accelerations of opposite sign that counts as growing.
pub const ADDED_MASS_GROWTH: Real = 1.2;

/// One solid in the solver.
#[derive(Debug, Clone)]
pub struct SolidState {
    /// Constants.
    pub body: RigidBody,
    /// State now (at the current stage during a step).
    pub state: BodyState,
    /// Loads at the last evaluation.
    pub loads: BodyLoads,
    /// Rates of the input DOFs (x, y, θ), set by the co-simulation master.
    pub input_rate: [Real; 3],
    start: BodyState,
    /// The loads at the start of the step, put back with the state when a step is undone.
    loads_start: BodyLoads,
    sum: BodyState,
    watch: [(Real, u32); 3],
}

/// All solids and their ghosts.
#[derive(Debug, Clone)]
pub struct Boundary {
    /// The solids, in scene order.
    pub solids: Vec<SolidState>,
    ranges: Vec<Range<usize>>,
    offset: Vec<Vector>,
    owner: Vec<u32>,
    /// World positions of the ghosts.
    pub pos: Vec<Vector>,
    /// The volume V_j each ghost stands for (its layer spacing; Δx² on the lattice), now: an
    /// undulating solid's ghosts take their straight-body volume times the deformation's area
    /// ratio ([`Deformation::area_ratio`]).
    pub volume: Vec<Real>,
    /// The ghosts' volumes in the solid's layout at t = 0 (straight for an undulating body).
    volume0: Vec<Real>,
    /// Ghost velocities u_j (solid motion plus surface velocity).
    pub vel: Vec<Vector>,
    /// Ghost accelerations a_j.
    pub acc: Vec<Vector>,
    /// Per ghost: whether its solid is no-slip.
    pub no_slip: Vec<bool>,
    /// Per ghost: whether it mirrors each fluid neighbour's pressure ([`GhostPressure::Mirror`]).
    pub mirror: Vec<bool>,
    /// u_j^visc of the last evaluation.
    pub visc_vel: Vec<Vector>,
    /// Whether each ghost had a fluid neighbour at the last evaluation.
    pub active: Vec<bool>,
    /// Per-ghost loads of the last evaluation.
    pub loads: Vec<GhostLoad>,
    /// Whether any solid moves (otherwise ghost kinematics are set once).
    pub moving: bool,
    /// Whether any solid has a free DOF (otherwise loads are only needed for outputs).
    pub free: bool,
    /// Per solid: its deformation, if it undulates (spec §10).
    pub deform: Vec<Option<Deformation>>,
    /// The time the ghosts are placed at (the current stage's).
    pub time: Real,
    /// Per solid: its outline's polylines ([`SolidSetup::outline`]) as offsets from r_c at t = 0,
    /// or, for a deforming solid, as material coordinates (s, η). Read by [`Self::outline`] only.
    outlines: Vec<Vec<Vec<Vector>>>,
    /// The undulating solids' midlines in world coordinates, placed with the ghosts: fluid pairs
    /// across them interact as fluid–ghost pairs (`sph::visibility`). Empty when that is off.
    pub midlines: Midlines,
    /// The pairs of solids whose gap is watched after every step (`solver::proximity`).
    pub watched: Vec<(usize, usize)>,
}

impl Boundary {
    /// The boundary of `solids`; `None` without solids.
    pub fn new(solids: &[SolidSetup]) -> Option<Self> {
        if solids.is_empty() {
            return None;
        }
        let mut b = Boundary {
            solids: Vec::new(),
            ranges: Vec::new(),
            offset: Vec::new(),
            owner: Vec::new(),
            pos: Vec::new(),
            volume: Vec::new(),
            volume0: Vec::new(),
            vel: Vec::new(),
            acc: Vec::new(),
            no_slip: Vec::new(),
            mirror: Vec::new(),
            visc_vel: Vec::new(),
            active: Vec::new(),
            loads: Vec::new(),
            moving: false,
            free: false,
            deform: Vec::new(),
            time: 0.0,
            outlines: Vec::new(),
            midlines: Midlines::default(),
            watched: super::proximity::watched_pairs(solids),
        };
        for (k, s) in solids.iter().enumerate() {
            let start = b.offset.len();
            let mut body = s.body.clone();
            let rot0 = Rotation::new(body.initial.angle);
            let head = body.undulation.map(|u| u.head);
            let outline = s
                .outline
                .iter()
                .map(|line| {
                    line.iter()
                        .map(|&p| match head {
                            Some(head) => rot0.apply_inverse(p - body.initial.pos) - head,
                            None => p - body.initial.pos,
                        })
                        .collect()
                })
                .collect();
            b.outlines.push(outline);
            let deform = body.undulation.map(|u| {
                // Material coordinates (s, η): body frame from the head. The centre of mass of a
                // deforming solid is its ghosts' centroid weighted by their volumes, here and in
                // the recoil correction (deformation.rs).
                let rot = Rotation::new(body.initial.angle);
                let material: Vec<Vector> = s
                    .ghosts
                    .iter()
                    .map(|g| rot.apply_inverse(g - body.initial.pos) - u.head)
                    .collect();
                body.initial.pos = s.centre();
                Deformation::new(u, material, &s.ghost_volumes, body.dofs[2].is_free())
            });
            for (g, v) in s.ghosts.iter().zip(&s.ghost_volumes) {
                b.offset.push(g - body.initial.pos);
                b.volume.push(*v);
                b.volume0.push(*v);
                b.owner.push(k as u32);
                b.no_slip.push(body.wall == WallCondition::NoSlip);
                b.mirror.push(body.ghost_pressure == GhostPressure::Mirror);
            }
            b.ranges.push(start..b.offset.len());
            b.moving |= s.moves();
            b.free |= body.has_free_dof();
            b.deform.push(deform);
            b.solids.push(SolidState {
                state: body.initial,
                start: body.initial,
                body,
                loads: BodyLoads::default(),
                loads_start: BodyLoads::default(),
                input_rate: [0.0; 3],
                sum: BodyState::default(),
                watch: [(0.0, 0); 3],
            });
        }
        let n = b.offset.len();
        b.pos.resize(n, Vector::zeros());
        b.vel.resize(n, Vector::zeros());
        b.acc.resize(n, Vector::zeros());
        b.visc_vel.resize(n, Vector::zeros());
        b.active.resize(n, false);
        b.loads.resize(n, GhostLoad::default());
        b.place();
        Some(b)
    }

    /// From now on, fluid pairs across the undulating solids' midlines interact as fluid–ghost
    /// pairs (`sph::visibility`).
    pub fn enable_midline_stand_ins(&mut self) {
        let m = &mut self.midlines;
        m.points.clear();
        m.lines.clear();
        for d in self.deform.iter().flatten() {
            let start = m.points.len();
            m.points.extend_from_slice(d.centreline());
            m.lines.push(start..m.points.len());
        }
        m.segment_ghost.clear();
        m.segment_ghost.resize(m.points.len(), 0);
        self.place();
    }

    /// Number of ghosts.
    pub fn len(&self) -> usize {
        self.offset.len()
    }

    /// Whether there are no ghosts.
    pub fn is_empty(&self) -> bool {
        self.offset.is_empty()
    }

    /// The ghosts of solid k (indices into the ghost arrays).
    pub fn range(&self, k: usize) -> Range<usize> {
        self.ranges[k].clone()
    }

    /// Places every ghost from its solid's state at [`Self::time`]: r_j = r_c + R(θ − θ0) d_j,
    /// u_j = V_c + ω × (r_j − r_c) + surface velocity, a_j = a_c + α × (r_j − r_c) − ω² (r_j − r_c)
    /// (spec §7). A deforming solid's ghost (spec §10) sits at arm R(θ) Q_j with
    /// u_j = V_c + ω × arm + R(θ) W_j and a_j = a_c + α × arm − ω² arm + 2ω × R(θ) W_j + R(θ) A_j,
    /// (Q, W, A) its corrected deformation ([`Deformation::evaluate`]), and volume
    /// V_j = V_j⁰ (1 − κ η_j), the deformation's area ratio at its material point.
    pub fn place(&mut self) {
        let t = self.time;
        for d in self.deform.iter_mut().flatten() {
            d.evaluate(t);
        }
        let solids = &self.solids;
        let offset = &self.offset;
        let owner = &self.owner;
        let deform = &self.deform;
        let ranges = &self.ranges;
        let volume0 = &self.volume0;
        self.pos
            .par_iter_mut()
            .zip(self.vel.par_iter_mut())
            .zip(self.acc.par_iter_mut())
            .zip(self.volume.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .for_each(|(g, (((x, u), a), v))| {
                let k = owner[g] as usize;
                let s = &solids[k];
                let st = &s.state;
                if let Some(d) = &deform[k] {
                    let m = d.motion(g - ranges[k].start);
                    *v = volume0[g] * d.area_ratio(g - ranges[k].start);
                    let rot = Rotation::new(st.angle);
                    let arm = rot.apply(m.pos);
                    let w = rot.apply(m.vel);
                    *x = st.pos + arm;
                    *u = st.point_velocity(arm) + w;
                    *a = st.point_acceleration(arm) + 2.0 * st.omega * perp(w) + rot.apply(m.acc);
                    return;
                }
                let arm = Rotation::new(st.angle - s.body.initial.angle).apply(offset[g]);
                *x = st.pos + arm;
                *u = st.point_velocity(arm) + s.body.surface_velocity;
                *a = st.point_acceleration(arm);
            });
        if !self.midlines.is_empty() {
            let m = &mut self.midlines;
            for (line, (k, d)) in m.lines.iter().zip(
                self.deform
                    .iter()
                    .enumerate()
                    .filter_map(|(k, d)| d.as_ref().map(|d| (k, d))),
            ) {
                let st = &self.solids[k].state;
                let rot = Rotation::new(st.angle);
                for (p, q) in m.points[line.clone()].iter_mut().zip(d.centreline()) {
                    *p = st.pos + rot.apply(*q);
                }
                // Each segment's nearest ghost of its solid (unwrapped positions, like the line).
                let ghosts = self.ranges[k].clone();
                for s in line.start..line.end.saturating_sub(1) {
                    let mid = 0.5 * (m.points[s] + m.points[s + 1]);
                    let nearest = ghosts
                        .clone()
                        .min_by(|&a, &b| {
                            (self.pos[a] - mid)
                                .norm_squared()
                                .total_cmp(&(self.pos[b] - mid).norm_squared())
                        })
                        .unwrap_or(ghosts.start);
                    m.segment_ghost[s] = nearest as u32;
                }
            }
            // The bounding boxes follow in `Midlines::wrap_into`, which the tagging pass calls
            // first (it knows the box).
        }
    }

    /// Solid `k`'s outline now ([`SolidSetup::outline`]), as polylines of (position, velocity):
    /// moved with the solid like its ghosts (r = r_c + R(θ − θ0) d, u = V_c + ω × (r − r_c)), or
    /// through the deformation's map for an undulating solid. Allocates: for output, not for the
    /// step.
    pub fn outline(&self, k: usize) -> Vec<Vec<(Vector, Vector)>> {
        let (Some(s), Some(lines)) = (self.solids.get(k), self.outlines.get(k)) else {
            return Vec::new();
        };
        let st = &s.state;
        let deform = self.deform.get(k).and_then(Option::as_ref);
        lines
            .iter()
            .map(|line| {
                line.iter()
                    .map(|&q| match deform {
                        Some(d) => {
                            let rot = Rotation::new(st.angle);
                            let (pos, vel) = d.material_point(q);
                            let arm = rot.apply(pos);
                            (st.pos + arm, st.point_velocity(arm) + rot.apply(vel))
                        }
                        None => {
                            let arm = Rotation::new(st.angle - s.body.initial.angle).apply(q);
                            (
                                st.pos + arm,
                                st.point_velocity(arm) + s.body.surface_velocity,
                            )
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Sums the per-ghost loads into each solid's force, torque about r_c and power (spec §8).
    /// Serial per solid in ghost order, so the sums are reproducible.
    pub fn sum_loads(&mut self) {
        for (k, s) in self.solids.iter_mut().enumerate() {
            let mut l = BodyLoads::default();
            let rc = s.state.pos;
            for g in self.ranges[k].clone() {
                let gl = self.loads[g];
                let arm = self.pos[g] - rc;
                l.pressure_force += gl.pressure;
                l.viscous_force += gl.viscous;
                l.pressure_torque += cross(arm, gl.pressure);
                l.viscous_torque += cross(arm, gl.viscous);
                // The pair force on the fluid is −(gl.pressure + gl.viscous).
                l.power -= (gl.pressure + gl.viscous).dot(&self.vel[g]);
            }
            l.force = l.pressure_force + l.viscous_force;
            l.torque = l.pressure_torque + l.viscous_torque;
            s.loads = l;
        }
    }

    /// Evaluates the free DOFs' accelerations from the loads of the last evaluation (spec §9) into
    /// each solid's state.
    /// A deforming solid's moment of inertia follows its shape, I(t) = I0 J(t)/J(0), and
    /// d(Iω)/dt = T gives dω/dt = (T − İ ω)/I.
    ///
    /// With an added-mass estimate (m_a per body axis and I_a, [`RigidBody::added_mass`]) the
    /// accelerations are relaxed towards the last evaluation's: a = (M a_F + m_a a_prev)/(M + m_a)
    /// per body axis and α = (I α_T + I_a α_prev)/(I + I_a). The fixed point is the physical
    /// a_F = f + F/M, α_T = T/I; the explicit coupling of a light or thin body (a fish's tail, whose
    /// lateral added mass is ten times its mass) is stable once m_a exceeds the true added mass.
    pub fn accelerate(&mut self, body_force: Vector) {
        for (s, d) in self.solids.iter_mut().zip(&self.deform) {
            let (mut a, mut alpha) = s.body.free_accelerations(&s.loads, body_force);
            let mut inertia = s.body.inertia;
            if let Some(d) = d {
                let r = d.recoil;
                inertia = s.body.inertia * r.inertia_ratio;
                alpha =
                    (s.loads.torque - s.body.inertia * r.inertia_rate * s.state.omega) / inertia;
            }
            let [mx, my, ia] = s.body.added_mass;
            if mx > 0.0 || my > 0.0 {
                let m = s.body.mass;
                let rot = Rotation::new(s.state.angle + d.as_ref().map_or(0.0, |d| d.state.angle));
                let full = rot.apply_inverse(body_force + s.loads.force / m);
                let prev = rot.apply_inverse(s.state.acc);
                // Only the free components are written below.
                a = rot.apply(Vector::new(
                    (m * full.x + mx * prev.x) / (m + mx),
                    (m * full.y + my * prev.y) / (m + my),
                ));
            }
            if ia > 0.0 && s.body.dofs[2].is_free() {
                alpha = (inertia * alpha + ia * s.state.alpha) / (inertia + ia);
            }
            for k in 0..3 {
                if s.body.dofs[k].is_free() {
                    match k {
                        0 => s.state.acc.x = a.x,
                        1 => s.state.acc.y = a.y,
                        _ => s.state.alpha = alpha,
                    }
                }
            }
        }
    }

    /// Saves the start-of-step states.
    pub fn save_start(&mut self) {
        for s in &mut self.solids {
            s.start = s.state;
            s.loads_start = s.loads;
        }
        for d in self.deform.iter_mut().flatten() {
            d.save_start();
        }
    }

    /// Back to the start-of-step states (a failed step).
    pub fn restore_start(&mut self, t: Real) {
        for s in &mut self.solids {
            s.state = s.start;
            s.loads = s.loads_start;
        }
        for d in self.deform.iter_mut().flatten() {
            d.restore_start();
        }
        self.time = t;
        self.place();
    }

    /// A Runge–Kutta stage update of the free DOFs, mirroring the fluid's (spec §11): the stage's
    /// rates k = (V, ω, dV/dt, dω/dt) are added to the weighted sum with weight `w`; the state becomes
    /// start + `c`·Δt·k (stages 1–3) or start + Δt·Σ (the last). Kinematic DOFs are then set at time
    /// `t_next`.
    #[allow(clippy::too_many_arguments)]
    pub fn rk_stage(
        &mut self,
        first: bool,
        last: bool,
        w: Real,
        c: Real,
        dt: Real,
        t_step: Real,
        t_next: Real,
    ) {
        for s in &mut self.solids {
            let k = s.state;
            if first {
                s.sum = BodyState::default();
            }
            s.sum.pos += k.vel * w;
            s.sum.angle += k.omega * w;
            s.sum.vel += k.acc * w;
            s.sum.omega += k.alpha * w;
            let s0 = s.start;
            let mut next = k;
            if last {
                next.pos = s0.pos + s.sum.pos * dt;
                next.angle = s0.angle + s.sum.angle * dt;
                next.vel = s0.vel + s.sum.vel * dt;
                next.omega = s0.omega + s.sum.omega * dt;
            } else {
                next.pos = s0.pos + k.vel * (c * dt);
                next.angle = s0.angle + k.omega * (c * dt);
                next.vel = s0.vel + k.acc * (c * dt);
                next.omega = s0.omega + k.alpha * (c * dt);
            }
            s.state = next;
            s.body
                .apply_kinematic_dofs(&mut s.state, &s0, t_next, t_step, s.input_rate);
        }
        for d in self.deform.iter_mut().flatten() {
            d.rk_stage(first, last, w, c, dt);
        }
        self.time = t_next;
    }

    /// The leapfrog's drift to the midpoint (r½ = r + Δt/2 V, V½ = V + Δt/2 a) and, after the
    /// evaluation there, the kick and second drift (V' = V + Δt a½, r' = r + Δt/2 (V + V')).
    pub fn leapfrog(&mut self, kick: bool, dt: Real, t_step: Real, t_next: Real) {
        let half = 0.5 * dt;
        for s in &mut self.solids {
            let s0 = s.start;
            let k = s.state;
            let mut next = k;
            if kick {
                let v1 = s0.vel + k.acc * dt;
                let w1 = s0.omega + k.alpha * dt;
                next.pos = s0.pos + (s0.vel + v1) * half;
                next.angle = s0.angle + (s0.omega + w1) * half;
                next.vel = v1;
                next.omega = w1;
            } else {
                next.pos = s0.pos + s0.vel * half;
                next.angle = s0.angle + s0.omega * half;
                next.vel = s0.vel + s0.acc * half;
                next.omega = s0.omega + s0.alpha * half;
            }
            s.state = next;
            s.body
                .apply_kinematic_dofs(&mut s.state, &s0, t_next, t_step, s.input_rate);
        }
        for d in self.deform.iter_mut().flatten() {
            d.leapfrog(kick, dt);
        }
        self.time = t_next;
    }

    /// After a completed step: the added-mass watch (spec §9). A free DOF whose acceleration changed
    /// sign and grew by more than [`ADDED_MASS_GROWTH`] for [`ADDED_MASS_FLIPS`] steps in a row, while
    /// above `floor`, is the explicit coupling going unstable. Returns (solid, DOF, acceleration) of
    /// the first such DOF, or of a non-finite state.
    pub fn added_mass_check(&mut self, floor: Real) -> Option<(usize, usize, Real)> {
        for (b, s) in self.solids.iter_mut().enumerate() {
            for k in 0..3 {
                if !s.body.dofs[k].is_free() {
                    continue;
                }
                let (q, v, a) = s.state.dof(k);
                if !(q.is_finite() && v.is_finite() && a.is_finite()) {
                    return Some((b, k, a));
                }
                let (prev, flips) = &mut s.watch[k];
                let growing = a * *prev < 0.0 && a.abs() > ADDED_MASS_GROWTH * prev.abs();
                *flips = if growing && a.abs() > floor {
                    *flips + 1
                } else {
                    0
                };
                *prev = a;
                if *flips >= ADDED_MASS_FLIPS {
                    return Some((b, k, a));
                }
            }
        }
        None
    }

    /// Clears the added-mass watch (after a restore).
    pub fn reset_watch(&mut self) {
        for s in &mut self.solids {
            s.watch = [(0.0, 0); 3];
        }
    }

    /// The solids' momentum Σ M V (each solid's mass times its centre's velocity; a fixed solid
    /// adds nothing, and a wall enclosure, whose mass is not finite, is left out rather than
    /// turning the sum into NaN).
    pub fn momentum(&self) -> Vector {
        self.solids
            .iter()
            .filter(|s| s.body.mass.is_finite())
            .fold(Vector::zeros(), |p, s| p + s.state.vel * s.body.mass)
    }

    /// The solids' states, for saving.
    pub fn states(&self) -> impl Iterator<Item = BodyState> + '_ {
        self.solids.iter().map(|s| s.state)
    }

    /// The deforming solids' states, for saving (scene order of the deforming solids).
    pub fn deformation_states(&self) -> impl Iterator<Item = DeformationState> + '_ {
        self.deform.iter().flatten().map(|d| d.state)
    }

    /// Restores saved states at time t (same solids, same order; `deformations` for the deforming
    /// solids in order).
    pub fn set_states(&mut self, states: &[BodyState], deformations: &[DeformationState], t: Real) {
        for (s, st) in self.solids.iter_mut().zip(states) {
            s.state = *st;
            s.start = *st;
        }
        for (d, st) in self.deform.iter_mut().flatten().zip(deformations) {
            d.set_state(*st);
        }
        self.reset_watch();
        self.time = t;
        self.place();
    }

    /// How many solids deform.
    pub fn deforming(&self) -> usize {
        self.deform.iter().flatten().count()
    }

    /// Sets the kinematic DOFs at time t (used at start-up and after a restore).
    pub fn set_kinematics(&mut self, t: Real) {
        for s in &mut self.solids {
            let s0 = s.state;
            s.body
                .apply_kinematic_dofs(&mut s.state, &s0, t, t, s.input_rate);
        }
        self.time = t;
        self.place();
    }

    /// After a completed step of size `dt` ending at t: the deforming solids' period averages of
    /// the pressure thrust, the speed along the heading relative to `stream` (the undisturbed
    /// fluid's velocity) and the power (spec §10, issue 5's `froude_efficiency`).
    pub fn after_step(&mut self, t: Real, dt: Real, stream: Vector) {
        for (s, d) in self.solids.iter().zip(self.deform.iter_mut()) {
            if let Some(d) = d {
                let e = d.heading(s.state.angle);
                let phase = d.phase(t);
                let thrust = s.loads.pressure_force.dot(&e);
                let speed = (s.state.vel - stream).dot(&e);
                d.state
                    .propulsion
                    .add(phase, dt, thrust, speed, s.loads.power);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// A tank's walls (infinite mass, at rest) leave the solids' momentum at zero instead of
    /// 0 · ∞ = NaN; a free body beside them still counts.
    #[test]
    fn walls_leave_the_solids_momentum_finite() {
        let tank = Scene::load("hydrostatic", &["resolution.particles=10".into()]).unwrap();
        let b = Boundary::new(&tank.solids()).unwrap();
        assert_eq!(b.momentum(), Vector::zeros());
        let boxed = Scene::load("floating_body", &["resolution.particles=10".into()]).unwrap();
        let mut b = Boundary::new(&boxed.solids()).unwrap();
        for s in &mut b.solids {
            s.state.vel = Vector::new(0.0, -1.0);
        }
        let p = b.momentum();
        assert!(p.x == 0.0 && p.y < 0.0 && p.y.is_finite(), "{p}");
    }

    /// An undulating body's ghosts take their volumes from the deformation's area ratio: on a
    /// bent fish they differ from the straight body's by more than 1 % on the outer rows, while
    /// their sum, the body's area, stays what it was (the rows come in pairs at ±η, whose ratios
    /// 1 ∓ κη add up to 2).
    #[test]
    fn a_bent_fishs_ghost_volumes_follow_its_area() {
        let scene = Scene::load("fish_free", &["resolution.particles=40".into()]).unwrap();
        let mut b = Boundary::new(&scene.solids()).unwrap();
        let straight: Real = b.volume.iter().sum();
        b.time = 1.3;
        b.place();
        let bent: Real = b.volume.iter().sum();
        assert!(
            (bent / straight - 1.0).abs() < 1e-12,
            "{bent} against {straight}"
        );
        let most = b
            .volume
            .iter()
            .zip(&b.volume0)
            .map(|(v, v0)| (v / v0 - 1.0).abs())
            .fold(0.0, Real::max);
        assert!(
            most > 0.01 && most < 0.5,
            "largest change of a ghost's volume {most}"
        );
    }
}
