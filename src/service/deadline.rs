//! Client deadlines and cancellation, turned into the planner's [`Budget`]
//! terms, and into the commit rule of writes ([`Caller`], [`CommitGate`]).
//!
//! A client's `grpc-timeout` header (gRPC over HTTP/2: an integer of at most
//! 8 digits and a unit, `H M S m u n`) becomes the planner's deadline, capped
//! by the server's request timeout. The planner stops a little before the
//! transport's own timer would cancel the handler, so the client gets
//! DEADLINE_EXCEEDED from the planner, not a bare cancellation.
//!
//! [`Budget`]: tig_core::planner::Budget

use super::status::ServiceError;
use super::storage::Write;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_core::planner::Budget;
use tonic::metadata::MetadataMap;

/// Parses a `grpc-timeout` value.
pub fn parse_grpc_timeout(value: &str) -> Option<Duration> {
    let (digits, unit) = value.split_at(value.len().checked_sub(1)?);
    if digits.is_empty() || digits.len() > 8 || !digits.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let n: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n * 3600),
        "M" => Duration::from_secs(n * 60),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

/// When a request reached the server's own layers, before its body was
/// read: a request extension, so a deadline counts the time a large body
/// took to arrive and decode, as the transport's own `grpc-timeout` timer
/// does.
#[derive(Debug, Clone, Copy)]
pub struct Arrived(pub Instant);

/// The instant planning must stop for a request that arrived at `started`.
pub fn request_deadline(metadata: &MetadataMap, started: Instant, server_timeout: Duration) -> Instant {
    let client = metadata.get("grpc-timeout").and_then(|v| v.to_str().ok()).and_then(parse_grpc_timeout);
    let timeout = client.map_or(server_timeout, |c| c.min(server_timeout));
    // Leave time for the answer to reach the client before its own timer
    // (which started before the request was sent) fires, and to beat the
    // transport's timer, which would answer a bare CANCELLED: at least two
    // ticks of tokio's 1 ms timer wheel.
    let slack = (timeout / 5).clamp(Duration::from_millis(2), Duration::from_millis(100));
    started + timeout.saturating_sub(slack)
}

/// A cancel flag that is set when the request's handler is dropped: when
/// the client goes away (or its deadline passes) the transport drops the
/// handler's future, and a plan still running on the blocking pool sees the
/// flag and stops.
pub struct CancelOnDrop(Arc<AtomicBool>);

impl CancelOnDrop {
    #[allow(clippy::new_without_default)]
    pub fn new() -> CancelOnDrop {
        CancelOnDrop(Arc::new(AtomicBool::new(false)))
    }

