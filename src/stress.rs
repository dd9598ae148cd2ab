//! `sph-cosim stress`: stiff and extreme cases driven through the co-simulation interface
//! ([`Simulation::step`], as a client would). Each case must either run stably with bounded
//! diagnostics or end in a clean, diagnosed stop: a DISCARD whose session is back at the step's
//! start with finite outputs. NaN outputs, a hang (the case's wall budget runs out) or a panic fail
//! the case, and so does an outcome other than the one the envelope table (`docs/stability.md`) records.

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::math::{Real, Vector};
use crate::scene::{apply_overrides, builtin_source};
use crate::session::{Simulation, StepStatus};

/// How a case is expected to end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Expect {
    /// Runs to its end with finite, bounded diagnostics.
    Stable,
    /// Ends in a DISCARD with a diagnostic; the last good state is kept.
    CleanStop,
}

impl Expect {
    /// Name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            Expect::Stable => "stable",
            Expect::CleanStop => "clean stop",
        }
    }
}

/// Half-width of the window around a recorded stop time, as a fraction of it: a clean stop
/// earlier or later than this fails the case.
pub const STOP_WINDOW: Real = 0.15;

/// What a case claims of one plan's run besides its outcome; [`judge`] checks it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Claim {
    /// Session time reached by a clean stop: within `[lo, hi]` (a stable run reaches its end).
    pub stop_window: Option<(Real, Real)>,
    /// Upper bound on the largest |ρ/ρ0 − 1| after a completed step.
    pub max_density_deviation: Real,
    /// Upper bound on the largest max |u|/c0 after a completed step.
    pub max_mach: Real,
}

impl Claim {
    /// A stable run to the end with these bounds.
    pub fn stable(max_density_deviation: Real, max_mach: Real) -> Self {
        Self {
            stop_window: None,
            max_density_deviation,
            max_mach,
        }
    }

    /// A clean stop recorded at session time `at` (window ± [`STOP_WINDOW`]), with these bounds
    /// on the diagnostics before it.
    pub fn stop(at: Real, max_density_deviation: Real, max_mach: Real) -> Self {
        Self {
            stop_window: Some((at * (1.0 - STOP_WINDOW), at * (1.0 + STOP_WINDOW))),
            max_density_deviation,
            max_mach,
        }
    }
}

