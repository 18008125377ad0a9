//! Tenants that cannot see each other: two tenants (static tokens, `--auth
//! tokens`) use the same map and flight ids, and every RPC, stream, request
//! id, server-picked id and page token of one stays out of the other's
//! reach; a restart on redb gives each its own state back.

use crate::auth::{call, client};
use crate::durable::{released, TempDir};
use crate::support::{self, add, circle, code, corridor, next_event, num, p, plan_on, Client, Server};
use std::sync::Arc;
use tig_planner::service::auth::{token_line, AuthMode, Rpc, Scope, TokensFile};
use tig_planner::service::pb;
use tig_planner::service::storage::memory::MemoryBackend;
use tig_planner::service::storage::StoreChoice;
use tig_planner::service::ServiceConfig;
use tonic::Code;

/// Tenant `acme`'s dispatcher (read, write) and vehicle (report).
const A: &str = "tig_acme-dispatcher";
const A_TRUCK: &str = "tig_acme-truck";
/// Tenant `globex`'s dispatcher, with every scope, so that every RPC of it
/// passes the scope check and meets only the tenant check.
const B: &str = "tig_globex-dispatcher";
const B_TRUCK: &str = "tig_globex-truck";
/// Tenant `default`: what `--auth none` is, and what data stored before
/// tenants belongs to.
const DEFAULT: &str = "tig_default-dispatcher";

/// A tokens file with the tokens above, in `dir`.
fn tokens(dir: &TempDir) -> AuthMode {
    std::fs::create_dir_all(&dir.0).unwrap();
    let path = dir.0.join("tokens.txt");
    let salt = [7u8; 16];
    let (rw, all) = (&[Scope::Read, Scope::Write][..], &Scope::ALL[..]);
    let lines = [
        token_line(A, &salt, "acme", "dispatcher", rw),
        token_line(A_TRUCK, &salt, "acme", "truck", &[Scope::Report]),
        token_line(B, &salt, "globex", "dispatcher", all),
        token_line(B_TRUCK, &salt, "globex", "truck", &[Scope::Report]),
        token_line(DEFAULT, &salt, "default", "dispatcher", rw),
    ];
    std::fs::write(&path, lines.join("\n")).unwrap();
    AuthMode::Tokens(Arc::new(TokensFile::load(&path).unwrap()))
}

async fn start(dir: &TempDir, store: StoreChoice) -> Server {
    Server::start(ServiceConfig { auth: tokens(dir), store, ..support::config() }).await
}

/// `msg` sent with `token`.
fn by<T>(token: &str, msg: T) -> tonic::Request<T> {
    let mut r = tonic::Request::new(msg);
    r.metadata_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
    r
}

fn create_req(id: &str, spec: pb::MapSpec) -> pb::CreateMapRequest {
    pb::CreateMapRequest { map_id: id.into(), spec: Some(spec), ..Default::default() }
}

fn get_req(id: &str, version: u64) -> pb::GetMapRequest {
    pb::GetMapRequest { map_id: id.into(), version }
}

fn flight_req(map_id: &str, flight_id: &str, y: f64) -> pb::StartFlightRequest {
    pb::StartFlightRequest {
        map_id: map_id.into(),
        flight_id: flight_id.into(),
        start: Some(p(10.0, y)),
        goal: Some(p(390.0, y)),
        ..Default::default()
    }
}

fn update_req(map_id: &str, changes: Vec<pb::ObstacleChange>) -> pb::UpdateObstaclesRequest {
    pb::UpdateObstaclesRequest { map_id: map_id.into(), changes, ..Default::default() }
}

fn report_req(flight_id: &str, x: f64, y: f64) -> pb::ReportProgressRequest {
    pb::ReportProgressRequest { flight_id: flight_id.into(), position: Some(p(x, y)), ..Default::default() }
}

/// A [`corridor`] with `extra` more obstacles along its top edge, so two
/// tenants' maps of one id tell apart by their obstacle count.
fn corridor_with(extra: i64) -> pb::MapSpec {
    let mut spec = corridor();
    spec.obstacles.extend((0..extra).map(|i| circle(num(100 + i), 40.0 + 40.0 * i as f64, 185.0, 4.0)));
    spec
}

