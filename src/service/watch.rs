//! Watch streams: fan-out of flight events to any number of clients, none of
//! which can slow the planner or each other.
//!
//! Flights publish into `tokio::sync::broadcast` channels (one per flight,
//! one per map), whose `send` never waits: a full buffer overwrites its
//! oldest event. Each watcher is a task that forwards from its broadcast
//! receiver into a small bounded `mpsc` feeding the client's HTTP/2 stream. A
//! slow client only stalls its own task; if it stalls long enough for the
//! broadcast buffer to wrap, its receiver reports `Lagged`, and the watcher
//! sends RESYNC followed by fresh SNAPSHOTs instead of the events it missed,
//! so no data is dropped silently.
//!
//! Each watcher subscribes *before* taking its snapshots and then skips
//! events whose `seq` its snapshot already covers: events are published
//! under the flight's lock, so nothing falls between the two.
//!
//! A watcher that resumes (`after_seq`) reads the map's event log and
//! subscribes in one step ([`super::feed`]), so it gets the events after its
//! number exactly once and no snapshot; when the log no longer holds them
//! all, RESYNC and snapshots, as a watcher that fell behind.
//!
//! Streams end loudly: at shutdown every open stream ends with UNAVAILABLE
//! ([`ServiceError::ShuttingDown`]), so a client knows to reconnect and
//! resume instead of taking the end for the end of its flight or map.
//!
//! The channels carry the domain's `Arc<FlightEvent>`; each watcher converts
//! an event to proto as it sends it, which costs what cloning the proto
//! event did before (the paths are copied once per watcher either way).

use super::convert::{pb_flight_event, pb_map_event, pb_snapshot_event};
use super::event_log::Gap;
use super::events::{EventKind, FlightEvent, MapEvent, Phase};
use super::fleet::MapFlights;
use super::flights::FlightSession;
use super::metrics::Metrics;
use super::pb;
use super::quota::TenantWatcher;
use super::status::{Limit, ServiceError};
use super::store::MapSession;
use prost::Message;
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use tokio::sync::{broadcast, mpsc, watch};
use tonic::Status;

/// Items of a watch response stream.
pub type WatchItem = Result<pb::FlightEvent, Status>;

/// Events queued between a watcher task and its client's stream.
const CLIENT_QUEUE: usize = 16;

/// The open watch streams of one server, under `--max-watchers`.
pub struct Watchers {
    open: AtomicUsize,
    max: usize,
    /// `--max-message-bytes`: no event sent may be larger.
    max_event_bytes: usize,
    /// Where RESYNCs are counted.
    metrics: Metrics,
}

impl Watchers {
    pub fn new(max: usize, max_event_bytes: usize, metrics: Metrics) -> Watchers {
        Watchers { open: AtomicUsize::new(0), max, max_event_bytes, metrics }
    }

    /// Open streams now.
    pub fn open(&self) -> usize {
        self.open.load(Ordering::Acquire)
    }

    /// A slot for one more stream, or RESOURCE_EXHAUSTED; it holds the
    /// tenant's slot of its watcher quota too.
    pub fn reserve(self: &Arc<Self>, tenant: TenantWatcher) -> Result<WatcherSlot, ServiceError> {
        Limit::Watchers.reserve(&self.open, self.max)?;
        Ok(WatcherSlot(self.clone(), tenant))
    }
}

/// Releases a watcher's slot of `--max-watchers`, and its tenant's, when
/// its task ends (the stream ended, or its client went away).
pub struct WatcherSlot(Arc<Watchers>, #[allow(dead_code)] TenantWatcher);

impl WatcherSlot {
    /// Counts a RESYNC about to be sent on a map's (or a flight's) stream,
    /// because the client fell behind (`lagged`) or resumed from before the
    /// log.
    fn resynced(&self, map: bool, lagged: bool) {
        self.0.metrics.resynced(map, lagged);
    }

    /// Sends `event`, unless its encoding is over `--max-message-bytes`:
    /// then the stream ends with RESOURCE_EXHAUSTED naming the limit (an
    /// event cut short, or skipped without a RESYNC, would mislead the
    /// client; a stream the client could not decode would end anyway).
    /// `Err` when the stream is over, either way.
    async fn send(&self, tx: &mpsc::Sender<WatchItem>, event: pb::FlightEvent) -> Result<(), ()> {
        let (bytes, max) = (event.encoded_len(), self.0.max_event_bytes);
        if bytes > max {
            let _ = tx.send(Err(ServiceError::ResponseTooLarge { bytes, max }.into())).await;
            return Err(());
        }
        tx.send(Ok(event)).await.map_err(|_| ())
    }
}

impl Drop for WatcherSlot {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::AcqRel);
    }
}

