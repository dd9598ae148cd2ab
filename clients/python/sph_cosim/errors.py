"""Typed exceptions for the gRPC status codes the server uses, and for a discarded step."""

from __future__ import annotations

from typing import TYPE_CHECKING, Dict, Optional, Type

import grpc

if TYPE_CHECKING:  # pragma: no cover
    from .client import Diagnostics


class SphCosimError(Exception):
    """A call the server refused; ``code`` is the gRPC status code, ``details`` its message."""

    def __init__(self, code: grpc.StatusCode, details: str) -> None:
        super().__init__(f"{code.name}: {details}")
        self.code = code
        self.details = details


class InvalidArgument(SphCosimError):
    """A value in the request is wrong; the message names it. The session is unchanged."""


class FailedPrecondition(SphCosimError):
    """The request does not fit the session's state (e.g. ``current_time`` is not the session time)."""


class NotFound(SphCosimError):
    """No such session (terminated or expired), saved state or body."""


class ResourceExhausted(SphCosimError):
    """A server limit (sessions, particles, saved states, sub-steps, request size) would be exceeded."""


class Unauthenticated(SphCosimError):
    """The server wants ``authorization: Bearer <token>``; pass ``token=`` to :class:`Client`."""


class Unavailable(SphCosimError):
    """The server cannot be reached."""


class Cancelled(SphCosimError):
    """The step was stopped (the server is shutting down) and undone."""


class DeadlineExceeded(SphCosimError):
    """The call's ``timeout`` passed; an abandoned step stops at its next sub-step and is undone."""


class Internal(SphCosimError):
    """A fault inside the server."""


class StepDiscarded(Exception):
    """A numerical failure inside a step (an engine guard tripped): the session is back at its state
    before the step, at ``time``. ``diagnostics.guard`` names the guard, ``message`` explains."""

    def __init__(self, message: str, time: float, diagnostics: "Diagnostics", substeps: int) -> None:
        super().__init__(message)
        self.message = message
        self.time = time
        self.diagnostics = diagnostics
        self.substeps = substeps


class StepFailed(Exception):
    """An unrecoverable failure inside a step (status ERROR); terminate the session."""

    def __init__(self, message: str, time: float) -> None:
        super().__init__(message)
        self.message = message
        self.time = time


_BY_CODE: Dict[grpc.StatusCode, Type[SphCosimError]] = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.INTERNAL: Internal,
    grpc.StatusCode.CANCELLED: Cancelled,
    grpc.StatusCode.DEADLINE_EXCEEDED: DeadlineExceeded,
}


def from_rpc_error(e: grpc.RpcError) -> SphCosimError:
    """The typed exception for a gRPC error."""
    code_of = getattr(e, "code", None)
    details_of = getattr(e, "details", None)
    code: Optional[grpc.StatusCode] = code_of() if callable(code_of) else None
    details = str(details_of() if callable(details_of) else e)
    if code is None:
        code = grpc.StatusCode.UNKNOWN
    if code == grpc.StatusCode.CANCELLED and details == "Timeout expired":
        # The server's answer to a call past its deadline (tonic's timeout layer).
        return DeadlineExceeded(grpc.StatusCode.DEADLINE_EXCEEDED, details)
    return _BY_CODE.get(code, SphCosimError)(code, details or "")


def from_code(code: int, details: str) -> SphCosimError:
    """The typed exception for a numeric gRPC status code (as a ``StepMany`` entry carries it)."""
    status = next((c for c in grpc.StatusCode if c.value[0] == code), grpc.StatusCode.UNKNOWN)
    return _BY_CODE.get(status, SphCosimError)(status, details)
