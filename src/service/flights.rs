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
//! What happens to a flight is published as a [`FlightEvent`], a domain
//! value shared by `Arc` with every watcher; the stream adapters convert it
//! to proto as they send it. The registry of flights, and the per-map worker
//! that syncs them after each new version, are [`super::fleet`]'s.

use super::deadline::CommitGate;
use super::event_log::Gap;
use super::events::{Blocked, EventKind, FlightEvent, FlightView, Mode, Paths, Phase};
use super::feed::MapFeed;
use super::metrics::Metrics;
use super::planning::PlanSetup;
use super::quota::TenantQuota;
use super::status::ServiceError;
use super::storage::{FlightPlanning, FlightRecord, LoadedFlight, Storage};
use super::store::{MapSession, MapVersion, ObstacleEdit, Store};
use super::tenant::Tenant;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use tig_core::dynamic::{Flight, FlightError, FlightParams, ObstacleChange, Sensor, Update};
use tig_core::geometry::Point;
use tig_core::map::{Map, Obstacle, ObstacleId};
use tig_core::planner::Budget;
use tokio::sync::broadcast;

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

/// Clone is cheap but for what a sync changes: `known` is copied on write,
/// so a report can keep the state it started from and put it back when the
/// store refuses to save the result.
#[derive(Clone)]
struct Inner {
    flight: Flight,
    /// The obstacles the flight knows, by id (the same as its scene's map).
    known: Arc<HashMap<ObstacleId, Obstacle>>,
    /// The map-sequence number of the last event.
    seq: u64,
    /// The map version the flight's path was last checked against.
    map_version: u64,
    /// The map version `known` was last brought up to (at most
    /// `map_version`: changes far from the path are learnt lazily).
    known_version: u64,
    state: State,
    /// `known` changed since the store last saved it.
    known_dirty: bool,
    /// Restored from the store: the next sync checks the whole remaining
    /// path (whether it was blocked was not stored).
    recheck: bool,
}

/// A flight and its event channel.
pub struct FlightSession {
    /// The tenant of the flight's map, which is the flight's.
    tenant: Tenant,
    id: String,
    map_id: String,
    /// The map session's creation number (see [`FlightRecord::map_created`]).
    map_created: u64,
    /// How it replans, as the store keeps it.
    planning: FlightPlanning,
    storage: Arc<Storage>,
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
    /// The map's stream, which numbers the flight's events.
    feed: Arc<MapFeed>,
    /// Where its replans are counted.
    metrics: Metrics,
}

