//! Simulations as FMI-like co-simulation units, and the sessions a server holds (DESIGN layer 5).
//!
//! A [`Simulation`] is a scene, its solver and its variables: parameters fixed at `Init` (some
//! tunable between steps), inputs the master sets at each communication step, outputs the engine
//! computes. [`Simulation::step`] sub-steps with the stable time step and lands exactly on the
//! communication point, or rolls back to the step's start on a numerical failure. Snapshots live in
//! memory ([`Simulation::save`]) or as versioned bytes ([`snapshot`]). The [`SessionManager`] holds
//! many simulations under the server's limits and expires idle ones. Nothing here knows gRPC.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod engine;
pub mod manager;
pub mod simulation;
pub mod snapshot;
pub mod variables;

pub use manager::{Limits, SessionManager};
pub use simulation::{
    BodyReport, FieldArrays, HeldState, Simulation, StepDiagnostics, StepOutcome, StepStatus,
};
pub use variables::{Binding, Causality, Variable, VariableTable};

/// Why a session request was refused; the service maps each kind to one gRPC status code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// A value in the request is wrong (the message names it).
    #[error("{0}")]
    InvalidArgument(String),
    /// The request does not fit the session's state (e.g. `current_time` is not the session time).
    #[error("{0}")]
    FailedPrecondition(String),
    /// No such session or saved state.
    #[error("{0}")]
    NotFound(String),
    /// A server limit would be exceeded.
    #[error("{0}")]
    ResourceExhausted(String),
    /// The caller went away or the server is shutting down; the step was undone.
    #[error("{0}")]
    Cancelled(String),
    /// A fault inside the server (the session may be unusable).
    #[error("{0}")]
    Internal(String),
}

impl From<crate::scene::SceneError> for SessionError {
    fn from(e: crate::scene::SceneError) -> Self {
        Self::InvalidArgument(format!("scene: {e}"))
    }
}
