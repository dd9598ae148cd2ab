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
}
