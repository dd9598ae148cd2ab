//! The ghosts of an undulating body (spec §10): each keeps its material coordinates (s, η) and is
//! placed on the deformed midline at every Runge–Kutta stage, with the deformation's velocity and
//! acceleration, after the recoil correction.
//!
//! Recoil correction. The raw deformation p_i(t) (body frame, [`Midline::point`]) moves the ghosts'
//! centroid c = Σ m_i p_i / Σ m_i (m_i the ghost's share of the mass, its volume in the straight
//! body) and carries an angular momentum about it. Relative to the centroid,
//! q_i = p_i − c, w_i = ṗ_i − ċ, a'_i = p̈_i − c̈, so Σ m_i q_i = Σ m_i w_i = 0: no linear
//! momentum. With J = Σ m_i |q_i|² and L = Σ m_i q_i × w_i, the frame turns at
//! ω_d = −L/J (θ_d = ∫ ω_d dt, integrated in the solver's stages), and the corrected motion
//! Q_i = R(θ_d) q_i, W_i = R(θ_d)(w_i + ω_d ẑ × q_i),
//! A_i = R(θ_d)(a'_i + 2 ω_d ẑ × w_i + α_d ẑ × q_i − ω_d² q_i)
//! has Σ m_i Q_i × W_i = L + ω_d J = 0. The rigid DOFs then move the corrected shape: the free ones by
//! the fluid's loads alone. The angular part applies only when the angle DOF is free (a fixed or
//! prescribed angle holds the frame, as in the published surge-only set-up).

use crate::body::rigid::cross;
use crate::body::undulation::{Midline, PointMotion};
use crate::body::{Undulation, UndulationInput, UndulationState};
use crate::math::{perp, Real, Rotation, Vector, PI};

/// Segments of the centreline polyline ([`Deformation::centreline`]) that the midline cut tests
/// (`sph::visibility`): L/64 is under Δx/2 up to 128 particles per L, and the chord of the
/// undulation's curvature over such a segment is far below Δx.
pub const CENTRELINE_SEGMENTS: usize = 64;

/// What a deformation carries from step to step (saved with the solver state).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeformationState {
    /// The inputs' ramps and the phase.
    pub undulation: UndulationState,
    /// The recoil angle θ_d.
    pub angle: Real,
    /// The period averages of the propulsion.
    pub propulsion: Propulsion,
}

/// Period averages of an undulating body's propulsion: sums over the current undulation period
/// and the results of the last complete one.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Propulsion {
    /// ⌊φ/2π⌋ of the period being summed.
    pub cycle: Real,
    /// Σ Δt over the current period.
    pub time: Real,
    /// Σ T_p Δt: the pressure force along the heading.
    pub thrust: Real,
    /// Σ U Δt: the speed along the heading relative to the undisturbed fluid.
    pub speed: Real,
    /// Σ P Δt: the power spent on the fluid.
    pub power: Real,
    /// η_F = ⟨T_p⟩⟨U⟩/⟨P⟩ over the last complete period (0 before the first).
    pub froude_efficiency: Real,
    /// ⟨T_p⟩ over the last complete period.
    pub mean_thrust: Real,
    /// ⟨U⟩ over the last complete period.
    pub mean_speed: Real,
    /// ⟨P⟩ over the last complete period.
    pub mean_power: Real,
}

impl Propulsion {
    /// Adds one completed step of size `dt` at phase `phase` (after it): pressure thrust `thrust`,
    /// relative speed `speed`, power `power`. Closes the period when the phase passes 2π k.
    pub fn add(&mut self, phase: Real, dt: Real, thrust: Real, speed: Real, power: Real) {
        let cycle = (phase / (2.0 * PI)).floor();
        if cycle > self.cycle && self.time > 0.0 {
            let n = self.time;
            self.mean_thrust = self.thrust / n;
            self.mean_speed = self.speed / n;
            self.mean_power = self.power / n;
            self.froude_efficiency = if self.mean_power.abs() > 0.0 {
                self.mean_thrust * self.mean_speed / self.mean_power
            } else {
                0.0
            };
            (self.time, self.thrust, self.speed, self.power) = (0.0, 0.0, 0.0, 0.0);
        }
        self.cycle = self.cycle.max(cycle);
        self.time += dt;
        self.thrust += thrust * dt;
        self.speed += speed * dt;
        self.power += power * dt;
    }
}

/// The recoil correction of the last evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Recoil {
    /// ω_d.
    pub omega: Real,
    /// dω_d/dt.
    pub alpha: Real,
    /// J(t)/J(0): the body's moment of inertia scales with it.
    pub inertia_ratio: Real,
    /// dJ/dt / J(0).
    pub inertia_rate: Real,
}

