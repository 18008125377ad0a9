//! Flights: one vehicle flying on one map, replanned incrementally by D-TIG
//! ([`tig_core::dynamic::Flight`]) whenever what it knows changes.
//!
//! A flight knows a subset of its map's obstacles, by mode: all of them and
//! every change at once (KNOWN); the map at take-off and later changes once
//! they are within sensor range of the reported position (PARTIAL, the
//! paper's Algorithm 2); only what came within sensor range (UNKNOWN,
//! Algorithm 3). [`FlightSession::sync`] compares that knowledge with the
//! map's latest version, hands the difference to `Flight::update` and
//! publishes what happened. It always syncs to the *latest* version, under
//! the flight's lock, so syncs are idempotent and may run in any order: a
//! flight's events come out in order and none is computed on an older map
//! than the one before it.
//!
//! Each map has one background worker ([`Flights::worker`]) that wakes on
//! every new version (coalescing bursts) and syncs the map's flights off the
//! async threads.
//!
//! What happens to a flight is published as a [`FlightEvent`], a domain
//! value shared by `Arc` with every watcher; the stream adapters convert it
//! to proto as they send it. [`Flights`] is the registry: every flight by id
//! and, per map session, its flights and their event channel.

use super::config::ServiceConfig;
use super::planning::{named_obstacles, PlanSetup};
use super::status::{Limit, ServiceError};
use super::store::{MapSession, MapVersion, ObstacleEdit, Store};
use dashmap::DashMap;
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tig_core::dynamic::{Flight, FlightParams, ObstacleChange, Replan, Update};
use tig_core::geometry::Point;
use tig_core::map::{Map, Obstacle, ObstacleId};
use tig_core::planner::NoPathReason;
use tokio::sync::{broadcast, watch};

/// What a flight knows of its map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Known,
    Partial,
    Unknown,
}

/// Why a flight cannot go on.
#[derive(Debug, Clone)]
pub enum Blocked {
    /// The goal cannot be reached on what the flight knows.
    NoPath(NoPathReason),
    /// The vehicle is inside an inflated obstacle.
    VehicleInside(ObstacleId),
}

impl Blocked {
    /// The obstacles the reason names.
    pub fn obstacles(&self) -> &[ObstacleId] {
        match self {
            Blocked::NoPath(reason) => named_obstacles(reason),
            Blocked::VehicleInside(obstacle) => std::slice::from_ref(obstacle),
        }
    }
}

impl fmt::Display for Blocked {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Blocked::NoPath(reason) => write!(f, "{reason}"),
            Blocked::VehicleInside(obstacle) => {
                write!(f, "the vehicle is inside inflated obstacle {obstacle}")
            }
        }
    }
}

/// Two reasons are the same when a client cannot tell them apart: the same
/// kind, message and obstacles (a BLOCKED event goes out only for a new one).
impl PartialEq for Blocked {
    fn eq(&self, other: &Blocked) -> bool {
        let kind = |b: &Blocked| match b {
            Blocked::NoPath(reason) => Some(std::mem::discriminant(reason)),
            Blocked::VehicleInside(_) => None,
        };
        kind(self) == kind(other)
            && self.obstacles() == other.obstacles()
            && self.to_string() == other.to_string()
    }
}

/// Where a flight is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Active,
    Blocked,
    Ended,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Active,
    Blocked(Blocked),
    Ended,
}

impl State {
    fn phase(&self) -> Phase {
        match self {
            State::Active => Phase::Active,
            State::Blocked(_) => Phase::Blocked,
            State::Ended => Phase::Ended,
        }
    }
}

/// What happened to a flight.
#[derive(Debug, Clone)]
pub enum EventKind {
    Started,
    Replanned(Replan),
    Blocked {
        reason: Blocked,
        blocked_by: Vec<ObstacleId>,
    },
    /// A blocked flight's path is clear again.
    Cleared,
    Ended,
}

/// The remaining raw and flyable paths, from the position to the goal.
#[derive(Debug, Clone)]
pub struct Paths {
    pub raw: Vec<Point>,
    pub flyable: Vec<Point>,
}

/// One published event of a flight.
#[derive(Debug, Clone)]
pub struct FlightEvent {
    pub kind: EventKind,
    pub flight_id: String,
    pub map_id: String,
    /// Per flight, +1 per published event.
    pub seq: u64,
    /// The map version the event was computed on.
    pub map_version: u64,
    pub phase: Phase,
    pub position: Point,
    /// STARTED, REPLANNED and CLEARED carry the new remaining paths.
    pub paths: Option<Paths>,
}

