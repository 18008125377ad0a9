//! Client deadlines and cancellation, turned into the planner's [`Budget`]
//! terms.
//!
//! A client's `grpc-timeout` header (gRPC over HTTP/2: an integer of at most
//! 8 digits and a unit, `H M S m u n`) becomes the planner's deadline, capped
//! by the server's request timeout. The planner stops a little before the
//! transport's own timer would cancel the handler, so the client gets
//! DEADLINE_EXCEEDED from the planner, not a bare cancellation.
//!
//! [`Budget`]: tig_core::planner::Budget

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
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

/// The instant planning must stop for a request that arrived at `started`.
pub fn request_deadline(metadata: &MetadataMap, started: Instant, server_timeout: Duration) -> Instant {
    let client = metadata.get("grpc-timeout").and_then(|v| v.to_str().ok()).and_then(parse_grpc_timeout);
    let timeout = client.map_or(server_timeout, |c| c.min(server_timeout));
    // Leave time for the answer to reach the client before its own timer
    // (which started before the request was sent) fires.
    let slack = (timeout / 5).min(Duration::from_millis(100));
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
    }

    #[test]
    fn dropping_the_guard_sets_the_flag() {
        let guard = CancelOnDrop::new();
        let flag = guard.flag();
        assert!(!flag.load(Ordering::Relaxed));
        drop(guard);
        assert!(flag.load(Ordering::Relaxed));
    }
}