    pub fn flag(&self) -> Arc<AtomicBool> {
        self.0.clone()
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// A write's fate, decided once: it commits, or its caller gives up first.
const RUNNING: u8 = 0;
const COMMITTED: u8 = 1;
const TIMED_OUT: u8 = 2;
const GONE: u8 = 3;

/// The handler's side of one write. A write commits only while its caller
/// still waits for the answer: once the deadline has passed, or the handler
/// was dropped (the client went away, or the transport's own timer fired),
/// the write's [`CommitGate`] refuses to commit, so a client that was told
/// DEADLINE_EXCEEDED or CANCELLED can rely on nothing having changed.
///
/// Giving up and committing race for one atomic state, so exactly one of
/// them wins: a handler that times out after the commit has won waits for
/// the (then immediate) answer instead of reporting a failure.
pub struct Caller {
    state: Arc<AtomicU8>,
    deadline: Instant,
    /// Set when the caller gives up before the commit: the cancel flag of
    /// the write's costly steps ([`CommitGate::budget`]).
    gave_up: Arc<AtomicBool>,
}

impl Caller {
    pub fn new(deadline: Instant) -> Caller {
        Caller {
            state: Arc::new(AtomicU8::new(RUNNING)),
            deadline,
            gave_up: Arc::new(AtomicBool::new(false)),
        }
    }

    pub fn deadline(&self) -> Instant {
        self.deadline
    }

    /// The gate the write checks at its commit point.
    pub fn gate(&self) -> CommitGate {
        CommitGate {
            state: Some(self.state.clone()),
            deadline: Some(self.deadline),
            gave_up: Some(self.gave_up.clone()),
            request: None,
        }
    }

    /// Gives up because the deadline passed. True when the write had not
    /// committed (it never will now); false when it already has, and its
    /// answer must be awaited.
    pub fn time_out(&self) -> bool {
        let gave_up =
            match self.state.compare_exchange(RUNNING, TIMED_OUT, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => true,
                Err(now) => now != COMMITTED,
            };
        if gave_up {
            self.gave_up.store(true, Ordering::Relaxed);
        }
        gave_up
    }
}

impl Drop for Caller {
    fn drop(&mut self) {
        // No effect once committed.
        if self.state.compare_exchange(RUNNING, GONE, Ordering::AcqRel, Ordering::Acquire).is_ok() {
            self.gave_up.store(true, Ordering::Relaxed);
        }
    }
}

/// The write's side of a [`Caller`]: checked inside the writer's critical
/// section right before the write is published.
#[derive(Clone, Debug)]
pub struct CommitGate {
    state: Option<Arc<AtomicU8>>,
    deadline: Option<Instant>,
    /// The write's `request_id`, whose record goes into the store in the
    /// same transaction as the write ([`CommitGate::record`]).
    request: Option<Arc<RequestKey>>,
    /// Set once the caller gave up: the cancel flag of [`CommitGate::budget`].
    gave_up: Option<Arc<AtomicBool>>,
}

/// A write's `request_id` and what a retry must match.
#[derive(Debug)]
pub struct RequestKey {
    pub id: String,
    pub fingerprint: u64,
    /// When the request arrived, Unix milliseconds (the log's time to live
    /// counts from it after a restart).
    pub at_unix_ms: u64,
    /// The answer recorded with the write ([`CommitGate::record`]), so the
    /// answer given can skip a second save when it is the same.
    pub recorded: std::sync::OnceLock<Vec<u8>>,
}

impl CommitGate {
    /// A gate that always opens: for writes no client waits on (tests, and
    /// steps of a write whose gate was already passed).
    pub fn open() -> CommitGate {
        CommitGate { state: None, deadline: None, gave_up: None, request: None }
    }

    /// The same gate, answering for the write sent with `request`.
    pub fn with_request(mut self, request: Option<Arc<RequestKey>>) -> CommitGate {
        self.request = request;
        self
    }

    /// The same gate without the request id: for a first part of a write
    /// whose last part records it.
    pub fn without_request(&self) -> CommitGate {
        CommitGate { request: None, ..self.clone() }
    }

    /// Adds the write's `request_id` record to `write`, with its answer as
    /// `answer` encodes it from what the write made: in the write's own
    /// transaction, so a server that dies after the commit and before the
    /// answer leaves still has the answer for the retry. `answer` runs only
    /// for a write sent with an id, inside the writer's critical section.
    pub fn record(&self, write: &mut Write, answer: impl FnOnce() -> Vec<u8>) {
        if let Some(r) = &self.request {
            let bytes = answer();
            write.request(&r.id, r.fingerprint, r.at_unix_ms, Some(&bytes));
            // Recorded once per write: a write whose commit fails is
            // answered with its error and never finished.
            let _ = r.recorded.set(bytes);
        }
    }

    /// `base` bounded by the caller as well: its deadline is the earlier of
    /// the two, and its cancel flag is set once the caller gives up (the
    /// deadline passed, or the client went away). So the costly steps of a
    /// write before its commit point, whose result could not be published
    /// any more, stop within about a millisecond instead of running to the
    /// gate. `base`'s own cancel flag is replaced: nothing else can cancel
    /// a write that has not committed.
    pub fn budget(&self, base: &Budget) -> Budget {
        let deadline = match (base.deadline, self.deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        Budget { deadline, cancel: self.gave_up.clone().or_else(|| base.cancel.clone()), ..base.clone() }
    }

    /// Commits: Ok when the caller still waits (and from then on, for
    /// every later step of the same write); otherwise the error the caller
    /// was or will be given, and the write must change nothing.
    pub fn commit(&self) -> Result<(), ServiceError> {
        let Some(state) = &self.state else { return Ok(()) };
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            let _ = state.compare_exchange(RUNNING, TIMED_OUT, Ordering::AcqRel, Ordering::Acquire);
        }
        match state.compare_exchange(RUNNING, COMMITTED, Ordering::AcqRel, Ordering::Acquire) {
            Ok(_) | Err(COMMITTED) => Ok(()),
            Err(TIMED_OUT) => Err(ServiceError::NotCommitted { deadline: true }),
            Err(_) => Err(ServiceError::NotCommitted { deadline: false }),
        }
    }

    /// Whether the write could still commit: checked before costly work
    /// whose result could not be published anyway.
    pub fn check(&self) -> Result<(), ServiceError> {
        let Some(state) = &self.state else { return Ok(()) };
        let late = self.deadline.is_some_and(|d| Instant::now() >= d);
        match state.load(Ordering::Acquire) {
            RUNNING if late => Err(ServiceError::NotCommitted { deadline: true }),
            RUNNING | COMMITTED => Ok(()),
            TIMED_OUT => Err(ServiceError::NotCommitted { deadline: true }),
            _ => Err(ServiceError::NotCommitted { deadline: false }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grpc_timeout_units() {
        assert_eq!(parse_grpc_timeout("5S"), Some(Duration::from_secs(5)));
        assert_eq!(parse_grpc_timeout("250m"), Some(Duration::from_millis(250)));
        assert_eq!(parse_grpc_timeout("99999999u"), Some(Duration::from_micros(99_999_999)));
        assert_eq!(parse_grpc_timeout("2H"), Some(Duration::from_secs(7200)));
        assert_eq!(parse_grpc_timeout("123456789S"), None);
        assert_eq!(parse_grpc_timeout("S"), None);
        assert_eq!(parse_grpc_timeout(""), None);
        assert_eq!(parse_grpc_timeout("1x"), None);
        assert_eq!(parse_grpc_timeout("-1S"), None);
    }

    #[test]
    fn the_earlier_of_client_and_server_timeouts_wins() {
        let t = Instant::now();
        let mut md = MetadataMap::new();
        assert_eq!(request_deadline(&md, t, Duration::from_secs(1)), t + Duration::from_millis(900));
        md.insert("grpc-timeout", "100m".parse().unwrap());
        assert_eq!(request_deadline(&md, t, Duration::from_secs(1)), t + Duration::from_millis(80));
        md.insert("grpc-timeout", "100S".parse().unwrap());
        assert_eq!(request_deadline(&md, t, Duration::from_secs(1)), t + Duration::from_millis(900));
        md.insert("grpc-timeout", "5m".parse().unwrap());
        assert_eq!(request_deadline(&md, t, Duration::from_secs(1)), t + Duration::from_millis(3));
        md.insert("grpc-timeout", "1m".parse().unwrap());
        assert_eq!(request_deadline(&md, t, Duration::from_secs(1)), t, "already due");
    }

    #[test]
    fn dropping_the_guard_sets_the_flag() {
        let guard = CancelOnDrop::new();
        let flag = guard.flag();
        assert!(!flag.load(Ordering::Relaxed));
        drop(guard);
        assert!(flag.load(Ordering::Relaxed));
    }

    #[test]
    fn a_write_commits_or_its_caller_gives_up_never_both() {
        let far = Instant::now() + Duration::from_secs(60);
        // Committed first: a later time-out must wait for the answer.
        let caller = Caller::new(far);
        let gate = caller.gate();
        assert_eq!(gate.commit(), Ok(()));
        assert_eq!(gate.commit(), Ok(()), "later steps of the same write pass");
        assert!(!caller.time_out());
        drop(caller);
        assert_eq!(gate.commit(), Ok(()));
        // Timed out first: the commit is refused.
        let caller = Caller::new(far);
        let gate = caller.gate();
        assert!(caller.time_out());
        assert_eq!(gate.check(), Err(ServiceError::NotCommitted { deadline: true }));
        assert_eq!(gate.commit(), Err(ServiceError::NotCommitted { deadline: true }));
        // The caller went away.
        let gate = Caller::new(far).gate();
        assert_eq!(gate.commit(), Err(ServiceError::NotCommitted { deadline: false }));
        // The deadline passed, noticed by the gate itself.
        let caller = Caller::new(Instant::now());
        assert_eq!(caller.gate().commit(), Err(ServiceError::NotCommitted { deadline: true }));
        assert!(caller.time_out());
        assert_eq!(CommitGate::open().commit(), Ok(()));
    }

    #[test]
    fn a_writes_budget_stops_when_its_caller_gives_up_and_not_after_a_commit() {
        let far = Instant::now() + Duration::from_secs(60);
        let base = Budget { max_expansions: 7, ..Budget::default() };
        let caller = Caller::new(far);
        let budget = caller.gate().budget(&base);
        assert_eq!((budget.max_expansions, budget.deadline), (7, Some(far)));
        assert_eq!(budget.interrupted(), None);
        drop(caller);
        assert_eq!(
            budget.interrupted(),
            Some(tig_core::planner::NoPathReason::Cancelled),
            "the client went away"
        );
        let caller = Caller::new(far);
        let budget = caller.gate().budget(&base);
        assert!(caller.time_out());
        assert_eq!(
            budget.interrupted(),
            Some(tig_core::planner::NoPathReason::Cancelled),
            "the deadline passed"
        );
        // Once committed, a caller going away cancels nothing.
        let caller = Caller::new(far);
        let gate = caller.gate();
        gate.commit().unwrap();
        drop(caller);
        assert_eq!(gate.budget(&base).interrupted(), None);
        // The earlier deadline wins; an open gate keeps the base budget.
        let soon = Instant::now() + Duration::from_secs(1);
        let caller = Caller::new(far);
        assert_eq!(
            caller.gate().budget(&Budget { deadline: Some(soon), ..base.clone() }).deadline,
            Some(soon)
        );
        assert_eq!(CommitGate::open().budget(&base).deadline, None);
    }
}
