//! The sessions one server holds: limits, ids, idle expiry (DESIGN layer 5).
//!
//! Each session is a [`Simulation`] behind its own mutex. Callers lock it from a blocking thread
//! (the service runs every session operation through `spawn_blocking`), so a second request for a
//! session that is busy waits for the first to finish; two requests never step one session at once.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::{SessionError, Simulation};

/// Server limits; exceeding one is RESOURCE_EXHAUSTED.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Sessions held at once.
    pub max_sessions: usize,
    /// Fluid particles in one session.
    pub max_particles_per_session: u64,
    /// Fluid particles over all sessions.
    pub max_total_particles: u64,
    /// In-memory saved states per session.
    pub max_saved_states: usize,
    /// Solver sub-steps one Step call may need.
    pub max_substeps_per_step: u64,
    /// A session not used for this long is terminated.
    pub idle_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_sessions: 64,
            max_particles_per_session: 2_000_000,
            max_total_particles: 8_000_000,
            max_saved_states: 64,
            max_substeps_per_step: 1_000_000,
            idle_timeout: Duration::from_secs(30 * 60),
        }
    }
}

/// One held session.
#[derive(Debug)]
pub struct SessionEntry {
    sim: Mutex<Simulation>,
    particles: u64,
    last_used: Mutex<Instant>,
}

impl SessionEntry {
    /// Locks the simulation (waits while another request uses it). A panic inside an earlier
    /// request leaves the lock usable: the service marks such a session broken.
    pub fn lock(&self) -> MutexGuard<'_, Simulation> {
        self.touch();
        let guard = self.sim.lock().unwrap_or_else(|p| p.into_inner());
        self.touch();
        guard
    }

    fn touch(&self) {
        *self.last_used.lock().unwrap_or_else(|p| p.into_inner()) = Instant::now();
    }

    fn idle_for(&self, now: Instant) -> Duration {
        now.saturating_duration_since(*self.last_used.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

#[derive(Debug, Default)]
struct Inner {
    sessions: HashMap<String, Arc<SessionEntry>>,
    total_particles: u64,
}

/// All sessions of a server.
#[derive(Debug)]
pub struct SessionManager {
    limits: Limits,
    inner: Mutex<Inner>,
}

impl SessionManager {
    /// An empty manager with these limits.
    pub fn new(limits: Limits) -> Self {
        Self {
            limits,
            inner: Mutex::new(Inner::default()),
        }
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    fn inner(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Sessions held now.
    pub fn len(&self) -> usize {
        self.inner().sessions.len()
    }

    /// Fluid particles over all sessions held now.
    pub fn total_particles(&self) -> u64 {
        self.inner().total_particles
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// RESOURCE_EXHAUSTED if no further session fits (checked before an expensive build; `insert`
    /// checks again).
    pub fn check_capacity(&self) -> Result<(), SessionError> {
        let inner = self.inner();
        if inner.sessions.len() >= self.limits.max_sessions {
            return Err(self.too_many(inner.sessions.len()));
        }
        Ok(())
    }

    /// The particle budget one new session may use now.
    pub fn particle_budget(&self) -> u64 {
        let inner = self.inner();
        self.limits.max_particles_per_session.min(
            self.limits
                .max_total_particles
                .saturating_sub(inner.total_particles),
        )
    }

    fn too_many(&self, n: usize) -> SessionError {
        SessionError::ResourceExhausted(format!(
            "the server holds {n} sessions, its limit (--max-sessions); terminate one first"
        ))
    }

    /// Adds a simulation; returns its new session id.
    pub fn insert(&self, sim: Simulation) -> Result<String, SessionError> {
        let particles = sim.fluid_particles() as u64;
        let mut inner = self.inner();
        if inner.sessions.len() >= self.limits.max_sessions {
            return Err(self.too_many(inner.sessions.len()));
        }
        if inner.total_particles + particles > self.limits.max_total_particles {
            return Err(SessionError::ResourceExhausted(format!(
                "{particles} more fluid particles would exceed this server's total of {} (--max-total-particles; {} in use)",
                self.limits.max_total_particles, inner.total_particles
            )));
        }
        let mut id = new_id()?;
        while inner.sessions.contains_key(&id) {
            id = new_id()?;
        }
        inner.total_particles += particles;
        inner.sessions.insert(
            id.clone(),
            Arc::new(SessionEntry {
                sim: Mutex::new(sim),
                particles,
                last_used: Mutex::new(Instant::now()),
            }),
        );
        Ok(id)
    }

    /// The session, or NOT_FOUND.
    pub fn get(&self, id: &str) -> Result<Arc<SessionEntry>, SessionError> {
        let entry = self.inner().sessions.get(id).cloned().ok_or_else(|| {
            SessionError::NotFound(format!(
                "no session `{id}` (never created, terminated, or expired after being idle)"
            ))
        })?;
        entry.touch();
        Ok(entry)
    }

    /// Ends a session, or NOT_FOUND.
    pub fn remove(&self, id: &str) -> Result<(), SessionError> {
        let mut inner = self.inner();
        let entry = inner
            .sessions
            .remove(id)
            .ok_or_else(|| SessionError::NotFound(format!("no session `{id}`")))?;
        inner.total_particles = inner.total_particles.saturating_sub(entry.particles);
        Ok(())
    }

    /// Terminates sessions idle longer than the limit (a session in use is never idle); returns
    /// their ids.
    pub fn expire_idle(&self, now: Instant) -> Vec<String> {
        let mut inner = self.inner();
        let idle: Vec<String> = inner
            .sessions
            .iter()
            .filter(|(_, e)| e.idle_for(now) > self.limits.idle_timeout && e.sim.try_lock().is_ok())
            .map(|(id, _)| id.clone())
            .collect();
        for id in &idle {
            if let Some(e) = inner.sessions.remove(id) {
                inner.total_particles = inner.total_particles.saturating_sub(e.particles);
            }
        }
        idle
    }
}

/// A fresh session id: 128 bits from the operating system's random source (`getrandom`), as 32
/// hex digits. Nothing about one id, the server's start or the time tells another.
fn new_id() -> Result<String, SessionError> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| {
        SessionError::Internal(format!("the operating system's random source failed: {e}"))
    })?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}
