//! The solver's own temporal order: its RK4 stage loop (spec §11) run on a smooth flow with the
//! particle shifting off (shifting is a per-step position correction, not part of the ODE), at
//! several fixed Δt against a run at a much smaller one. Halving Δt must divide the error by about
//! 2⁴; the test asks for an observed order of at least 3.5 and the leapfrog's of at least 1.8.

use std::collections::HashMap;

use sph_cosim::math::Real;
use sph_cosim::scene::Scene;
use sph_cosim::solver::Solver;

/// Taylor–Green at 16 particles across the box, shifting off, with `integrator`.
fn solver(integrator: &str) -> Solver {
    let scene = Scene::load(
        "taylor_green",
        &[
            "resolution.particles=16".into(),
            "numerics.shifting=false".into(),
            format!("numerics.integrator=\"{integrator}\""),
        ],
    )
    .expect("scene");
    let names = scene.pipeline().pass_names();
    assert!(
        !names.contains(&"particle_shifting"),
        "shifting still on: {names:?}"
    );
    Solver::new(scene.solver_config(), scene.particles()).expect("solver")
}

/// The positions and velocities by particle id after `n` equal steps to `t_end`.
fn run(integrator: &str, t_end: Real, n: u32) -> HashMap<u32, [Real; 4]> {
    let mut s = solver(integrator);
    let dt = t_end / n as Real;
    for _ in 0..n {
        s.step_dt(dt).expect("step");
    }
    assert!((s.time() - t_end).abs() < 1e-12, "{} != {t_end}", s.time());
    let p = s.particles();
    p.id.iter()
        .zip(p.pos.iter().zip(&p.vel))
        .map(|(&id, (x, u))| (id, [x.x, x.y, u.x, u.y]))
        .collect()
}

/// The largest difference of position and velocity (velocity in units of U, positions of the box)
/// between two runs.
fn max_difference(a: &HashMap<u32, [Real; 4]>, b: &HashMap<u32, [Real; 4]>) -> Real {
    assert_eq!(a.len(), b.len());
    a.iter()
        .map(|(id, x)| {
            let y = &b[id];
            (0..4).map(|k| (x[k] - y[k]).abs()).fold(0.0, Real::max)
        })
        .fold(0.0, Real::max)
}

/// Observed orders log2(e(Δt)/e(Δt/2)) over the step counts `ns`, against `reference` steps.
fn orders(integrator: &str, ns: &[u32], reference: u32) -> (Vec<Real>, Vec<Real>) {
    // Four acoustic steps at CFL 1 (h/c0 each): long enough for the pressure waves to matter.
    let s = solver("rk4");
    let (dt_stable, _) = s.stable_dt();
    let t_end = 4.0 * dt_stable;
    let exact = run(integrator, t_end, reference);
    let errors: Vec<Real> = ns
        .iter()
        .map(|&n| max_difference(&run(integrator, t_end, n), &exact))
        .collect();
    let p = errors.windows(2).map(|e| (e[0] / e[1]).log2()).collect();
    (errors, p)
}

#[test]
fn the_solvers_rk4_stage_loop_is_fourth_order() {
    let (errors, p) = orders("rk4", &[8, 16, 32], 256);
    println!("rk4: errors {errors:?}, observed orders {p:?}");
    assert!(
        errors.iter().all(|e| *e > 1e-14),
        "{errors:?}: below round-off"
    );
    assert!(p.iter().all(|&p| p >= 3.5), "observed orders {p:?}");
}

#[test]
fn the_leapfrog_is_second_order() {
    let (errors, p) = orders("leapfrog", &[16, 32, 64], 1024);
    println!("leapfrog: errors {errors:?}, observed orders {p:?}");
    assert!(p.iter().all(|&p| p >= 1.8), "observed orders {p:?}");
}
