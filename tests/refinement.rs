//! Adaptive particle refinement: a vortex carried through a refinement box (two levels, the
//! Taylor vortex of `vortex_advection`). The accuracy figures are `validate vortex_advection`'s
//! with a `[[refinement]]` box (docs/validation-studies.md, tests/baselines.toml).

use sph_cosim::math::Real;
use sph_cosim::scene::Scene;
use sph_cosim::solver::refined::RefinedSolver;
use sph_cosim::solver::Solver;
use sph_cosim::sph::refinement::Role;

fn scene(per_unit: usize, end: Real) -> Scene {
    Scene::load(
        "vortex_advection",
        &[
            format!("resolution.particles={per_unit}"),
            format!("time.end={end}"),
        ],
    )
    .unwrap()
}

/// The box of the refined runs, on the coarse lattice's lines: at 20 per unit its fine band
/// (4Δx_0 + Δx_1 = 0.3) fits the periodic box.
const BOX: &str = "refinement=[{ min = [0.4, 0.4], max = [1.2, 0.6] }]";

/// Two levels, `fine` per unit inside [`BOX`] and half that outside.
fn refined(fine: usize, end: Real) -> (Scene, RefinedSolver) {
    let scene = Scene::load(
        "vortex_advection",
        &[
            format!("resolution.particles={fine}"),
            format!("time.end={end}"),
            BOX.into(),
        ],
    )
    .unwrap();
    let solver = scene.refined_solver().unwrap();
    (scene, solver)
}

fn owner_volume(s: &RefinedSolver) -> Real {
    (0..s.levels().len())
        .map(|l| {
            let p = s.levels()[l].particles();
            let roles = s.roles(l);
            (0..p.len())
                .filter(|&i| roles[i] == Role::Owner)
                .map(|i| p.mass[i] / p.rho[i])
                .sum::<Real>()
        })
        .sum()
}

#[test]
fn a_refined_vortex_runs_with_its_owners_tiling_the_box() {
    let (_, mut s) = refined(20, 0.3);
    let area = owner_volume(&s);
    assert!((area - 2.0).abs() < 1e-9, "owner volume {area}");
    let steps = s.advance_to(0.3, |_| {}).unwrap();
    assert!(steps > 10);
    assert!((s.time() - 0.3).abs() < 1e-12);
    let st = *s.stats();
    assert!(st.splits > 0 && st.removals > 0, "{st:?}");
    // Owners change level a whole particle at a time as they cross the box's edges, so the owner
    // volume moves by up to a column of coarse particles along the box's height (0.8 × Δx_1).
    let area = owner_volume(&s);
    assert!(
        (area - 2.0).abs() < 0.8 * 0.1,
        "owner volume {area} after the run"
    );
}

/// The levels' particles, bit for bit, after a short run on a pool of `threads`.
fn run_on(threads: usize) -> Vec<sph_cosim::sph::particles::ParticleSet> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (_, mut s) = refined(20, 0.2);
        s.advance_to(0.2, |_| {}).unwrap();
        s.levels().iter().map(|l| l.particles().clone()).collect()
    })
}

#[test]
fn a_refined_run_does_not_depend_on_the_thread_count() {
    let one = run_on(1);
    let two = run_on(2);
    assert_eq!(one, two);
}

#[test]
fn an_undone_step_gives_back_the_state_it_started_from() {
    let sc = scene(20, 0.1);
    let mut s = Solver::new(sc.solver_config(), sc.particles()).unwrap();
    s.step().unwrap();
    let before = s.state();
    let (t, steps) = (s.time(), s.steps());
    s.step().unwrap();
    s.undo_step();
    assert_eq!(s.time(), t);
    assert_eq!(s.steps(), steps);
    assert_eq!(s.state().particles, before.particles);
    // The next step repeats the undone one.
    s.step().unwrap();
    let again = s.state();
    let mut r = Solver::new(sc.solver_config(), sc.particles()).unwrap();
    r.step().unwrap();
    r.step().unwrap();
    assert_eq!(again.particles, r.state().particles);
}

