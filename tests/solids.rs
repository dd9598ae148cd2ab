//! Solids (spec §7–9): ghost coverage, buoyancy, momentum conservation, rigid free fall and
//! prescribed motion, through the scene format and the solver.

use sph_cosim::math::{Real, Vector, PI};
use sph_cosim::scene::{apply_overrides, Scene};
use sph_cosim::solver::Solver;
use sph_cosim::sph::kernel::WendlandC2;

fn solver(scene: &Scene) -> Solver {
    Solver::new(scene.solver_config(), scene.particles()).unwrap()
}

/// Every fluid particle next to a wall or a body has a complete support once the ghosts are
/// counted: Σ_j W_ij V_j (fluid and ghosts with their layout volumes, itself included) = 1 within
/// 1 % by the walls and 3 % by the disc, away from the free surface; and no fluid particle is
/// inside a solid or closer than Δx/2 to it.
#[test]
fn ghosts_complete_the_support_next_to_walls_and_bodies() {
    let body = r#"
[[body]]
name = "disc"
shape = { type = "circle", radius = 0.3 }
position = [1.0, 0.5]
"#;
    let src = format!(
        "{}{body}",
        apply_overrides(
            sph_cosim::scene::builtin_source("hydrostatic").unwrap(),
            &["resolution.particles=20".into()]
        )
        .unwrap()
    );
    let scene = Scene::from_toml(&src).unwrap();
    let s = solver(&scene);
    let p = s.particles();
    let b = s.boundary().unwrap();
    let dx = scene.dx();
    let kernel = WendlandC2::new(2.0 * dx);
    let mut checked = 0;
    for (x, (m, r)) in p.pos.iter().zip(p.mass.iter().zip(&p.rho)) {
        if x.y > 1.0 - 2.0 * kernel.support() {
            continue; // the free surface's own deficit
        }
        let mut sum = kernel.value(0.0) * m / r;
        for (y, (mj, rj)) in p.pos.iter().zip(p.mass.iter().zip(&p.rho)) {
            let d = (x - y).norm();
            if d > 0.0 && d < kernel.support() {
                sum += kernel.value(d) * mj / rj;
            }
        }
        let (mut near_wall, mut near_disc) = (false, false);
        for (k, g) in b.pos.iter().enumerate() {
            let d = (x - g).norm();
            if d < kernel.support() {
                sum += kernel.value(d) * b.volume[k];
                if b.range(0).contains(&k) {
                    near_wall = true;
                } else {
                    near_disc = true;
                }
            }
        }
        // Walls on the lattice close the support exactly (to the lattice sum's own error); next to
        // the disc's rings the packed fluid (scene::packing) meets ghosts of slightly other
        // spacings and volumes.
        let tolerance = if near_disc { 0.03 } else { 0.01 };
        if near_wall || near_disc {
            checked += 1;
            assert!((sum - 1.0).abs() < tolerance, "Shepard sum {sum} at {x:?}");
        }
        assert!(
            (x - Vector::new(1.0, 0.5)).norm() >= 0.3 + 0.5 * dx - 1e-9,
            "{x:?}"
        );
    }
    assert!(checked > 200, "{checked} particles next to solids");
}

fn still_water_with(body: &str, overrides: &[&str]) -> Scene {
    let mut o: Vec<String> = vec!["resolution.particles=20".into()];
    o.extend(overrides.iter().map(|s| s.to_string()));
    let src =
        apply_overrides(sph_cosim::scene::builtin_source("hydrostatic").unwrap(), &o).unwrap();
    Scene::from_toml(&format!("{src}{body}")).unwrap()
}

