//! The undulation of a fish-like body's midline (spec §10): the travelling wave
//! h(s, t) = h_max a1(s) a2(t) sin(2π s/λ − φ(t)) plus a turning bias, the inputs that change it
//! while the body swims, and the deformed midline that keeps its arc length.
//!
//! Everything here is in the body frame (s from the head along the undeformed chord, η across it)
//! and a closed-form function of time between two input changes, so the ghosts' position, velocity
//! and acceleration at any Runge–Kutta stage time come from the same formulas:
//!
//! * a change of an input at time t_c restarts that input's [`Ramp`], a cubic from the current value
//!   and rate to the new target over the ramp time, so every input is C¹ in time and the surface
//!   velocity never jumps; the acceleration stays bounded;
//! * the phase is integrated, φ(t) = φ(t_c) + 2π ∫ f dt, so a frequency change never moves the
//!   surface;
//! * the midline r(s) = (X(s), h(s)) with X(s) = ∫₀ˢ √(1 − h_s²) ds' keeps its arc length; a material
//!   point sits at r(s) + η n(s), n = (−h_s, √(1 − h_s²)).

use crate::math::{Real, Vector, PI};

/// The head part that does not undulate: a1(s) = 0 for s ≤ `HEAD_FRACTION` L (spec §10).
pub const HEAD_FRACTION: Real = 0.2;
/// Largest midline slope |∂h/∂s| the arc-length construction accepts; steeper slopes (inputs at
/// their bounds combined) are clipped there so that √(1 − h_s²) stays real.
pub const MAX_SLOPE: Real = 0.95;
/// Segments of the midline table over the body length.
pub const MIDLINE_SEGMENTS: usize = 400;

/// One of the controller inputs of an undulating body (issue 5): `<body>.amplitude`, …
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UndulationInput {
    /// h_max / L.
    Amplitude,
    /// f = 1/T (Hz).
    Frequency,
    /// λ / L.
    Wavelength,
    /// A constant midline curvature offset, κ L (turning).
    Bias,
}

impl UndulationInput {
    /// Every input, in value-reference order.
    pub const ALL: [Self; 4] = [
        Self::Amplitude,
        Self::Frequency,
        Self::Wavelength,
        Self::Bias,
    ];

    /// Index into the per-input arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name suffix after `<body>.`.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Amplitude => "amplitude",
            Self::Frequency => "frequency",
            Self::Wavelength => "wavelength",
            Self::Bias => "bias",
        }
    }

    /// SI unit.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Frequency => "Hz",
            _ => "1",
        }
    }

    /// What it sets.
    pub fn description(self) -> &'static str {
        match self {
            Self::Amplitude => "tail-beat amplitude h_max over the body length (ramped)",
            Self::Frequency => "undulation frequency 1/T (the phase is integrated; ramped)",
            Self::Wavelength => "body-wave length over the body length (ramped)",
            Self::Bias => "midline curvature offset times the body length, for turning (ramped)",
        }
    }
}

/// A C¹ transition of one input: the cubic Hermite from (`from`, `slope`) at `start` to (`to`, 0)
/// at `start + duration`, constant `to` afterwards.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ramp {
    /// When the transition began (s).
    pub start: Real,
    /// The value then.
    pub from: Real,
    /// The rate then.
    pub slope: Real,
    /// The target.
    pub to: Real,
    /// The transition time (0: a step, only used before the motion starts).
    pub duration: Real,
}

impl Ramp {
    /// A constant value.
    pub fn constant(value: Real) -> Self {
        Ramp {
            start: 0.0,
            from: value,
            slope: 0.0,
            to: value,
            duration: 0.0,
        }
    }

    fn unit_time(&self, t: Real) -> Option<Real> {
        if self.duration > 0.0 && t < self.start + self.duration {
            Some(((t - self.start) / self.duration).max(0.0))
        } else {
            None
        }
    }

    /// (p, dp/dt, d²p/dt²) at time t.
    pub fn eval(&self, t: Real) -> (Real, Real, Real) {
        let Some(u) = self.unit_time(t) else {
            return (self.to, 0.0, 0.0);
        };
        let d = self.duration;
        let (a, b, c) = (self.from, self.slope * d, self.to);
        let (u2, u3) = (u * u, u * u * u);
        let p =
            (2.0 * u3 - 3.0 * u2 + 1.0) * a + (u3 - 2.0 * u2 + u) * b + (3.0 * u2 - 2.0 * u3) * c;
        let dp =
            (6.0 * u2 - 6.0 * u) * a + (3.0 * u2 - 4.0 * u + 1.0) * b + (6.0 * u - 6.0 * u2) * c;
        let ddp = (12.0 * u - 6.0) * a + (6.0 * u - 4.0) * b + (6.0 - 12.0 * u) * c;
        (p, dp / d, ddp / (d * d))
    }

