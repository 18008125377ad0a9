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
//! Each map has one background worker ([`flight_worker`]) that wakes on every
//! new version (coalescing bursts) and syncs the map's flights off the async
//! threads.

use super::convert::{
    pb_duration, pb_no_path, pb_obstacle_id, pb_point, pb_points, pb_vehicle_inside, PlanSetup,
};
use super::pb;
use super::status::{Limit, ServiceError};
use super::store::{Change, MapEvent, MapSession, MapVersion, Store};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, Weak};
use tig_core::dynamic::{Flight, FlightParams, ObstacleChange, ReplanKind, Sensor, Update};
use tig_core::geometry::Point;
use tig_core::map::{Obstacle, ObstacleId};
use tokio::sync::{broadcast, watch};

/// What a flight knows of its map: the core's rule ([`tig_core::dynamic::knowledge`]).
pub use tig_core::dynamic::Mode;

/// The API's name of a flight's mode.
pub fn mode_to_pb(mode: Mode) -> pb::FlightMode {
    match mode {
        Mode::Known => pb::FlightMode::Known,
        Mode::Partial => pb::FlightMode::Partial,
        Mode::Unknown => pb::FlightMode::Unknown,
    }
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Active,
    Blocked(pb::NoPath),
    Ended,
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
    pub id: String,
    pub map_id: String,
    pub vehicle_id: String,
    pub mode: Mode,
    pub sensor_range_m: f64,
    /// Set when the flight ends or the server shuts down: a replan in
    /// progress gives up.
    pub cancel: Arc<AtomicBool>,
    /// `std::sync::Mutex`: a sync holds it for one `Flight::update`, in a
    /// blocking thread, never across an `.await`.
    inner: Mutex<Inner>,
    /// The flight's own events, for `WatchFlight`.
    pub events: broadcast::Sender<Arc<pb::FlightEvent>>,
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

impl FlightSession {
    /// Plans the initial path and registers the flight on `map`. CPU: plans.
    pub fn start(
        store: &Store,
        map: &MapSession,
        spec: FlightSpec,
    ) -> Result<Arc<FlightSession>, ServiceError> {
        let latest = map.latest();
        let world = latest.map();
        world.validate_endpoint("start", &spec.start)?;
        world.validate_endpoint("goal", &spec.goal)?;
        let known_map =
            Sensor { mode: spec.mode, range_m: spec.sensor_range_m }.known_at_start(world, &spec.start);
        store.reserve(Limit::Flights)?;
        let release = || {
            store.n_flights.fetch_sub(1, Ordering::AcqRel);
        };
        let cancel = Arc::new(AtomicBool::new(false));
        let mut budget = spec.setup.budget.clone();
        budget.max_expansions = budget.max_expansions.min(store.config.flight_max_expansions);
        budget.cancel = Some(cancel.clone());
        let params =
            FlightParams { stig: spec.setup.stig.params.clone(), smoothing: spec.setup.smoothing, budget };
        let flight = match Flight::new(known_map, spec.start, spec.goal, params) {
            Ok(f) => f,
            Err(e) => {
                release();
                return Err(e.into());
            }
        };
        let id = if spec.flight_id.is_empty() {
            format!("flight-{}", store.next_flight.fetch_add(1, Ordering::Relaxed))
        } else {
            spec.flight_id
        };
        let session = Arc::new(FlightSession {
            id: id.clone(),
            map_id: map.id.clone(),
            vehicle_id: spec.vehicle_id,
            mode: spec.mode,
            sensor_range_m: spec.sensor_range_m,
            cancel,
            inner: Mutex::new(Inner {
                known: flight.scene().map().obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect(),
                flight,
                seq: 0,
                map_version: latest.version,
                known_version: latest.version,
                state: State::Active,
            }),
            events: broadcast::channel(store.config.watch_buffer.max(1)).0,
            map_events: map.events.clone(),
        });
        match store.flights.entry(id.clone()) {
            dashmap::Entry::Occupied(_) => {
                release();
                return Err(ServiceError::AlreadyExists { kind: "flight", id });
            }
            dashmap::Entry::Vacant(slot) => {
                slot.insert(session.clone());
            }
        }
        {
            let mut flights = map.flights.lock().unwrap_or_else(|e| e.into_inner());
            if flights.deleted {
                drop(flights);
                store.flights.remove(&id);
                release();
                return Err(ServiceError::not_found("map", map.id.clone()));
            }
            flights.by_id.insert(id.clone(), session.clone());
            // STARTED goes out under the map's flight lock, so a map watcher
            // either lists this flight in its snapshot or receives STARTED.
            let mut inner = session.lock();
            session.publish(&mut inner, pb::EventKind::Started, |_| {});
        }
        // The map may have changed while the initial path was planned.
        session.sync(map, None, &[])?;
        Ok(session)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The flight as the API shows it.
    pub fn snapshot(&self) -> pb::Flight {
        let inner = self.lock();
        self.pb_flight(&inner)
    }

    fn pb_flight(&self, inner: &Inner) -> pb::Flight {
        pb::Flight {
            flight_id: self.id.clone(),
            map_id: self.map_id.clone(),
            vehicle_id: self.vehicle_id.clone(),
            mode: mode_to_pb(self.mode) as i32,
            state: pb_state(&inner.state) as i32,
            position: Some(pb_point(&inner.flight.position())),
            goal: Some(pb_point(&inner.flight.goal())),
            raw_path: pb_points(inner.flight.raw_path()),
            flyable_path: pb_points(inner.flight.flyable_path()),
            map_version: inner.map_version,
            seq: inner.seq,
            n_known_obstacles: inner.known.len() as u32,
            blocked: match &inner.state {
                State::Blocked(no) => Some(no.clone()),
                State::Active | State::Ended => None,
            },
        }
    }

    /// The flight's current state as a SNAPSHOT event (not published: a
    /// watcher sends it to its own client).
    pub fn snapshot_event(&self) -> pb::FlightEvent {
        let inner = self.lock();
        let mut ev = self.event(&inner, pb::EventKind::Snapshot);
        with_paths(&mut ev, &inner);
        if let State::Blocked(no) = &inner.state {
            ev.no_path = Some(no.clone());
        }
        ev
    }

    fn event(&self, inner: &Inner, kind: pb::EventKind) -> pb::FlightEvent {
        pb::FlightEvent {
            kind: kind as i32,
            flight_id: self.id.clone(),
            map_id: self.map_id.clone(),
            seq: inner.seq,
            map_version: inner.map_version,
            state: pb_state(&inner.state) as i32,
            position: Some(pb_point(&inner.flight.position())),
            ..Default::default()
        }
    }

    /// Bumps the sequence number and sends the event to both channels.
    fn publish(
        &self,
        inner: &mut Inner,
        kind: pb::EventKind,
        fill: impl FnOnce(&mut pb::FlightEvent),
    ) -> Arc<pb::FlightEvent> {
        inner.seq += 1;
        let mut ev = self.event(inner, kind);
        if matches!(kind, pb::EventKind::Started | pb::EventKind::Replanned | pb::EventKind::Cleared) {
            with_paths(&mut ev, inner);
        }
        fill(&mut ev);
        let ev = Arc::new(ev);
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
    ) -> Result<Option<Arc<pb::FlightEvent>>, ServiceError> {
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
        sensed: &[Change],
    ) -> Result<(Option<Arc<pb::FlightEvent>>, u64), ServiceError> {
        let mut inner = self.lock();
        if inner.state == State::Ended {
            return Err(ServiceError::not_found("flight", self.id.clone()));
        }
        if let Some(p) = position {
            check_position(&map.latest(), &p)?;
        }
        let own: Vec<ObstacleId> = sensed
            .iter()
            .map(|c| match c {
                Change::Add(o) | Change::Update(o) | Change::Upsert(o) => o.id.clone(),
                Change::Remove(id) => id.clone(),
            })
            .collect();
        let version = if sensed.is_empty() {
            map.latest().version
        } else {
            // Lock order: flight, then the map's writer. Map writers never
            // take a flight lock, so this cannot deadlock.
            store.update_obstacles(map, None, sensed)?.version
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
    ) -> Result<Option<Arc<pb::FlightEvent>>, ServiceError> {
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
            && latest.version > inner.known_version
        {
            if let Some(ids) = map.changed_since(inner.known_version) {
                if !touches_path(inner, &latest, &ids) {
                    inner.map_version = inner.map_version.max(latest.version);
                    return Ok(None);
                }
            }
        }
        let at = position.unwrap_or_else(|| inner.flight.position());
        let mut changes = if latest.version > inner.known_version || position.is_some() {
            self.changes(&inner.known, &latest, &at, own_sensed)
        } else {
            Vec::new()
        };
        inner.map_version = inner.map_version.max(latest.version);
        inner.known_version = inner.known_version.max(latest.version);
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
                Some(self.publish(inner, pb::EventKind::Cleared, |_| {}))
            }
            Update::Clear => None,
            Update::Replanned(r) => {
                inner.state = State::Active;
                Some(self.publish(inner, pb::EventKind::Replanned, |ev| {
                    ev.replan_kind = match r.kind {
                        ReplanKind::Splice => pb::ReplanKind::Splice,
                        ReplanKind::FromPosition => pb::ReplanKind::FromPosition,
                        ReplanKind::Resmooth => pb::ReplanKind::Resmooth,
                    } as i32;
                    ev.replaced = Some(pb::Replaced {
                        from_idx: r.replaced.from_idx as u32,
                        to_idx: r.replaced.to_idx as u32,
                        from_s_m: r.replaced.from_s_m,
                        to_s_m: r.replaced.to_s_m,
                    });
                    ev.subpath = pb_points(&r.subpath);
                    ev.blocked_by = r.blocked_by.iter().map(pb_obstacle_id).collect();
                    ev.replan_time = Some(pb_duration(r.replan_time));
                }))
            }
            Update::Unreachable { reason, blocked_by } => {
                let no = pb_no_path(&reason);
                self.block(inner, no, &blocked_by)
            }
            Update::VehicleInside { obstacle } => {
                let no = pb_vehicle_inside(&obstacle);
                self.block(inner, no, std::slice::from_ref(&obstacle))
            }
        };
        Ok(ev)
    }

    /// Enters BLOCKED; publishes only when the reason is new.
    fn block(
        &self,
        inner: &mut Inner,
        no: pb::NoPath,
        blocked_by: &[ObstacleId],
    ) -> Option<Arc<pb::FlightEvent>> {
        if inner.state == State::Blocked(no.clone()) {
            return None;
        }
        inner.state = State::Blocked(no.clone());
        Some(self.publish(inner, pb::EventKind::Blocked, |ev| {
            ev.no_path = Some(no);
            ev.blocked_by = blocked_by.iter().map(pb_obstacle_id).collect();
        }))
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
        let sensor = Sensor { mode: self.mode, range_m: self.sensor_range_m };
        sensor.diff(known, map.map(), |id| map.index.contains_key(id), at, own_sensed)
    }

    /// Ends the flight: publishes ENDED and stops a replan in progress.
    /// False if it had already ended.
    pub fn end(&self) -> bool {
        self.cancel.store(true, Ordering::Relaxed);
        let mut inner = self.lock();
        if inner.state == State::Ended {
            return false;
        }
        inner.state = State::Ended;
        self.publish(&mut inner, pb::EventKind::Ended, |_| {});
        true
    }

    pub fn is_ended(&self) -> bool {
        self.lock().state == State::Ended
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

fn with_paths(ev: &mut pb::FlightEvent, inner: &Inner) {
    ev.flyable_path = pb_points(inner.flight.flyable_path());
    ev.raw_path = pb_points(inner.flight.raw_path());
}

fn pb_state(s: &State) -> pb::FlightState {
    match s {
        State::Active => pb::FlightState::Active,
        State::Blocked(_) => pb::FlightState::Blocked,
        State::Ended => pb::FlightState::Ended,
    }
}

/// Removes an ended flight from the store and its map.
pub fn forget(store: &Store, map: Option<&MapSession>, flight: &FlightSession) {
    if store.flights.remove_if(&flight.id, |_, f| std::ptr::eq(Arc::as_ptr(f), flight)).is_some() {
        store.n_flights.fetch_sub(1, Ordering::AcqRel);
    }
    if let Some(map) = map {
        map.flights.lock().unwrap_or_else(|e| e.into_inner()).by_id.remove(&flight.id);
    }
}

/// Syncs `map`'s flights after each new version until the map is gone or
/// the server stops. Bursts of versions coalesce: a sync always goes to the
/// latest.
pub async fn flight_worker(
    map: Weak<MapSession>,
    mut changed: watch::Receiver<u64>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        tokio::select! {
            r = changed.changed() => if r.is_err() { return },
            _ = stop.wait_for(|s| *s) => return,
        }
        let Some(session) = map.upgrade() else { return };
        let flights = session.flight_list();
        if flights.is_empty() {
            continue;
        }
        let pass = tokio::task::spawn_blocking(move || {
            for f in flights {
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
