//! A failed write changes nothing, and a retried write happens once: a
//! CreateMap or UpdateObstacles whose deadline passes while its scene is
//! built is answered DEADLINE_EXCEEDED and is never applied, not even later;
//! a write retried with the same `request_id` gets the first answer.

use std::time::{Duration, Instant};
use tig_planner::service::pb;
use tonic::Code;

use crate::support::{add, circle, code, config, corridor, lattice, name, num, p, Client, Server};

/// A map big enough that building its scene takes far longer than the
/// short deadlines below (about 19,600 obstacles, a 1 MB request).
fn big() -> pb::MapSpec {
    lattice(140)
}

/// A deadline several times shorter than building [`big`]'s scene (about
/// 350 ms in a debug build), with room for the server's answer to reach the
/// client before the client's own timer gives up.
const SHORT: Duration = Duration::from_millis(50);

/// The server answered DEADLINE_EXCEEDED, or, on a loaded machine where the
/// answer took longer than the server's slack to come back, tonic's own
/// client timer gave up first: CANCELLED "Timeout expired". Either way the
/// caller was told the write failed, which is what must then hold.
fn missed_deadline(k: Code, msg: &str) -> bool {
    (k, msg)
        == (
            Code::DeadlineExceeded,
            "the write could not commit within the request deadline: nothing was changed",
        )
        || (k, msg) == (Code::Cancelled, "Timeout expired")
}

fn create_req(id: &str, spec: pb::MapSpec, request_id: &str) -> pb::CreateMapRequest {
    pb::CreateMapRequest { map_id: id.into(), spec: Some(spec), request_id: request_id.into() }
}

async fn version(c: &mut Client, id: &str) -> Result<u64, Code> {
    match c.get_map(pb::GetMapRequest { map_id: id.into(), version: 0 }).await {
        Ok(m) => Ok(m.into_inner().version),
        Err(e) => Err(e.code()),
    }
}

/// How long a CreateMap of [`big`] takes here, end to end.
async fn create_time(c: &mut Client, id: &str) -> Duration {
    let t = Instant::now();
    c.create_map(create_req(id, big(), "")).await.unwrap();
    t.elapsed()
}

#[tokio::test]
async fn a_create_map_past_its_deadline_never_appears() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let full = create_time(&mut c, "measure").await;
    eprintln!("CreateMap of the big map: {full:?}");
    let mut req = tonic::Request::new(create_req("late", big(), ""));
    req.set_timeout(SHORT);
    let (k, msg) = code(c.create_map(req).await);
    // The server's own answer; tonic's transport answers CANCELLED "Timeout
    // expired" instead when its timer fires before the request has even
    // reached the handler.
    assert!(k == Code::DeadlineExceeded || (k == Code::Cancelled && msg == "Timeout expired"), "{k:?} {msg}");
    if k == Code::DeadlineExceeded {
        assert!(msg.contains("nothing was changed"), "{msg}");
    }
    // Long after the abandoned scene build would have finished and
    // committed, the map is not there.
    tokio::time::sleep((3 * full).max(Duration::from_millis(300))).await;
    assert_eq!(version(&mut c, "late").await, Err(Code::NotFound), "a CreateMap built {full:?}");
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner().maps;
    assert_eq!(maps.len(), 1, "only the measured map");
    // The id is free: the same request with time to spare succeeds.
    c.create_map(create_req("late", big(), "")).await.unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn an_update_past_its_deadline_leaves_the_version() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let full = create_time(&mut c, "m").await;
    eprintln!("CreateMap of the big map: {full:?}");
    let change = || pb::UpdateObstaclesRequest {
        map_id: "m".into(),
        expected_version: Some(1),
        changes: vec![add(circle(name("new"), 5.0, 5.0, 1.0))],
        request_id: String::new(),
    };
    for _ in 0..3 {
        let mut req = tonic::Request::new(change());
        // An update rebuilds less than a whole CreateMap: a tenth of the
        // create's deadline keeps it well short of the work on an idle machine.
        req.set_timeout(SHORT / 10);
        let (k, msg) = code(c.update_obstacles(req).await);
        assert!(missed_deadline(k, &msg), "{k:?} {msg}");
    }
    tokio::time::sleep((3 * full).max(Duration::from_millis(300))).await;
    assert_eq!(version(&mut c, "m").await, Ok(1), "no abandoned update was applied");
    // With time to spare, the same update applies (it was never applied, so
    // its expected_version still holds).
    let r = c.update_obstacles(change()).await.unwrap().into_inner();
    assert_eq!(r.version, 2);
    server.shutdown().await;
}

