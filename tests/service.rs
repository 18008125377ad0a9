//! The gRPC service end to end: each test starts the real server on an
//! ephemeral port and drives it with the generated tonic client. Paths that
//! come back are checked again here with the core's exact verifier, on the
//! map version the server says it planned on.

use std::time::{Duration, Instant};
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Map, MapFile, Obstacle, ObstacleId};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;
use tig_planner::service::convert::{pb_map_spec, pb_point};
use tig_planner::service::pb;
use tig_planner::service::pb::planner_service_client::PlannerServiceClient;
use tig_planner::service::{self, ServiceConfig};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::Channel;
use tonic::Code;

type Client = PlannerServiceClient<Channel>;

struct Server {
    addr: String,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<(), service::ServeError>>,
}

impl Server {
    async fn start(config: ServiceConfig) -> Server {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = format!("http://{}", listener.local_addr().unwrap());
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(service::run(listener, config, async {
            let _ = rx.await;
        }));
        Server { addr, stop: Some(tx), task }
    }

    async fn client(&self) -> Client {
        self.try_client().await.unwrap()
    }

    async fn try_client(&self) -> Result<Client, tonic::transport::Error> {
        let channel = tonic::transport::Endpoint::from_shared(self.addr.clone()).unwrap().connect().await?;
        Ok(PlannerServiceClient::new(channel).max_decoding_message_size(64 << 20))
    }

    /// Signals shutdown and waits for the server to return.
    async fn shutdown(mut self) -> Duration {
        let t = Instant::now();
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(20), self.task)
            .await
            .expect("server stops")
            .unwrap()
            .unwrap();
        t.elapsed()
    }
}

fn config() -> ServiceConfig {
    ServiceConfig { drain_timeout: Duration::from_secs(2), ..ServiceConfig::default() }
}

fn p(x: f64, y: f64) -> pb::Point {
    pb::Point { x, y }
}

fn num(n: i64) -> pb::ObstacleId {
    pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Num(n)) }
}

fn name(s: &str) -> pb::ObstacleId {
    pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Name(s.into())) }
}

fn circle(id: pb::ObstacleId, x: f64, y: f64, r: f64) -> pb::Obstacle {
    pb::Obstacle { id: Some(id), x, y, a: r, b: r, theta: 0.0 }
}

/// A 400 x 200 map, margin 2, with one obstacle in the middle.
fn corridor() -> pb::MapSpec {
    pb::MapSpec {
        name: "corridor".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 400.0, ymax: 200.0 }),
        safety_margin: 2.0,
        obstacles: vec![circle(num(1), 200.0, 100.0, 20.0)],
    }
}

fn example(name: &str) -> MapFile {
    let path = format!("{}/examples/maps/{name}.json", env!("CARGO_MANIFEST_DIR"));
    MapFile::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

async fn create(client: &mut Client, id: &str, spec: pb::MapSpec) -> pb::Map {
    client
        .create_map(pb::CreateMapRequest { map_id: id.into(), spec: Some(spec) })
        .await
        .unwrap()
        .into_inner()
}

fn add(o: pb::Obstacle) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Add(o)) }
}

fn update(o: pb::Obstacle) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Update(o)) }
}

fn remove(id: pb::ObstacleId) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Remove(id)) }
}

async fn change(
    client: &mut Client,
    map_id: &str,
    expected: Option<u64>,
    changes: Vec<pb::ObstacleChange>,
) -> Result<pb::UpdateObstaclesResponse, tonic::Status> {
    client
        .update_obstacles(pb::UpdateObstaclesRequest {
            map_id: map_id.into(),
            expected_version: expected,
            changes,
        })
        .await
        .map(|r| r.into_inner())
}

/// Starts flight `flight_id` along the low lane (y = 20) of a [`corridor`]
/// map, clear of its obstacle.
async fn low_lane_flight(client: &mut Client, map_id: &str, flight_id: &str) {
    client
        .start_flight(pb::StartFlightRequest {
            map_id: map_id.into(),
            flight_id: flight_id.into(),
            start: Some(p(10.0, 20.0)),
            goal: Some(p(390.0, 20.0)),
            ..Default::default()
        })
        .await
        .unwrap();
}

fn plan_on(map_id: &str, version: u64, start: pb::Point, goal: pb::Point) -> pb::PlanPathRequest {
    pb::PlanPathRequest {
        target: Some(pb::plan_path_request::Target::MapId(map_id.into())),
        version,
        start: Some(start),
        goal: Some(goal),
        options: None,
    }
}

fn core_points(ps: &[pb::Point]) -> Vec<Point> {
    ps.iter().map(|q| Point::new(q.x, q.y)).collect()
}

/// The scene of `map` as the server stores it, from GetMap.
async fn scene_at(client: &mut Client, map_id: &str, version: u64) -> Scene {
    let m = client.get_map(pb::GetMapRequest { map_id: map_id.into(), version }).await.unwrap().into_inner();
    assert_eq!(m.version, version);
    let spec = m.spec.unwrap();
    let b = spec.bounds.unwrap();
    let obstacles = spec
        .obstacles
        .iter()
        .map(|o| Obstacle {
            id: match o.id.as_ref().unwrap().kind.as_ref().unwrap() {
                pb::obstacle_id::Kind::Num(n) => ObstacleId::Int(*n),
                pb::obstacle_id::Kind::Name(s) => ObstacleId::Str(s.clone()),
            },
            x: o.x,
            y: o.y,
            a: o.a,
            b: o.b,
            theta: o.theta,
        })
        .collect();
    Scene::new(Map {
        name: spec.name,
        bounds: Bounds::from([b.xmin, b.ymin, b.xmax, b.ymax]),
        safety_margin: spec.safety_margin,
        obstacles,
    })
    .unwrap()
}

