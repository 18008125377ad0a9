//! Map sessions: each map is a chain of immutable versions, shared by `Arc`.
//!
//! A version ([`MapVersion`]) is a validated [`Scene`] and never changes; an
//! obstacle update builds the next one from the latest and swaps it in.
//! Planning takes the `Arc` of a version and works on it for as long as it
//! likes, so plans never block updates and never see half an update.
//!
//! Locks, and why each is what it is (all `std::sync`, held only in
//! synchronous code, never across an `.await`):
//! - `Store::maps` is a `DashMap`; every access clones the `Arc` out and drops
//!   the guard in the same statement.
//! - `MapSession::writer` serialises writers of one map for the whole
//!   read-modify-write (check `expected_version`, apply, build the scene,
//!   publish), so a batch is atomic and no update is lost. Readers never take
//!   it.
//! - `MapSession::latest` and `MapSession::history` are read-locked only to
//!   clone `Arc`s or ids out; the writer write-locks them only to swap in a
//!   version it has already built.
//!
//! Compaction runs on a thread of its own (`Compactor`): an update only
//! appends its delta, and once a map has twice `--max-versions` deltas
//! stored, the compactor writes the oldest retained version as the map's
//! new base and deletes the deltas before it. It takes no lock a write or a
//! plan takes: the rebase is a compare-and-set on the stored base record
//! (read just before), so a deletion, or a deletion and a new map of the
//! same id, that falls between the read and the commit makes the rebase a
//! conflict that changes nothing, and an update never waits for it (an
//! update only appends a delta past the versions a rebase touches).
//!
//! The store knows nothing of flights: [`super::flights`] keeps each map's
//! flights and reads [`MapSession::is_deleted`], which a deletion sets before
//! it ends them, so no flight starts on a deleted map.

use super::config::ServiceConfig;
use super::deadline::CommitGate;
use super::quota::TenantQuota;
use super::status::{Limit, Quota, ServiceError};
use super::storage::{LoadedMap, Storage, StorageError};
use super::tenant::{Counters, Live, Scoped, Tenant};
use dashmap::DashMap;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use tig_core::dynamic::ObstacleChange;
use tig_core::map::validate_id;
use tig_core::map::{validate_obstacle, Map, Obstacle, ObstacleId};
use tig_core::scene::Scene;
use tokio::sync::watch;

/// One immutable version of a map.
#[derive(Debug)]
pub struct MapVersion {
    map_id: String,
    /// 1 for the created map, +1 per accepted change.
    version: u64,
    scene: Arc<Scene>,
    /// Obstacle id -> index into `scene.map().obstacles`.
    index: HashMap<ObstacleId, usize>,
    /// The ids the batch that made this version touched (empty for version 1).
    changed: Vec<ObstacleId>,
}

impl MapVersion {
    fn new(map_id: &str, version: u64, scene: Scene, changed: Vec<ObstacleId>) -> MapVersion {
        let index = scene.map().obstacles.iter().enumerate().map(|(i, o)| (o.id.clone(), i)).collect();
        MapVersion { map_id: map_id.to_string(), version, scene: Arc::new(scene), index, changed }
    }

    pub fn map_id(&self) -> &str {
        &self.map_id
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    pub fn map(&self) -> &Map {
        self.scene.map()
    }

    pub fn obstacle(&self, id: &ObstacleId) -> Option<&Obstacle> {
        self.index.get(id).map(|&i| &self.map().obstacles[i])
    }

    pub fn contains(&self, id: &ObstacleId) -> bool {
        self.index.contains_key(id)
    }
}

/// Whether the id an [`ObstacleEdit`] names must be in the map already.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Presence {
    Absent,
    Present,
    Either,
}

/// One change of an obstacle batch: the core's [`ObstacleChange`] (the same
/// type a flight's knowledge changes by) and what it requires of the map.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleEdit {
    change: ObstacleChange,
    requires: Presence,
}

impl ObstacleEdit {
    /// A new id; fails if the id exists.
    pub fn add(o: Obstacle) -> ObstacleEdit {
        ObstacleEdit { change: ObstacleChange::Upsert(o), requires: Presence::Absent }
    }

    /// New geometry for an existing id; fails if the id is unknown.
    pub fn update(o: Obstacle) -> ObstacleEdit {
        ObstacleEdit { change: ObstacleChange::Upsert(o), requires: Presence::Present }
    }

    /// Add or update (sensed obstacles).
    pub fn upsert(o: Obstacle) -> ObstacleEdit {
        ObstacleEdit { change: ObstacleChange::Upsert(o), requires: Presence::Either }
    }

