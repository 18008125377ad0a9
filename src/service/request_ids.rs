//! Request ids of writes (AIP-155): a client that lost the answer to a write
//! (a dropped connection, a reply lost after the commit) retries it with
//! the same `request_id` and gets the first answer again instead of an
//! ALREADY_EXISTS or FAILED_PRECONDITION, without the write happening twice.
//!
//! The log remembers, per id, a fingerprint of the request (the RPC and the
//! request's encoding without its id) and the encoded answer. Only answers
//! are remembered: a write that failed changed nothing (see
//! [`super::deadline::Caller`]), so its retry simply runs again. The log is
//! bounded: an id is remembered for `ttl` after its answer (10 minutes by
//! default, `--request-id-ttl-s`) or until `budget_bytes` of newer answers
//! push it out (64 MiB, `--request-id-cache-mb`), whichever comes first.
//!
//! A domain structure of plain bytes, with no proto type in it, so the
//! store can make it durable (a later issue) without knowing the API.

use super::status::ServiceError;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest request id, bytes: the one id rule's limit.
pub const MAX_REQUEST_ID_BYTES: usize = tig_core::map::MAX_ID_BYTES;

/// What each entry is charged beyond its id and answer.
const ENTRY_OVERHEAD_BYTES: usize = 96;

/// Checks a request id against the one id rule (`tig_core::map::validate_id`:
/// 1 to 128 bytes of UTF-8 without control characters). The message never
/// echoes the id: a retry loop sending a bad id should not see it back.
pub fn validate_request_id(id: &str) -> Result<(), ServiceError> {
    if tig_core::map::validate_id("request_id", id).is_err() {
        return Err(ServiceError::invalid(
            "request_id",
            format!("must be 1 to {MAX_REQUEST_ID_BYTES} bytes of UTF-8 without control characters"),
        ));
    }
    Ok(())
}

/// The request ids of one server.
pub struct RequestIds {
    ttl: Duration,
    budget_bytes: usize,
    inner: Mutex<Inner>,
}

#[derive(Default)]
struct Inner {
    entries: HashMap<String, Entry>,
    /// Ids with an answer, oldest answer first, with the serial of the
    /// entry they were pushed for.
    order: VecDeque<(String, u64)>,
    bytes: usize,
    next_serial: u64,
}

struct Entry {
    fingerprint: u64,
    serial: u64,
    /// `None` while the first request is in progress.
    answer: Option<(Arc<[u8]>, Instant)>,
}

/// What [`RequestIds::begin`] found.
pub enum Begin {
    /// The answer the first request with this id got.
    Replay(Arc<[u8]>),
    /// No request with this id yet: run it, then [`Ticket::finish`].
    Fresh(Ticket),
}

/// The right to answer one id. Dropped without [`Ticket::finish`] (the write
/// failed), it forgets the id, so a retry runs again.
pub struct Ticket {
    held: Option<(Arc<RequestIds>, String, u64)>,
}

impl RequestIds {
    /// Ids remembered for `ttl` within `budget_bytes` (0 turns replay off;
    /// ids are still checked).
    pub fn new(ttl: Duration, budget_bytes: usize) -> RequestIds {
        RequestIds { ttl, budget_bytes, inner: Mutex::new(Inner::default()) }
    }

    /// Looks `id` up for a request whose fingerprint is `fingerprint`. An
    /// empty id is no id: the request runs and nothing is remembered.
    pub fn begin(self: &Arc<Self>, id: &str, fingerprint: u64) -> Result<Begin, ServiceError> {
        if id.is_empty() {
            return Ok(Begin::Fresh(Ticket { held: None }));
        }
        validate_request_id(id)?;
        let mut inner = self.lock();
        inner.expire(Instant::now(), self.ttl);
        if let Some(e) = inner.entries.get(id) {
            if e.fingerprint != fingerprint {
                // Wrong whatever the server's state: the client reused an
                // id for another request (INVALID_ARGUMENT, not
                // FAILED_PRECONDITION, which tells clients to re-read and
                // retry, and that would not help).
                return Err(ServiceError::invalid(
                    "request_id",
                    "was already used for a different request; a new request needs a new id",
                ));
            }
            return match &e.answer {
                Some((answer, _)) => Ok(Begin::Replay(answer.clone())),
                None => Err(ServiceError::InProgress),
            };
        }
        let serial = inner.next_serial;
        inner.next_serial += 1;
        inner.entries.insert(id.to_string(), Entry { fingerprint, serial, answer: None });
        Ok(Begin::Fresh(Ticket { held: Some((self.clone(), id.to_string(), serial)) }))
    }

