//! Map sessions: create, get, list and delete, input validation, obstacle
//! batches and their versions, concurrent writers, and paging.

use tig_core::geometry::Point;
use tig_core::verify::verify_polyline;
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, core_points, corridor, create, low_lane_flight, name, num, p, plan_on,
    remove, scene_at, update, Server,
};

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

    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest {
            map_id: "yard".into(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await,
    );
    assert_eq!((k, msg.as_str()), (Code::AlreadyExists, "map yard already exists"));
    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest {
            map_id: "tab\there".into(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::InvalidArgument);
    assert!(msg.starts_with("map_id \"tab\\there\" contains a control character"), "{msg}");

    let (k, msg) = code(
        c.delete_map(pb::DeleteMapRequest {
            map_id: "yard".into(),
            expected_version: Some(7),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(k, Code::FailedPrecondition);
    assert!(msg.starts_with("expected_version: map yard is at version 1, not the expected 7"), "{msg}");
    c.delete_map(pb::DeleteMapRequest {
        map_id: "yard".into(),
        expected_version: Some(1),
        ..Default::default()
    })
    .await
    .unwrap();
    let (k, msg) = code(c.get_map(pb::GetMapRequest { map_id: "yard".into(), version: 0 }).await);
    assert_eq!((k, msg.as_str()), (Code::NotFound, "map yard not found"));
    let (k, _) = code(
        c.delete_map(pb::DeleteMapRequest {
            map_id: "yard".into(),
            expected_version: None,
            ..Default::default()
        })
        .await,
    );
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
        pb::CreateMapRequest { map_id: String::new(), spec: Some(s), ..Default::default() }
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
            pb::CreateMapRequest { map_id: String::new(), spec: None, ..Default::default() },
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
    c.delete_map(pb::DeleteMapRequest { map_id: "m4".into(), expected_version: None, ..Default::default() })
        .await
        .unwrap();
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
