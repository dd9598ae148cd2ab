//! `sph-cosim bench`: throughput, memory and parallel speed-up of whole solver steps on the
//! Taylor–Green vortex, the dam break and `fish_control`. Each scene is built, warmed up, then
//! stepped for a fixed wall time on a one-thread and on a two-thread pool; the heap a solver holds
//! is measured by the caller's allocator (the binary installs a counting one).

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Serialize;

use crate::math::Real;
use crate::scene::{Scene, SceneError};
use crate::solver::{Solver, SolverError, SolverStats, StepError};

/// The scenes `bench` runs (name, overrides): TGV at 100 per side, the dam break at 40 per a,
/// `fish_control` at its default resolution.
pub const BENCH_SCENES: &[(&str, &[&str])] = &[
    ("taylor_green", &["resolution.particles=100"]),
    ("dam_break", &["resolution.particles=40"]),
    ("fish_control", &[]),
];

/// The targets (issue 6, 2-core machine).
pub const PAIRS_PER_SECOND_PER_CORE_TARGET: Real = 4.0e7;
/// Two-thread over one-thread speed-up target.
pub const SPEEDUP_TARGET: Real = 1.8;
/// Bytes of heap per fluid particle, at most.
pub const BYTES_PER_PARTICLE_TARGET: Real = 1024.0;

/// The best timed segment of one scene on one pool.
#[derive(Debug, Clone, Serialize)]
pub struct ThreadRun {
    /// Rayon threads.
    pub threads: usize,
    /// Steps timed.
    pub steps: u64,
    /// Wall seconds of the timed steps.
    pub seconds: Real,
    /// Fluid particles × steps per second.
    pub particle_steps_per_second: Real,
    /// Pairs of the continuity + momentum loop per second of that loop, per thread.
    pub main_pass_pairs_per_second_per_core: Real,
    /// Pairs of both right-hand-side loops per second of right-hand-side time, per thread.
    pub rhs_pairs_per_second_per_core: Real,
    /// Wall seconds per unit of simulated time.
    pub wall_per_simulated_time: Real,
    /// Where the segment's wall time went, as fractions of it per pass group (the solver's own
    /// timers, [`SolverStats::pass_seconds`], and `rest`).
    pub time_split: BTreeMap<String, Real>,
}

/// Fractions of a segment's wall time per pass group (the names of
/// [`SolverStats::pass_seconds`], and `rest`: the integrator's updates, guards, reordering).
fn time_split(s0: &SolverStats, s1: &SolverStats, wall: Real) -> BTreeMap<String, Real> {
    let w = wall.max(1e-12);
    let mut out = BTreeMap::new();
    let mut measured = 0.0;
    for ((name, a), (_, b)) in s0.pass_seconds().into_iter().zip(s1.pass_seconds()) {
        measured += b - a;
        out.insert(name.to_string(), (b - a) / w);
    }
    out.insert("rest".to_string(), (1.0 - measured / w).max(0.0));
    out
}

/// The result of one scene.
#[derive(Debug, Clone, Serialize)]
pub struct SceneBench {
    /// Scene name.
    pub scene: String,
    /// Particles across the reference length.
    pub resolution: u32,
    /// Integrator.
    pub integrator: String,
    /// Fluid particles.
    pub particles: usize,
    /// Ghost particles of the solids.
    pub ghosts: usize,
    /// Heap the built and warmed-up solver holds, per fluid particle (ghosts' share included).
    pub bytes_per_particle: Real,
    /// The one-thread and two-thread runs.
    pub runs: Vec<ThreadRun>,
    /// Steps per second on two threads over one.
    pub speedup: Real,
    /// The undulation period 1/f of the scene's swimming body, if it has one.
    pub undulation_period: Option<Real>,
    /// Wall seconds per undulation period on one and on two threads (the cost of `swim` and of a
    /// controller's episode per period), if the scene swims.
    pub wall_seconds_per_period: Option<[Real; 2]>,
}