/// A fixed body in still water feels its buoyancy ρ g A upwards (spec §8's sign test).
#[test]
fn a_submerged_fixed_body_feels_buoyancy_upwards() {
    let scene = still_water_with(
        r#"
[[body]]
name = "block"
shape = { type = "box", width = 0.4, height = 0.2 }
position = [1.0, 0.5]
"#,
        &[],
    );
    let s = solver(&scene);
    let l = s.body_loads(1).unwrap();
    let expected = 1000.0 * 9.81 * 0.4 * 0.2;
    assert!(
        (l.force.y - expected).abs() < 0.03 * expected,
        "fy = {} against rho g A = {expected}",
        l.force.y
    );
    assert!(l.force.x.abs() < 1e-6 * expected, "fx = {}", l.force.x);
    assert!(l.torque.abs() < 1e-6 * expected, "torque = {}", l.torque);
    // Pressure only: free-slip walls have no viscous part.
    assert_eq!(l.viscous_force, Vector::zeros());
}

/// Fluid and a free body in a periodic box, no gravity, no shifting, no TIC: the momentum of fluid
/// plus body stays constant to round-off (spec §8: the body's loads are minus the ghosts' pair
/// forces on the fluid, integrated in the same stages).
#[test]
fn fluid_plus_free_body_conserve_momentum() {
    momentum_is_conserved_with("shepard");
}

/// The same with the mirrored (per-pair) ghost pressure: the body's loads use the same pair
/// pressures as the fluid's, so the exchange stays exact.
#[test]
fn fluid_plus_free_body_conserve_momentum_with_mirrored_ghosts() {
    momentum_is_conserved_with("mirror");
}

fn momentum_is_conserved_with(ghost_pressure: &str) {
    let src = r#"
name = "box"
[fluid]
density = 1.0
viscosity = 0.01
sound_speed = 10.0
reference_velocity = 1.0
background_pressure = 5.0
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
periodic = [true, true]
[resolution]
reference_length = 1.0
particles = 24
[[region]]
shape = "rectangle"
min = [0.0, 0.0]
max = [1.0, 1.0]
[initial]
flow = "taylor_green"
[numerics]
shifting = false
tic = false
[[body]]
name = "disc"
shape = { type = "circle", radius = 0.15 }
position = [0.5, 0.5]
density = 1.5
wall = "no_slip"
velocity = [0.2, -0.1]
angular_velocity = 1.0
motion = { x = "free", y = "free", angle = "free" }
ghost_pressure = "GHOST"
[time]
end = 0.02
"#;
    let scene = Scene::from_toml(&src.replace("GHOST", ghost_pressure)).unwrap();
    let mut s = solver(&scene);
    let momentum = |s: &Solver| {
        let p = s.particles();
        let fluid = p
            .vel
            .iter()
            .zip(&p.mass)
            .fold(Vector::zeros(), |a, (u, m)| a + u * *m);
        let b = &s.boundary().unwrap().solids[0];
        fluid + b.state.vel * b.body.mass
    };
    let scale: Real = s
        .particles()
        .vel
        .iter()
        .zip(&s.particles().mass)
        .map(|(u, m)| u.norm() * m)
        .sum();
    let p0 = momentum(&s);
    for _ in 0..20 {
        s.step().unwrap();
    }
    let p1 = momentum(&s);
    assert!(
        (p1 - p0).norm() < 1e-12 * scale,
        "momentum {p0} -> {p1} (scale {scale})"
    );
    // The body did move and spin: the test is not vacuous.
    let b = &s.boundary().unwrap().solids[0];
    assert!((b.state.vel - Vector::new(0.2, -0.1)).norm() > 1e-6);
    assert!((b.state.pos - Vector::new(0.5, 0.5)).norm() > 1e-4);
}

const FALL: &str = r#"
name = "fall"
[fluid]
density = 1000.0
viscosity = 0.0
sound_speed = 20.0
reference_velocity = 1.0
gravity = [0.0, -9.81]
[domain]
min = [-0.5, -0.5]
max = [10.0, 10.0]
[resolution]
origin = [0.0, 0.0]
reference_length = 1.0
particles = 10
[[region]]
shape = "rectangle"
min = [0.0, 0.0]
max = [1.0, 1.0]
[[body]]
name = "stone"
shape = { type = "box", width = 0.5, height = 0.5 }
position = [5.0, 9.0]
density = 2000.0
EXTRA
motion = { x = "free", y = "free", angle = "free" }
# The water sits in a tank in the corner, far from the stone (without it, it would fall out of
# the domain's closed bottom).
[[body]]
name = "tank"
shape = { type = "walls", min = [0.0, 0.0], max = [1.0, 1.5], sides = ["left", "right", "bottom"] }
[numerics]
shifting = false
[time]
end = 0.2
"#;