    /// ∫ p dt from `start` to t (t ≥ start).
    pub fn integral(&self, t: Real) -> Real {
        let d = self.duration;
        if d <= 0.0 {
            return self.to * (t - self.start);
        }
        let u = ((t - self.start) / d).clamp(0.0, 1.0);
        let (u2, u3, u4) = (u * u, u * u * u, u * u * u * u);
        let (a, b, c) = (self.from, self.slope * d, self.to);
        let cubic = (0.5 * u4 - u3 + u) * a
            + (0.25 * u4 - 2.0 / 3.0 * u3 + 0.5 * u2) * b
            + (u3 - 0.5 * u4) * c;
        d * cubic + self.to * (t - self.start - d).max(0.0)
    }

    /// Restarts at time t from the current value and rate towards `to` over `duration`.
    pub fn retarget(&mut self, t: Real, to: Real, duration: Real) {
        let (p, dp, _) = self.eval(t);
        *self = Ramp {
            start: t,
            from: p,
            slope: dp,
            to,
            duration,
        };
    }
}

/// The constants of an undulating body (spec §10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Undulation {
    /// Body length L (the chord).
    pub length: Real,
    /// Start-up time t0 of the ramp a2 (0: no start-up ramp).
    pub startup_time: Real,
    /// Time over which an input change is ramped.
    pub ramp_time: Real,
    /// The inputs at t = 0 (amplitude, frequency, wavelength, bias).
    pub initial: [Real; 4],
    /// The accepted range of each input.
    pub bounds: [(Real, Real); 4],
    /// The head (s = 0, η = 0) relative to the body's centre of mass, in the undeformed body frame.
    pub head: Vector,
    /// The phase φ at t = 0 (rad): the wave's offset against another body's (a school).
    pub phase: Real,
}

/// The time-dependent state of an undulation: one ramp per input and the phase at the start of the
/// frequency ramp. Saved with the solver state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UndulationState {
    /// Amplitude, frequency, wavelength, bias.
    pub ramps: [Ramp; 4],
    /// φ at `ramps[1].start`.
    pub phase0: Real,
}

/// A quantity and its first two time derivatives.
pub type Jet = [Real; 3];

/// The time functions of the wave at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WaveTime {
    /// Lateral amplitude A = h_max L a2(t) (m) and its rates.
    pub amplitude: Jet,
    /// Wave number k = 2π/λ (1/m) and its rates.
    pub wavenumber: Jet,
    /// Phase φ (rad) and its rates.
    pub phase: Jet,
    /// Bias curvature κ (1/m) and its rates.
    pub curvature: Jet,
}

/// a2(t) = t/t0 − sin(2π t/t0)/(2π) for t ≤ t0, 1 afterwards, with its rates (spec §10).
pub fn startup_ramp(t: Real, t0: Real) -> Jet {
    if t0 <= 0.0 || t >= t0 {
        return [1.0, 0.0, 0.0];
    }
    let t = t.max(0.0);
    let w = 2.0 * PI / t0;
    [
        t / t0 - (w * t).sin() / (2.0 * PI),
        (1.0 - (w * t).cos()) / t0,
        w * (w * t).sin() / t0,
    ]
}

/// a1(s) = ((s/L − 0.2)/0.8)² behind 0.2 L, 0 ahead of it (spec §10), and da1/ds.
pub fn envelope(s: Real, length: Real) -> (Real, Real) {
    let x = s / length - HEAD_FRACTION;
    if x <= 0.0 {
        return (0.0, 0.0);
    }
    let d = 1.0 - HEAD_FRACTION;
    ((x / d).powi(2), 2.0 * x / (d * d * length))
}

impl Undulation {
    /// The state at t = 0: every input at its initial value.
    pub fn initial_state(&self) -> UndulationState {
        UndulationState {
            ramps: self.initial.map(Ramp::constant),
            phase0: self.phase,
        }
    }

