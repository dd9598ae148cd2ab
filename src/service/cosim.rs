//! `sph_cosim.v1.CoSimulation`: each RPC checks its request, finds the session and runs the session
//! operation on a blocking thread. A session is locked for the whole operation, so two requests for
//! one session run one after the other (the second waits); requests for different sessions run at
//! once, their parallel loops sharing the one rayon pool.

use std::panic::AssertUnwindSafe;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use tonic::{Request, Response, Status};

use super::convert;
use super::proto::{self, co_simulation_server::CoSimulation};
use super::status::to_status;
use crate::math::Vector;
use crate::scene::{apply_overrides_checked, builtin_source, BUILTIN_SCENES};
use crate::session::{SessionError, SessionManager, Simulation, StepStatus};

/// The service state: the sessions and the message-size limit that sizes field chunks.
#[derive(Debug, Clone)]
pub struct CoSimService {
    manager: Arc<SessionManager>,
    max_message_bytes: usize,
    shutting_down: Arc<AtomicBool>,
    log: bool,
    metrics: Option<Arc<super::metrics::Metrics>>,
}

/// Sets its flag when dropped: the Step handler's future is dropped when the caller cancels or its
/// deadline passes, and the step running on the blocking thread then stops at its next sub-step.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl CoSimService {
    /// A service over `manager`; field chunks stay under `max_message_bytes`.
    pub fn new(manager: Arc<SessionManager>, max_message_bytes: usize) -> Self {
        Self {
            manager,
            max_message_bytes,
            shutting_down: Arc::new(AtomicBool::new(false)),
            log: true,
            metrics: None,
        }
    }

    /// Counts every call into `metrics` (`serve --metrics-addr`).
    pub fn with_metrics(mut self, metrics: Arc<super::metrics::Metrics>) -> Self {
        metrics.watch(self.manager.clone());
        self.metrics = Some(metrics);
        self
    }

    /// Whether sessions' init, import, DISCARD and end are logged on stderr (default on).
    pub fn with_session_log(mut self, on: bool) -> Self {
        self.log = on;
        self
    }

    /// The flag that stops steps in flight at their next sub-step (set at shutdown).
    pub fn shutdown_flag(&self) -> Arc<AtomicBool> {
        self.shutting_down.clone()
    }

    /// The sessions.
    pub fn manager(&self) -> &Arc<SessionManager> {
        &self.manager
    }

    /// Runs `f` on session `id` on a blocking thread, holding the session's lock (NOT_FOUND for an
    /// unknown id, INVALID_ARGUMENT for an empty one).
    async fn on_session<T: Send + 'static>(
        &self,
        id: &str,
        f: impl FnOnce(&mut Simulation) -> Result<T, SessionError> + Send + 'static,
    ) -> Result<T, Status> {
        if id.is_empty() {
            return Err(Status::invalid_argument("session_id is empty"));
        }
        let entry = self.manager.get(id).map_err(to_status)?;
        blocking(move || f(&mut entry.lock())).await
    }
}

/// Runs `f` on a blocking thread; a panic becomes INTERNAL (the server goes on).
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, SessionError> + Send + 'static,
) -> Result<T, Status> {
    match tokio::task::spawn_blocking(move || std::panic::catch_unwind(AssertUnwindSafe(f))).await {
        Ok(Ok(r)) => r.map_err(to_status),
        Ok(Err(panic)) => Err(Status::internal(format!(
            "internal error: {}",
            panic_text(&panic)
        ))),
        Err(e) => Err(Status::internal(format!("internal error: {e}"))),
    }
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}

