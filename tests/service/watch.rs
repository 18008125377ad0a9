//! Event streams: a watcher that falls behind gets a RESYNC and holds no one
//! up; ending a flight or deleting its map ends its streams; a watcher that
//! resumes with `after_seq` gets exactly what it missed, or RESYNC when the
//! map's log no longer holds it.

use std::time::{Duration, Instant};
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, core_points, corridor, create, low_lane_flight, name, next_event, p,
    update, Client, Server,
};

#[tokio::test]
async fn a_slow_watcher_gets_resync_and_blocks_no_one() {
    let server = Server::start(ServiceConfig { watch_buffer: 4, ..config() }).await;
    let mut c = server.client().await;
    let mut spec = corridor();
    spec.obstacles.clear();
    create(&mut c, "m", spec).await;
    c.start_flight(pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "f".into(),
        start: Some(p(10.0, 100.0)),
        goal: Some(p(390.0, 100.0)),
        // Big events (a point every 5 cm) fill the stalled stream's HTTP/2
        // window quickly.
        options: Some(pb::PlanOptions {
            sample_spacing_m: Some(0.05),
            sample_lines: Some(true),
            ..Default::default()
        }),
        ..Default::default()
    })
    .await
    .unwrap();
    // A watcher that reads nothing for now, and one that keeps up.
    let mut slow = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let mut fast = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let fast_reader = tokio::spawn(async move {
        let mut last = 0;
        let mut kinds = Vec::new();
        while let Ok(Some(ev)) = fast.message().await {
            last = ev.seq;
            kinds.push(ev.kind);
            if ev.kind == pb::EventKind::Ended as i32 {
                break;
            }
        }
        (last, kinds)
    });
    // Each move puts the obstacle on the current path: one replan each.
    let t = Instant::now();
    let n = 60;
    c.update_obstacles(pb::UpdateObstaclesRequest {
        map_id: "m".into(),
        expected_version: None,
        changes: vec![add(circle(name("o"), 30.0, 100.0, 3.0))],
        ..Default::default()
    })
    .await
    .unwrap();
    for k in 0..n {
        let f = c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
        // A point 30 % to 70 % of the way along the remaining raw path.
        let raw = core_points(&f.raw_path);
        let total = tig_core::metrics::length(&raw);
        let mut s = total * (0.3 + 0.4 * ((k * 7) % 10) as f64 / 10.0);
        let mut at = raw[0];
        for w in raw.windows(2) {
            let len = (w[1] - w[0]).norm();
            if s <= len {
                at = w[0] + (w[1] - w[0]) * (s / len);
                break;
            }
            s -= len;
        }
        let (x, y) = (at.x, at.y);
        let version =
            change(&mut c, "m", None, vec![update(circle(name("o"), x, y, 3.0))]).await.unwrap().version;
        // Wait for the background sync, so the next move sees the new path.
        loop {
            let f = c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
            if f.map_version >= version {
                break;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let updates_took = t.elapsed();
    let final_seq =
        c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner().seq;
    assert!(final_seq > n as u64 / 2, "the moves replanned the flight ({final_seq} events)");
    c.end_flight(pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() }).await.unwrap();
    let (fast_last, fast_kinds) =
        tokio::time::timeout(Duration::from_secs(20), fast_reader).await.unwrap().unwrap();
    assert_eq!(fast_last, final_seq + 1, "the fast watcher saw up to ENDED");
    assert!(fast_kinds.iter().filter(|&&k| k == pb::EventKind::Replanned as i32).count() > n / 2);

    // The flight's events, from the map's log: a flight stream's numbers
    // are the map's, so they skip the map's versions.
    let mut log = c
        .watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: Some(0) })
        .await
        .unwrap()
        .into_inner();
    let mut truth = vec![];
    loop {
        let ev = next_event(&mut log).await;
        if ev.flight_id == "f" {
            truth.push(ev.seq);
            if ev.kind == pb::EventKind::Ended as i32 {
                break;
            }
        }
    }
    assert_eq!(truth.last(), Some(&(final_seq + 1)));
    let after = |seq: u64| truth.iter().position(|&s| s == seq).map(|i| truth[i + 1]);

    // Now read the slow one: a RESYNC, then a snapshot, never a gap without one.
    let mut seq = 0;
    let mut resyncs = 0;
    loop {
        let ev = next_event(&mut slow).await;
        match pb::EventKind::try_from(ev.kind).unwrap() {
            pb::EventKind::Resync => {
                assert!(ev.missed > 0);
                resyncs += 1;
                let snap = next_event(&mut slow).await;
                assert_eq!(snap.kind, pb::EventKind::Snapshot as i32);
                assert!(snap.seq >= seq);
                seq = snap.seq;
                if snap.state == pb::FlightState::Ended as i32 {
                    // It caught up after the end: the snapshot says so.
                    assert_eq!(snap.seq, final_seq + 1);
                    break;
                }
            }
            pb::EventKind::Ended => {
                assert_eq!(Some(ev.seq), after(seq));
                break;
            }
            _ => {
                assert!(
                    seq == 0 || Some(ev.seq) == after(seq),
                    "gap from {seq} to {} without RESYNC",
                    ev.seq
                );
                seq = ev.seq;
            }
        }
    }
    assert!(resyncs >= 1, "the stalled watcher was told to resync");
    assert!(slow.message().await.unwrap().is_none(), "the stream ends after ENDED");
    assert!(updates_took < Duration::from_secs(60));
    server.shutdown().await;
}