/// Save → steps → restore → the same steps: bit for bit, through the splits and removals the
/// steps make (the particle counts change between the save and the end).
#[test]
fn a_restored_refined_scene_repeats_its_steps_bit_for_bit() {
    let (_, mut s) = refined(20, 0.4);
    s.advance_to(0.1, |_| {}).unwrap();
    let saved = s.state();
    let before = *s.stats();
    s.advance_to(0.3, |_| {}).unwrap();
    let first: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
    let after = *s.stats();
    assert!(after.splits > before.splits && after.removals > before.removals);
    assert_ne!(
        saved.clone(),
        s.state(),
        "the steps after the save changed nothing"
    );
    s.restore(&saved).unwrap();
    assert_eq!(s.state(), saved);
    s.advance_to(0.3, |_| {}).unwrap();
    let second: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
    assert_eq!(first, second);
    assert_eq!(*s.stats(), after);
}

/// A refined scene as a co-simulation session: communication steps through splits and removals,
/// the particle count of the fields and the limits following the live count, and Save → Step →
/// Restore → Step, Export → Import → Step and an in-place restore of exported bytes all bit for
/// bit (compared as the exported bytes, every level's particles, roles and marks).
#[test]
fn a_refined_session_steps_saves_restores_and_exports_bit_for_bit() {
    use sph_cosim::session::{SessionError, Simulation, StepStatus};
    let source = Scene::load_source(
        "vortex_advection",
        &["resolution.particles=20".into(), BOX.into()],
    )
    .unwrap();
    let mut sim = Simulation::new(&source, &[], u64::MAX).unwrap();
    assert!(
        sim.passes().contains(&"refinement_step"),
        "{:?}",
        sim.passes()
    );
    let at_start = sim.fluid_particles();
    let refined = |sim: &Simulation| sim.engine().refined().unwrap().clone();
    let owners = |sim: &Simulation| -> usize {
        let r = refined(sim);
        (0..r.levels().len())
            .map(|l| r.roles(l).iter().filter(|&&x| x == Role::Owner).count())
            .sum()
    };
    let h = 0.05;
    let never = || false;
    let step = |sim: &mut Simulation| {
        let t = sim.time();
        let out = sim.step(t, h, &[], 1_000_000, &never).unwrap();
        assert_eq!(out.status, StepStatus::Ok, "{}", out.message);
    };
    // On until fine particles left their band (the stream carries the fluid through the box).
    while refined(&sim).stats().removals == 0 && sim.time() < 1.0 {
        step(&mut sim);
    }
    let stats = *refined(&sim).stats();
    assert!(stats.splits > 0 && stats.removals > 0, "{stats:?}");
    let fields = sim.fields(&[], 1).unwrap();
    assert_eq!(fields.count, owners(&sim));
    // Every level's owners, the finest first.
    assert!(fields.level.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(fields.level.first(), Some(&0));
    assert_eq!(fields.level.last(), Some(&1));
    assert!(fields.x.iter().all(|x| x.is_finite()));
    let picture = sim.render(320, None).unwrap();
    assert_eq!(picture.rgb.len(), 3 * picture.width * picture.height);

    let t1 = sim.time();
    let state = sim.save(4).unwrap();
    let exported = sim.export();
    step(&mut sim);
    step(&mut sim);
    let after = sim.export();
    assert_ne!(refined(&sim).stats(), &stats);

    assert_eq!(sim.restore(&state).unwrap(), t1);
    assert_eq!(sim.export(), exported);
    step(&mut sim);
    step(&mut sim);
    assert_eq!(sim.export(), after, "Save -> Step -> Restore -> Step");

    let mut imported = Simulation::import(&exported, u64::MAX).unwrap();
    assert_eq!(imported.time(), t1);
    step(&mut imported);
    step(&mut imported);
    assert_eq!(imported.export(), after, "Export -> Import -> Step");

    assert_eq!(sim.restore_exported(&exported).unwrap(), t1);
    step(&mut sim);
    step(&mut sim);
    assert_eq!(sim.export(), after, "Export -> restore in place -> Step");

    // The limits count the particles the scene holds.
    match Simulation::new(&source, &[], at_start as u64 - 1) {
        Err(SessionError::ResourceExhausted(m)) => assert!(m.contains("limit"), "{m}"),
        other => panic!("not refused: {:?}", other.map(|s| s.fluid_particles())),
    }
    match Simulation::import(&exported, at_start as u64 / 2) {
        Err(SessionError::ResourceExhausted(_)) => {}
        other => panic!("not refused: {:?}", other.map(|s| s.fluid_particles())),
    }
    // A uniform scene's state is not this scene's.
    let uniform =
        Scene::load_source("vortex_advection", &["resolution.particles=20".into()]).unwrap();
    let other = Simulation::new(&uniform, &[], u64::MAX).unwrap().export();
    assert!(sim.restore_exported(&other).is_err());
    assert_eq!(sim.export(), after, "a refused restore changes nothing");
}

/// A refined fish driven through a session: the undulation input set on every level, the box
/// following the fish with a smoothed heading, and a save and restore through the body's motion
/// (and the box's heading) repeat the outputs bit for bit.
#[test]
fn a_refined_fish_session_takes_its_inputs_and_restores_bit_for_bit() {
    use sph_cosim::session::Simulation;
    let source = Scene::load_source(
        "fish_control",
        &[
            "resolution.particles=14".into(),
            "refinement=[{ body = \"fish\", ahead = 0.6, sides = 0.6, wake = 0.6, heading = \"smoothed\", heading_time = 0.2 }]".into(),
        ],
    )
    .unwrap();
    let mut sim = Simulation::new(&source, &[], u64::MAX).unwrap();
    let amplitude = sim
        .variables()
        .by_name("fish.amplitude")
        .unwrap()
        .value_reference;
    let never = || false;
    let t = sim.time();
    sim.step(t, 0.05, &[(amplitude, 0.1)], 1_000_000, &never)
        .unwrap();
    let saved = sim.save(1).unwrap();
    let run = |sim: &mut Simulation| {
        let mut outs = Vec::new();
        for _ in 0..2 {
            let t = sim.time();
            sim.step(t, 0.05, &[], 1_000_000, &never).unwrap();
            outs.push(
                sim.outputs()
                    .into_iter()
                    .map(|(vr, x)| (vr, x.to_bits()))
                    .collect::<Vec<_>>(),
            );
        }
        outs
    };
    let first = run(&mut sim);
    let r = sim.engine().refined().unwrap();
    let levels: Vec<_> = r
        .levels()
        .iter()
        .map(|l| l.swimming(0).unwrap().inputs)
        .collect();
    assert!(
        levels.windows(2).all(|w| w[0] == w[1]),
        "every level takes the input: {levels:?}"
    );
    let heading = |sim: &Simulation| {
        let r = sim.engine().refined().unwrap();
        r.map().regions()[0].0.angle().to_bits()
    };
    let box_after = heading(&sim);
    sim.restore(&saved).unwrap();
    assert_eq!(run(&mut sim), first);
    assert_eq!(heading(&sim), box_after);
}

/// The refined cylinder (`cylinder_re100_unbounded`, three levels) at 8 per D at the body.
fn cylinder(end: Real) -> RefinedSolver {
    Scene::load(
        "cylinder_re100_unbounded",
        &["resolution.particles=8".into(), format!("time.end={end}")],
    )
    .unwrap()
    .refined_solver()
    .unwrap()
}

/// A solid in a refined scene: every level has it (ghosts at its own spacing), its loads are the
/// finest level's, and the owners' volume and mass move only by whole particles changing level.
#[test]
fn a_refined_cylinder_takes_its_loads_from_the_finest_level_and_keeps_the_volume() {
    let mut s = cylinder(3.0);
    assert_eq!(s.levels().len(), 3);
    for l in s.levels() {
        assert!(l.boundary().is_some_and(|b| !b.is_empty()));
    }
    let v0 = owner_volume(&s);
    let mass = |s: &RefinedSolver, l: usize| -> Real {
        let p = s.levels()[l].particles();
        let roles = s.roles(l);
        (0..p.len())
            .filter(|&i| roles[i] == Role::Owner)
            .map(|i| p.mass[i])
            .sum()
    };
    let m0: Real = (0..3).map(|l| mass(&s, l)).sum();
    s.advance_to(3.0, |_| {}).unwrap();
    let st = *s.stats();
    assert!(st.splits > 0 && st.removals > 0, "{st:?}");
    // The constraint corrects the integration's drift only: the owner volume moves by what the
    // refinement steps move between levels, whole particles (bounded as the mass below, ρ0 = 1).
    let v = owner_volume(&s);
    assert!(
        (v - v0).abs() < 14.0 * 0.25 / 0.5,
        "owner volume {v0} -> {v}"
    );
    // Owners change level a whole particle at a time: the owner mass moves by whole particles,
    // within a column of coarse ones (up to 2 × 7 D tall at Δx_2 = 0.5, m = 0.25).
    let m: Real = (0..3).map(|l| mass(&s, l)).sum();
    assert!((m - m0).abs() < 14.0 * 0.25 / 0.5, "owner mass {m0} -> {m}");
    let loads = s.body_loads(0).unwrap();
    assert_eq!(Some(loads), s.levels()[0].body_loads(0));
    // The stream has reached U (the ramp ends at t = 2): the drag is on.
    assert!(loads.force.x > 0.0, "{loads:?}");
}

/// Save → steps → restore → the same steps, bit for bit, with a solid and three levels; and the
/// same run on one thread and on two.
#[test]
fn a_restored_refined_cylinder_repeats_its_steps_on_any_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = cylinder(0.6);
            s.advance_to(0.3, |_| {}).unwrap();
            let saved = s.state();
            s.advance_to(0.6, |_| {}).unwrap();
            let first: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
            s.restore(&saved).unwrap();
            s.advance_to(0.6, |_| {}).unwrap();
            let second: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
            assert_eq!(first, second);
            first
        })
    };
    assert_eq!(run(1), run(2));
}

