"""gRPC failures as a small hierarchy of Python exceptions.

Every exception the client raises for a failed call is a :class:`TigError`
carrying the gRPC status :attr:`~TigError.code` and the server's
:attr:`~TigError.message` (which names the field, obstacle, map or flight at
fault). Catch the subclass for the failures you handle, ``TigError`` for the
rest. "No path" is not an error: it is a normal :class:`~tig_client.PlanResult`.

:class:`VersionMismatch` is both a :class:`FailedPrecondition` (its code) and an
:class:`Aborted` (what older servers sent for it), so code written against either keeps
catching it.

===================== ==============================================================
exception             status codes (what the server means by it)
===================== ==============================================================
InvalidArgument       INVALID_ARGUMENT (bad field; NaN, axes <= 0, malformed ids)
OutOfRange            OUT_OF_RANGE (e.g. a request over the size limit, an after_seq past a map's last event)
NotFound              NOT_FOUND (unknown map, flight, version or obstacle)
AlreadyExists         ALREADY_EXISTS (a taken map, flight or obstacle id)
FailedPrecondition    FAILED_PRECONDITION (start, goal or position inside an obstacle)
VersionMismatch       FAILED_PRECONDITION with trailer ``tig-error-reason: VERSION_MISMATCH``
                      (stale ``expected_version``: re-read and retry)
Aborted               ABORTED (older servers sent this for a stale ``expected_version``)
ResourceExhausted     RESOURCE_EXHAUSTED (a configured limit, a tenant's quota, or load shedding);
                      over a rate quota :attr:`~ResourceExhausted.retry_after_ms` says when to retry
DeadlineExceeded      DEADLINE_EXCEEDED (the call's deadline passed)
Cancelled             CANCELLED
Unavailable           UNAVAILABLE (no connection, server shutting down)
Unauthenticated       UNAUTHENTICATED (no token, or one the server does not accept)
PermissionDenied      PERMISSION_DENIED (the token lacks the scope; the message names it)
ServerError           INTERNAL, UNKNOWN, UNIMPLEMENTED, DATA_LOSS
===================== ==============================================================
"""

from __future__ import annotations

import grpc


class TigError(Exception):
    """A failed call: the gRPC status code and the server's message."""

    def __init__(self, code: grpc.StatusCode, message: str, method: str = "") -> None:
        self.code = code
        self.message = message
        self.method = method
        where = f"{method}: " if method else ""
        super().__init__(f"{where}{code.name}: {message}")


class InvalidArgument(TigError):
    pass


class OutOfRange(InvalidArgument):
    pass


class NotFound(TigError):
    pass


class AlreadyExists(TigError):
    pass


class FailedPrecondition(TigError):
    pass


class Aborted(TigError):
    """ABORTED: a concurrency conflict. Older servers sent it for a stale
    ``expected_version``; newer ones raise :class:`VersionMismatch` instead."""


class VersionMismatch(FailedPrecondition, Aborted):
    """A stale ``expected_version``: another writer changed the map first. Re-read the map
    and retry; the message names the expected and the current version."""


class ResourceExhausted(TigError):
    """RESOURCE_EXHAUSTED: a limit of the server or a quota of the tenant (the message names
    it). Over a rate quota the server sends the trailer ``tig-retry-after-ms``:
    :attr:`retry_after_ms` is then the milliseconds until a retry would be admitted, else
    ``None``."""

    def __init__(
        self, code: grpc.StatusCode, message: str, method: str = "", retry_after_ms: int | None = None
    ) -> None:
        super().__init__(code, message, method)
        self.retry_after_ms = retry_after_ms


class DeadlineExceeded(TigError):
    pass


class Cancelled(TigError):
    pass


class Unavailable(TigError):
    pass


class Unauthenticated(TigError):
    pass


class PermissionDenied(Unauthenticated):
    """PERMISSION_DENIED: the token is valid but lacks the scope the call needs (the message
    names it). A subclass of :class:`Unauthenticated`, which older clients raised for it, so
    code catching that keeps working."""


class ServerError(TigError):
    pass


_BY_CODE: dict[grpc.StatusCode, type[TigError]] = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.OUT_OF_RANGE: OutOfRange,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.ALREADY_EXISTS: AlreadyExists,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.ABORTED: Aborted,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.DEADLINE_EXCEEDED: DeadlineExceeded,
    grpc.StatusCode.CANCELLED: Cancelled,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.PERMISSION_DENIED: PermissionDenied,
    grpc.StatusCode.INTERNAL: ServerError,
    grpc.StatusCode.UNKNOWN: ServerError,
    grpc.StatusCode.UNIMPLEMENTED: ServerError,
    grpc.StatusCode.DATA_LOSS: ServerError,
}


#: The trailer in which the server names the reason of an ambiguous status code.
REASON_KEY = "tig-error-reason"

_BY_REASON: dict[tuple[grpc.StatusCode, str], type[TigError]] = {
    (grpc.StatusCode.FAILED_PRECONDITION, "VERSION_MISMATCH"): VersionMismatch,
}


def error_class(code: grpc.StatusCode, reason: str = "") -> type[TigError]:
    """The exception class for ``code`` and the server's ``tig-error-reason`` trailer."""
    return _BY_REASON.get((code, reason)) or _BY_CODE.get(code, TigError)


#: The trailer of a rate-limited call: milliseconds until a retry would be admitted.
RETRY_AFTER_KEY = "tig-retry-after-ms"


def _trailer(err: grpc.RpcError, name: str) -> str:
    trailing = getattr(err, "trailing_metadata", None)
    try:
        metadata = trailing() if callable(trailing) else None
    except Exception:  # a call object without metadata (e.g. a test double)
        metadata = None
    for key, value in metadata or ():
        if key == name:
            return value.decode() if isinstance(value, bytes) else str(value)
    return ""


def _retry_after_ms(err: grpc.RpcError) -> int | None:
    value = _trailer(err, RETRY_AFTER_KEY)
    return int(value) if value.isdigit() else None


def from_rpc_error(err: grpc.RpcError, method: str = "") -> TigError:
    """The :class:`TigError` for a failed call (sync ``grpc.RpcError`` or ``grpc.aio.AioRpcError``)."""
    code = err.code() if hasattr(err, "code") else grpc.StatusCode.UNKNOWN
    details = err.details() if hasattr(err, "details") else str(err)
    if code is None:
        code = grpc.StatusCode.UNKNOWN
    cls = error_class(code, _trailer(err, REASON_KEY))
    if issubclass(cls, ResourceExhausted):
        return cls(code, details or "", method, retry_after_ms=_retry_after_ms(err))
    return cls(code, details or "", method)
