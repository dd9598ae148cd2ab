//! The same scene gives bit-identical results run after run and with 1 or 2 threads: the neighbour
//! loops gather in a fixed order and every reduction is order-independent or fixed.

use sph_cosim::scene::Scene;
use sph_cosim::solver::Solver;
use sph_cosim::sph::particles::ParticleSet;

fn run(scene: &str, threads: usize, until: f64) -> ParticleSet {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let s = Scene::load(scene, &["resolution.particles=20".into()]).unwrap();
        let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
        solver.advance_to(until, |_| {}).unwrap();
        solver.particles().clone()
    })
}

#[test]
fn taylor_green_is_bit_identical_across_runs_and_thread_counts() {
    let a = run("taylor_green", 1, 0.1);
    let b = run("taylor_green", 2, 0.1);
    let c = run("taylor_green", 2, 0.1);
    assert!(a == b, "1 thread and 2 threads differ");
    assert!(b == c, "two 2-thread runs differ");
}

#[test]
fn elliptical_drop_is_bit_identical_across_thread_counts() {
    let a = run("elliptical_drop", 1, 0.002);
    let b = run("elliptical_drop", 2, 0.002);
    assert!(a == b, "1 thread and 2 threads differ");
}

/// Velocities do not depend on ρ0 (pressure scales with it, ν is kinematic): a guard against any term
/// that mixes masses and volumes, which would be invisible at ρ0 = 1.
#[test]
fn velocities_are_independent_of_the_reference_density() {
    for scene in ["taylor_green", "elliptical_drop"] {
        let run_with = |rho0: f64| {
            let s = Scene::load(
                scene,
                &[
                    "resolution.particles=20".into(),
                    format!("fluid.density={rho0}"),
                ],
            )
            .unwrap();
            let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
            for _ in 0..30 {
                solver.step().unwrap();
            }
            solver.particles().clone()
        };
        let (a, b) = (run_with(1.0), run_with(1000.0));
        let scale = a.vel.iter().map(|u| u.norm()).fold(0.0, f64::max);
        let worst = a
            .vel
            .iter()
            .zip(&b.vel)
            .map(|(u, v)| (u - v).norm())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-9 * scale,
            "{scene}: velocities differ by {worst} (scale {scale})"
        );
        let dpos = a
            .pos
            .iter()
            .zip(&b.pos)
            .map(|(x, y)| (x - y).norm())
            .fold(0.0, f64::max);
        assert!(dpos < 1e-9, "{scene}: positions differ by {dpos}");
    }
}

/// The neighbour lists are in canonical (index) order, so results do not depend on when lists were
/// rebuilt: a run that rebuilds at every step matches the default run bit for bit. This is what lets
/// a restored or rolled-back simulation repeat an unbroken one exactly.
#[test]
fn results_do_not_depend_on_neighbour_rebuild_times() {
    for scene in ["taylor_green", "elliptical_drop"] {
        let run = |force_rebuilds: bool| {
            let s = Scene::load(scene, &["resolution.particles=20".into()]).unwrap();
            let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
            for _ in 0..30 {
                if force_rebuilds {
                    solver.invalidate_neighbours();
                }
                solver.step().unwrap();
            }
            (solver.particles().clone(), solver.stats().neighbour_builds)
        };
        let (a, builds_a) = run(false);
        let (b, builds_b) = run(true);
        assert!(
            builds_b > builds_a,
            "{scene}: the forced run must rebuild more often"
        );
        assert!(a == b, "{scene}: results depend on rebuild times");
    }
}

/// Save → steps → restore → the same steps gives the same particles bit for bit, in the same solver
/// and in a fresh solver built from the same scene (the basis of the co-simulation's SaveState /
/// RestoreState and Export / Import).
#[test]
fn a_restored_state_repeats_the_run_exactly() {
    for scene in ["taylor_green", "elliptical_drop"] {
        let s = Scene::load(scene, &["resolution.particles=20".into()]).unwrap();
        let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
        for _ in 0..7 {
            solver.step().unwrap();
        }
        let saved = solver.state();
        for _ in 0..25 {
            solver.step().unwrap();
        }
        let first = solver.state();
        solver.restore(&saved).unwrap();
        for _ in 0..25 {
            solver.step().unwrap();
        }
        assert!(
            solver.state() == first,
            "{scene}: restore in place does not repeat the run"
        );

        let mut fresh = Solver::new(s.solver_config(), s.particles()).unwrap();
        fresh.restore(&saved).unwrap();
        for _ in 0..25 {
            fresh.step().unwrap();
        }
        assert!(
            fresh.state() == first,
            "{scene}: restore into a fresh solver does not repeat the run"
        );
    }
}

/// A run stopped part-way, written as a checkpoint (`run --checkpoint`: the versioned snapshot with
/// the scene and no variable values) and resumed from it (`run --resume`) ends bit for bit where
/// the uninterrupted run ends: the dam break with its walls and free surface, and the control fish
/// (an undulating body with all DOFs free).
#[test]
fn a_checkpointed_run_resumes_bit_for_bit() {
    use sph_cosim::session::Simulation;
    for (scene, resolution, end) in [("dam_break", 10, 0.15), ("fish_control", 8, 0.2)] {
        let overrides = vec![
            format!("resolution.particles={resolution}"),
            format!("time.end={end}"),
        ];
        let source = Scene::load_source(scene, &overrides).unwrap();
        let s = Scene::from_toml(&source).unwrap();
        let (particles, _) = s.particles_and_packing();
        let mut whole = Solver::new(s.solver_config(), particles.clone()).unwrap();
        whole.advance_to(end, |_| {}).unwrap();

        let half = whole.steps() / 2;
        assert!(half >= 2, "{scene}: {} steps", whole.steps());
        let mut first = Solver::new(s.solver_config(), particles).unwrap();
        let mut taken = 0;
        let (_, reached) = first
            .advance_while(end, |_| {
                taken += 1;
                taken < half
            })
            .unwrap();
        assert!(!reached && first.time() < end, "{scene}: stopped part-way");
        let bytes = Simulation::export_run(
            &source,
            sph_cosim::session::engine::EngineState::Uniform(first.state()),
        );
        let (resumed_scene, engine) = Simulation::import(&bytes, u64::MAX)
            .unwrap()
            .into_scene_and_engine();
        let sph_cosim::session::engine::Engine::Uniform(mut resumed) = engine else {
            panic!("{scene}: a uniform scene resumed as a refined one")
        };
        assert_eq!(resumed_scene.time.end, end);
        assert_eq!(resumed.time().to_bits(), first.time().to_bits());
        resumed.advance_to(end, |_| {}).unwrap();
        assert_eq!(resumed.steps(), whole.steps(), "{scene}: steps");
        assert!(
            resumed.state() == whole.state(),
            "{scene}: the resumed run differs from the uninterrupted one"
        );
    }
}
