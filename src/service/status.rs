//! The service's errors and the one place they become gRPC status codes.
//!
//! Every failure a handler can meet is a [`ServiceError`]; [`to_status`] maps
//! it, and the core errors it wraps, with exhaustive matches (no `_` arm), so
//! a new core error variant cannot reach a client without a decision about
//! its code. The codes follow the `tonic::Status` constructor docs:
//! INVALID_ARGUMENT for input that is wrong whatever the state, NOT_FOUND for
//! a missing resource, FAILED_PRECONDITION for input the current state
//! rejects (a start inside an obstacle, a stale `expected_version`: the API's
//! spec names that one; re-read and retry), RESOURCE_EXHAUSTED for a
//! configured limit.
//!
//! A stale `expected_version` also carries the trailer
//! `tig-error-reason: VERSION_MISMATCH` ([`REASON_KEY`]), so a client can
//! tell it from the other FAILED_PRECONDITIONs without parsing the message.

use super::storage::StorageError;
use std::sync::atomic::{AtomicUsize, Ordering};
use tig_core::dynamic::FlightError;
use tig_core::map::MapError;
use tig_core::pipeline::PlanFailure;
use tig_core::planner::NoPathReason;
use tonic::{Code, Status};

/// What kind of limit a request ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    Maps,
    ObstaclesPerMap,
    Flights,
    Watchers,
    MessageBytes,
    /// PlannerService requests in progress at once.
    Requests,
}

impl Limit {
    /// The `tig serve` flag that sets the limit.
    pub fn flag(self) -> &'static str {
        match self {
            Limit::Maps => "--max-maps",
            Limit::ObstaclesPerMap => "--max-obstacles",
            Limit::Flights => "--max-flights",
            Limit::Watchers => "--max-watchers",
            Limit::MessageBytes => "--max-message-bytes",
            Limit::Requests => "--concurrency-limit",
        }
    }

    /// Takes one unit of `counter` if it is under `max`, or says that this
    /// limit is reached.
    pub fn reserve(self, counter: &AtomicUsize, max: usize) -> Result<(), ServiceError> {
        counter
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n < max).then_some(n + 1))
            .map(drop)
            .map_err(|_| ServiceError::LimitReached { limit: self, max })
    }

    fn what(self) -> &'static str {
        match self {
            Limit::Maps => "maps",
            Limit::ObstaclesPerMap => "obstacles per map",
            Limit::Flights => "active flights",
            Limit::Watchers => "watch streams",
            Limit::MessageBytes => "bytes per message",
            Limit::Requests => "requests in progress",
        }
    }
}

/// A per-tenant quota (`super::quota`): what a tenant may hold or do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quota {
    Maps,
    ObstaclesPerMap,
    Flights,
    Watchers,
    /// PlanPath computations one tenant runs at once.
    PlanSlots,
}

impl Quota {
    /// The `tig serve` flag that sets the default.
    pub fn flag(self) -> &'static str {
        match self {
            Quota::Maps => "--quota-maps",
            Quota::ObstaclesPerMap => "--quota-obstacles",
            Quota::Flights => "--quota-flights",
            Quota::Watchers => "--quota-watchers",
            Quota::PlanSlots => "--quota-plan-slots",
        }
    }

    /// The key of the quota in the quota file.
    pub fn key(self) -> &'static str {
        match self {
            Quota::Maps => "maps",
            Quota::ObstaclesPerMap => "obstacles",
            Quota::Flights => "flights",
            Quota::Watchers => "watchers",
            Quota::PlanSlots => "plan_slots",
        }
    }

    fn what(self) -> &'static str {
        match self {
            Quota::Maps => "maps",
            Quota::ObstaclesPerMap => "obstacles per map",
            Quota::Flights => "active flights",
            Quota::Watchers => "watch streams",
            Quota::PlanSlots => "plans at once",
        }
    }
}

