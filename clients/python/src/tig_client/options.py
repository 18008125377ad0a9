"""Connection options: address, TLS, deadlines, retries, metadata."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Union, cast

import grpc
import grpc.aio

from .errors import TigError

SyncInterceptor = Union[
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
]
"""A client interceptor of the synchronous ``grpc`` API."""

Interceptor = Union[SyncInterceptor, grpc.aio.ClientInterceptor]
"""A client interceptor for :class:`PlannerClient` (sync) or :class:`AsyncPlannerClient` (aio)."""


@dataclass(frozen=True, slots=True)
class TlsConfig:
    """TLS to the server. All fields optional: with none, the system roots verify the server.

    ``root_certificates``: PEM of the CA(s) to trust instead of the system roots.
    ``private_key`` / ``certificate_chain``: PEM of a client certificate (mutual TLS).
    ``server_name``: the name to verify the certificate against, when it differs from the
    address's host (sets ``grpc.ssl_target_name_override``; for tests and IP addresses).
    """

    root_certificates: bytes | None = None
    private_key: bytes | None = None
    certificate_chain: bytes | None = None
    server_name: str | None = None

    def credentials(self) -> grpc.ChannelCredentials:
        return grpc.ssl_channel_credentials(
            root_certificates=self.root_certificates,
            private_key=self.private_key,
            certificate_chain=self.certificate_chain,
        )


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """Retries of idempotent calls (reads and PlanPath) only; a call that changes state is never
    retried, since the first attempt may have been applied before the connection broke.

    ``max_attempts`` counts the first try (1 disables retries). Waits grow from
    ``initial_backoff_s`` by ``multiplier`` up to ``max_backoff_s``. Only the codes in
    ``retry_on`` are retried: by default UNAVAILABLE (no connection, server restarting) and
    RESOURCE_EXHAUSTED (load shedding rejects a call before it runs). Every attempt gets the
    call's full deadline.
    """

    max_attempts: int = 4
    initial_backoff_s: float = 0.1
    max_backoff_s: float = 2.0
    multiplier: float = 2.0
    retry_on: frozenset[grpc.StatusCode] = frozenset(
        {grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.RESOURCE_EXHAUSTED}
    )

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")

    def backoff_s(self, attempt: int) -> float:
        """The wait after failed attempt number ``attempt`` (1-based)."""
        return min(self.max_backoff_s, self.initial_backoff_s * self.multiplier ** (attempt - 1))

    def wait_s(self, err: TigError, attempt: int) -> float:
        """The wait before retrying after ``err``: the backoff, or longer when the server said
        when a retry would be admitted (``ResourceExhausted.retry_after_ms``, a rate quota)."""
        after_ms = getattr(err, "retry_after_ms", None)
        return max(self.backoff_s(attempt), after_ms / 1000.0 if after_ms else 0.0)

    def should_retry(self, err: TigError, attempt: int) -> bool:
        return attempt < self.max_attempts and err.code in self.retry_on


NO_RETRY = RetryPolicy(max_attempts=1)


@dataclass(frozen=True, slots=True)
class ReconnectPolicy:
    """How a resuming watch (``watch_flight`` / ``watch_map`` with ``reconnect=``) reconnects
    when its stream breaks with one of the codes in ``reconnect_on`` (by default UNAVAILABLE:
    the server shut down or restarted, or the connection broke).

    Each outage gets at most ``max_attempts`` tries to open the stream again, and at most
    ``timeout_s`` seconds (``None``: no time bound), waiting ``initial_backoff_s``, growing by
    ``multiplier`` up to ``max_backoff_s``, before each. An attempt succeeds once the new
    stream delivers an event; then the count starts again. When they are used up the last
    error is raised (an :class:`~tig_client.Unavailable`).
    """

    max_attempts: int = 10
    timeout_s: float | None = 60.0
    initial_backoff_s: float = 0.1
    max_backoff_s: float = 5.0
    multiplier: float = 2.0
    reconnect_on: frozenset[grpc.StatusCode] = frozenset({grpc.StatusCode.UNAVAILABLE})

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")

    def backoff_s(self, attempt: int) -> float:
        """The wait before reconnect attempt number ``attempt`` (1-based)."""
        return min(self.max_backoff_s, self.initial_backoff_s * self.multiplier ** (attempt - 1))


@dataclass(frozen=True, slots=True)
class ConnectionOptions:
    """How a client reaches the server.

    ``address``: ``HOST:PORT`` (default ``127.0.0.1:50051``, the server's default).
    ``tls``: ``None`` for plaintext (the server's default), or a :class:`TlsConfig`.
    ``timeout_s``: default deadline of each unary call, seconds (``None``: no deadline). Every
    method also takes ``timeout=`` to override it per call. Watch streams have no default
    deadline: they are meant to stay open.
    ``retry``: the :class:`RetryPolicy` of idempotent calls.
    ``token``: a bearer token (a JWT from ``tig token``, or a static token) for servers run with
    ``--auth``. Over TLS it is sent as call credentials; over plaintext as an
    ``authorization: Bearer`` header, since gRPC sends call credentials only on secure channels.
    ``metadata``: sent with every call.
    ``channel_options``: extra ``grpc`` channel arguments.
    ``interceptors``: client interceptors (sync ``grpc`` or ``grpc.aio`` ones, to match the client).
    """

    address: str = "127.0.0.1:50051"
    tls: TlsConfig | None = None
    timeout_s: float | None = 30.0
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    token: str | None = None
    metadata: tuple[tuple[str, str], ...] = ()
    channel_options: tuple[tuple[str, object], ...] = ()
    interceptors: Sequence[Interceptor] = ()

    def _channel_args(self) -> list[tuple[str, object]]:
        args: list[tuple[str, object]] = [
            # Streams stay open for a long time; keepalives notice a dead peer.
            ("grpc.keepalive_time_ms", 30_000),
            ("grpc.max_receive_message_length", 64 * 1024 * 1024),
            # Our own retry loop decides what is retried.
            ("grpc.enable_retries", 0),
        ]
        if self.tls is not None and self.tls.server_name:
            args.append(("grpc.ssl_target_name_override", self.tls.server_name))
        args.extend(self.channel_options)
        return args

    def call_metadata(self) -> tuple[tuple[str, str], ...] | None:
        """The metadata of each call: ``metadata``, plus the bearer token on plaintext."""
        metadata = self.metadata
        if self.token and self.tls is None:
            metadata = (*metadata, ("authorization", f"Bearer {self.token}"))
        return metadata or None

    def _credentials(self) -> grpc.ChannelCredentials:
        assert self.tls is not None
        credentials = self.tls.credentials()
        if self.token:
            credentials = grpc.composite_channel_credentials(
                credentials, grpc.access_token_call_credentials(self.token)
            )
        return credentials

    def sync_channel(self) -> grpc.Channel:
        args = self._channel_args()
        if self.tls is None:
            channel = grpc.insecure_channel(self.address, options=args)
        else:
            channel = grpc.secure_channel(self.address, self._credentials(), options=args)
        if self.interceptors:
            # One field serves both clients; grpc raises TypeError for an interceptor of the
            # other kind.
            channel = grpc.intercept_channel(channel, *cast("Sequence[SyncInterceptor]", self.interceptors))
        return channel

    def aio_channel(self) -> grpc.aio.Channel:
        args = self._channel_args()
        interceptors = list(cast("Sequence[grpc.aio.ClientInterceptor]", self.interceptors)) or None
        if self.tls is None:
            return grpc.aio.insecure_channel(self.address, options=args, interceptors=interceptors)
        return grpc.aio.secure_channel(
            self.address, self._credentials(), options=args, interceptors=interceptors
        )