/// One undulating solid's deformation.
#[derive(Debug, Clone, PartialEq)]
pub struct Deformation {
    /// The constants.
    pub undulation: Undulation,
    /// Ramps, phase, θ_d and the period averages.
    pub state: DeformationState,
    /// Whether the angular correction applies (the angle DOF is free).
    pub turns: bool,
    /// The correction of the last evaluation.
    pub recoil: Recoil,
    material: Vec<Vector>,
    /// Per ghost: its share of the body's mass (its volume over the mean volume), the weight of
    /// the centroid and of the recoil sums.
    weight: Vec<Real>,
    midline: Midline,
    /// The corrected midline r(s), 0 ≤ s ≤ L, relative to the centroid in the body axes, at
    /// [`CENTRELINE_SEGMENTS`] + 1 points (placed like the ghosts' Q).
    centreline: Vec<Vector>,
    /// Body-frame (Q, W, A) per ghost after the last evaluation.
    motion: Vec<PointMotion>,
    /// Per ghost: the deformation's area ratio J = 1 − κ η at the last evaluation
    /// ([`Midline::area_ratio`]); its volume is J times its volume in the straight body.
    area: Vec<Real>,
    /// The uncorrected ghosts' centroid and its velocity at the last evaluation (body axes).
    centroid: (Vector, Vector),
    j0: Real,
    angle_start: Real,
    angle_sum: Real,
}

impl Deformation {
    /// The deformation of a solid whose ghosts have material coordinates `material` (s, η) and
    /// volumes `volume` in the straight body (the mass each stands for).
    pub fn new(
        undulation: Undulation,
        material: Vec<Vector>,
        volume: &[Real],
        turns: bool,
    ) -> Self {
        let n = material.len();
        let mean = volume.iter().sum::<Real>() / n.max(1) as Real;
        let weight = if mean > 0.0 && volume.len() == n {
            volume.iter().map(|v| v / mean).collect()
        } else {
            vec![1.0; n]
        };
        let mut d = Deformation {
            undulation,
            state: DeformationState {
                undulation: undulation.initial_state(),
                ..Default::default()
            },
            turns,
            recoil: Recoil::default(),
            material,
            weight,
            midline: Midline::new(undulation.length),
            centreline: vec![Vector::zeros(); CENTRELINE_SEGMENTS + 1],
            motion: vec![PointMotion::default(); n],
            area: vec![1.0; n],
            centroid: (Vector::zeros(), Vector::zeros()),
            j0: 1.0,
            angle_start: 0.0,
            angle_sum: 0.0,
        };
        d.evaluate(0.0);
        d.j0 = d.second_moment().max(Real::MIN_POSITIVE);
        d.evaluate(0.0);
        d
    }

    fn second_moment(&self) -> Real {
        self.motion
            .iter()
            .zip(&self.weight)
            .map(|(m, w)| w * m.pos.norm_squared())
            .sum()
    }

    /// Places the deformation at time t: fills [`Self::motion`] with the corrected body-frame
    /// position, velocity and acceleration of every ghost relative to the centroid.
    pub fn evaluate(&mut self, t: Real) {
        let w = self.undulation.wave_time(&self.state.undulation, t);
        self.midline.fill(&w);
        let n = self.material.len().max(1) as Real;
        let (mut c, mut cv, mut ca) = (Vector::zeros(), Vector::zeros(), Vector::zeros());
        for (((m, a), x), &wt) in self
            .motion
            .iter_mut()
            .zip(&mut self.area)
            .zip(&self.material)
            .zip(&self.weight)
        {
            *m = self.midline.point(x.x, x.y);
            *a = self.midline.area_ratio(x.x, x.y);
            c += wt * m.pos;
            cv += wt * m.vel;
            ca += wt * m.acc;
        }
        let (c, cv, ca) = (c / n, cv / n, ca / n);
        self.centroid = (c, cv);
        let (mut j, mut dj, mut l, mut dl) = (0.0, 0.0, 0.0, 0.0);
        for (m, &wt) in self.motion.iter_mut().zip(&self.weight) {
            m.pos -= c;
            m.vel -= cv;
            m.acc -= ca;
            j += wt * m.pos.norm_squared();
            dj += 2.0 * wt * m.pos.dot(&m.vel);
            l += wt * cross(m.pos, m.vel);
            dl += wt * cross(m.pos, m.acc);
        }
        let j = j.max(Real::MIN_POSITIVE);
        let (omega, alpha) = if self.turns {
            (-l / j, -(dl * j - l * dj) / (j * j))
        } else {
            (0.0, 0.0)
        };
        let rot = Rotation::new(self.state.angle);
        let ds = self.undulation.length / CENTRELINE_SEGMENTS as Real;
        for (k, q) in self.centreline.iter_mut().enumerate() {
            *q = rot.apply(self.midline.point(k as Real * ds, 0.0).pos - c);
        }
        for m in &mut self.motion {
            let (q, u, a) = (m.pos, m.vel, m.acc);
            m.pos = rot.apply(q);
            m.vel = rot.apply(u + omega * perp(q));
            m.acc = rot.apply(a + 2.0 * omega * perp(u) + alpha * perp(q) - omega * omega * q);
        }
        self.recoil = Recoil {
            omega,
            alpha,
            inertia_ratio: j / self.j0,
            inertia_rate: dj / self.j0,
        };
    }