fn code<T: std::fmt::Debug>(r: Result<T, tonic::Status>) -> (Code, String) {
    let e = r.expect_err("expected an error");
    (e.code(), e.message().to_string())
}

/// The next event on a stream, within 10 s.
async fn next_event(stream: &mut tonic::Streaming<pb::FlightEvent>) -> pb::FlightEvent {
    tokio::time::timeout(Duration::from_secs(10), stream.message())
        .await
        .expect("an event within 10 s")
        .expect("stream ok")
        .expect("stream still open")
}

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
async fn map_sessions_create_get_list_delete() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let named = create(&mut c, "yard", corridor()).await;
    assert_eq!((named.map_id.as_str(), named.version, named.n_flights), ("yard", 1, 0));
    assert_eq!(named.spec.as_ref().unwrap().obstacles.len(), 1);
    let auto = create(&mut c, "", corridor()).await;
    assert!(auto.map_id.starts_with("map-"), "{}", auto.map_id);

    let got = c.get_map(pb::GetMapRequest { map_id: "yard".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!(got, named);
    let list = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps;
    let ids: Vec<&str> = list.iter().map(|m| m.map_id.as_str()).collect();
    assert_eq!(ids, vec!["yard", auto.map_id.as_str()]);
    assert_eq!(list[0].n_obstacles, 1);

    let (k, msg) =
        code(c.create_map(pb::CreateMapRequest { map_id: "yard".into(), spec: Some(corridor()) }).await);
    assert_eq!((k, msg.as_str()), (Code::AlreadyExists, "map yard already exists"));
    let (k, msg) =
        code(c.create_map(pb::CreateMapRequest { map_id: "no spaces".into(), spec: Some(corridor()) }).await);
    assert_eq!(k, Code::InvalidArgument);
    assert!(msg.starts_with("map_id:"), "{msg}");

    let (k, msg) =
        code(c.delete_map(pb::DeleteMapRequest { map_id: "yard".into(), expected_version: Some(7) }).await);
    assert_eq!(k, Code::FailedPrecondition);
    assert!(msg.starts_with("expected_version: map yard is at version 1, not the expected 7"), "{msg}");
    c.delete_map(pb::DeleteMapRequest { map_id: "yard".into(), expected_version: Some(1) }).await.unwrap();
    let (k, msg) = code(c.get_map(pb::GetMapRequest { map_id: "yard".into(), version: 0 }).await);
    assert_eq!((k, msg.as_str()), (Code::NotFound, "map yard not found"));
    let (k, _) =
        code(c.delete_map(pb::DeleteMapRequest { map_id: "yard".into(), expected_version: None }).await);
    assert_eq!(k, Code::NotFound);
    assert_eq!(c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps.len(), 1);
    server.shutdown().await;
}

#[tokio::test]
async fn invalid_input_is_refused_with_the_field_named_and_changes_nothing() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let bad_spec = |edit: &dyn Fn(&mut pb::MapSpec)| {
        let mut s = corridor();
        s.obstacles.push(circle(name("tower"), 50.0, 50.0, 5.0));
        edit(&mut s);
        pb::CreateMapRequest { map_id: String::new(), spec: Some(s) }
    };
    let cases: Vec<(pb::CreateMapRequest, Code, &str)> = vec![
        (
            bad_spec(&|s| s.obstacles[1].x = f64::NAN),
            Code::InvalidArgument,
            "obstacle \"tower\": x is not a finite number",
        ),
        (
            bad_spec(&|s| s.obstacles[0].b = -1.0),
            Code::InvalidArgument,
            "obstacle 1: semi-axis b must be > 0, got -1",
        ),
        (
            bad_spec(&|s| s.obstacles[1].id = None),
            Code::InvalidArgument,
            "spec.obstacles[1].id: is required (num or name)",
        ),
        (
            bad_spec(&|s| s.obstacles[1].id = Some(num(1))),
            Code::InvalidArgument,
            "obstacle id 1 is used more than once",
        ),
        (bad_spec(&|s| s.bounds = None), Code::InvalidArgument, "spec.bounds: is required"),
        (
            bad_spec(&|s| s.bounds.as_mut().unwrap().xmax = -5.0),
            Code::InvalidArgument,
            "bounds must have xmin < xmax and ymin < ymax",
        ),
        (bad_spec(&|s| s.safety_margin = -1.0), Code::InvalidArgument, "safety_margin must be >= 0, got -1"),
        (
            pb::CreateMapRequest { map_id: String::new(), spec: None },
            Code::InvalidArgument,
            "spec: is required",
        ),
    ];
    for (req, want_code, want_msg) in cases {
        let (k, msg) = code(c.create_map(req).await);
        assert_eq!((k, msg.as_str()), (want_code, want_msg));
    }
    assert!(
        c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps.is_empty(),
        "nothing was stored"
    );

    create(&mut c, "m", corridor()).await;
    let plan = |edit: &dyn Fn(&mut pb::PlanPathRequest)| {
        let mut r = plan_on("m", 0, p(10.0, 100.0), p(390.0, 100.0));
        edit(&mut r);
        r
    };
    let cases: Vec<(pb::PlanPathRequest, Code, &str)> = vec![
        (plan(&|r| r.start = None), Code::InvalidArgument, "start: is required"),
        (
            plan(&|r| r.goal = Some(p(f64::INFINITY, 1.0))),
            Code::InvalidArgument,
            "goal.x: must be a finite number, got inf",
        ),
        (
            plan(&|r| r.goal = Some(p(500.0, 1.0))),
            Code::InvalidArgument,
            "goal (500, 1) is outside the bounds",
        ),
        (
            plan(&|r| r.start = Some(p(200.0, 110.0))),
            Code::FailedPrecondition,
            "start (200, 110) is inside inflated obstacle 1",
        ),
        (plan(&|r| r.target = None), Code::InvalidArgument, "target: set map_id or inline_map"),
        (
            plan(&|r| r.target = Some(pb::plan_path_request::Target::MapId("zz".into()))),
            Code::NotFound,
            "map zz not found",
        ),
        (plan(&|r| r.version = 9), Code::NotFound, "map version 9 of map m (retained: 1..=1) not found"),
        (
            plan(&|r| {
                r.options = Some(pb::PlanOptions { min_turn_radius_m: Some(-2.0), ..Default::default() })
            }),
            Code::InvalidArgument,
            "options.min_turn_radius_m: must be a finite number >= 0, got -2",
        ),
        (
            plan(&|r| r.options = Some(pb::PlanOptions { max_expansions: Some(0), ..Default::default() })),
            Code::InvalidArgument,
            "options.max_expansions: must be >= 1",
        ),
    ];
    for (req, want_code, want_msg) in cases {
        let (k, msg) = code(c.plan_path(req).await);
        assert_eq!((k, msg.as_str()), (want_code, want_msg));
    }

    // Bad obstacle changes, each in a batch that starts with a good one: the
    // whole batch is refused and the map stays at version 1.
    let good = add(circle(num(2), 100.0, 40.0, 5.0));
    let cases: Vec<(pb::ObstacleChange, Code, &str)> = vec![
        (update(circle(num(99), 1.0, 1.0, 1.0)), Code::NotFound, "obstacle 99 not found"),
        (remove(name("ghost")), Code::NotFound, "obstacle \"ghost\" not found"),
        (add(circle(num(1), 1.0, 1.0, 1.0)), Code::AlreadyExists, "obstacle 1 already exists"),
        (
            add(pb::Obstacle { a: 0.0, ..circle(num(3), 1.0, 1.0, 1.0) }),
            Code::InvalidArgument,
            "obstacle 3: semi-axis a must be > 0, got 0",
        ),
        (
            pb::ObstacleChange { change: None },
            Code::InvalidArgument,
            "changes[1]: is empty (set add, update or remove)",
        ),
        (
            remove(pb::ObstacleId { kind: None }),
            Code::InvalidArgument,
            "changes[1].remove: is required (num or name)",
        ),
    ];
    for (bad, want_code, want_msg) in cases {
        let (k, msg) = code(change(&mut c, "m", None, vec![good.clone(), bad]).await);
        assert_eq!((k, msg.as_str()), (want_code, want_msg));
    }
    let (k, _) = code(change(&mut c, "m", None, vec![]).await);
    assert_eq!(k, Code::InvalidArgument);
    let m = c.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!((m.version, m.spec.unwrap().obstacles.len()), (1, 1));
    server.shutdown().await;
}

