//! The registry of a server's flights: every flight by id and, per map
//! session, its flights and their event channel; starting, ending and
//! forgetting flights, deleting a map with its flights, and the per-map
//! worker that syncs a map's flights after each new version.

use super::config::ServiceConfig;
use super::deadline::CommitGate;
use super::events::MapEvent;
use super::flights::{take_off, FlightSession, FlightSpec};
use super::status::{Limit, ServiceError};
use super::store::{MapSession, Store};
use dashmap::DashMap;
use std::collections::BTreeMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::{broadcast, watch};

/// The flights of one map session, and whether the map is gone.
pub struct MapFlights {
    members: Mutex<Members>,
    /// Every event of every flight on the map, for `WatchMap`.
    events: broadcast::Sender<MapEvent>,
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

    /// Every later event of the map's flights.
    pub fn subscribe(&self) -> broadcast::Receiver<MapEvent> {
        self.events.subscribe()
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
    flight_max_expansions: usize,
    by_id: DashMap<String, Arc<FlightSession>>,
    /// By the map session's creation number, made when first needed.
    by_map: DashMap<u64, Arc<MapFlights>>,
    /// Active flights, counted before registration so that concurrent
    /// starts cannot overshoot the limit.
    n_flights: AtomicUsize,
    next_flight: AtomicU64,
}

impl Flights {
    pub fn new(config: &ServiceConfig) -> Flights {
        Flights {
            max_flights: config.max_flights,
            watch_buffer: config.watch_buffer.max(1),
            flight_max_expansions: config.flight_max_expansions,
            by_id: DashMap::new(),
            by_map: DashMap::new(),
            n_flights: AtomicUsize::new(0),
            next_flight: AtomicU64::new(1),
        }
    }