    /// Ids remembered and the bytes they are charged.
    pub fn usage(&self) -> (usize, usize) {
        let inner = self.lock();
        (inner.entries.len(), inner.bytes)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // No critical section leaves the table half-changed.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Inner {
    /// Drops answers older than `ttl`, and stale queue slots.
    fn expire(&mut self, now: Instant, ttl: Duration) {
        while let Some((id, serial)) = self.order.front() {
            match self.entries.get(id) {
                Some(e) if e.serial == *serial => match &e.answer {
                    Some((_, at)) if now.duration_since(*at) >= ttl => self.evict_front(),
                    _ => break,
                },
                _ => {
                    self.order.pop_front();
                }
            }
        }
    }

    fn evict_front(&mut self) {
        let Some((id, serial)) = self.order.pop_front() else { return };
        if self.entries.get(&id).is_some_and(|e| e.serial == serial) {
            if let Some(Entry { answer: Some((answer, _)), .. }) = self.entries.remove(&id) {
                self.bytes -= charge(&id, &answer);
            }
        }
    }
}

fn charge(id: &str, answer: &[u8]) -> usize {
    id.len() + answer.len() + ENTRY_OVERHEAD_BYTES
}

impl Ticket {
    /// Remembers `answer` as the answer to this id.
    pub fn finish(mut self, answer: Vec<u8>) {
        let Some((log, id, serial)) = self.held.take() else { return };
        let mut inner = log.lock();
        let size = charge(&id, &answer);
        if size > log.budget_bytes {
            inner.entries.remove(&id);
            return;
        }
        while inner.bytes + size > log.budget_bytes && !inner.order.is_empty() {
            inner.evict_front();
        }
        if let Some(e) = inner.entries.get_mut(&id).filter(|e| e.serial == serial) {
            e.answer = Some((answer.into(), Instant::now()));
            inner.bytes += size;
            inner.order.push_back((id, serial));
        }
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        if let Some((log, id, serial)) = self.held.take() {
            let mut inner = log.lock();
            if inner.entries.get(&id).is_some_and(|e| e.serial == serial && e.answer.is_none()) {
                inner.entries.remove(&id);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh(b: Result<Begin, ServiceError>) -> Ticket {
        match b {
            Ok(Begin::Fresh(t)) => t,
            Ok(Begin::Replay(_)) => panic!("expected a fresh id"),
            Err(e) => panic!("expected a fresh id: {e}"),
        }
    }

    fn replay(b: Result<Begin, ServiceError>) -> Vec<u8> {
        match b {
            Ok(Begin::Replay(a)) => a.to_vec(),
            Ok(Begin::Fresh(_)) => panic!("expected a replay"),
            Err(e) => panic!("expected a replay: {e}"),
        }
    }

    #[test]
    fn an_answered_id_replays_a_failed_one_runs_again_a_reused_one_is_refused() {
        let log = Arc::new(RequestIds::new(Duration::from_secs(600), 1 << 20));
        let t = fresh(log.begin("a", 1));
        assert_eq!(log.begin("a", 1).err(), Some(ServiceError::InProgress));
        t.finish(b"first".to_vec());
        assert_eq!(replay(log.begin("a", 1)), b"first");
        let other = log.begin("a", 2).err().unwrap();
        assert_eq!(other.code(), tonic::Code::InvalidArgument);
        assert!(other.to_string().starts_with("request_id:"), "{other}");
        // A failure forgets the id.
        drop(fresh(log.begin("b", 1)));
        fresh(log.begin("b", 1)).finish(b"second".to_vec());
        assert_eq!(replay(log.begin("b", 1)), b"second");
        // No id: nothing remembered.
        fresh(log.begin("", 1)).finish(b"x".to_vec());
        assert_eq!(log.usage().0, 2);
    }

    #[test]
    fn ids_are_checked() {
        let log = Arc::new(RequestIds::new(Duration::from_secs(1), 1 << 20));
        for bad in ["x".repeat(129), "a\nb".to_string(), "\u{7f}".to_string()] {
            let e = log.begin(&bad, 1).err().expect("refused");
            assert_eq!(e.code(), tonic::Code::InvalidArgument);
            assert!(!e.to_string().contains(&bad), "the message does not echo the id: {e}");
        }
        assert!(log.begin(&"é".repeat(64), 1).is_ok(), "128 bytes of UTF-8");
    }

    #[test]
    fn memory_and_time_are_bounded() {
        let one = charge("id-0", &[0; 100]);
        let log = Arc::new(RequestIds::new(Duration::from_secs(600), 3 * one));
        for i in 0..5 {
            fresh(log.begin(&format!("id-{i}"), 1)).finish(vec![0; 100]);
        }
        assert_eq!(log.usage(), (3, 3 * one), "the oldest answers made room");
        assert!(matches!(log.begin("id-0", 1), Ok(Begin::Fresh(_))), "id-0 was forgotten");
        assert_eq!(replay(log.begin("id-4", 1)), vec![0; 100]);
        // An answer bigger than the whole budget is not kept.
        fresh(log.begin("huge", 1)).finish(vec![0; 10 * one]);
        assert!(matches!(log.begin("huge", 1), Ok(Begin::Fresh(_))));

        let log = Arc::new(RequestIds::new(Duration::ZERO, 1 << 20));
        fresh(log.begin("old", 1)).finish(b"x".to_vec());
        assert!(matches!(log.begin("old", 1), Ok(Begin::Fresh(_))), "expired after the ttl");
    }
}