/// Errors of a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The scene is invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The solver could not be built.
    #[error(transparent)]
    Solver(#[from] SolverError),
    /// A guard stopped a step.
    #[error(transparent)]
    Step(#[from] StepError),
    /// A thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

fn build(scene: &Scene) -> Result<Solver, BenchError> {
    let mut s = Solver::new(scene.solver_config(), scene.particles())?;
    // Warm-up: neighbour lists, reordering and the work buffers at their steady sizes.
    for _ in 0..5 {
        s.step()?;
    }
    Ok(s)
}

/// How long a timed segment runs.
#[derive(Debug, Clone, Copy)]
enum Length {
    /// At least this many wall seconds (and 3 steps).
    Seconds(Real),
    /// Exactly this many steps.
    Steps(u64),
}

/// Steps `s` for `length` on the current pool of `threads`.
fn segment(
    s: &mut Solver,
    threads: usize,
    particles: usize,
    length: Length,
) -> Result<ThreadRun, BenchError> {
    let s0: SolverStats = *s.stats();
    let t0 = s.time();
    let start = Instant::now();
    let mut steps = 0u64;
    let more = |steps: u64| match length {
        Length::Seconds(seconds) => start.elapsed().as_secs_f64() < seconds || steps < 3,
        Length::Steps(n) => steps < n,
    };
    while more(steps) {
        s.step()?;
        steps += 1;
    }
    let wall = start.elapsed().as_secs_f64();
    let s1 = *s.stats();
    let t = threads as Real;
    Ok(ThreadRun {
        threads,
        steps,
        seconds: wall,
        particle_steps_per_second: particles as Real * steps as Real / wall,
        main_pass_pairs_per_second_per_core: (s1.rates_pairs - s0.rates_pairs) as Real
            / (s1.rates_seconds - s0.rates_seconds).max(1e-12)
            / t,
        rhs_pairs_per_second_per_core: (s1.rhs_pairs - s0.rhs_pairs) as Real
            / (s1.rhs_seconds - s0.rhs_seconds).max(1e-12)
            / t,
        wall_per_simulated_time: wall / (s.time() - t0).max(Real::MIN_POSITIVE),
        time_split: time_split(&s0, &s1, wall),
    })
}

/// Benchmarks `name` with `overrides`: memory (from `heap_bytes`, the bytes currently allocated),
/// then `repeats` timed segments of at least `seconds` each on 1 and on 2 threads, alternating;
/// the best segment of each thread count is reported.
pub fn bench_scene(
    name: &str,
    overrides: &[String],
    seconds: Real,
    repeats: usize,
    heap_bytes: &dyn Fn() -> usize,
) -> Result<SceneBench, BenchError> {
    let scene = Scene::load(name, overrides)?;
    let before = heap_bytes();
    let solver = build(&scene)?;
    let held = heap_bytes().saturating_sub(before);
    let particles = solver.particles().len();
    let ghosts = solver.boundary().map_or(0, |b| b.len());
    drop(solver);
    // One solver per pool; the timed segments alternate between the pools, and each pool's best
    // segment counts: on a shared VM a neighbour's load then hits both thread counts alike, and
    // the best segment estimates what the machine does when it is free. Every segment starts from
    // the same warmed-up state and takes the same steps: the first (1 thread) runs for `seconds`
    // and fixes the step count for all the others. So the pools time the same work (results do
    // not depend on the thread count), a scene whose steps get dearer as it evolves (the dam break
    // rebuilds its list more often as the front speeds up) biases neither the speed-up nor the
    // best-of, and more repeats never run a scene into its late, unstable phase.
    let threads = [1usize, 2];
    let mut pools = Vec::new();
    let mut solvers = Vec::new();
    for &t in &threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| BenchError::Pool(e.to_string()))?;
        solvers.push(pool.install(|| build(&scene))?);
        pools.push(pool);
    }
    let mut best: Vec<Option<ThreadRun>> = vec![None; threads.len()];
    let warm = solvers[0].state();
    let mut length = Length::Seconds(seconds);
    for _ in 0..repeats.max(1) {
        for (k, &t) in threads.iter().enumerate() {
            let solver = &mut solvers[k];
            solver.restore(&warm)?;
            let seg = pools[k].install(|| segment(solver, t, particles, length))?;
            length = Length::Steps(seg.steps);
            if best[k]
                .as_ref()
                .is_none_or(|b| seg.particle_steps_per_second > b.particle_steps_per_second)
            {
                best[k] = Some(seg);
            }
        }
    }
    let runs: Vec<ThreadRun> = best.into_iter().flatten().collect();
    let rate = |r: &ThreadRun| r.steps as Real / r.seconds;
    let speedup = match (runs.first(), runs.get(1)) {
        (Some(a), Some(b)) => rate(b) / rate(a),
        _ => Real::NAN,
    };
    let undulation_period = scene
        .body
        .iter()
        .find_map(|b| b.undulation.as_ref())
        .map(|u| 1.0 / u.frequency);
    let wall_seconds_per_period = match (undulation_period, runs.first(), runs.get(1)) {
        (Some(p), Some(a), Some(b)) => {
            Some([a.wall_per_simulated_time * p, b.wall_per_simulated_time * p])
        }
        _ => None,
    };
    Ok(SceneBench {
        undulation_period,
        wall_seconds_per_period,
        scene: scene.name.clone(),
        resolution: scene.resolution.particles,
        integrator: scene.numerics.integrator.name().to_string(),
        particles,
        ghosts,
        bytes_per_particle: held as Real / particles.max(1) as Real,
        runs,
        speedup,
    })
}