#[tokio::test]
async fn obstacle_batches_are_atomic_versioned_and_optimistic() {
    let server = Server::start(ServiceConfig { max_versions: 3, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let r = change(
        &mut c,
        "m",
        Some(1),
        vec![
            add(circle(name("a"), 100.0, 100.0, 10.0)),
            update(circle(num(1), 200.0, 60.0, 25.0)),
            remove(name("a")),
        ],
    )
    .await
    .unwrap();
    assert_eq!((r.version, r.n_obstacles), (2, 1));
    let stale = change(&mut c, "m", Some(1), vec![remove(num(1))]).await.expect_err("stale");
    assert_eq!(stale.code(), Code::FailedPrecondition);
    assert_eq!(
        stale.message(),
        "expected_version: map m is at version 2, not the expected 1: re-read the map and retry"
    );
    assert_eq!(stale.metadata().get("tig-error-reason").unwrap(), "VERSION_MISMATCH");
    let v2 = scene_at(&mut c, "m", 2).await;
    assert_eq!(v2.map().obstacles[0].y, 60.0);
    let v1 = scene_at(&mut c, "m", 1).await;
    assert_eq!(v1.map().obstacles[0].y, 100.0, "old versions are immutable");

    // Planning at an older version sees that version.
    let at_v1 = c.plan_path(plan_on("m", 1, p(10.0, 100.0), p(390.0, 100.0))).await.unwrap().into_inner();
    assert_eq!(at_v1.map_version, 1);
    verify_polyline(&v1, &core_points(&at_v1.waypoints)).unwrap();
    assert!(verify_polyline(&v1, &[Point::new(10.0, 100.0), Point::new(390.0, 100.0)]).is_err());
    let latest = c.plan_path(plan_on("m", 0, p(10.0, 100.0), p(390.0, 100.0))).await.unwrap().into_inner();
    assert_eq!(latest.map_version, 2);
    verify_polyline(&v2, &core_points(&latest.waypoints)).unwrap();

    // Only the newest `max_versions` are kept.
    for v in 3..=4 {
        assert_eq!(
            change(&mut c, "m", Some(v - 1), vec![add(circle(num(v as i64 * 10), 20.0, 20.0, 1.0))])
                .await
                .unwrap()
                .version,
            v
        );
    }
    let (k, msg) = code(c.get_map(pb::GetMapRequest { map_id: "m".into(), version: 1 }).await);
    assert_eq!((k, msg.as_str()), (Code::NotFound, "map version 1 of map m (retained: 2..=4) not found"));
    server.shutdown().await;
}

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
    assert!(!why.obstacles.is_empty());
    assert!(none.waypoints.is_empty());
    server.shutdown().await;
}

/// A lattice of `n * n` small obstacles: slow to plan across, for deadline
/// and load tests.
fn lattice(n: usize) -> pb::MapSpec {
    let mut obstacles = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (20.0 + 20.0 * i as f64 + (j % 3) as f64, 20.0 + 20.0 * j as f64 + (i % 5) as f64);
            obstacles.push(pb::Obstacle {
                id: Some(num((i * n + j) as i64)),
                x,
                y,
                a: 6.0,
                b: 2.0,
                theta: (i + 2 * j) as f64,
            });
        }
    }
    let side = 20.0 * (n as f64 + 1.0);
    pb::MapSpec {
        name: "lattice".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: side, ymax: side }),
        safety_margin: 1.0,
        obstacles,
    }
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
async fn configured_limits_answer_resource_exhausted() {
    let server = Server::start(ServiceConfig {
        max_maps: 2,
        max_obstacles: 3,
        max_flights: 1,
        max_watchers: 1,
        max_message_bytes: 4_000,
        ..config()
    })
    .await;
    let mut c = server.client().await;
    create(&mut c, "a", corridor()).await;
    create(&mut c, "b", corridor()).await;
    let (k, msg) =
        code(c.create_map(pb::CreateMapRequest { map_id: "c".into(), spec: Some(corridor()) }).await);
    assert_eq!(
        (k, msg.as_str()),
        (Code::ResourceExhausted, "limit of 2 maps reached (raise it with --max-maps)")
    );
    let three: Vec<_> = (10..13).map(|i| add(circle(num(i), 30.0 * i as f64 - 250.0, 30.0, 2.0))).collect();
    let (k, msg) = code(change(&mut c, "a", None, three).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains("--max-obstacles"), "{msg}");

    let start = |id: &str, y: f64| pb::StartFlightRequest {
        map_id: "a".into(),
        flight_id: id.into(),
        start: Some(p(10.0, y)),
        goal: Some(p(390.0, y)),
        ..Default::default()
    };
    c.start_flight(start("f1", 20.0)).await.unwrap();
    let (k, msg) = code(c.start_flight(start("f2", 40.0)).await);
    assert_eq!(
        (k, msg.as_str()),
        (Code::ResourceExhausted, "limit of 1 active flights reached (raise it with --max-flights)")
    );
    let _watch =
        c.watch_flight(pb::WatchFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();
    let (k, _) = code(c.watch_map(pb::WatchMapRequest { map_id: "a".into() }).await);
    assert_eq!(k, Code::ResourceExhausted);
    // Ending the flight frees its slot.
    c.end_flight(pb::EndFlightRequest { flight_id: "f1".into() }).await.unwrap();
    c.start_flight(start("f2", 40.0)).await.unwrap();

    // An over-size message.
    let mut big = corridor();
    big.name = "x".repeat(5_000);
    let (k, _) = code(c.create_map(pb::CreateMapRequest { map_id: String::new(), spec: Some(big) }).await);
    assert_eq!(k, Code::ResourceExhausted);
    server.shutdown().await;
}

#[tokio::test]
async fn concurrent_writers_lose_no_update_and_plans_see_whole_versions() {
    let server = Server::start(ServiceConfig { max_versions: 1_000, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let (writers, per_writer) = (6usize, 8usize);
    let mut tasks = Vec::new();
    for w in 0..writers {
        let mut c = server.client().await;
        tasks.push(tokio::spawn(async move {
            let mut retries = 0;
            for k in 0..per_writer {
                // Read-modify-write with optimistic concurrency: a pair of
                // obstacles per batch, so a half-applied batch would show.
                let id = (100 * (w + 1) + k) as i64;
                loop {
                    let v = c
                        .get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 })
                        .await
                        .unwrap()
                        .into_inner()
                        .version;
                    let x = 20.0 + 60.0 * w as f64;
                    let y = 10.0 + 22.0 * k as f64;
                    let batch =
                        vec![add(circle(num(id), x, y, 2.0)), add(circle(num(-id), x + 10.0, y, 2.0))];
                    match change(&mut c, "m", Some(v), batch).await {
                        Ok(_) => break,
                        Err(e)
                            if e.metadata()
                                .get("tig-error-reason")
                                .is_some_and(|r| r == "VERSION_MISMATCH") =>
                        {
                            retries += 1
                        }
                        Err(e) => panic!("{e}"),
                    }
                }
            }
            retries
        }));
    }
    let mut planners = Vec::new();
    for _ in 0..4 {
        let mut c = server.client().await;
        planners.push(tokio::spawn(async move {
            let mut seen = Vec::new();
            for _ in 0..10 {
                let r =
                    c.plan_path(plan_on("m", 0, p(5.0, 195.0), p(395.0, 195.0))).await.unwrap().into_inner();
                assert_eq!(r.status, pb::PlanStatus::Ok as i32);
                seen.push((r.map_version, core_points(&r.waypoints)));
            }
            seen
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let m = c.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!(m.version, 1 + (writers * per_writer) as u64, "every batch is one version");
    assert_eq!(m.spec.unwrap().obstacles.len(), 1 + 2 * writers * per_writer, "no update lost");
    for t in planners {
        for (version, path) in t.await.unwrap() {
            let scene = scene_at(&mut c, "m", version).await;
            assert_eq!(scene.n_obstacles() % 2, 1, "a version holds whole batches");
            verify_polyline(&scene, &path).unwrap();
        }
    }
    server.shutdown().await;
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
    let mut map_watch = c.watch_map(pb::WatchMapRequest { map_id: "m".into() }).await.unwrap().into_inner();
    let mut low_watch =
        c.watch_flight(pb::WatchFlightRequest { flight_id: "low".into() }).await.unwrap().into_inner();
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
    assert_eq!((ev.map_version, ev.seq), (2, 2));
    assert_eq!(ev.blocked_by, vec![name("popup")]);
    assert!(ev.subpath.len() >= 2);
    assert!(ev.replaced.as_ref().unwrap().from_s_m < ev.replaced.as_ref().unwrap().to_s_m);
    assert!(ev.replan_time.is_some());
    let v2 = scene_at(&mut c, "m", 2).await;
    verify_polyline(&v2, &core_points(&ev.flyable_path)).unwrap();
    verify_polyline(&v2, &core_points(&ev.subpath)).unwrap();
    let from_map = next_event(&mut map_watch).await;
    assert_eq!(from_map, ev, "the map stream carries the same event");

    // The next event on the map stream is the high flight's, at version 3:
    // the first pop-up did not touch it.
    change(&mut c, "m", None, vec![add(circle(name("popup2"), 100.0, 170.0, 8.0))]).await.unwrap();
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
    let mut map_watch = c.watch_map(pb::WatchMapRequest { map_id: "m".into() }).await.unwrap().into_inner();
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
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument);
    let (k, _) = code(
        c.report_progress(pb::ReportProgressRequest {
            flight_id: "scout".into(),
            position: None,
            sensed: vec![pb::Obstacle { a: f64::NAN, ..circle(name("x"), 300.0, 100.0, 3.0) }],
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
    c.end_flight(pb::EndFlightRequest { flight_id: "f".into() }).await.unwrap();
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
    c.end_flight(pb::EndFlightRequest { flight_id: "a".into() }).await.unwrap();
    assert_eq!(next_event(&mut wa).await.kind, pb::EventKind::Ended as i32);
    assert!(wa.message().await.unwrap().is_none());
    let (k, _) = code(c.end_flight(pb::EndFlightRequest { flight_id: "a".into() }).await);
    assert_eq!(k, Code::NotFound);
    let (k, _) = code(c.get_flight(pb::GetFlightRequest { flight_id: "a".into() }).await);
    assert_eq!(k, Code::NotFound);

    let mut wb = c.watch_flight(pb::WatchFlightRequest { flight_id: "b".into() }).await.unwrap().into_inner();
    next_event(&mut wb).await;
    let r = c
        .delete_map(pb::DeleteMapRequest { map_id: "m".into(), expected_version: None })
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

#[tokio::test]
async fn health_and_reflection() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;

    let server = Server::start(config()).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel.clone());
    for s in ["", service::SERVICE_NAME] {
        let r = health.check(HealthCheckRequest { service: s.into() }).await.unwrap().into_inner();
        assert_eq!(r.status, 1, "{s:?} is SERVING");
    }
    let mut reflection = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = reflection.server_reflection_info(tokio_stream::iter([req])).await.unwrap().into_inner();
    let Some(MessageResponse::ListServicesResponse(list)) =
        stream.message().await.unwrap().unwrap().message_response
    else {
        panic!("expected a service list")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(names.contains(&service::SERVICE_NAME.to_string()), "{names:?}");
    assert!(names.contains(&"grpc.health.v1.Health".to_string()), "{names:?}");
    server.shutdown().await;
}

#[tokio::test]
async fn excess_concurrent_requests_are_shed() {
    let server = Server::start(ServiceConfig { concurrency_limit: 1, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "lattice", lattice(40)).await;
    let side = 20.0 * 41.0;
    let mut tasks = Vec::new();
    for _ in 0..6 {
        let mut c = server.client().await;
        tasks.push(tokio::spawn(async move {
            let mut req = tonic::Request::new(plan_on("lattice", 0, p(5.0, 5.0), p(side - 5.0, side - 5.0)));
            req.set_timeout(Duration::from_millis(400));
            c.plan_path(req).await.map(|_| ()).map_err(|e| e.code())
        }));
    }
    let mut shed = 0;
    for t in tasks {
        if t.await.unwrap() == Err(Code::ResourceExhausted) {
            shed += 1;
        }
    }
    assert!(shed >= 1, "with one slot, concurrent plans are shed");
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_turns_health_not_serving_and_ends_streams_cleanly() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;

    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let mut wf = c.watch_flight(pb::WatchFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
    let mut wm = c.watch_map(pb::WatchMapRequest { map_id: "m".into() }).await.unwrap().into_inner();
    next_event(&mut wf).await;
    next_event(&mut wm).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    // The whole server ("") and the planner service: a load balancer may
    // watch either.
    let mut health = Vec::new();
    for s in ["", service::SERVICE_NAME] {
        let mut watch = HealthClient::new(channel.clone())
            .watch(HealthCheckRequest { service: s.into() })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(watch.message().await.unwrap().unwrap().status, 1, "{s:?} is SERVING");
        health.push((s, watch));
    }
    let addr = server.addr.clone();

    let took = server.shutdown().await;
    assert!(took < Duration::from_secs(5), "bounded drain, took {took:?}");
    for (s, watch) in &mut health {
        let next = tokio::time::timeout(Duration::from_secs(5), watch.message()).await;
        let status = next.expect("a status within 5 s").unwrap().map(|r| r.status);
        assert_eq!(status, Some(2), "{s:?} turned NOT_SERVING before the end");
    }
    for w in [&mut wf, &mut wm] {
        let end = tokio::time::timeout(Duration::from_secs(5), w.message()).await.unwrap();
        assert!(matches!(end, Ok(None)), "the stream ends with OK: {end:?}");
    }
    let refused = tonic::transport::Endpoint::from_shared(addr).unwrap().connect().await;
    assert!(refused.is_err(), "the listener is closed");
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
    c.delete_map(pb::DeleteMapRequest { map_id: "depot".into(), expected_version: None }).await.unwrap();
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
async fn open_streams_do_not_hold_shutdown_to_the_drain_timeout() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;

    // A drain timeout far beyond the bound below: the server must stop
    // because its streams ended, not because the drain gave up.
    let server = Server::start(ServiceConfig { drain_timeout: Duration::from_secs(30), ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let mut wm = c.watch_map(pb::WatchMapRequest { map_id: "m".into() }).await.unwrap().into_inner();
    next_event(&mut wm).await;
    // The health watch on a connection of its own, as a load balancer's.
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel)
        .watch(HealthCheckRequest { service: String::new() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(health.message().await.unwrap().unwrap().status, 1);

    let took = server.shutdown().await;
    assert!(took < Duration::from_secs(10), "shutdown waited for open streams: {took:?}");
    let mut statuses = Vec::new();
    loop {
        match tokio::time::timeout(Duration::from_secs(5), health.message()).await.unwrap() {
            Ok(Some(r)) => statuses.push(r.status),
            Ok(None) => break,
            Err(e) => panic!("the health watch ends with OK: {e}"),
        }
    }
    assert_eq!(statuses, vec![2], "NOT_SERVING, then the end");
    let end = tokio::time::timeout(Duration::from_secs(5), wm.message()).await.unwrap();
    assert!(matches!(end, Ok(None)), "the map watch ends with OK: {end:?}");
}

#[tokio::test]
async fn list_maps_and_flights_page_by_token() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let mut spec = corridor();
    spec.obstacles.clear();
    // Created out of id order: maps list in creation order.
    let map_ids = ["m5", "m1", "m4", "m2", "m3"];
    for id in map_ids {
        create(&mut c, id, spec.clone()).await;
    }
    for (i, id) in ["f3", "f1", "f5", "f2", "f4"].iter().enumerate() {
        c.start_flight(pb::StartFlightRequest {
            map_id: "m1".into(),
            flight_id: id.to_string(),
            start: Some(p(10.0, 20.0 + 30.0 * i as f64)),
            goal: Some(p(390.0, 20.0 + 30.0 * i as f64)),
            ..Default::default()
        })
        .await
        .unwrap();
    }
    low_lane_flight(&mut c, "m2", "g1").await;

    let lister = c.clone();
    let list_maps = |size: i32, token: String| {
        let mut c = lister.clone();
        async move {
            c.list_maps(pb::ListMapsRequest { page_size: size, page_token: token })
                .await
                .map(|r| r.into_inner())
        }
    };
    let mut pages = Vec::new();
    let mut token = String::new();
    loop {
        let page = list_maps(2, token).await.unwrap();
        pages.push(page.maps.iter().map(|m| m.map_id.clone()).collect::<Vec<_>>());
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(pages, vec![vec!["m5", "m1"], vec!["m4", "m2"], vec!["m3"]]);
    // Size 0 is the default (100): one page, and no token after it.
    let all = list_maps(0, String::new()).await.unwrap();
    assert_eq!((all.maps.len(), all.next_page_token.as_str()), (5, ""));
    // A page that ends exactly at the last map has no token either.
    let first = list_maps(3, String::new()).await.unwrap();
    let exact = list_maps(2, first.next_page_token.clone()).await.unwrap();
    assert_eq!((exact.maps.len(), exact.next_page_token.as_str()), (2, ""));
    // The token is a cursor: deleting the last map returned does not shift
    // the next page.
    c.delete_map(pb::DeleteMapRequest { map_id: "m4".into(), expected_version: None }).await.unwrap();
    let after = list_maps(10, first.next_page_token.clone()).await.unwrap();
    assert_eq!(after.maps.iter().map(|m| m.map_id.as_str()).collect::<Vec<_>>(), vec!["m2", "m3"]);

    let list_flights = |map_id: &str, size: i32, token: String| {
        let mut c = lister.clone();
        let req = pb::ListFlightsRequest { map_id: map_id.into(), page_size: size, page_token: token };
        async move { c.list_flights(req).await.map(|r| r.into_inner()) }
    };
    let mut ids = Vec::new();
    let mut token = String::new();
    let mut n_pages = 0;
    loop {
        let page = list_flights("m1", 2, token).await.unwrap();
        n_pages += 1;
        ids.extend(page.flights.into_iter().map(|f| f.flight_id));
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(
        (ids, n_pages),
        (vec!["f1", "f2", "f3", "f4", "f5"].into_iter().map(String::from).collect(), 3)
    );
    let every = list_flights("", 4, String::new()).await.unwrap();
    let ids: Vec<&str> = every.flights.iter().map(|f| f.flight_id.as_str()).collect();
    assert_eq!(ids, vec!["f1", "f2", "f3", "f4"], "all maps' flights, by id");
    let rest = list_flights("", 4, every.next_page_token.clone()).await.unwrap();
    let ids: Vec<&str> = rest.flights.iter().map(|f| f.flight_id.as_str()).collect();
    assert_eq!((ids, rest.next_page_token.as_str()), (vec!["f5", "g1"], ""));

    // Bad sizes and tokens name the field; a token belongs to one listing.
    let (k, msg) = code(list_maps(-1, String::new()).await);
    assert_eq!(k, Code::InvalidArgument);
    assert!(msg.starts_with("page_size: must be >= 0"), "{msg}");
    let (k, msg) = code(list_flights("m1", -5, String::new()).await);
    assert_eq!(k, Code::InvalidArgument);
    assert!(msg.starts_with("page_size:"), "{msg}");
    for garbage in ["not-a-token", "abc", "00ff00"] {
        let (k, msg) = code(list_maps(2, garbage.into()).await);
        assert_eq!(k, Code::InvalidArgument);
        assert!(msg.starts_with("page_token: is not a next_page_token"), "{garbage}: {msg}");
    }
    let (k, msg) = code(list_flights("m1", 2, first.next_page_token.clone()).await);
    assert_eq!(k, Code::InvalidArgument, "a ListMaps token in ListFlights");
    assert!(msg.starts_with("page_token: was issued for another request"), "{msg}");
    let (k, msg) = code(list_flights("m2", 2, every.next_page_token.clone()).await);
    assert_eq!(k, Code::InvalidArgument, "a token of another filter");
    assert!(msg.starts_with("page_token: was issued for another request"), "{msg}");
    server.shutdown().await;
}

/// A throwaway CA, a server certificate for "localhost" and a client
/// certificate, all signed by the CA, as PEM.
struct TestPki {
    ca: String,
    server_cert: String,
    server_key: String,
    client_cert: String,
    client_key: String,
}

fn test_pki() -> TestPki {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DnType, IsCa, KeyPair};
    let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.distinguished_name.push(DnType::CommonName, "tig test CA");
    let ca = CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap();
    let leaf = |name: &str| {
        let key = KeyPair::generate().unwrap();
        let cert = CertificateParams::new(vec![name.to_string()]).unwrap().signed_by(&key, &ca).unwrap();
        (cert.pem(), key.serialize_pem())
    };
    let (server_cert, server_key) = leaf("localhost");
    let (client_cert, client_key) = leaf("uav-dispatcher");
    TestPki { ca: ca.pem(), server_cert, server_key, client_cert, client_key }
}

fn tls_config(pki: &TestPki, mutual: bool) -> ServiceConfig {
    ServiceConfig {
        tls: Some(service::tls::TlsPem {
            cert: pki.server_cert.clone().into_bytes(),
            key: pki.server_key.clone().into_bytes(),
            client_ca: mutual.then(|| pki.ca.clone().into_bytes()),
        }),
        ..config()
    }
}

/// A client over TLS trusting `ca`, with a client certificate if given.
async fn tls_client(server: &Server, ca: &str, identity: Option<(&str, &str)>) -> Result<Client, String> {
    use tonic::transport::{Certificate, ClientTlsConfig, Identity};
    let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca)).domain_name("localhost");
    if let Some((cert, key)) = identity {
        tls = tls.identity(Identity::from_pem(cert, key));
    }
    let uri = server.addr.replace("http://", "https://");
    let channel = tonic::transport::Endpoint::from_shared(uri)
        .unwrap()
        .tls_config(tls)
        .unwrap()
        .connect()
        .await
        .map_err(|e| format!("{e:?}"))?;
    Ok(PlannerServiceClient::new(channel))
}

/// Whether a client can list maps: connecting or the call may fail.
async fn can_list(client: Result<Client, String>) -> bool {
    match client {
        Ok(mut c) => c.list_maps(pb::ListMapsRequest::default()).await.is_ok(),
        Err(_) => false,
    }
}

/// Runs `tig ARGS` off the async threads (the server under test shares
/// them), giving up after 20 s; returns the exit code and stdout + stderr.
async fn tig(args: Vec<String>) -> (Option<i32>, String) {
    tokio::task::spawn_blocking(move || {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tig"))
            .args(&args)
            .env_remove("TIG_TLS_CERT")
            .env_remove("TIG_TLS_KEY")
            .env_remove("TIG_TLS_CLIENT_CA")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if t.elapsed() > Duration::from_secs(20) {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        let text =
            format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        (out.status.code(), text)
    })
    .await
    .unwrap()
}

/// A directory of its own for one test's files.
fn scratch_dir(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tig-service-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

#[tokio::test]
async fn tls_serves_clients_that_trust_its_ca_and_refuses_plaintext() {
    let pki = test_pki();
    let server = Server::start(tls_config(&pki, false)).await;
    let mut c = tls_client(&server, &pki.ca, None).await.unwrap();
    create(&mut c, "m", corridor()).await;
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps;
    assert_eq!(maps.len(), 1);
    assert!(!can_list(server.try_client().await.map_err(|e| e.to_string())).await, "plaintext is refused");
    let stranger = test_pki();
    assert!(!can_list(tls_client(&server, &stranger.ca, None).await).await, "another CA is not trusted");

    // `tig health` over TLS.
    let dir = scratch_dir("tls");
    let ca = write(&dir, "ca.pem", &pki.ca);
    let addr = server.addr.trim_start_matches("http://").to_string();
    let health = |extra: &[&str]| {
        let mut args = vec!["health".to_string(), "--addr".into(), addr.clone()];
        args.extend(extra.iter().map(|s| s.to_string()));
        tig(args)
    };
    let (code, out) = health(&["--tls-ca", &ca, "--tls-domain", "localhost"]).await;
    assert_eq!((code, out.trim()), (Some(0), "SERVING"));
    let (code, out) = health(&[]).await;
    assert_eq!(code, Some(1), "plaintext health check of a TLS server: {out}");
    assert!(out.starts_with("UNREACHABLE"), "{out}");
    let key = write(&dir, "server.key", &pki.server_key);
    let (code, out) = health(&["--tls-ca", &key]).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-ca: no PEM certificate"), "a key is not a CA: {out}");
    std::fs::remove_dir_all(dir).unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn mutual_tls_requires_a_client_certificate_signed_by_the_client_ca() {
    let pki = test_pki();
    let server = Server::start(tls_config(&pki, true)).await;
    let identity = Some((pki.client_cert.as_str(), pki.client_key.as_str()));
    assert!(can_list(tls_client(&server, &pki.ca, identity).await).await);
    assert!(!can_list(tls_client(&server, &pki.ca, None).await).await, "no client certificate");
    let stranger = test_pki();
    let foreign = Some((stranger.client_cert.as_str(), stranger.client_key.as_str()));
    assert!(!can_list(tls_client(&server, &pki.ca, foreign).await).await, "a certificate of another CA");

    let dir = scratch_dir("mtls");
    let ca = write(&dir, "ca.pem", &pki.ca);
    let cert = write(&dir, "client.pem", &pki.client_cert);
    let key = write(&dir, "client.key", &pki.client_key);
    let addr = server.addr.trim_start_matches("http://").to_string();
    let args = |extra: &[&str]| {
        let mut args: Vec<String> = ["health", "--addr", &addr, "--tls-ca", &ca, "--tls-domain", "localhost"]
            .map(String::from)
            .into();
        args.extend(extra.iter().map(|s| s.to_string()));
        args
    };
    let (code, out) = tig(args(&["--tls-client-cert", &cert, "--tls-client-key", &key])).await;
    assert_eq!((code, out.trim()), (Some(0), "SERVING"));
    let (code, out) = tig(args(&[])).await;
    assert_eq!(code, Some(1), "{out}");
    let (code, out) = tig(args(&["--tls-client-cert", &cert])).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-client-cert needs --tls-client-key"), "{out}");
    let (code, out) = tig(args(&["--tls-client-cert", &key, "--tls-client-key", &key])).await;
    assert_eq!(code, Some(1));
    assert!(out.contains("--tls-client-cert: no PEM certificate"), "{out}");
    std::fs::remove_dir_all(dir).unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn tls_flags_and_files_are_checked_before_the_server_listens() {
    let pki = test_pki();
    let dir = scratch_dir("tls-flags");
    let cert = write(&dir, "server.pem", &pki.server_cert);
    let key = write(&dir, "server.key", &pki.server_key);
    let garbage = write(&dir, "garbage.pem", "not a certificate\n");
    let missing = dir.join("missing.pem").to_string_lossy().into_owned();
    let serve = |extra: &[&str]| {
        let mut args: Vec<String> = ["serve", "--addr", "127.0.0.1:0"].map(String::from).into();
        args.extend(extra.iter().map(|s| s.to_string()));
        tig(args)
    };
    let cases: Vec<(Vec<&str>, String)> = vec![
        (vec!["--tls-cert", &cert], "--tls-cert needs --tls-key".into()),
        (vec!["--tls-key", &key], "--tls-key needs --tls-cert".into()),
        (vec!["--tls-client-ca", &cert], "--tls-client-ca needs --tls-cert and --tls-key".into()),
        (vec!["--tls-cert", &missing, "--tls-key", &key], format!("--tls-cert {missing}: cannot read")),
        (vec!["--tls-cert", &garbage, "--tls-key", &key], "--tls-cert: no PEM certificate".into()),
        (vec!["--tls-cert", &cert, "--tls-key", &cert], "--tls-key: no PEM private key".into()),
        (
            vec!["--tls-cert", &cert, "--tls-key", &key, "--tls-client-ca", &garbage],
            "--tls-client-ca: no PEM certificate".into(),
        ),
    ];
    for (extra, want) in cases {
        let (code, out) = serve(&extra).await;
        assert_eq!(code, Some(1), "{extra:?}: {out}");
        assert!(out.contains(&want), "{extra:?}: wanted {want:?} in {out}");
    }
    // A key of another certificate: each file parses, rustls refuses the pair.
    let other_key = write(&dir, "other.key", &pki.client_key);
    let (code, out) = serve(&["--tls-cert", &cert, "--tls-key", &other_key]).await;
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("--tls-cert and --tls-key:"), "{out}");
    std::fs::remove_dir_all(dir).unwrap();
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