/// A solid's undone step puts its loads back with its state.
#[test]
fn an_undone_step_puts_a_solids_loads_back() {
    let sc = Scene::load(
        "cylinder_re100",
        &[
            "resolution.particles=6".into(),
            "numerics.reorder_interval=1000000".into(),
        ],
    )
    .unwrap();
    let mut s = Solver::new(sc.solver_config(), sc.particles()).unwrap();
    s.step().unwrap();
    let before = s.state();
    s.step().unwrap();
    assert_ne!(s.body_loads(0), before.loads.first().copied());
    s.undo_step();
    assert_eq!(s.state(), before);
}

/// A box that follows a moving body: the fish of `fish_free` swimming from rest at 14 per L, its
/// box around it. After each step the coarser level's solid has the finest level's state, and the
/// box sits where the fish is; a restore repeats the steps bit for bit.
#[test]
fn a_box_follows_a_swimming_fish_and_the_coarse_level_follows_the_finest() {
    let scene = Scene::load(
        "fish_free",
        &[
            "resolution.particles=14".into(),
            "refinement=[{ body = \"fish\", ahead = 0.2, sides = 0.2, wake = 0.4 }]".into(),
        ],
    )
    .unwrap();
    let mut s = scene.refined_solver().unwrap();
    let pose =
        |s: &RefinedSolver, l: usize| s.levels()[l].boundary().unwrap().states().next().unwrap();
    let box_at_start = s.map().regions()[0].0;
    let offset = box_at_start.center() - pose(&s, 0).pos;
    s.advance_to(0.1, |_| {}).unwrap();
    let saved = s.state();
    s.advance_to(0.2, |_| {}).unwrap();
    let (fine, coarse) = (pose(&s, 0), pose(&s, 1));
    assert_eq!(fine, coarse);
    assert!(fine.vel.x > 0.0, "the fish swims: {fine:?}");
    let moved = s.map().regions()[0].0;
    // The box is carried rigidly with the fish's centre (and turned by its recoil angle).
    assert!(
        ((moved.center() - fine.pos).norm() - offset.norm()).abs() < 1e-12,
        "{moved:?} {box_at_start:?} {fine:?} {offset}"
    );
    assert_eq!(moved.half(), box_at_start.half());
    assert!(moved.center().x > box_at_start.center().x);
    let first: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
    s.restore(&saved).unwrap();
    s.advance_to(0.2, |_| {}).unwrap();
    let second: Vec<_> = s.levels().iter().map(|l| l.state()).collect();
    assert_eq!(first, second);
}
