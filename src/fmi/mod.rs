//! FMI 3.0 Co-Simulation: a scene as an FMU that any FMI master (FMPy, OpenModelica, Simulink, the
//! SSP tools) loads without a server.
//!
//! [`model_description`] writes `modelDescription.xml` from a simulation's variables; [`package`]
//! zips it with the shared library (the workspace's `fmu` crate, a `cdylib` of the C API over
//! [`instance`]) and the scene; [`instance`] is one FMU instance as a state machine over the same
//! [`Simulation`](crate::session::Simulation) that `serve` runs, in safe Rust, with the standard's
//! status for every outcome. Nothing here knows C: the `fmu` crate maps pointers and callbacks.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod instance;
pub mod model_description;
pub mod package;

pub use instance::{FmuInstance, FmuState, Mode, StepResult};
pub use model_description::{instantiation_token, model_description, model_identifier};

/// `fmi3Status` (FMI 3.0 §2.2.3), with the C enum's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(i32)]
pub enum FmiStatus {
    /// All well.
    Ok = 0,
    /// Done, with something the master should know (logged).
    Warning = 1,
    /// A communication step could not be completed; the FMU is back at its start.
    Discard = 2,
    /// The call failed; the instance is unchanged and usable (more than the standard requires).
    Error = 3,
    /// The instance is unusable.
    Fatal = 4,
}

impl FmiStatus {
    /// The log category of a message with this status.
    pub fn category(self) -> &'static str {
        match self {
            Self::Ok => "logEvents",
            Self::Warning => "logStatusWarning",
            Self::Discard => "logStatusDiscard",
            Self::Error => "logStatusError",
            Self::Fatal => "logStatusFatal",
        }
    }
}

/// A refused or failed FMI call: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct FmiError {
    /// What the call returns.
    pub status: FmiStatus,
    /// Why, for the logger.
    pub message: String,
}

impl FmiError {
    /// An `fmi3Error`.
    pub fn error(message: impl Into<String>) -> Self {
        Self {
            status: FmiStatus::Error,
            message: message.into(),
        }
    }
}

impl From<crate::session::SessionError> for FmiError {
    /// Every session refusal is an `fmi3Error`: the simulation refuses before it changes anything,
    /// and one that failed inside marks itself unusable until a reset or a state is put back.
    fn from(e: crate::session::SessionError) -> Self {
        Self::error(e.to_string())
    }
}
