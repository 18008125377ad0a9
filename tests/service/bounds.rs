//! Input sized to hurt: bounds a fraction of a millimetre wide or 1e308 m
//! out, ids of a megabyte, and a plan whose answer would be larger than the
//! message limit. Each gets a small, valid error naming the field or the
//! limit, and the server goes on serving.

use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{add, change, circle, code, config, corridor, create, name, next_event, num, p, Server};

fn inline_plan(bounds: pb::Bounds, start: pb::Point, goal: pb::Point) -> pb::PlanPathRequest {
    pb::PlanPathRequest {
        target: Some(pb::plan_path_request::Target::InlineMap(pb::MapSpec {
            name: "probe".into(),
            bounds: Some(bounds),
            safety_margin: 0.0,
            clearance_model: 0,
            obstacles: Vec::new(),
        })),
        start: Some(start),
        goal: Some(goal),
        ..Default::default()
    }
}

/// The server still answers a plain plan.
async fn still_serving(c: &mut crate::support::Client) {
    let mut req = inline_plan(
        pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 100.0, ymax: 100.0 },
        p(1.0, 1.0),
        p(99.0, 99.0),
    );
    req.options = Some(pb::PlanOptions::default());
    let r = c.plan_path(req).await.expect("the server still plans").into_inner();
    assert_eq!(r.status, pb::PlanStatus::Ok as i32);
}

#[tokio::test]
async fn degenerate_bounds_are_invalid_arguments_naming_the_field() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let cases = [
        // A fraction of a millimetre wide: the no-path grid once asked for tens of GB.
        (pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 1e-4, ymax: 100.0 }, p(0.0, 1.0), p(0.0, 99.0), "width"),
        (pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 100.0, ymax: 3e-7 }, p(1.0, 0.0), p(99.0, 0.0), "height"),
        // Squares overflow: PlanPath once answered INTERNAL.
        (
            pb::Bounds { xmin: -1e308, ymin: -1e308, xmax: 1e308, ymax: 1e308 },
            p(0.0, 0.0),
            p(1.0, 1.0),
            "bounds.xmin",
        ),
        (
            pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 1e12, ymax: 10.0 },
            p(0.0, 1.0),
            p(5.0, 1.0),
            "bounds.xmax",
        ),
    ];
    for (bounds, start, goal, field) in cases {
        let (k, msg) = code(c.plan_path(inline_plan(bounds, start, goal)).await);
        assert_eq!(k, Code::InvalidArgument, "{msg}");
        assert!(msg.contains(field), "{field}: {msg}");
        let spec = pb::MapSpec { bounds: Some(bounds), ..corridor() };
        let (k, msg) = code(
            c.create_map(pb::CreateMapRequest {
                map_id: "bad".into(),
                spec: Some(spec),
                ..Default::default()
            })
            .await,
        );
        assert_eq!(k, Code::InvalidArgument, "{msg}");
        assert!(msg.contains(field), "{field}: {msg}");
    }
    // A semi-axis at 1e-300 m and one at 1e308 m.
    for (a, field) in [(1e-300, "obstacle 1: a"), (1e308, "obstacle 1: a")] {
        let spec = pb::MapSpec {
            obstacles: vec![pb::Obstacle { a, ..circle(num(1), 200.0, 100.0, 20.0) }],
            ..corridor()
        };
        let (k, msg) = code(
            c.create_map(pb::CreateMapRequest {
                map_id: "bad".into(),
                spec: Some(spec),
                ..Default::default()
            })
            .await,
        );
        assert_eq!((k, msg.starts_with(field)), (Code::InvalidArgument, true), "{msg}");
    }
    still_serving(&mut c).await;
    server.shutdown().await;
}

#[tokio::test]
async fn a_megabyte_id_is_refused_in_a_short_message() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "yard", corridor()).await;
    let huge = "x".repeat(1 << 20);
    let short = |msg: &str| assert!(msg.len() < 512, "a {}-byte message", msg.len());

    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest {
            map_id: huge.clone(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("map_id \"xxx"), "{msg}");
    short(&msg);
    let (k, msg) = code(c.get_map(pb::GetMapRequest { map_id: huge.clone(), version: 0 }).await);
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("map_id"), "{msg}");
    short(&msg);
    let (k, msg) = code(c.get_flight(pb::GetFlightRequest { flight_id: huge.clone() }).await);
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("flight_id"), "{msg}");
    short(&msg);
    let (k, msg) = code(
        c.start_flight(pb::StartFlightRequest {
            map_id: "yard".into(),
            vehicle_id: huge.clone(),
            start: Some(p(10.0, 100.0)),
            goal: Some(p(390.0, 100.0)),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("vehicle_id"), "{msg}");
    short(&msg);
    // An obstacle name, and a control character in an id.
    let spec = pb::MapSpec { obstacles: vec![circle(name(&huge), 200.0, 100.0, 20.0)], ..corridor() };
    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest { map_id: "named".into(), spec: Some(spec), ..Default::default() })
            .await,
    );
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.contains("obstacles[0].id"), "{msg}");
    short(&msg);
    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest {
            map_id: "a\u{1}b".into(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.contains("control character"), "{msg}");
    // A 128-byte id with spaces and non-ASCII letters is fine.
    let long_ok = format!("yard {}", "\u{e9}".repeat(61));
    assert_eq!(long_ok.len(), 127);
    create(&mut c, &long_ok, corridor()).await;
    c.get_map(pb::GetMapRequest { map_id: long_ok, version: 0 }).await.unwrap();
    still_serving(&mut c).await;
    server.shutdown().await;
}

