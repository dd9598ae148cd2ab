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

/// Rewrites tonic's own refusal of a request over the size limit (OUT_OF_RANGE, from the decoder) to
/// RESOURCE_EXHAUSTED, the code the contract gives every exceeded server limit. The service itself
/// never returns OUT_OF_RANGE, so nothing else is touched. (A call past its client's deadline is
/// answered by tonic's timeout layer, which sits outside this one, with CANCELLED "Timeout expired".)
pub fn contract_status_codes<B>(mut response: http::Response<B>) -> http::Response<B> {
    let headers = response.headers_mut();
    let status = headers.get("grpc-status").map(|v| v.as_bytes().to_vec());
    // grpc-message is percent-encoded on the wire.
    let message = headers
        .get("grpc-message")
        .and_then(|v| v.to_str().ok())
        .map(|m| m.replace("%20", " "))
        .unwrap_or_default();
    let rewrite = match status.as_deref() {
        Some(b"11") if message.contains("message length too large") => Some("8"),
        _ => None,
    };
    if let Some(code) = rewrite {
        headers.insert("grpc-status", http::HeaderValue::from_static(code));
    }
    response
}
