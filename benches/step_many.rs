//! `StepMany` against one `Step` call per session, over gRPC on loopback.
//!
//!     cargo bench --bench step_many
//!
//! 1. Batch overhead: 16 tiny sessions (a drop at rest, 32 particles, one solver step per
//!    communication step). The median wall time of one `StepMany` with 16 entries, of 16 `Step` calls
//!    one after another, and of the same 16 steps in process (the solver work); the overhead per
//!    session is (call − in process) / 16. Target: `StepMany` ≤ 20 µs per session.
//! 2. Coarse-grained parallelism: eight `fish_control` sessions stepped together by `StepMany`
//!    against eight twins stepped one after another, rounds alternating, on the same server. The
//!    aggregate solver sub-steps per second of each, at the default resolution and at 12 per L.
//!    Target: `StepMany` ≥ 1.2 × sequential.

use std::time::{Duration, Instant};

use sph_cosim::service::proto::co_simulation_client::CoSimulationClient;
use sph_cosim::service::proto::{self, StepStatus};
use sph_cosim::service::{serve, ServerOptions};
use sph_cosim::session::Simulation;
use tonic::transport::Channel;

const SESSIONS: usize = 16;
const WARMUP: usize = 50;
const SAMPLES: usize = 400;
const FISH: usize = 8;
const FISH_ROUNDS: usize = 3;

type Error = Box<dyn std::error::Error>;

mod common;
use common::tiny_source;

