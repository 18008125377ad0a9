//! Durable state: what the service must find again after a restart (maps and
//! their versions, flights, the answers of writes sent with a `request_id`),
//! behind one small interface with two backends: redb on disk (the default
//! of `tig serve`) and memory (`--store memory`).
//!
//! # The interface
//!
//! A [`Backend`] is an ordered key-value map with one write operation, an
//! atomic [`Txn`]: checks (a key is absent, or holds a value), then deletes
//! and puts, all or nothing, durable when `commit` returns. That is what an
//! etcd transaction is too (compare, then put/delete), so a third backend is
//! one more file. [`Storage`] builds the service's records on it:
//!
//! | key (`keys.rs`) | value |
//! |---|---|
//! | `\0schema` | the schema version, 4 bytes big-endian |
//! | `(tenant, map, id)` | the creation number and the oldest retained version in full, in the core's map JSON form |
//! | `(tenant, head, id)` | the latest version, 8 bytes: the compare-and-set key of updates |
//! | `(tenant, delta, id, version)` | one version's obstacle changes (what changed, never the whole map) |
//! | `(tenant, flight, id)` | a flight: map, mode, sensor range, parameters, remaining raw path, last position, seq |
//! | `(tenant, known, id)` | the obstacles the flight knows, written when they change |
//! | `(tenant, request, id)` | a write's `request_id`: fingerprint, time and (once built) the answer |
//! | `(tenant, meta, name)` | counters that must not go back after a restart |
//!
//! Every key but the schema's starts with a tenant, so a tenant's records
//! never meet another's of the same id: a [`Write`] names one tenant's
//! records ([`Storage::write`]; [`Write::join`] merges writes of several
//! into one transaction), and [`Storage::load`] returns every tenant's,
//! each record tagged with its tenant. A store written before tenants were
//! kept apart wrote everything under [`DEFAULT_TENANT`], so its data is
//! tenant `default`'s, with no migration.
//!
//! Invariants: a map's versions are contiguous (the deltas after its base
//! are exactly `base + 1 ..= head`, checked at every load); an update is one
//! transaction whose check is "head is still `version - 1`", so two writers
//! can never both make version N; a write's `request_id` record, with the
//! answer as of the commit, is in the same transaction as the write, so a
//! retry after a crash never applies it twice and gets that answer. A map's deltas are its ordered sequence of changes, keyed by
//! version; a per-map event log (flight changes too) is one more kind
//! `(tenant, event, map id, seq)` with the same layout.
//!
//! Values are JSON with defaults for missing fields, so later issues can add
//! fields (zones) without a migration; a change that needs one bumps
//! [`SCHEMA_VERSION`] and adds a step to `migrate`.
//!
//! # Schema versions
//!
//! - 1: the first layout. A map record's `clearance` was written only when
//!   it was not the default of the time, `eq1`, so an absent field meant
//!   `eq1`.
//! - 2: the default clearance model became `offset` (issue 13), which would
//!   silently change what an absent field means. Maps stored before were
//!   planned and answered under `eq1` and must keep it, so this is a real
//!   migration rather than a serde default: `migrate` rewrites every
//!   version-1 map record without the field to say `"clearance": "eq1"`
//!   (`upgrade_map_json`, the same step `export::import` applies to the
//!   map lines of a version-1 export), in the transaction that writes the
//!   new schema version. A serde default alone could not tell an old `eq1`
//!   record from a new `offset` one. From version 2 on every map record
//!   states its model whatever the default (`explicit_clearance`), so a
//!   later change of the default needs no migration.

pub mod export;
pub mod keys;
pub mod memory;
pub mod redb;

use super::metrics::Metrics;
use super::tenant::Tenant;
use keys::Kind;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Arc;
use tig_core::dynamic::{Mode, ObstacleChange};
use tig_core::geometry::Point;
use tig_core::map::{Clearance, Map, Obstacle, ObstacleId};
use tig_core::planner::STigParams;
use tig_core::smoothing::SmoothParams;

/// The layout this build writes and reads (the module docs list the
/// versions).
pub const SCHEMA_VERSION: u32 = 2;

pub use super::tenant::DEFAULT_TENANT;

/// Why the store could not do what it was asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StorageError {
    /// A transaction's check failed: another writer got there first.
    #[error("the store changed under this write at {0}")]
    Conflict(String),
    /// The write failed (I/O error, read-only file system): nothing changed.
    #[error("the store cannot write: {0}")]
    Unavailable(String),
    /// The disk is full: nothing changed.
    #[error("the store's disk is full: {0}")]
    Full(String),
    /// The data file is damaged or not a store.
    #[error("{file} is corrupt or not a tig store ({detail}); the server will not start on it")]
    Corrupt { file: String, detail: String },
    /// Another process holds the store.
    #[error("{0} is in use by another process (a running tig serve holds its lock)")]
    Locked(String),
    /// Written by a newer build, or missing its schema record.
    #[error("{what} has schema version {found}; this build reads versions up to {SCHEMA_VERSION}")]
    Schema { what: String, found: String },
}

impl StorageError {
    pub fn from_io(path: &Path, e: std::io::Error) -> StorageError {
        let at = format!("{}: {e}", path.display());
        match e.kind() {
            std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded => StorageError::Full(at),
            std::io::ErrorKind::ReadOnlyFilesystem => {
                StorageError::Unavailable(format!("{at}; the data directory is on a read-only file system"))
            }
            _ => StorageError::Unavailable(at),
        }
    }
}

/// A key and its value.
pub type Entry = (Vec<u8>, Vec<u8>);