async fn map_of(c: &mut Client, token: &str, id: &str) -> pb::Map {
    c.get_map(by(token, get_req(id, 0))).await.unwrap().into_inner()
}

fn n_obstacles(m: &pb::Map) -> usize {
    m.spec.as_ref().unwrap().obstacles.len()
}

#[tokio::test]
async fn two_tenants_each_have_their_own_map_of_one_id() {
    let dir = TempDir::new("tenants-same-id");
    let server = start(&dir, StoreChoice::Memory).await;
    let mut c = server.client().await;
    c.create_map(by(A, create_req("depot", corridor_with(0)))).await.unwrap();
    // Not ALREADY_EXISTS: globex has no map `depot`.
    c.create_map(by(B, create_req("depot", corridor_with(2)))).await.unwrap();
    let (again, _) = code(c.create_map(by(A, create_req("depot", corridor_with(0)))).await);
    assert_eq!(again, Code::AlreadyExists, "a tenant's own id is taken");
    for i in 0..2 {
        let change = add(circle(num(10 + i), 100.0 + 100.0 * i as f64, 150.0, 5.0));
        c.update_obstacles(by(B, update_req("depot", vec![change]))).await.unwrap();
    }
    let (a, b) = (map_of(&mut c, A, "depot").await, map_of(&mut c, B, "depot").await);
    assert_eq!((a.version, n_obstacles(&a)), (1, 1));
    assert_eq!((b.version, n_obstacles(&b)), (3, 5));
    // globex's versions are not acme's.
    let (missing, msg) = code(c.get_map(by(A, get_req("depot", 2))).await);
    assert_eq!(missing, Code::NotFound, "{msg}");
    c.get_map(by(B, get_req("depot", 2))).await.unwrap();

    // Plans and their cache are per tenant: the same request on the other
    // tenant's `depot` is planned on that map, never answered from the
    // first tenant's cache.
    let plan = || plan_on("depot", 0, p(10.0, 100.0), p(390.0, 100.0));
    let pa = c.plan_path(by(A, plan())).await.unwrap().into_inner();
    assert_eq!((pa.map_version, pa.cached), (1, false));
    let pb_ = c.plan_path(by(B, plan())).await.unwrap().into_inner();
    assert_eq!((pb_.map_version, pb_.cached), (3, false));
    assert!(c.plan_path(by(A, plan())).await.unwrap().into_inner().cached);
    let scene = support::scene_of(c.get_map(by(B, get_req("depot", 3))).await.unwrap().into_inner());
    let path = support::core_points(&pb_.waypoints);
    assert!(tig_core::verify::verify_polyline(&scene, &path).is_ok(), "globex's plan avoids its obstacles");

    // Server-picked ids count per tenant: neither learns how many maps or
    // flights the other made.
    let picked = |m: pb::Map| m.map_id;
    let spec = || create_req("", corridor());
    assert_eq!(picked(c.create_map(by(A, spec())).await.unwrap().into_inner()), "map-1");
    assert_eq!(picked(c.create_map(by(A, spec())).await.unwrap().into_inner()), "map-2");
    assert_eq!(picked(c.create_map(by(B, spec())).await.unwrap().into_inner()), "map-1");
    let fa = c.start_flight(by(A, flight_req("depot", "", 20.0))).await.unwrap().into_inner();
    let fb = c.start_flight(by(B, flight_req("depot", "", 20.0))).await.unwrap().into_inner();
    assert_eq!((fa.flight_id.as_str(), fb.flight_id.as_str()), ("flight-1", "flight-1"));
    assert_eq!(
        c.get_flight(by(A, pb::GetFlightRequest { flight_id: "flight-1".into() }))
            .await
            .unwrap()
            .into_inner()
            .map_version,
        1
    );
    assert_eq!(
        c.get_flight(by(B, pb::GetFlightRequest { flight_id: "flight-1".into() }))
            .await
            .unwrap()
            .into_inner()
            .map_version,
        3
    );

    // Listings: only the tenant's own, and a page token walks one tenant's
    // listing only.
    let list = |page_token: String| pb::ListMapsRequest { page_size: 1, page_token };
    let first = c.list_maps(by(A, list(String::new()))).await.unwrap().into_inner();
    assert_eq!(first.maps.iter().map(|m| m.map_id.as_str()).collect::<Vec<_>>(), ["depot"]);
    let (foreign, msg) = code(c.list_maps(by(B, list(first.next_page_token.clone()))).await);
    assert_eq!(foreign, Code::InvalidArgument, "{msg}");
    let all = |t: &str| by(t, pb::ListMapsRequest::default());
    let ids = |r: pb::ListMapsResponse| r.maps.into_iter().map(|m| m.map_id).collect::<Vec<_>>();
    assert_eq!(ids(c.list_maps(all(A)).await.unwrap().into_inner()), ["depot", "map-1", "map-2"]);
    assert_eq!(ids(c.list_maps(all(B)).await.unwrap().into_inner()), ["depot", "map-1"]);
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn another_tenants_id_is_not_found_exactly_as_a_missing_one() {
    let dir = TempDir::new("tenants-not-found");
    let server = start(&dir, StoreChoice::Memory).await;
    let mut b = client(&server, Some(B.into())).await;
    // What globex gets for the ids `m` and `f` while nobody has them ...
    let probe = |rpc: &Rpc| !matches!(rpc, Rpc::CreateMap);
    let mut missing = Vec::new();
    for rpc in Rpc::ALL.iter().filter(|r| probe(r)) {
        missing.push(call(&mut b, *rpc).await.map_err(|e| (e.code(), e.message().to_string())));
    }
    // ... is what it gets once acme has them.
    let mut a = client(&server, Some(A.into())).await;
    call(&mut a, Rpc::CreateMap).await.unwrap();
    call(&mut a, Rpc::StartFlight).await.unwrap();
    for (rpc, before) in Rpc::ALL.iter().filter(|r| probe(r)).zip(&missing) {
        let now = call(&mut b, *rpc).await.map_err(|e| (e.code(), e.message().to_string()));
        assert_eq!(&now, before, "{}", rpc.name());
        match rpc {
            Rpc::ListMaps | Rpc::ListFlights | Rpc::Backup => assert!(now.is_ok(), "{}", rpc.name()),
            _ => assert_eq!(
                now.as_ref().map_err(|e| e.0).err(),
                Some(Code::NotFound),
                "{}: {now:?}",
                rpc.name()
            ),
        }
    }
    // Nothing of acme's is listed to globex, and nothing of it changed.
    let mut c = server.client().await;
    let maps = c.list_maps(by(B, pb::ListMapsRequest::default())).await.unwrap().into_inner();
    let flights = c.list_flights(by(B, pb::ListFlightsRequest::default())).await.unwrap().into_inner();
    assert!(maps.maps.is_empty() && flights.flights.is_empty());
    assert_eq!(map_of(&mut c, A, "m").await.version, 1, "globex's update and delete missed");
    let f = c.get_flight(by(A, pb::GetFlightRequest { flight_id: "f".into() })).await.unwrap().into_inner();
    assert_eq!(f.state, pb::FlightState::Active as i32, "globex's EndFlight missed");
    let listed = c.list_flights(by(A, pb::ListFlightsRequest::default())).await.unwrap().into_inner();
    assert_eq!(listed.flights.len(), 1);
    // globex holds planner.admin, but its backup is its own records only.
    let mut stream = c.backup(by(B, pb::BackupRequest {})).await.unwrap().into_inner();
    let mut backup = Vec::new();
    while let Some(chunk) = stream.message().await.unwrap() {
        backup.extend(chunk.data);
    }
    let backup = String::from_utf8(backup).unwrap();
    assert!(backup.contains("\"records\":0") && !backup.contains("acme"), "{backup}");
    drop((a, b, c));
    server.shutdown().await;
}

/// The next event of `s`, as (kind, flight id, seq, map version).
async fn next(s: &mut tonic::Streaming<pb::FlightEvent>) -> (pb::EventKind, String, u64, u64) {
    let ev = next_event(s).await;
    (pb::EventKind::try_from(ev.kind).unwrap(), ev.flight_id, ev.seq, ev.map_version)
}

#[tokio::test]
async fn a_watcher_never_sees_another_tenants_events_live_or_resumed() {
    use pb::EventKind::*;
    let dir = TempDir::new("tenants-watch");
    let server = start(&dir, StoreChoice::Memory).await;
    let mut c = server.client().await;
    c.create_map(by(A, create_req("depot", corridor()))).await.unwrap();
    c.start_flight(by(A, flight_req("depot", "f", 20.0))).await.unwrap();
    let mut map_watch = c
        .watch_map(by(A, pb::WatchMapRequest { map_id: "depot".into(), after_seq: None }))
        .await
        .unwrap()
        .into_inner();
    let mut flight_watch = c
        .watch_flight(by(A_TRUCK, pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None }))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(next(&mut map_watch).await, (Snapshot, "f".into(), 1, 1));
    assert_eq!(next(&mut flight_watch).await, (Snapshot, "f".into(), 1, 1));

    // globex, with the same ids, does everything that makes events: a
    // flight starts, its map changes under it (a replan), it reports, ends,
    // and the map is deleted.
    c.create_map(by(B, create_req("depot", corridor()))).await.unwrap();
    c.start_flight(by(B, flight_req("depot", "f", 20.0))).await.unwrap();
    let block = |id: i64, x: f64| add(circle(num(id), x, 20.0, 8.0));
    c.update_obstacles(by(B, update_req("depot", vec![block(50, 250.0)]))).await.unwrap();
    let r = c.report_progress(by(B_TRUCK, report_req("f", 30.0, 20.0))).await.unwrap().into_inner();
    assert!(r.flight.unwrap().seq >= 3, "globex's flight replanned");
    c.end_flight(by(B, pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() })).await.unwrap();
    c.delete_map(by(B, pb::DeleteMapRequest { map_id: "depot".into(), ..Default::default() })).await.unwrap();

    // Then acme's own change: the next events its watchers get are acme's,
    // numbered on from acme's map (had globex's leaked in, they would come
    // first, and its MAP_DELETED would end the map stream).
    c.update_obstacles(by(A, update_req("depot", vec![block(60, 200.0)]))).await.unwrap();
    assert_eq!(next(&mut map_watch).await, (MapUpdated, String::new(), 2, 2));
    assert_eq!(next(&mut map_watch).await, (Replanned, "f".into(), 3, 2));
    assert_eq!(next(&mut flight_watch).await, (Replanned, "f".into(), 3, 2));

    // Resumed from the start, each stream replays acme's log only.
    let mut map_resumed = c
        .watch_map(by(A, pb::WatchMapRequest { map_id: "depot".into(), after_seq: Some(0) }))
        .await
        .unwrap()
        .into_inner();
    let mut flight_resumed = c
        .watch_flight(by(A_TRUCK, pb::WatchFlightRequest { flight_id: "f".into(), after_seq: Some(0) }))
        .await
        .unwrap()
        .into_inner();
    for want in
        [(Started, "f".into(), 1, 1), (MapUpdated, String::new(), 2, 2), (Replanned, "f".into(), 3, 2)]
    {
        assert_eq!(next(&mut map_resumed).await, want);
    }
    assert_eq!(next(&mut flight_resumed).await, (Started, "f".into(), 1, 1));
    assert_eq!(next(&mut flight_resumed).await, (Replanned, "f".into(), 3, 2));
    // A number of globex's stream (its map got to 6 events) is past
    // acme's end: OUT_OF_RANGE, as any number never given out.
    let (ahead, _) =
        code(c.watch_map(by(A, pb::WatchMapRequest { map_id: "depot".into(), after_seq: Some(5) })).await);
    assert_eq!(ahead, Code::OutOfRange);

    c.end_flight(by(A, pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() })).await.unwrap();
    for s in [&mut map_watch, &mut flight_watch, &mut map_resumed, &mut flight_resumed] {
        assert_eq!(next(s).await, (Ended, "f".into(), 4, 2));
    }
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn request_ids_and_vehicles_stay_in_their_tenant() {
    let dir = TempDir::new("tenants-requests");
    let server = start(&dir, StoreChoice::Memory).await;
    let mut c = server.client().await;
    let with_id = |map_id: &str, request_id: &str| pb::CreateMapRequest {
        request_id: request_id.into(),
        ..create_req(map_id, corridor())
    };
    let first = c.create_map(by(A, with_id("x", "r1"))).await.unwrap().into_inner();
    // globex's `r1` is its own: the same request is a fresh write (not
    // acme's answer replayed) and another request is no reuse of an id.
    let b_same = c.create_map(by(B, with_id("x", "r1"))).await.unwrap().into_inner();
    assert_eq!(b_same.map_id, "x");
    let b_other = c.create_map(by(B, with_id("y", "r2"))).await.unwrap();
    drop(b_other);
    c.create_map(by(A, with_id("z", "r2"))).await.unwrap();
    assert_eq!(map_of(&mut c, B, "y").await.version, 1);
    // acme's retry still gets its first answer; globex's write changed nothing of acme.
    assert_eq!(c.create_map(by(A, with_id("x", "r1"))).await.unwrap().into_inner(), first);
    let (reused, _) = code(c.create_map(by(A, with_id("w", "r1"))).await);
    assert_eq!(reused, Code::InvalidArgument, "acme reusing its own id for another request");

    // Vehicles: a report token moves its tenant's flights only.
    c.start_flight(by(A, flight_req("x", "f", 20.0))).await.unwrap();
    c.start_flight(by(B, flight_req("x", "f", 20.0))).await.unwrap();
    c.start_flight(by(B, flight_req("x", "g", 180.0))).await.unwrap();
    let (code_g, msg_g) = code(c.report_progress(by(A_TRUCK, report_req("g", 30.0, 180.0))).await);
    let (code_h, msg_h) = code(c.report_progress(by(A_TRUCK, report_req("h", 30.0, 180.0))).await);
    assert_eq!((code_g, code_h), (Code::NotFound, Code::NotFound));
    assert_eq!(msg_g.replace(" g ", " h "), msg_h, "the same answer as an id nobody used");
    let (watch_g, _) = code(
        c.watch_flight(by(A_TRUCK, pb::WatchFlightRequest { flight_id: "g".into(), after_seq: None })).await,
    );
    assert_eq!(watch_g, Code::NotFound);
    let moved = c.report_progress(by(A_TRUCK, report_req("f", 60.0, 20.0))).await.unwrap().into_inner();
    assert_eq!(moved.flight.unwrap().position, Some(p(60.0, 20.0)));
    let bf = c.get_flight(by(B, pb::GetFlightRequest { flight_id: "f".into() })).await.unwrap().into_inner();
    assert_eq!(bf.position, Some(p(10.0, 20.0)), "globex's `f` did not move");
    // The scope table still holds: a vehicle token cannot start or end flights.
    let (denied, _) = code(
        c.end_flight(by(B_TRUCK, pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() })).await,
    );
    assert_eq!(denied, Code::PermissionDenied);
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn a_restart_on_redb_gives_each_tenant_its_own_state_back() {
    let dir = TempDir::new("tenants-redb");
    let store = StoreChoice::Redb(dir.0.join("store"));
    let server = start(&dir, store.clone()).await;
    let mut c = server.client().await;
    c.create_map(by(A, create_req("depot", corridor_with(0)))).await.unwrap();
    c.create_map(by(B, create_req("depot", corridor_with(1)))).await.unwrap();
    c.update_obstacles(by(B, update_req("depot", vec![add(circle(num(9), 100.0, 150.0, 5.0))])))
        .await
        .unwrap();
    let fa = c.start_flight(by(A, flight_req("depot", "", 20.0))).await.unwrap().into_inner();
    assert_eq!(fa.flight_id, "flight-1");
    let start_b = pb::StartFlightRequest { request_id: "r".into(), ..flight_req("depot", "f", 180.0) };
    let fb = c.start_flight(by(B, start_b.clone())).await.unwrap().into_inner();
    let report_a = pb::ReportProgressRequest { request_id: "r".into(), ..report_req("flight-1", 50.0, 20.0) };
    let ra = c.report_progress(by(A_TRUCK, report_a.clone())).await.unwrap().into_inner();
    drop(c);
    server.shutdown().await;
    released(&store).await;

    let server = start(&dir, store.clone()).await;
    let mut c = server.client().await;
    let (a, b) = (map_of(&mut c, A, "depot").await, map_of(&mut c, B, "depot").await);
    assert_eq!((a.version, n_obstacles(&a)), (1, 1));
    assert_eq!((b.version, n_obstacles(&b)), (2, 3));
    let get = |id: &str| pb::GetFlightRequest { flight_id: id.into() };
    let a1 = c.get_flight(by(A, get("flight-1"))).await.unwrap().into_inner();
    assert_eq!(a1.position, Some(p(50.0, 20.0)));
    assert_eq!(code(c.get_flight(by(B, get("flight-1"))).await).0, Code::NotFound);
    assert_eq!(code(c.get_flight(by(A, get("f"))).await).0, Code::NotFound);
    c.get_flight(by(B, get("f"))).await.unwrap();
    // Each tenant's request ids came back as its own.
    assert_eq!(c.start_flight(by(B, start_b)).await.unwrap().into_inner(), fb);
    assert_eq!(c.report_progress(by(A_TRUCK, report_a)).await.unwrap().into_inner(), ra);
    // And so did each tenant's counters.
    let fa2 = c.start_flight(by(A, flight_req("depot", "", 40.0))).await.unwrap().into_inner();
    let fb2 = c.start_flight(by(B, flight_req("depot", "", 20.0))).await.unwrap().into_inner();
    assert_eq!((fa2.flight_id.as_str(), fb2.flight_id.as_str()), ("flight-2", "flight-1"));
    drop(c);
    server.shutdown().await;
    released(&store).await;
}