/// How a stream starts.
enum Start<E> {
    /// SNAPSHOTs of the current state (a fresh watch).
    Snapshot,
    /// The logged events after the client's number, then live ones.
    Replay(Vec<E>),
    /// RESYNC (`missed` events) and SNAPSHOTs: the log no longer holds them.
    Resync(u64),
}

/// How a watch with `after` starts, given what the log answered; a number
/// never given out is OUT_OF_RANGE naming `after_seq`.
fn start<E>(map_id: &str, after: Option<u64>, replay: Result<Vec<E>, Gap>) -> Result<Start<E>, ServiceError> {
    match (after, replay) {
        (None, _) => Ok(Start::Snapshot),
        (Some(_), Ok(events)) => Ok(Start::Replay(events)),
        (Some(seq), Err(Gap::Compacted { last, .. })) => Ok(Start::Resync(last - seq)),
        (Some(seq), Err(Gap::Ahead { last })) => Err(ServiceError::OutOfRange {
            field: "after_seq",
            message: format!(
                "{seq} is past the last event of map {map_id} ({last}): a number of another map, or \
                 of an earlier map of this id; watch without after_seq"
            ),
        }),
    }
}

/// Resolves when the server begins to shut down.
async fn stopped(stop: &mut watch::Receiver<bool>) {
    // The guard `wait_for` returns is not `Send`: drop it here, not across
    // the stream's next await.
    let _ = stop.wait_for(|s| *s).await;
}

/// Ends a stream at shutdown: UNAVAILABLE, so the client reconnects and
/// resumes (a clean end would read as the end of the flight or map).
async fn shutting_down(tx: &mpsc::Sender<WatchItem>) {
    // A send fails only when the client is gone already.
    let _ = tx.send(Err(ServiceError::ShuttingDown.into())).await;
}