fn median(mut d: Vec<Duration>) -> Duration {
    d.sort();
    d[d.len() / 2]
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

struct Remote {
    id: String,
    time: f64,
}

async fn sessions(
    c: &mut CoSimulationClient<Channel>,
    req: proto::InitRequest,
    n: usize,
) -> Result<(Vec<Remote>, f64), Error> {
    let mut out = Vec::new();
    let mut suggested = 0.0;
    for _ in 0..n {
        let r = c.init(req.clone()).await?.into_inner();
        suggested = r.suggested_step;
        out.push(Remote {
            id: r.session_id,
            time: r.time,
        });
    }
    Ok((out, suggested))
}

fn request(s: &Remote, h: f64) -> proto::StepRequest {
    proto::StepRequest {
        session_id: s.id.clone(),
        current_time: s.time,
        step_size: h,
        inputs: vec![],
    }
}

/// One `Step` per session, one after another; returns the sub-steps.
async fn one_by_one(
    c: &mut CoSimulationClient<Channel>,
    group: &mut [Remote],
    h: f64,
) -> Result<u64, Error> {
    let mut substeps = 0;
    for s in group.iter_mut() {
        let r = c.step(request(s, h)).await?.into_inner();
        if r.status != StepStatus::Ok as i32 {
            return Err(format!("Step: {}", r.message).into());
        }
        s.time = r.time;
        substeps += r.substeps;
    }
    Ok(substeps)
}

/// One `StepMany` for the whole group; returns the sub-steps.
async fn together(
    c: &mut CoSimulationClient<Channel>,
    group: &mut [Remote],
    h: f64,
) -> Result<u64, Error> {
    let steps = group.iter().map(|s| request(s, h)).collect();
    let results = c
        .step_many(proto::StepManyRequest { steps })
        .await?
        .into_inner()
        .results;
    let mut substeps = 0;
    for (s, e) in group.iter_mut().zip(results) {
        let r = e
            .step
            .ok_or_else(|| format!("StepMany entry: {}", e.error))?;
        if r.status != StepStatus::Ok as i32 {
            return Err(format!("StepMany: {}", r.message).into());
        }
        s.time = r.time;
        substeps += r.substeps;
    }
    Ok(substeps)
}

fn main() -> Result<(), Error> {
    if std::env::args().any(|a| a == "--list") {
        println!("step_many: bench");
        return Ok(());
    }
    let source = tiny_source();
    let never = || false;

    // The solver work: the 16 steps in process.
    let mut local: Vec<Simulation> = (0..SESSIONS)
        .map(|_| Simulation::new(&source, &[], u64::MAX))
        .collect::<Result<_, _>>()?;
    let config = local[0].solver().config();
    let h = 0.5 * config.cfl * config.fluid.h / config.fluid.c0;
    let mut work = Vec::with_capacity(SAMPLES);
    for k in 0..WARMUP + SAMPLES {
        let t = Instant::now();
        for sim in &mut local {
            let out = sim.step(sim.time(), h, &[], 1_000_000, &never)?;
            assert_eq!(out.substeps, 1, "{}", out.message);
        }
        if k >= WARMUP {
            work.push(t.elapsed());
        }
    }
    let work = median(work);

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = format!("http://{}", listener.local_addr()?);
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let options = ServerOptions {
            log_sessions: false,
            ..ServerOptions::default()
        };
        let server = tokio::spawn(serve(listener, options, async {
            let _ = stopped.await;
        }));
        let mut c = CoSimulationClient::connect(addr).await?;
        let tiny = proto::InitRequest {
            scene_toml: source.clone(),
            ..Default::default()
        };
        let (mut a, _) = sessions(&mut c, tiny.clone(), SESSIONS).await?;
        let (mut b, _) = sessions(&mut c, tiny, SESSIONS).await?;
        let (mut singles, mut batched) = (Vec::new(), Vec::new());
        for k in 0..WARMUP + SAMPLES {
            let t = Instant::now();
            one_by_one(&mut c, &mut a, h).await?;
            let single = t.elapsed();
            let t = Instant::now();
            together(&mut c, &mut b, h).await?;
            let batch = t.elapsed();
            if k >= WARMUP {
                singles.push(single);
                batched.push(batch);
            }
        }
        let (single, batch) = (median(singles), median(batched));
        let per = |d: Duration| (us(d) - us(work)) / SESSIONS as f64;
        println!(
            "{SESSIONS} tiny sessions (32 particles, one solver step each), {} threads:",
            rayon::current_num_threads()
        );
        println!("  in process, one after another   {:>9.1} us", us(work));
        println!(
            "  {SESSIONS} Step calls                   {:>9.1} us   overhead {:>6.1} us per session",
            us(single),
            per(single)
        );
        println!(
            "  one StepMany                    {:>9.1} us   overhead {:>6.1} us per session; target <= 20 us: {}",
            us(batch),
            per(batch),
            if per(batch) <= 20.0 { "met" } else { "NOT met" }
        );

        for overrides in [vec![], vec!["resolution.particles=12".to_string()]] {
            let fish = proto::InitRequest {
                scene: "fish_control".into(),
                overrides: overrides.clone(),
                ..Default::default()
            };
            let (mut seq, h) = sessions(&mut c, fish.clone(), FISH).await?;
            let (mut par, _) = sessions(&mut c, fish, FISH).await?;
            let (mut seq_steps, mut par_steps) = (0u64, 0u64);
            let (mut seq_wall, mut par_wall) = (Duration::ZERO, Duration::ZERO);
            for _ in 0..FISH_ROUNDS {
                let t = Instant::now();
                seq_steps += one_by_one(&mut c, &mut seq, h).await?;
                seq_wall += t.elapsed();
                let t = Instant::now();
                par_steps += together(&mut c, &mut par, h).await?;
                par_wall += t.elapsed();
            }
            let rate = |n: u64, d: Duration| n as f64 / d.as_secs_f64();
            let gain = rate(par_steps, par_wall) / rate(seq_steps, seq_wall);
            let resolution = if overrides.is_empty() { "default resolution" } else { "12 per L" };
            println!(
                "{FISH} fish_control sessions ({resolution}), communication step {h} s, {FISH_ROUNDS} rounds each, alternating:"
            );
            println!(
                "  one after another: {seq_steps} sub-steps in {:.2} s = {:.1} sub-steps/s",
                seq_wall.as_secs_f64(),
                rate(seq_steps, seq_wall)
            );
            println!(
                "  StepMany:          {par_steps} sub-steps in {:.2} s = {:.1} sub-steps/s",
                par_wall.as_secs_f64(),
                rate(par_steps, par_wall)
            );
            println!(
                "  StepMany / one after another = {gain:.2}; target >= 1.2: {}",
                if gain >= 1.2 { "met" } else { "NOT met" }
            );
            for s in seq.iter().chain(&par) {
                c.terminate(proto::TerminateRequest {
                    session_id: s.id.clone(),
                })
                .await?;
            }
        }
        let _ = stop.send(());
        let _ = server.await;
        Ok::<_, Error>(())
    })
}
