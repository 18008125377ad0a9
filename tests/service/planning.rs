//! PlanPath on stored and inline maps with every planner, the plan cache, and
//! the client deadline, also for plans queued behind a busy planning slot.

use std::time::{Duration, Instant};
use tig_core::geometry::{Ellipse, Point};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;
use tig_planner::service::convert::{pb_map_spec, pb_point};
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, core_points, corridor, create, example, lattice, name, num, p,
    plan_on, scene_at, Server,
};

#[tokio::test]
async fn plans_on_stored_and_inline_maps_carry_path_smoothing_and_metrics() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let file = example("short_a");
    create(&mut c, "short", pb_map_spec(&file.map)).await;
    let r = c
        .plan_path(plan_on("short", 0, pb_point(&file.start), pb_point(&file.goal)))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.status, pb::PlanStatus::Ok as i32);
    assert_eq!((r.map_id.as_str(), r.map_version, r.planner.as_str()), ("short", 1, "s-tig"));
    let scene = Scene::new(file.map.clone()).unwrap();
    let waypoints = core_points(&r.waypoints);
    assert_eq!((waypoints[0], *waypoints.last().unwrap()), (file.start, file.goal));
    verify_polyline(&scene, &waypoints).unwrap();
    let smoothed = r.smoothed.as_ref().unwrap();
    verify_polyline(&scene, &core_points(&smoothed.polyline)).unwrap();
    assert!(smoothed.pieces.iter().any(|p| matches!(p.piece, Some(pb::path_piece::Piece::Curve(_)))));
    let raw = r.raw_metrics.unwrap();
    let direct = (file.goal - file.start).norm();
    assert!(raw.length_m >= direct - 1e-9 && raw.length_m < 1.5 * direct, "{}", raw.length_m);
    assert!(raw.min_clearance_inflated_m >= -1e-6);
    assert!(r.smoothed_metrics.unwrap().length_m <= raw.length_m + 1e-6, "smoothing cuts corners");
    assert!(r.expansions > 0 && r.plan_time.is_some());

    // Straight pieces are one polyline segment each unless sample_lines asks
    // for points along them too; the path is the same either way.
    let mut sampled = plan_on("short", 0, pb_point(&file.start), pb_point(&file.goal));
    sampled.options = Some(pb::PlanOptions { sample_lines: Some(true), ..Default::default() });
    let sampled = c.plan_path(sampled).await.unwrap().into_inner();
    let dense = core_points(&sampled.smoothed.as_ref().unwrap().polyline);
    verify_polyline(&scene, &dense).unwrap();
    assert!(dense.windows(2).all(|w| (w[1] - w[0]).norm() <= 1.01));
    let sparse = core_points(&smoothed.polyline);
    assert!(sparse.len() < dense.len() && sparse.iter().all(|p| dense.contains(p)));
    assert_eq!(sampled.smoothed.as_ref().unwrap().pieces, smoothed.pieces);

    // Inline, without smoothing, with the paper's variant.
    let inline = c
        .plan_path(pb::PlanPathRequest {
            target: Some(pb::plan_path_request::Target::InlineMap(pb_map_spec(&file.map))),
            version: 0,
            start: Some(pb_point(&file.start)),
            goal: Some(pb_point(&file.goal)),
            options: Some(pb::PlanOptions {
                planner: pb::PlannerKind::STigPaper as i32,
                smoothing: Some(false),
                ..Default::default()
            }),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!((inline.map_id.as_str(), inline.map_version, inline.planner.as_str()), ("", 0, "s-tig-paper"));
    assert!(inline.smoothed.is_none());
    verify_polyline(&scene, &core_points(&inline.waypoints)).unwrap();

    // The baselines plan through the same pipeline: verified like S-TIG.
    for (kind, name) in [(pb::PlannerKind::TangentGraph, "tangent-graph"), (pb::PlannerKind::Astar, "astar")]
    {
        let mut req = plan_on("short", 0, pb_point(&file.start), pb_point(&file.goal));
        req.options = Some(pb::PlanOptions { planner: kind as i32, ..Default::default() });
        let r = c.plan_path(req).await.unwrap().into_inner();
        assert_eq!((r.status, r.planner.as_str()), (pb::PlanStatus::Ok as i32, name));
        verify_polyline(&scene, &core_points(&r.waypoints)).unwrap();
        if kind == pb::PlannerKind::TangentGraph {
            // The exact optimum is never longer than S-TIG's path.
            assert!(r.raw_metrics.unwrap().length_m <= raw.length_m + 1e-6);
        }
    }
    let mut req = plan_on("short", 0, pb_point(&file.start), pb_point(&file.goal));
    req.options = Some(pb::PlanOptions {
        planner: pb::PlannerKind::Prm as i32,
        alpha: Some(1.0),
        ..Default::default()
    });
    let (k, msg) = code(c.plan_path(req).await);
    assert_eq!((k, msg.as_str()), (Code::InvalidArgument, "options.alpha: applies to S-TIG only"));
    let (k, msg) = code(
        c.start_flight(pb::StartFlightRequest {
            map_id: "short".into(),
            start: Some(pb_point(&file.start)),
            goal: Some(pb_point(&file.goal)),
            options: Some(pb::PlanOptions { planner: pb::PlannerKind::Apf as i32, ..Default::default() }),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument);
    assert!(msg.starts_with("options.planner: flights replan with D-TIG"), "{msg}");

    // "No path" is an answer with a reason.
    let walled = example("unreachable_a");
    let none = c
        .plan_path(pb::PlanPathRequest {
            target: Some(pb::plan_path_request::Target::InlineMap(pb_map_spec(&walled.map))),
            version: 0,
            start: Some(pb_point(&walled.start)),
            goal: Some(pb_point(&walled.goal)),
            options: None,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(none.status, pb::PlanStatus::NoPath as i32);
    let why = none.no_path.unwrap();
    assert_eq!(why.code, pb::NoPathCode::Separated as i32, "{}", why.message);
    // The ring of ten round the goal, not the 43 other obstacles.
    assert_eq!(why.obstacles, (0..10).map(num).collect::<Vec<_>>(), "{}", why.message);
    assert!(none.waypoints.is_empty());
    server.shutdown().await;
}

#[tokio::test]
async fn repeated_plans_come_from_the_cache_until_the_map_changes() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "depot", corridor()).await;
    let query = || plan_on("depot", 0, p(10.0, 100.0), p(390.0, 100.0));
    let first = c.plan_path(query()).await.unwrap().into_inner();
    let again = c.plan_path(query()).await.unwrap().into_inner();
    assert!(!first.cached && again.cached);
    assert_eq!(pb::PlanPathResponse { cached: false, ..again.clone() }, first, "the same answer, marked");
    // Pinning the version it was planned on is the same query.
    let pinned =
        c.plan_path(plan_on("depot", 1, p(10.0, 100.0), p(390.0, 100.0))).await.unwrap().into_inner();
    assert!(pinned.cached);
    // Other options are another query.
    let mut raw = query();
    raw.options = Some(pb::PlanOptions { smoothing: Some(false), ..Default::default() });
    let raw = c.plan_path(raw).await.unwrap().into_inner();
    assert!(!raw.cached && raw.smoothed.is_none());

    // A new version is planned afresh, around the new obstacle.
    change(&mut c, "depot", None, vec![add(circle(num(2), 300.0, 100.0, 40.0))]).await.unwrap();
    let moved = c.plan_path(query()).await.unwrap().into_inner();
    assert!(!moved.cached && moved.map_version == 2);
    let scene = scene_at(&mut c, "depot", 2).await;
    verify_polyline(&scene, &core_points(&moved.waypoints)).unwrap();
    assert!(verify_polyline(&scene, &core_points(&first.waypoints)).is_err(), "the old path is blocked");

    // A map deleted and created again under the same id is not the old one.
    c.delete_map(pb::DeleteMapRequest {
        map_id: "depot".into(),
        expected_version: None,
        ..Default::default()
    })
    .await
    .unwrap();
    let mut walled = corridor();
    walled.obstacles.push(circle(num(3), 100.0, 100.0, 30.0));
    create(&mut c, "depot", walled).await;
    let fresh = c.plan_path(query()).await.unwrap().into_inner();
    assert!(!fresh.cached && fresh.map_version == 1);
    verify_polyline(&scene_at(&mut c, "depot", 1).await, &core_points(&fresh.waypoints)).unwrap();
    assert_ne!(fresh.waypoints, first.waypoints);
    server.shutdown().await;

    // Turned off, nothing is cached.
    let server = Server::start(ServiceConfig { plan_cache_bytes: 0, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "depot", corridor()).await;
    for _ in 0..2 {
        assert!(!c.plan_path(query()).await.unwrap().into_inner().cached);
    }
    server.shutdown().await;
}

#[tokio::test]
async fn the_client_deadline_bounds_planning() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "lattice", lattice(60)).await;
    let side = 20.0 * 61.0;
    // The exact optimum among 3,600 obstacles takes far longer than the
    // deadline in any build; S-TIG is now fast enough to finish within it.
    let mut plan = plan_on("lattice", 0, p(5.0, 5.0), p(side - 5.0, side - 5.0));
    plan.options =
        Some(pb::PlanOptions { planner: pb::PlannerKind::TangentGraph as i32, ..Default::default() });
    let mut req = tonic::Request::new(plan);
    req.set_timeout(Duration::from_millis(500));
    let t = Instant::now();
    let (k, msg) = code(c.plan_path(req).await);
    assert_eq!(
        (k, msg.as_str()),
        (Code::DeadlineExceeded, "planning did not finish within the request deadline")
    );
    assert!(t.elapsed() < Duration::from_secs(2), "answered near the deadline, took {:?}", t.elapsed());
    // The server is fine afterwards.
    let ok = c.plan_path(plan_on("lattice", 0, p(5.0, 5.0), p(15.0, 5.0))).await.unwrap().into_inner();
    assert_eq!(ok.status, pb::PlanStatus::Ok as i32);
    server.shutdown().await;
}

#[tokio::test]
async fn plans_waiting_for_a_planning_slot_keep_their_deadline() {
    let server = Server::start(ServiceConfig { plan_workers: 1, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "lattice", lattice(60)).await;
    create(&mut c, "corridor", corridor()).await;
    // The only slot is busy with an exact optimum among 3,600 obstacles.
    let side = 20.0 * 61.0;
    let mut long = plan_on("lattice", 0, p(5.0, 5.0), p(side - 5.0, side - 5.0));
    long.options =
        Some(pb::PlanOptions { planner: pb::PlannerKind::TangentGraph as i32, ..Default::default() });
    let mut long = tonic::Request::new(long);
    long.set_timeout(Duration::from_secs(3));
    let mut c2 = c.clone();
    let long = tokio::spawn(async move { c2.plan_path(long).await });
    tokio::time::sleep(Duration::from_millis(300)).await;

    let mut queued = tonic::Request::new(plan_on("corridor", 0, p(10.0, 100.0), p(390.0, 100.0)));
    queued.set_timeout(Duration::from_millis(400));
    let t = Instant::now();
    let (k, _) = code(c.plan_path(queued).await);
    assert_eq!(k, Code::DeadlineExceeded, "a plan queued behind the busy slot keeps its deadline");
    assert!(t.elapsed() < Duration::from_secs(2), "took {:?}", t.elapsed());

    // Finished or out of time, it gives the slot back.
    match long.await.unwrap() {
        Ok(r) => assert_eq!(r.into_inner().status, pb::PlanStatus::Ok as i32),
        Err(e) => assert_eq!(e.code(), Code::DeadlineExceeded),
    }
    let ok = c.plan_path(plan_on("corridor", 0, p(10.0, 100.0), p(390.0, 100.0))).await.unwrap().into_inner();
    assert_eq!(ok.status, pb::PlanStatus::Ok as i32);
    server.shutdown().await;
}

/// The offset model end to end: the stored map states it, the answer states
/// it, every path point keeps the margin from the real obstacles, and a start
/// beside the tip of an elongated obstacle gets a warning naming it.
#[tokio::test]
async fn the_offset_model_is_stored_stated_and_kept() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let wall = pb::Obstacle { id: Some(name("wall")), x: 200.0, y: 100.0, a: 60.0, b: 2.0, theta: 0.3 };
    let spec = pb::MapSpec {
        name: "yard".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 400.0, ymax: 200.0 }),
        safety_margin: 3.0,
        obstacles: vec![wall.clone()],
        clearance_model: pb::ClearanceModel::Offset as i32,
    };
    let stored = create(&mut c, "yard", spec.clone()).await;
    assert_eq!(stored.spec.unwrap().clearance_model, pb::ClearanceModel::Offset as i32);
    let r = c.plan_path(plan_on("yard", 0, p(10.0, 100.0), p(390.0, 120.0))).await.unwrap().into_inner();
    assert_eq!(r.status, pb::PlanStatus::Ok as i32);
    assert_eq!(r.clearance_model, pb::ClearanceModel::Offset as i32);
    assert!(r.warnings.is_empty());
    let real = Ellipse::new(Point::new(wall.x, wall.y), wall.a, wall.b, wall.theta);
    for poly in [core_points(&r.waypoints), core_points(&r.smoothed.unwrap().polyline)] {
        let d = tig_core::metrics::min_clearance(&poly, &[real]);
        assert!(d >= 3.0 - 1e-6, "{d}");
    }
    // Just outside the Eq. 1 tip (a + r = 63 m along the axis), but 3 m from
    // the wall only there: a start 1 % beyond the Eq. 1 boundary at 20
    // degrees of eccentric angle is closer than 3 m.
    let eq1 = real.inflated(3.0);
    let start = eq1.center + (eq1.boundary_point(0.35) - eq1.center) * 1.01;
    assert!(real.signed_distance(&start) < 3.0);
    let r = c.plan_path(plan_on("yard", 0, pb_point(&start), p(390.0, 120.0))).await.unwrap().into_inner();
    assert_eq!(r.status, pb::PlanStatus::Ok as i32, "{:?}", r.no_path);
    let [w] = r.warnings.as_slice() else { panic!("{:?}", r.warnings) };
    assert_eq!((w.endpoint.as_str(), w.obstacle.clone()), ("start", Some(name("wall"))));
    assert!(w.kept_m <= w.distance_m && w.kept_m > 0.0, "{w:?}");
    let d = tig_core::metrics::min_clearance(&core_points(&r.waypoints), &[real]);
    assert!(d >= w.kept_m - 1e-6, "{d} {w:?}");
    // Unspecified is the server's default, offset, and stated; eq1 when
    // asked for, stated too.
    for (asked, used) in [
        (pb::ClearanceModel::Unspecified, pb::ClearanceModel::Offset),
        (pb::ClearanceModel::Eq1, pb::ClearanceModel::Eq1),
    ] {
        let spec = pb::MapSpec { clearance_model: asked as i32, ..spec.clone() };
        let inline = pb::PlanPathRequest {
            target: Some(pb::plan_path_request::Target::InlineMap(spec.clone())),
            start: Some(p(10.0, 100.0)),
            goal: Some(p(390.0, 120.0)),
            ..Default::default()
        };
        let r = c.plan_path(inline).await.unwrap().into_inner();
        assert_eq!(r.clearance_model, used as i32, "{asked:?}");
        let id = format!("yard-{}", asked.as_str_name());
        let stored = create(&mut c, &id, spec).await;
        assert_eq!(stored.spec.unwrap().clearance_model, used as i32, "{asked:?}");
        let r = c.plan_path(plan_on(&id, 0, p(10.0, 100.0), p(390.0, 120.0))).await.unwrap().into_inner();
        assert_eq!(r.clearance_model, used as i32, "{asked:?}");
    }
    server.shutdown().await;
}