#[tokio::test]
async fn ending_flights_and_deleting_maps_end_their_streams() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    for (id, y) in [("a", 20.0), ("b", 180.0)] {
        c.start_flight(pb::StartFlightRequest {
            map_id: "m".into(),
            flight_id: id.into(),
            start: Some(p(10.0, y)),
            goal: Some(p(390.0, y)),
            ..Default::default()
        })
        .await
        .unwrap();
    }
    let (k, _) = code(
        c.start_flight(pb::StartFlightRequest {
            map_id: "m".into(),
            flight_id: "a".into(),
            start: Some(p(10.0, 40.0)),
            goal: Some(p(390.0, 40.0)),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::AlreadyExists);
    let mut wa = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "a".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let mut wm =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    next_event(&mut wa).await;
    let ended = c
        .end_flight(pb::EndFlightRequest { flight_id: "a".into(), ..Default::default() })
        .await
        .unwrap()
        .into_inner()
        .flight
        .expect("EndFlight answers with the flight");
    let event = next_event(&mut wa).await;
    assert_eq!(event.kind, pb::EventKind::Ended as i32);
    // The answer is the flight as it ended: its state, where it was, and
    // the number of the ENDED event its watchers got.
    assert_eq!((ended.flight_id.as_str(), ended.state), ("a", pb::FlightState::Ended as i32));
    assert_eq!((ended.seq, ended.position), (event.seq, Some(p(10.0, 20.0))));
    assert!(wa.message().await.unwrap().is_none());
    let (k, _) =
        code(c.end_flight(pb::EndFlightRequest { flight_id: "a".into(), ..Default::default() }).await);
    assert_eq!(k, Code::NotFound);
    let (k, _) = code(c.get_flight(pb::GetFlightRequest { flight_id: "a".into() }).await);
    assert_eq!(k, Code::NotFound);

    let mut wb = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "b".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    next_event(&mut wb).await;
    let r = c
        .delete_map(pb::DeleteMapRequest { map_id: "m".into(), expected_version: None, ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.n_flights_ended, 1);
    assert_eq!(next_event(&mut wb).await.kind, pb::EventKind::Ended as i32);
    assert!(wb.message().await.unwrap().is_none());
    // The map stream: both snapshots, a's and b's ENDED, then a clean end.
    let mut kinds = Vec::new();
    loop {
        match tokio::time::timeout(Duration::from_secs(10), wm.message()).await.unwrap() {
            Ok(Some(ev)) => kinds.push((ev.flight_id, pb::EventKind::try_from(ev.kind).unwrap())),
            Ok(None) => break,
            Err(e) => panic!("{e}"),
        }
    }
    let ended: Vec<&str> =
        kinds.iter().filter(|(_, k)| *k == pb::EventKind::Ended).map(|(f, _)| f.as_str()).collect();
    assert_eq!(ended, vec!["a", "b"], "{kinds:?}");
    assert_eq!(kinds.last(), Some(&(String::new(), pb::EventKind::MapDeleted)), "the last event says so");
    // A watcher that was away finds the map gone.
    let (k, _) = code(c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: Some(1) }).await);
    assert_eq!(k, Code::NotFound);
    assert!(c.list_flights(pb::ListFlightsRequest::default()).await.unwrap().into_inner().flights.is_empty());
    server.shutdown().await;
}

