//! Solids through the interface over localhost: a body's outputs arrive through Step and GetForces
//! and agree with what `validate` computes for the same run (the same scene stepped in-process).

mod common;

use common::*;
use sph_cosim::scene::Scene;
use sph_cosim::service::proto::{self, StepStatus};
use sph_cosim::service::ServerOptions;
use sph_cosim::solver::Solver;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn body_outputs_arrive_through_step_and_get_forces() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let overrides = vec!["resolution.particles=10".to_string()];
    let s = init(
        &mut c,
        proto::InitRequest {
            scene: "floating_body".into(),
            overrides: overrides.clone(),
            ..Default::default()
        },
    )
    .await;
    assert!(s.init.ghost_particles > 0);
    assert!(s.init.passes.iter().any(|p| p == "rigid_body_dynamics"));
    let (h, steps) = (0.01, 5);
    let mut last = None;
    for k in 0..steps {
        let r = c
            .step(step_req(&s, k as f64 * h, h, &[]))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.status, StepStatus::Ok as i32, "{}", r.message);
        assert_eq!(r.bodies.len(), 2);
        last = Some(r);
    }
    let step = last.unwrap();
    let forces = c
        .get_forces(proto::GetForcesRequest {
            session_id: s.id.clone(),
            body: "box".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(forces.bodies.len(), 1);
    let bf = &forces.bodies[0];
    assert_eq!(bf, &step.bodies[1]);
    assert_eq!(bf.name, "box");
    // The outputs carry the same numbers.
    let value = |name: &str| {
        let vr = s.vr(name);
        step.outputs
            .iter()
            .find(|v| v.value_reference == vr)
            .unwrap()
            .value
    };
    assert_eq!(value("box.fy").to_bits(), bf.force.unwrap().y.to_bits());
    assert_eq!(value("box.y").to_bits(), bf.position.unwrap().y.to_bits());
    assert_eq!(value("box.vy").to_bits(), bf.velocity.unwrap().y.to_bits());
    assert_eq!(
        value("tank.fy").to_bits(),
        step.bodies[0].force.unwrap().y.to_bits()
    );
    // The fluid holds the box up: near its weight, M g = 500 · 0.5 · 9.81.
    let weight = 500.0 * 0.5 * 9.81;
    assert!(
        (bf.force.unwrap().y - weight).abs() < 0.2 * weight,
        "{:?}",
        bf.force
    );

    // The same run in-process, as `validate` steps it: the same numbers, bit for bit.
    let scene = Scene::load("floating_body", &overrides).unwrap();
    let mut solver = Solver::new(scene.solver_config(), scene.particles()).unwrap();
    for k in 1..=steps {
        solver.advance_to(k as f64 * h, |_| {}).unwrap();
    }
    let b = &solver.boundary().unwrap().solids[1];
    assert_eq!(b.state.pos.y.to_bits(), bf.position.unwrap().y.to_bits());
    assert_eq!(b.loads.force.y.to_bits(), bf.force.unwrap().y.to_bits());
    assert_eq!(b.loads.power.to_bits(), bf.power.to_bits());

    // An unknown body is NOT_FOUND and names the bodies there are.
    let e = c
        .get_forces(proto::GetForcesRequest {
            session_id: s.id.clone(),
            body: "boat".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(e.message().contains("tank, box"), "{}", e.message());
    server.stop().await;
}
