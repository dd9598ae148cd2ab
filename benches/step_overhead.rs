//! The cost of driving a simulation over gRPC: the median round trip of a `Step` call on loopback
//! against the same step called in process, on a tiny scene (a drop at rest, 6 particles across: 32 particles) with
//! a communication step of half the acoustic time step, so every call is exactly one solver step.
//!
//!     cargo bench --bench step_overhead
//!
//! Prints the medians and the 10th and 90th percentiles, a `GetVariables` round trip (the bare cost
//! of a call), and the overhead (round trip minus in-process).
//! Target: median round trip ≤ 0.3 ms.

use std::time::{Duration, Instant};

use sph_cosim::service::proto::co_simulation_client::CoSimulationClient;
use sph_cosim::service::proto::{self, StepStatus};
use sph_cosim::service::{serve, ServerOptions};
use sph_cosim::session::Simulation;

const WARMUP: usize = 200;
const SAMPLES: usize = 3000;

mod common;
use common::tiny_source;

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn report(name: &str, mut d: Vec<Duration>) -> Duration {
    d.sort();
    let med = percentile(&d, 0.5);
    println!(
        "{name:<28} median {:>8.1} us   p10 {:>8.1} us   p90 {:>8.1} us   ({} calls)",
        med.as_secs_f64() * 1e6,
        percentile(&d, 0.1).as_secs_f64() * 1e6,
        percentile(&d, 0.9).as_secs_f64() * 1e6,
        d.len()
    );
    med
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::args().any(|a| a == "--list") {
        println!("step_overhead: bench");
        return Ok(());
    }
    let source = tiny_source();
    let never = || false;

    // In process.
    let mut sim = Simulation::new(&source, &[], u64::MAX)?;
    let h = 0.5 * sim.solver().config().cfl * sim.solver().config().fluid.h
        / sim.solver().config().fluid.c0;
    let mut local = Vec::with_capacity(SAMPLES);
    for k in 0..WARMUP + SAMPLES {
        let t = Instant::now();
        let out = sim.step(sim.time(), h, &[], 1_000_000, &never)?;
        let dt = t.elapsed();
        assert_eq!(out.substeps, 1, "{}", out.message);
        if k >= WARMUP {
            local.push(dt);
        }
    }
    println!(
        "tiny scene: {} particles, step_size {h:.3e} s (one solver step per call), {} threads",
        sim.fluid_particles(),
        rayon::current_num_threads()
    );
    let med_local = report("in-process Simulation::step", local);

    // Over gRPC on loopback.
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let med_grpc = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = format!("http://{}", listener.local_addr()?);
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(serve(listener, ServerOptions::default(), async {
            let _ = stopped.await;
        }));
        let mut c = CoSimulationClient::connect(addr).await?;
        let init = c
            .init(proto::InitRequest {
                scene_toml: source.clone(),
                ..Default::default()
            })
            .await?
            .into_inner();
        let mut time = init.time;
        let mut remote = Vec::with_capacity(SAMPLES);
        for k in 0..WARMUP + SAMPLES {
            let t = Instant::now();
            let r = c
                .step(proto::StepRequest {
                    session_id: init.session_id.clone(),
                    current_time: time,
                    step_size: h,
                    inputs: vec![],
                })
                .await?
                .into_inner();
            let dt = t.elapsed();
            assert_eq!(r.status, StepStatus::Ok as i32);
            assert_eq!(r.substeps, 1);
            time = r.time;
            if k >= WARMUP {
                remote.push(dt);
            }
        }
        // For the breakdown: a call that only reads (a blocking-thread hop, no solver work).
        let mut reads = Vec::with_capacity(SAMPLES);
        for k in 0..WARMUP + SAMPLES {
            let t = Instant::now();
            c.get_variables(proto::GetVariablesRequest {
                session_id: init.session_id.clone(),
                value_references: vec![0],
            })
            .await?;
            if k >= WARMUP {
                reads.push(t.elapsed());
            }
        }
        report("gRPC GetVariables round trip", reads);
        let _ = stop.send(());
        let _ = server.await;
        Ok::<_, Box<dyn std::error::Error>>(report("gRPC Step round trip", remote))
    })?;
    println!(
        "overhead of the gRPC round trip: {:.1} us per call (median difference); target: round trip <= 300 us: {}",
        (med_grpc.as_secs_f64() - med_local.as_secs_f64()) * 1e6,
        if med_grpc <= Duration::from_micros(300) {
            "met"
        } else {
            "NOT met"
        }
    );
    Ok(())
}