#[tokio::test]
async fn an_answer_over_the_message_limit_is_resource_exhausted_naming_it() {
    // An APF walk across a 20 km map in 1 m steps: about 28,000 waypoints,
    // each in the raw path, the smoothed pieces and the polyline: about
    // 3 MB, well over a 256 kB limit.
    let max = 256 * 1024;
    let server = Server::start(ServiceConfig { max_message_bytes: max, ..config() }).await;
    let mut c = server.client().await;
    let mut req = inline_plan(
        pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 20_000.0, ymax: 20_000.0 },
        p(1.0, 1.0),
        p(19_999.0, 19_999.0),
    );
    req.options = Some(pb::PlanOptions {
        planner: pb::PlannerKind::Apf as i32,
        sample_spacing_m: Some(2.0),
        ..Default::default()
    });
    let (k, msg) = code(c.plan_path(req.clone()).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains(&format!("over the limit of {max} bytes per message")), "{msg}");
    assert!(msg.contains("--max-message-bytes"), "{msg}");
    // The same walk on a map a fortieth the size fits.
    req.target =
        inline_plan(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 500.0, ymax: 500.0 }, p(1.0, 1.0), p(1.0, 1.0))
            .target;
    req.goal = Some(p(499.0, 499.0));
    let r = c.plan_path(req).await.unwrap().into_inner();
    assert_eq!(r.status, pb::PlanStatus::Ok as i32);
    still_serving(&mut c).await;
    server.shutdown().await;
}

/// A 2 km square with one small obstacle in a corner: a flight across its
/// middle flies straight, and its answer is small.
fn open_square() -> pb::MapSpec {
    pb::MapSpec {
        name: "open".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 2000.0, ymax: 2000.0 }),
        safety_margin: 1.0,
        obstacles: vec![circle(name("corner"), 1900.0, 100.0, 5.0)],
        ..Default::default()
    }
}

/// A flight across [`open_square`] whose smoothed path is sampled every
/// 15 cm: round a 400 m circle that is some 2,000 points, about 40 kB.
fn fine_flight(id: &str, start: pb::Point) -> pb::StartFlightRequest {
    pb::StartFlightRequest {
        map_id: "open".into(),
        flight_id: id.into(),
        start: Some(start),
        goal: Some(p(1990.0, 1000.0)),
        options: Some(pb::PlanOptions { sample_spacing_m: Some(0.15), ..Default::default() }),
        ..Default::default()
    }
}

#[tokio::test]
async fn start_flight_answers_and_watch_events_over_the_message_limit_are_refused_naming_it() {
    let max = 16 * 1024;
    let server = Server::start(ServiceConfig { max_message_bytes: max, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "open", open_square()).await;
    let big_circle = || circle(name("hill"), 1000.0, 1000.0, 400.0);
    // A flight round the circle would not fit its answer: refused, and
    // nothing was started.
    create(&mut c, "hill", pb::MapSpec { obstacles: vec![big_circle()], ..open_square() }).await;
    let (k, msg) = code(
        c.start_flight(pb::StartFlightRequest {
            map_id: "hill".into(),
            ..fine_flight("round", p(10.0, 1000.0))
        })
        .await,
    );
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains(&format!("over the limit of {max} bytes per message")), "{msg}");
    let listed = c.list_flights(pb::ListFlightsRequest::default()).await.unwrap().into_inner();
    assert!(listed.flights.is_empty(), "a refused StartFlight started nothing");

    // A straight flight fits; its watcher gets the snapshot. Then the circle
    // appears across its path: the replan's event would be about 0.5 MB, so
    // the stream ends with RESOURCE_EXHAUSTED naming the limit instead.
    c.start_flight(fine_flight("f", p(10.0, 1000.0))).await.unwrap();
    let mut w = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(next_event(&mut w).await.kind, pb::EventKind::Snapshot as i32);
    change(&mut c, "open", None, vec![add(big_circle())]).await.unwrap();
    let end = tokio::time::timeout(std::time::Duration::from_secs(30), async {
        loop {
            match w.message().await {
                Ok(Some(_)) => continue,
                other => break other,
            }
        }
    })
    .await
    .expect("the stream ends");
    let e = end.expect_err("the stream ends with an error");
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains(&format!("over the limit of {max} bytes per message")), "{}", e.message());
    still_serving(&mut c).await;
    server.shutdown().await;
}
