//! Request ids of writes (AIP-155): a client that lost the answer to a write
//! (a dropped connection, a reply lost after the commit) retries it with
//! the same `request_id` and gets the first answer again instead of an
//! ALREADY_EXISTS or FAILED_PRECONDITION, without the write happening twice.
//!
//! Ids are per tenant: the log is keyed by `(tenant, id)`, so another
//! tenant's use of an id is a fresh request, never a replay of this
//! tenant's answer nor a refusal that would tell the id is in use.
//!
//! The log remembers, per id, a fingerprint of the request (the RPC and the
//! request's encoding without its id) and the encoded answer. Only answers
//! are remembered: a write that failed changed nothing (see
//! [`super::deadline::Caller`]), so its retry simply runs again. The log is
//! bounded: an id is remembered for `ttl` after its answer (10 minutes by
//! default, `--request-id-ttl-s`) or until `budget_bytes` of newer answers
//! push it out (64 MiB, `--request-id-cache-mb`), whichever comes first.
//!
//! A domain structure of plain bytes, with no proto type in it, kept in the
//! store too: the id's record (its fingerprint and the answer, encoded from
//! what the write made at its commit point) is written in the same
//! transaction as the write it answers ([`super::deadline::CommitGate::record`]).
//! So after a crash a retry never applies a write twice, and a server that
//! died after the commit and before the answer left answers the retry with
//! that answer. When the answer finally given differs from the recorded one
//! (a flight that was replanned after its start committed, a flight count
//! that changed meanwhile), it is saved again in a transaction of its own
//! before it leaves; a crash between the two leaves the recorded answer,
//! which tells what the write did as of its commit. Records of older builds
//! may lack the answer: their retry is told the write was applied and its
//! answer lost (FAILED_PRECONDITION: read the state instead).
//! Fingerprints are [`fingerprint`] (64-bit FNV-1a), fixed because they are
//! stored: a hash that changed between builds would refuse every retry after
//! an upgrade.

use super::deadline::RequestKey;
use super::status::ServiceError;
use super::storage::{LoadedRequest, Storage, Write};
use super::tenant::{Scoped, Tenant};
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

/// The fingerprint of a request: 64-bit FNV-1a over `rpc`, a 0 byte and the
/// request's encoding. FNV-1a is fixed by its definition (offset basis
/// 0xcbf29ce484222325, prime 0x100000001b3), so a stored fingerprint means
/// the same in every build. It is not a keyed hash: a client can make two of
/// its own requests collide, which only lets it fool its own retries.
pub fn fingerprint(rpc: &str, encoded: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in rpc.as_bytes().iter().chain(&[0]).chain(encoded) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Now, Unix milliseconds.
pub fn unix_ms() -> u64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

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
    storage: Arc<Storage>,
}

/// Ids are per tenant: `(tenant, id)` keys, so one tenant's id never
/// answers, refuses or reveals another's.
#[derive(Default)]
struct Inner {
    entries: HashMap<Scoped, Entry>,
    /// Ids with an answer, oldest answer first, with the serial of the
    /// entry they were pushed for.
    order: VecDeque<(Scoped, u64)>,
    bytes: usize,
    next_serial: u64,
    /// Ids that left the log and are still in the store: deleted with the
    /// next answer saved.
    forgotten: Vec<Scoped>,
}

struct Entry {
    fingerprint: u64,
    serial: u64,
    /// `None` while the first request is in progress.
    answer: Option<(Answer, Instant)>,
}

#[derive(Clone)]
enum Answer {
    Given(Arc<[u8]>),
    /// Applied before a restart by a build that saved answers apart from
    /// their writes, its answer not saved.
    Lost,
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
    held: Option<(Arc<RequestIds>, Scoped, u64)>,
    key: Option<Arc<RequestKey>>,
}

impl RequestIds {
    /// Ids remembered for `ttl` within `budget_bytes` (0 turns replay off;
    /// ids are still checked).
    pub fn new(ttl: Duration, budget_bytes: usize, storage: Arc<Storage>) -> RequestIds {
        RequestIds { ttl, budget_bytes, inner: Mutex::new(Inner::default()), storage }
    }

