//! The gRPC service (DESIGN layer 6): the tonic implementation of `sph_cosim.v1.CoSimulation`, plus
//! health, reflection, token authentication and the server loop. It maps requests to sessions
//! ([`crate::session`]) and [`crate::session::SessionError`] to `tonic::Status`; it knows nothing of
//! kernels. All CPU work runs on blocking threads (which hand the parallel loops to the one shared
//! rayon pool), never on the async runtime's threads.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod auth;
pub mod convert;
pub mod cosim;
pub mod metrics;
pub mod server;
pub mod status;

/// The code generated from `proto/sph_cosim/v1/cosim.proto`.
#[allow(clippy::all, clippy::pedantic, missing_docs)]
pub mod proto {
    tonic::include_proto!("sph_cosim.v1");

    /// The encoded descriptor set of the proto, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        include_bytes!(concat!(env!("OUT_DIR"), "/sph_cosim_v1_descriptor.bin"));
}

pub use cosim::CoSimService;
pub use server::{serve, ServerOptions};
