"""What a resuming watch decides, apart from how it reads: which events to hand on, where to
resume, and how long to wait before opening the stream again. One state machine, used by the
blocking :class:`~tig_client.client.ResumingEventStream` and the asyncio
:class:`~tig_client.aio.AsyncResumingEventStream`, so the two cannot drift."""

from __future__ import annotations

import time

import grpc

from .errors import TigError
from .options import ReconnectPolicy
from .types import EventKind, FlightEvent


class ResumeState:
    """A resuming watch's position and its current outage (see ``ResumingEventStream``)."""

    def __init__(self, policy: ReconnectPolicy, after_seq: int | None) -> None:
        self.policy = policy
        #: The ``seq`` of the last event handled that was not a SNAPSHOT or RESYNC: where a
        #: reconnect resumes (``None``: watch afresh).
        self.last_seq: int | None = after_seq
        #: How many times the stream was opened again after a break.
        self.reconnects = 0
        self._snapshot_seq: dict[str, int] = {}
        self._attempt = 0
        self._outage_since: float | None = None
        self._fresh = False

    def on_event(self, event: FlightEvent) -> list[FlightEvent]:
        """The events to hand on for ``event`` read from the stream (none: a SNAPSHOT covers it).
        The first event of a fresh watch after a break comes after a RESYNC of our own, so a
        consumer knows its state is replaced."""
        self._attempt, self._outage_since = 0, None
        out = []
        if self._fresh:
            self._fresh = False
            out.append(FlightEvent(EventKind.RESYNC, "", event.map_id, 0, event.map_version, event.state))
        if self._handled(event):
            out.append(event)
        return out

    def _handled(self, event: FlightEvent) -> bool:
        """Notes ``event``'s number; false when a SNAPSHOT already covers it."""
        if event.kind == EventKind.RESYNC:
            self.last_seq = None
            self._snapshot_seq.clear()
            return True
        if event.kind == EventKind.SNAPSHOT:
            self._snapshot_seq[event.flight_id] = event.seq
            return True
        self.last_seq = event.seq if self.last_seq is None else max(self.last_seq, event.seq)
        return not (event.flight_id and event.seq <= self._snapshot_seq.get(event.flight_id, 0))

    def on_error(self, err: TigError, cause: grpc.RpcError) -> float:
        """The seconds to wait before opening the stream again after ``err``; raises ``err``
        when the policy does not reconnect on it or its attempts or time are used up."""
        if err.code == grpc.StatusCode.OUT_OF_RANGE and self.last_seq is not None:
            self.last_seq = None
            return 0.0
        if err.code not in self.policy.reconnect_on:
            raise err from cause
        now = time.monotonic()
        if self._outage_since is None:
            self._outage_since = now
        self._attempt += 1
        wait = self.policy.backoff_s(self._attempt)
        timeout = self.policy.timeout_s
        if self._attempt > self.policy.max_attempts or (
            timeout is not None and now + wait - self._outage_since > timeout
        ):
            raise err from cause
        return wait

    def reopen(self) -> int | None:
        """Counts a reconnect; the ``after_seq`` to open the stream with."""
        self._fresh = self.last_seq is None
        self._snapshot_seq.clear()
        self.reconnects += 1
        return self.last_seq