/// One communication step of `sim` as `Step` answers it (shared by `Step` and `StepMany`): the
/// outcome with the outputs and bodies, DISCARD with the diagnostic (logged under `log`'s session
/// id), or ERROR after a panic inside the step (the session is then marked unusable).
fn communication_step(
    sim: &mut Simulation,
    r: &proto::StepRequest,
    inputs: &[(u32, crate::math::Real)],
    max_substeps: u64,
    cancelled: &(dyn Fn() -> bool + Sync),
    log: Option<&str>,
) -> Result<proto::StepResponse, SessionError> {
    if cancelled() {
        return Err(SessionError::Cancelled(
            "the server is shutting down or the caller went away".into(),
        ));
    }
    let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
        sim.step(r.current_time, r.step_size, inputs, max_substeps, cancelled)
    }));
    let outcome = match run {
        Ok(result) => result?,
        Err(panic) => {
            let why = panic_text(&panic);
            sim.mark_broken(why.clone());
            return Ok(proto::StepResponse {
                status: proto::StepStatus::Error as i32,
                message: format!(
                    "internal error inside the step ({why}); the session is unusable, terminate it"
                ),
                time: sim.time(),
                ..Default::default()
            });
        }
    };
    let status = match outcome.status {
        StepStatus::Ok => proto::StepStatus::Ok,
        StepStatus::Discard => {
            if let Some(id) = log {
                tracing::warn!(session = id, guard = %outcome.diagnostics.guard, "DISCARD: {}", outcome.message);
            }
            proto::StepStatus::Discard
        }
    };
    Ok(proto::StepResponse {
        status: status as i32,
        message: outcome.message,
        time: sim.time(),
        outputs: convert::values(&sim.outputs()),
        bodies: sim
            .body_reports()
            .iter()
            .map(convert::body_forces)
            .collect(),
        substeps: outcome.substeps,
        wall_seconds: outcome.wall_seconds,
        diagnostics: Some(convert::diagnostics(&outcome.diagnostics)),
    })
}

/// Runs one request inside a span `rpc` that names the method and the session (empty for calls that
/// make one or name many), and logs one `request` event at its end with the status code and the
/// wall time in milliseconds (`serve --log-format text|json`).
async fn traced<T>(
    metrics: Option<&super::metrics::Metrics>,
    method: &'static str,
    session: &str,
    call: impl std::future::Future<Output = Result<T, Status>>,
) -> Result<T, Status> {
    use tracing::Instrument;
    let span = tracing::info_span!("rpc", method, session);
    let started = std::time::Instant::now();
    let result = call.instrument(span.clone()).await;
    let seconds = started.elapsed().as_secs_f64();
    let elapsed_ms = seconds * 1e3;
    if let Some(m) = metrics {
        let code = result.as_ref().err().map(|s| format!("{:?}", s.code()));
        m.record(method, code.as_deref(), seconds);
    }
    span.in_scope(|| match &result {
        Ok(_) => tracing::info!(code = "OK", elapsed_ms, "request"),
        Err(status) => tracing::info!(
            code = ?status.code(),
            elapsed_ms,
            error = status.message(),
            "request"
        ),
    });
    result
}

type FieldStream =
    Pin<Box<dyn tokio_stream::Stream<Item = Result<proto::FieldChunk, Status>> + Send + 'static>>;