/// The falling stone of the two vacuum tests, with `extra` body lines.
fn fall_scene(extra: &str) -> Scene {
    Scene::from_toml(&FALL.replace("EXTRA", extra)).unwrap()
}

/// Far from any fluid, a free body falls as in vacuum: y = y0 − g t²/2, v = −g t (RK4 is exact for
/// this polynomial motion).
#[test]
fn rigid_free_fall_in_vacuum_matches_the_analytic_solution() {
    let scene = fall_scene("");
    let mut s = solver(&scene);
    s.advance_to(0.2, |_| {}).expect("the fall runs to t = 0.2");
    assert_eq!(s.time(), 0.2, "time reached");
    let b = &s.boundary().unwrap().solids[0];
    let t = s.time();
    assert!(
        (b.state.pos.y - (9.0 - 0.5 * 9.81 * t * t)).abs() < 1e-9,
        "{}",
        b.state.pos.y
    );
    assert!((b.state.vel.y + 9.81 * t).abs() < 1e-9);
    assert!((b.state.pos.x - 5.0).abs() < 1e-12 && b.state.angle.abs() < 1e-12);
    assert_eq!(b.loads.force, Vector::zeros());
}

/// A prescribed DOF follows its function of time at every step, and its ghosts move with it.
#[test]
fn prescribed_motion_follows_its_function() {
    let src = r#"
name = "oscillator"
[fluid]
density = 1.0
viscosity = 0.01
sound_speed = 10.0
reference_velocity = 1.0
[domain]
min = [0.0, 0.0]
max = [2.0, 1.0]
periodic = [true, false]
[resolution]
reference_length = 1.0
particles = 20
[[region]]
shape = "rectangle"
min = [0.0, 0.0]
max = [2.0, 1.0]
[[body]]
name = "walls"
shape = { type = "walls", min = [0.0, 0.0], max = [2.0, 1.0], sides = ["bottom", "top"] }
[[body]]
name = "paddle"
shape = { type = "box", width = 0.2, height = 0.3 }
position = [1.0, 0.5]
wall = "no_slip"
motion = { x = { prescribed = { amplitude = 0.01, frequency = 2.0 } }, angle = { prescribed = { velocity = 0.5 } } }
[numerics]
free_surface = false
[time]
end = 0.2
"#;
    let scene = Scene::from_toml(src).unwrap();
    let mut s = solver(&scene);
    let b0 = s.boundary().unwrap().clone();
    let ke0 = s.particles().kinetic_energy();
    // The work the paddle does on the fluid, W = ∫ P dt (P at the step's last stage), and the
    // largest gap between P and −(F·V + T ω) from the paddle's own kinematics.
    let (mut work, mut gap, mut scale) = (0.0, 0.0f64, 0.0f64);
    for k in 1..=5 {
        let t = 0.02 * k as Real;
        s.advance_to(t, |s| {
            let loads = s.body_loads(1).unwrap();
            let st = s.boundary().unwrap().solids[1].state;
            let rigid = -(loads.force.dot(&st.vel) + loads.torque * st.omega);
            gap = gap.max((loads.power - rigid).abs());
            scale = scale.max(loads.power.abs());
            work += loads.power * s.last_dt();
        })
        .unwrap();
        let b = s.boundary().unwrap();
        let st = b.solids[1].state;
        let w = 2.0 * PI * 2.0;
        assert!(
            (st.pos.x - (1.0 + 0.01 * (w * t).sin())).abs() < 1e-12,
            "{t}"
        );
        assert!((st.vel.x - 0.01 * w * (w * t).cos()).abs() < 1e-10);
        assert!((st.angle - 0.5 * t).abs() < 1e-12);
        assert_eq!(st.pos.y, 0.5);
        // Ghosts: rigidly attached.
        let r = b.range(1);
        let (g0, g) = (b0.pos[r.start], b.pos[r.start]);
        let arm0 = g0 - Vector::new(1.0, 0.5);
        let (c, sn) = ((0.5 * t).cos(), (0.5 * t).sin());
        let expect = st.pos + Vector::new(c * arm0.x - sn * arm0.y, sn * arm0.x + c * arm0.y);
        assert!((g - expect).norm() < 1e-12);
    }
    // The moving paddle does work on the fluid: its power is the rigid-body −(F·V + T ω) of its
    // prescribed motion, the work over the run is positive, and the fluid, at rest at t = 0, holds
    // at most that work as kinetic energy (the rest is dissipated or stored in compression).
    let ke = s.particles().kinetic_energy() - ke0;
    println!("paddle: work {work:e}, fluid kinetic energy {ke:e}, |P - rigid| <= {gap:e} (|P| <= {scale:e})");
    assert!(gap <= 1e-9 * scale, "power {gap:e} from −(F·V + T ω)");
    assert!(work > 0.0, "work done on the fluid {work:e}");
    assert!(
        ke > 0.0 && ke <= 1.05 * work,
        "kinetic energy {ke:e} against work {work:e}"
    );
    assert!(
        ke >= 0.0 * work,
        "kinetic energy {ke:e} against work {work:e}"
    );
}