/// Reads `stream` until an event `last` says is the last one wanted.
async fn read_until(
    stream: &mut tonic::Streaming<pb::FlightEvent>,
    last: impl Fn(&pb::FlightEvent) -> bool,
) -> Vec<pb::FlightEvent> {
    let mut events = vec![];
    loop {
        let ev = next_event(stream).await;
        let done = last(&ev);
        events.push(ev);
        if done {
            return events;
        }
    }
}

/// Nothing more arrives on `stream` for a while.
async fn quiet(stream: &mut tonic::Streaming<pb::FlightEvent>) {
    let next = tokio::time::timeout(Duration::from_millis(300), stream.message()).await;
    assert!(next.is_err(), "no event expected, got {next:?}");
}

async fn watch_map(c: &mut Client, after_seq: Option<u64>) -> tonic::Streaming<pb::FlightEvent> {
    c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq }).await.unwrap().into_inner()
}

async fn watch_flight(c: &mut Client, id: &str, after_seq: Option<u64>) -> tonic::Streaming<pb::FlightEvent> {
    c.watch_flight(pb::WatchFlightRequest { flight_id: id.into(), after_seq }).await.unwrap().into_inner()
}

fn kinds(events: &[pb::FlightEvent]) -> Vec<(u64, pb::EventKind, String)> {
    events.iter().map(|e| (e.seq, pb::EventKind::try_from(e.kind).unwrap(), e.flight_id.clone())).collect()
}

