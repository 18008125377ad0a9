//! A map's event stream: one sequence of numbers for everything that happens
//! on a map (its new versions, every event of every flight on it, its
//! deletion), the bounded log of the latest events ([`EventLog`], for
//! watchers that resume), and the live fan-out to the map's watchers.
//!
//! Appending, logging and broadcasting happen under one lock, so the log's
//! order, the numbers and what every subscriber receives are the same
//! order; [`MapFeed::subscribe_after`] reads the log and subscribes under
//! that lock too, so a resuming watcher gets every event after its number
//! exactly once (the log's part, then the live part).
//!
//! A map version is logged (as [`MapEvent::Updated`]) before any flight
//! event computed on it: whoever commits a version notes it, and a flight
//! event first logs the versions up to the one it was computed on that are
//! not logged yet, so two writers racing to note their versions still log
//! them once each, in order.

use super::event_log::{EventLog, Gap};
use super::events::{FlightEvent, MapEvent};
use super::storage::Storage;
use super::tenant::Tenant;
use std::sync::{Arc, Mutex, MutexGuard};
use tokio::sync::broadcast;

/// The event stream of one map session.
pub struct MapFeed {
    inner: Mutex<Inner>,
}

struct Inner {
    log: EventLog<MapEvent>,
    /// The last map version logged.
    version: u64,
    /// Made at the first subscription: its buffer is allocated whole, and
    /// most maps of a big server are never watched.
    live: Option<broadcast::Sender<MapEvent>>,
    live_buffer: usize,
    reservation: Option<Reservation>,
    /// Events of one flight a resume is given at most (see
    /// [`MapFeed::with_flight_history`]).
    flight_history: usize,
}

/// How many numbers one reservation in the store covers: one store write
/// per that many events.
const RESERVE_BLOCK: u64 = 4096;

/// The store's record of how far a map's sequence has been given out, kept
/// ahead of every number issued, so a server restarted on the store
/// continues above every number a client may hold (and a resume from
/// before the restart is a RESYNC, never a number given out twice).
pub struct Reservation {
    pub storage: Arc<Storage>,
    pub tenant: Tenant,
    pub map_id: String,
    /// Numbers up to this are reserved.
    pub upto: u64,
}

impl Reservation {
    /// Makes sure `seq` is reserved. A store that cannot write is logged and
    /// the number is given out anyway: the events go on, and only a resume
    /// across a restart before the store recovers could see a number twice.
    fn cover(&mut self, seq: u64) {
        if seq <= self.upto {
            return;
        }
        let upto = seq.saturating_add(RESERVE_BLOCK - 1);
        let mut w = self.storage.write(&self.tenant);
        w.reserve_feed(&self.map_id, upto);
        if let Err(e) = self.storage.commit(w) {
            tracing::error!(map = %self.map_id, error = %e, "could not reserve event numbers in the store");
        }
        self.upto = upto;
    }
}

/// A watcher's start on a map's stream.
pub struct Subscription {
    /// The logged events after the number asked for (or why they cannot be
    /// given); empty when no number was asked for.
    pub replay: Result<Vec<MapEvent>, Gap>,
    /// Every event after those.
    pub live: broadcast::Receiver<MapEvent>,
    /// The number of the last event before `live`'s first.
    pub last_seq: u64,
}

impl Inner {
    fn push(&mut self, make: impl FnOnce(u64) -> MapEvent) -> MapEvent {
        if let Some(r) = &mut self.reservation {
            r.cover(self.log.last_seq() + 1);
        }
        let ev = self.log.append(make).clone();
        if let Some(live) = &self.live {
            // A send fails only when nobody watches live.
            let _ = live.send(ev.clone());
        }
        ev
    }

    /// Logs every version after the last logged, up to `version`.
    fn catch_up(&mut self, version: u64) {
        while self.version < version {
            self.version += 1;
            let version = self.version;
            self.push(|seq| MapEvent::Updated { seq, version });
        }
    }
}