/// Why a request failed. A failed request changes nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServiceError {
    /// A field is missing or malformed; `field` is its path in the request.
    #[error("{field}: {message}")]
    InvalidArgument { field: String, message: String },
    /// The map, its geometry or a query on it is invalid.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A flight refused an update.
    #[error(transparent)]
    Flight(#[from] FlightError),
    /// `kind` (map, flight, obstacle, map version) `id` does not exist. Ids
    /// are checked by [`tig_core::map::validate_id`] before any lookup, so
    /// the message stays short.
    #[error("{kind} {id} not found")]
    NotFound { kind: &'static str, id: String },
    /// An id given for a new map, flight or obstacle is taken.
    #[error("{kind} {id} already exists")]
    AlreadyExists { kind: &'static str, id: String },
    /// `expected_version` is stale.
    #[error(
        "expected_version: map {map_id} is at version {actual}, not the expected {expected}: \
         re-read the map and retry"
    )]
    VersionMismatch { map_id: String, expected: u64, actual: u64 },
    /// The request is valid but the resource's state rejects it.
    #[error("{0}")]
    FailedPrecondition(String),
    /// A configured limit would be exceeded.
    #[error("limit of {max} {} reached (raise it with {})", .limit.what(), .limit.flag())]
    LimitReached { limit: Limit, max: usize },
    /// A tenant's count quota would be exceeded.
    #[error(
        "tenant {tenant}: quota of {limit} {} reached (set by {}, or `{}` in the quota file)",
        .quota.what(), .quota.flag(), .quota.key()
    )]
    QuotaExceeded { tenant: String, quota: Quota, limit: usize },
    /// A tenant sent PlanPath faster than its rate quota; a token is free
    /// again after `retry_after_ms` (also in the [`RETRY_AFTER_KEY`] trailer).
    #[error(
        "tenant {tenant}: PlanPath rate quota of {per_s}/s (burst {burst}) reached: retry in \
         {retry_after_ms} ms (set by --quota-plans-per-s and --quota-plan-burst, or `plans_per_s` and \
         `plan_burst` in the quota file)"
    )]
    RateLimited { tenant: String, per_s: f64, burst: u32, retry_after_ms: u64 },
    /// The answer would be larger than the message limit. It is refused
    /// whole: a truncated path would not reach the goal.
    #[error(
        "the answer would be {bytes} bytes, over the limit of {max} bytes per message (raise it with \
         --max-message-bytes, or ask for less: a coarser sample_spacing_m, sample_lines off, another planner)"
    )]
    ResponseTooLarge { bytes: usize, max: usize },
    /// The planner returned a path that failed verification: a bug, reported
    /// rather than handed out.
    #[error(transparent)]
    Plan(PlanFailure),
    /// Planning ran out of the request's deadline.
    #[error("planning did not finish within the request deadline")]
    DeadlineExceeded,
    /// The client went away or the server is shutting down.
    #[error("the request was cancelled")]
    Cancelled,
    /// A write was not committed because its caller gave up first: its
    /// deadline passed (`deadline`) or it went away. Nothing changed.
    #[error("{}: nothing was changed", not_committed(.deadline))]
    NotCommitted { deadline: bool },
    /// A request with the same `request_id` is still being answered.
    #[error("request_id: the first request with this id is still in progress; retry shortly")]
    InProgress,
    /// A position past the end of what exists (`after_seq` beyond a map's
    /// last event); `field` is its path in the request.
    #[error("{field}: {message}")]
    OutOfRange { field: &'static str, message: String },
    /// No valid bearer token. The message says no more (RFC 6750): which
    /// check failed is logged at debug by `auth`.
    #[error("a valid bearer token is required")]
    Unauthenticated,
    /// The token is valid but lacks the scope `rpc` needs.
    #[error("{rpc} needs the scope {scope}")]
    PermissionDenied { rpc: &'static str, scope: String },
    /// The server is shutting down.
    #[error("the server is shutting down: retry later or on another server")]
    ShuttingDown,
    /// The store could not write (or read) what the request needs; nothing
    /// the request asked for changed.
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// A blocking task failed (panicked): a bug.
    #[error("internal error: {0}")]
    Internal(String),
}

impl ServiceError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        ServiceError::InvalidArgument { field: field.into(), message: message.into() }
    }

    pub fn not_found(kind: &'static str, id: impl Into<String>) -> Self {
        ServiceError::NotFound { kind, id: id.into() }
    }

    /// The gRPC code of this error.
    pub fn code(&self) -> Code {
        match self {
            ServiceError::InvalidArgument { .. } => Code::InvalidArgument,
            ServiceError::Map(e) => map_error_code(e),
            ServiceError::Flight(e) => match e {
                FlightError::Map(e) => map_error_code(e),
                FlightError::UnknownObstacle(_) => Code::NotFound,
                FlightError::NoInitialPath(reason) => no_path_code(reason),
            },
            ServiceError::NotFound { .. } => Code::NotFound,
            ServiceError::AlreadyExists { .. } => Code::AlreadyExists,
            ServiceError::VersionMismatch { .. } => Code::FailedPrecondition,
            ServiceError::FailedPrecondition(_) => Code::FailedPrecondition,
            ServiceError::LimitReached { .. } => Code::ResourceExhausted,
            ServiceError::ResponseTooLarge { .. } => Code::ResourceExhausted,
            ServiceError::QuotaExceeded { .. } => Code::ResourceExhausted,
            ServiceError::RateLimited { .. } => Code::ResourceExhausted,
            ServiceError::Plan(e) => match e {
                PlanFailure::NoPath(no) => no_path_code(&no.reason),
                PlanFailure::Rejected { .. } => Code::Internal,
            },
            ServiceError::DeadlineExceeded => Code::DeadlineExceeded,
            ServiceError::Cancelled => Code::Cancelled,
            ServiceError::NotCommitted { deadline: true } => Code::DeadlineExceeded,
            ServiceError::NotCommitted { deadline: false } => Code::Cancelled,
            // gRPC's code for a concurrency conflict the client retries.
            ServiceError::InProgress => Code::Aborted,
            // gRPC's code for "past the end": the client seeks too far.
            ServiceError::OutOfRange { .. } => Code::OutOfRange,
            ServiceError::ShuttingDown => Code::Unavailable,
            ServiceError::Storage(e) => match e {
                StorageError::Full(_) => Code::ResourceExhausted,
                StorageError::Conflict(_) => Code::Aborted,
                StorageError::Corrupt { .. } => Code::DataLoss,
                StorageError::Unavailable(_) | StorageError::Locked(_) | StorageError::Schema { .. } => {
                    Code::Unavailable
                }
            },
            ServiceError::Internal(_) => Code::Internal,
            ServiceError::Unauthenticated => Code::Unauthenticated,
            ServiceError::PermissionDenied { .. } => Code::PermissionDenied,
        }
    }
}