    /// Fails if the id is unknown.
    pub fn remove(id: ObstacleId) -> ObstacleEdit {
        ObstacleEdit { change: ObstacleChange::Remove(id), requires: Presence::Present }
    }

    /// The obstacle it changes.
    pub fn id(&self) -> &ObstacleId {
        change_id(&self.change)
    }
}

/// One map session.
pub struct MapSession {
    tenant: Tenant,
    id: String,
    /// Creation order within the tenant, for listings (and their page
    /// tokens); no other session of the tenant has had the same number, so
    /// it also tells a re-created map from the old one.
    created: u64,
    /// Held by a writer for its whole read-modify-write.
    writer: Mutex<()>,
    /// The retained versions, oldest first, the latest last.
    history: RwLock<VecDeque<Arc<MapVersion>>>,
    latest: RwLock<Arc<MapVersion>>,
    /// Set once the session is removed from the store.
    deleted: AtomicBool,
    /// The latest version number; wakes the map's flight worker.
    changed: watch::Sender<u64>,
    /// The version the store keeps in full (later ones as deltas); changed
    /// only by the compactor.
    stored_base: AtomicU64,
    /// Set while a compaction of this map is queued, so an update queues it
    /// once; the compactor reads and writes `stored_base` only while it is
    /// set, one map at a time.
    compaction_queued: AtomicBool,
    /// For a map restored from the store: at least the last number of its
    /// event sequence given out before the restart. `None` for a map this
    /// server created.
    restored_seq: Option<u64>,
}