/// Moves obstacle "o" onto the low lane at `x` and waits until every flight
/// has synced with the new version (so its events are out).
async fn block_low_lane(c: &mut Client, x: f64, first: bool) {
    let o = circle(name("o"), x, 20.0, 4.0);
    let version = change(c, "m", None, vec![if first { add(o) } else { update(o) }]).await.unwrap().version;
    for id in ["low", "high"] {
        // One that ended has nothing to sync.
        while let Ok(f) = c.get_flight(pb::GetFlightRequest { flight_id: id.into() }).await {
            if f.into_inner().map_version >= version {
                break;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
}

#[tokio::test]
async fn a_resumed_watch_gets_exactly_the_events_it_missed_in_order() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "low").await;
    c.start_flight(pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "high".into(),
        start: Some(p(10.0, 180.0)),
        goal: Some(p(390.0, 180.0)),
        ..Default::default()
    })
    .await
    .unwrap();
    let mut wm = watch_map(&mut c, None).await;
    let mut wf = watch_flight(&mut c, "low", None).await;
    assert_eq!(next_event(&mut wf).await.kind, pb::EventKind::Snapshot as i32);
    for _ in 0..2 {
        assert_eq!(next_event(&mut wm).await.kind, pb::EventKind::Snapshot as i32);
    }
    block_low_lane(&mut c, 300.0, true).await;
    // Version 2, then low's replan on it.
    let seen = read_until(&mut wm, |e| e.flight_id == "low").await;
    assert_eq!(
        kinds(&seen),
        vec![(3, pb::EventKind::MapUpdated, String::new()), (4, pb::EventKind::Replanned, "low".into())]
    );
    let flight_seen = read_until(&mut wf, |e| e.kind == pb::EventKind::Replanned as i32).await;
    assert_eq!(flight_seen.last().unwrap().seq, 4, "a flight stream carries the map's numbers");
    // Both clients go away; the map and its flights go on.
    drop((wm, wf));
    for x in [250.0, 200.0, 150.0] {
        block_low_lane(&mut c, x, false).await;
    }
    c.report_progress(pb::ReportProgressRequest {
        flight_id: "high".into(),
        position: Some(p(40.0, 180.0)),
        sensed: vec![circle(name("s"), 120.0, 180.0, 4.0)],
        ..Default::default()
    })
    .await
    .unwrap();
    c.end_flight(pb::EndFlightRequest { flight_id: "high".into(), ..Default::default() }).await.unwrap();

    // The whole stream, from the map's log: numbered 1, 2, 3, ... without a gap.
    let mut all = watch_map(&mut c, Some(0)).await;
    let all = read_until(&mut all, |e| e.kind == pb::EventKind::Ended as i32).await;
    let numbers: Vec<u64> = all.iter().map(|e| e.seq).collect();
    assert_eq!(numbers, (1..=numbers.len() as u64).collect::<Vec<_>>(), "{:?}", kinds(&all));
    assert!(all.iter().all(|e| e.kind != pb::EventKind::Snapshot as i32));

    // Resumed after the last event each saw: exactly the rest, then live.
    let mut wm = watch_map(&mut c, Some(4)).await;
    let missed = read_until(&mut wm, |e| e.kind == pb::EventKind::Ended as i32).await;
    assert_eq!(missed, all[4..].to_vec());
    assert!(kinds(&missed).iter().any(|(_, k, _)| *k == pb::EventKind::MapUpdated));
    assert!(kinds(&missed).iter().any(|(_, k, f)| *k == pb::EventKind::Replanned && f == "low"));
    let mut wf = watch_flight(&mut c, "low", Some(4)).await;
    let flight_missed: Vec<_> = all[4..].iter().filter(|e| e.flight_id == "low").cloned().collect();
    assert!(flight_missed.len() >= 2, "{:?}", kinds(&all));
    let got = read_until(&mut wf, |e| e.seq == flight_missed.last().unwrap().seq).await;
    assert_eq!(got, flight_missed);
    quiet(&mut wm).await;
    quiet(&mut wf).await;
    // Then the live events, numbered on.
    let last = all.last().unwrap().seq;
    block_low_lane(&mut c, 280.0, false).await;
    let live = next_event(&mut wm).await;
    assert_eq!((live.kind, live.seq), (pb::EventKind::MapUpdated as i32, last + 1));
    let next = next_event(&mut wm).await;
    assert_eq!((next.flight_id.as_str(), next.seq), ("low", last + 2));
    assert_eq!(next_event(&mut wf).await, next);
    // Up to date: nothing to replay, and no snapshot.
    let mut up_to_date = watch_map(&mut c, Some(last + 2)).await;
    quiet(&mut up_to_date).await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_watch_resumed_from_before_the_kept_history_gets_resync_and_snapshots() {
    let server = Server::start(ServiceConfig { event_history: 4, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "low").await;
    // Far from the lane: map versions only, no replans.
    for k in 0..8 {
        change(&mut c, "m", None, vec![add(circle(num_id(k), 50.0 + 30.0 * k as f64, 150.0, 3.0))])
            .await
            .unwrap();
    }
    let low = c.get_flight(pb::GetFlightRequest { flight_id: "low".into() }).await.unwrap().into_inner();
    assert_eq!(low.seq, 1, "STARTED, then 8 versions");
    let last = 9;
    let mut wm = watch_map(&mut c, Some(2)).await;
    let resync = next_event(&mut wm).await;
    assert_eq!((resync.kind, resync.missed), (pb::EventKind::Resync as i32, last - 2));
    let snap = next_event(&mut wm).await;
    assert_eq!((snap.kind, snap.flight_id.as_str(), snap.seq), (pb::EventKind::Snapshot as i32, "low", 1));
    let mut wf = watch_flight(&mut c, "low", Some(1)).await;
    let resync = next_event(&mut wf).await;
    assert_eq!((resync.kind, resync.flight_id.as_str()), (pb::EventKind::Resync as i32, "low"));
    assert_eq!(next_event(&mut wf).await.kind, pb::EventKind::Snapshot as i32);
    // The last 4 are still there: replayed, no RESYNC.
    let mut kept = watch_map(&mut c, Some(last - 4)).await;
    let replay = read_until(&mut kept, |e| e.seq == last).await;
    assert_eq!(replay.iter().map(|e| e.seq).collect::<Vec<_>>(), vec![6, 7, 8, 9]);
    assert!(replay.iter().all(|e| e.kind == pb::EventKind::MapUpdated as i32));
    // A shutdown ends the resumed streams loudly too.
    server.shutdown().await;
    for w in [&mut wm, &mut wf, &mut kept] {
        let end = tokio::time::timeout(Duration::from_secs(5), w.message()).await.unwrap();
        assert_eq!(end.expect_err("UNAVAILABLE").code(), Code::Unavailable);
    }
}

#[tokio::test]
async fn an_after_seq_past_the_last_event_is_out_of_range_naming_it() {
    // One watcher slot: a refused watch must give it back.
    let server = Server::start(ServiceConfig { max_watchers: 1, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "low").await;
    for after_seq in [2, 17, u64::MAX] {
        let (k, msg) =
            code(c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: Some(after_seq) }).await);
        assert_eq!(k, Code::OutOfRange, "{msg}");
        assert!(msg.starts_with("after_seq:") && msg.contains("past the last event"), "{msg}");
        let (k, msg) = code(
            c.watch_flight(pb::WatchFlightRequest { flight_id: "low".into(), after_seq: Some(after_seq) })
                .await,
        );
        assert_eq!(k, Code::OutOfRange, "{msg}");
        assert!(msg.starts_with("after_seq:"), "{msg}");
    }
    // The last number itself is fine: nothing missed.
    let mut wm = watch_map(&mut c, Some(1)).await;
    quiet(&mut wm).await;
    server.shutdown().await;
}

fn num_id(k: i64) -> pb::ObstacleId {
    pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Num(100 + k)) }
}