    /// Sets input `which` to `value` from time t on, ramped over the ramp time (the phase is
    /// carried over a frequency change). No change when `value` is already the target.
    pub fn set_input(
        &self,
        state: &mut UndulationState,
        which: UndulationInput,
        value: Real,
        t: Real,
    ) {
        let k = which.index();
        if state.ramps[k].to == value {
            return;
        }
        if which == UndulationInput::Frequency {
            state.phase0 = self.phase(state, t);
        }
        state.ramps[k].retarget(t, value, self.ramp_time);
    }

    /// φ(t) = φ(t_c) + 2π ∫ f dt.
    pub fn phase(&self, state: &UndulationState, t: Real) -> Real {
        let f = &state.ramps[UndulationInput::Frequency.index()];
        state.phase0 + 2.0 * PI * f.integral(t)
    }

    /// The current value of each input (the ramped values, not the targets).
    pub fn inputs(&self, state: &UndulationState, t: Real) -> [Real; 4] {
        state.ramps.map(|r| r.eval(t).0)
    }

    /// The wave's time functions at t.
    pub fn wave_time(&self, state: &UndulationState, t: Real) -> WaveTime {
        let l = self.length;
        let [amp, freq, wave, bias] = state.ramps.map(|r| r.eval(t));
        let a2 = startup_ramp(t, self.startup_time);
        let amplitude = [
            l * amp.0 * a2[0],
            l * (amp.1 * a2[0] + amp.0 * a2[1]),
            l * (amp.2 * a2[0] + 2.0 * amp.1 * a2[1] + amp.0 * a2[2]),
        ];
        // k = 2π/(λ L): dk = −2π λ'/(λ² L), d²k = 2π (2λ'²/λ³ − λ''/λ²)/L.
        let lam = wave.0.max(1e-6);
        let wavenumber = [
            2.0 * PI / (lam * l),
            -2.0 * PI * wave.1 / (lam * lam * l),
            2.0 * PI * (2.0 * wave.1 * wave.1 / lam.powi(3) - wave.2 / (lam * lam)) / l,
        ];
        let phase = [self.phase(state, t), 2.0 * PI * freq.0, 2.0 * PI * freq.1];
        let curvature = [bias.0 / l, bias.1 / l, bias.2 / l];
        WaveTime {
            amplitude,
            wavenumber,
            phase,
            curvature,
        }
    }
}

/// The lateral displacement at one s: h, h_s and their first two time rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lateral {
    /// h, ∂h/∂t, ∂²h/∂t².
    pub h: Jet,
    /// ∂h/∂s, ∂²h/∂s∂t, ∂³h/∂s∂t².
    pub slope: Jet,
}

/// h(s, t) = A a1(s) sin Φ + κ s²/2 with Φ = k s − φ, and its derivatives (spec §10).
pub fn lateral(w: &WaveTime, s: Real, length: Real) -> Lateral {
    let (a1, da1) = envelope(s, length);
    let [a, da, dda] = w.amplitude;
    let [k, dk, ddk] = w.wavenumber;
    let [ph, dph, ddph] = w.phase;
    let [kap, dkap, ddkap] = w.curvature;
    let arg = k * s - ph;
    let (sn, cs) = arg.sin_cos();
    let (pt, ptt) = (dk * s - dph, ddk * s - ddph);
    // F = a1 sin Φ and its time rates; G = ∂F/∂s = a1' sin Φ + a1 k cos Φ and its time rates.
    let f = a1 * sn;
    let ft = a1 * cs * pt;
    let ftt = a1 * (-sn * pt * pt + cs * ptt);
    let g = da1 * sn + a1 * k * cs;
    let gt = da1 * cs * pt + a1 * (dk * cs - k * sn * pt);
    let gtt = da1 * (-sn * pt * pt + cs * ptt)
        + a1 * (ddk * cs - 2.0 * dk * sn * pt - k * cs * pt * pt - k * sn * ptt);
    let q = 0.5 * s * s;
    Lateral {
        h: [
            a * f + kap * q,
            da * f + a * ft + dkap * q,
            dda * f + 2.0 * da * ft + a * ftt + ddkap * q,
        ],
        slope: [
            a * g + kap * s,
            da * g + a * gt + dkap * s,
            dda * g + 2.0 * da * gt + a * gtt + ddkap * s,
        ],
    }
}

/// One node of the midline table.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Node {
    /// X, ∂X/∂t, ∂²X/∂t².
    x: Jet,
    /// h and its rates.
    y: Jet,
    /// h_s and its rates (clipped at [`MAX_SLOPE`]).
    slope: Jet,
}