/// What the controller sends at each communication step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// No inputs.
    None,
    /// Set one input to a value once, at the first step.
    Hold(&'static str, Real),
    /// Switch one input between its lower and upper bound at every step.
    Alternate(&'static str),
    /// Set the fish's amplitude, frequency, wavelength and bias once, at the first step, each to
    /// its upper bound where its bit (8, 4, 2, 1 in that order) is set and to its lower bound
    /// otherwise: a corner of the declared input envelope.
    Corner(u8),
}

/// The undulation inputs a [`Drive::Corner`] sets, in its bit order (8, 4, 2, 1).
pub const CORNER_INPUTS: [&str; 4] = [
    "fish.amplitude",
    "fish.frequency",
    "fish.wavelength",
    "fish.bias",
];

/// The corner cases' names, by [`Drive::Corner`] bits: `a`, `f`, `l`, `b` at their lower (0) or
/// upper (1) bound.
const CORNERS: [&str; 16] = [
    "fish_corner_a0_f0_l0_b0",
    "fish_corner_a0_f0_l0_b1",
    "fish_corner_a0_f0_l1_b0",
    "fish_corner_a0_f0_l1_b1",
    "fish_corner_a0_f1_l0_b0",
    "fish_corner_a0_f1_l0_b1",
    "fish_corner_a0_f1_l1_b0",
    "fish_corner_a0_f1_l1_b1",
    "fish_corner_a1_f0_l0_b0",
    "fish_corner_a1_f0_l0_b1",
    "fish_corner_a1_f0_l1_b0",
    "fish_corner_a1_f0_l1_b1",
    "fish_corner_a1_f1_l0_b0",
    "fish_corner_a1_f1_l0_b1",
    "fish_corner_a1_f1_l1_b0",
    "fish_corner_a1_f1_l1_b1",
];

/// A stiff or extreme case.
#[derive(Debug, Clone)]
pub struct StressCase {
    /// Case name.
    pub name: &'static str,
    /// What it stresses.
    pub what: &'static str,
    /// Built-in scene it starts from.
    pub scene: &'static str,
    /// Scene overrides (both plans).
    pub overrides: Vec<String>,
    /// Extra overrides of the quick plan (a coarser resolution).
    pub quick_overrides: Vec<String>,
    /// Simulated time (quick, full).
    pub duration: (Real, Real),
    /// Communication step as a multiple of the stable solver step.
    pub steps_per_call: Real,
    /// The controller.
    pub drive: Drive,
    /// A pressure probe (a point; the Shepard mean of the fluid pressure within 2h, its maximum
    /// over the run is reported).
    pub probe: Option<[Real; 2]>,
    /// Expected outcome (quick, full).
    pub expect: (Expect, Expect),
    /// The recorded envelope (quick, full): stop window and diagnostic bounds.
    pub claims: (Claim, Claim),
}

impl StressCase {
    /// The expected outcome and the claims of one plan.
    pub fn plan(&self, quick: bool) -> (Expect, Claim) {
        if quick {
            (self.expect.0, self.claims.0)
        } else {
            (self.expect.1, self.claims.1)
        }
    }

    /// The plan's simulated time.
    pub fn duration(&self, quick: bool) -> Real {
        if quick {
            self.duration.0
        } else {
            self.duration.1
        }
    }
}

/// The suite.
pub fn cases() -> Vec<StressCase> {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let base =
        |name, what, scene, overrides: Vec<String>, quick: Vec<String>, duration| StressCase {
            name,
            what,
            scene,
            overrides,
            quick_overrides: quick,
            duration,
            steps_per_call: 10.0,
            drive: Drive::None,
            probe: None,
            expect: (Expect::Stable, Expect::Stable),
            claims: (UNRECORDED, UNRECORDED),
        };
    let body = |density: &str| {
        s(&[
            &format!("body.density={density}"),
            "body.position=[2.0, 1.2]",
            "body.motion={ x = \"free\", y = \"free\", angle = \"free\" }",
        ])
    };
    let mut v = vec![
        base(
            "stiff_c0_40U",
            "Taylor-Green with c0 = 40 U (Ma 0.025: small steps)",
            "taylor_green",
            s(&["fluid.sound_speed=40.0"]),
            s(&["resolution.particles=20"]),
            (0.1, 1.0),
        ),
        StressCase {
            // At 16 per a it now runs through the impact (Δρ/ρ0 0.09, Ma 0.38); at 40 per a the
            // fluid under the falling column passes the guard at t ≈ 0.25.
            expect: (Expect::Stable, Expect::CleanStop),
            ..base(
                "compressible_c0_4U",
                "dam break with c0 = 4 sqrt(2 g a): the impact compresses past the density guard",
                "dam_break",
                s(&["fluid.sound_speed=17.7"]),
                s(&["resolution.particles=16"]),
                (0.679, 0.679),
            )
        },
        StressCase {
            // 8.7 % compressed at rest, Ma ≈ 0.3 as the column falls: it passes the density guard
            // at t ≈ 0.23, the clean stop the quick plan keeps since compressible_c0_4U runs there.
            expect: (Expect::CleanStop, Expect::CleanStop),
            ..base(
                "compressible_c0_15",
                "dam break with c0 = 15 m/s (3.4 sqrt(2 g a)): the falling column passes the density guard",
                "dam_break",
                s(&["fluid.sound_speed=15.0"]),
                s(&["resolution.particles=16"]),
                (0.679, 0.679),
            )
        },
        base(
            "taylor_green_re1e4",
            "Taylor-Green at Re = 1e4 (tensile-instability control and shifting)",
            "taylor_green",
            s(&["fluid.viscosity=1.0e-4"]),
            s(&["resolution.particles=32"]),
            (1.0, 3.0),
        ),
        base(
            "taylor_green_re1e5",
            "Taylor-Green at Re = 1e5",
            "taylor_green",
            s(&["fluid.viscosity=1.0e-5"]),
            s(&["resolution.particles=32"]),
            (1.0, 3.0),
        ),
        StressCase {
            // At 20 per D the flow around the flanks (|u| ≈ 2 U, Ma 0.2 at c0 = 10 U) compresses
            // a particle past the 10 % density guard at t ≈ 2.7; at 8 per D it runs to t = 3.
            expect: (Expect::Stable, Expect::CleanStop),
            ..base(
                "cylinder_re1e4",
                "flow past the cylinder at Re = 1e4",
                "cylinder_re100",
                s(&["fluid.viscosity=1.0e-4"]),
                s(&["resolution.particles=8"]),
                (3.0, 20.0),
            )
        },
    ];
    for (name, density, what) in [
        (
            "body_density_0.1",
            "100.0",
            "free box (all DOFs) of density ratio 0.1 released with its top 0.05 under the surface",
        ),
        ("body_density_0.3", "300.0", "density ratio 0.3"),
        ("body_density_0.5", "500.0", "density ratio 0.5"),
        ("body_density_1", "1000.0", "density ratio 1 (neutral)"),
        ("body_density_10", "10000.0", "density ratio 10: sinks"),
    ] {
        let mut c = base(
            name,
            what,
            "floating_body",
            body(density),
            s(&["resolution.particles=10"]),
            (0.5, 3.0),
        );
        if density == "10000.0" {
            // The box sinks at up to 0.9 g; at 20 per width the fluid squeezed past its corners
            // passes the 10 % density guard (t ≈ 0.47 s); at 10 per width it runs.
            c.expect = (Expect::Stable, Expect::CleanStop);
        } else if density == "500.0" {
            // Released just under the surface (its top 0.05 below it), a light box shoots up
            // (buoyancy (ρ0/ρs − 1) g). The ratio 0.5 runs at 10 and 20 per width.
            c.expect = (Expect::Stable, Expect::Stable);
        } else if density != "1000.0" {
            // At 20 per width the ratios 0.1 and 0.3 pass the density guard long after they broke
            // through the surface (t = 1.98 and 2.76 s; before the tension changes of
            // docs/stability.md at 0.30 and 0.42 s, at the break-through). At 10 per width they
            // run.
            c.expect = (Expect::Stable, Expect::CleanStop);
        }
        v.push(c);
    }
    v.push(base(
        "body_across_surface",
        "box (ratio 0.5) started 0.15 deeper than its draft, across the free surface",
        "floating_body",
        s(&["body.position=[2.0, 1.35]"]),
        s(&["resolution.particles=10"]),
        (0.5, 3.0),
    ));
    let fish = |name, what, drive, extra: &[&str]| StressCase {
        drive,
        steps_per_call: 2.0,
        ..base(
            name,
            what,
            "fish_control",
            s(extra),
            s(&["resolution.particles=16"]),
            (1.0, 5.0),
        )
    };
    v.push(fish(
        "fish_amplitude_max",
        "fish_control with the amplitude at its upper bound",
        Drive::Hold("fish.amplitude", Real::INFINITY),
        &[],
    ));
    v.push(fish(
        "fish_frequency_switching",
        "frequency switched between its bounds at every communication step",
        Drive::Alternate("fish.frequency"),
        &[],
    ));
    v.push(fish(
        "fish_bias_max",
        "bias at its upper bound, all DOFs free (turning)",
        Drive::Hold("fish.bias", Real::INFINITY),
        &[],
    ));
    // Every corner of the declared input envelope (amplitude, frequency, wavelength, bias each at
    // a bound), held from the first step for 20 periods of the upper frequency (1.5), 13.34 T, at
    // the default resolution; the corners with zero amplitude or frequency do not undulate (a
    // rigid body, bent at most by the bias, which is ramped in over a quarter period) and run as
    // long. The quick plan: 1 T at 8 per L.
    for (bits, name) in CORNERS.iter().enumerate() {
        v.push(StressCase {
            drive: Drive::Corner(bits as u8),
            steps_per_call: 2.0,
            ..base(
                name,
                "fish_control held at a corner of its input bounds (all DOFs free)",
                "fish_control",
                Vec::new(),
                s(&["resolution.particles=8"]),
                (1.0, 13.34),
            )
        });
    }
    v.push(StressCase {
        steps_per_call: 0.1,
        duration: (0.02, 0.1),
        ..fish(
            "fish_step_tenth",
            "communication step a tenth of the solver step",
            Drive::None,
            &[],
        )
    });
    v.push(StressCase {
        steps_per_call: 100.0,
        ..fish(
            "fish_step_hundredfold",
            "communication step a hundred solver steps",
            Drive::None,
            &[],
        )
    });
    v.push(StressCase {
        probe: Some([5.366 - 0.05, 0.2]),
        // Quick (20 per a) and full (80 per a): run through the impact and the run-up (c0 = 50
        // sqrt(g H), the sheet's gradient bound and the crowded time step). Without the crowded
        // step the full plan stopped at t = 1.162, where streams pass through each other and the
        // particles crowd past RK4's stability at h/c0 (docs/stability.md, "A crowded patch and
        // the time step"; before the tension changes there, the falling top corner stopped it at
        // t ≈ 0.12).
        expect: (Expect::Stable, Expect::Stable),
        ..base(
            "dam_break_impact",
            "dam break at resolution 80 (quick: 20), pressure probe on the far wall at y = 0.2 a",
            "dam_break",
            s(&["resolution.particles=80", "time.end=1.5"]),
            s(&["resolution.particles=20"]),
            (1.0, 1.5),
        )
    });
    v.push(StressCase {
        // It meets the water at √(2 g L) ≈ 4.4 m/s, Ma 0.12 at c0 = 38.4: at 20 per width the
        // water-hammer jump Δρ/ρ0 ≈ Ma passes the 10 % density guard at the impact; at 10 per width
        // it runs.
        expect: (Expect::Stable, Expect::CleanStop),
        ..base(
            "body_drop",
            "box (ratio 0.5) dropped onto the free surface from one body width above it",
            "floating_body",
            s(&[
                "body.position=[2.0, 2.75]",
                "domain.max=[4.2, 3.5]",
                "body.motion={ x = \"free\", y = \"free\", angle = \"free\" }",
            ]),
            s(&["resolution.particles=10"]),
            (0.8, 2.0),
        )
    });
    v.push(StressCase {
        // The gap closes at 1 L/T from 1 L; the solid_proximity pass stops it where the gap falls
        // under 2h (0.5 L at 8 per L, 0.2 L at 20 per L), naming both fish.
        expect: (Expect::CleanStop, Expect::CleanStop),
        steps_per_call: 2.0,
        ..base(
            "school_collision",
            "two fish (school_pair) driven towards each other, surge prescribed at 0.5 L/T each: a DISCARD naming both where their gap falls under the kernel support",
            "school_pair",
            s(&[
                "body.leader.motion={ x = { prescribed = { velocity = -0.5 } }, y = \"free\", angle = \"free\" }",
                "body.follower.motion={ x = { prescribed = { velocity = 0.5 } }, y = \"free\", angle = \"free\" }",
            ]),
            s(&["resolution.particles=8"]),
            (1.0, 1.5),
        )
    });
    for c in &mut v {
        if let Some(claims) = recorded(c.name) {
            c.claims = claims;
        }
    }
    v
}

/// The claims of a case missing from [`recorded`]: bounds no run meets, so it fails until its
/// envelope is measured and recorded.
const UNRECORDED: Claim = Claim {
    stop_window: Some((0.0, 0.0)),
    max_density_deviation: 0.0,
    max_mach: 0.0,
};

/// The recorded envelope (quick plan, full plan), measured with `sph-cosim stress --quick` and
/// `sph-cosim stress` on this project's machine (`docs/stability.md`): the stop time of a
/// clean stop, and bounds on the largest density deviation and Mach number a little above the
/// measured ones (about 20 % and rounded up), so that a change that makes a case noticeably more
/// compressed or faster fails.
fn recorded(name: &str) -> Option<(Claim, Claim)> {
    let (stable, stop) = (Claim::stable, Claim::stop);
    Some(match name {
        "stiff_c0_40U" => (stable(0.0024, 0.03), stable(0.008, 0.031)),
        "compressible_c0_4U" => (stable(0.11, 0.46), stop(0.28, 0.1, 0.32)),
        "compressible_c0_15" => (stop(0.232, 0.089, 0.35), stop(0.226, 0.11, 0.36)),
        "taylor_green_re1e4" => (stable(0.024, 0.12), stable(0.029, 0.13)),
        "taylor_green_re1e5" => (stable(0.024, 0.13), stable(0.03, 0.13)),
        "cylinder_re1e4" => (stable(0.051, 0.2), stop(2.7, 0.067, 0.35)),
        "body_density_0.1" => (stable(0.086, 0.22), stop(1.979, 0.083, 0.13)),
        "body_density_0.3" => (stable(0.019, 0.12), stop(2.76, 0.086, 0.16)),
        "body_density_0.5" => (stable(0.013, 0.049), stable(0.071, 0.11)),
        "body_density_1" => (stable(0.012, 0.012), stable(0.013, 0.011)),
        "body_density_10" => (stable(0.11, 0.3), stop(0.469, 0.076, 0.26)),
        "body_across_surface" => (stable(0.013, 0.02), stable(0.013, 0.05)),
        "fish_amplitude_max" => (stable(0.011, 0.045), stable(0.025, 0.17)),
        "fish_frequency_switching" => (stable(0.008, 0.029), stable(0.017, 0.054)),
        "fish_bias_max" => (stable(0.012, 0.041), stable(0.019, 0.14)),
        "fish_step_tenth" => (stable(0.0028, 0.0093), stable(0.0098, 0.034)),
        "fish_step_hundredfold" => (stable(0.0096, 0.033), stable(0.013, 0.14)),
        "dam_break_impact" => (stable(0.022, 0.09), stable(0.055, 0.16)),
        // Amplitude and frequency at their upper bounds, wavelength at its lower bound: the
        // fastest and most bent corners (docs/stability.md).
        "fish_corner_a1_f1_l0_b0" => (stable(0.022, 0.042), stable(0.074, 0.32)),
        "fish_corner_a1_f1_l0_b1" => (stable(0.018, 0.027), stable(0.06, 0.33)),
        "fish_corner_a1_f1_l1_b0" => (stable(0.014, 0.027), stable(0.035, 0.21)),
        "fish_corner_a1_f1_l1_b1" => (stable(0.017, 0.027), stable(0.044, 0.21)),
        // The corners without undulation (zero amplitude or frequency): the start from rest.
        n if n.starts_with("fish_corner_") => (stable(0.015, 0.027), stable(0.019, 0.038)),
        "body_drop" => (stable(0.036, 0.12), stop(0.443, 0.059, 0.038)),
        "school_collision" => (stop(0.5, 0.02, 0.029), stop(0.82, 0.028, 0.074)),
        _ => return None,
    })
}

/// Checks a finished run against what its case claims for the plan: a stable run reached its
/// end; a clean stop came after at least one completed communication step and within its window;
/// the diagnostics stayed within their bounds. Returns one message per broken claim.
pub fn judge(case: &StressCase, quick: bool, out: &StressOutcome) -> Vec<String> {
    let (_, claim) = case.plan(quick);
    let duration = case.duration(quick);
    let mut broken = Vec::new();
    match out.outcome.as_str() {
        "stable" if out.time < duration * (1.0 - 1e-12) => {
            broken.push(format!(
                "a stable run ended at t = {} before its end {duration}",
                out.time
            ));
        }
        "clean stop" => {
            if out.calls == 0 {
                broken.push(format!(
                    "stopped at the first step (t = {}), not inside the run",
                    out.time
                ));
            }
            match claim.stop_window {
                Some((lo, hi)) if out.time >= lo && out.time <= hi => {}
                Some((lo, hi)) => broken.push(format!(
                    "stopped at t = {:.4}, outside its window [{lo:.4}, {hi:.4}]",
                    out.time
                )),
                None => broken.push(format!(
                    "stopped at t = {:.4} but no stop is recorded for this plan",
                    out.time
                )),
            }
        }
        _ => {}
    }
    // A NaN diagnostic is never within its bound.
    let within = |v: Real, bound: Real| v.is_finite() && v <= bound;
    if !within(out.max_density_deviation, claim.max_density_deviation) {
        broken.push(format!(
            "max |rho/rho0 - 1| = {:.4} above its bound {}",
            out.max_density_deviation, claim.max_density_deviation
        ));
    }
    if !within(out.max_mach, claim.max_mach) {
        broken.push(format!(
            "max Mach {:.4} above its bound {}",
            out.max_mach, claim.max_mach
        ));
    }
    broken
}

/// The measured end of a case.
#[derive(Debug, Clone, Serialize)]
pub struct StressOutcome {
    /// Case name.
    pub name: String,
    /// What it stresses.
    pub what: String,
    /// `stable`, `clean stop`, or a failure: `nan`, `hang`, `crash`, `refused`, `not rolled back`.
    pub outcome: String,
    /// The expected outcome of this plan.
    pub expected: String,
    /// Whether the outcome is allowed and as expected, and every claim holds.
    pub pass: bool,
    /// The claims of this plan.
    pub claims: Claim,
    /// The claims the run broke (see [`judge`]).
    pub broken: Vec<String>,
    /// The DISCARD's diagnostic, the refusal, or the failure.
    pub message: String,
    /// Fluid particles.
    pub particles: usize,
    /// Communication steps completed.
    pub calls: u64,
    /// Solver steps completed.
    pub substeps: u64,
    /// Session time reached (the last good state).
    pub time: Real,
    /// Largest |ρ/ρ0 − 1| seen after a completed step.
    pub max_density_deviation: Real,
    /// Largest max |u|/c0 seen.
    pub max_mach: Real,
    /// Largest probe pressure over ρ0 g a (dam break) where the case has a probe.
    pub probe_peak: Option<Real>,
    /// Wall seconds.
    pub wall_seconds: Real,
    /// Flags: e.g. outside the weakly compressible range (Ma > 0.1).
    pub flags: Vec<String>,
}

/// Runs one case (the quick plan when `quick`), within `budget` of wall time.
pub fn run(case: &StressCase, quick: bool, budget: Duration) -> StressOutcome {
    let started = Instant::now();
    let mut out = StressOutcome {
        name: case.name.to_string(),
        what: case.what.to_string(),
        outcome: String::new(),
        expected: case.plan(quick).0.name().to_string(),
        pass: false,
        claims: case.plan(quick).1,
        broken: Vec::new(),
        message: String::new(),
        particles: 0,
        calls: 0,
        substeps: 0,
        time: 0.0,
        max_density_deviation: 0.0,
        max_mach: 0.0,
        probe_peak: None,
        wall_seconds: 0.0,
        flags: Vec::new(),
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        drive(case, quick, started + budget, &mut out)
    }));
    match result {
        Ok(Ok(outcome)) => out.outcome = outcome.to_string(),
        Ok(Err((outcome, message))) => {
            out.outcome = outcome.to_string();
            out.message = message;
        }
        Err(_) => {
            out.outcome = "crash".into();
            out.message = "the case panicked".into();
        }
    }
    out.wall_seconds = started.elapsed().as_secs_f64();
    if out.outcome == "stable" || out.outcome == "clean stop" {
        out.broken = judge(case, quick, &out);
    }
    out.pass = out.outcome == out.expected && out.broken.is_empty();
    out
}