#[tokio::test]
async fn data_stored_before_tenants_is_tenant_default() {
    let dir = TempDir::new("tenants-legacy");
    let store = StoreChoice::Backend(Arc::new(MemoryBackend::new()));
    // A server without auth: everything it stores is tenant `default`'s.
    let server = Server::start(ServiceConfig { store: store.clone(), ..support::config() }).await;
    support::create(&mut server.client().await, "old", corridor()).await;
    server.shutdown().await;

    let server = start(&dir, store).await;
    let mut c = server.client().await;
    assert_eq!(map_of(&mut c, DEFAULT, "old").await.version, 1);
    assert_eq!(code(c.get_map(by(A, get_req("old", 0))).await).0, Code::NotFound);
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn one_tenant_at_its_map_and_flight_quota_leaves_the_other_free() {
    use tig_planner::service::quota::{QuotaConfig, QuotaLimits};
    let dir = TempDir::new("tenants-quota");
    let limits = QuotaLimits { maps: 1, flights: 1, ..QuotaLimits::UNLIMITED };
    let config = ServiceConfig {
        auth: tokens(&dir),
        store: StoreChoice::Memory,
        quotas: QuotaConfig { defaults: limits, file: None },
        ..support::config()
    };
    let server = Server::start(config).await;
    let mut c = server.client().await;
    c.create_map(by(A, create_req("depot", corridor()))).await.unwrap();
    let (k, msg) = code(c.create_map(by(A, create_req("yard", corridor()))).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains("tenant acme: quota of 1 maps"), "{msg}");
    c.start_flight(by(A, flight_req("depot", "f", 20.0))).await.unwrap();
    let (k, msg) = code(c.start_flight(by(A, flight_req("depot", "g", 30.0))).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    // globex counts its own maps and flights, not acme's.
    c.create_map(by(B, create_req("depot", corridor()))).await.unwrap();
    c.start_flight(by(B, flight_req("depot", "f", 20.0))).await.unwrap();
    // And acme has room again once its map is gone (its flight with it).
    c.delete_map(by(A, pb::DeleteMapRequest { map_id: "depot".into(), ..Default::default() })).await.unwrap();
    c.create_map(by(A, create_req("yard", corridor()))).await.unwrap();
    c.start_flight(by(A, flight_req("yard", "g", 30.0))).await.unwrap();
    drop(c);
    server.shutdown().await;
}