/// The results as a Markdown table (`docs/performance.md`), with the targets.
pub fn markdown(results: &[SceneBench]) -> String {
    let mut s = String::from(
        "| scene | resolution | fluid + ghost particles | particle-steps/s (1 thread) | particle-steps/s (2 threads) | main-pass pairs/s/core (1 / 2 threads) | all RHS pairs/s/core (1 / 2) | heap per fluid particle | speed-up 2/1 | wall s per undulation period (1 / 2 threads) |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let one = r.runs.first();
        let two = r.runs.get(1);
        let f = |x: Option<&ThreadRun>, g: fn(&ThreadRun) -> Real| {
            x.map_or("–".to_string(), |x| format!("{:.2e}", g(x)))
        };
        s.push_str(&format!(
            "| {} | {} | {} + {} | {} | {} | {} / {} | {} / {} | {:.0} B | {:.2} | {} |\n",
            r.scene,
            r.resolution,
            r.particles,
            r.ghosts,
            f(one, |x| x.particle_steps_per_second),
            f(two, |x| x.particle_steps_per_second),
            f(one, |x| x.main_pass_pairs_per_second_per_core),
            f(two, |x| x.main_pass_pairs_per_second_per_core),
            f(one, |x| x.rhs_pairs_per_second_per_core),
            f(two, |x| x.rhs_pairs_per_second_per_core),
            r.bytes_per_particle,
            r.speedup,
            r.wall_seconds_per_period
                .map_or("–".to_string(), |[a, b]| format!("{a:.1} / {b:.1}"))
        ));
    }
    const GROUPS: [&str; 8] = [
        "rates",
        "renormalisation",
        "free_surface_detection",
        "solids",
        "equation_of_state",
        "particle_shifting",
        "neighbour_search",
        "rest",
    ];
    s.push_str("\nWhere a step's time goes (fractions of the wall time, 1 thread / 2 threads):\n\n| scene |");
    for g in GROUPS {
        s.push_str(&format!(" {} |", g.replace('_', " ")));
    }
    s.push_str(&format!("\n|---|{}\n", "---|".repeat(GROUPS.len())));
    for r in results {
        s.push_str(&format!("| {} |", r.scene));
        for g in GROUPS {
            let at = |k: usize| r.runs.get(k).and_then(|x| x.time_split.get(g)).copied();
            let cell = match (at(0), at(1)) {
                (Some(a), Some(b)) => format!(" {a:.3} / {b:.3} |"),
                (Some(a), None) => format!(" {a:.3} |"),
                _ => " – |".to_string(),
            };
            s.push_str(&cell);
        }
        s.push('\n');
    }
    s
}

/// Whether the results meet the targets: (main-pass pairs per core on two threads, speed-up,
/// memory), each over every scene.
pub fn targets_met(results: &[SceneBench]) -> (bool, bool, bool) {
    let pairs = results.iter().all(|r| {
        r.runs
            .iter()
            .all(|t| t.main_pass_pairs_per_second_per_core >= PAIRS_PER_SECOND_PER_CORE_TARGET)
    });
    let speed = results.iter().all(|r| r.speedup >= SPEEDUP_TARGET);
    let memory = results
        .iter()
        .all(|r| r.bytes_per_particle <= BYTES_PER_PARTICLE_TARGET);
    (pairs, speed, memory)
}