#[tokio::test]
async fn a_watcher_that_keeps_dropping_and_resuming_under_concurrent_writers_misses_nothing() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "low").await;
    // Writers: map versions from three clients at once, and flights that
    // start and end (STARTED, ENDED), all on one map's sequence.
    let mut writers = Vec::new();
    for w in 0..3i64 {
        let mut c = server.client().await;
        writers.push(tokio::spawn(async move {
            for k in 0..25i64 {
                let id = num_id(1000 * (w + 1) + k);
                change(
                    &mut c,
                    "m",
                    None,
                    vec![add(circle(id, 20.0 + 15.0 * k as f64, 150.0 + 10.0 * w as f64, 2.0))],
                )
                .await
                .unwrap();
                if k % 8 == 0 {
                    let f = format!("w{w}-{k}");
                    c.start_flight(pb::StartFlightRequest {
                        map_id: "m".into(),
                        flight_id: f.clone(),
                        start: Some(p(10.0, 40.0)),
                        goal: Some(p(390.0, 40.0)),
                        ..Default::default()
                    })
                    .await
                    .unwrap();
                    c.end_flight(pb::EndFlightRequest { flight_id: f, ..Default::default() }).await.unwrap();
                }
            }
        }));
    }
    // The watcher reads a few events, goes away, resumes after the last.
    let mut got: Vec<pb::FlightEvent> = vec![];
    let mut last = 0;
    let mut resumes = 0;
    while writers.iter().any(|w| !w.is_finished()) || resumes < 3 {
        let mut w = watch_map(&mut c, Some(last)).await;
        for _ in 0..(1 + resumes % 5) {
            match tokio::time::timeout(Duration::from_millis(200), w.message()).await {
                Ok(Ok(Some(ev))) => {
                    assert_ne!(ev.kind, pb::EventKind::Snapshot as i32, "a resume sends no snapshot");
                    assert_ne!(ev.kind, pb::EventKind::Resync as i32, "nothing was compacted");
                    last = ev.seq;
                    got.push(ev);
                }
                Ok(other) => panic!("{other:?}"),
                Err(_) => break,
            }
        }
        resumes += 1;
    }
    for w in writers {
        w.await.unwrap();
    }
    // Drain the rest, then compare with the map's whole log.
    let mut w = watch_map(&mut c, Some(last)).await;
    while let Ok(Ok(Some(ev))) = tokio::time::timeout(Duration::from_millis(300), w.message()).await {
        got.push(ev);
    }
    let mut all = watch_map(&mut c, Some(0)).await;
    let mut whole = vec![];
    while let Ok(Ok(Some(ev))) = tokio::time::timeout(Duration::from_millis(300), all.message()).await {
        whole.push(ev);
    }
    // STARTED low, 75 versions, 12 flights started and ended.
    assert_eq!(whole.len(), 1 + 75 + 24, "{:?}", kinds(&whole));
    assert_eq!(whole.iter().map(|e| e.seq).collect::<Vec<_>>(), (1..=whole.len() as u64).collect::<Vec<_>>());
    assert!(resumes > 10, "{resumes} resumes");
    assert_eq!(got, whole, "resumed {resumes} times: every event once, in order");
    // Each version appears once, in order.
    let versions: Vec<u64> =
        whole.iter().filter(|e| e.kind == pb::EventKind::MapUpdated as i32).map(|e| e.map_version).collect();
    assert_eq!(versions, (2..=76).collect::<Vec<_>>());
    server.shutdown().await;
}
