//! Flights: an obstacle update or a sensed obstacle replans the flights it
//! blocks, by each flight's mode, and streams the replanned subpath.

use tig_core::verify::verify_polyline;
use tig_planner::service::pb;
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, core_points, corridor, create, name, next_event, num, p, remove,
    scene_at, Server,
};

/// Events until one of `kind` for `flight` arrives.
async fn wait_for(
    stream: &mut tonic::Streaming<pb::FlightEvent>,
    flight: &str,
    kind: pb::EventKind,
) -> pb::FlightEvent {
    loop {
        let ev = next_event(stream).await;
        if ev.flight_id == flight && ev.kind == kind as i32 {
            return ev;
        }
    }
}

#[tokio::test]
async fn an_obstacle_update_replans_blocked_flights_and_streams_the_subpath() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let flight = |id: &str, y: f64| pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: id.into(),
        vehicle_id: format!("uav-{id}"),
        start: Some(p(10.0, y)),
        goal: Some(p(390.0, y)),
        ..Default::default()
    };
    let low = c.start_flight(flight("low", 30.0)).await.unwrap().into_inner();
    assert_eq!(low.state, pb::FlightState::Active as i32);
    assert_eq!((low.seq, low.map_version), (1, 1));
    c.start_flight(flight("high", 170.0)).await.unwrap();
    let mut map_watch =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    let mut low_watch = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "low".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let snap = next_event(&mut low_watch).await;
    assert_eq!(snap.kind, pb::EventKind::Snapshot as i32);
    assert_eq!(snap.flyable_path, low.flyable_path);
    let mut snapshots: Vec<String> = Vec::new();
    for _ in 0..2 {
        let ev = next_event(&mut map_watch).await;
        assert_eq!(ev.kind, pb::EventKind::Snapshot as i32);
        snapshots.push(ev.flight_id);
    }
    snapshots.sort();
    assert_eq!(snapshots, vec!["high", "low"]);

    // A pop-up on the low flight's path only.
    let r = change(&mut c, "m", None, vec![add(circle(name("popup"), 300.0, 30.0, 8.0))]).await.unwrap();
    assert_eq!((r.version, r.n_flights), (2, 2));
    let ev = wait_for(&mut low_watch, "low", pb::EventKind::Replanned).await;
    // One sequence for the map: STARTED low 1, STARTED high 2, version 2 is
    // 3, so the replan on it is 4.
    assert_eq!((ev.map_version, ev.seq), (2, 4));
    assert_eq!(ev.blocked_by, vec![name("popup")]);
    assert!(ev.subpath.len() >= 2);
    assert!(ev.replaced.as_ref().unwrap().from_s_m < ev.replaced.as_ref().unwrap().to_s_m);
    assert!(ev.replan_time.is_some());
    let v2 = scene_at(&mut c, "m", 2).await;
    verify_polyline(&v2, &core_points(&ev.flyable_path)).unwrap();
    verify_polyline(&v2, &core_points(&ev.subpath)).unwrap();
    let updated = next_event(&mut map_watch).await;
    assert_eq!((updated.kind, updated.seq, updated.map_version), (pb::EventKind::MapUpdated as i32, 3, 2));
    assert!(updated.flight_id.is_empty());
    let from_map = next_event(&mut map_watch).await;
    assert_eq!(from_map, ev, "the map stream carries the same event");

    // The next events on the map stream are version 3 and the high flight's
    // replan on it: the first pop-up did not touch it.
    change(&mut c, "m", None, vec![add(circle(name("popup2"), 100.0, 170.0, 8.0))]).await.unwrap();
    let updated = next_event(&mut map_watch).await;
    assert_eq!((updated.kind, updated.seq, updated.map_version), (pb::EventKind::MapUpdated as i32, 5, 3));
    let ev = next_event(&mut map_watch).await;
    assert_eq!(
        (ev.flight_id.as_str(), ev.kind, ev.map_version),
        ("high", pb::EventKind::Replanned as i32, 3)
    );
    let high = c.get_flight(pb::GetFlightRequest { flight_id: "high".into() }).await.unwrap().into_inner();
    assert_eq!(high.flyable_path, ev.flyable_path);
    assert_eq!(high.vehicle_id, "uav-high");
    // It skipped version 2 (nothing near its path) but knows it now.
    assert_eq!((high.map_version, high.n_known_obstacles), (3, 3));
    verify_polyline(&scene_at(&mut c, "m", 3).await, &core_points(&high.flyable_path)).unwrap();

    // A pop-up over the goal blocks the flight; removing it clears it.
    change(&mut c, "m", None, vec![add(circle(name("lid"), 390.0, 30.0, 6.0))]).await.unwrap();
    let ev = wait_for(&mut low_watch, "low", pb::EventKind::Blocked).await;
    assert_eq!(ev.state, pb::FlightState::Blocked as i32);
    assert_eq!(ev.no_path.unwrap().code, pb::NoPathCode::GoalCovered as i32);
    change(&mut c, "m", None, vec![remove(name("lid"))]).await.unwrap();
    let ev = wait_for(&mut low_watch, "low", pb::EventKind::Cleared).await;
    assert_eq!(ev.state, pb::FlightState::Active as i32);

    let listed = c
        .list_flights(pb::ListFlightsRequest { map_id: "m".into(), ..Default::default() })
        .await
        .unwrap()
        .into_inner()
        .flights;
    assert_eq!(listed.iter().map(|f| f.flight_id.as_str()).collect::<Vec<_>>(), vec!["high", "low"]);
    server.shutdown().await;
}