/// The tangent's x component c = √(1 − h_s²) and its time rates, from h_s and its rates.
fn tangent_x(slope: Jet) -> Jet {
    let [p, pt, ptt] = slope;
    let c = (1.0 - p * p).sqrt();
    [
        c,
        -p * pt / c,
        -(pt * pt + p * ptt) / c - p * p * pt * pt / (c * c * c),
    ]
}

/// The deformed midline at one instant, tabulated on [`MIDLINE_SEGMENTS`] segments of the body
/// length (X by the trapezoidal rule, whose time rates are the exact rates of the sum).
#[derive(Debug, Clone, PartialEq)]
pub struct Midline {
    length: Real,
    nodes: Vec<Node>,
}

/// A material point's body-frame position, velocity and acceleration from the deformation alone.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointMotion {
    /// Position.
    pub pos: Vector,
    /// Velocity.
    pub vel: Vector,
    /// Acceleration.
    pub acc: Vector,
}

impl Midline {
    /// A table for a body of `length` (straight until [`Self::fill`]).
    pub fn new(length: Real) -> Self {
        let mut m = Midline {
            length,
            nodes: vec![Node::default(); MIDLINE_SEGMENTS + 1],
        };
        m.fill(&WaveTime::default());
        m
    }

    /// Tabulates the midline for the wave at one instant (no allocation).
    pub fn fill(&mut self, w: &WaveTime) {
        let ds = self.length / MIDLINE_SEGMENTS as Real;
        let mut x = [0.0; 3];
        let mut prev_c = [0.0; 3];
        for n in 0..=MIDLINE_SEGMENTS {
            let s = n as Real * ds;
            let lat = lateral(w, s, self.length);
            let mut slope = lat.slope;
            if slope[0].abs() > MAX_SLOPE {
                slope = [MAX_SLOPE.copysign(slope[0]), 0.0, 0.0];
            }
            let c = tangent_x(slope);
            if n > 0 {
                for k in 0..3 {
                    x[k] += 0.5 * ds * (prev_c[k] + c[k]);
                }
            }
            prev_c = c;
            self.nodes[n] = Node { x, y: lat.h, slope };
        }
    }

    /// The motion of the material point (s, η) from the deformation: r(s) + η n(s), extended along
    /// the end tangents for s outside [0, L] (ghosts just off the head and the tail).
    pub fn point(&self, s: Real, eta: Real) -> PointMotion {
        let (ds, u, n, w) = self.segment(s);
        let (a, b) = (&self.nodes[n], &self.nodes[n + 1]);
        let lerp = |p: Jet, q: Jet| [0, 1, 2].map(|k| p[k] + w * (q[k] - p[k]));
        let x = lerp(a.x, b.x);
        let y = lerp(a.y, b.y);
        let slope = lerp(a.slope, b.slope);
        let c = tangent_x(slope);
        // Tangent t = (c, h_s), normal n = (−h_s, c); beyond the ends r(s_end) + (s − s_end) t.
        let along = s - u * ds;
        let pos = Vector::new(x[0] + along * c[0], y[0] + along * slope[0])
            + eta * Vector::new(-slope[0], c[0]);
        let vel = Vector::new(x[1] + along * c[1], y[1] + along * slope[1])
            + eta * Vector::new(-slope[1], c[1]);
        let acc = Vector::new(x[2] + along * c[2], y[2] + along * slope[2])
            + eta * Vector::new(-slope[2], c[2]);
        PointMotion { pos, vel, acc }
    }

    /// The area ratio J = 1 − κ(s) η of the map (s, η) ↦ r(s) + η n(s) (spec §10): with the
    /// midline inextensible, ∂r/∂s = t and ∂n/∂s = −κ t, so a material element ds dη covers
    /// (1 − κ η) ds dη. κ = h_ss / c on the tabulated segment (h_ss from its two nodes' slopes,
    /// c = √(1 − h_s²)); 1 beyond the ends, where the map extends the end tangents rigidly. A
    /// ghost stands for V_j = V_j⁰ J: on the convex side of a bend its row spreads out, on the
    /// concave side it crowds, and its volume follows.
    pub fn area_ratio(&self, s: Real, eta: Real) -> Real {
        let (ds, u, n, w) = self.segment(s);
        if u != s / ds {
            // Beyond the ends (u was clamped).
            return 1.0;
        }
        let (a, b) = (&self.nodes[n], &self.nodes[n + 1]);
        let slope = a.slope[0] + w * (b.slope[0] - a.slope[0]);
        let kappa = (b.slope[0] - a.slope[0]) / ds / (1.0 - slope * slope).sqrt();
        1.0 - kappa * eta
    }