/// What a map's watchers receive.
#[derive(Debug, Clone)]
pub enum MapEvent {
    /// An event of one of the map's flights.
    Flight(Arc<FlightEvent>),
    /// The map was deleted: its watch streams end.
    Deleted,
}

/// A flight as it is now, borrowed under its lock (see
/// [`FlightSession::view`]).
pub struct FlightView<'a> {
    pub flight_id: &'a str,
    pub map_id: &'a str,
    pub vehicle_id: &'a str,
    pub mode: Mode,
    pub phase: Phase,
    /// Set when the phase is BLOCKED.
    pub blocked: Option<&'a Blocked>,
    pub position: Point,
    pub goal: Point,
    pub raw_path: &'a [Point],
    pub flyable_path: &'a [Point],
    pub map_version: u64,
    /// The number of the last event.
    pub seq: u64,
    pub n_known_obstacles: usize,
}

struct Inner {
    flight: Flight,
    /// The obstacles the flight knows, by id (the same as its scene's map).
    known: HashMap<ObstacleId, Obstacle>,
    /// The number of the last event.
    seq: u64,
    /// The map version the flight's path was last checked against.
    map_version: u64,
    /// The map version `known` was last brought up to (at most
    /// `map_version`: changes far from the path are learnt lazily).
    known_version: u64,
    state: State,
}

/// A flight and its event channel.
pub struct FlightSession {
    id: String,
    map_id: String,
    vehicle_id: String,
    mode: Mode,
    sensor_range_m: f64,
    /// Set when the flight ends or the server shuts down: a replan in
    /// progress gives up.
    cancel: Arc<AtomicBool>,
    /// `std::sync::Mutex`: a sync holds it for one `Flight::update`, in a
    /// blocking thread, never across an `.await`.
    inner: Mutex<Inner>,
    /// The flight's own events, for `WatchFlight`.
    events: broadcast::Sender<Arc<FlightEvent>>,
    /// The map's channel, for `WatchMap`.
    map_events: broadcast::Sender<MapEvent>,
}

/// What `StartFlight` asked for, checked.
pub struct FlightSpec {
    pub flight_id: String,
    pub vehicle_id: String,
    pub start: Point,
    pub goal: Point,
    pub mode: Mode,
    pub sensor_range_m: f64,
    pub setup: PlanSetup,
}