#[tokio::test]
async fn a_ring_closing_round_the_goal_blocks_the_flight_naming_the_minimal_wall_sorted() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let start = pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "f".into(),
        vehicle_id: "uav".into(),
        start: Some(p(10.0, 100.0)),
        goal: Some(p(330.0, 100.0)),
        ..Default::default()
    };
    c.start_flight(start).await.unwrap();
    let mut watch = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    // Ten overlapping circles round the goal, numbers and names mixed, with
    // clutter inside the ring and across it that the answer must not name.
    let member = |i: i64| if i % 2 == 0 { num(20 + i) } else { name(&format!("r{i}")) };
    let mut ring: Vec<pb::ObstacleChange> = (0..10)
        .map(|i| {
            let phi = std::f64::consts::TAU * i as f64 / 10.0;
            add(circle(member(i), 330.0 + 30.0 * phi.cos(), 100.0 + 30.0 * phi.sin(), 9.0))
        })
        .collect();
    ring.push(add(circle(name("inside"), 330.0, 118.0, 3.0)));
    ring.push(add(circle(num(5), 365.0, 100.0, 6.0)));
    change(&mut c, "m", None, ring).await.unwrap();
    let ev = wait_for(&mut watch, "f", pb::EventKind::Blocked).await;
    assert_eq!(ev.state, pb::FlightState::Blocked as i32);
    let why = ev.no_path.unwrap();
    assert_eq!(why.code, pb::NoPathCode::Separated as i32, "{}", why.message);
    let want: Vec<pb::ObstacleId> = [0, 2, 4, 6, 8].into_iter().chain([1, 3, 5, 7, 9]).map(member).collect();
    assert_eq!(why.obstacles, want, "{}", why.message);
    assert!(
        why.message.ends_with("obstacles 20, 22, 24, 26, 28, \"r1\", \"r3\", \"r5\", \"r7\", \"r9\""),
        "{}",
        why.message
    );
    server.shutdown().await;
}

