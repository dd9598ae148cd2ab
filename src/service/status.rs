//! Session errors to gRPC status codes (the mapping is a contract; see the proto header).

use tonic::{Code, Status};

use crate::session::SessionError;

/// The status for a session error.
pub fn to_status(e: SessionError) -> Status {
    let code = match &e {
        SessionError::InvalidArgument(_) => Code::InvalidArgument,
        SessionError::FailedPrecondition(_) => Code::FailedPrecondition,
        SessionError::NotFound(_) => Code::NotFound,
        SessionError::ResourceExhausted(_) => Code::ResourceExhausted,
        SessionError::Cancelled(_) => Code::Cancelled,
        SessionError::Internal(_) => Code::Internal,
    };
    Status::new(code, e.to_string())
}

/// Rewrites tonic's own "message too large" refusal of a request (OUT_OF_RANGE, from the decoder)
/// to RESOURCE_EXHAUSTED, the code the contract gives every exceeded server limit. The service never
/// returns OUT_OF_RANGE itself, so nothing else is touched.
pub fn oversized_request_to_resource_exhausted<B>(
    mut response: http::Response<B>,
) -> http::Response<B> {
    let headers = response.headers_mut();
    let is_out_of_range = headers
        .get("grpc-status")
        .is_some_and(|v| v.as_bytes() == b"11");
    // grpc-message is percent-encoded on the wire.
    let is_size = headers.get("grpc-message").is_some_and(|v| {
        v.to_str().is_ok_and(|m| {
            m.contains("message length too large") || m.contains("message%20length%20too%20large")
        })
    });
    if is_out_of_range && is_size {
        headers.insert("grpc-status", http::HeaderValue::from_static("8"));
    }
    response
}