    /// Takes in the ids loaded from the store (oldest first); those past the
    /// time to live, or over the budget, are dropped from the store.
    pub fn restore(&self, mut loaded: Vec<LoadedRequest>) {
        loaded.sort_by_key(|r| r.at_unix_ms);
        let (now, now_ms) = (Instant::now(), unix_ms());
        let mut inner = self.lock();
        for r in loaded {
            let key = (r.tenant, r.id);
            let age = Duration::from_millis(now_ms.saturating_sub(r.at_unix_ms));
            let size = charge(&key.1, r.answer.as_deref().unwrap_or_default());
            if age >= self.ttl || size > self.budget_bytes {
                inner.forgotten.push(key);
                continue;
            }
            while inner.bytes + size > self.budget_bytes && !inner.order.is_empty() {
                inner.evict_front();
            }
            let answer = match r.answer {
                Some(a) => Answer::Given(a.into()),
                None => Answer::Lost,
            };
            let serial = inner.next_serial;
            inner.next_serial += 1;
            let at = now.checked_sub(age).unwrap_or(now);
            inner.entries.insert(
                key.clone(),
                Entry { fingerprint: r.fingerprint, serial, answer: Some((answer, at)) },
            );
            inner.bytes += size;
            inner.order.push_back((key, serial));
        }
        let forgotten = std::mem::take(&mut inner.forgotten);
        drop(inner);
        let mut w = self.storage.write(&Tenant::default_tenant());
        forget_all(&self.storage, &mut w, forgotten);
        if let Err(e) = self.storage.commit(w) {
            tracing::warn!(error = %e, "could not drop expired request ids from the store");
        }
    }

    /// Looks `tenant`'s `id` up for a request whose fingerprint is
    /// `fingerprint`. An empty id is no id: the request runs and nothing is
    /// remembered.
    pub fn begin(
        self: &Arc<Self>,
        tenant: &Tenant,
        id: &str,
        fingerprint: u64,
    ) -> Result<Begin, ServiceError> {
        if id.is_empty() {
            return Ok(Begin::Fresh(Ticket { held: None, key: None }));
        }
        validate_request_id(id)?;
        let scoped = tenant.key(id);
        let mut inner = self.lock();
        inner.expire(Instant::now(), self.ttl);
        if let Some(e) = inner.entries.get(&scoped) {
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
                Some((Answer::Given(answer), _)) => Ok(Begin::Replay(answer.clone())),
                Some((Answer::Lost, _)) => Err(ServiceError::FailedPrecondition(
                    "request_id: the write with this id was applied before the server restarted, but its \
                     answer was not saved; read the current state instead of retrying"
                        .into(),
                )),
                None => Err(ServiceError::InProgress),
            };
        }
        let serial = inner.next_serial;
        inner.next_serial += 1;
        inner.entries.insert(scoped.clone(), Entry { fingerprint, serial, answer: None });
        let key = Arc::new(RequestKey {
            id: id.to_string(),
            fingerprint,
            at_unix_ms: unix_ms(),
            recorded: Default::default(),
        });
        Ok(Begin::Fresh(Ticket { held: Some((self.clone(), scoped, serial)), key: Some(key) }))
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
                let bytes = match &answer {
                    Answer::Given(a) => a,
                    Answer::Lost => &[][..],
                };
                self.bytes -= charge(&id.1, bytes);
                self.forgotten.push(id);
            }
        }
    }
}

fn charge(id: &str, answer: &[u8]) -> usize {
    id.len() + answer.len() + ENTRY_OVERHEAD_BYTES
}

/// Adds the deletion of every `forgotten` id, each in its tenant, to `w`.
fn forget_all(storage: &Storage, w: &mut Write, forgotten: Vec<Scoped>) {
    for (tenant, id) in forgotten {
        let mut gone = storage.write(&tenant);
        gone.forget_request(&id);
        w.join(gone);
    }
}

impl Ticket {
    /// The id and fingerprint, for the write's commit gate.
    pub fn key(&self) -> Option<Arc<RequestKey>> {
        self.key.clone()
    }

    /// Remembers `answer` as the answer to this id. Returns what is left to
    /// save, if anything (the answer, unless the write recorded the same
    /// one, and the deletion of ids that left the log), for the caller to
    /// run off the async threads: the write itself is durable already.
    pub fn finish(mut self, answer: Vec<u8>) -> Option<Saving> {
        let (log, id, serial) = self.held.take()?;
        let key = self.key.take()?;
        let mut inner = log.lock();
        let size = charge(&id.1, &answer);
        let mut w = log.storage.write(&id.0);
        if size > log.budget_bytes {
            inner.entries.remove(&id);
            w.forget_request(&id.1);
        } else {
            while inner.bytes + size > log.budget_bytes && !inner.order.is_empty() {
                inner.evict_front();
            }
            if key.recorded.get() != Some(&answer) {
                w.request(&id.1, key.fingerprint, key.at_unix_ms, Some(&answer));
            }
            if let Some(e) = inner.entries.get_mut(&id).filter(|e| e.serial == serial) {
                e.answer = Some((Answer::Given(answer.into()), Instant::now()));
                inner.bytes += size;
                inner.order.push_back((id, serial));
            }
        }
        let forgotten = std::mem::take(&mut inner.forgotten);
        drop(inner);
        forget_all(&log.storage, &mut w, forgotten);
        (!w.is_empty()).then(|| Saving { storage: log.storage.clone(), write: w })
    }
}