    /// The flights of `map`; NOT_FOUND once the map is deleted.
    pub fn of_map(&self, map: &MapSession) -> Result<Arc<MapFlights>, ServiceError> {
        let entry = self.by_map.entry(map.created());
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
                    events: broadcast::channel(self.watch_buffer).0,
                }))
                .clone(),
        };
        Ok(found)
    }

    /// How many flights `map` has.
    pub fn count(&self, map: &MapSession) -> usize {
        let found = self.by_map.get(&map.created()).map(|f| f.value().clone());
        found.map_or(0, |f| f.members().by_id.len())
    }

    /// The flights of `map` now, by id.
    pub fn list_map(&self, map: &MapSession) -> Vec<Arc<FlightSession>> {
        let found = self.by_map.get(&map.created()).map(|f| f.value().clone());
        found.map_or_else(Vec::new, |f| f.list())
    }

    /// Every flight of the server, by id.
    pub fn list_all(&self) -> Vec<Arc<FlightSession>> {
        let mut all: Vec<Arc<FlightSession>> = self.by_id.iter().map(|f| f.value().clone()).collect();
        all.sort_by(|a, b| a.id().cmp(b.id()));
        all
    }

    /// The flight `flight_id`; an id that breaks the id rule is
    /// INVALID_ARGUMENT.
    pub fn get(&self, flight_id: &str) -> Result<Arc<FlightSession>, ServiceError> {
        tig_core::map::validate_id("flight_id", flight_id)?;
        let found = self.by_id.get(flight_id).map(|f| f.value().clone());
        found.ok_or_else(|| ServiceError::not_found("flight", flight_id))
    }

    /// Stops every replan in progress (the server is shutting down).
    pub fn cancel_all(&self) {
        for f in self.by_id.iter() {
            f.cancel();
        }
    }

    /// Deletes the map (if still at `expected`) and ends its flights, then
    /// closes the map's watch streams, so map watchers see every ENDED
    /// first. Returns how many flights ended.
    pub fn delete_map(
        &self,
        store: &Store,
        map_id: &str,
        expected: Option<u64>,
        gate: &CommitGate,
    ) -> Result<usize, ServiceError> {
        let session = store.delete_map(map_id, expected, gate)?;
        let Some((_, map_flights)) = self.by_map.remove(&session.created()) else { return Ok(0) };
        let flights: Vec<Arc<FlightSession>> = {
            let mut members = map_flights.members();
            members.deleted = true;
            std::mem::take(&mut members.by_id).into_values().collect()
        };
        for f in &flights {
            f.end();
            self.forget(None, f);
        }
        // A send fails only when nobody watches.
        let _ = map_flights.events.send(MapEvent::Deleted);
        Ok(flights.len())
    }

    /// Plans the initial path and registers the flight on `map`, if `gate`
    /// still lets it commit once the path is planned and `answer_fits`
    /// accepts the planned flight (the answer's size, checked before the
    /// commit so that a refused answer changes nothing). CPU: plans.
    pub fn start(
        &self,
        map: &MapSession,
        spec: FlightSpec,
        gate: &CommitGate,
        answer_fits: &dyn Fn(&FlightSession) -> Result<(), ServiceError>,
    ) -> Result<Arc<FlightSession>, ServiceError> {
        let latest = map.latest();
        let world = latest.map();
        world.validate_endpoint("start", &spec.start)?;
        world.validate_endpoint("goal", &spec.goal)?;
        gate.check()?;
        Limit::Flights.reserve(&self.n_flights, self.max_flights)?;
        let release = || {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
        };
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
        let id = if spec.flight_id.is_empty() {
            format!("flight-{}", self.next_flight.fetch_add(1, Ordering::Relaxed))
        } else {
            spec.flight_id.clone()
        };
        let session = FlightSession::new(
            id.clone(),
            map.id(),
            spec,
            flight,
            latest.version(),
            self.watch_buffer,
            map_flights.events.clone(),
        );
        if let Err(e) = answer_fits(&session) {
            release();
            return Err(e);
        }
        match self.by_id.entry(id.clone()) {
            dashmap::Entry::Occupied(_) => {
                release();
                return Err(ServiceError::AlreadyExists { kind: "flight", id });
            }
            dashmap::Entry::Vacant(slot) => {
                // The commit point: a caller that gave up while the path
                // was planned gets no flight.
                if let Err(e) = gate.commit() {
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
                self.by_id.remove(&id);
                release();
                return Err(ServiceError::not_found("map", map.id()));
            }
            members.by_id.insert(id.clone(), session.clone());
            // STARTED goes out under the map's flight lock, so a map watcher
            // either lists this flight in its snapshot or receives STARTED.
            session.publish_started();
        }
        // The map may have changed while the initial path was planned.
        session.sync(map, None, &[])?;
        Ok(session)
    }

    /// Ends the flight and forgets it; NOT_FOUND if it had already ended.
    pub fn end(&self, store: &Store, flight_id: &str, gate: &CommitGate) -> Result<(), ServiceError> {
        let flight = self.get(flight_id)?;
        gate.commit()?;
        if !flight.end() {
            return Err(ServiceError::not_found("flight", flight.id()));
        }
        self.forget(store.map(flight.map_id()).ok().as_deref(), &flight);
        Ok(())
    }

    /// Removes an ended flight from the registry and its map.
    fn forget(&self, map: Option<&MapSession>, flight: &FlightSession) {
        if self.by_id.remove_if(flight.id(), |_, f| std::ptr::eq(Arc::as_ptr(f), flight)).is_some() {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
        }
        if let Some(map) = map {
            if let Some(map_flights) = self.by_map.get(&map.created()).map(|f| f.value().clone()) {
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
            loop {
                tokio::select! {
                    r = changed.changed() => if r.is_err() { return },
                    _ = stop.wait_for(|s| *s) => return,
                }
                let (Some(session), Some(registry)) = (map.upgrade(), flights.upgrade()) else { return };
                let on_map = registry.list_map(&session);
                if on_map.is_empty() {
                    continue;
                }
                let pass = tokio::task::spawn_blocking(move || {
                    for f in on_map {
                        if let Err(e) = f.sync(&session, None, &[]) {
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
