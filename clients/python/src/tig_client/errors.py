"""gRPC failures as a small hierarchy of Python exceptions.

Every exception the client raises for a failed call is a :class:`TigError`
carrying the gRPC status :attr:`~TigError.code` and the server's
:attr:`~TigError.message` (which names the field, obstacle, map or flight at
fault). Catch the subclass for the failures you handle, ``TigError`` for the
rest. "No path" is not an error: it is a normal :class:`~tig_client.PlanResult`.

===================== ==============================================================
exception             status codes (what the server means by it)
===================== ==============================================================
InvalidArgument       INVALID_ARGUMENT (bad field; NaN, axes <= 0, malformed ids)
OutOfRange            OUT_OF_RANGE (e.g. a request over the size limit)
NotFound              NOT_FOUND (unknown map, flight, version or obstacle)
AlreadyExists         ALREADY_EXISTS (a taken map, flight or obstacle id)
FailedPrecondition    FAILED_PRECONDITION (start, goal or position inside an obstacle)
Aborted               ABORTED (stale ``expected_version``: re-read and retry)
ResourceExhausted     RESOURCE_EXHAUSTED (a configured limit, or load shedding)
DeadlineExceeded      DEADLINE_EXCEEDED (the call's deadline passed)
Cancelled             CANCELLED
Unavailable           UNAVAILABLE (no connection, server shutting down)
Unauthenticated       UNAUTHENTICATED, PERMISSION_DENIED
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
    """A stale ``expected_version``: another writer changed the map first."""


class ResourceExhausted(TigError):
    pass


class DeadlineExceeded(TigError):
    pass


class Cancelled(TigError):
    pass


class Unavailable(TigError):
    pass


class Unauthenticated(TigError):
    pass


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
    grpc.StatusCode.PERMISSION_DENIED: Unauthenticated,
    grpc.StatusCode.INTERNAL: ServerError,
    grpc.StatusCode.UNKNOWN: ServerError,
    grpc.StatusCode.UNIMPLEMENTED: ServerError,
    grpc.StatusCode.DATA_LOSS: ServerError,
}


def error_class(code: grpc.StatusCode) -> type[TigError]:
    return _BY_CODE.get(code, TigError)


def from_rpc_error(err: grpc.RpcError, method: str = "") -> TigError:
    """The :class:`TigError` for a failed call (sync ``grpc.RpcError`` or ``grpc.aio.AioRpcError``)."""
    code = err.code() if hasattr(err, "code") else grpc.StatusCode.UNKNOWN
    details = err.details() if hasattr(err, "details") else str(err)
    if code is None:
        code = grpc.StatusCode.UNKNOWN
    return error_class(code)(code, details or "", method)