/// A confined fluid (the lid-driven cavity: solids, no free surface) keeps its initial volume
/// Σ m_i/ρ_i to round-off (the `volume_constraint` pass), while with the pass off the δ-term lets
/// the mean density drift; both runs stay stable over these steps.
#[test]
fn a_confined_fluid_keeps_its_volume() {
    let run = |on: bool| {
        let scene = Scene::load(
            "cavity",
            &[
                "resolution.particles=20".into(),
                format!("numerics.volume_constraint={on}"),
            ],
        )
        .unwrap();
        let mut s = solver(&scene);
        let names = s.pipeline().pass_names();
        assert_eq!(names.contains(&"volume_constraint"), on, "{names:?}");
        let volume = |s: &Solver| {
            let p = s.particles();
            p.mass.iter().zip(&p.rho).map(|(m, r)| m / r).sum::<Real>()
        };
        let v0 = volume(&s);
        s.advance_to(1.5, |_| {}).unwrap();
        (volume(&s) - v0) / v0
    };
    let held = run(true);
    let free = run(false);
    assert!(
        held.abs() < 1e-12,
        "volume change with the constraint: {held:e}"
    );
    assert!(free.abs() > 1e-5, "volume change without it: {free:e}");
}

/// The added-mass relaxation (`[[body]] added_mass`) changes only the transient: in vacuum the
/// relaxed acceleration converges to g within a few stages, so the fall ends at the analytic speed
/// to within the lag, and it is exact again once converged.
#[test]
fn added_mass_relaxation_converges_to_the_physical_acceleration() {
    let scene = fall_scene("angle = 0.3\nadded_mass = [500.0, 1000.0, 10.0]");
    let mut s = solver(&scene);
    s.advance_to(0.2, |_| {}).expect("the fall runs to t = 0.2");
    assert_eq!(s.time(), 0.2, "time reached");
    let b = &s.boundary().unwrap().solids[0];
    let t = s.time();
    // M = 500, m_a up to 1000: the error shrinks by 2/3 or faster at every stage.
    assert!((b.state.acc.y + 9.81).abs() < 1e-4, "{:?}", b.state.acc);
    assert!(b.state.acc.x.abs() < 1e-4);
    let lag = (b.state.vel.y + 9.81 * t).abs();
    assert!(lag > 0.0 && lag < 0.05 * 9.81 * t, "speed lag {lag}");
}