    /// The table's segment at s: (segment length ds, u = s/ds clamped to the table, the segment's
    /// first node n, the weight u − n of its second).
    fn segment(&self, s: Real) -> (Real, Real, usize, Real) {
        let ds = self.length / MIDLINE_SEGMENTS as Real;
        let u = (s / ds).clamp(0.0, MIDLINE_SEGMENTS as Real);
        let n = (u.floor() as usize).min(MIDLINE_SEGMENTS - 1);
        (ds, u, n, u - n as Real)
    }

    /// The body length.
    pub fn length(&self) -> Real {
        self.length
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn saithe() -> Undulation {
        Undulation {
            length: 1.0,
            startup_time: 1.0,
            ramp_time: 0.25,
            initial: [0.083, 1.0, 1.04, 0.0],
            bounds: [(0.0, 0.15), (0.0, 3.0), (0.5, 2.0), (-1.0, 1.0)],
            head: Vector::new(-0.42, 0.0),
            phase: 0.0,
        }
    }

    #[test]
    fn ramps_are_c1_and_their_rates_consistent() {
        let mut r = Ramp::constant(1.0);
        r.retarget(0.5, 2.0, 0.25);
        let old = r;
        r.retarget(0.6, -1.0, 0.25);
        // The new ramp starts from the old one's value and rate.
        let (p0, v0, _) = old.eval(0.6);
        let (p1, v1, _) = r.eval(0.6);
        assert!((p0 - p1).abs() < 1e-15 && (v0 - v1).abs() < 1e-12 && v0 != 0.0);
        let e = 1e-6;
        for &t in &[0.62, 0.7, 0.84, 0.85, 0.9] {
            let (p1, v1, _) = r.eval(t - e);
            let (p2, v2, _) = r.eval(t + e);
            let (_, v, a) = r.eval(t);
            assert!(((p2 - p1) / (2.0 * e) - v).abs() < 1e-3, "rate at {t}");
            if (t - 0.85).abs() > 1e-3 {
                assert!(
                    ((v2 - v1) / (2.0 * e) - a).abs() < 1e-4,
                    "acceleration at {t}"
                );
            }
            assert!((p2 - p1).abs() < 1e-4, "no jump at {t}");
            // The integral's rate is the value.
            let i = (r.integral(t + e) - r.integral(t - e)) / (2.0 * e);
            assert!((i - r.eval(t).0).abs() < 1e-6);
        }
        assert_eq!(r.eval(2.0), (-1.0, 0.0, 0.0));
    }

    #[test]
    fn a_frequency_change_keeps_the_phase_continuous() {
        let u = saithe();
        let mut st = u.initial_state();
        let before = u.phase(&st, 0.7);
        u.set_input(&mut st, UndulationInput::Frequency, 2.5, 0.7);
        assert!((u.phase(&st, 0.7) - before).abs() < 1e-12);
        // The same target twice does not restart the ramp.
        let kept = st;
        u.set_input(&mut st, UndulationInput::Frequency, 2.5, 0.8);
        assert_eq!(st, kept);
        // After the ramp the phase advances at the new frequency.
        let (t1, t2) = (2.0, 2.1);
        let rate = (u.phase(&st, t2) - u.phase(&st, t1)) / (t2 - t1);
        assert!((rate - 2.0 * PI * 2.5).abs() < 1e-9);
    }

    #[test]
    fn the_head_does_not_undulate() {
        let u = saithe();
        let st = u.initial_state();
        let w = u.wave_time(&st, 3.3);
        for k in 0..=20 {
            let s = HEAD_FRACTION * k as Real / 20.0;
            assert_eq!(envelope(s, 1.0).0, 0.0);
            assert_eq!(lateral(&w, s, 1.0).h[0], 0.0);
        }
        assert!(lateral(&w, 0.9, 1.0).h[0].abs() > 0.0);
    }

    #[test]
    fn lateral_rates_match_finite_differences() {
        let u = saithe();
        let mut st = u.initial_state();
        u.set_input(&mut st, UndulationInput::Wavelength, 1.3, 0.4);
        u.set_input(&mut st, UndulationInput::Amplitude, 0.12, 0.45);
        u.set_input(&mut st, UndulationInput::Bias, 0.3, 0.45);
        u.set_input(&mut st, UndulationInput::Frequency, 1.7, 0.5);
        let (t, e) = (0.55, 1e-5);
        for &s in &[0.1, 0.3, 0.6, 0.95] {
            let at = |t: Real| lateral(&u.wave_time(&st, t), s, 1.0);
            let (a, b, m) = (at(t - e), at(t + e), at(t));
            assert!(((b.h[0] - a.h[0]) / (2.0 * e) - m.h[1]).abs() < 1e-6);
            assert!(((b.h[1] - a.h[1]) / (2.0 * e) - m.h[2]).abs() < 1e-4);
            assert!(((b.slope[0] - a.slope[0]) / (2.0 * e) - m.slope[1]).abs() < 1e-6);
            assert!(((b.slope[1] - a.slope[1]) / (2.0 * e) - m.slope[2]).abs() < 1e-3);
            let w = u.wave_time(&st, t);
            let ds = 1e-6;
            let hs = (lateral(&w, s + ds, 1.0).h[0] - lateral(&w, s - ds, 1.0).h[0]) / (2.0 * ds);
            assert!((hs - m.slope[0]).abs() < 1e-6);
        }
    }

    #[test]
    fn the_midline_keeps_its_length_and_its_rates_are_consistent() {
        let u = saithe();
        let st = u.initial_state();
        let mut m = Midline::new(1.0);
        let (t, e) = (1.37, 1e-5);
        m.fill(&u.wave_time(&st, t));
        let mut len = 0.0;
        let mut prev = m.point(0.0, 0.0).pos;
        for k in 1..=1000 {
            let p = m.point(k as Real / 1000.0, 0.0).pos;
            len += (p - prev).norm();
            prev = p;
        }
        assert!((len - 1.0).abs() < 1e-4, "arc length {len}");
        assert!(m.point(1.0, 0.0).pos.y.abs() > 0.01);
        for &(s, eta) in &[(0.05, 0.01), (0.5, -0.03), (0.97, 0.002), (1.01, 0.0)] {
            let mut a = Midline::new(1.0);
            let mut b = Midline::new(1.0);
            a.fill(&u.wave_time(&st, t - e));
            b.fill(&u.wave_time(&st, t + e));
            let (pa, pb, pm) = (a.point(s, eta), b.point(s, eta), m.point(s, eta));
            assert!(((pb.pos - pa.pos) / (2.0 * e) - pm.vel).norm() < 1e-5);
            assert!(((pb.vel - pa.vel) / (2.0 * e) - pm.acc).norm() < 1e-3);
        }
    }

    /// The area ratio is the map's Jacobian: the cross product of its finite-difference
    /// derivatives in s and η, at points on both sides of a bent midline.
    #[test]
    fn the_area_ratio_is_the_jacobian_of_the_map() {
        let u = saithe();
        let st = u.initial_state();
        let mut m = Midline::new(1.0);
        m.fill(&u.wave_time(&st, 1.37));
        let e = 1e-4;
        let mut bent = 0.0_f64;
        for &(s, eta) in &[
            (0.3, 0.04),
            (0.55, -0.05),
            (0.7, 0.03),
            (0.9, -0.01),
            (0.93, 0.01),
        ] {
            let ds = (m.point(s + e, eta).pos - m.point(s - e, eta).pos) / (2.0 * e);
            let de = (m.point(s, eta + e).pos - m.point(s, eta - e).pos) / (2.0 * e);
            let jac = ds.x * de.y - ds.y * de.x;
            let j = m.area_ratio(s, eta);
            assert!((j - jac).abs() < 2e-3, "s {s} eta {eta}: {j} against {jac}");
            bent = bent.max((j - 1.0).abs());
        }
        assert!(
            bent > 0.02,
            "the test points should sit where the midline bends"
        );
        assert_eq!(m.area_ratio(1.02, 0.01), 1.0);
        assert_eq!(m.area_ratio(-0.01, 0.01), 1.0);
    }

    #[test]
    fn the_startup_ramp_is_smooth() {
        let t0 = 0.278;
        assert_eq!(startup_ramp(0.0, t0)[0], 0.0);
        let before = startup_ramp(t0 - 1e-9, t0);
        assert!((before[0] - 1.0).abs() < 1e-8 && before[1].abs() < 1e-6);
        let e = 1e-6;
        let t = 0.1;
        let d = (startup_ramp(t + e, t0)[0] - startup_ramp(t - e, t0)[0]) / (2.0 * e);
        assert!((d - startup_ramp(t, t0)[1]).abs() < 1e-6);
    }
}