impl MapSession {
    pub fn tenant(&self) -> &Tenant {
        &self.tenant
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    /// The session's key: no other session of this server has the same
    /// (see `created`).
    pub fn key(&self) -> (Tenant, u64) {
        (self.tenant.clone(), self.created)
    }

    /// Where the map's event sequence goes on after a restart (see the field).
    pub fn restored_seq(&self) -> Option<u64> {
        self.restored_seq
    }

    /// Creation order, unique per tenant (see the field).
    pub fn created(&self) -> u64 {
        self.created
    }

    /// Whether the session was deleted (it may still be shared by requests
    /// that looked it up before).
    pub fn is_deleted(&self) -> bool {
        self.deleted.load(Ordering::SeqCst)
    }

    /// The latest version number, now and on every change.
    pub fn subscribe_versions(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// The latest version.
    pub fn latest(&self) -> Arc<MapVersion> {
        self.latest.read().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// `version` 0 is the latest; older ones while retained.
    pub fn version(&self, version: u64) -> Result<Arc<MapVersion>, ServiceError> {
        if version == 0 {
            return Ok(self.latest());
        }
        let history = self.history.read().unwrap_or_else(|e| e.into_inner());
        history.iter().find(|v| v.version == version).cloned().ok_or_else(|| {
            let (oldest, newest) =
                (history.front().map_or(0, |v| v.version), history.back().map_or(0, |v| v.version));
            ServiceError::not_found(
                "map version",
                format!("{version} of map {} (retained: {oldest}..={newest})", self.id),
            )
        })
    }

    /// The ids changed by the versions after `version`, up to the latest;
    /// `None` when some of those versions are no longer retained.
    pub fn changed_since(&self, version: u64) -> Option<Vec<ObstacleId>> {
        let history = self.history.read().unwrap_or_else(|e| e.into_inner());
        if history.front().is_none_or(|v| v.version > version + 1) {
            return None;
        }
        Some(history.iter().filter(|v| v.version > version).flat_map(|v| v.changed.iter().cloned()).collect())
    }
}

/// All map sessions of one server.
pub struct Store {
    config: ServiceConfig,
    /// Every write commits here before it is visible or answered.
    storage: Arc<Storage>,
    /// Shared with the compactor, which finds the maps it is asked for here.
    maps: Arc<DashMap<Scoped, Arc<MapSession>>>,
    /// Maps created and not deleted, counted before insertion so that
    /// concurrent creates cannot overshoot the limit.
    n_maps: AtomicUsize,
    /// The same per tenant: what the map quota is checked against.
    tenant_maps: Live,
    /// The `N` of the next `map-N` id the server picks, per tenant.
    next_map: Counters,
    next_created: Counters,
    compactor: Compactor,
}

impl Store {
    pub fn new(config: ServiceConfig, storage: Arc<Storage>) -> Store {
        let maps = Arc::new(DashMap::new());
        Store {
            config,
            compactor: Compactor::start(storage.clone(), maps.clone()),
            maps,
            n_maps: AtomicUsize::new(0),
            tenant_maps: Live::default(),
            next_map: Counters::new(1),
            next_created: Counters::new(0),
            storage,
        }
    }

    pub fn config(&self) -> &ServiceConfig {
        &self.config
    }

    pub fn storage(&self) -> &Arc<Storage> {
        &self.storage
    }

    /// Rebuilds the sessions of maps loaded from the store: each at its
    /// latest version, with the last `max_versions` versions retained. CPU:
    /// builds one scene per retained version.
    pub fn restore(
        &self,
        maps: Vec<LoadedMap>,
        next_created: &BTreeMap<Tenant, u64>,
    ) -> Result<(), ServiceError> {
        let keep = self.config.max_versions.max(1) as u64;
        for loaded in maps {
            let head = loaded.base_version + loaded.deltas.len() as u64;
            let first_kept = head.saturating_sub(keep - 1).max(loaded.base_version);
            let mut map = loaded.base;
            let mut index: HashMap<ObstacleId, usize> =
                map.obstacles.iter().enumerate().map(|(i, o)| (o.id.clone(), i)).collect();
            let mut history = VecDeque::new();
            if first_kept == loaded.base_version {
                history.push_back(Arc::new(MapVersion::new(
                    &loaded.id,
                    first_kept,
                    Scene::new(map.clone())?,
                    vec![],
                )));
            }
            for (version, changes) in loaded.deltas {
                for change in &changes {
                    let requires = match change {
                        ObstacleChange::Upsert(_) => Presence::Either,
                        ObstacleChange::Remove(_) => Presence::Present,
                    };
                    apply(&mut map, &mut index, change, requires)?;
                }
                if version >= first_kept {
                    let changed = changes.iter().map(|c| change_id(c).clone()).collect();
                    let scene = Scene::new(map.clone())?;
                    history.push_back(Arc::new(MapVersion::new(&loaded.id, version, scene, changed)));
                }
            }
            let latest = history.back().cloned().ok_or_else(|| {
                ServiceError::Internal(format!("map {} restored without a version", loaded.id))
            })?;
            let session = Arc::new(MapSession {
                tenant: loaded.tenant.clone(),
                id: loaded.id.clone(),
                created: loaded.created,
                writer: Mutex::new(()),
                history: RwLock::new(history),
                latest: RwLock::new(latest),
                deleted: AtomicBool::new(false),
                changed: watch::channel(head).0,
                stored_base: AtomicU64::new(loaded.base_version),
                compaction_queued: AtomicBool::new(false),
                restored_seq: Some(loaded.feed_mark),
            });
            self.n_maps.fetch_add(1, Ordering::Relaxed);
            self.tenant_maps.add(&loaded.tenant);
            self.next_created.raise(&loaded.tenant, loaded.created + 1);
            self.maps.insert((loaded.tenant, loaded.id), session);
        }
        for (tenant, &next) in next_created {
            self.next_created.raise(tenant, next);
        }
        Ok(())
    }

    /// Validates `map` and stores it as `tenant`'s version 1, if `gate`
    /// still lets it commit once the scene is built. Empty `map_id` picks
    /// `map-N`, counting `tenant`'s ids only. `answer` encodes the answer
    /// from the new session, for the gate's request record. CPU: builds the
    /// scene.
    pub fn create_map(
        &self,
        tenant: &Tenant,
        map_id: &str,
        map: Map,
        gate: &CommitGate,
        quota: &TenantQuota,
        answer: &dyn Fn(&MapSession) -> Vec<u8>,
    ) -> Result<Arc<MapSession>, ServiceError> {
        if !map_id.is_empty() {
            validate_id("map_id", map_id)?;
        }
        self.check_obstacles(map.obstacles.len(), quota)?;
        gate.check()?;
        let scene = Scene::new(map)?;
        Limit::Maps.reserve(&self.n_maps, self.config.max_maps)?;
        // The tenant's count with this map reserved, so concurrent creations
        // cannot pass the quota together.
        let n = self.tenant_maps.add(tenant);
        if let Err(e) = quota.admit(Quota::Maps, n) {
            self.release(tenant);
            return Err(e);
        }
        let id = if map_id.is_empty() {
            loop {
                let id = format!("map-{}", self.next_map.take(tenant));
                if !self.maps.contains_key(&tenant.key(&id)) {
                    break id;
                }
            }
        } else {
            map_id.to_string()
        };
        let first = Arc::new(MapVersion::new(&id, 1, scene, Vec::new()));
        let session = Arc::new(MapSession {
            tenant: tenant.clone(),
            id: id.clone(),
            created: self.next_created.take(tenant),
            writer: Mutex::new(()),
            history: RwLock::new(VecDeque::from([first.clone()])),
            latest: RwLock::new(first),
            deleted: AtomicBool::new(false),
            changed: watch::channel(1).0,
            stored_base: AtomicU64::new(1),
            compaction_queued: AtomicBool::new(false),
            restored_seq: None,
        });
        match self.maps.entry(tenant.key(&id)) {
            dashmap::Entry::Occupied(_) => {
                self.release(tenant);
                Err(ServiceError::AlreadyExists { kind: "map", id })
            }
            dashmap::Entry::Vacant(slot) => {
                // The commit point, under the entry's lock: a caller that
                // gave up while the scene was built gets no map.
                // Durable before it is visible: the entry's lock keeps the id
                // reserved while the store commits.
                let mut w = self.storage.write(tenant);
                w.create_map(&id, session.created, session.latest().map());
                gate.record(&mut w, || answer(&session));
                if let Err(e) = gate.commit().and_then(|()| Ok(self.storage.commit(w)?)) {
                    self.release(tenant);
                    return Err(e);
                }
                slot.insert(session.clone());
                Ok(session)
            }
        }
    }

    /// Gives back a map counted for `tenant`.
    fn release(&self, tenant: &Tenant) {
        self.n_maps.fetch_sub(1, Ordering::Relaxed);
        self.tenant_maps.remove(tenant);
    }

    /// `tenant`'s map session `map_id`; an id that breaks the id rule is
    /// INVALID_ARGUMENT (so no message echoes an unbounded id). Another
    /// tenant's map of that id is not found, as an id nobody used.
    pub fn map(&self, tenant: &Tenant, map_id: &str) -> Result<Arc<MapSession>, ServiceError> {
        validate_id("map_id", map_id)?;
        let found = self.maps.get(&tenant.key(map_id)).map(|s| s.value().clone());
        found.ok_or_else(|| ServiceError::not_found("map", map_id))
    }

    /// `tenant`'s maps, in creation order.
    pub fn list_maps(&self, tenant: &Tenant) -> Vec<Arc<MapSession>> {
        let mut all: Vec<Arc<MapSession>> =
            self.maps.iter().filter(|e| e.key().0 == *tenant).map(|e| e.value().clone()).collect();
        all.sort_by_key(|s| s.created);
        all
    }

    /// Every tenant's maps, in no order (to start their workers).
    pub fn all_maps(&self) -> Vec<Arc<MapSession>> {
        self.maps.iter().map(|e| e.value().clone()).collect()
    }

    /// Removes the map (if still at `expected`) and marks it deleted; the
    /// caller ends its flights. `answer` encodes the answer from the
    /// session, for the gate's request record.
    pub fn delete_map(
        &self,
        tenant: &Tenant,
        map_id: &str,
        expected: Option<u64>,
        gate: &CommitGate,
        answer: &dyn Fn(&MapSession) -> Vec<u8>,
    ) -> Result<Arc<MapSession>, ServiceError> {
        let session = self.map(tenant, map_id)?;
        // Under the writer lock no update can slip in between the version
        // check and the removal.
        let writer = session.writer.lock().unwrap_or_else(|e| e.into_inner());
        if session.is_deleted() {
            // Another deletion won while this one waited for the writer.
            return Err(ServiceError::not_found("map", map_id));
        }
        let actual = session.latest().version;
        if let Some(expected) = expected.filter(|&e| e != actual) {
            return Err(ServiceError::VersionMismatch { map_id: map_id.to_string(), expected, actual });
        }
        gate.commit()?;
        let mut w = self.storage.write(tenant);
        w.delete_map(map_id);
        gate.record(&mut w, || answer(&session));
        self.storage.commit(w)?;
        if self.maps.remove_if(&tenant.key(map_id), |_, s| Arc::ptr_eq(s, &session)).is_none() {
            return Err(ServiceError::not_found("map", map_id));
        }
        self.release(tenant);
        // Before the writer is released, and before the caller takes the
        // map's flights: a flight that starts later sees the flag.
        session.deleted.store(true, Ordering::SeqCst);
        // Released before the caller takes the map's flights lock:
        // `StartFlight` takes that lock and then a flight's, and
        // `ReportProgress` a flight's and then the writer, so holding both
        // here could close a cycle.
        drop(writer);
        Ok(session)
    }

    /// Applies `changes` in order to the latest version, all or nothing, as
    /// one new version, if `gate` still lets it commit once the scene is
    /// built. `answer` encodes the answer from the new version, for the
    /// gate's request record. CPU: builds the scene.
    pub fn update_obstacles(
        &self,
        session: &MapSession,
        expected: Option<u64>,
        changes: &[ObstacleEdit],
        gate: &CommitGate,
        quota: &TenantQuota,
        answer: &dyn Fn(&MapVersion) -> Vec<u8>,
    ) -> Result<Arc<MapVersion>, ServiceError> {
        let _writer = session.writer.lock().unwrap_or_else(|e| e.into_inner());
        gate.check()?;
        let latest = session.latest();
        if let Some(expected) = expected.filter(|&e| e != latest.version) {
            return Err(ServiceError::VersionMismatch {
                map_id: session.id.clone(),
                expected,
                actual: latest.version,
            });
        }
        let mut map = latest.map().clone();
        let mut index = latest.index.clone();
        for edit in changes {
            apply(&mut map, &mut index, &edit.change, edit.requires)?;
        }
        self.check_obstacles(map.obstacles.len(), quota)?;
        let changed = changes.iter().map(|c| c.id().clone()).collect();
        let next = Arc::new(MapVersion::new(&session.id, latest.version + 1, Scene::new(map)?, changed));
        // The commit point, under the writer lock: a caller that gave up
        // while the scene was built leaves the map at its version.
        gate.commit()?;
        let mut w = self.storage.write(&session.tenant);
        let core_changes: Vec<ObstacleChange> = changes.iter().map(|e| e.change.clone()).collect();
        w.append_version(&session.id, next.version, &core_changes);
        gate.record(&mut w, || answer(&next));
        self.storage.commit(w)?;
        {
            let mut history = session.history.write().unwrap_or_else(|e| e.into_inner());
            history.push_back(next.clone());
            while history.len() > self.config.max_versions.max(1) {
                history.pop_front();
            }
        }
        *session.latest.write().unwrap_or_else(|e| e.into_inner()) = next.clone();
        session.changed.send_replace(next.version);
        // Retention: once twice the retained versions are stored as deltas,
        // the oldest retained version becomes the stored base (one full map
        // written per `max_versions` updates, never one per update), off
        // this request's path.
        let keep = self.config.max_versions.max(1) as u64;
        if next.version - session.stored_base.load(Ordering::Relaxed) >= 2 * keep {
            self.compactor.queue(session);
        }
        Ok(next)
    }

    /// Whether a map of `n` obstacles is within `--max-obstacles` and the
    /// tenant's quota.
    pub fn check_obstacles(&self, n: usize, quota: &TenantQuota) -> Result<(), ServiceError> {
        if n > self.config.max_obstacles {
            return Err(ServiceError::LimitReached {
                limit: Limit::ObstaclesPerMap,
                max: self.config.max_obstacles,
            });
        }
        quota.admit(Quota::ObstaclesPerMap, n)
    }

    /// Map sessions of the server.
    pub fn len(&self) -> usize {
        self.n_maps.load(Ordering::Relaxed)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Map sessions per tenant that holds any.
    pub fn tenant_counts(&self) -> Vec<(Tenant, usize)> {
        self.tenant_maps.counts()
    }
}

/// The thread that folds old deltas into a map's stored base (see the
/// module docs). It ends when the store is dropped.
struct Compactor {
    /// Map ids with the creation number of their session (a map deleted and
    /// created again under the same id is not compacted for the old one).
    queue: std::sync::mpsc::Sender<(Scoped, u64)>,
}

impl Compactor {
    fn start(storage: Arc<Storage>, maps: Arc<DashMap<Scoped, Arc<MapSession>>>) -> Compactor {
        let (queue, asked) = std::sync::mpsc::channel::<(Scoped, u64)>();
        let spawned = std::thread::Builder::new().name("tig-compact".into()).spawn(move || {
            for (id, created) in asked {
                let found = maps.get(&id).map(|s| s.value().clone());
                if let Some(session) = found.filter(|s| s.created == created) {
                    session.compaction_queued.store(false, Ordering::SeqCst);
                    compact(&storage, &session);
                }
            }
        });
        if let Err(e) = spawned {
            // Then the queue is closed and maps keep all their deltas: a
            // bigger store, nothing lost.
            tracing::error!(error = %e, "cannot start the compaction thread");
        }
        Compactor { queue }
    }

    fn queue(&self, session: &MapSession) {
        if !session.compaction_queued.swap(true, Ordering::SeqCst)
            && self.queue.send((session.tenant.key(&session.id), session.created)).is_err()
        {
            session.compaction_queued.store(false, Ordering::SeqCst);
        }
    }
}

/// Makes the oldest retained version of `session` its stored base, if the
/// stored base is still the one this session wrote (see the module docs).
fn compact(storage: &Storage, session: &MapSession) {
    let Some(oldest) = session.history.read().unwrap_or_else(|e| e.into_inner()).front().cloned() else {
        return;
    };
    let base = session.stored_base.load(Ordering::Relaxed);
    if oldest.version <= base || session.is_deleted() {
        return;
    }
    let stored = match storage.stored_base(&session.tenant, &session.id) {
        Ok(Some(stored)) => stored,
        // Deleted since the check above.
        Ok(None) => return,
        Err(e) => {
            tracing::warn!(map = %session.id, error = %e, "compaction could not read the map; the deltas stay");
            return;
        }
    };
    let mut w = storage.write(&session.tenant);
    w.rebase(&session.id, stored, base + 1, oldest.version, session.created, oldest.map());
    match storage.commit(w) {
        Ok(()) => session.stored_base.store(oldest.version, Ordering::Relaxed),
        // The map was deleted (and maybe created again) meanwhile: its
        // records are not this session's to fold.
        Err(StorageError::Conflict(_)) => {}
        Err(e) => tracing::warn!(map = %session.id, error = %e, "compaction failed; the deltas stay"),
    }
}

/// Applies one change to `map` (and its id index) if `requires` holds.
fn apply(
    map: &mut Map,
    index: &mut HashMap<ObstacleId, usize>,
    change: &ObstacleChange,
    requires: Presence,
) -> Result<(), ServiceError> {
    match change {
        ObstacleChange::Upsert(o) => {
            validate_obstacle(o)?;
            match (requires, index.get(&o.id)) {
                (Presence::Absent, Some(_)) => {
                    return Err(ServiceError::AlreadyExists { kind: "obstacle", id: o.id.to_string() })
                }
                (Presence::Present, None) => {
                    return Err(ServiceError::not_found("obstacle", o.id.to_string()))
                }
                (_, Some(&i)) => map.obstacles[i] = o.clone(),
                (_, None) => {
                    index.insert(o.id.clone(), map.obstacles.len());
                    map.obstacles.push(o.clone());
                }
            }
        }
        ObstacleChange::Remove(id) => {
            let Some(i) = index.remove(id) else {
                return Err(ServiceError::not_found("obstacle", id.to_string()));
            };
            map.obstacles.remove(i);
            for v in index.values_mut() {
                if *v > i {
                    *v -= 1;
                }
            }
        }
    }
    Ok(())
}

fn change_id(c: &ObstacleChange) -> &ObstacleId {
    match c {
        ObstacleChange::Upsert(o) => &o.id,
        ObstacleChange::Remove(id) => id,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::storage::memory::MemoryBackend;
    use crate::service::storage::{keys, Backend, Check, Entry, Snapshot, StoreChoice, Txn, DEFAULT_TENANT};
    use tig_core::map::{Bounds, Clearance};

    fn obstacle(id: i64, x: f64) -> Obstacle {
        Obstacle { id: ObstacleId::Int(id), x, y: 50.0, a: 5.0, b: 3.0, theta: 0.0 }
    }

    /// For writes sent without a request id: no answer is recorded.
    fn no_answer<T: ?Sized>(_: &T) -> Vec<u8> {
        Vec::new()
    }

    /// Map `id` of one obstacle, the default tenant's.
    fn create(store: &Store, id: &str) -> Arc<MapSession> {
        let free = TenantQuota::unlimited("t");
        let t = Tenant::default_tenant();
        store.create_map(&t, id, one_obstacle_map(), &CommitGate::open(), &free, &no_answer).unwrap()
    }

    /// A new version of `session` with obstacle `id` added.
    fn add_obstacle(store: &Store, session: &MapSession, id: i64) -> u64 {
        let edit = [ObstacleEdit::upsert(obstacle(id, id as f64 - 70.0))];
        let free = TenantQuota::unlimited("t");
        store
            .update_obstacles(session, None, &edit, &CommitGate::open(), &free, &no_answer)
            .unwrap()
            .version()
    }

    fn one_obstacle_map() -> Map {
        Map {
            name: "t".into(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 1.0,
            clearance: Clearance::default(),
            obstacles: vec![obstacle(1, 20.0)],
        }
    }

    #[test]
    fn edits_apply_in_order_all_or_nothing_with_their_preconditions() {
        let storage = Arc::new(Storage::open(&super::super::storage::StoreChoice::Memory).unwrap());
        let store = Store::new(ServiceConfig::default(), storage);
        let free = TenantQuota::unlimited("t");
        let session = create(&store, "m");
        let apply = |edits: &[ObstacleEdit]| {
            store.update_obstacles(&session, None, edits, &CommitGate::open(), &free, &no_answer)
        };
        let taken = apply(&[ObstacleEdit::add(obstacle(1, 30.0))]).unwrap_err();
        assert_eq!(taken.to_string(), "obstacle 1 already exists");
        let unknown = apply(&[ObstacleEdit::update(obstacle(2, 30.0))]).unwrap_err();
        assert_eq!(unknown.to_string(), "obstacle 2 not found");
        let gone =
            apply(&[ObstacleEdit::upsert(obstacle(2, 60.0)), ObstacleEdit::remove(ObstacleId::Int(3))]);
        assert_eq!(gone.unwrap_err().to_string(), "obstacle 3 not found");
        assert_eq!(session.latest().version(), 1, "a refused batch changes nothing");
        let v = apply(&[
            ObstacleEdit::upsert(obstacle(1, 25.0)),
            ObstacleEdit::upsert(obstacle(2, 60.0)),
            ObstacleEdit::remove(ObstacleId::Int(1)),
        ])
        .unwrap();
        assert_eq!((v.version(), v.map().obstacles.len()), (2, 1));
        assert_eq!(v.obstacle(&ObstacleId::Int(2)).map(|o| o.x), Some(60.0));
        assert_eq!(
            session.changed_since(1),
            Some(vec![ObstacleId::Int(1), ObstacleId::Int(2), ObstacleId::Int(1)])
        );
    }

    #[test]
    fn old_deltas_are_folded_into_the_base_in_the_background() {
        let storage = Arc::new(Storage::open(&super::super::storage::StoreChoice::Memory).unwrap());
        let config = ServiceConfig { max_versions: 2, ..ServiceConfig::default() };
        let store = Store::new(config, storage.clone());
        let free = TenantQuota::unlimited("t");
        let session = create(&store, "m");
        for i in 0..10 {
            let edit = [ObstacleEdit::upsert(obstacle(100 + i, 30.0 + i as f64))];
            store.update_obstacles(&session, None, &edit, &CommitGate::open(), &free, &no_answer).unwrap();
        }
        // Version 11, versions 10 and 11 retained: the compactor was asked
        // each time 4 (twice 2) deltas were stored, and folds up to the
        // oldest retained version when it runs.
        let t = std::time::Instant::now();
        let loaded = loop {
            let loaded = storage.load().unwrap().maps.pop().unwrap();
            if loaded.deltas.len() < 4 || t.elapsed() > std::time::Duration::from_secs(10) {
                break loaded;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        assert!((8..=10).contains(&loaded.base_version), "base {}", loaded.base_version);
        assert_eq!(loaded.base_version + loaded.deltas.len() as u64, 11);
        assert_eq!(loaded.base.obstacles.len() as u64, loaded.base_version);
        let again = Store::new(ServiceConfig { max_versions: 2, ..ServiceConfig::default() }, storage);
        let t = Tenant::default_tenant();
        again.restore(vec![loaded], &BTreeMap::from([(t.clone(), 1)])).unwrap();
        let m = again.map(&t, "m").unwrap();
        assert_eq!((m.latest().version(), m.latest().map().obstacles.len()), (11, 11));
        assert_eq!(m.version(10).unwrap().map().obstacles.len(), 10);
    }

    /// A memory backend whose rebases (the compactor's commits) wait while
    /// `hold` is set.
    #[derive(Default)]
    struct HeldRebases {
        inner: MemoryBackend,
        /// (hold, rebases waiting)
        hold: Mutex<(bool, usize)>,
        changed: std::sync::Condvar,
    }

    impl HeldRebases {
        fn set_hold(&self, on: bool) {
            self.hold.lock().unwrap().0 = on;
            self.changed.notify_all();
        }

        /// Waits (up to 10 s) until exactly `n` rebases wait.
        fn wait_for_waiting(&self, n: usize) -> bool {
            let hold = self.hold.lock().unwrap();
            let ten_s = std::time::Duration::from_secs(10);
            let (hold, _) = self.changed.wait_timeout_while(hold, ten_s, |h| h.1 != n).unwrap();
            hold.1 == n
        }
    }

    impl Backend for HeldRebases {
        fn commit(&self, txn: &Txn) -> Result<(), StorageError> {
            // Only a rebase checks a stored map record.
            let maps = keys::prefix(DEFAULT_TENANT, keys::Kind::Map);
            let rebase = txn.checks.iter().any(|c| matches!(c, Check::Equals(k, _) if k.starts_with(&maps)));
            if rebase {
                let mut hold = self.hold.lock().unwrap();
                hold.1 += 1;
                self.changed.notify_all();
                hold = self.changed.wait_while(hold, |h| h.0).unwrap();
                hold.1 -= 1;
                self.changed.notify_all();
            }
            self.inner.commit(txn)
        }
        fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
            self.inner.scan(prefix)
        }
        fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
            self.inner.get(key)
        }
        fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
            self.inner.snapshot()
        }
        fn describe(&self) -> String {
            "memory with held rebases".into()
        }
    }

    /// Lets held rebases go when dropped, so a failed assertion ends its
    /// test instead of leaving writers blocked behind the hold.
    struct Release<'a>(&'a HeldRebases);

    impl Drop for Release<'_> {
        fn drop(&mut self) {
            self.0.set_hold(false);
        }
    }

    /// A store of `max_versions` 2 on a backend whose rebases can be held,
    /// with map `m` at version 5: its first compaction is queued.
    fn held_compaction() -> (Arc<HeldRebases>, Arc<Storage>, Store, Arc<MapSession>) {
        let backend = Arc::new(HeldRebases::default());
        backend.set_hold(true);
        let storage = Arc::new(Storage::open(&StoreChoice::Backend(backend.clone())).unwrap());
        let store =
            Store::new(ServiceConfig { max_versions: 2, ..ServiceConfig::default() }, storage.clone());
        let session = create(&store, "m");
        for i in 0..4 {
            add_obstacle(&store, &session, 100 + i);
        }
        assert!(backend.wait_for_waiting(1), "the compactor's rebase reached the store");
        (backend, storage, store, session)
    }

    #[test]
    fn an_update_never_waits_for_its_maps_compaction() {
        let (backend, storage, store, session) = held_compaction();
        let free = TenantQuota::unlimited("t");
        // The rebase of versions 2..=4 waits in the store; the map's
        // updates go on beside it (they used to wait for the map's writer
        // lock, which the compactor held for its commit).
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::scope(|scope| {
            let _release = Release(&backend);
            scope.spawn(|| {
                for i in 4..8 {
                    let edit = [ObstacleEdit::upsert(obstacle(100 + i, 30.0 + i as f64))];
                    let v =
                        store.update_obstacles(&session, None, &edit, &CommitGate::open(), &free, &no_answer);
                    done.send(v.map(|v| v.version())).unwrap();
                }
            });
            for want in 6..=9 {
                let got = finished.recv_timeout(std::time::Duration::from_secs(10));
                assert_eq!(got, Ok(Ok(want)), "an update waited for the held compaction");
            }
        });
        let t = std::time::Instant::now();
        let loaded = loop {
            let loaded = storage.load().unwrap().maps.pop().unwrap();
            if loaded.base_version > 1 || t.elapsed() > std::time::Duration::from_secs(10) {
                break loaded;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        // The rebase went in between the updates: versions still contiguous.
        assert!(loaded.base_version >= 4, "base {}", loaded.base_version);
        assert_eq!(loaded.base_version + loaded.deltas.len() as u64, 9);
        assert_eq!(loaded.base.obstacles.len() as u64, loaded.base_version);
    }

    #[test]
    fn a_compaction_that_loses_to_a_deletion_changes_nothing() {
        let (backend, storage, store, _session) = held_compaction();
        let free = TenantQuota::unlimited("t");
        let t = Tenant::default_tenant();
        // While the rebase waits, the map is deleted and made again under
        // the same id (neither waits for the compaction): the old map's
        // base must not come back over it.
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::scope(|scope| {
            let _release = Release(&backend);
            scope.spawn(|| {
                let deleted = store.delete_map(&t, "m", None, &CommitGate::open(), &no_answer).map(drop);
                let mut fresh = one_obstacle_map();
                fresh.obstacles[0].x = 70.0;
                let made = store.create_map(&t, "m", fresh, &CommitGate::open(), &free, &no_answer).map(drop);
                done.send((deleted, made)).unwrap();
            });
            let got = finished.recv_timeout(std::time::Duration::from_secs(10));
            assert_eq!(got, Ok((Ok(()), Ok(()))), "the deletion waited for the held compaction");
        });
        assert!(backend.wait_for_waiting(0));
        // The compactor is done with the map once its queue is empty: a
        // second map's compaction queued after it lands.
        let other = create(&store, "other");
        for i in 0..4 {
            add_obstacle(&store, &other, 100 + i);
        }
        let t0 = std::time::Instant::now();
        let loaded = loop {
            let loaded = storage.load().unwrap();
            let done = loaded.maps.iter().any(|m| m.id == "other" && m.base_version > 1);
            if done || t0.elapsed() > std::time::Duration::from_secs(10) {
                break loaded;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        let m = loaded.maps.iter().find(|m| m.id == "m").unwrap();
        assert_eq!((m.base_version, m.deltas.len()), (1, 0), "the new map, untouched");
        assert_eq!(m.base.obstacles[0].x, 70.0);
        assert!(loaded.maps.iter().any(|m| m.id == "other" && m.base_version > 1), "the compactor went on");
    }
}