    /// The corrected midline of the last evaluation, relative to the centroid in the body axes
    /// (world: r_c + R(θ) q).
    pub fn centreline(&self) -> &[Vector] {
        &self.centreline
    }

    /// The corrected position and velocity, relative to the centroid in the body axes, of the
    /// material point (s, η) at the last evaluation: the same map as the ghosts' (Q, W) in
    /// [`Self::evaluate`], for a point that is not a ghost (an outline point, for output).
    pub fn material_point(&self, material: Vector) -> (Vector, Vector) {
        let m = self.midline.point(material.x, material.y);
        let (q, u) = (m.pos - self.centroid.0, m.vel - self.centroid.1);
        let rot = Rotation::new(self.state.angle);
        (rot.apply(q), rot.apply(u + self.recoil.omega * perp(q)))
    }

    /// The corrected body-frame motion of this solid's ghost `i` (relative to the centroid).
    #[inline]
    pub fn motion(&self, i: usize) -> &PointMotion {
        &self.motion[i]
    }

    /// The area ratio J of this solid's ghost `i` at the last evaluation (its volume's factor).
    #[inline]
    pub fn area_ratio(&self, i: usize) -> Real {
        self.area[i]
    }

    /// Sets an input's target from time t on (ramped).
    pub fn set_input(&mut self, which: UndulationInput, value: Real, t: Real) {
        self.undulation
            .set_input(&mut self.state.undulation, which, value, t);
    }

    /// The phase φ(t).
    pub fn phase(&self, t: Real) -> Real {
        self.undulation.phase(&self.state.undulation, t)
    }

    /// The heading (unit vector from the tail to the head) of a body at rigid angle θ.
    pub fn heading(&self, angle: Real) -> Vector {
        let a = angle + self.state.angle;
        -Vector::new(a.cos(), a.sin())
    }

    /// Saves θ_d at the start of a step.
    pub fn save_start(&mut self) {
        self.angle_start = self.state.angle;
    }

    /// Back to the start of the step.
    pub fn restore_start(&mut self) {
        self.state.angle = self.angle_start;
    }

    /// A Runge–Kutta stage of θ_d, as [`super::boundary::Boundary::rk_stage`] does for the DOFs.
    pub fn rk_stage(&mut self, first: bool, last: bool, w: Real, c: Real, dt: Real) {
        let k = self.recoil.omega;
        if first {
            self.angle_sum = 0.0;
        }
        self.angle_sum += k * w;
        self.state.angle = if last {
            self.angle_start + self.angle_sum * dt
        } else {
            self.angle_start + k * c * dt
        };
    }

    /// The leapfrog's drift (θ½ = θ + Δt/2 ω) and, after the kick, θ' = θ + Δt ω½.
    pub fn leapfrog(&mut self, kick: bool, dt: Real) {
        let k = self.recoil.omega;
        self.state.angle = if kick {
            self.angle_start + k * dt
        } else {
            self.angle_start + 0.5 * k * dt
        };
    }