/// An answer (and evictions) to save to the store.
pub struct Saving {
    storage: Arc<Storage>,
    write: Write,
}

impl Saving {
    /// Saves; a failure only leaves a restarted server the answer recorded
    /// with the write (what it did as of its commit), so it is logged.
    pub fn run(self) {
        if let Err(e) = self.storage.commit(self.write) {
            tracing::warn!(error = %e, "could not save a request id's answer");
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
    use crate::service::storage::StoreChoice;

    fn storage() -> Arc<Storage> {
        Arc::new(Storage::open(&StoreChoice::Memory).unwrap())
    }

    fn tenant() -> Tenant {
        Tenant::default_tenant()
    }

    #[test]
    fn each_tenant_has_its_own_ids() {
        let log = Arc::new(RequestIds::new(Duration::from_secs(600), 1 << 20, storage()));
        let (a, b) = (Tenant::new("a"), Tenant::new("b"));
        fresh(log.begin(&a, "r", 1)).finish(b"a's".to_vec());
        // b's id "r" is a fresh write, even with another fingerprint.
        fresh(log.begin(&b, "r", 2)).finish(b"b's".to_vec());
        assert_eq!(replay(log.begin(&a, "r", 1)), b"a's");
        assert_eq!(replay(log.begin(&b, "r", 2)), b"b's");
        assert_eq!(log.begin(&a, "r", 2).err().map(|e| e.code()), Some(tonic::Code::InvalidArgument));
    }

    #[test]
    fn the_fingerprint_is_fnv_1a() {
        // Published FNV-1a 64 values: "" and "a".
        let fnv = |bytes: &[u8]| {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for &b in bytes {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
            h
        };
        assert_eq!(fnv(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fingerprint("A", b"x"), fnv(b"A\0x"));
        assert_ne!(fingerprint("A", b"x"), fingerprint("B", b"x"));
    }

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
        let log = Arc::new(RequestIds::new(Duration::from_secs(600), 1 << 20, storage()));
        let t = fresh(log.begin(&tenant(), "a", 1));
        assert_eq!(log.begin(&tenant(), "a", 1).err(), Some(ServiceError::InProgress));
        t.finish(b"first".to_vec());
        assert_eq!(replay(log.begin(&tenant(), "a", 1)), b"first");
        let other = log.begin(&tenant(), "a", 2).err().unwrap();
        assert_eq!(other.code(), tonic::Code::InvalidArgument);
        assert!(other.to_string().starts_with("request_id:"), "{other}");
        // A failure forgets the id.
        drop(fresh(log.begin(&tenant(), "b", 1)));
        fresh(log.begin(&tenant(), "b", 1)).finish(b"second".to_vec());
        assert_eq!(replay(log.begin(&tenant(), "b", 1)), b"second");
        // No id: nothing remembered.
        fresh(log.begin(&tenant(), "", 1)).finish(b"x".to_vec());
        assert_eq!(log.usage().0, 2);
    }

    #[test]
    fn ids_are_checked() {
        let log = Arc::new(RequestIds::new(Duration::from_secs(1), 1 << 20, storage()));
        for bad in ["x".repeat(129), "a\nb".to_string(), "\u{7f}".to_string()] {
            let e = log.begin(&tenant(), &bad, 1).err().expect("refused");
            assert_eq!(e.code(), tonic::Code::InvalidArgument);
            assert!(!e.to_string().contains(&bad), "the message does not echo the id: {e}");
        }
        assert!(log.begin(&tenant(), &"é".repeat(64), 1).is_ok(), "128 bytes of UTF-8");
    }

    #[test]
    fn memory_and_time_are_bounded() {
        let one = charge("id-0", &[0; 100]);
        let log = Arc::new(RequestIds::new(Duration::from_secs(600), 3 * one, storage()));
        for i in 0..5 {
            fresh(log.begin(&tenant(), &format!("id-{i}"), 1)).finish(vec![0; 100]);
        }
        assert_eq!(log.usage(), (3, 3 * one), "the oldest answers made room");
        assert!(matches!(log.begin(&tenant(), "id-0", 1), Ok(Begin::Fresh(_))), "id-0 was forgotten");
        assert_eq!(replay(log.begin(&tenant(), "id-4", 1)), vec![0; 100]);
        // An answer bigger than the whole budget is not kept.
        fresh(log.begin(&tenant(), "huge", 1)).finish(vec![0; 10 * one]);
        assert!(matches!(log.begin(&tenant(), "huge", 1), Ok(Begin::Fresh(_))));

        let log = Arc::new(RequestIds::new(Duration::ZERO, 1 << 20, storage()));
        fresh(log.begin(&tenant(), "old", 1)).finish(b"x".to_vec());
        assert!(matches!(log.begin(&tenant(), "old", 1), Ok(Begin::Fresh(_))), "expired after the ttl");
    }
}