/// Encodes a progress report's answer from the flight as the report left
/// it, the event the report published and the map's version.
pub type ReportAnswer = dyn Fn(&FlightView<'_>, Option<&FlightEvent>, u64) -> Vec<u8>;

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

/// A flight with its initial path, before it joins its map.
pub struct TakeOff {
    flight: Flight,
    cancel: Arc<AtomicBool>,
    planning: FlightPlanning,
}

/// Plans the initial path of `spec` on `world`, knowing what its mode lets
/// it know at the start, within the caller's deadline and presence
/// (`gate`): a StartFlight whose caller gave up stops planning. CPU: plans.
pub fn take_off(
    world: &Map,
    spec: &FlightSpec,
    max_expansions: usize,
    gate: &CommitGate,
) -> Result<TakeOff, ServiceError> {
    let cancel = Arc::new(AtomicBool::new(false));
    let known_map =
        Sensor { mode: spec.mode, range_m: spec.sensor_range_m }.known_at_start(world, &spec.start);
    let mut budget = spec.setup.budget.clone();
    budget.max_expansions = budget.max_expansions.min(max_expansions);
    let first = gate.budget(&budget);
    budget.cancel = Some(cancel.clone());
    let planning = FlightPlanning {
        stig: spec.setup.stig.params.clone(),
        smoothing: spec.setup.smoothing,
        max_expansions: budget.max_expansions,
    };
    let params =
        FlightParams { stig: spec.setup.stig.params.clone(), smoothing: spec.setup.smoothing, budget };
    match Flight::new_within(known_map, spec.start, spec.goal, params, &first) {
        Ok(flight) => Ok(TakeOff { flight, cancel, planning }),
        // Stopped because the caller gave up: say so as the gate would.
        Err(FlightError::NoInitialPath(reason)) if reason.is_interruption() => {
            gate.check()?;
            Err(FlightError::NoInitialPath(reason).into())
        }
        Err(e) => Err(e.into()),
    }
}

impl FlightSession {
    /// A flight that took off on version `map_version` of `map_id`, its
    /// own events buffered `watch_buffer` deep; the caller registers it and
    /// publishes STARTED.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        id: String,
        map: &MapSession,
        spec: FlightSpec,
        TakeOff { flight, cancel, planning }: TakeOff,
        map_version: u64,
        watch_buffer: usize,
        feed: Arc<MapFeed>,
        storage: Arc<Storage>,
        metrics: Metrics,
    ) -> Arc<FlightSession> {
        Arc::new(FlightSession {
            tenant: map.tenant().clone(),
            id,
            map_id: map.id().to_string(),
            map_created: map.created(),
            planning,
            storage,
            vehicle_id: spec.vehicle_id,
            mode: spec.mode,
            sensor_range_m: spec.sensor_range_m,
            cancel,
            inner: Mutex::new(Inner {
                known: Arc::new(
                    flight.scene().map().obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect(),
                ),
                flight,
                seq: 0,
                map_version,
                known_version: map_version,
                state: State::Active,
                known_dirty: false,
                recheck: false,
            }),
            events: broadcast::channel(watch_buffer).0,
            feed,
            metrics,
        })
    }

    /// A flight loaded from the store, on its map's session `map`: its
    /// known obstacles and remaining path as saved, its flyable path smoothed
    /// again; the first sync checks the whole path on the latest map. CPU:
    /// builds the flight's scene.
    pub fn restore(
        loaded: LoadedFlight,
        map: &MapSession,
        watch_buffer: usize,
        feed: Arc<MapFeed>,
        storage: Arc<Storage>,
        metrics: Metrics,
    ) -> Result<Arc<FlightSession>, ServiceError> {
        let LoadedFlight { tenant, id, record, known } = loaded;
        let world = map.latest();
        let known_map = Map { obstacles: known, ..world.map().clone() };
        let cancel = Arc::new(AtomicBool::new(false));
        let budget = Budget {
            max_expansions: record.planning.max_expansions,
            deadline: None,
            cancel: Some(cancel.clone()),
        };
        let params =
            FlightParams { stig: record.planning.stig.clone(), smoothing: record.planning.smoothing, budget };
        let flight = Flight::resume(known_map, record.raw_path, params)?;
        Ok(Arc::new(FlightSession {
            tenant,
            id,
            map_id: record.map_id,
            map_created: record.map_created,
            planning: record.planning,
            storage,
            vehicle_id: record.vehicle_id,
            mode: record.mode,
            sensor_range_m: record.sensor_range_m,
            cancel,
            inner: Mutex::new(Inner {
                known: Arc::new(
                    flight.scene().map().obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect(),
                ),
                flight,
                seq: record.seq,
                map_version: record.map_version,
                known_version: record.known_version,
                state: State::Active,
                known_dirty: false,
                recheck: true,
            }),
            events: broadcast::channel(watch_buffer).0,
            feed,
            metrics,
        }))
    }

    /// What the store keeps of the flight now.
    fn record(&self, inner: &Inner) -> FlightRecord {
        FlightRecord {
            map_id: self.map_id.clone(),
            map_created: self.map_created,
            vehicle_id: self.vehicle_id.clone(),
            mode: self.mode,
            sensor_range_m: self.sensor_range_m,
            raw_path: inner.flight.raw_path().to_vec(),
            seq: inner.seq,
            map_version: inner.map_version,
            known_version: inner.known_version,
            planning: self.planning.clone(),
        }
    }

    /// Adds the flight as it is now to `w` (and what it knows, when that
    /// changed since the last save, or `all_known`).
    fn save(&self, inner: &mut Inner, w: &mut super::storage::Write, all_known: bool) {
        let known: Option<Vec<&Obstacle>> =
            (all_known || inner.known_dirty).then(|| inner.known.values().collect());
        w.put_flight(&self.id, &self.record(inner), known.as_deref());
    }

    /// The records that start this flight in the store, with the id counter
    /// `next_flight`.
    pub fn start_record(&self, w: &mut super::storage::Write, next_flight: u64) {
        let inner = self.lock();
        let known: Vec<&Obstacle> = inner.known.values().collect();
        w.start_flight(&self.id, &self.record(&inner), &known, next_flight);
    }

    /// Syncs (see [`FlightSession::sync`]) and, when that published an
    /// event, saves the flight: for background syncs, where a failed save
    /// loses nothing acknowledged (the next sync computes the same again).
    pub fn sync_and_save(&self, map: &MapSession) -> Result<Option<Arc<FlightEvent>>, ServiceError> {
        let mut inner = self.lock();
        let ev = self.sync_locked(&mut inner, map, None, &[])?;
        if ev.is_some() {
            let mut w = self.storage.write(&self.tenant);
            self.save(&mut inner, &mut w, false);
            self.storage.commit(w)?;
            inner.known_dirty = false;
        }
        Ok(ev)
    }

    /// Publishes STARTED (once, when the flight joins its map).
    pub fn publish_started(&self) {
        let mut inner = self.lock();
        self.publish(&mut inner, EventKind::Started);
    }

    /// Makes a replan in progress give up (the server is shutting down).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn tenant(&self) -> &Tenant {
        &self.tenant
    }

    pub fn id(&self) -> &str {
        &self.id
    }

    pub fn map_id(&self) -> &str {
        &self.map_id
    }

    /// Every later event of this flight and, with `after`, its logged
    /// events after that map-sequence number (or why the map's log cannot
    /// give them all), in one step under the flight's lock.
    #[allow(clippy::type_complexity)]
    pub fn subscribe_after(
        &self,
        after: Option<u64>,
    ) -> (Result<Vec<Arc<FlightEvent>>, Gap>, broadcast::Receiver<Arc<FlightEvent>>) {
        let _inner = self.lock();
        let replay = after.map_or(Ok(Vec::new()), |seq| self.feed.flight_events_after(&self.id, seq));
        (replay, self.events.subscribe())
    }

    /// Calls `f` with the flight as it is now, under the flight's lock (so
    /// the view is consistent and nothing is copied for it).
    pub fn view<R>(&self, f: impl FnOnce(&FlightView<'_>) -> R) -> R {
        self.view_of(&self.lock(), f)
    }

    /// [`FlightSession::view`] under a lock the caller holds.
    fn view_of<R>(&self, inner: &Inner, f: impl FnOnce(&FlightView<'_>) -> R) -> R {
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

    /// Numbers the event in the map's sequence, logs it on the map's
    /// stream and sends it to the flight's watchers.
    fn publish(&self, inner: &mut Inner, kind: EventKind) -> Arc<FlightEvent> {
        let with_paths = matches!(kind, EventKind::Started | EventKind::Replanned(_) | EventKind::Cleared);
        let now: &Inner = inner;
        let ev = self.feed.publish_flight(now.map_version, |seq| FlightEvent {
            kind,
            flight_id: self.id.clone(),
            map_id: self.map_id.clone(),
            seq,
            map_version: now.map_version,
            phase: now.state.phase(),
            position: now.flight.position(),
            paths: with_paths.then(|| Paths {
                raw: now.flight.raw_path().to_vec(),
                flyable: now.flight.flyable_path().to_vec(),
            }),
        });
        inner.seq = ev.seq;
        // A send fails only when nobody watches; that is fine.
        let _ = self.events.send(ev.clone());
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
    /// checks come first: a refused report changes nothing. The map update
    /// (or, without one, the move) is the commit point `gate` guards.
    /// `answer` encodes the answer from the flight as the report leaves it,
    /// the event and the map's version, for the gate's request record.
    #[allow(clippy::too_many_arguments)]
    pub fn report(
        &self,
        store: &Store,
        map: &MapSession,
        position: Option<Point>,
        sensed: &[ObstacleEdit],
        gate: &CommitGate,
        quota: &TenantQuota,
        answer: &ReportAnswer,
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
            gate.commit()?;
            map.latest().version()
        } else {
            // Lock order: flight, then the map's writer. Map writers never
            // take a flight lock, so this cannot deadlock.
            // The request id is recorded with the flight below, the last
            // part of the report.
            store
                .update_obstacles(map, None, sensed, &gate.without_request(), quota, &|_| Vec::new())?
                .version()
        };
        let before = inner.clone();
        let ev = self.sync_locked(&mut inner, map, position, &own)?;
        let map_version = version.max(inner.map_version);
        let mut w = self.storage.write(&self.tenant);
        self.save(&mut inner, &mut w, false);
        gate.record(&mut w, || self.view_of(&inner, |v| answer(v, ev.as_deref(), map_version)));
        if let Err(e) = self.storage.commit(w) {
            // The flight goes back to its last saved state (event numbers
            // keep counting: an event already sent keeps its number).
            let seq = inner.seq;
            *inner = before;
            inner.seq = seq;
            return Err(e.into());
        }
        inner.known_dirty = false;
        Ok((ev, map_version))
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
            && !inner.recheck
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
        let recheck = std::mem::take(&mut inner.recheck);
        if changes.is_empty() && position.is_none() && !recheck {
            return Ok(None);
        }
        if changes.is_empty() && (recheck || matches!(inner.state, State::Blocked(_))) {
            // Without a change `Flight::update` checks only the segments
            // leaving the new position; a blocked flight needs the whole
            // remaining path checked, which re-stating a known obstacle forces.
            if let Some(o) = inner.known.values().next() {
                changes.push(ObstacleChange::Upsert(o.clone()));
            }
        }
        let update = inner.flight.update(position, &changes)?;
        inner.known_dirty |= !changes.is_empty();
        for change in &changes {
            match change {
                ObstacleChange::Upsert(o) => {
                    Arc::make_mut(&mut inner.known).insert(o.id.clone(), o.clone());
                }
                ObstacleChange::Remove(id) => {
                    Arc::make_mut(&mut inner.known).remove(id);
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
                // Counted before the event leaves, so a watcher that saw
                // it finds it counted.
                self.metrics.replan(Some(r.kind));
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
        self.metrics.replan(None);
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
        let sensor = Sensor { mode: self.mode, range_m: self.sensor_range_m };
        sensor.diff(known, map.map(), |id| map.contains(id), at, own_sensed)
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