/// One key-value backend (see the module docs).
pub trait Backend: Send + Sync + 'static {
    /// Applies `txn` if every check holds, atomically; durable when it
    /// returns Ok. A failed commit changes nothing.
    fn commit(&self, txn: &Txn) -> Result<(), StorageError>;
    /// Applies `txns` in order as one write, one result per txn: each txn's
    /// checks see the txns before it in the batch; a txn whose check fails
    /// is refused alone ([`StorageError::Conflict`]) and the others go on; a
    /// write or sync that fails fails every txn of the batch, and none of
    /// them is applied. Durable when it returns. The default commits one txn
    /// after the other (same results, one write each).
    fn commit_batch(&self, txns: &[&Txn]) -> Vec<Result<(), StorageError>> {
        txns.iter().map(|txn| self.commit(txn)).collect()
    }
    /// Every entry whose key starts with `prefix`, in key order.
    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError>;
    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError>;
    /// A consistent read view of the whole store as of now: later commits
    /// are not in it. Taking one must not hold writers up for long (redb: a
    /// read transaction, which never blocks a writer; etcd: reads at one
    /// revision). Used by the online backup (`export.rs`).
    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError>;
    /// What and where it is, for logs and messages.
    fn describe(&self) -> String;
}

/// A read view of a [`Backend`] at one point in time.
pub trait Snapshot: Send {
    /// Calls `visit` with every entry whose key is at least `from`, in key
    /// order, until it returns `Ok(false)` or an error (which is returned).
    /// A visitor, not a `Vec`, so a backup of a large store streams.
    fn visit(&self, from: &[u8], visit: &mut Visitor<'_>) -> Result<(), StorageError>;
    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError>;
}

/// What [`Snapshot::visit`] calls with each key and value: `Ok(true)` for more.
pub type Visitor<'a> = dyn FnMut(&[u8], &[u8]) -> Result<bool, StorageError> + 'a;

/// A precondition of a transaction.
#[derive(Debug, Clone)]
pub enum Check {
    Absent(Vec<u8>),
    Equals(Vec<u8>, Vec<u8>),
}

impl Check {
    pub fn key(&self) -> &[u8] {
        match self {
            Check::Absent(k) | Check::Equals(k, _) => k,
        }
    }

    /// Whether the check holds when the key has `found`.
    pub fn holds(&self, found: Option<&[u8]>) -> bool {
        match self {
            Check::Absent(_) => found.is_none(),
            Check::Equals(_, want) => found == Some(want.as_slice()),
        }
    }
}

/// One atomic write: checks, then deletes (by prefix, then by key), then puts.
#[derive(Debug, Clone, Default)]
pub struct Txn {
    pub checks: Vec<Check>,
    pub delete_prefixes: Vec<Vec<u8>>,
    pub deletes: Vec<Vec<u8>>,
    pub puts: Vec<(Vec<u8>, Vec<u8>)>,
}

impl Txn {
    pub fn is_empty(&self) -> bool {
        self.checks.is_empty()
            && self.delete_prefixes.is_empty()
            && self.deletes.is_empty()
            && self.puts.is_empty()
    }
}

/// Where the service keeps its state.
#[derive(Clone)]
pub enum StoreChoice {
    /// In memory only: lost at exit.
    Memory,
    /// A redb file in this directory.
    Redb(std::path::PathBuf),
    /// A backend made by the caller (tests: a shared memory backend to
    /// restart on, or one that injects failures).
    Backend(Arc<dyn Backend>),
}

impl std::fmt::Debug for StoreChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoreChoice::Memory => write!(f, "Memory"),
            StoreChoice::Redb(dir) => write!(f, "Redb({})", dir.display()),
            StoreChoice::Backend(b) => write!(f, "Backend({})", b.describe()),
        }
    }
}

/// A map's stored base record as read by [`Storage::stored_base`], opaque:
/// what a [`Write::rebase`] checks is still there.
pub struct StoredBase(Vec<u8>);

/// A map as stored: the oldest retained version in full.
#[derive(Serialize, Deserialize)]
struct MapRecord {
    created: u64,
    base_version: u64,
    #[serde(with = "explicit_clearance")]
    map: Map,
}

/// A map in the core's JSON form with its `clearance` always written: the
/// map file format leaves out the default model, and a stored record must
/// not change meaning when the default does (schema 2, the module docs).
pub(super) mod explicit_clearance {
    use serde::{ser::Error, Deserialize, Deserializer, Serialize, Serializer};
    use tig_core::map::Map;

    pub fn serialize<S: Serializer>(map: &Map, s: S) -> Result<S::Ok, S::Error> {
        let mut v = serde_json::to_value(map).map_err(S::Error::custom)?;
        if let Some(fields) = v.as_object_mut() {
            fields.insert("clearance".into(), map.clearance.name().into());
        }
        v.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Map, D::Error> {
        Map::deserialize(d)
    }
}

/// Brings a map in the JSON form of schema `from` to [`SCHEMA_VERSION`]:
/// from 1, a map without `clearance` was planned under `eq1` (the default
/// of the time) and says so now. Idempotent; anything but an object is left
/// for the decoder to refuse.
pub(super) fn upgrade_map_json(map: &mut serde_json::Value, from: u32) {
    if from < 2 {
        if let Some(fields) = map.as_object_mut() {
            fields.entry("clearance").or_insert_with(|| Clearance::Eq1.name().into());
        }
    }
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum ChangeRecord {
    Upsert(Obstacle),
    Remove(ObstacleId),
}

/// How a flight plans, as stored.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct FlightPlanning {
    pub stig: STigParams,
    pub smoothing: Option<SmoothParams>,
    pub max_expansions: usize,
}

/// A flight as stored: enough to fly on after a restart. Whether it is
/// blocked is not stored: the first sync after the restart finds out again.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FlightRecord {
    pub map_id: String,
    /// The map session's creation number: a flight of a deleted map whose id
    /// was taken again is not the new map's.
    pub map_created: u64,
    pub vehicle_id: String,
    pub mode: Mode,
    pub sensor_range_m: f64,
    /// The remaining raw path; the first point is the last position, the
    /// last the goal.
    #[serde(with = "points")]
    pub raw_path: Vec<Point>,
    pub seq: u64,
    pub map_version: u64,
    pub known_version: u64,
    #[serde(default)]
    pub planning: FlightPlanning,
}