fn in_range(o: &Obstacle, margin: f64, at: &Point, range: f64) -> bool {
    o.ellipse().inflated(margin).signed_distance(at) <= range
}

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
        all.sort_by(|a, b| a.id.cmp(&b.id));
        all
    }

    pub fn get(&self, flight_id: &str) -> Result<Arc<FlightSession>, ServiceError> {
        let found = self.by_id.get(flight_id).map(|f| f.value().clone());
        found.ok_or_else(|| ServiceError::not_found("flight", flight_id))
    }

    /// Stops every replan in progress (the server is shutting down).
    pub fn cancel_all(&self) {
        for f in self.by_id.iter() {
            f.cancel.store(true, Ordering::Relaxed);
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
    ) -> Result<usize, ServiceError> {
        let session = store.delete_map(map_id, expected)?;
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

    /// Plans the initial path and registers the flight on `map`. CPU: plans.
    pub fn start(&self, map: &MapSession, spec: FlightSpec) -> Result<Arc<FlightSession>, ServiceError> {
        let latest = map.latest();
        let world = latest.map();
        world.validate_endpoint("start", &spec.start)?;
        world.validate_endpoint("goal", &spec.goal)?;
        let known: Vec<Obstacle> = match spec.mode {
            Mode::Known | Mode::Partial => world.obstacles.clone(),
            Mode::Unknown => world
                .obstacles
                .iter()
                .filter(|o| in_range(o, world.safety_margin, &spec.start, spec.sensor_range_m))
                .cloned()
                .collect(),
        };
        Limit::Flights.reserve(&self.n_flights, self.max_flights)?;
        let release = || {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
        };
        let cancel = Arc::new(AtomicBool::new(false));
        let mut budget = spec.setup.budget.clone();
        budget.max_expansions = budget.max_expansions.min(self.flight_max_expansions);
        budget.cancel = Some(cancel.clone());
        let params =
            FlightParams { stig: spec.setup.stig.params.clone(), smoothing: spec.setup.smoothing, budget };
        let known_map = Map { obstacles: known, ..world.clone() };
        let flight = match Flight::new(known_map, spec.start, spec.goal, params) {
            Ok(f) => f,
            Err(e) => {
                release();
                return Err(e.into());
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
            spec.flight_id
        };
        let session = Arc::new(FlightSession {
            id: id.clone(),
            map_id: map.id().to_string(),
            vehicle_id: spec.vehicle_id,
            mode: spec.mode,
            sensor_range_m: spec.sensor_range_m,
            cancel,
            inner: Mutex::new(Inner {
                known: flight.scene().map().obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect(),
                flight,
                seq: 0,
                map_version: latest.version(),
                known_version: latest.version(),
                state: State::Active,
            }),
            events: broadcast::channel(self.watch_buffer).0,
            map_events: map_flights.events.clone(),
        });
        match self.by_id.entry(id.clone()) {
            dashmap::Entry::Occupied(_) => {
                release();
                return Err(ServiceError::AlreadyExists { kind: "flight", id });
            }
            dashmap::Entry::Vacant(slot) => {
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
            let mut inner = session.lock();
            session.publish(&mut inner, EventKind::Started);
        }
        // The map may have changed while the initial path was planned.
        session.sync(map, None, &[])?;
        Ok(session)
    }

    /// Ends the flight and forgets it; NOT_FOUND if it had already ended.
    pub fn end(&self, store: &Store, flight_id: &str) -> Result<(), ServiceError> {
        let flight = self.get(flight_id)?;
        if !flight.end() {
            return Err(ServiceError::not_found("flight", flight.id.clone()));
        }
        self.forget(store.map(&flight.map_id).ok().as_deref(), &flight);
        Ok(())
    }

    /// Removes an ended flight from the registry and its map.
    fn forget(&self, map: Option<&MapSession>, flight: &FlightSession) {
        if self.by_id.remove_if(&flight.id, |_, f| std::ptr::eq(Arc::as_ptr(f), flight)).is_some() {
            self.n_flights.fetch_sub(1, Ordering::AcqRel);
        }
        if let Some(map) = map {
            if let Some(map_flights) = self.by_map.get(&map.created()).map(|f| f.value().clone()) {
                map_flights.members().by_id.remove(&flight.id);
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
                                tracing::warn!(flight = %f.id, error = %e, "flight sync failed");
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

impl FlightSession {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn map_id(&self) -> &str {
        &self.map_id
    }

    /// Every later event of this flight.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<FlightEvent>> {
        self.events.subscribe()
    }

    /// Calls `f` with the flight as it is now, under the flight's lock (so
    /// the view is consistent and nothing is copied for it).
    pub fn view<R>(&self, f: impl FnOnce(&FlightView<'_>) -> R) -> R {
        let inner = self.lock();
        f(&FlightView {
            flight_id: &self.id,
            map_id: &self.map_id,
            vehicle_id: &self.vehicle_id,
            mode: self.mode,
            phase: inner.state.phase(),
            blocked: match &inner.state {
                State::Blocked(reason) => Some(reason),
                State::Active | State::Ended => None,
            },
            position: inner.flight.position(),
            goal: inner.flight.goal(),
            raw_path: inner.flight.raw_path(),
            flyable_path: inner.flight.flyable_path(),
            map_version: inner.map_version,
            seq: inner.seq,
            n_known_obstacles: inner.known.len(),
        })
    }

    /// Bumps the sequence number and sends the event to both channels.
    fn publish(&self, inner: &mut Inner, kind: EventKind) -> Arc<FlightEvent> {
        inner.seq += 1;
        let with_paths = matches!(kind, EventKind::Started | EventKind::Replanned(_) | EventKind::Cleared);
        let ev = Arc::new(FlightEvent {
            kind,
            flight_id: self.id.clone(),
            map_id: self.map_id.clone(),
            seq: inner.seq,
            map_version: inner.map_version,
            phase: inner.state.phase(),
            position: inner.flight.position(),
            paths: with_paths.then(|| Paths {
                raw: inner.flight.raw_path().to_vec(),
                flyable: inner.flight.flyable_path().to_vec(),
            }),
        });
        // A send fails only when nobody watches; that is fine.
        let _ = self.events.send(ev.clone());
        let _ = self.map_events.send(MapEvent::Flight(ev.clone()));
        ev
    }

    /// Syncs the flight with `map`'s latest version and, when given, moves it
    /// to `position`; `own_sensed` are obstacles this vehicle reported, which
    /// it knows whatever its range. Returns the event published, if any. CPU:
    /// may replan.
    pub fn sync(
        &self,
        map: &MapSession,
        position: Option<Point>,
        own_sensed: &[ObstacleId],
    ) -> Result<Option<Arc<FlightEvent>>, ServiceError> {
        let mut inner = self.lock();
        self.sync_locked(&mut inner, map, position, own_sensed)
    }

    /// A progress report: the sensed obstacles go into the map as one new
    /// version (all flights on the map learn them), then this flight syncs
    /// with its new position. Returns the event and the map's version. All
    /// checks come first: a refused report changes nothing.
    pub fn report(
        &self,
        store: &Store,
        map: &MapSession,
        position: Option<Point>,
        sensed: &[ObstacleEdit],
    ) -> Result<(Option<Arc<FlightEvent>>, u64), ServiceError> {
        let mut inner = self.lock();
        if inner.state == State::Ended {
            return Err(ServiceError::not_found("flight", self.id.clone()));
        }
        if let Some(p) = position {
            check_position(&map.latest(), &p)?;
        }
        let own: Vec<ObstacleId> = sensed.iter().map(|c| c.id().clone()).collect();
        let version = if sensed.is_empty() {
            map.latest().version()
        } else {
            // Lock order: flight, then the map's writer. Map writers never
            // take a flight lock, so this cannot deadlock.
            store.update_obstacles(map, None, sensed)?.version()
        };
        let ev = self.sync_locked(&mut inner, map, position, &own)?;
        Ok((ev, version.max(inner.map_version)))
    }

    fn sync_locked(
        &self,
        inner: &mut Inner,
        map: &MapSession,
        position: Option<Point>,
        own_sensed: &[ObstacleId],
    ) -> Result<Option<Arc<FlightEvent>>, ServiceError> {
        if inner.state == State::Ended {
            return Err(ServiceError::not_found("flight", self.id.clone()));
        }
        // Read under the flight's lock: versions only grow, so each sync of
        // this flight sees a map at least as new as the one before.
        let latest = map.latest();
        if let Some(p) = position {
            check_position(&latest, &p)?;
        }
        // Fast path: when nothing that changed since the flight's knowledge
        // was last updated comes near its remaining path, the path is still
        // clear and the knowledge can wait until something does. This keeps
        // an update's cost proportional to the flights it touches.
        if position.is_none()
            && own_sensed.is_empty()
            && inner.state == State::Active
            && latest.version() > inner.known_version
        {
            if let Some(ids) = map.changed_since(inner.known_version) {
                if !touches_path(inner, &latest, &ids) {
                    inner.map_version = inner.map_version.max(latest.version());
                    return Ok(None);
                }
            }
        }
        let at = position.unwrap_or_else(|| inner.flight.position());
        let mut changes = if latest.version() > inner.known_version || position.is_some() {
            self.changes(&inner.known, &latest, &at, own_sensed)
        } else {
            Vec::new()
        };
        inner.map_version = inner.map_version.max(latest.version());
        inner.known_version = inner.known_version.max(latest.version());
        if changes.is_empty() && position.is_none() {
            return Ok(None);
        }
        if changes.is_empty() && matches!(inner.state, State::Blocked(_)) {
            // Without a change `Flight::update` checks only the segments
            // leaving the new position; a blocked flight needs the whole
            // remaining path checked, which re-stating a known obstacle forces.
            if let Some(o) = inner.known.values().next() {
                changes.push(ObstacleChange::Upsert(o.clone()));
            }
        }
        let update = inner.flight.update(position, &changes)?;
        for change in &changes {
            match change {
                ObstacleChange::Upsert(o) => {
                    inner.known.insert(o.id.clone(), o.clone());
                }
                ObstacleChange::Remove(id) => {
                    inner.known.remove(id);
                }
            }
        }
        let ev = match update {
            Update::Clear if matches!(inner.state, State::Blocked(_)) && !changes.is_empty() => {
                inner.state = State::Active;
                Some(self.publish(inner, EventKind::Cleared))
            }
            Update::Clear => None,
            Update::Replanned(r) => {
                inner.state = State::Active;
                Some(self.publish(inner, EventKind::Replanned(r)))
            }
            Update::Unreachable { reason, blocked_by } => {
                self.block(inner, Blocked::NoPath(reason), blocked_by)
            }
            Update::VehicleInside { obstacle } => {
                self.block(inner, Blocked::VehicleInside(obstacle.clone()), vec![obstacle])
            }
        };
        Ok(ev)
    }

    /// Enters BLOCKED; publishes only when the reason is new.
    fn block(
        &self,
        inner: &mut Inner,
        reason: Blocked,
        blocked_by: Vec<ObstacleId>,
    ) -> Option<Arc<FlightEvent>> {
        if matches!(&inner.state, State::Blocked(now) if *now == reason) {
            return None;
        }
        inner.state = State::Blocked(reason.clone());
        Some(self.publish(inner, EventKind::Blocked { reason, blocked_by }))
    }

    /// The changes that bring `known` to what the flight can know of `map`
    /// at `at`.
    fn changes(
        &self,
        known: &HashMap<ObstacleId, Obstacle>,
        map: &MapVersion,
        at: &Point,
        own_sensed: &[ObstacleId],
    ) -> Vec<ObstacleChange> {
        let margin = map.map().safety_margin;
        let range = self.sensor_range_m;
        let mut out = Vec::new();
        // What the flight should believe about one id, given the map's
        // obstacle `now` and its memory `was`.
        let target = |id: &ObstacleId, now: Option<&Obstacle>, was: Option<&Obstacle>| -> Option<Obstacle> {
            if self.mode == Mode::Known || own_sensed.contains(id) {
                return now.cloned();
            }
            if now.is_some_and(|o| in_range(o, margin, at, range)) {
                return now.cloned();
            }
            // Where it was remembered is in view and it is not there: gone.
            if was.is_some_and(|o| in_range(o, margin, at, range)) {
                return None;
            }
            was.cloned()
        };
        for o in &map.map().obstacles {
            let was = known.get(&o.id);
            if was == Some(o) {
                continue;
            }
            match target(&o.id, Some(o), was) {
                Some(t) if was != Some(&t) => out.push(ObstacleChange::Upsert(t)),
                Some(_) => {}
                None if was.is_some() => out.push(ObstacleChange::Remove(o.id.clone())),
                None => {}
            }
        }
        for (id, was) in known {
            if map.contains(id) {
                continue;
            }
            if target(id, None, Some(was)).is_none() {
                out.push(ObstacleChange::Remove(id.clone()));
            }
        }
        out
    }

    /// Ends the flight: publishes ENDED and stops a replan in progress.
    /// False if it had already ended.
    fn end(&self) -> bool {
        self.cancel.store(true, Ordering::Relaxed);
        let mut inner = self.lock();
        if inner.state == State::Ended {
            return false;
        }
        inner.state = State::Ended;
        self.publish(&mut inner, EventKind::Ended);
        true
    }
}

/// Whether any of the obstacles `ids`, as the flight knows them or as they
/// are in `map` now, inflated, has a bounding box that meets the bounding
/// box of the remaining raw and flyable paths (a conservative test: false
/// means none of them can block the path).
fn touches_path(inner: &Inner, map: &MapVersion, ids: &[ObstacleId]) -> bool {
    let mut lo = Point::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for q in inner.flight.raw_path().iter().chain(inner.flight.flyable_path()) {
        lo = Point::new(lo.x.min(q.x), lo.y.min(q.y));
        hi = Point::new(hi.x.max(q.x), hi.y.max(q.y));
    }
    let margin = map.map().safety_margin;
    ids.iter().any(|id| {
        [map.obstacle(id), inner.known.get(id)].into_iter().flatten().any(|o| {
            let (blo, bhi) = o.ellipse().inflated(margin).bounding_box();
            blo.x <= hi.x && bhi.x >= lo.x && blo.y <= hi.y && bhi.y >= lo.y
        })
    })
}

fn check_position(map: &MapVersion, p: &Point) -> Result<(), ServiceError> {
    if map.map().bounds.contains(p) {
        Ok(())
    } else {
        Err(ServiceError::invalid("position", format!("({}, {}) is outside the bounds", p.x, p.y)))
    }
}
