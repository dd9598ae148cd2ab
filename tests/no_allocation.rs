//! Steady-state steps allocate nothing: every buffer is sized once. Counted with a global allocator
//! wrapper over whole steps (neighbour rebuilds, reorderings, shifting and guards included).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use sph_cosim::scene::Scene;
use sph_cosim::solver::Solver;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations during `advance_to` over `counted` steps after `warm` steps (the loop runs on a pool
/// worker; counting starts inside it, after the one job that enters the pool).
fn allocations_in_steps(scene: &str, warm: usize, counted: usize) -> usize {
    let s = Scene::load(scene, &["resolution.particles=24".into()]).unwrap();
    let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
    for _ in 0..warm {
        solver.step().unwrap();
    }
    let (dt, _) = solver.stable_dt();
    let t_end = solver.time() + counted as f64 * 0.9 * dt;
    let builds = solver.stats().neighbour_builds;
    let reorders_before = solver.steps();
    ALLOCATIONS.store(0, Ordering::SeqCst);
    let mut first = true;
    solver
        .advance_to(t_end, |_| {
            if first {
                // Count from the end of the first step: from here on everything runs inside the pool.
                ALLOCATIONS.store(0, Ordering::SeqCst);
                COUNTING.store(true, Ordering::SeqCst);
                first = false;
            }
        })
        .unwrap();
    COUNTING.store(false, Ordering::SeqCst);
    assert!(
        solver.stats().neighbour_builds > builds,
        "the counted steps must include rebuilds"
    );
    assert!(
        solver.steps() - reorders_before > 20,
        "and at least one reordering"
    );
    ALLOCATIONS.load(Ordering::SeqCst)
}

/// A refined scene (the vortex carried through a box, two levels) stepped through a session's
/// communication steps after `warm` of them: the allocations during the `counted` steps whose
/// particle counts stayed within the largest each level had held before (a count that outgrows
/// its capacity may allocate; the test reports how many steps did), and those steps' number.
fn refined_allocations(warm: usize, counted: usize) -> (usize, usize) {
    use sph_cosim::session::Simulation;
    let source = Scene::load_source(
        "vortex_advection",
        &[
            "resolution.particles=20".into(),
            "refinement=[{ min = [0.4, 0.4], max = [1.2, 0.6] }]".into(),
        ],
    )
    .unwrap();
    let mut sim = Simulation::new(&source, &[], u64::MAX).unwrap();
    let never = || false;
    let counts = |sim: &Simulation| -> Vec<usize> {
        let r = sim.engine().refined().unwrap();
        r.levels().iter().map(|l| l.particles().len()).collect()
    };
    let mut most = counts(&sim);
    let h = 0.5 * sim.suggested_step();
    let (mut allocations, mut steady) = (0, 0);
    // On a pool worker throughout, so that no step enters the pool through its injector queue
    // (which allocates a block every few dozen jobs).
    rayon::scope(|_| {
        for _ in 0..warm {
            let t = sim.time();
            sim.step(t, h, &[], 1000, &never).unwrap();
            for (m, n) in most.iter_mut().zip(counts(&sim)) {
                *m = (*m).max(n);
            }
        }
        for _ in 0..counted {
            let t = sim.time();
            ALLOCATIONS.store(0, Ordering::SeqCst);
            COUNTING.store(true, Ordering::SeqCst);
            let out = sim.step(t, h, &[], 1000, &never);
            COUNTING.store(false, Ordering::SeqCst);
            out.unwrap();
            let now = counts(&sim);
            if now.iter().zip(&most).all(|(n, m)| n <= m) {
                allocations += ALLOCATIONS.load(Ordering::SeqCst);
                steady += 1;
            }
            for (m, n) in most.iter_mut().zip(now) {
                *m = (*m).max(n);
            }
        }
    });
    (allocations, steady)
}

// One test function, so no other test allocates while counting.
#[test]
fn steady_state_steps_do_not_allocate() {
    let tgv = allocations_in_steps("taylor_green", 25, 45);
    assert_eq!(tgv, 0, "taylor_green: {tgv} allocations in 45 steps");
    let drop = allocations_in_steps("elliptical_drop", 25, 45);
    assert_eq!(drop, 0, "elliptical_drop: {drop} allocations in 45 steps");
    // Walls and a free body: ghost kinematics, ghost pressure, loads and rigid-body stages.
    let floating = allocations_in_steps("floating_body", 25, 45);
    assert_eq!(
        floating, 0,
        "floating_body: {floating} allocations in 45 steps"
    );
    let (refined, steady) = refined_allocations(40, 60);
    assert!(steady > 30, "only {steady} of 60 steps kept their counts");
    assert_eq!(
        refined, 0,
        "refined vortex_advection: {refined} allocations in {steady} steps within capacity"
    );
}