#[derive(Serialize, Deserialize)]
struct RequestRecord {
    fingerprint: u64,
    at_unix_ms: u64,
    /// Hex of the encoded answer; absent until the answer is built.
    #[serde(default)]
    answer: Option<String>,
}

mod points {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use tig_core::geometry::Point;

    pub fn serialize<S: Serializer>(p: &[Point], s: S) -> Result<S::Ok, S::Error> {
        p.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Point>, D::Error> {
        Ok(Vec::<[f64; 2]>::deserialize(d)?.into_iter().map(|[x, y]| Point::new(x, y)).collect())
    }
}

/// A map as loaded: its base version and the changes of every later one.
pub struct LoadedMap {
    pub tenant: Tenant,
    pub id: String,
    pub created: u64,
    pub base_version: u64,
    pub base: Map,
    /// `(version, changes)`, versions `base_version + 1 ..` in order.
    pub deltas: Vec<(u64, Vec<ObstacleChange>)>,
    /// At least the last number of the map's event sequence given out
    /// before the restart (0 when none was).
    pub feed_mark: u64,
}

pub struct LoadedFlight {
    pub tenant: Tenant,
    pub id: String,
    pub record: FlightRecord,
    pub known: Vec<Obstacle>,
}

pub struct LoadedRequest {
    pub tenant: Tenant,
    pub id: String,
    pub fingerprint: u64,
    pub at_unix_ms: u64,
    /// `None`: the write was applied but its answer was not saved.
    pub answer: Option<Vec<u8>>,
}

/// Everything a server starts from: every tenant's records, each tagged
/// with its tenant.
#[derive(Default)]
pub struct Loaded {
    pub maps: Vec<LoadedMap>,
    pub flights: Vec<LoadedFlight>,
    pub requests: Vec<LoadedRequest>,
    /// Per tenant: the next map creation number.
    pub next_created: BTreeMap<Tenant, u64>,
    /// Per tenant: the next number of a server-picked flight id.
    pub next_flight: BTreeMap<Tenant, u64>,
}

/// The service's records on a [`Backend`].
pub struct Storage {
    backend: Arc<dyn Backend>,
    /// Whether the last commit went through (false after an I/O failure or
    /// a full disk): health follows it.
    writable: tokio::sync::watch::Sender<bool>,
    /// Where the time of each commit is recorded.
    metrics: Metrics,
}

impl Storage {
    /// Opens the store `choice` names, checking (and migrating) its schema.
    pub fn open(choice: &StoreChoice) -> Result<Storage, StorageError> {
        let backend: Arc<dyn Backend> = match choice {
            StoreChoice::Memory => Arc::new(memory::MemoryBackend::new()),
            StoreChoice::Redb(dir) => Arc::new(redb::RedbBackend::open(dir)?),
            StoreChoice::Backend(b) => b.clone(),
        };
        let storage =
            Storage { backend, writable: tokio::sync::watch::channel(true).0, metrics: Metrics::default() };
        storage.check_schema()?;
        Ok(storage)
    }

    /// The same store, recording how long each commit takes into `metrics`.
    pub fn measured(self, metrics: Metrics) -> Storage {
        Storage { metrics, ..self }
    }

    pub fn describe(&self) -> String {
        self.backend.describe()
    }

    fn check_schema(&self) -> Result<(), StorageError> {
        let what = self.describe();
        match self.backend.get(keys::SCHEMA)? {
            None => {
                if !self.backend.scan(b"")?.is_empty() {
                    return Err(StorageError::Schema { what, found: "none (not a tig store?)".into() });
                }
                let mut txn = Txn::default();
                txn.checks.push(Check::Absent(keys::SCHEMA.to_vec()));
                txn.puts.push((keys::SCHEMA.to_vec(), SCHEMA_VERSION.to_be_bytes().to_vec()));
                self.backend.commit(&txn)
            }
            Some(v) => {
                let found = <[u8; 4]>::try_from(v.as_slice()).map(u32::from_be_bytes).map_err(|_| {
                    StorageError::Schema { what: what.clone(), found: format!("{} bytes", v.len()) }
                })?;
                if found > SCHEMA_VERSION {
                    return Err(StorageError::Schema { what, found: found.to_string() });
                }
                migrate(&*self.backend, found)
            }
        }
    }

    /// A new write of `tenant`'s records on this store.
    pub fn write(&self, tenant: &Tenant) -> Write {
        Write { tenant: tenant.clone(), txn: Txn::default() }
    }

    /// Commits `w` (nothing to do when it is empty).
    pub fn commit(&self, w: Write) -> Result<(), StorageError> {
        if w.txn.is_empty() {
            return Ok(());
        }
        let started = std::time::Instant::now();
        let result = self.backend.commit(&w.txn);
        self.metrics.store_commit(started.elapsed());
        self.observe(result)
    }