type Failure = (&'static str, String);

fn drive(
    case: &StressCase,
    quick: bool,
    deadline: Instant,
    out: &mut StressOutcome,
) -> Result<&'static str, Failure> {
    let mut overrides = case.overrides.clone();
    if quick {
        overrides.extend(case.quick_overrides.iter().cloned());
    }
    let source = builtin_source(case.scene)
        .and_then(|s| apply_overrides(s, &overrides))
        .map_err(|e| ("refused", e.to_string()))?;
    let mut sim =
        Simulation::new(&source, &[], u64::MAX).map_err(|e| ("refused", e.to_string()))?;
    out.particles = sim.fluid_particles();
    let input = |name: &str| {
        sim.variables()
            .by_name(name)
            .map(|v| (v.value_reference, v.min, v.max))
    };
    let driven = match case.drive {
        Drive::None => None,
        Drive::Hold(name, _) | Drive::Alternate(name) => Some(
            input(name).ok_or_else(|| ("refused", format!("the scene has no input `{name}`")))?,
        ),
        Drive::Corner(_) => None,
    };
    let corner: Vec<(u32, Real)> = match case.drive {
        Drive::Corner(bits) => CORNER_INPUTS
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let (vr, lo, hi) = input(name)
                    .ok_or_else(|| ("refused", format!("the scene has no input `{name}`")))?;
                Ok((vr, if bits & (8 >> k) != 0 { hi } else { lo }))
            })
            .collect::<Result<_, Failure>>()?,
        _ => Vec::new(),
    };
    let duration = case.duration(quick);
    let g = Vector::new(sim.scene().fluid.gravity[0], sim.scene().fluid.gravity[1]).norm();
    let rho0 = sim.scene().fluid.density;
    let a = sim.scene().resolution.reference_length;
    let c0 = sim.scene().fluid.sound_speed;
    let cancel = move || Instant::now() > deadline;
    let mut peak: Real = 0.0;
    while sim.time() < duration * (1.0 - 1e-12) {
        let (dt, _) = sim.solver().stable_dt();
        let h = (case.steps_per_call * dt).min(duration - sim.time());
        let inputs: Vec<(u32, Real)> = match (case.drive, driven) {
            (Drive::Hold(_, v), Some((vr, lo, hi))) if out.calls == 0 => {
                vec![(vr, v.clamp(lo, hi))]
            }
            (Drive::Alternate(_), Some((vr, lo, hi))) => {
                vec![(vr, if out.calls.is_multiple_of(2) { hi } else { lo })]
            }
            (Drive::Corner(_), _) if out.calls == 0 => corner.clone(),
            _ => Vec::new(),
        };
        let t = sim.time();
        let step = sim
            .step(t, h, &inputs, u64::MAX, &cancel)
            .map_err(|e| match e {
                crate::session::SessionError::Cancelled(m) => ("hang", m),
                e => ("refused", e.to_string()),
            })?;
        let finite = sim.outputs().iter().all(|(_, v)| v.is_finite());
        if !finite {
            return Err(("nan", format!("non-finite outputs at t = {}", sim.time())));
        }
        out.time = sim.time();
        match step.status {
            StepStatus::Discard => {
                if sim.time().to_bits() != t.to_bits() {
                    return Err((
                        "not rolled back",
                        format!(
                            "a DISCARD left the session at {} instead of {t}",
                            sim.time()
                        ),
                    ));
                }
                out.message = step.message;
                return Ok("clean stop");
            }
            StepStatus::Ok => {
                out.calls += 1;
                out.substeps += step.substeps;
                let d = &step.diagnostics;
                out.max_density_deviation = out.max_density_deviation.max(d.max_density_deviation);
                out.max_mach = out.max_mach.max(d.max_speed_over_c0);
                if let Some(p) = case.probe {
                    peak = peak.max(probe_pressure(&sim, Vector::new(p[0], p[1])));
                    if g > 0.0 {
                        out.probe_peak = Some(peak / (rho0 * g * a));
                    }
                }
            }
        }
    }
    if out.max_mach > 0.1 {
        out.flags.push(format!(
            "outside the weakly compressible range: Ma = {:.3} > 0.1 (c0 = {c0})",
            out.max_mach
        ));
    }
    Ok("stable")
}