    /// Continues from a saved state.
    pub fn set_state(&mut self, state: DeformationState) {
        self.state = state;
        self.angle_start = state.angle;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A NACA0012-like ghost cloud of unit length on a lattice of spacing 0.02.
    fn fish(turns: bool) -> Deformation {
        let und = Undulation {
            length: 1.0,
            startup_time: 0.5,
            ramp_time: 0.25,
            initial: [0.1, 1.0, 1.0, 0.0],
            bounds: [(0.0, 0.15), (0.0, 3.0), (0.5, 2.0), (-1.0, 1.0)],
            head: Vector::new(-0.4, 0.0),
            phase: 0.0,
        };
        let mut material = Vec::new();
        for i in 0..50 {
            for j in -3..=3 {
                let s = (i as Real + 0.5) * 0.02;
                let eta = j as Real * 0.01;
                if eta.abs() <= crate::body::shape::naca_half_thickness(s, 1.0, 0.12, false) + 0.01
                {
                    material.push(Vector::new(s, eta));
                }
            }
        }
        let volume = vec![1.0; material.len()];
        Deformation::new(und, material, &volume, turns)
    }

    #[test]
    fn the_deformation_carries_no_momentum() {
        let mut d = fish(true);
        d.set_input(UndulationInput::Bias, 0.4, 0.3);
        d.state.angle = 0.2;
        for &t in &[0.1, 0.4, 0.77, 1.3] {
            d.evaluate(t);
            let (mut p, mut l) = (Vector::zeros(), 0.0);
            let mut scale = 0.0;
            for m in &d.motion {
                p += m.vel;
                l += cross(m.pos, m.vel);
                scale += m.vel.norm() * m.pos.norm();
            }
            assert!(
                p.norm() < 1e-12 * d.motion.len() as Real,
                "linear momentum {p:?}"
            );
            assert!(
                l.abs() < 1e-12 * scale.max(1.0),
                "angular momentum {l} (scale {scale})"
            );
            assert!(d.recoil.omega != 0.0 || t < 0.2);
        }
    }

    /// Ghosts of unequal volume: the momentum that vanishes is the volume-weighted one.
    #[test]
    fn unequal_ghosts_carry_no_weighted_momentum() {
        let base = fish(true);
        let n = base.material.len();
        let volume: Vec<Real> = (0..n).map(|i| 0.5 + (i % 5) as Real * 0.3).collect();
        let mut d = Deformation::new(base.undulation, base.material.clone(), &volume, true);
        d.set_input(UndulationInput::Bias, 0.4, 0.3);
        for &t in &[0.4, 0.77, 1.3] {
            d.evaluate(t);
            let (mut p, mut l, mut scale) = (Vector::zeros(), 0.0, 0.0);
            let mut c = Vector::zeros();
            for (m, v) in d.motion.iter().zip(&volume) {
                p += *v * m.vel;
                c += *v * m.pos;
                l += v * cross(m.pos, m.vel);
                scale += v * m.vel.norm() * m.pos.norm();
            }
            assert!(p.norm() < 1e-12 * n as Real, "linear momentum {p:?}");
            assert!(c.norm() < 1e-12 * n as Real, "centroid {c:?}");
            assert!(l.abs() < 1e-12 * scale.max(1.0), "angular momentum {l}");
            // The unweighted sums do not vanish: the weights are what the test checks.
            let q: Vector = d.motion.iter().map(|m| m.vel).sum();
            assert!(q.norm() > 1e-6, "the test's volumes should matter");
        }
    }

    #[test]
    fn the_corrected_rates_are_consistent() {
        let mut d = fish(true);
        d.set_input(UndulationInput::Frequency, 1.5, 0.6);
        let (t, e) = (0.71, 1e-5);
        // θ_d held: the rates of Q at fixed θ_d are W minus the frame's turn; integrate it instead
        // by finite differences of the uncorrected frame with θ_d following ω_d.
        d.state.angle = 0.0;
        d.evaluate(t);
        let mid = d.motion.clone();
        let omega = d.recoil.omega;
        d.state.angle = -omega * e;
        d.evaluate(t - e);
        let before = d.motion.clone();
        d.state.angle = omega * e;
        d.evaluate(t + e);
        let after = d.motion.clone();
        for i in (0..mid.len()).step_by(7) {
            let v = (after[i].pos - before[i].pos) / (2.0 * e);
            assert!(
                (v - mid[i].vel).norm() < 1e-4,
                "ghost {i}: {v:?} vs {:?}",
                mid[i].vel
            );
        }
    }

    #[test]
    fn without_turning_only_the_centroid_is_removed() {
        let mut d = fish(false);
        d.evaluate(0.9);
        assert_eq!(d.recoil.omega, 0.0);
        let p: Vector = d.motion.iter().map(|m| m.vel).sum();
        assert!(p.norm() < 1e-12 * d.motion.len() as Real);
    }

    #[test]
    fn periods_close_at_each_turn_of_the_phase() {
        let mut pr = Propulsion::default();
        let dt = 0.01;
        for k in 1..=250 {
            let phase = 2.0 * PI * k as Real * dt;
            pr.add(phase, dt, 2.0, 0.5, 4.0);
        }
        assert!((pr.froude_efficiency - 0.25).abs() < 1e-12);
        assert!((pr.mean_thrust - 2.0).abs() < 1e-12);
    }
}