    fn observe(&self, r: Result<(), StorageError>) -> Result<(), StorageError> {
        let ok = match &r {
            Ok(()) => true,
            Err(StorageError::Unavailable(_) | StorageError::Full(_)) => false,
            // A lost compare-and-set says nothing about the disk.
            Err(_) => return r,
        };
        self.writable.send_if_modified(|w| std::mem::replace(w, ok) != ok);
        r
    }

    /// A consistent read view of the whole store (every tenant), for a
    /// backup ([`export::export`]); writers go on beside it.
    pub fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        self.backend.snapshot()
    }

    /// Whether the store can write, now and on every change.
    pub fn writable(&self) -> tokio::sync::watch::Receiver<bool> {
        self.writable.subscribe()
    }

    /// Map `id`'s stored base record as it is now, for a [`Write::rebase`]
    /// to check; `None` when the map is not stored.
    pub fn stored_base(&self, tenant: &Tenant, id: &str) -> Result<Option<StoredBase>, StorageError> {
        Ok(self.backend.get(&keys::key(tenant.as_str(), Kind::Map, id))?.map(StoredBase))
    }

    /// A small write that tells whether the store can write again.
    pub fn probe(&self) -> Result<(), StorageError> {
        let mut txn = Txn::default();
        // Under the default tenant's counters: a key of the server, read by
        // no one.
        txn.puts.push((keys::key(DEFAULT_TENANT, Kind::Meta, "probe"), unix_secs().to_be_bytes().to_vec()));
        self.observe(self.backend.commit(&txn))
    }

    /// Everything stored, of every tenant, checked: versions contiguous,
    /// records readable. One scan of the whole store (so one consistent
    /// read), then each tenant's records from it.
    pub fn load(&self) -> Result<Loaded, StorageError> {
        let all: BTreeMap<Vec<u8>, Vec<u8>> = self.backend.scan(b"")?.into_iter().collect();
        let mut tenants = BTreeSet::new();
        for k in all.keys() {
            // The schema key starts with a 0 byte: no tenant's.
            if let Some(end) = k.iter().position(|&b| b == 0).filter(|&end| end > 0) {
                let name = std::str::from_utf8(&k[..end]).map_err(|_| StorageError::Corrupt {
                    file: self.describe(),
                    detail: format!("{}: the tenant is not UTF-8", keys::show(k)),
                })?;
                tenants.insert(name.to_string());
            }
        }
        let mut loaded = Loaded::default();
        for name in tenants {
            self.load_tenant(&Scan(&all), &Tenant::new(&name), &mut loaded)?;
        }
        Ok(loaded)
    }

    /// Adds `tenant`'s records in `all` to `loaded`.
    fn load_tenant(&self, all: &Scan<'_>, tenant: &Tenant, loaded: &mut Loaded) -> Result<(), StorageError> {
        let t = tenant.as_str();
        let what = self.describe();
        let corrupt = |key: &[u8], detail: String| StorageError::Corrupt {
            file: what.clone(),
            detail: format!("{}: {detail}", keys::show(key)),
        };
        let mut next_created = 0;
        let map_prefix = keys::prefix(t, Kind::Map);
        for (k, v) in all.scan(&map_prefix) {
            let id = keys::id_of(&map_prefix, k).ok_or_else(|| corrupt(k, "bad key".into()))?;
            let rec: MapRecord = serde_json::from_slice(v).map_err(|e| corrupt(k, e.to_string()))?;
            let head_key = keys::key(t, Kind::Head, &id);
            let head = all.get(&head_key).ok_or_else(|| corrupt(&head_key, "missing".into()))?;
            let head =
                u64::from_be_bytes(head.try_into().map_err(|_| corrupt(&head_key, "not 8 bytes".into()))?);
            let delta_prefix = keys::seq_prefix(t, Kind::Delta, &id);
            let mut deltas = Vec::new();
            for (dk, dv) in all.scan(&delta_prefix) {
                let version = keys::seq_of(&delta_prefix, dk).ok_or_else(|| corrupt(dk, "bad key".into()))?;
                let expected = rec.base_version + 1 + deltas.len() as u64;
                if version != expected {
                    return Err(corrupt(dk, format!("version {version} where {expected} was due")));
                }
                let changes: Vec<ChangeRecord> =
                    serde_json::from_slice(dv).map_err(|e| corrupt(dk, e.to_string()))?;
                deltas.push((version, changes.into_iter().map(ChangeRecord::into_change).collect()));
            }
            let last = rec.base_version + deltas.len() as u64;
            if last != head {
                return Err(corrupt(&head_key, format!("head {head}, stored versions end at {last}")));
            }
            let feed_key = keys::key(t, Kind::Feed, &id);
            let feed_mark = match all.get(&feed_key) {
                Some(v) => {
                    u64::from_be_bytes(v.try_into().map_err(|_| corrupt(&feed_key, "not 8 bytes".into()))?)
                }
                None => 0,
            };
            next_created = u64::max(next_created, rec.created + 1);
            loaded.maps.push(LoadedMap {
                tenant: tenant.clone(),
                id,
                created: rec.created,
                base_version: rec.base_version,
                base: rec.map,
                deltas,
                feed_mark,
            });
        }
        let flight_prefix = keys::prefix(t, Kind::Flight);
        for (k, v) in all.scan(&flight_prefix) {
            let id = keys::id_of(&flight_prefix, k).ok_or_else(|| corrupt(k, "bad key".into()))?;
            let record: FlightRecord = serde_json::from_slice(v).map_err(|e| corrupt(k, e.to_string()))?;
            let known_key = keys::key(t, Kind::Known, &id);
            let known = match all.get(&known_key) {
                Some(v) => serde_json::from_slice(v).map_err(|e| corrupt(&known_key, e.to_string()))?,
                None => Vec::new(),
            };
            loaded.flights.push(LoadedFlight { tenant: tenant.clone(), id, record, known });
        }
        let request_prefix = keys::prefix(t, Kind::Request);
        for (k, v) in all.scan(&request_prefix) {
            let id = keys::id_of(&request_prefix, k).ok_or_else(|| corrupt(k, "bad key".into()))?;
            let rec: RequestRecord = serde_json::from_slice(v).map_err(|e| corrupt(k, e.to_string()))?;
            let answer = rec
                .answer
                .map(|h| from_hex(&h).ok_or_else(|| corrupt(k, "bad answer".into())))
                .transpose()?;
            loaded.requests.push(LoadedRequest {
                tenant: tenant.clone(),
                id,
                fingerprint: rec.fingerprint,
                at_unix_ms: rec.at_unix_ms,
                answer,
            });
        }
        let mut next_flight = 0;
        for (name, slot) in [("next_created", &mut next_created), ("next_flight", &mut next_flight)] {
            let key = keys::key(t, Kind::Meta, name);
            if let Some(v) = all.get(&key) {
                let n = u64::from_be_bytes(v.try_into().map_err(|_| corrupt(&key, "not 8 bytes".into()))?);
                *slot = (*slot).max(n);
            }
        }
        loaded.next_created.insert(tenant.clone(), next_created);
        loaded.next_flight.insert(tenant.clone(), next_flight);
        Ok(())
    }
}