/// The Shepard mean of the fluid pressure (the equation of state, spec §2) within 2h of `x` (0
/// without fluid there). A scan of all particles once per communication step, not per solver step.
fn probe_pressure(sim: &Simulation, x: Vector) -> Real {
    let s = sim.solver();
    let p = s.particles();
    let kernel = s.kernel();
    let fluid = &s.config().fluid;
    let (mut num, mut den) = (0.0, 0.0);
    for (xj, &rho) in p.pos.iter().zip(&p.rho) {
        let r = (xj - x).norm();
        if r < kernel.support() {
            let w = kernel.value(r);
            num += w * crate::sph::eos::pressure(fluid, rho);
            den += w;
        }
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The envelope as a Markdown table (`docs/stability.md`).
pub fn markdown(outcomes: &[StressOutcome], quick: bool) -> String {
    let mut s = format!(
        "| case | what | particles | outcome ({}) | expected | t reached | claimed | steps | max dρ/ρ0 | max Ma | note |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        if quick { "quick" } else { "full" }
    );
    for o in outcomes {
        let mut note = o.message.clone();
        if let Some(p) = o.probe_peak {
            note = format!("peak probe pressure {p:.2} ρ0 g a. {note}");
        }
        for f in &o.flags {
            note = format!("{f}. {note}");
        }
        for b in &o.broken {
            note = format!("BROKEN: {b}. {note}");
        }
        let window = match o.claims.stop_window {
            Some((lo, hi)) => format!("stop in [{lo:.3}, {hi:.3}]"),
            None => "end".to_string(),
        };
        let claimed = format!(
            "{window}; dρ/ρ0 ≤ {}; Ma ≤ {}",
            o.claims.max_density_deviation, o.claims.max_mach
        );
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {:.4} | {} | {} | {:.4} | {:.3} | {} |\n",
            o.name,
            o.what,
            o.particles,
            o.outcome,
            o.expected,
            o.time,
            claimed,
            o.substeps,
            o.max_density_deviation,
            o.max_mach,
            note.trim().replace('|', "/")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(
        case: &StressCase,
        quick: bool,
        outcome: &str,
        time: Real,
        calls: u64,
    ) -> StressOutcome {
        StressOutcome {
            name: case.name.into(),
            what: String::new(),
            outcome: outcome.into(),
            expected: case.plan(quick).0.name().into(),
            pass: false,
            claims: case.plan(quick).1,
            broken: Vec::new(),
            message: String::new(),
            particles: 0,
            calls,
            substeps: calls,
            time,
            max_density_deviation: 0.01,
            max_mach: 0.05,
            probe_peak: None,
            wall_seconds: 0.0,
            flags: Vec::new(),
        }
    }

    /// A clean stop outside its window, or at the first step, breaks the case's claims; so does
    /// a stable run that did not reach its end, or a diagnostic above its bound.
    #[test]
    fn the_judge_holds_a_case_to_its_window_and_bounds() {
        let all = cases();
        // The full plan's clean stop (the quick plan runs through).
        let dam = all.iter().find(|c| c.name == "compressible_c0_4U").unwrap();
        assert!(judge(dam, false, &outcome(dam, false, "clean stop", 0.251, 3)).is_empty());
        let early = judge(dam, false, &outcome(dam, false, "clean stop", 0.1, 3));
        assert!(
            early.len() == 1 && early[0].contains("outside its window"),
            "{early:?}"
        );
        let late = judge(dam, false, &outcome(dam, false, "clean stop", 0.4, 9));
        assert!(late[0].contains("outside its window"), "{late:?}");
        let first = judge(dam, false, &outcome(dam, false, "clean stop", 0.251, 0));
        assert!(first[0].contains("first step"), "{first:?}");
        let mut narrowed = dam.clone();
        narrowed.claims.1.stop_window = Some((0.1, 0.2));
        assert!(!judge(
            &narrowed,
            false,
            &outcome(dam, false, "clean stop", 0.251, 3)
        )
        .is_empty());

        let tg = all.iter().find(|c| c.name == "taylor_green_re1e4").unwrap();
        assert!(judge(tg, true, &outcome(tg, true, "stable", 1.0, 16)).is_empty());
        let short = judge(tg, true, &outcome(tg, true, "stable", 0.5, 8));
        assert!(short[0].contains("before its end"), "{short:?}");
        let mut hot = outcome(tg, true, "stable", 1.0, 16);
        hot.max_mach = 0.5;
        hot.max_density_deviation = Real::NAN;
        assert_eq!(judge(tg, true, &hot).len(), 2);
    }

    #[test]
    fn the_suite_has_the_cases_the_issue_names() {
        let c = cases();
        let names: Vec<&str> = c.iter().map(|c| c.name).collect();
        for n in [
            "stiff_c0_40U",
            "compressible_c0_4U",
            "compressible_c0_15",
            "taylor_green_re1e4",
            "taylor_green_re1e5",
            "cylinder_re1e4",
            "body_density_0.1",
            "body_density_10",
            "body_across_surface",
            "fish_amplitude_max",
            "fish_frequency_switching",
            "fish_bias_max",
            "fish_step_tenth",
            "fish_step_hundredfold",
            "dam_break_impact",
            "body_drop",
            "school_collision",
        ] {
            assert!(names.contains(&n), "{n}");
        }
        for case in &c {
            assert!(
                recorded(case.name).is_some(),
                "{}: no recorded envelope",
                case.name
            );
            for quick in [true, false] {
                let (expect, claim) = case.plan(quick);
                assert_eq!(
                    claim.stop_window.is_some(),
                    expect == Expect::CleanStop,
                    "{}: a stop window exactly where a clean stop is expected",
                    case.name
                );
            }
            let mut o = case.overrides.clone();
            o.extend(case.quick_overrides.iter().cloned());
            let src = builtin_source(case.scene).and_then(|s| apply_overrides(s, &o));
            assert!(
                src.and_then(|s| crate::scene::Scene::from_toml(&s)).is_ok(),
                "{}",
                case.name
            );
        }
    }
}