impl MapFeed {
    /// The feed of a map at `version`, keeping its last `history` events and
    /// buffering `live_buffer` for each live watcher.
    pub fn new(version: u64, history: usize, live_buffer: usize) -> MapFeed {
        MapFeed::continuing(version, 0, history, live_buffer, None)
    }

    /// The feed of a map at `version` whose numbers up to `last_seq` were
    /// given out before (a resume from before them is a RESYNC), its numbers
    /// reserved in the store by `reservation`.
    pub fn continuing(
        version: u64,
        last_seq: u64,
        history: usize,
        live_buffer: usize,
        reservation: Option<Reservation>,
    ) -> MapFeed {
        MapFeed {
            inner: Mutex::new(Inner {
                log: EventLog::continuing(history, last_seq),
                version,
                live: None,
                live_buffer: live_buffer.max(1),
                reservation,
                flight_history: usize::MAX,
            }),
        }
    }

    /// Bounds what a flight's resume is given to its last `n` events (at
    /// least one): a flight that had more since the number asked after gets
    /// [`Gap::Compacted`], as for events gone from the map's log.
    pub fn with_flight_history(self, n: usize) -> MapFeed {
        self.lock().flight_history = n.max(1);
        self
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The map reached `version`: logs it (and any earlier one not logged yet).
    pub fn note_version(&self, version: u64) {
        self.lock().catch_up(version);
    }

    /// Numbers, logs and sends the flight event `make` builds from its
    /// number, after the map versions up to `map_version`.
    pub fn publish_flight(
        &self,
        map_version: u64,
        make: impl FnOnce(u64) -> FlightEvent,
    ) -> Arc<FlightEvent> {
        let mut inner = self.lock();
        inner.catch_up(map_version);
        let ev = Arc::new(make(inner.log.last_seq() + 1));
        let shared = ev.clone();
        inner.push(move |seq| {
            debug_assert_eq!(seq, shared.seq);
            MapEvent::Flight(shared)
        });
        ev
    }

    /// Logs the map's deletion at `version`: the last event of its stream.
    pub fn deleted(&self, version: u64) {
        let mut inner = self.lock();
        inner.catch_up(version);
        inner.push(|seq| MapEvent::Deleted { seq, version });
    }

    /// The number of the map's last event.
    pub fn last_seq(&self) -> u64 {
        self.lock().log.last_seq()
    }

    /// Subscribes to the live events and, with `after`, reads the logged
    /// events after it, in one step (nothing falls between the two).
    pub fn subscribe_after(&self, after: Option<u64>) -> Subscription {
        let mut inner = self.lock();
        let replay = match after {
            None => Ok(Vec::new()),
            Some(seq) => inner.log.after(seq).map(|events| events.map(|(_, e)| e.clone()).collect()),
        };
        let buffer = inner.live_buffer;
        let live = inner.live.get_or_insert_with(|| broadcast::channel(buffer).0).subscribe();
        Subscription { replay, live, last_seq: inner.log.last_seq() }
    }

    /// The logged events of flight `flight_id` after `after`, or why the
    /// map's events after it cannot all be given. The caller holds the
    /// flight's lock (under which its events are published), so nothing of
    /// that flight is published between this and its own subscription.
    pub fn flight_events_after(&self, flight_id: &str, after: u64) -> Result<Vec<Arc<FlightEvent>>, Gap> {
        let inner = self.lock();
        let events: Vec<Arc<FlightEvent>> = inner
            .log
            .after(after)?
            .filter_map(|(_, e)| match e {
                MapEvent::Flight(ev) if ev.flight_id == flight_id => Some(ev.clone()),
                _ => None,
            })
            .collect();
        if events.len() > inner.flight_history {
            let oldest = events[events.len() - inner.flight_history].seq;
            return Err(Gap::Compacted { oldest, last: inner.log.last_seq() });
        }
        Ok(events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::events::{EventKind, Phase};
    use tig_core::geometry::Point;

    fn flight_event(flight: &str, map_version: u64) -> impl FnOnce(u64) -> FlightEvent + '_ {
        move |seq| FlightEvent {
            kind: EventKind::Cleared,
            flight_id: flight.into(),
            map_id: "m".into(),
            seq,
            map_version,
            phase: Phase::Active,
            position: Point::new(0.0, 0.0),
            paths: None,
        }
    }

    fn described(events: &[MapEvent]) -> Vec<String> {
        events
            .iter()
            .map(|e| match e {
                MapEvent::Flight(ev) => format!("{} {} v{}", ev.seq, ev.flight_id, ev.map_version),
                MapEvent::Updated { seq, version } => format!("{seq} updated v{version}"),
                MapEvent::Deleted { seq, version } => format!("{seq} deleted v{version}"),
            })
            .collect()
    }

    #[test]
    fn one_sequence_for_versions_and_flights_with_each_version_before_its_events() {
        let feed = MapFeed::new(1, 100, 8);
        feed.publish_flight(1, flight_event("a", 1));
        // A flight event computed on version 3 before anyone noted 2 or 3.
        let ev = feed.publish_flight(3, flight_event("b", 3));
        assert_eq!(ev.seq, 4);
        feed.note_version(3); // already logged: nothing
        feed.note_version(2); // a slower writer: nothing
        feed.deleted(4);
        let all = feed.subscribe_after(Some(0)).replay.unwrap();
        assert_eq!(
            described(&all),
            vec!["1 a v1", "2 updated v2", "3 updated v3", "4 b v3", "5 updated v4", "6 deleted v4"]
        );
    }

    #[test]
    fn a_subscriber_gets_the_logged_part_then_the_live_part_exactly_once() {
        let feed = MapFeed::new(1, 100, 8);
        for v in 2..=4 {
            feed.note_version(v);
        }
        let mut sub = feed.subscribe_after(Some(1));
        assert_eq!(described(&sub.replay.unwrap()), vec!["2 updated v3", "3 updated v4"]);
        assert_eq!(sub.last_seq, 3);
        feed.publish_flight(4, flight_event("a", 4));
        assert_eq!(described(&[sub.live.try_recv().unwrap()]), vec!["4 a v4"]);
        assert!(sub.live.try_recv().is_err());
        let gap = feed.subscribe_after(Some(9)).replay.unwrap_err();
        assert_eq!(gap, Gap::Ahead { last: 4 });
    }

    #[test]
    fn a_flight_reads_only_its_events_and_a_compacted_map_log_is_a_gap() {
        let feed = MapFeed::new(1, 3, 8);
        feed.publish_flight(1, flight_event("a", 1));
        feed.publish_flight(1, flight_event("b", 1));
        feed.publish_flight(1, flight_event("a", 1));
        let a: Vec<u64> = feed.flight_events_after("a", 1).unwrap().iter().map(|e| e.seq).collect();
        assert_eq!(a, vec![3]);
        feed.publish_flight(1, flight_event("b", 1));
        assert_eq!(feed.flight_events_after("a", 0).unwrap_err(), Gap::Compacted { oldest: 2, last: 4 });
    }

    #[test]
    fn a_flight_resume_is_given_at_most_its_last_events() {
        let feed = MapFeed::new(1, 100, 8).with_flight_history(2);
        for flight in ["a", "b", "a", "a", "b"] {
            feed.publish_flight(1, flight_event(flight, 1));
        }
        // a's events are 1, 3 and 4: after 1 they are two, after 0 three.
        let seqs =
            |r: Result<Vec<Arc<FlightEvent>>, Gap>| r.map(|e| e.iter().map(|e| e.seq).collect::<Vec<_>>());
        assert_eq!(seqs(feed.flight_events_after("a", 1)), Ok(vec![3, 4]));
        assert_eq!(seqs(feed.flight_events_after("a", 0)), Err(Gap::Compacted { oldest: 3, last: 5 }));
        assert_eq!(seqs(feed.flight_events_after("b", 0)), Ok(vec![2, 5]), "another flight's own count");
        // The map's own stream is not bounded by it.
        assert_eq!(feed.subscribe_after(Some(0)).replay.map(|e| e.len()), Ok(5));
    }
}