impl CoSimService {
    async fn list_scenes_call(
        &self,
        _request: Request<proto::ListScenesRequest>,
    ) -> Result<Response<proto::ListScenesResponse>, Status> {
        let mut scenes: Vec<proto::SceneInfo> = BUILTIN_SCENES
            .iter()
            .map(|s| proto::SceneInfo {
                name: s.name.to_string(),
                description: s.description(),
            })
            .collect();
        scenes.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Response::new(proto::ListScenesResponse { scenes }))
    }

    async fn init_call(
        &self,
        request: Request<proto::InitRequest>,
    ) -> Result<Response<proto::InitResponse>, Status> {
        let r = request.into_inner();
        let source =
            match (r.scene.is_empty(), r.scene_toml.is_empty()) {
                (false, true) => builtin_source(&r.scene)
                    .map_err(|e| Status::invalid_argument(format!("scene: {e}")))?
                    .to_string(),
                (true, false) => r.scene_toml,
                (false, false) => {
                    return Err(Status::invalid_argument(
                        "give exactly one of `scene` and `scene_toml`, not both",
                    ))
                }
                (true, true) => return Err(Status::invalid_argument(
                    "give exactly one of `scene` (a built-in name) and `scene_toml` (inline TOML)",
                )),
            };
        let source = apply_overrides_checked(&source, &r.overrides)
            .map_err(|e| Status::invalid_argument(format!("overrides: {e}")))?;
        let mut parameters: Vec<(String, f64)> = r.parameters.into_iter().collect();
        parameters.sort_by(|a, b| a.0.cmp(&b.0));
        self.manager.check_capacity().map_err(to_status)?;
        let manager = self.manager.clone();
        let log = self.log;
        let reply = blocking(move || {
            let sim = Simulation::new(&source, &parameters, manager.particle_budget())?;
            let scene_name = sim.scene().name.clone();
            let reply = proto::InitResponse {
                session_id: String::new(),
                model: Some(convert::model(sim.variables())),
                time: sim.time(),
                suggested_step: sim.suggested_step(),
                passes: sim.passes().into_iter().map(String::from).collect(),
                fluid_particles: sim.fluid_particles() as u64,
                ghost_particles: sim.ghost_particles() as u64,
            };
            let session_id = manager.insert(sim)?;
            if log {
                tracing::info!(
                    session = %session_id,
                    scene = %scene_name,
                    fluid_particles = reply.fluid_particles,
                    sessions = manager.len(),
                    "init"
                );
            }
            Ok(proto::InitResponse {
                session_id,
                ..reply
            })
        })
        .await?;
        Ok(Response::new(reply))
    }

    async fn step_call(
        &self,
        request: Request<proto::StepRequest>,
    ) -> Result<Response<proto::StepResponse>, Status> {
        let r = request.into_inner();
        let max_substeps = self.manager.limits().max_substeps_per_step;
        let inputs = convert::pairs(&r.inputs);
        let cancel = Arc::new(AtomicBool::new(false));
        let _cancel_on_drop = CancelOnDrop(cancel.clone());
        let shutting_down = self.shutting_down.clone();
        let id = r.session_id.clone();
        let id_for_log = id.clone();
        let log = self.log;
        let reply = self
            .on_session(&id, move |sim| {
                let cancelled =
                    || cancel.load(Ordering::Relaxed) || shutting_down.load(Ordering::Relaxed);
                communication_step(
                    sim,
                    &r,
                    &inputs,
                    max_substeps,
                    &cancelled,
                    log.then_some(&id_for_log),
                )
            })
            .await?;
        Ok(Response::new(reply))
    }

    async fn step_many_call(
        &self,
        request: Request<proto::StepManyRequest>,
    ) -> Result<Response<proto::StepManyResponse>, Status> {
        use rayon::prelude::*;
        let r = request.into_inner();
        let limits = self.manager.limits();
        if r.steps.len() > limits.max_sessions {
            return Err(Status::resource_exhausted(format!(
                "StepMany with {} entries, above this server's limit of {} sessions",
                r.steps.len(),
                limits.max_sessions
            )));
        }
        let max_substeps = limits.max_substeps_per_step;
        let cancel = Arc::new(AtomicBool::new(false));
        let _cancel_on_drop = CancelOnDrop(cancel.clone());
        let shutting_down = self.shutting_down.clone();
        let log = self.log;
        let mut seen = std::collections::HashSet::new();
        let entries: Vec<_> = r
            .steps
            .into_iter()
            .enumerate()
            .map(|(k, step)| {
                if step.session_id.is_empty() {
                    return Err(Status::invalid_argument(format!(
                        "steps[{k}]: session_id is empty"
                    )));
                }
                if !seen.insert(step.session_id.clone()) {
                    return Err(Status::invalid_argument(format!(
                        "steps[{k}]: session {} has an earlier entry in this call",
                        step.session_id
                    )));
                }
                let entry = self.manager.get(&step.session_id).map_err(to_status)?;
                Ok((entry, step))
            })
            .collect();
        let results = blocking(move || {
            let cancelled =
                || cancel.load(Ordering::Relaxed) || shutting_down.load(Ordering::Relaxed);
            Ok(entries
                .into_par_iter()
                .map(|entry| {
                    let ran = entry.and_then(|(session, step)| {
                        let inputs = convert::pairs(&step.inputs);
                        let id = log.then_some(step.session_id.as_str());
                        let mut sim = session.lock();
                        communication_step(&mut sim, &step, &inputs, max_substeps, &cancelled, id)
                            .map_err(to_status)
                    });
                    match ran {
                        Ok(step) => proto::StepManyResult {
                            code: tonic::Code::Ok as i32,
                            error: String::new(),
                            step: Some(step),
                        },
                        Err(status) => proto::StepManyResult {
                            code: status.code() as i32,
                            error: status.message().to_string(),
                            step: None,
                        },
                    }
                })
                .collect::<Vec<_>>())
        })
        .await?;
        Ok(Response::new(proto::StepManyResponse { results }))
    }

    async fn get_forces_call(
        &self,
        request: Request<proto::GetForcesRequest>,
    ) -> Result<Response<proto::GetForcesResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let reply = self
            .on_session(&id, move |sim| {
                let reports = sim.body_reports();
                let bodies: Vec<_> = reports
                    .iter()
                    .filter(|b| r.body.is_empty() || b.name == r.body)
                    .map(convert::body_forces)
                    .collect();
                if !r.body.is_empty() && bodies.is_empty() {
                    let names: Vec<&str> = reports.iter().map(|b| b.name.as_str()).collect();
                    return Err(SessionError::NotFound(format!(
                        "scene `{}` has no body named `{}` (its bodies: {})",
                        sim.scene().name,
                        r.body,
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    )));
                }
                Ok(proto::GetForcesResponse {
                    time: sim.time(),
                    bodies,
                })
            })
            .await?;
        Ok(Response::new(reply))
    }

    async fn render_call(
        &self,
        request: Request<proto::RenderRequest>,
    ) -> Result<Response<proto::RenderResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let window = [r.center_x, r.center_y, r.half_width, r.half_height]
            .iter()
            .any(|v| *v != 0.0)
            .then(|| {
                (
                    Vector::new(r.center_x, r.center_y),
                    Vector::new(r.half_width, r.half_height),
                )
            });
        let reply = self
            .on_session(&id, move |sim| {
                let picture = sim.render(r.width, window)?;
                let (rgb, png) = if r.png {
                    (Vec::new(), picture.png())
                } else {
                    (picture.rgb, Vec::new())
                };
                Ok(proto::RenderResponse {
                    time: sim.time(),
                    width: picture.width as u32,
                    height: picture.height as u32,
                    rgb,
                    png,
                    scale: picture.scale,
                })
            })
            .await?;
        Ok(Response::new(reply))
    }

    async fn get_variables_call(
        &self,
        request: Request<proto::GetVariablesRequest>,
    ) -> Result<Response<proto::GetVariablesResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let reply = self
            .on_session(&id, move |sim| {
                Ok(proto::GetVariablesResponse {
                    time: sim.time(),
                    values: convert::values(&sim.get(&r.value_references)?),
                })
            })
            .await?;
        Ok(Response::new(reply))
    }

    async fn set_variables_call(
        &self,
        request: Request<proto::SetVariablesRequest>,
    ) -> Result<Response<proto::SetVariablesResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let values = convert::pairs(&r.values);
        self.on_session(&id, move |sim| sim.set(&values)).await?;
        Ok(Response::new(proto::SetVariablesResponse {}))
    }

    async fn save_state_call(
        &self,
        request: Request<proto::SaveStateRequest>,
    ) -> Result<Response<proto::SaveStateResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let max = self.manager.limits().max_saved_states;
        let state_id = self.on_session(&id, move |sim| sim.save(max)).await?;
        Ok(Response::new(proto::SaveStateResponse { state_id }))
    }

    async fn restore_state_call(
        &self,
        request: Request<proto::RestoreStateRequest>,
    ) -> Result<Response<proto::RestoreStateResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let time = self
            .on_session(&id, move |sim| sim.restore(&r.state_id))
            .await?;
        Ok(Response::new(proto::RestoreStateResponse { time }))
    }

    async fn free_state_call(
        &self,
        request: Request<proto::FreeStateRequest>,
    ) -> Result<Response<proto::FreeStateResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let left = self
            .on_session(&id, move |sim| sim.free_state(&r.state_id))
            .await?;
        Ok(Response::new(proto::FreeStateResponse {
            saved_states: u32::try_from(left).unwrap_or(u32::MAX),
        }))
    }

    async fn reset_call(
        &self,
        request: Request<proto::ResetRequest>,
    ) -> Result<Response<proto::ResetResponse>, Status> {
        let r = request.into_inner();
        let time = self.on_session(&r.session_id, |sim| sim.reset()).await?;
        Ok(Response::new(proto::ResetResponse { time }))
    }

    async fn export_state_call(
        &self,
        request: Request<proto::ExportStateRequest>,
    ) -> Result<Response<proto::ExportStateResponse>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let state = self.on_session(&id, |sim| Ok(sim.export())).await?;
        Ok(Response::new(proto::ExportStateResponse { state }))
    }

    async fn import_state_call(
        &self,
        request: Request<proto::ImportStateRequest>,
    ) -> Result<Response<proto::ImportStateResponse>, Status> {
        let r = request.into_inner();
        self.manager.check_capacity().map_err(to_status)?;
        let manager = self.manager.clone();
        let log = self.log;
        let reply = blocking(move || {
            let sim = Simulation::import(&r.state, manager.particle_budget())?;
            let reply = proto::ImportStateResponse {
                session_id: String::new(),
                time: sim.time(),
                model: Some(convert::model(sim.variables())),
                suggested_step: sim.suggested_step(),
                passes: sim.passes().into_iter().map(String::from).collect(),
                fluid_particles: sim.fluid_particles() as u64,
            };
            let session_id = manager.insert(sim)?;
            if log {
                tracing::info!(
                    session = %session_id,
                    time = reply.time,
                    fluid_particles = reply.fluid_particles,
                    sessions = manager.len(),
                    "imported"
                );
            }
            Ok(proto::ImportStateResponse {
                session_id,
                ..reply
            })
        })
        .await?;
        Ok(Response::new(reply))
    }

    async fn get_fields_call(
        &self,
        request: Request<proto::GetFieldsRequest>,
    ) -> Result<Response<FieldStream>, Status> {
        let r = request.into_inner();
        let id = r.session_id.clone();
        let per_chunk = convert::chunk_particles(self.max_message_bytes.min(4 << 20) / 2);
        let chunks = self
            .on_session(&id, move |sim| {
                let fields = sim.fields(&r.fields, r.stride as usize)?;
                Ok(convert::field_chunks(sim.time(), &fields, per_chunk))
            })
            .await?;
        let stream = tokio_stream::iter(chunks.into_iter().map(Ok));
        Ok(Response::new(Box::pin(stream)))
    }

    async fn terminate_call(
        &self,
        request: Request<proto::TerminateRequest>,
    ) -> Result<Response<proto::TerminateResponse>, Status> {
        let r = request.into_inner();
        if r.session_id.is_empty() {
            return Err(Status::invalid_argument("session_id is empty"));
        }
        self.manager.remove(&r.session_id).map_err(to_status)?;
        if self.log {
            tracing::info!(
                session = %r.session_id,
                sessions = self.manager.len(),
                "terminated"
            );
        }
        Ok(Response::new(proto::TerminateResponse {}))
    }
}