fn not_committed(deadline: impl std::borrow::Borrow<bool>) -> &'static str {
    if *deadline.borrow() {
        "the write could not commit within the request deadline"
    } else {
        "the request was cancelled before the write committed"
    }
}

/// Invalid numbers and shapes are the caller's mistake whatever the state;
/// an endpoint inside an obstacle is valid input the map rejects.
fn map_error_code(e: &MapError) -> Code {
    match e {
        MapError::Malformed(_)
        | MapError::NotFinite { .. }
        | MapError::EmptyBounds
        | MapError::BoundsTooSmall { .. }
        | MapError::OutOfRange { .. }
        | MapError::InvalidId { .. }
        | MapError::NegativeMargin(_)
        | MapError::NonPositiveAxis { .. }
        | MapError::OutsideBounds { .. }
        | MapError::DuplicateId(_) => Code::InvalidArgument,
        MapError::InsideObstacle { .. } => Code::FailedPrecondition,
    }
}

/// Where "no path" is an error (a flight cannot start without one), the
/// budget-related reasons keep their own codes.
fn no_path_code(reason: &NoPathReason) -> Code {
    match reason {
        NoPathReason::Separated { .. }
        | NoPathReason::GoalCovered { .. }
        | NoPathReason::SearchExhausted
        | NoPathReason::ExpansionLimit { .. }
        | NoPathReason::GridTooLarge { .. }
        | NoPathReason::LocalMinimum { .. }
        | NoPathReason::SamplesExhausted { .. }
        | NoPathReason::Infeasible(_) => Code::FailedPrecondition,
        NoPathReason::DeadlineExceeded => Code::DeadlineExceeded,
        NoPathReason::Cancelled => Code::Cancelled,
    }
}

/// The trailer naming the reason of an error whose code alone is ambiguous.
pub const REASON_KEY: &str = "tig-error-reason";

/// [`REASON_KEY`]'s value for a stale `expected_version`.
pub const VERSION_MISMATCH: &str = "VERSION_MISMATCH";

/// The trailer of a rate-limited request: milliseconds until the request
/// would be admitted (an integer, rounded up).
pub const RETRY_AFTER_KEY: &str = "tig-retry-after-ms";

/// The status a client sees for `e`.
pub fn to_status(e: ServiceError) -> Status {
    let stale = matches!(e, ServiceError::VersionMismatch { .. });
    let retry_after = match &e {
        ServiceError::RateLimited { retry_after_ms, .. } => Some(*retry_after_ms),
        _ => None,
    };
    let mut status = Status::new(e.code(), e.to_string());
    if stale {
        status
            .metadata_mut()
            .insert(REASON_KEY, tonic::metadata::MetadataValue::from_static(VERSION_MISMATCH));
    }
    if let Some(ms) = retry_after {
        status.metadata_mut().insert(RETRY_AFTER_KEY, ms.into());
    }
    status
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Status {
        to_status(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::map::ObstacleId;

    #[test]
    fn codes_follow_the_grpc_conventions() {
        let inside = MapError::InsideObstacle { which: "start", x: 1.0, y: 2.0, id: ObstacleId::Int(3) };
        assert_eq!(ServiceError::Map(inside.clone()).code(), Code::FailedPrecondition);
        assert_eq!(ServiceError::Flight(FlightError::Map(inside)).code(), Code::FailedPrecondition);
        assert_eq!(ServiceError::Map(MapError::EmptyBounds).code(), Code::InvalidArgument);
        let stale = ServiceError::VersionMismatch { map_id: "m".into(), expected: 1, actual: 2 };
        assert_eq!(stale.code(), Code::FailedPrecondition);
        let status = to_status(stale);
        assert_eq!(
            status.message(),
            "expected_version: map m is at version 2, not the expected 1: re-read the map and retry"
        );
        assert_eq!(status.metadata().get(REASON_KEY).unwrap(), VERSION_MISMATCH);
        let other = to_status(ServiceError::FailedPrecondition("no initial path".into()));
        assert!(other.metadata().get(REASON_KEY).is_none(), "only the ambiguous code gets a reason");
        let limit = ServiceError::LimitReached { limit: Limit::Maps, max: 3 };
        assert_eq!(to_status(limit).message(), "limit of 3 maps reached (raise it with --max-maps)");
        let big = to_status(ServiceError::ResponseTooLarge { bytes: 5_000_000, max: 4_194_304 });
        assert_eq!(big.code(), Code::ResourceExhausted);
        assert!(big
            .message()
            .starts_with("the answer would be 5000000 bytes, over the limit of 4194304 bytes"));
        assert!(big.message().contains("--max-message-bytes"));
    }
}