#[tokio::test]
async fn sensed_obstacles_reach_the_map_and_every_flight_by_its_mode() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let mut spec = corridor();
    spec.obstacles.clear();
    create(&mut c, "m", spec).await;
    let start = |id: &str, mode: pb::FlightMode, y: f64| pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: id.into(),
        start: Some(p(10.0, y)),
        goal: Some(p(390.0, y)),
        mode: mode as i32,
        sensor_range_m: 40.0,
        ..Default::default()
    };
    c.start_flight(start("scout", pb::FlightMode::Unknown, 100.0)).await.unwrap();
    c.start_flight(start("known", pb::FlightMode::Known, 110.0)).await.unwrap();
    let partial = c.start_flight(start("partial", pb::FlightMode::Partial, 90.0)).await.unwrap().into_inner();
    let mut map_watch =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    for _ in 0..3 {
        next_event(&mut map_watch).await;
    }

    // The scout reports a wall across all three lanes, 40 m ahead of it.
    let report = c
        .report_progress(pb::ReportProgressRequest {
            flight_id: "scout".into(),
            position: Some(p(100.0, 100.0)),
            sensed: vec![pb::Obstacle {
                id: Some(name("wall")),
                x: 140.0,
                y: 100.0,
                a: 4.0,
                b: 25.0,
                theta: 0.0,
            }],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(report.map_version, 2);
    let ev = report.event.expect("the scout replanned in the same call");
    assert_eq!((ev.kind, ev.map_version), (pb::EventKind::Replanned as i32, 2));
    assert_eq!(ev.blocked_by, vec![name("wall")]);
    let scout = report.flight.unwrap();
    assert_eq!(scout.position, Some(p(100.0, 100.0)));
    assert_eq!(scout.flyable_path[0], p(100.0, 100.0));

    // KNOWN learns it at once; PARTIAL is still at x = 10, 130 m away.
    let ev = wait_for(&mut map_watch, "known", pb::EventKind::Replanned).await;
    assert_eq!(ev.map_version, 2);
    let partial_now =
        c.get_flight(pb::GetFlightRequest { flight_id: "partial".into() }).await.unwrap().into_inner();
    assert_eq!(partial_now.n_known_obstacles, 0);
    assert_eq!(partial_now.flyable_path, partial.flyable_path);
    // Closer, it sees the wall and replans in the report's answer.
    let r = c
        .report_progress(pb::ReportProgressRequest {
            flight_id: "partial".into(),
            position: Some(p(110.0, 90.0)),
            sensed: vec![],
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.map_version, 2, "a report without sensed obstacles makes no version");
    assert_eq!(r.event.unwrap().kind, pb::EventKind::Replanned as i32);
    assert_eq!(r.flight.unwrap().n_known_obstacles, 1);
    let v2 = scene_at(&mut c, "m", 2).await;
    for id in ["scout", "known", "partial"] {
        let f = c.get_flight(pb::GetFlightRequest { flight_id: id.into() }).await.unwrap().into_inner();
        verify_polyline(&v2, &core_points(&f.flyable_path)).unwrap_or_else(|v| panic!("{id}: {v}"));
    }

    // Refused reports change nothing.
    let (k, _) = code(
        c.report_progress(pb::ReportProgressRequest {
            flight_id: "scout".into(),
            position: Some(p(-5.0, 100.0)),
            sensed: vec![circle(name("x"), 300.0, 100.0, 3.0)],
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument);
    let (k, _) = code(
        c.report_progress(pb::ReportProgressRequest {
            flight_id: "scout".into(),
            position: None,
            sensed: vec![pb::Obstacle { a: f64::NAN, ..circle(name("x"), 300.0, 100.0, 3.0) }],
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument);
    let m = c.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!(m.version, 2);
    let (k, _) = code(
        c.report_progress(pb::ReportProgressRequest { flight_id: "nope".into(), ..Default::default() }).await,
    );
    assert_eq!(k, Code::NotFound);
    let (k, msg) = code(
        c.start_flight(pb::StartFlightRequest {
            sensor_range_m: 0.0,
            ..start("bad", pb::FlightMode::Unknown, 50.0)
        })
        .await,
    );
    assert_eq!(
        (k, msg.as_str()),
        (Code::InvalidArgument, "sensor_range_m: must be > 0 for PARTIAL and UNKNOWN flights")
    );
    let (k, _) = code(
        c.start_flight(pb::StartFlightRequest {
            start: Some(p(140.0, 100.0)),
            ..start("bad", pb::FlightMode::Known, 0.0)
        })
        .await,
    );
    assert_eq!(k, Code::FailedPrecondition);
    server.shutdown().await;
}
