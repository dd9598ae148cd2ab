//! A CoSimulation server on 127.0.0.1:0 inside the test process, and client helpers.
#![allow(dead_code)]

use sph_cosim::service::proto::co_simulation_client::CoSimulationClient;
use sph_cosim::service::proto::{self, Causality};
use sph_cosim::service::{serve, ServerOptions};
use tonic::transport::Channel;

/// A running server; dropping it shuts the server down.
pub struct TestServer {
    pub addr: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl TestServer {
    pub async fn start(options: ServerOptions) -> Self {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = format!("http://{}", listener.local_addr().unwrap());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            serve(listener, options, async {
                let _ = rx.await;
            })
            .await
            .unwrap();
        });
        Self {
            addr,
            stop: Some(tx),
            task: Some(task),
        }
    }

    pub async fn client(&self) -> CoSimulationClient<Channel> {
        CoSimulationClient::connect(self.addr.clone())
            .await
            .unwrap()
            .max_decoding_message_size(usize::MAX)
            .max_encoding_message_size(usize::MAX)
    }

    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.task.take() {
            t.await.unwrap();
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

/// A small Taylor–Green session (12 × 12 particles).
pub fn tiny_tgv() -> proto::InitRequest {
    proto::InitRequest {
        scene: "taylor_green".into(),
        overrides: vec!["resolution.particles=12".into()],
        ..Default::default()
    }
}

pub struct Session {
    pub id: String,
    pub init: proto::InitResponse,
}

impl Session {
    pub fn vr(&self, name: &str) -> u32 {
        self.model()
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no variable {name}"))
            .value_reference
    }

    pub fn model(&self) -> &[proto::Variable] {
        &self.init.model.as_ref().unwrap().variables
    }

    pub fn outputs(&self) -> Vec<u32> {
        self.model()
            .iter()
            .filter(|v| v.causality == Causality::Output as i32)
            .map(|v| v.value_reference)
            .collect()
    }
}

pub async fn init(c: &mut CoSimulationClient<Channel>, req: proto::InitRequest) -> Session {
    let init = c.init(req).await.unwrap().into_inner();
    Session {
        id: init.session_id.clone(),
        init,
    }
}

pub fn step_req(s: &Session, t: f64, h: f64, inputs: &[(u32, f64)]) -> proto::StepRequest {
    proto::StepRequest {
        session_id: s.id.clone(),
        current_time: t,
        step_size: h,
        inputs: values(inputs),
    }
}

/// (value reference, value) pairs as proto values.
pub fn values(v: &[(u32, f64)]) -> Vec<proto::VariableValue> {
    v.iter()
        .map(|&(value_reference, value)| proto::VariableValue {
            value_reference,
            value,
        })
        .collect()
}

pub fn set_req(s: &Session, v: &[(u32, f64)]) -> proto::SetVariablesRequest {
    proto::SetVariablesRequest {
        session_id: s.id.clone(),
        values: values(v),
    }
}

pub fn get_req(s: &Session, vrs: &[u32]) -> proto::GetVariablesRequest {
    proto::GetVariablesRequest {
        session_id: s.id.clone(),
        value_references: vrs.to_vec(),
    }
}

/// Output values as bit patterns (for exact comparison).
pub fn bits(v: &[proto::VariableValue]) -> Vec<(u32, u64)> {
    v.iter()
        .map(|x| (x.value_reference, x.value.to_bits()))
        .collect()
}

/// The exported state: a byte-exact fingerprint of the whole session.
pub async fn fingerprint(c: &mut CoSimulationClient<Channel>, s: &Session) -> Vec<u8> {
    c.export_state(proto::ExportStateRequest {
        session_id: s.id.clone(),
    })
    .await
    .unwrap()
    .into_inner()
    .state
}

/// A server with one tiny Taylor–Green session that has taken one suggested step.
pub struct OneStep {
    pub server: TestServer,
    pub c: CoSimulationClient<Channel>,
    pub s: Session,
    /// The suggested step.
    pub h: f64,
    /// The session time.
    pub t: f64,
    /// The session's exported state at `t`.
    pub before: Vec<u8>,
}

pub async fn one_step() -> OneStep {
    let server = TestServer::start(ServerOptions::default()).await;
    let mut c = server.client().await;
    let s = init(&mut c, tiny_tgv()).await;
    let h = s.init.suggested_step;
    let r = c
        .step(step_req(&s, 0.0, h, &[]))
        .await
        .unwrap()
        .into_inner();
    let before = fingerprint(&mut c, &s).await;
    OneStep {
        server,
        c,
        s,
        h,
        t: r.time,
        before,
    }
}