/// The whole store as read by one scan, looked up as the backend would be.
struct Scan<'a>(&'a BTreeMap<Vec<u8>, Vec<u8>>);

impl<'a> Scan<'a> {
    /// Every entry whose key starts with `prefix`, in key order.
    fn scan<'p>(&self, prefix: &'p [u8]) -> impl Iterator<Item = (&'a [u8], &'a [u8])> + 'p
    where
        'a: 'p,
    {
        self.0
            .range(prefix.to_vec()..)
            .take_while(move |(k, _)| k.starts_with(prefix))
            .map(|(k, v)| (k.as_slice(), v.as_slice()))
    }

    fn get(&self, key: &[u8]) -> Option<&'a [u8]> {
        self.0.get(key).map(Vec::as_slice)
    }
}

/// Brings a store written with schema `found` to [`SCHEMA_VERSION`]: the
/// records each step changes and the new schema key in one transaction,
/// checked against the schema key it read, so a store is migrated once and
/// never half (the module docs list the steps).
fn migrate(backend: &dyn Backend, found: u32) -> Result<(), StorageError> {
    debug_assert!(found <= SCHEMA_VERSION);
    if found == SCHEMA_VERSION {
        return Ok(());
    }
    let mut txn = Txn::default();
    txn.checks.push(Check::Equals(keys::SCHEMA.to_vec(), found.to_be_bytes().to_vec()));
    for (k, v) in backend.scan(b"")? {
        if !keys::is_kind(&k, Kind::Map) {
            continue;
        }
        let corrupt = |detail: String| StorageError::Corrupt {
            file: backend.describe(),
            detail: format!("{}: {detail} (migrating from schema {found})", keys::show(&k)),
        };
        let mut rec: serde_json::Value = serde_json::from_slice(&v).map_err(|e| corrupt(e.to_string()))?;
        let map = rec.get_mut("map").ok_or_else(|| corrupt("no map".into()))?;
        upgrade_map_json(map, found);
        let upgraded: MapRecord = serde_json::from_value(rec).map_err(|e| corrupt(e.to_string()))?;
        txn.puts.push((k, json(&upgraded)));
    }
    txn.puts.push((keys::SCHEMA.to_vec(), SCHEMA_VERSION.to_be_bytes().to_vec()));
    backend.commit(&txn)
}

impl ChangeRecord {
    fn from_change(c: &ObstacleChange) -> ChangeRecord {
        match c {
            ObstacleChange::Upsert(o) => ChangeRecord::Upsert(o.clone()),
            ObstacleChange::Remove(id) => ChangeRecord::Remove(id.clone()),
        }
    }

    fn into_change(self) -> ObstacleChange {
        match self {
            ChangeRecord::Upsert(o) => ObstacleChange::Upsert(o),
            ChangeRecord::Remove(id) => ObstacleChange::Remove(id),
        }
    }
}

fn unix_secs() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

fn json<T: Serialize>(v: &T) -> Vec<u8> {
    // Only maps, numbers, strings and finite floats are stored: they always
    // serialise (validated geometry is finite).
    serde_json::to_vec(v).unwrap_or_default()
}

fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn from_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok()).collect()
}

/// The records of one write, committed together by [`Storage::commit`].
pub struct Write {
    tenant: Tenant,
    txn: Txn,
}

impl Write {
    /// Whose records this write's methods name.
    pub fn tenant(&self) -> &Tenant {
        &self.tenant
    }

    /// Whether it holds nothing to commit.
    pub fn is_empty(&self) -> bool {
        self.txn.is_empty()
    }

