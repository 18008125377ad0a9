//! The registry of a server's flights: every flight by id and, per map
//! session, its flights and its event stream ([`MapFeed`]); starting, ending
//! and forgetting flights, deleting a map with its flights, and the per-map
//! worker that syncs a map's flights after each new version.

use super::config::ServiceConfig;
use super::deadline::CommitGate;
use super::feed::{MapFeed, Reservation};
use super::flights::{take_off, FlightSession, FlightSpec};
use super::metrics::Metrics;
use super::quota::TenantQuota;
use super::status::{Limit, Quota, ServiceError};
use super::storage::{LoadedFlight, Storage, Write};
use super::store::{MapSession, Store};
use super::tenant::{Counters, Live, Scoped, Tenant};
use dashmap::DashMap;
use std::collections::BTreeMap;
use std::future::Future;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::watch;

/// The flights of one map session, whether the map is gone, and its stream.
pub struct MapFlights {
    members: Mutex<Members>,
    /// The map's versions and every event of every flight on it, for
    /// `WatchMap` (and the resume of `WatchFlight`).
    feed: Arc<MapFeed>,
}

#[derive(Default)]
struct Members {
    deleted: bool,
    by_id: BTreeMap<String, Arc<FlightSession>>,
}

impl MapFlights {
    fn members(&self) -> std::sync::MutexGuard<'_, Members> {
        self.members.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The map's flights now, by id.
    pub fn list(&self) -> Vec<Arc<FlightSession>> {
        self.members().by_id.values().cloned().collect()
    }

    /// The map's event stream.
    pub fn feed(&self) -> &Arc<MapFeed> {
        &self.feed
    }
}

/// Every flight of one server.
///
/// Locks: `by_map` is a `DashMap` (each access clones the `Arc` out), a
/// map's [`MapFlights`] lock guards its set of flights and the `deleted`
/// flag together, so no flight starts on a deleted map: a deletion marks
/// the session deleted, then takes the set under that lock; a start checks
/// the session under the same lock before it joins the set.
pub struct Flights {
    max_flights: usize,
    watch_buffer: usize,
    event_history: usize,
    flight_event_history: usize,
    flight_max_expansions: usize,
    by_id: DashMap<Scoped, Arc<FlightSession>>,
    /// By the map session's key ([`MapSession::key`]), made when first
    /// needed.
    by_map: DashMap<(Tenant, u64), Arc<MapFlights>>,
    /// Active flights, counted before registration so that concurrent
    /// starts cannot overshoot the limit.
    n_flights: AtomicUsize,
    /// The same per tenant: what the flight quota is checked against.
    tenant_flights: Live,
    /// The `N` of the next `flight-N` id the server picks, per tenant.
    next_flight: Counters,
    storage: Arc<Storage>,
    /// Where the flights count their replans.
    metrics: Metrics,
}

impl Flights {
    pub fn new(config: &ServiceConfig, storage: Arc<Storage>) -> Flights {
        Flights {
            storage,
            max_flights: config.max_flights,
            watch_buffer: config.watch_buffer.max(1),
            event_history: config.event_history,
            flight_event_history: config.flight_event_history,
            flight_max_expansions: config.flight_max_expansions,
            by_id: DashMap::new(),
            by_map: DashMap::new(),
            n_flights: AtomicUsize::new(0),
            tenant_flights: Live::default(),
            next_flight: Counters::new(1),
            metrics: config.metrics.clone(),
        }
    }

