//! Event streams: a watcher that falls behind gets a RESYNC and holds no one
//! up; ending a flight or deleting its map ends its streams.

use std::time::{Duration, Instant};
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, core_points, corridor, create, name, next_event, p, update, Server,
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
    let mut slow =
        c.watch_flight(pb::WatchFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
    let mut fast =
        c.watch_flight(pb::WatchFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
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
                assert_eq!(ev.seq, seq + 1);
                break;
            }
            _ => {
                assert!(seq == 0 || ev.seq == seq + 1, "gap from {seq} to {} without RESYNC", ev.seq);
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
    let mut wa = c.watch_flight(pb::WatchFlightRequest { flight_id: "a".into() }).await.unwrap().into_inner();
    let mut wm = c.watch_map(pb::WatchMapRequest { map_id: "m".into() }).await.unwrap().into_inner();
    next_event(&mut wa).await;
    c.end_flight(pb::EndFlightRequest { flight_id: "a".into(), ..Default::default() }).await.unwrap();
    assert_eq!(next_event(&mut wa).await.kind, pb::EventKind::Ended as i32);
    assert!(wa.message().await.unwrap().is_none());
    let (k, _) =
        code(c.end_flight(pb::EndFlightRequest { flight_id: "a".into(), ..Default::default() }).await);
    assert_eq!(k, Code::NotFound);
    let (k, _) = code(c.get_flight(pb::GetFlightRequest { flight_id: "a".into() }).await);
    assert_eq!(k, Code::NotFound);

    let mut wb = c.watch_flight(pb::WatchFlightRequest { flight_id: "b".into() }).await.unwrap().into_inner();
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
    assert!(c.list_flights(pb::ListFlightsRequest::default()).await.unwrap().into_inner().flights.is_empty());
    server.shutdown().await;
}