    /// Adds `other`'s records (of its own tenant) to this write, to commit
    /// in one transaction: housekeeping that spans tenants.
    pub fn join(&mut self, other: Write) -> &mut Self {
        let Txn { checks, delete_prefixes, deletes, puts } = other.txn;
        self.txn.checks.extend(checks);
        self.txn.delete_prefixes.extend(delete_prefixes);
        self.txn.deletes.extend(deletes);
        self.txn.puts.extend(puts);
        self
    }
    /// A new map at version 1.
    pub fn create_map(&mut self, id: &str, created: u64, map: &Map) -> &mut Self {
        let t = self.tenant.as_str();
        self.txn.checks.push(Check::Absent(keys::key(t, Kind::Head, id)));
        self.txn.puts.push((
            keys::key(t, Kind::Map, id),
            json(&MapRecord { created, base_version: 1, map: map.clone() }),
        ));
        self.txn.puts.push((keys::key(t, Kind::Head, id), 1u64.to_be_bytes().to_vec()));
        self.txn.puts.push((keys::key(t, Kind::Meta, "next_created"), (created + 1).to_be_bytes().to_vec()));
        self
    }

    /// Version `version` of map `id`, made by `changes` from `version - 1`:
    /// refused (a conflict) unless the stored head is `version - 1`.
    pub fn append_version(&mut self, id: &str, version: u64, changes: &[ObstacleChange]) -> &mut Self {
        let t = self.tenant.as_str();
        let head = keys::key(t, Kind::Head, id);
        self.txn.checks.push(Check::Equals(head.clone(), (version - 1).to_be_bytes().to_vec()));
        let records: Vec<ChangeRecord> = changes.iter().map(ChangeRecord::from_change).collect();
        self.txn.puts.push((keys::seq_key(t, Kind::Delta, id, version), json(&records)));
        self.txn.puts.push((head, version.to_be_bytes().to_vec()));
        self
    }

    /// Makes `map` (version `base_version` of `id`) the stored base and drops
    /// the deltas from `from` up to it: retention, so a map's records stay
    /// bounded by the versions kept. Refused (a conflict) unless the stored
    /// base is still `stored`: a compare-and-set, so a rebase needs no lock
    /// against the map's deletion.
    pub fn rebase(
        &mut self,
        id: &str,
        stored: StoredBase,
        from: u64,
        base_version: u64,
        created: u64,
        map: &Map,
    ) -> &mut Self {
        let t = self.tenant.as_str();
        self.txn.checks.push(Check::Equals(keys::key(t, Kind::Map, id), stored.0));
        self.txn.puts.push((
            keys::key(t, Kind::Map, id),
            json(&MapRecord { created, base_version, map: map.clone() }),
        ));
        for v in from..=base_version {
            self.txn.deletes.push(keys::seq_key(t, Kind::Delta, id, v));
        }
        self
    }

    /// Removes map `id` with all its versions.
    pub fn delete_map(&mut self, id: &str) -> &mut Self {
        let t = self.tenant.as_str();
        self.txn.deletes.push(keys::key(t, Kind::Map, id));
        self.txn.deletes.push(keys::key(t, Kind::Head, id));
        self.txn.deletes.push(keys::key(t, Kind::Feed, id));
        self.txn.delete_prefixes.push(keys::seq_prefix(t, Kind::Delta, id));
        self
    }

    /// Reserves the numbers of map `id`'s event sequence up to `upto`.
    pub fn reserve_feed(&mut self, id: &str, upto: u64) -> &mut Self {
        self.txn.puts.push((keys::key(self.tenant.as_str(), Kind::Feed, id), upto.to_be_bytes().to_vec()));
        self
    }

    /// Stores flight `id`; `known` when what it knows changed.
    pub fn put_flight(&mut self, id: &str, record: &FlightRecord, known: Option<&[&Obstacle]>) -> &mut Self {
        let t = self.tenant.as_str();
        self.txn.puts.push((keys::key(t, Kind::Flight, id), json(record)));
        if let Some(known) = known {
            self.txn.puts.push((keys::key(t, Kind::Known, id), json(&known)));
        }
        self
    }

    /// A new flight: as [`Write::put_flight`], and the id counter.
    pub fn start_flight(
        &mut self,
        id: &str,
        record: &FlightRecord,
        known: &[&Obstacle],
        next: u64,
    ) -> &mut Self {
        let t = self.tenant.as_str().to_string();
        self.txn.checks.push(Check::Absent(keys::key(&t, Kind::Flight, id)));
        self.txn.puts.push((keys::key(&t, Kind::Meta, "next_flight"), next.to_be_bytes().to_vec()));
        self.put_flight(id, record, Some(known))
    }

    /// Removes flight `id`.
    pub fn end_flight(&mut self, id: &str) -> &mut Self {
        let t = self.tenant.as_str();
        self.txn.deletes.push(keys::key(t, Kind::Flight, id));
        self.txn.deletes.push(keys::key(t, Kind::Known, id));
        self
    }

    /// The `request_id` record of this write (`answer` once it is built).
    pub fn request(
        &mut self,
        id: &str,
        fingerprint: u64,
        at_unix_ms: u64,
        answer: Option<&[u8]>,
    ) -> &mut Self {
        let rec = RequestRecord { fingerprint, at_unix_ms, answer: answer.map(to_hex) };
        self.txn.puts.push((keys::key(self.tenant.as_str(), Kind::Request, id), json(&rec)));
        self
    }