/// Streams one flight: after `after` when given, else from a SNAPSHOT. The
/// stream ends after ENDED (OK), when the server stops (UNAVAILABLE), or as
/// soon as the client goes away (its slot is free again at once, event or
/// no event).
pub fn watch_flight(
    slot: WatcherSlot,
    flight: Arc<FlightSession>,
    after: Option<u64>,
    mut stop: watch::Receiver<bool>,
) -> Result<mpsc::Receiver<WatchItem>, ServiceError> {
    let (replay, mut events) = flight.subscribe_after(after);
    let begin = start(flight.map_id(), after, replay)?;
    let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
    tokio::spawn(async move {
        let send_event = |ev: &FlightEvent| {
            let ended = matches!(ev.kind, EventKind::Ended);
            (pb_flight_event(ev), ended)
        };
        let mut seen = after.unwrap_or(0);
        match begin {
            Start::Snapshot | Start::Resync(_) => {
                let snap = flight.view(pb_snapshot_event);
                seen = snap.seq;
                let ended = snap.state == pb::FlightState::Ended as i32;
                if let Start::Resync(missed) = begin {
                    slot.resynced(false, false);
                    if slot.send(&tx, resync(&snap, missed)).await.is_err() {
                        return;
                    }
                }
                if slot.send(&tx, snap).await.is_err() || ended {
                    return;
                }
            }
            Start::Replay(logged) => {
                for ev in logged {
                    seen = ev.seq;
                    let (out, ended) = send_event(&ev);
                    if slot.send(&tx, out).await.is_err() || ended {
                        return;
                    }
                }
                // Ended before the client's number: it saw ENDED already.
                if flight.view(|v| v.phase == Phase::Ended && v.seq <= seen) {
                    return;
                }
            }
        }
        loop {
            let next = tokio::select! {
                r = events.recv() => r,
                _ = stopped(&mut stop) => return shutting_down(&tx).await,
                // The client went away (its stream was reset or its
                // connection closed): free the slot now, not at the next
                // event, which on an idle flight or map may never come.
                _ = tx.closed() => return,
            };
            match next {
                Ok(ev) if ev.seq <= seen => {}
                Ok(ev) => {
                    seen = ev.seq;
                    let (out, ended) = send_event(&ev);
                    if slot.send(&tx, out).await.is_err() || ended {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    let snap = flight.view(pb_snapshot_event);
                    seen = snap.seq;
                    let ended = snap.state == pb::FlightState::Ended as i32;
                    slot.resynced(false, true);
                    if slot.send(&tx, resync(&snap, missed)).await.is_err()
                        || slot.send(&tx, snap).await.is_err()
                        || ended
                    {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Closed) => return,
            }
        }
    });
    Ok(rx)
}

/// What a map watcher does with one event of the map's stream.
enum Forward {
    Sent,
    /// The client is gone, or the event was the stream's last.
    Stop,
}

/// Sends `ev` unless `seen` (the last seq sent per flight) says its
/// flight's snapshot covers it.
async fn forward(
    slot: &WatcherSlot,
    tx: &mpsc::Sender<WatchItem>,
    map_id: &str,
    seen: &mut HashMap<String, u64>,
    ev: &MapEvent,
) -> Forward {
    let last = match ev {
        MapEvent::Flight(ev) => {
            let last = seen.entry(ev.flight_id.clone()).or_insert(0);
            if ev.seq <= *last {
                return Forward::Sent;
            }
            *last = ev.seq;
            if matches!(ev.kind, EventKind::Ended) {
                seen.remove(&ev.flight_id);
            }
            false
        }
        MapEvent::Updated { .. } => false,
        MapEvent::Deleted { .. } => true,
    };
    if slot.send(tx, pb_map_event(map_id, ev)).await.is_err() || last {
        Forward::Stop
    } else {
        Forward::Sent
    }
}

/// Streams a map: after `after` when given, else from SNAPSHOTs. The stream
/// ends after MAP_DELETED (OK), when the server stops (UNAVAILABLE), or as
/// soon as the client goes away.
pub fn watch_map(
    slot: WatcherSlot,
    map: Arc<MapSession>,
    flights: Arc<MapFlights>,
    after: Option<u64>,
    mut stop: watch::Receiver<bool>,
) -> Result<mpsc::Receiver<WatchItem>, ServiceError> {
    let sub = flights.feed().subscribe_after(after);
    let begin = start(map.id(), after, sub.replay)?;
    let mut events = sub.live;
    let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
    tokio::spawn(async move {
        // Last seq sent per flight.
        let mut seen: HashMap<String, u64> = HashMap::new();
        let begun = match begin {
            Start::Snapshot => send_snapshots(&slot, &tx, &map, &flights, &mut seen, None).await,
            Start::Resync(missed) => {
                slot.resynced(true, false);
                send_snapshots(&slot, &tx, &map, &flights, &mut seen, Some(missed)).await
            }
            Start::Replay(logged) => {
                for ev in &logged {
                    if let Forward::Stop = forward(&slot, &tx, map.id(), &mut seen, ev).await {
                        return;
                    }
                }
                Ok(())
            }
        };
        if begun.is_err() {
            return;
        }
        loop {
            let next = tokio::select! {
                r = events.recv() => r,
                _ = stopped(&mut stop) => return shutting_down(&tx).await,
                // The client went away (its stream was reset or its
                // connection closed): free the slot now, not at the next
                // event, which on an idle flight or map may never come.
                _ = tx.closed() => return,
            };
            match next {
                Ok(ev) => {
                    if let Forward::Stop = forward(&slot, &tx, map.id(), &mut seen, &ev).await {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Closed) => return,
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    slot.resynced(true, true);
                    if send_snapshots(&slot, &tx, &map, &flights, &mut seen, Some(missed)).await.is_err() {
                        return;
                    }
                }
            }
        }
    });
    Ok(rx)
}

/// A RESYNC (when `missed` is given), then a SNAPSHOT of each of the map's
/// flights.
async fn send_snapshots(
    slot: &WatcherSlot,
    tx: &mpsc::Sender<WatchItem>,
    map: &MapSession,
    flights: &MapFlights,
    seen: &mut HashMap<String, u64>,
    missed: Option<u64>,
) -> Result<(), ()> {
    let snaps: Vec<pb::FlightEvent> = flights.list().iter().map(|f| f.view(pb_snapshot_event)).collect();
    if let Some(missed) = missed {
        let marker = pb::FlightEvent {
            kind: pb::EventKind::Resync as i32,
            map_id: map.id().to_string(),
            map_version: map.latest().version(),
            missed,
            ..Default::default()
        };
        slot.send(tx, marker).await?;
        // Flights that ended while this watcher lagged are no longer listed;
        // their ENDED events may be among the missed ones.
        seen.clear();
    }
    for snap in snaps {
        seen.insert(snap.flight_id.clone(), snap.seq);
        slot.send(tx, snap).await?;
    }
    Ok(())
}

/// The RESYNC marker for one flight.
fn resync(snap: &pb::FlightEvent, missed: u64) -> pb::FlightEvent {
    pb::FlightEvent {
        kind: pb::EventKind::Resync as i32,
        flight_id: snap.flight_id.clone(),
        map_id: snap.map_id.clone(),
        map_version: snap.map_version,
        seq: snap.seq,
        missed,
        ..Default::default()
    }
}
