//! The CoSimulation service over real sockets on 127.0.0.1: lifecycle, every refused request with its
//! code and an unchanged session, DISCARD on a blow-up, concurrency, snapshots, auth, health,
//! limits, idle expiry.

mod common;

use std::time::Duration;

use common::*;
use sph_cosim::service::auth::TokenAuth;
use sph_cosim::service::proto::{self, StepStatus};
use sph_cosim::service::ServerOptions;
use sph_cosim::session::Limits;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_lifecycle() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;

    let scenes = c
        .list_scenes(proto::ListScenesRequest {})
        .await
        .unwrap()
        .into_inner()
        .scenes;
    let names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
    assert!(names.contains(&"taylor_green") && names.contains(&"elliptical_drop"));
    assert!(scenes.iter().all(|s| !s.description.is_empty()));

    let s = init(&mut c, tiny_tgv()).await;
    assert_eq!(s.init.fluid_particles, 144);
    assert_eq!(s.init.time, 0.0);
    assert!(s.init.suggested_step > 0.0);
    assert!(s.init.passes.contains(&"particle_shifting".to_string()));
    assert!(!s
        .init
        .passes
        .iter()
        .any(|p| p == "free_surface_detection" || p == "body_force"));
    for name in [
        "time",
        "kinetic_energy",
        "max_speed",
        "max_density_deviation",
    ] {
        let v = s.model().iter().find(|v| v.name == name).unwrap();
        assert_eq!(v.causality, proto::Causality::Output as i32, "{name}");
    }
    let nu = s.model().iter().find(|v| v.name == "nu").unwrap();
    assert_eq!(nu.causality, proto::Causality::Parameter as i32);
    assert_eq!(nu.start, 0.01);
    let fx = s.vr("force_x");

    // Steps land exactly on the communication points, inputs apply from the step's start.
    let h = s.init.suggested_step;
    let mut t = 0.0;
    let mut last_ke = f64::INFINITY;
    for k in 0..3 {
        let r = c
            .step(step_req(&s, t, h, &[(fx, 0.5 * k as f64)]))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.status, StepStatus::Ok as i32, "{}", r.message);
        assert_eq!(r.time, t + h);
        t = r.time;
        assert!(r.substeps >= 1);
        assert!(r.wall_seconds > 0.0);
        assert_eq!(r.outputs.len(), 4);
        assert_eq!(r.outputs[0].value, t);
        let d = r.diagnostics.unwrap();
        assert!(d.max_speed_over_c0 > 0.0 && d.max_speed_over_c0 < 0.2);
        assert!(d.time_step > 0.0 && d.time_step <= h);
        assert!(d.guard.is_empty());
        assert!(r.bodies.is_empty());
        if k == 0 {
            assert!(r.outputs[1].value < last_ke);
        }
        last_ke = r.outputs[1].value;
    }
    let all = c
        .get_variables(get_req(&s, &[]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(all.time, t);
    assert_eq!(all.values.len(), s.model().len());
    assert_eq!(all.values[fx as usize].value, 1.0);

    // A tunable parameter; the next step uses it.
    c.set_variables(set_req(&s, &[(s.vr("nu"), 0.02)]))
        .await
        .unwrap();
    let got = c
        .get_variables(get_req(&s, &[s.vr("nu"), 0]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(got.values[0].value, 0.02);
    assert_eq!(got.values[1].value, t);

    let forces = c
        .get_forces(proto::GetForcesRequest {
            session_id: s.id.clone(),
            body: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(forces.time, t);
    assert!(forces.bodies.is_empty());

    // Fields: all arrays, strided, chunks in order.
    let mut stream = c
        .get_fields(proto::GetFieldsRequest {
            session_id: s.id.clone(),
            fields: vec![],
            stride: 2,
        })
        .await
        .unwrap()
        .into_inner();
    let mut n = 0u64;
    while let Some(chunk) = stream.message().await.unwrap() {
        assert_eq!(chunk.offset, n);
        assert_eq!(chunk.total, 72);
        for len in [
            chunk.x.len(),
            chunk.y.len(),
            chunk.u.len(),
            chunk.v.len(),
            chunk.pressure.len(),
            chunk.density.len(),
            chunk.kind.len(),
        ] {
            assert_eq!(len as u64, chunk.count);
        }
        assert!(chunk.x.iter().all(|x| (0.0..=1.0).contains(x)));
        assert!(chunk.density.iter().all(|r| (r - 1.0).abs() < 0.05));
        n += chunk.count;
    }
    assert_eq!(n, 72);
    let mut only_x = c
        .get_fields(proto::GetFieldsRequest {
            session_id: s.id.clone(),
            fields: vec!["x".into()],
            stride: 0,
        })
        .await
        .unwrap()
        .into_inner();
    let chunk = only_x.message().await.unwrap().unwrap();
    assert_eq!(chunk.x.len(), 144);
    assert!(chunk.u.is_empty() && chunk.kind.is_empty());

    c.terminate(proto::TerminateRequest {
        session_id: s.id.clone(),
    })
    .await
    .unwrap();
    let e = c.step(step_req(&s, t, h, &[])).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let e = c
        .terminate(proto::TerminateRequest {
            session_id: s.id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_request_gets_its_code_and_changes_nothing() {
    let OneStep {
        server,
        mut c,
        s,
        h,
        t,
        before,
    } = one_step().await;
    let fx = s.vr("force_x");

    let steps: Vec<(proto::StepRequest, Code, &str)> = vec![
        (
            step_req(&s, 0.0, h, &[]),
            Code::FailedPrecondition,
            "current_time",
        ),
        (
            step_req(&s, t + 1e-12, h, &[]),
            Code::FailedPrecondition,
            "current_time",
        ),
        (
            step_req(&s, t, 0.0, &[]),
            Code::InvalidArgument,
            "step_size",
        ),
        (step_req(&s, t, -h, &[]), Code::InvalidArgument, "step_size"),
        (
            step_req(&s, t, f64::NAN, &[]),
            Code::InvalidArgument,
            "step_size",
        ),
        (
            step_req(&s, t, f64::INFINITY, &[]),
            Code::InvalidArgument,
            "step_size",
        ),
        (
            step_req(&s, t, h, &[(999, 0.0)]),
            Code::InvalidArgument,
            "999",
        ),
        (
            step_req(&s, t, h, &[(0, 1.0)]),
            Code::InvalidArgument,
            "not an input",
        ),
        (
            step_req(&s, t, h, &[(s.vr("nu"), 0.01)]),
            Code::InvalidArgument,
            "not an input",
        ),
        (
            step_req(&s, t, h, &[(fx, 1e9)]),
            Code::InvalidArgument,
            "outside",
        ),
        (
            step_req(&s, t, h, &[(fx, f64::NAN)]),
            Code::InvalidArgument,
            "not finite",
        ),
        (
            step_req(&s, t, h, &[(fx, 1.0), (fx, 2.0)]),
            Code::InvalidArgument,
            "twice",
        ),
        // A valid input next to a bad one: nothing is applied.
        (
            step_req(&s, t, h, &[(fx, 1.0), (s.vr("force_y"), -1e9)]),
            Code::InvalidArgument,
            "force_y",
        ),
    ];
    for (req, code, needle) in steps {
        let what = format!("{:?}", (req.current_time, req.step_size, &req.inputs));
        let e = c.step(req).await.unwrap_err();
        assert_eq!(e.code(), code, "{what}: {}", e.message());
        assert!(e.message().contains(needle), "{what}: {}", e.message());
        assert_eq!(
            fingerprint(&mut c, &s).await,
            before,
            "{what} changed the session"
        );
    }

    let sets: Vec<(Vec<(u32, f64)>, &str)> = vec![
        (vec![(0, 1.0)], "output"),
        (vec![(s.vr("nu"), -1.0)], "outside"),
        (vec![(s.vr("c0"), f64::INFINITY)], "not finite"),
        (vec![(fx, 0.5), (12345, 0.0)], "12345"),
    ];
    for (values, needle) in sets {
        let e = c.set_variables(set_req(&s, &values)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{values:?}");
        assert!(e.message().contains(needle), "{values:?}: {}", e.message());
        assert_eq!(fingerprint(&mut c, &s).await, before);
    }
    let e = c.get_variables(get_req(&s, &[0, 77])).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let e = c
        .get_fields(proto::GetFieldsRequest {
            session_id: s.id.clone(),
            fields: vec!["x".into(), "vorticity".into()],
            stride: 1,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("vorticity"));
    let e = c
        .restore_state(proto::RestoreStateRequest {
            session_id: s.id.clone(),
            state_id: "state-99".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let e = c
        .get_forces(proto::GetForcesRequest {
            session_id: s.id.clone(),
            body: "cylinder".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert_eq!(fingerprint(&mut c, &s).await, before);

    // A parameter fixed at Init.
    let drop = init(
        &mut c,
        proto::InitRequest {
            scene: "elliptical_drop".into(),
            overrides: vec!["resolution.particles=10".into()],
            ..Default::default()
        },
    )
    .await;
    let e = c
        .set_variables(set_req(&drop, &[(drop.vr("c0"), 1500.0)]))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("fixed at Init"), "{}", e.message());

    // Init errors.
    let toml = std::fs::read_to_string("cases/taylor_green.toml").unwrap();
    let bad_inits: Vec<(proto::InitRequest, &str)> = vec![
        (proto::InitRequest::default(), "exactly one"),
        (
            proto::InitRequest {
                scene: "taylor_green".into(),
                scene_toml: toml.clone(),
                ..Default::default()
            },
            "not both",
        ),
        (
            proto::InitRequest {
                scene: "no_such_scene".into(),
                ..Default::default()
            },
            "no_such_scene",
        ),
        (
            proto::InitRequest {
                scene_toml: toml.replace("[fluid]", "[fluid]\ncolour = 3"),
                ..Default::default()
            },
            "colour",
        ),
        (
            proto::InitRequest {
                scene_toml: toml.replace("sound_speed = 10.0", "sound_speed = -1.0"),
                ..Default::default()
            },
            "fluid.sound_speed",
        ),
        (
            proto::InitRequest {
                parameters: [("reynolds".to_string(), 1.0)].into(),
                ..tiny_tgv()
            },
            "reynolds",
        ),
        (
            proto::InitRequest {
                parameters: [("nu".to_string(), 5.0)].into(),
                ..tiny_tgv()
            },
            "outside",
        ),
        (
            proto::InitRequest {
                parameters: [("force_x".to_string(), 1.0)].into(),
                ..tiny_tgv()
            },
            "not a parameter",
        ),
        (
            proto::InitRequest {
                overrides: vec!["resolution.particles=two".into()],
                ..tiny_tgv()
            },
            "override `resolution.particles=two`: invalid type: string \"two\"",
        ),
    ];
    for (req, needle) in bad_inits {
        let e = c.init(req).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
        assert!(e.message().contains(needle), "{needle}: {}", e.message());
    }
    // Init parameters change the start values.
    let s2 = init(
        &mut c,
        proto::InitRequest {
            parameters: [("nu".to_string(), 0.05)].into(),
            ..tiny_tgv()
        },
    )
    .await;
    let nu = s2.model().iter().find(|v| v.name == "nu").unwrap();
    assert_eq!(nu.start, 0.05);

    for bytes in [
        b"garbage".to_vec(),
        Vec::new(),
        before[..before.len() - 3].to_vec(),
    ] {
        let e = c
            .import_state(proto::ImportStateRequest { state: bytes })
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    }
    let mut corrupt = before.clone();
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 1;
    let e = c
        .import_state(proto::ImportStateRequest { state: corrupt })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("checksum"), "{}", e.message());

    let e = c
        .step(proto::StepRequest {
            session_id: "nope".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert_eq!(fingerprint(&mut c, &s).await, before);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn blow_up_is_discarded_and_the_session_steps_on() {
    let OneStep {
        server,
        mut c,
        s,
        h,
        t,
        before,
    } = one_step().await;
    let c0 = s.vr("c0");
    let set = |v: f64| set_req(&s, &[(c0, v)]);
    // c0 = 0.5 is below the flow speed 1: the |u| < c0 guard trips.
    c.set_variables(set(0.5)).await.unwrap();
    let fx = s.vr("force_x");
    let r = c
        .step(step_req(&s, t, h, &[(fx, 3.0)]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.status, StepStatus::Discard as i32);
    assert_eq!(r.time, t);
    assert!(r.message.contains("speed"), "{}", r.message);
    let d = r.diagnostics.unwrap();
    assert!(!d.guard.is_empty());
    assert_eq!(r.outputs[0].value, t);
    // Back at the state before the step (the input of the discarded step is undone too); only the
    // parameter the master set differs.
    c.set_variables(set(10.0)).await.unwrap();
    assert_eq!(fingerprint(&mut c, &s).await, before);
    let r = c.step(step_req(&s, t, h, &[])).await.unwrap().into_inner();
    assert_eq!(r.status, StepStatus::Ok as i32, "{}", r.message);
    assert_eq!(r.time, t + h);
    let d = r.diagnostics.unwrap();
    assert!(d.max_speed.is_finite() && d.max_speed < 1.5);
    server.stop().await;
}

async fn run_session(
    c: &mut sph_cosim::service::proto::co_simulation_client::CoSimulationClient<
        tonic::transport::Channel,
    >,
    s: &Session,
    k: usize,
    steps: usize,
) -> Vec<Vec<(u32, u64)>> {
    let h = s.init.suggested_step;
    let fx = s.vr("force_x");
    let mut t = 0.0;
    let mut out = Vec::new();
    for j in 0..steps {
        let r = c
            .step(step_req(s, t, h, &[(fx, 0.25 * k as f64 - 0.1 * j as f64)]))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(r.status, StepStatus::Ok as i32);
        t = r.time;
        out.push(bits(&r.outputs));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn eight_concurrent_sessions_match_sequential_ones() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let steps = 4;
    let mut sequential = Vec::new();
    for k in 0..8 {
        let s = init(&mut c, tiny_tgv()).await;
        sequential.push(run_session(&mut c, &s, k, steps).await);
    }
    let mut tasks = Vec::new();
    for k in 0..8 {
        let mut c = server.client().await;
        tasks.push(tokio::spawn(async move {
            let s = init(&mut c, tiny_tgv()).await;
            run_session(&mut c, &s, k, steps).await
        }));
    }
    for (k, task) in tasks.into_iter().enumerate() {
        assert_eq!(task.await.unwrap(), sequential[k], "session {k}");
    }
    // Different inputs give different outputs (the comparison is not vacuous).
    assert_ne!(sequential[0], sequential[1]);
    server.stop().await;
}

/// Two steps from `t` (the first with `fx` = −2), their outputs as bits.
async fn two_steps(
    c: &mut sph_cosim::service::proto::co_simulation_client::CoSimulationClient<
        tonic::transport::Channel,
    >,
    s: &Session,
    t: f64,
    h: f64,
    fx: u32,
) -> [Vec<(u32, u64)>; 2] {
    let first = c
        .step(step_req(s, t, h, &[(fx, -2.0)]))
        .await
        .unwrap()
        .into_inner();
    let second = c
        .step(step_req(s, first.time, h, &[]))
        .await
        .unwrap()
        .into_inner();
    [bits(&first.outputs), bits(&second.outputs)]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn save_restore_and_export_import_are_bit_exact() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    let h = s.init.suggested_step;
    let fx = s.vr("force_x");
    let r = c
        .step(step_req(&s, 0.0, h, &[(fx, 1.0)]))
        .await
        .unwrap()
        .into_inner();
    let t = r.time;
    // A tunable parameter changed before the save is part of the state.
    c.set_variables(set_req(&s, &[(s.vr("nu"), 0.03)]))
        .await
        .unwrap();
    let state_id = c
        .save_state(proto::SaveStateRequest {
            session_id: s.id.clone(),
        })
        .await
        .unwrap()
        .into_inner()
        .state_id;
    let exported = fingerprint(&mut c, &s).await;
    let original = two_steps(&mut c, &s, t, h, fx).await;

    let restored = c
        .restore_state(proto::RestoreStateRequest {
            session_id: s.id.clone(),
            state_id: state_id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(restored.time, t);
    assert_eq!(fingerprint(&mut c, &s).await, exported);
    assert_eq!(two_steps(&mut c, &s, t, h, fx).await, original);

    // Export → Import on a fresh server.
    server.stop().await;
    let fresh = TestServer::start(ServerOptions::default()).await;
    let mut c2 = fresh.client().await;
    let imported = c2
        .import_state(proto::ImportStateRequest {
            state: exported.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(imported.time, t);
    let model = imported.model.unwrap();
    assert_eq!(model.variables.len(), s.model().len());
    assert_eq!(
        model
            .variables
            .iter()
            .find(|v| v.name == "force_x")
            .unwrap()
            .value_reference,
        fx
    );
    let s2 = Session {
        id: imported.session_id.clone(),
        init: s.init.clone(),
    };
    assert_eq!(fingerprint(&mut c2, &s2).await, exported);
    assert_eq!(two_steps(&mut c2, &s2, t, h, fx).await, original);
    fresh.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_auth_accepts_and_rejects() {
    let options = ServerOptions {
        auth: TokenAuth::new(Some("t0ken".into())),
        ..Default::default()
    };
    let server = TestServer::start(options).await;
    let mut c = server.client().await;
    let e = c
        .list_scenes(proto::ListScenesRequest {})
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let mut wrong = tonic::Request::new(proto::ListScenesRequest {});
    wrong
        .metadata_mut()
        .insert("authorization", "Bearer nope".parse().unwrap());
    assert_eq!(
        c.list_scenes(wrong).await.unwrap_err().code(),
        Code::Unauthenticated
    );
    let mut right = tonic::Request::new(proto::ListScenesRequest {});
    right
        .metadata_mut()
        .insert("authorization", "Bearer t0ken".parse().unwrap());
    assert!(!c
        .list_scenes(right)
        .await
        .unwrap()
        .into_inner()
        .scenes
        .is_empty());

    let channel = tonic::transport::Endpoint::from_shared(server.addr.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let e = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_reports_serving() {
    let server = TestServer::start(ServerOptions::default()).await;
    let channel = tonic::transport::Endpoint::from_shared(server.addr.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    for service in ["", "sph_cosim.v1.CoSimulation"] {
        let r = health
            .check(tonic_health::pb::HealthCheckRequest {
                service: service.into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(
            r.status,
            tonic_health::pb::health_check_response::ServingStatus::Serving as i32,
            "{service:?}"
        );
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_are_resource_exhausted() {
    let options = ServerOptions {
        limits: Limits {
            max_sessions: 2,
            max_particles_per_session: 200,
            max_total_particles: 250,
            max_saved_states: 2,
            max_substeps_per_step: 50,
            ..Limits::default()
        },
        max_request_bytes: 64 * 1024,
        ..Default::default()
    };
    let server = TestServer::start(options).await;
    let mut c = server.client().await;
    let big = proto::InitRequest {
        overrides: vec!["resolution.particles=16".into()],
        ..tiny_tgv()
    };
    let e = c.init(big).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    let a = init(&mut c, tiny_tgv()).await;
    // 144 + 144 > 250 in total.
    let e = c.init(tiny_tgv()).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    let small = proto::InitRequest {
        overrides: vec!["resolution.particles=10".into()],
        ..tiny_tgv()
    };
    let _b = init(&mut c, small.clone()).await;
    let e = c.init(small).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("sessions"));

    for _ in 0..2 {
        c.save_state(proto::SaveStateRequest {
            session_id: a.id.clone(),
        })
        .await
        .unwrap();
    }
    let e = c
        .save_state(proto::SaveStateRequest {
            session_id: a.id.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted);

    let e = c.step(step_req(&a, 0.0, 1000.0, &[])).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());

    let e = c
        .import_state(proto::ImportStateRequest {
            state: vec![7u8; 100 * 1024],
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    // The session is still fine.
    let r = c
        .step(step_req(&a, 0.0, a.init.suggested_step, &[]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.status, StepStatus::Ok as i32);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_expire() {
    let options = ServerOptions {
        limits: Limits {
            idle_timeout: Duration::from_millis(200),
            ..Limits::default()
        },
        ..Default::default()
    };
    let server = TestServer::start(options).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    c.step(step_req(&s, 0.0, s.init.suggested_step, &[]))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    let e = c.get_variables(get_req(&s, &[])).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(e.message().contains("expired") || e.message().contains("idle"));
    server.stop().await;
}

/// The services that reflection of protocol version `$v` (a module of `tonic_reflection::pb`) lists.
macro_rules! reflected_services {
    ($v:ident, $addr:expr) => {{
        use tonic_reflection::pb::$v::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::$v::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::$v::server_reflection_response::MessageResponse;
        use tonic_reflection::pb::$v::ServerReflectionRequest;
        let channel = tonic::transport::Endpoint::from_shared($addr)
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut client = ServerReflectionClient::new(channel);
        let req = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = client
            .server_reflection_info(tokio_stream::iter(vec![req]))
            .await
            .unwrap()
            .into_inner();
        let resp = stream.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
            panic!("unexpected reflection reply");
        };
        list.service
            .into_iter()
            .map(|s| s.name)
            .collect::<Vec<String>>()
    }};
}

/// Reflection answers in both protocol versions: v1, and v1alpha (what grpcurl 1.8 speaks).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reflection_lists_the_services() {
    let server = TestServer::start(ServerOptions::default()).await;
    let v1 = reflected_services!(v1, server.addr.clone());
    let v1alpha = reflected_services!(v1alpha, server.addr.clone());
    for (names, own) in [(&v1, "v1"), (&v1alpha, "v1alpha")] {
        for service in [
            "sph_cosim.v1.CoSimulation".to_string(),
            "grpc.health.v1.Health".to_string(),
            format!("grpc.reflection.{own}.ServerReflection"),
        ] {
            assert!(names.contains(&service), "{service}: {names:?}");
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_step_is_undone() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    let before = fingerprint(&mut c, &s).await;
    // About 60 000 sub-steps; the caller gives up after 300 ms.
    let mut req = tonic::Request::new(step_req(&s, 0.0, 1000.0, &[]));
    req.set_timeout(Duration::from_millis(300));
    let started = std::time::Instant::now();
    let e = c.step(req).await.unwrap_err();
    assert!(
        matches!(e.code(), Code::DeadlineExceeded | Code::Cancelled),
        "{e:?}"
    );
    // The next call waits for the abandoned step to stop and undo itself; that happens at its next
    // sub-step, not after the whole hour of simulated time.
    assert_eq!(fingerprint(&mut c, &s).await, before);
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "the abandoned step ran on for {:?}",
        started.elapsed()
    );
    let r = c
        .step(step_req(&s, 0.0, s.init.suggested_step, &[]))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.status, StepStatus::Ok as i32);
    server.stop().await;
}

/// Mean x velocity of the session's particles (all have the same mass in Taylor–Green).
async fn mean_u(
    c: &mut sph_cosim::service::proto::co_simulation_client::CoSimulationClient<
        tonic::transport::Channel,
    >,
    s: &Session,
) -> f64 {
    let mut stream = c
        .get_fields(proto::GetFieldsRequest {
            session_id: s.id.clone(),
            fields: vec!["u".into()],
            stride: 1,
        })
        .await
        .unwrap()
        .into_inner();
    let (mut sum, mut n) = (0.0, 0usize);
    while let Some(chunk) = stream.message().await.unwrap() {
        sum += chunk.u.iter().sum::<f64>();
        n += chunk.u.len();
    }
    sum / n as f64
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_force_input_acts_from_the_start_of_its_step_and_holds() {
    // A uniform body force f changes the mean velocity by f·h per step of size h (the pair forces
    // cancel in the mean, up to the tensile-instability control on negative pressures).
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    let h = s.init.suggested_step;
    let fx = s.vr("force_x");
    let u0 = mean_u(&mut c, &s).await;
    let r = c
        .step(step_req(&s, 0.0, h, &[(fx, 2.0)]))
        .await
        .unwrap()
        .into_inner();
    let u1 = mean_u(&mut c, &s).await;
    assert!(
        ((u1 - u0) - 2.0 * h).abs() < 0.02 * 2.0 * h,
        "mean u changed by {} over a step with f = 2, h = {h}",
        u1 - u0
    );
    // The input holds for the next step, with no inputs listed.
    c.step(step_req(&s, r.time, h, &[])).await.unwrap();
    let u2 = mean_u(&mut c, &s).await;
    assert!(((u2 - u1) - 2.0 * h).abs() < 0.02 * 2.0 * h, "{}", u2 - u1);
    server.stop().await;
}

/// Session ids come from the operating system's random source: two servers started alike, given
/// the same Init requests in the same order, hand out different ids, each 128 bits of hex.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_servers_started_alike_give_different_session_ids() {
    let mut ids = Vec::new();
    for _ in 0..2 {
        let server = TestServer::start(ServerOptions::default()).await;
        let mut c = server.client().await;
        let mut of_this = Vec::new();
        for _ in 0..3 {
            of_this.push(init(&mut c, tiny_tgv()).await.id);
        }
        ids.push(of_this);
        server.stop().await;
    }
    for id in ids.iter().flatten() {
        assert_eq!(id.len(), 32, "{id}");
        assert!(id.chars().all(|c| c.is_ascii_hexdigit()), "{id}");
    }
    let all: std::collections::BTreeSet<_> = ids.iter().flatten().collect();
    assert_eq!(all.len(), 6, "{ids:?}");
}

/// FreeState gives a saved state's place under the per-session limit back, and its id is then
/// NOT_FOUND; Reset puts the session back as Init made it, so the next Step repeats the first
/// step's outputs bit for bit, and saved states survive it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn free_state_and_reset() {
    let options = ServerOptions {
        limits: Limits {
            max_saved_states: 2,
            ..Limits::default()
        },
        ..Default::default()
    };
    let server = TestServer::start(options).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    let h = s.init.suggested_step;
    let fx = s.vr("force_x");
    let first = two_steps(&mut c, &s, 0.0, h, fx).await;
    let save = |c: &mut proto::co_simulation_client::CoSimulationClient<_>| {
        let req = proto::SaveStateRequest {
            session_id: s.id.clone(),
        };
        let mut c = c.clone();
        async move { c.save_state(req).await }
    };
    let a = save(&mut c).await.unwrap().into_inner().state_id;
    let _b = save(&mut c).await.unwrap().into_inner().state_id;
    let e = save(&mut c).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted);
    let free = |state_id: &str| proto::FreeStateRequest {
        session_id: s.id.clone(),
        state_id: state_id.into(),
    };
    let left = c.free_state(free(&a)).await.unwrap().into_inner();
    assert_eq!(left.saved_states, 1);
    for id in [a.as_str(), "state-99", "nonsense"] {
        let e = c.free_state(free(id)).await.unwrap_err();
        assert_eq!(e.code(), Code::NotFound, "{id}: {}", e.message());
    }
    let e = c
        .restore_state(proto::RestoreStateRequest {
            session_id: s.id.clone(),
            state_id: a.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let c_id = save(&mut c).await.unwrap().into_inner().state_id;

    // A tunable parameter changed, then Reset: back to the start, parameter included.
    c.set_variables(set_req(&s, &[(s.vr("nu"), 0.03)]))
        .await
        .unwrap();
    let reset = c
        .reset(proto::ResetRequest {
            session_id: s.id.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(reset.time, 0.0);
    assert_eq!(two_steps(&mut c, &s, 0.0, h, fx).await, first);
    // Saved states survive it.
    c.restore_state(proto::RestoreStateRequest {
        session_id: s.id.clone(),
        state_id: c_id,
    })
    .await
    .unwrap();
    let e = c
        .reset(proto::ResetRequest {
            session_id: "no-such-session".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    server.stop().await;
}

/// A scene's probes are co-simulation outputs: `probe.NAME.pressure` (Pa) and
/// `probe.NAME.velocity_x/_y` (m/s), refreshed by every Step; in the still tank the pressure
/// 0.5 m down reads ρ g · 0.5 within 1 %.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn probes_are_outputs() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(
        &mut c,
        proto::InitRequest {
            scene: "hydrostatic".into(),
            overrides: vec![
                "resolution.particles=10".into(),
                r#"probe=[{ name = "mid", point = [1.0, 0.5] }, { name = "floor", point = [1.0, 0.0], quantities = ["pressure"] }]"#.into(),
            ],
            ..Default::default()
        },
    )
    .await;
    let names: Vec<(&str, &str)> = s
        .model()
        .iter()
        .filter(|v| v.name.starts_with("probe."))
        .map(|v| (v.name.as_str(), v.unit.as_str()))
        .collect();
    assert_eq!(
        names,
        [
            ("probe.mid.pressure", "Pa"),
            ("probe.mid.velocity_x", "m/s"),
            ("probe.mid.velocity_y", "m/s"),
            ("probe.floor.pressure", "Pa"),
        ]
    );
    let r = c
        .step(step_req(&s, 0.0, 0.05, &[]))
        .await
        .unwrap()
        .into_inner();
    let value = |name: &str| {
        let vr = s.vr(name);
        r.outputs
            .iter()
            .find(|v| v.value_reference == vr)
            .map(|v| v.value)
            .unwrap()
    };
    let mid = value("probe.mid.pressure");
    assert!((mid - 4905.0).abs() < 0.01 * 4905.0, "{mid}");
    assert!(value("probe.floor.pressure") > mid);
    assert!(value("probe.mid.velocity_y").abs() < 0.1);
    server.stop().await;
}

/// Render: the vorticity frame as RGB rows or PNG; bad widths and windows are INVALID_ARGUMENT
/// and change nothing; an unknown session is NOT_FOUND.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn render_returns_the_vorticity_frame() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(
        &mut c,
        proto::InitRequest {
            scene: "fish_control".into(),
            overrides: vec!["resolution.particles=8".into()],
            ..Default::default()
        },
    )
    .await;
    c.step(step_req(&s, 0.0, 0.1, &[])).await.unwrap();
    let req = |width: u32, half: f64, png: bool| proto::RenderRequest {
        session_id: s.id.clone(),
        width,
        center_x: if half > 0.0 { 4.0 } else { 0.0 },
        center_y: 0.0,
        half_width: half,
        half_height: half,
        png,
    };
    let r = c.render(req(0, 0.0, false)).await.unwrap().into_inner();
    assert_eq!(r.width, 640);
    assert_eq!(r.rgb.len(), (r.width * r.height * 3) as usize);
    assert!(r.png.is_empty() && r.scale > 0.0 && r.time == 0.1);
    let p = c.render(req(400, 1.0, true)).await.unwrap().into_inner();
    assert!(p.rgb.is_empty());
    let img = image::load_from_memory(&p.png).expect("a PNG").to_rgb8();
    assert_eq!((img.width(), img.height()), (p.width, p.height));
    assert_eq!(p.width, 400);
    let before = fingerprint(&mut c, &s).await;
    for bad in [
        req(50, 0.0, false),
        req(9000, 0.0, false),
        req(400, -1.0, false),
    ] {
        let e = c.render(bad).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
        assert!(e.message().starts_with("render:"), "{}", e.message());
    }
    assert_eq!(fingerprint(&mut c, &s).await, before);
    let e = c
        .render(proto::RenderRequest {
            session_id: "nope".into(),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    server.stop().await;
}

/// `StepMany`: entries for four sessions (different inputs, one that trips a guard) plus a missing
/// session, a repeated one and a wrong current time. Every entry answers as
/// `Step` would: the steps that ran equal, bit for bit, the same steps made one by one with `Step`
/// on twin sessions; the refused entries carry Step's codes and leave their sessions unchanged; the
/// DISCARD rolls back only its own session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_many_answers_each_entry_as_step_would() {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let mut batch = Vec::new();
    let mut single = Vec::new();
    for _ in 0..4 {
        batch.push(init(&mut c, tiny_tgv()).await);
        single.push(init(&mut c, tiny_tgv()).await);
    }
    let spare = init(&mut c, tiny_tgv()).await;
    let h = batch[0].init.suggested_step;
    let (fx, c0) = (batch[0].vr("force_x"), batch[0].vr("c0"));
    // The fourth pair trips the |u| < c0 guard.
    for s in [&batch[3], &single[3]] {
        c.set_variables(set_req(s, &[(c0, 0.5)])).await.unwrap();
    }
    let inputs = [vec![], vec![(fx, 1.5)], vec![(fx, -2.0)], vec![(fx, 3.0)]];
    let mut t = 0.0;
    for round in 0..3 {
        let mut steps: Vec<proto::StepRequest> = batch
            .iter()
            .zip(&inputs)
            .map(|(s, i)| {
                step_req(
                    s,
                    if round > 0 && s.id == batch[3].id {
                        0.0
                    } else {
                        t
                    },
                    h,
                    i,
                )
            })
            .collect();
        steps.push(proto::StepRequest {
            session_id: "no-such-session".into(),
            current_time: 0.0,
            step_size: h,
            inputs: vec![],
        });
        steps.push(step_req(&batch[0], t, h, &[]));
        steps.push(step_req(&spare, 1.0, h, &[]));
        steps.push(step_req(&spare, 0.0, -h, &[]));
        let reply = c
            .step_many(proto::StepManyRequest { steps })
            .await
            .unwrap()
            .into_inner()
            .results;
        assert_eq!(reply.len(), 8);
        for k in 0..4 {
            let one = c
                .step(step_req(
                    &single[k],
                    if round > 0 && k == 3 { 0.0 } else { t },
                    h,
                    &inputs[k],
                ))
                .await
                .unwrap()
                .into_inner();
            let many = reply[k].step.clone().unwrap();
            assert_eq!(reply[k].code, Code::Ok as i32, "{}", reply[k].error);
            let status = if k == 3 {
                StepStatus::Discard
            } else {
                StepStatus::Ok
            };
            assert_eq!(many.status, status as i32, "{}", many.message);
            assert_eq!(many.status, one.status);
            assert_eq!(many.time.to_bits(), one.time.to_bits());
            let bits = |r: &proto::StepResponse| {
                r.outputs
                    .iter()
                    .map(|v| (v.value_reference, v.value.to_bits()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&many), bits(&one), "round {round}, session {k}");
        }
        assert_eq!(reply[4].code, Code::NotFound as i32, "{}", reply[4].error);
        assert_eq!(reply[5].code, Code::InvalidArgument as i32);
        assert!(
            reply[5].error.contains("earlier entry"),
            "{}",
            reply[5].error
        );
        assert_eq!(
            reply[6].code,
            Code::FailedPrecondition as i32,
            "{}",
            reply[6].error
        );
        assert!(reply[6].step.is_none());
        // The spare's second entry is refused as a repeat before its step size is looked at.
        assert_eq!(
            reply[7].code,
            Code::InvalidArgument as i32,
            "{}",
            reply[7].error
        );
        t += h;
    }
    let r = c
        .step_many(proto::StepManyRequest {
            steps: (0..65).map(|_| step_req(&batch[0], t, h, &[])).collect(),
        })
        .await
        .unwrap_err();
    assert_eq!(r.code(), Code::ResourceExhausted);
    server.stop().await;
}

/// A refined scene over the wire: Init reports its particles on all levels and its refinement
/// passes; its fields are every level's owners; Save → Step → Restore → Step and Export → Import
/// (on a fresh server) → Step repeat the outputs and the state bit for bit through splits.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refined_session_is_bit_exact_through_save_restore_and_export_import() {
    let req = proto::InitRequest {
        scene: "vortex_advection".into(),
        overrides: vec![
            "resolution.particles=20".into(),
            "refinement=[{ min = [0.4, 0.4], max = [1.2, 0.6] }]".into(),
        ],
        ..Default::default()
    };
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(&mut c, req).await;
    assert!(
        s.init.passes.iter().any(|p| p == "refinement_step"),
        "{:?}",
        s.init.passes
    );
    let h = 0.05;
    let mut t = 0.0;
    for _ in 0..4 {
        t = c
            .step(step_req(&s, t, h, &[]))
            .await
            .unwrap()
            .into_inner()
            .time;
    }
    let mut stream = c
        .get_fields(proto::GetFieldsRequest {
            session_id: s.id.clone(),
            fields: vec!["x".into(), "pressure".into()],
            stride: 1,
        })
        .await
        .unwrap()
        .into_inner();
    let mut n = 0;
    while let Some(chunk) = stream.message().await.unwrap() {
        assert_eq!(chunk.x.len(), chunk.pressure.len());
        n += chunk.x.len();
    }
    assert!(n > 0);
    let state_id = c
        .save_state(proto::SaveStateRequest {
            session_id: s.id.clone(),
        })
        .await
        .unwrap()
        .into_inner()
        .state_id;
    let exported = fingerprint(&mut c, &s).await;
    let two = |c: &mut sph_cosim::service::proto::co_simulation_client::CoSimulationClient<
        tonic::transport::Channel,
    >,
               s: &Session| {
        let (mut c, s) = (
            c.clone(),
            Session {
                id: s.id.clone(),
                init: s.init.clone(),
            },
        );
        async move {
            let a = c.step(step_req(&s, t, h, &[])).await.unwrap().into_inner();
            let b = c
                .step(step_req(&s, a.time, h, &[]))
                .await
                .unwrap()
                .into_inner();
            (
                [bits(&a.outputs), bits(&b.outputs)],
                fingerprint(&mut c, &s).await,
            )
        }
    };
    let original = two(&mut c, &s).await;
    c.restore_state(proto::RestoreStateRequest {
        session_id: s.id.clone(),
        state_id,
    })
    .await
    .unwrap();
    assert_eq!(
        two(&mut c, &s).await,
        original,
        "Save -> Step -> Restore -> Step"
    );
    server.stop().await;

    let fresh = TestServer::start(ServerOptions::default()).await;
    let mut c2 = fresh.client().await;
    let imported = c2
        .import_state(proto::ImportStateRequest { state: exported })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(imported.time, t);
    let s2 = Session {
        id: imported.session_id.clone(),
        init: s.init.clone(),
    };
    assert_eq!(
        two(&mut c2, &s2).await,
        original,
        "Export -> Import -> Step"
    );
    fresh.stop().await;
}