    /// Active flights of the server.
    pub fn len(&self) -> usize {
        self.n_flights.load(Ordering::Acquire)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Active flights per tenant that has any.
    pub fn tenant_counts(&self) -> Vec<(Tenant, usize)> {
        self.tenant_flights.counts()
    }

    /// The flights of `map`; NOT_FOUND once the map is deleted.
    pub fn of_map(&self, map: &MapSession) -> Result<Arc<MapFlights>, ServiceError> {
        let entry = self.by_map.entry(map.key());
        let found = match entry {
            dashmap::Entry::Occupied(e) => e.get().clone(),
            // Checked under the entry's lock, which `delete_map` takes after
            // setting the flag: no set is made for a deleted map.
            dashmap::Entry::Vacant(_) if map.is_deleted() => {
                return Err(ServiceError::not_found("map", map.id()))
            }
            dashmap::Entry::Vacant(slot) => slot
                .insert(Arc::new(MapFlights {
                    members: Mutex::new(Members::default()),
                    feed: Arc::new(self.feed_of(map).with_flight_history(self.flight_event_history)),
                }))
                .clone(),
        };
        Ok(found)
    }

    /// The event stream of `map`, new or going on from before a restart.
    fn feed_of(&self, map: &MapSession) -> MapFeed {
        let reservation = |upto| {
            Some(Reservation {
                storage: self.storage.clone(),
                tenant: map.tenant().clone(),
                map_id: map.id().to_string(),
                upto,
            })
        };
        match map.restored_seq() {
            // Version 1 is the map's creation, not an event: every later
            // version is (see `note_version`).
            None => MapFeed::continuing(1, 0, self.event_history, self.watch_buffer, reservation(0)),
            // The versions up to the latest were numbered before the restart.
            Some(last) => MapFeed::continuing(
                map.latest().version(),
                last,
                self.event_history,
                self.watch_buffer,
                reservation(last),
            ),
        }
    }

    /// Logs `map`'s versions up to its latest on its stream (a writer calls
    /// it after each commit; versions are logged once each, in order).
    pub fn note_version(&self, map: &MapSession) {
        // A map deleted meanwhile has no stream to log on.
        if let Ok(flights) = self.of_map(map) {
            flights.feed.note_version(map.latest().version());
        }
    }

    /// Registers the flights loaded from the store on their maps. A flight
    /// whose map is gone (deleted before the restart) is dropped from the
    /// store; one that cannot be rebuilt is logged and dropped too. Returns
    /// how many flights were restored. CPU: builds each flight's scene.
    pub fn restore(
        &self,
        store: &Store,
        loaded: Vec<LoadedFlight>,
        next_flight: &BTreeMap<Tenant, u64>,
    ) -> usize {
        for (tenant, &next) in next_flight {
            self.next_flight.raise(tenant, next);
        }
        let mut dropped = self.storage.write(&Tenant::default_tenant());
        let mut restored = 0;
        for f in loaded {
            let (tenant, id) = (f.tenant.clone(), f.id.clone());
            let map =
                store.map(&tenant, &f.record.map_id).ok().filter(|m| m.created() == f.record.map_created);
            let Some(map) = map else {
                dropped.join(ended(&self.storage, &tenant, &id));
                continue;
            };
            let map_flights = match self.of_map(&map) {
                Ok(m) => m,
                Err(_) => continue,
            };
            match FlightSession::restore(
                f,
                &map,
                self.watch_buffer,
                map_flights.feed.clone(),
                self.storage.clone(),
                self.metrics.clone(),
            ) {
                Ok(session) => {
                    self.n_flights.fetch_add(1, Ordering::AcqRel);
                    self.tenant_flights.add(&tenant);
                    self.by_id.insert(tenant.key(&id), session.clone());
                    map_flights.members().by_id.insert(id, session);
                    restored += 1;
                }
                Err(e) => {
                    tracing::error!(%tenant, flight = %id, error = %e, "a stored flight could not be restored; dropped");
                    dropped.join(ended(&self.storage, &tenant, &id));
                }
            }
        }
        if let Err(e) = self.storage.commit(dropped) {
            tracing::warn!(error = %e, "could not drop the stored flights of deleted maps");
        }
        restored
    }

    /// How many flights `map` has.
    pub fn count(&self, map: &MapSession) -> usize {
        let found = self.by_map.get(&map.key()).map(|f| f.value().clone());
        found.map_or(0, |f| f.members().by_id.len())
    }

    /// The flights of `map` now, by id.
    pub fn list_map(&self, map: &MapSession) -> Vec<Arc<FlightSession>> {
        let found = self.by_map.get(&map.key()).map(|f| f.value().clone());
        found.map_or_else(Vec::new, |f| f.list())
    }

    /// Every flight of `tenant`, by id.
    pub fn list_all(&self, tenant: &Tenant) -> Vec<Arc<FlightSession>> {
        let mut all: Vec<Arc<FlightSession>> =
            self.by_id.iter().filter(|f| f.key().0 == *tenant).map(|f| f.value().clone()).collect();
        all.sort_by(|a, b| a.id().cmp(b.id()));
        all
    }

    /// `tenant`'s flight `flight_id`; an id that breaks the id rule is
    /// INVALID_ARGUMENT. Another tenant's flight of that id is not found,
    /// as an id nobody used.
    pub fn get(&self, tenant: &Tenant, flight_id: &str) -> Result<Arc<FlightSession>, ServiceError> {
        tig_core::map::validate_id("flight_id", flight_id)?;
        let found = self.by_id.get(&tenant.key(flight_id)).map(|f| f.value().clone());
        found.ok_or_else(|| ServiceError::not_found("flight", flight_id))
    }

    /// Stops every replan in progress (the server is shutting down).
    pub fn cancel_all(&self) {
        for f in self.by_id.iter() {
            f.cancel();
        }
    }

    /// Deletes the map (if still at `expected`) and ends its flights, then
    /// ends the map's stream with MAP_DELETED, so map watchers see every
    /// ENDED first. Returns how many flights ended.
    pub fn delete_map(
        &self,
        store: &Store,
        tenant: &Tenant,
        map_id: &str,
        expected: Option<u64>,
        gate: &CommitGate,
        answer: &dyn Fn(usize) -> Vec<u8>,
    ) -> Result<usize, ServiceError> {
        // The flights the deletion ends, as of its commit.
        let n_ended = |map: &MapSession| answer(self.count(map));
        let session = store.delete_map(tenant, map_id, expected, gate, &n_ended)?;
        let version = session.latest().version();
        let Some((_, map_flights)) = self.by_map.remove(&session.key()) else { return Ok(0) };
        let flights: Vec<Arc<FlightSession>> = {
            let mut members = map_flights.members();
            members.deleted = true;
            std::mem::take(&mut members.by_id).into_values().collect()
        };
        for f in &flights {
            f.end();
            self.forget(None, f);
        }
        // The map's deletion is durable already; a flight record left behind
        // by a failure here belongs to no map and is dropped at the next start.
        let mut w = self.storage.write(tenant);
        for f in &flights {
            w.end_flight(f.id());
        }
        if let Err(e) = self.storage.commit(w) {
            tracing::warn!(map = %map_id, error = %e, "could not drop the stored flights of a deleted map");
        }
        map_flights.feed.deleted(version);
        Ok(flights.len())
    }

    /// Plans the initial path and registers the flight on `map`, if `gate`
    /// still lets it commit once the path is planned and `answer` accepts
    /// the planned flight: it encodes the answer (for the gate's request
    /// record) or refuses it (its size), before the commit, so that a
    /// refused answer changes nothing. CPU: plans.
    pub fn start(
        &self,
        map: &MapSession,
        spec: FlightSpec,
        gate: &CommitGate,
        answer: &dyn Fn(&FlightSession) -> Result<Vec<u8>, ServiceError>,
        quota: &TenantQuota,
    ) -> Result<Arc<FlightSession>, ServiceError> {
        let latest = map.latest();
        let world = latest.map();
        world.validate_endpoint("start", &spec.start)?;
        world.validate_endpoint("goal", &spec.goal)?;
        gate.check()?;
        Limit::Flights.reserve(&self.n_flights, self.max_flights)?;
        // The tenant's count with this flight reserved, so concurrent starts
        // cannot pass the quota together.
        let n = self.tenant_flights.add(map.tenant());
        let release = || {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
            self.tenant_flights.remove(map.tenant());
        };
        if let Err(e) = quota.admit(Quota::Flights, n) {
            release();
            return Err(e);
        }
        let flight = match take_off(world, &spec, self.flight_max_expansions, gate) {
            Ok(f) => f,
            Err(e) => {
                release();
                return Err(e);
            }
        };
        let map_flights = match self.of_map(map) {
            Ok(f) => f,
            Err(e) => {
                release();
                return Err(e);
            }
        };
        let tenant = map.tenant();
        let id = if spec.flight_id.is_empty() {
            loop {
                let id = format!("flight-{}", self.next_flight.take(tenant));
                if !self.by_id.contains_key(&tenant.key(&id)) {
                    break id;
                }
            }
        } else {
            spec.flight_id.clone()
        };
        let session = FlightSession::new(
            id.clone(),
            map,
            spec,
            flight,
            latest.version(),
            self.watch_buffer,
            map_flights.feed.clone(),
            self.storage.clone(),
            self.metrics.clone(),
        );
        let encoded = match answer(&session) {
            Ok(answer) => answer,
            Err(e) => {
                release();
                return Err(e);
            }
        };
        match self.by_id.entry(tenant.key(&id)) {
            dashmap::Entry::Occupied(_) => {
                release();
                return Err(ServiceError::AlreadyExists { kind: "flight", id });
            }
            dashmap::Entry::Vacant(slot) => {
                // The commit point: a caller that gave up while the path
                // was planned gets no flight.
                // Durable before it is visible, under the entry's lock.
                let mut w = self.storage.write(tenant);
                session.start_record(&mut w, self.next_flight.peek(tenant));
                gate.record(&mut w, || encoded);
                if let Err(e) = gate.commit().and_then(|()| Ok(self.storage.commit(w)?)) {
                    release();
                    return Err(e);
                }
                slot.insert(session.clone());
            }
        }
        {
            let mut members = map_flights.members();
            if members.deleted {
                drop(members);
                self.by_id.remove(&tenant.key(&id));
                release();
                return Err(ServiceError::not_found("map", map.id()));
            }
            members.by_id.insert(id.clone(), session.clone());
            // STARTED goes out under the map's flight lock, so a map watcher
            // either lists this flight in its snapshot or receives STARTED.
            session.publish_started();
        }
        // The map may have changed while the initial path was planned. The
        // start is durable already: a failed save of this sync is only
        // logged (the next sync computes the same again).
        match session.sync_and_save(map) {
            Err(ServiceError::Storage(e)) => {
                tracing::warn!(flight = %session.id(), error = %e, "could not save a flight's first sync")
            }
            other => {
                other?;
            }
        }
        Ok(session)
    }

    /// Ends `tenant`'s flight and forgets it, giving it back as it ended;
    /// NOT_FOUND if it had already ended. `answer` encodes the answer from
    /// the flight as of the commit (before its ENDED event), for the gate's
    /// request record.
    pub fn end(
        &self,
        store: &Store,
        tenant: &Tenant,
        flight_id: &str,
        gate: &CommitGate,
        answer: &dyn Fn(&FlightSession) -> Vec<u8>,
    ) -> Result<Arc<FlightSession>, ServiceError> {
        let flight = self.get(tenant, flight_id)?;
        gate.commit()?;
        let mut w = self.storage.write(tenant);
        w.end_flight(flight.id());
        gate.record(&mut w, || answer(&flight));
        self.storage.commit(w)?;
        if !flight.end() {
            return Err(ServiceError::not_found("flight", flight.id()));
        }
        self.forget(store.map(tenant, flight.map_id()).ok().as_deref(), &flight);
        Ok(flight)
    }

    /// Removes an ended flight from the registry and its map.
    fn forget(&self, map: Option<&MapSession>, flight: &FlightSession) {
        let key = flight.tenant().key(flight.id());
        if self.by_id.remove_if(&key, |_, f| std::ptr::eq(Arc::as_ptr(f), flight)).is_some() {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
            self.tenant_flights.remove(flight.tenant());
        }
        if let Some(map) = map {
            if let Some(map_flights) = self.by_map.get(&map.key()).map(|f| f.value().clone()) {
                map_flights.members().by_id.remove(flight.id());
            }
        }
    }

    /// Syncs `map`'s flights after each new version until the map is gone
    /// or the server stops. Bursts of versions coalesce: a sync always goes
    /// to the latest. The caller spawns it.
    pub fn worker(
        self: &Arc<Self>,
        map: &Arc<MapSession>,
        mut stop: watch::Receiver<bool>,
    ) -> impl Future<Output = ()> + Send + 'static {
        let (flights, map, mut changed) =
            (Arc::downgrade(self), Arc::downgrade(map), map.subscribe_versions());
        async move {
            // The first pass runs at once: flights restored from the store
            // check their paths on the latest map.
            let mut first = true;
            loop {
                if !std::mem::take(&mut first) {
                    tokio::select! {
                        r = changed.changed() => if r.is_err() { return },
                        _ = stop.wait_for(|s| *s) => return,
                    }
                }
                let (Some(session), Some(registry)) = (map.upgrade(), flights.upgrade()) else { return };
                // Writers note their versions; this catches any they did not.
                registry.note_version(&session);
                let on_map = registry.list_map(&session);
                if on_map.is_empty() {
                    continue;
                }
                let pass = tokio::task::spawn_blocking(move || {
                    for f in on_map {
                        if let Err(e) = f.sync_and_save(&session) {
                            if !matches!(e, ServiceError::NotFound { .. }) {
                                tracing::warn!(flight = %f.id(), error = %e, "flight sync failed");
                            }
                        }
                    }
                });
                if let Err(e) = pass.await {
                    tracing::error!(error = %e, "flight sync task failed");
                }
            }
        }
    }
}

/// The write that drops `tenant`'s stored flight `id`.
fn ended(storage: &Storage, tenant: &Tenant, id: &str) -> Write {
    let mut w = storage.write(tenant);
    w.end_flight(id);
    w
}
