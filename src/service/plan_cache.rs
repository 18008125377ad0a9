//! PlanPath answers kept for repeated queries: a dispatcher asking again for
//! the same route, or many clients sharing one, costs a lookup instead of a
//! plan.
//!
//! Sound because the key holds everything an answer depends on: the map
//! session and version (a version never changes, and a map re-created under
//! the same id is a new session), and the request's start, goal and options;
//! every planner is deterministic (the sampling baselines have fixed seeds).
//! Only complete answers (a path, or no path with its reason) are stored;
//! a plan cut short by the deadline or a cancellation is an error and never
//! is. A hit is marked `cached` in the response, whose times stay those of
//! the computation that produced it.
//!
//! Memory is bounded by one byte budget for the whole server; when it is
//! full the oldest entries leave first. Entries of deleted maps and dropped
//! versions can no longer be hit and simply age out.
//!
//! The cache belongs to the edge, not the domain: its key is the request's
//! canonical proto encoding (everything an answer depends on, floats bit for
//! bit, with no second description of a query to keep in step) and its
//! values are the proto answers, so a hit costs a clone, not a conversion.

use super::pb;
use prost::Message;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

/// What one entry is charged beyond its encoded answer: the key, the
/// decoded form's extra fields and the table slots.
const ENTRY_OVERHEAD_BYTES: usize = 128;

/// The server's plan cache. All methods take one short lock.
#[derive(Debug)]
pub struct PlanCache {
    budget_bytes: usize,
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    entries: HashMap<Vec<u8>, (Arc<pb::PlanPathResponse>, usize)>,
    /// Keys, oldest first.
    order: VecDeque<Vec<u8>>,
    bytes: usize,
}

impl PlanCache {
    /// A cache of at most `budget_bytes` (0 disables it).
    pub fn new(budget_bytes: usize) -> PlanCache {
        PlanCache { budget_bytes, inner: Mutex::new(Inner::default()) }
    }

    /// The key of `request` on version `version` of `tenant`'s session
    /// `session` (a number no other session of the tenant has had).
    pub fn key(tenant: &str, session: u64, version: u64, request: &pb::PlanPathRequest) -> Vec<u8> {
        let what = pb::PlanPathRequest { target: None, version: 0, ..request.clone() };
        let mut key = Vec::with_capacity(tenant.len() + 17 + what.encoded_len());
        // A tenant holds no 0 byte: the end of the tenant is unambiguous.
        key.extend_from_slice(tenant.as_bytes());
        key.push(0);
        key.extend_from_slice(&session.to_le_bytes());
        key.extend_from_slice(&version.to_le_bytes());
        what.encode(&mut key).expect("a Vec grows as needed");
        key
    }

    pub fn is_enabled(&self) -> bool {
        self.budget_bytes > 0
    }

    pub fn get(&self, key: &[u8]) -> Option<Arc<pb::PlanPathResponse>> {
        if !self.is_enabled() {
            return None;
        }
        self.lock().entries.get(key).map(|(r, _)| r.clone())
    }

    /// Keeps a copy of `response` under `key` when the cache is on.
    pub fn keep(&self, key: Vec<u8>, response: &pb::PlanPathResponse) {
        if self.is_enabled() {
            self.insert(key, Arc::new(response.clone()));
        }
    }

    /// Stores `response` under `key`, evicting the oldest entries to make
    /// room; an answer larger than the whole budget is not stored.
    pub fn insert(&self, key: Vec<u8>, response: Arc<pb::PlanPathResponse>) {
        let size = 2 * response.encoded_len() + key.len() + ENTRY_OVERHEAD_BYTES;
        if size > self.budget_bytes {
            return;
        }
        let mut inner = self.lock();
        if inner.entries.contains_key(&key) {
            return;
        }
        while inner.bytes + size > self.budget_bytes {
            let Some(oldest) = inner.order.pop_front() else { break };
            if let Some((_, freed)) = inner.entries.remove(&oldest) {
                inner.bytes -= freed;
            }
        }
        inner.bytes += size;
        inner.order.push_back(key.clone());
        inner.entries.insert(key, (response, size));
    }

    /// Entries and bytes held now.
    pub fn usage(&self) -> (usize, usize) {
        let inner = self.lock();
        (inner.entries.len(), inner.bytes)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // The critical sections cannot leave the table half-changed, so a
        // poisoned lock still holds a consistent cache.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(x: f64) -> pb::PlanPathRequest {
        pb::PlanPathRequest {
            target: Some(pb::plan_path_request::Target::MapId("m".into())),
            version: 0,
            start: Some(pb::Point { x, y: 0.0 }),
            goal: Some(pb::Point { x: 10.0, y: 10.0 }),
            options: None,
        }
    }

    fn answer(n: usize) -> Arc<pb::PlanPathResponse> {
        let waypoints = (0..n).map(|i| pb::Point { x: i as f64 + 0.5, y: 1.5 }).collect();
        Arc::new(pb::PlanPathResponse { waypoints, ..Default::default() })
    }

    #[test]
    fn the_key_separates_sessions_versions_and_requests_but_not_the_target() {
        let k = PlanCache::key("t", 1, 2, &request(0.0));
        assert_ne!(k, PlanCache::key("t", 2, 2, &request(0.0)), "a re-created map is a new session");
        assert_ne!(k, PlanCache::key("u", 1, 2, &request(0.0)), "another tenant's map is another session");
        assert_ne!(k, PlanCache::key("t", 1, 3, &request(0.0)));
        assert_ne!(k, PlanCache::key("t", 1, 2, &request(1e-12)));
        let mut smoothed_off = request(0.0);
        smoothed_off.options = Some(pb::PlanOptions { smoothing: Some(false), ..Default::default() });
        assert_ne!(k, PlanCache::key("t", 1, 2, &smoothed_off));
        // The key already names the version: "latest" and "version 2" of
        // the same session share the entry.
        let mut pinned = request(0.0);
        pinned.version = 2;
        assert_eq!(k, PlanCache::key("t", 1, 2, &pinned));
    }

    #[test]
    fn hits_what_was_stored_and_evicts_oldest_first_within_the_budget() {
        // Non-zero coordinates, so every key has the same length.
        let one = 2 * answer(10).encoded_len()
            + PlanCache::key("t", 1, 1, &request(1.0)).len()
            + ENTRY_OVERHEAD_BYTES;
        let cache = PlanCache::new(3 * one);
        let keys: Vec<_> = (1..=4).map(|i| PlanCache::key("t", 1, 1, &request(i as f64))).collect();
        for k in &keys[..3] {
            cache.insert(k.clone(), answer(10));
        }
        assert_eq!(cache.usage(), (3, 3 * one));
        assert_eq!(cache.get(&keys[1]).unwrap().waypoints.len(), 10);
        cache.insert(keys[3].clone(), answer(10));
        assert!(cache.get(&keys[0]).is_none(), "the oldest entry made room");
        assert!(keys[1..].iter().all(|k| cache.get(k).is_some()));
        assert_eq!(cache.usage(), (3, 3 * one));
        // Too big for the whole budget: not stored, nothing evicted.
        cache.insert(PlanCache::key("t", 9, 9, &request(0.0)), answer(10_000));
        assert_eq!(cache.usage(), (3, 3 * one));
    }

    #[test]
    fn a_zero_budget_disables_it() {
        let cache = PlanCache::new(0);
        let k = PlanCache::key("t", 1, 1, &request(0.0));
        cache.insert(k.clone(), answer(1));
        assert!(cache.get(&k).is_none());
        assert_eq!(cache.usage(), (0, 0));
    }
}