#[tokio::test]
async fn a_write_retried_with_its_request_id_gets_the_first_answer() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;

    // CreateMap: the retry gets the map, not ALREADY_EXISTS.
    let first = c.create_map(create_req("m", corridor(), "create-1")).await.unwrap().into_inner();
    let again = c.create_map(create_req("m", corridor(), "create-1")).await.unwrap().into_inner();
    assert_eq!(first, again);
    let (k, _) = code(c.create_map(create_req("m", corridor(), "")).await);
    assert_eq!(k, Code::AlreadyExists, "without an id, the retry is a second create");
    let mut other = corridor();
    other.safety_margin = 3.0;
    let (k, msg) = code(c.create_map(create_req("m", other, "create-1")).await);
    assert_eq!(k, Code::InvalidArgument, "{msg}");
    assert!(msg.starts_with("request_id:"), "{msg}");
    // Ids are 1 to 128 bytes without control characters; the message does
    // not echo them.
    for bad in ["x".repeat(129), "a\tb".into()] {
        let (k, msg) = code(c.create_map(create_req("n", corridor(), &bad)).await);
        assert_eq!(k, Code::InvalidArgument, "{msg}");
        assert!(msg.starts_with("request_id:") && !msg.contains(&bad), "{msg}");
    }

    // UpdateObstacles with an expected version: the retry gets version 2,
    // not FAILED_PRECONDITION, and the batch is applied once.
    let update = pb::UpdateObstaclesRequest {
        map_id: "m".into(),
        expected_version: Some(1),
        changes: vec![add(circle(num(7), 60.0, 150.0, 5.0))],
        request_id: "update-1".into(),
    };
    let first = c.update_obstacles(update.clone()).await.unwrap().into_inner();
    let again = c.update_obstacles(update.clone()).await.unwrap().into_inner();
    assert_eq!((first.version, again), (2, first.clone()));
    assert_eq!(version(&mut c, "m").await, Ok(2));

    // StartFlight, ReportProgress, EndFlight, DeleteMap.
    let start = pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "f".into(),
        start: Some(p(10.0, 20.0)),
        goal: Some(p(390.0, 20.0)),
        request_id: "start-1".into(),
        ..Default::default()
    };
    let first = c.start_flight(start.clone()).await.unwrap().into_inner();
    assert_eq!(c.start_flight(start).await.unwrap().into_inner(), first);
    let report = pb::ReportProgressRequest {
        flight_id: "f".into(),
        position: Some(p(20.0, 20.0)),
        sensed: vec![circle(name("seen"), 200.0, 180.0, 3.0)],
        request_id: "report-1".into(),
    };
    let first = c.report_progress(report.clone()).await.unwrap().into_inner();
    let again = c.report_progress(report).await.unwrap().into_inner();
    assert_eq!((first.map_version, again), (3, first.clone()));
    assert_eq!(version(&mut c, "m").await, Ok(3), "the sensed obstacle went in once");
    let end = pb::EndFlightRequest { flight_id: "f".into(), request_id: "end-1".into() };
    let first = c.end_flight(end.clone()).await.unwrap().into_inner();
    let ended = first.flight.as_ref().expect("EndFlight answers with the flight as it ended");
    assert_eq!((ended.flight_id.as_str(), ended.state), ("f", pb::FlightState::Ended as i32));
    assert_eq!(c.end_flight(end).await.expect("the retry is not NOT_FOUND").into_inner(), first);
    let delete =
        pb::DeleteMapRequest { map_id: "m".into(), expected_version: Some(3), request_id: "delete-1".into() };
    c.delete_map(delete.clone()).await.unwrap();
    c.delete_map(delete).await.expect("the retry is not NOT_FOUND");
    server.shutdown().await;
}

#[tokio::test]
async fn a_write_lost_to_its_deadline_is_retried_under_its_id() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    let mut req = tonic::Request::new(create_req("big", big(), "create-big"));
    req.set_timeout(SHORT);
    let (k, msg) = code(c.create_map(req).await);
    assert!(missed_deadline(k, &msg), "{k:?} {msg}");
    // The retry: ABORTED while the abandoned attempt still holds the id,
    // then a fresh run, since the first attempt changed nothing.
    let t = Instant::now();
    let made = loop {
        match c.create_map(create_req("big", big(), "create-big")).await {
            Ok(m) => break m.into_inner(),
            Err(e) if e.code() == Code::Aborted && t.elapsed() < Duration::from_secs(20) => {
                assert!(e.message().starts_with("request_id:"), "{}", e.message());
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            Err(e) => panic!("the retry failed: {e}"),
        }
    };
    assert_eq!(made.version, 1);
    let again = c.create_map(create_req("big", big(), "create-big")).await.unwrap().into_inner();
    assert_eq!(again.map_id, "big");
    server.shutdown().await;
}