    /// Forgets a `request_id` (expired or pushed out of the log's budget).
    pub fn forget_request(&mut self, id: &str) -> &mut Self {
        self.txn.deletes.push(keys::key(self.tenant.as_str(), Kind::Request, id));
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::map::Bounds;

    /// A valid map with `n` small obstacles (the export's tests use it too).
    pub(super) fn map(n: i64) -> Map {
        Map {
            name: "m".into(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 1.0,
            clearance: Default::default(),
            obstacles: (0..n)
                .map(|i| Obstacle {
                    id: ObstacleId::Int(i),
                    x: 10.0 + i as f64,
                    y: 50.0,
                    a: 1.0,
                    b: 1.0,
                    theta: 0.0,
                })
                .collect(),
        }
    }

    #[test]
    fn versions_are_one_compare_and_set_and_load_back_contiguous() {
        let s = Storage::open(&StoreChoice::Memory).unwrap();
        let t = Tenant::default_tenant();
        let mut w = s.write(&t);
        w.create_map("m/1", 0, &map(1));
        s.commit(w).unwrap();
        let change = [ObstacleChange::Remove(ObstacleId::Int(0))];
        let mut w = s.write(&t);
        w.append_version("m/1", 2, &change);
        s.commit(w).unwrap();
        // A second writer that also read version 1 loses.
        let mut w = s.write(&t);
        w.append_version("m/1", 2, &change);
        assert!(matches!(s.commit(w), Err(StorageError::Conflict(_))));
        let mut w = s.write(&t);
        w.create_map("m/1", 1, &map(2));
        assert!(matches!(s.commit(w), Err(StorageError::Conflict(_))), "an id is created once");
        let loaded = s.load().unwrap();
        assert_eq!(loaded.maps.len(), 1);
        let m = &loaded.maps[0];
        assert_eq!((m.id.as_str(), m.base_version, m.deltas.len()), ("m/1", 1, 1));
        assert_eq!(m.deltas[0], (2, change.to_vec()));
        assert_eq!(loaded.next_created.get(&t), Some(&1));
    }

    #[test]
    fn tenants_keep_their_own_records_under_the_same_ids() {
        let s = Storage::open(&StoreChoice::Memory).unwrap();
        let (a, b) = (Tenant::new("a"), Tenant::new("b"));
        for (t, n) in [(&a, 1), (&b, 2)] {
            let mut w = s.write(t);
            w.create_map("depot", 0, &map(n));
            w.request("r", n as u64, 0, None);
            s.commit(w).unwrap();
        }
        // Another tenant's id is no conflict; the same tenant's is.
        let mut w = s.write(&a);
        w.create_map("depot", 1, &map(3));
        assert!(matches!(s.commit(w), Err(StorageError::Conflict(_))));
        let mut w = s.write(&b);
        w.append_version("depot", 2, &[ObstacleChange::Remove(ObstacleId::Int(1))]);
        // Housekeeping of several tenants commits as one transaction.
        let mut other = s.write(&a);
        other.forget_request("r");
        w.join(other);
        s.commit(w).unwrap();
        let loaded = s.load().unwrap();
        let maps: Vec<(&str, usize, usize)> =
            loaded.maps.iter().map(|m| (m.tenant.as_str(), m.base.obstacles.len(), m.deltas.len())).collect();
        assert_eq!(maps, vec![("a", 1, 0), ("b", 2, 1)]);
        let requests: Vec<(&str, u64)> =
            loaded.requests.iter().map(|r| (r.tenant.as_str(), r.fingerprint)).collect();
        assert_eq!(requests, vec![("b", 2)]);
        assert_eq!((loaded.next_created.get(&a), loaded.next_created.get(&b)), (Some(&1), Some(&1)));
    }

    #[test]
    fn a_gap_in_the_versions_is_corruption_naming_the_map() {
        let backend = Arc::new(memory::MemoryBackend::new());
        let s = Storage::open(&StoreChoice::Backend(backend.clone())).unwrap();
        let t = Tenant::default_tenant();
        for v in 1..=3 {
            let mut w = s.write(&t);
            if v == 1 {
                w.create_map("m", 0, &map(1));
            } else {
                w.append_version("m", v, &[]);
            }
            s.commit(w).unwrap();
        }
        let mut txn = Txn::default();
        txn.deletes.push(keys::seq_key(DEFAULT_TENANT, Kind::Delta, "m", 2));
        backend.commit(&txn).unwrap();
        let e = s.load().err().unwrap();
        assert!(matches!(e, StorageError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains("default/delta/m"), "{e}");
    }

    #[test]
    fn a_newer_schema_or_a_foreign_store_is_refused() {
        let backend = Arc::new(memory::MemoryBackend::new());
        let mut txn = Txn::default();
        txn.puts.push((keys::SCHEMA.to_vec(), (SCHEMA_VERSION + 1).to_be_bytes().to_vec()));
        backend.commit(&txn).unwrap();
        let e = Storage::open(&StoreChoice::Backend(backend)).err().unwrap();
        assert!(matches!(e, StorageError::Schema { .. }), "{e}");
        let backend = Arc::new(memory::MemoryBackend::new());
        let mut txn = Txn::default();
        txn.puts.push((b"other".to_vec(), b"x".to_vec()));
        backend.commit(&txn).unwrap();
        assert!(Storage::open(&StoreChoice::Backend(backend)).is_err());
    }

    /// A map record as schema 1 wrote it: `clearance` only when it was not
    /// that schema's default (`eq1`).
    pub(super) fn schema_1_map_record(name: &str, clearance: Option<&str>) -> String {
        let clearance = clearance.map_or(String::new(), |c| format!(r#""clearance":"{c}","#));
        format!(
            r#"{{"created":0,"base_version":1,"map":{{"name":"{name}","bounds":[0.0,0.0,100.0,100.0],"safety_margin":1.0,{clearance}"obstacles":[{{"id":0,"x":50.0,"y":50.0,"a":20.0,"b":2.0,"theta":0.3}}]}}}}"#
        )
    }

    #[test]
    fn a_schema_1_store_keeps_eq1_for_its_maps_and_new_maps_are_offset() {
        let backend = Arc::new(memory::MemoryBackend::new());
        let mut txn = Txn::default();
        txn.puts.push((keys::SCHEMA.to_vec(), 1u32.to_be_bytes().to_vec()));
        for (tenant, id, clearance) in [("default", "old", None), ("acme", "chosen", Some("offset"))] {
            let record = schema_1_map_record(id, clearance);
            txn.puts.push((keys::key(tenant, Kind::Map, id), record.into_bytes()));
            txn.puts.push((keys::key(tenant, Kind::Head, id), 1u64.to_be_bytes().to_vec()));
        }
        backend.commit(&txn).unwrap();
        let s = Storage::open(&StoreChoice::Backend(backend.clone())).unwrap();
        assert_eq!(backend.get(keys::SCHEMA).unwrap(), Some(SCHEMA_VERSION.to_be_bytes().to_vec()));
        let old = backend.get(&keys::key("default", Kind::Map, "old")).unwrap().unwrap();
        assert!(String::from_utf8(old).unwrap().contains(r#""clearance":"eq1""#), "the model is recorded");
        let mut w = s.write(&Tenant::default_tenant());
        w.create_map("new", 1, &map(1));
        s.commit(w).unwrap();
        let new = backend.get(&keys::key("default", Kind::Map, "new")).unwrap().unwrap();
        assert!(String::from_utf8(new).unwrap().contains(r#""clearance":"offset""#), "written explicitly");
        let clearances = |s: &Storage| -> Vec<(String, Clearance)> {
            s.load().unwrap().maps.into_iter().map(|m| (m.id, m.base.clearance)).collect()
        };
        let want = vec![
            ("chosen".to_string(), Clearance::Offset),
            ("new".to_string(), Clearance::Offset),
            ("old".to_string(), Clearance::Eq1),
        ];
        assert_eq!(clearances(&s), want);
        // Opening again migrates nothing more.
        let again = Storage::open(&StoreChoice::Backend(backend)).unwrap();
        assert_eq!(clearances(&again), want);
    }

    #[test]
    fn a_schema_1_map_record_that_does_not_decode_fails_the_migration_naming_it() {
        let backend = Arc::new(memory::MemoryBackend::new());
        let mut txn = Txn::default();
        txn.puts.push((keys::SCHEMA.to_vec(), 1u32.to_be_bytes().to_vec()));
        txn.puts.push((keys::key("default", Kind::Map, "bad"), br#"{"created":0}"#.to_vec()));
        backend.commit(&txn).unwrap();
        let e = Storage::open(&StoreChoice::Backend(backend.clone())).err().unwrap();
        assert!(matches!(e, StorageError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains("default/map/bad"), "{e}");
        assert_eq!(backend.get(keys::SCHEMA).unwrap(), Some(1u32.to_be_bytes().to_vec()), "nothing changed");
    }

    fn put(key: &str, value: &str) -> Txn {
        Txn { puts: vec![(key.into(), value.into())], ..Txn::default() }
    }

    /// The rules of [`Backend::commit_batch`], on `backend`.
    pub(super) fn assert_batch_rules(backend: &dyn Backend) {
        backend.commit(&put("k/old", "0")).unwrap();
        let mut first = put("k/1", "a");
        first.checks.push(Check::Absent(b"k/1".to_vec()));
        // Sees `first`: the key is no longer absent.
        let mut second = put("k/1", "b");
        second.checks.push(Check::Absent(b"k/1".to_vec()));
        // Sees `first`'s value.
        let mut third = put("k/2", "c");
        third.checks.push(Check::Equals(b"k/1".to_vec(), b"a".to_vec()));
        // Refused alone: nothing of it is written.
        let mut fourth = put("k/4", "d");
        fourth.checks.push(Check::Equals(b"k/3".to_vec(), b"x".to_vec()));
        // Deletes what `third` wrote, and the prefix of what was there before.
        let mut fifth = put("k/5", "e");
        fifth.deletes.push(b"k/2".to_vec());
        fifth.delete_prefixes.push(b"k/o".to_vec());
        let results = backend.commit_batch(&[&first, &second, &third, &fourth, &fifth]);
        let shown: Vec<String> = results
            .iter()
            .map(|r| match r {
                Ok(()) => "ok".into(),
                Err(StorageError::Conflict(at)) => format!("conflict {at}"),
                Err(e) => format!("error {e}"),
            })
            .collect();
        assert_eq!(shown, ["ok", "conflict k/1", "ok", "conflict k/3", "ok"]);
        let all: Vec<(String, String)> = backend
            .scan(b"k/")
            .unwrap()
            .into_iter()
            .map(|(k, v)| (String::from_utf8(k).unwrap(), String::from_utf8(v).unwrap()))
            .collect();
        assert_eq!(all, [("k/1".to_string(), "a".to_string()), ("k/5".to_string(), "e".to_string())]);
    }

    #[test]
    fn a_memory_batch_follows_the_txn_rules() {
        assert_batch_rules(&memory::MemoryBackend::new());
    }

    #[test]
    fn hex_round_trips() {
        let bytes: Vec<u8> = (0..=255).collect();
        assert_eq!(from_hex(&to_hex(&bytes)), Some(bytes));
        assert_eq!(from_hex("abc"), None);
        assert_eq!(from_hex("zz"), None);
    }
}
