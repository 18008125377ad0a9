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
//! The channels carry the domain's `Arc<FlightEvent>`; each watcher converts
//! an event to proto as it sends it, which costs what cloning the proto
//! event did before (the paths are copied once per watcher either way).

use super::convert::{pb_flight_event, pb_snapshot_event};
use super::events::{EventKind, MapEvent};
use super::fleet::MapFlights;
use super::flights::FlightSession;
use super::pb;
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
}

impl Watchers {
    pub fn new(max: usize, max_event_bytes: usize) -> Watchers {
        Watchers { open: AtomicUsize::new(0), max, max_event_bytes }
    }

    /// A slot for one more stream, or RESOURCE_EXHAUSTED.
    pub fn reserve(self: &Arc<Self>) -> Result<WatcherSlot, ServiceError> {
        Limit::Watchers.reserve(&self.open, self.max)?;
        Ok(WatcherSlot(self.clone()))
    }
}

/// Releases a watcher's slot of `--max-watchers` when its task ends.
pub struct WatcherSlot(Arc<Watchers>);

impl WatcherSlot {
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

/// Streams one flight. The stream ends after ENDED, or when the server
/// stops, or as soon as the client goes away (its slot is free again at
/// once, event or no event).
pub fn watch_flight(
    slot: WatcherSlot,
    flight: Arc<FlightSession>,
    mut stop: watch::Receiver<bool>,
) -> mpsc::Receiver<WatchItem> {
    let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
    let mut events = flight.subscribe();
    tokio::spawn(async move {
        let first = flight.view(pb_snapshot_event);
        let mut seen = first.seq;
        let ended = first.state == pb::FlightState::Ended as i32;
        if slot.send(&tx, first).await.is_err() || ended {
            return;
        }
        loop {
            let next = tokio::select! {
                r = events.recv() => r,
                _ = stop.wait_for(|s| *s) => return,
                // The client went away (its stream was reset or its
                // connection closed): free the slot now, not at the next
                // event, which on an idle flight or map may never come.
                _ = tx.closed() => return,
            };
            match next {
                Ok(ev) if ev.seq <= seen => {}
                Ok(ev) => {
                    seen = ev.seq;
                    let ended = matches!(ev.kind, EventKind::Ended);
                    if slot.send(&tx, pb_flight_event(&ev)).await.is_err() || ended {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    let snap = flight.view(pb_snapshot_event);
                    seen = snap.seq;
                    let ended = snap.state == pb::FlightState::Ended as i32;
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
    rx
}

/// Streams every flight of a map. The stream ends when the map is deleted,
/// the server stops, or as soon as the client goes away.
pub fn watch_map(
    slot: WatcherSlot,
    map: Arc<MapSession>,
    flights: Arc<MapFlights>,
    mut stop: watch::Receiver<bool>,
) -> mpsc::Receiver<WatchItem> {
    let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
    let mut events = flights.subscribe();
    tokio::spawn(async move {
        // Last seq sent per flight.
        let mut seen: HashMap<String, u64> = HashMap::new();
        if send_snapshots(&slot, &tx, &map, &flights, &mut seen, None).await.is_err() {
            return;
        }
        loop {
            let next = tokio::select! {
                r = events.recv() => r,
                _ = stop.wait_for(|s| *s) => return,
                // The client went away (its stream was reset or its
                // connection closed): free the slot now, not at the next
                // event, which on an idle flight or map may never come.
                _ = tx.closed() => return,
            };
            match next {
                Ok(MapEvent::Flight(ev)) => {
                    let last = seen.entry(ev.flight_id.clone()).or_insert(0);
                    if ev.seq <= *last {
                        continue;
                    }
                    *last = ev.seq;
                    if matches!(ev.kind, EventKind::Ended) {
                        seen.remove(&ev.flight_id);
                    }
                    if slot.send(&tx, pb_flight_event(&ev)).await.is_err() {
                        return;
                    }
                }
                Ok(MapEvent::Deleted) | Err(broadcast::error::RecvError::Closed) => return,
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    if send_snapshots(&slot, &tx, &map, &flights, &mut seen, Some(missed)).await.is_err() {
                        return;
                    }
                }
            }
        }
    });
    rx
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