#[tonic::async_trait]
impl CoSimulation for CoSimService {
    type GetFieldsStream = FieldStream;

    async fn list_scenes(
        &self,
        request: Request<proto::ListScenesRequest>,
    ) -> Result<Response<proto::ListScenesResponse>, Status> {
        traced(
            self.metrics.as_deref(),
            "ListScenes",
            "",
            self.list_scenes_call(request),
        )
        .await
    }

    async fn init(
        &self,
        request: Request<proto::InitRequest>,
    ) -> Result<Response<proto::InitResponse>, Status> {
        let session = String::new();
        traced(
            self.metrics.as_deref(),
            "Init",
            &session,
            self.init_call(request),
        )
        .await
    }

    async fn step(
        &self,
        request: Request<proto::StepRequest>,
    ) -> Result<Response<proto::StepResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "Step",
            &session,
            self.step_call(request),
        )
        .await
    }

    async fn step_many(
        &self,
        request: Request<proto::StepManyRequest>,
    ) -> Result<Response<proto::StepManyResponse>, Status> {
        let session = String::new();
        traced(
            self.metrics.as_deref(),
            "StepMany",
            &session,
            self.step_many_call(request),
        )
        .await
    }

    async fn get_forces(
        &self,
        request: Request<proto::GetForcesRequest>,
    ) -> Result<Response<proto::GetForcesResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "GetForces",
            &session,
            self.get_forces_call(request),
        )
        .await
    }

    async fn render(
        &self,
        request: Request<proto::RenderRequest>,
    ) -> Result<Response<proto::RenderResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "Render",
            &session,
            self.render_call(request),
        )
        .await
    }

    async fn get_variables(
        &self,
        request: Request<proto::GetVariablesRequest>,
    ) -> Result<Response<proto::GetVariablesResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "GetVariables",
            &session,
            self.get_variables_call(request),
        )
        .await
    }

    async fn set_variables(
        &self,
        request: Request<proto::SetVariablesRequest>,
    ) -> Result<Response<proto::SetVariablesResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "SetVariables",
            &session,
            self.set_variables_call(request),
        )
        .await
    }

    async fn save_state(
        &self,
        request: Request<proto::SaveStateRequest>,
    ) -> Result<Response<proto::SaveStateResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "SaveState",
            &session,
            self.save_state_call(request),
        )
        .await
    }

    async fn restore_state(
        &self,
        request: Request<proto::RestoreStateRequest>,
    ) -> Result<Response<proto::RestoreStateResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "RestoreState",
            &session,
            self.restore_state_call(request),
        )
        .await
    }

    async fn free_state(
        &self,
        request: Request<proto::FreeStateRequest>,
    ) -> Result<Response<proto::FreeStateResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "FreeState",
            &session,
            self.free_state_call(request),
        )
        .await
    }

    async fn reset(
        &self,
        request: Request<proto::ResetRequest>,
    ) -> Result<Response<proto::ResetResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "Reset",
            &session,
            self.reset_call(request),
        )
        .await
    }

    async fn export_state(
        &self,
        request: Request<proto::ExportStateRequest>,
    ) -> Result<Response<proto::ExportStateResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "ExportState",
            &session,
            self.export_state_call(request),
        )
        .await
    }

    async fn import_state(
        &self,
        request: Request<proto::ImportStateRequest>,
    ) -> Result<Response<proto::ImportStateResponse>, Status> {
        let session = String::new();
        traced(
            self.metrics.as_deref(),
            "ImportState",
            &session,
            self.import_state_call(request),
        )
        .await
    }

    async fn get_fields(
        &self,
        request: Request<proto::GetFieldsRequest>,
    ) -> Result<Response<Self::GetFieldsStream>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "GetFields",
            &session,
            self.get_fields_call(request),
        )
        .await
    }

    async fn terminate(
        &self,
        request: Request<proto::TerminateRequest>,
    ) -> Result<Response<proto::TerminateResponse>, Status> {
        let session = request.get_ref().session_id.clone();
        traced(
            self.metrics.as_deref(),
            "Terminate",
            &session,
            self.terminate_call(request),
        )
        .await
    }
}
