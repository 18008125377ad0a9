//! The store behind the service: a server restarted on the same store finds
//! every acknowledged map, version, flight and request id again (on the
//! in-memory backend shared between two servers, and on redb in a temporary
//! directory), and a store that cannot write turns writes into UNAVAILABLE
//! or RESOURCE_EXHAUSTED without changing anything.

use crate::support::*;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tig_planner::service::pb;
use tig_planner::service::storage::memory::MemoryBackend;
use tig_planner::service::storage::{
    keys, Backend, Entry, Snapshot, StorageError, StoreChoice, Txn, DEFAULT_TENANT,
};
use tonic::Code;

/// A fresh directory under the system's temporary directory, removed on drop.
pub struct TempDir(pub std::path::PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("tig-test-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Waits until the last server on `store` has let go of it: in one process
/// the redb file's lock lasts as long as the last task holding the store.
pub async fn released(store: &StoreChoice) {
    for _ in 0..200 {
        match tig_planner::service::storage::Storage::open(store) {
            Err(StorageError::Locked(_)) => tokio::time::sleep(std::time::Duration::from_millis(25)).await,
            _ => return,
        }
    }
    panic!("the store stayed locked for 5 s after its server stopped");
}

pub fn on(store: StoreChoice) -> tig_planner::service::ServiceConfig {
    tig_planner::service::ServiceConfig { store, max_versions: 3, ..config() }
}

/// Writes a map with five versions, a flight that reported progress (with a
/// request id) and a second, ended flight; restarts on the same store and
/// checks all of it.
async fn survives_a_restart(store: StoreChoice) {
    let server = Server::start(on(store.clone())).await;
    let mut c = server.client().await;
    create(&mut c, "m/1 é", corridor()).await;
    for i in 0..4 {
        change(
            &mut c,
            "m/1 é",
            Some(i + 1),
            vec![add(circle(num(10 + i as i64), 100.0 + 40.0 * i as f64, 170.0, 5.0))],
        )
        .await
        .unwrap();
    }
    low_lane_flight(&mut c, "m/1 é", "f1").await;
    low_lane_flight(&mut c, "m/1 é", "f2").await;
    c.end_flight(pb::EndFlightRequest { flight_id: "f2".into(), ..Default::default() }).await.unwrap();
    let report = pb::ReportProgressRequest {
        flight_id: "f1".into(),
        position: Some(p(60.0, 20.0)),
        sensed: vec![circle(num(99), 300.0, 170.0, 4.0)],
        request_id: "report-1".into(),
    };
    let first = c.report_progress(report.clone()).await.unwrap().into_inner();
    assert_eq!(first.map_version, 6);
    let before = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();
    drop(c);
    server.shutdown().await;
    released(&store).await;

    let server = Server::start(on(store)).await;
    let mut c = server.client().await;
    let m = c.get_map(pb::GetMapRequest { map_id: "m/1 é".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!((m.version, m.spec.unwrap().obstacles.len()), (6, 6));
    // The retained history (--max-versions 3): 4, 5 and 6.
    for v in 4..=6 {
        scene_at(&mut c, "m/1 é", v).await;
    }
    let (code_, msg) = code(c.get_map(pb::GetMapRequest { map_id: "m/1 é".into(), version: 3 }).await);
    assert_eq!(code_, Code::NotFound, "{msg}");
    let after = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();
    assert_eq!(after.position, before.position);
    assert_eq!(after.raw_path, before.raw_path);
    assert_eq!(
        (after.mode, after.seq, after.n_known_obstacles),
        (before.mode, before.seq, before.n_known_obstacles)
    );
    let (gone, _) = code(c.get_flight(pb::GetFlightRequest { flight_id: "f2".into() }).await);
    assert_eq!(gone, Code::NotFound, "an ended flight stays ended");
    // The retry of the report is answered from the stored log, not applied again.
    let replay = c.report_progress(report).await.unwrap().into_inner();
    assert_eq!(replay, first);
    let m = c.get_map(pb::GetMapRequest { map_id: "m/1 é".into(), version: 0 }).await.unwrap().into_inner();
    assert_eq!(m.version, 6, "the retry changed nothing");
    // Versions go on from where they were, and the compare-and-set holds.
    let (stale, _) = code(change(&mut c, "m/1 é", Some(5), vec![remove(num(10))]).await);
    assert_eq!(stale, Code::FailedPrecondition);
    assert_eq!(change(&mut c, "m/1 é", Some(6), vec![remove(num(10))]).await.unwrap().version, 7);
    // The restored flight still flies: it takes a report and its path is clear.
    let r = c
        .report_progress(pb::ReportProgressRequest {
            flight_id: "f1".into(),
            position: Some(p(80.0, 20.0)),
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let flight = r.flight.unwrap();
    let scene = scene_at(&mut c, "m/1 é", 7).await;
    assert!(tig_core::verify::verify_polyline(&scene, &core_points(&flight.flyable_path)).is_ok());
    c.delete_map(pb::DeleteMapRequest { map_id: "m/1 é".into(), ..Default::default() }).await.unwrap();
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn the_memory_backend_shared_by_two_servers_keeps_everything() {
    survives_a_restart(StoreChoice::Backend(Arc::new(MemoryBackend::new()))).await;
}

#[tokio::test]
async fn redb_keeps_everything_across_a_restart() {
    let dir = TempDir::new("redb-restart");
    survives_a_restart(StoreChoice::Redb(dir.0.clone())).await;
    released(&StoreChoice::Redb(dir.0.clone())).await;
    // After the deletion above, a third server starts empty.
    let server = Server::start(on(StoreChoice::Redb(dir.0.clone()))).await;
    let mut c = server.client().await;
    let maps = c.list_maps(pb::ListMapsRequest::default()).await.unwrap().into_inner();
    assert!(maps.maps.is_empty());
    let flights = c.list_flights(pb::ListFlightsRequest::default()).await.unwrap().into_inner();
    assert!(flights.flights.is_empty(), "the deleted map's flights are gone too");
    drop(c);
    server.shutdown().await;
}

/// A store written before the default clearance model became `offset`
/// (schema 1, its map records written as that build wrote them: `eq1`, the
/// default of the time, left out) reopens with its map still under `eq1`,
/// stated by GetMap and PlanPath; a map created after the restart without a
/// model is `offset`.
#[tokio::test]
async fn a_schema_1_store_reopens_with_its_maps_under_eq1_and_new_maps_are_offset() {
    use tig_planner::service::storage::keys::{self, Kind};
    let backend = Arc::new(MemoryBackend::new());
    let mut txn = Txn::default();
    txn.puts.push((keys::SCHEMA.to_vec(), 1u32.to_be_bytes().to_vec()));
    let record = r#"{"created":0,"base_version":1,"map":{"name":"yard","bounds":[0.0,0.0,400.0,200.0],"safety_margin":3.0,"obstacles":[{"id":"wall","x":200.0,"y":100.0,"a":60.0,"b":2.0,"theta":0.3}]}}"#;
    txn.puts.push((keys::key("default", Kind::Map, "yard"), record.as_bytes().to_vec()));
    txn.puts.push((keys::key("default", Kind::Head, "yard"), 1u64.to_be_bytes().to_vec()));
    txn.puts.push((keys::key("default", Kind::Meta, "next_created"), 1u64.to_be_bytes().to_vec()));
    backend.commit(&txn).unwrap();
    let store = StoreChoice::Backend(backend);
    let server = Server::start(on(store.clone())).await;
    let mut c = server.client().await;
    let eq1 = pb::ClearanceModel::Eq1 as i32;
    let old = c.get_map(pb::GetMapRequest { map_id: "yard".into(), ..Default::default() }).await.unwrap();
    assert_eq!(old.into_inner().spec.unwrap().clearance_model, eq1);
    let plan = plan_on("yard", 0, p(10.0, 100.0), p(390.0, 120.0));
    let r = c.plan_path(plan.clone()).await.unwrap().into_inner();
    assert_eq!((r.status, r.clearance_model), (pb::PlanStatus::Ok as i32, eq1));
    let new = create(&mut c, "new", pb::MapSpec { name: "new".into(), ..corridor() }).await;
    assert_eq!(new.spec.unwrap().clearance_model, pb::ClearanceModel::Offset as i32);
    drop(c);
    server.shutdown().await;
    // And again after a second restart (the migration ran once).
    let server = Server::start(on(store)).await;
    let mut c = server.client().await;
    assert_eq!(c.plan_path(plan).await.unwrap().into_inner().clearance_model, eq1);
    let new = c.get_map(pb::GetMapRequest { map_id: "new".into(), ..Default::default() }).await.unwrap();
    assert_eq!(new.into_inner().spec.unwrap().clearance_model, pb::ClearanceModel::Offset as i32);
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn a_second_server_on_a_locked_store_is_refused_naming_the_file() {
    let dir = TempDir::new("redb-lock");
    let server = Server::start(on(StoreChoice::Redb(dir.0.clone()))).await;
    server.client().await;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let e = tig_planner::service::run(listener, on(StoreChoice::Redb(dir.0.clone())), async {})
        .await
        .unwrap_err();
    assert!(e.to_string().contains("tig.redb") && e.to_string().contains("in use"), "{e}");
    server.shutdown().await;
}

/// A memory backend whose writes fail while `mode` is 1 (I/O error) or 2
/// (disk full).
struct Faulty {
    inner: MemoryBackend,
    mode: AtomicU8,
}

impl Backend for Faulty {
    fn commit(&self, txn: &Txn) -> Result<(), StorageError> {
        match self.mode.load(Ordering::SeqCst) {
            1 => Err(StorageError::Unavailable("injected write failure".into())),
            2 => Err(StorageError::Full("injected: no space left on device".into())),
            _ => self.inner.commit(txn),
        }
    }
    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
        self.inner.scan(prefix)
    }
    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        self.inner.get(key)
    }
    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        self.inner.snapshot()
    }
    fn describe(&self) -> String {
        "faulty memory".into()
    }
}

/// The planner service's health status (1 SERVING, 2 NOT_SERVING) once it is
/// `want`, or the last one seen after `limit`.
async fn health_within(server: &Server, want: i32, limit: Duration) -> i32 {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel);
    let t = std::time::Instant::now();
    loop {
        let req = HealthCheckRequest { service: tig_planner::service::SERVICE_NAME.into() };
        let status = health.check(req).await.unwrap().into_inner().status;
        if status == want || t.elapsed() > limit {
            return status;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn a_store_that_cannot_write_refuses_writes_and_changes_nothing() {
    let backend = Arc::new(Faulty { inner: MemoryBackend::new(), mode: AtomicU8::new(0) });
    let server = Server::start(on(StoreChoice::Backend(backend.clone()))).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    for (mode, want) in [(1, Code::Unavailable), (2, Code::ResourceExhausted)] {
        backend.mode.store(mode, Ordering::SeqCst);
        let (got, msg) = code(change(&mut c, "m", Some(1), vec![remove(num(1))]).await);
        assert_eq!(got, want, "{msg}");
        assert!(msg.contains("injected"), "{msg}");
        let create_again = c
            .create_map(pb::CreateMapRequest {
                map_id: "m2".into(),
                spec: Some(corridor()),
                ..Default::default()
            })
            .await;
        assert_eq!(code(create_again).0, want);
        let (got, _) =
            code(c.end_flight(pb::EndFlightRequest { flight_id: "f".into(), ..Default::default() }).await);
        assert_eq!(got, want);
        let (got, _) =
            code(c.delete_map(pb::DeleteMapRequest { map_id: "m".into(), ..Default::default() }).await);
        assert_eq!(got, want);
        let moved = c
            .report_progress(pb::ReportProgressRequest {
                flight_id: "f".into(),
                position: Some(p(50.0, 20.0)),
                ..Default::default()
            })
            .await;
        assert_eq!(code(moved).0, want);
        let f = c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
        assert_eq!(f.position, Some(p(10.0, 20.0)), "a refused report leaves the flight where it was");
        // Nothing changed: same version, no new map, the flight still there.
        let m = c.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await.unwrap().into_inner();
        assert_eq!(m.version, 1);
        assert_eq!(
            code(c.get_map(pb::GetMapRequest { map_id: "m2".into(), version: 0 }).await).0,
            Code::NotFound
        );
        c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap();
        // Health says so while the store cannot write.
        assert_eq!(health_within(&server, 2, Duration::from_secs(5)).await, 2, "NOT_SERVING");
    }
    backend.mode.store(0, Ordering::SeqCst);
    // A probe write finds the store writable again within a few seconds.
    assert_eq!(health_within(&server, 1, Duration::from_secs(10)).await, 1, "SERVING again");
    assert_eq!(change(&mut c, "m", Some(1), vec![remove(num(1))]).await.unwrap().version, 2);
    drop(c);
    server.shutdown().await;
}

/// What `tig serve` says about a data file that is damaged: it refuses to
/// start, naming the file, and never serves an empty or partial store.
async fn refused(dir: &std::path::Path) -> String {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    match tig_planner::service::run(listener, on(StoreChoice::Redb(dir.to_path_buf())), async {}).await {
        Err(e) => e.to_string(),
        Ok(()) => String::from("started"),
    }
}

#[tokio::test]
async fn a_corrupt_or_truncated_data_file_stops_the_server_naming_the_file() {
    let dir = TempDir::new("redb-garbage");
    std::fs::create_dir_all(&dir.0).unwrap();
    std::fs::write(dir.0.join("tig.redb"), vec![0xab; 64 * 1024]).unwrap();
    let e = refused(&dir.0).await;
    assert!(e.contains("tig.redb") && e.contains("corrupt"), "{e}");

    let dir = TempDir::new("redb-truncated");
    let store = StoreChoice::Redb(dir.0.clone());
    let server = Server::start(on(store.clone())).await;
    let mut c = server.client().await;
    for i in 0..20 {
        create(&mut c, &format!("m{i}"), lattice(8)).await;
    }
    drop(c);
    server.shutdown().await;
    released(&store).await;
    let file = dir.0.join("tig.redb");
    let len = std::fs::metadata(&file).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&file).unwrap().set_len(len / 2).unwrap();
    let e = refused(&dir.0).await;
    eprintln!("truncated to {} of {len} bytes: {e}", len / 2);
    assert!(e.contains("tig.redb") && e.contains("corrupt"), "{e}");
}

/// A map's event numbers go on above every number given out before a
/// restart: a watch resumed from before it starts with RESYNC (its events
/// were not kept), and the watchers of a restored flight see its new events
/// (a number given out again would be skipped as already seen).
#[tokio::test]
async fn event_numbers_go_on_above_a_restart() {
    let kind = |e: &pb::FlightEvent| pb::EventKind::try_from(e.kind).unwrap();
    let store = StoreChoice::Backend(Arc::new(MemoryBackend::new()));
    let server = Server::start(on(store.clone())).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let mut w =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    assert_eq!(kind(&next_event(&mut w).await), pb::EventKind::Snapshot);
    let v =
        change(&mut c, "m", Some(1), vec![add(circle(name("o"), 100.0, 20.0, 4.0))]).await.unwrap().version;
    let mut last = 0;
    loop {
        let ev = next_event(&mut w).await;
        last = last.max(ev.seq);
        if kind(&ev) == pb::EventKind::Replanned {
            break;
        }
    }
    drop((w, c));
    server.shutdown().await;

    let server = Server::start(on(store)).await;
    let mut c = server.client().await;
    let mut resumed = c
        .watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: Some(last) })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(kind(&next_event(&mut resumed).await), pb::EventKind::Resync);
    let mut fw = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let snapshot = next_event(&mut fw).await;
    assert_eq!(kind(&snapshot), pb::EventKind::Snapshot);
    change(&mut c, "m", Some(v), vec![update(circle(name("o"), 300.0, 20.0, 4.0))]).await.unwrap();
    let ev = next_event(&mut fw).await;
    assert_eq!(kind(&ev), pb::EventKind::Replanned, "{ev:?}");
    assert!(ev.seq > last && ev.seq > snapshot.seq, "seq {} after {last} and {}", ev.seq, snapshot.seq);
    loop {
        let ev = next_event(&mut resumed).await;
        if kind(&ev) == pb::EventKind::MapUpdated {
            assert!(ev.seq > last, "MAP_UPDATED numbered {} after {last}", ev.seq);
            break;
        }
    }
    drop((resumed, fw, c));
    server.shutdown().await;
}

/// The writers mode of `tig loadgen` on redb: concurrent writers of their
/// own maps all get the next version every time (the group commit loses and
/// doubles nothing).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_writers_on_redb_each_get_every_next_version() {
    let dir = TempDir::new("redb-writers");
    let server = Server::start(on(StoreChoice::Redb(dir.0.clone()))).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let phases = tig_planner::loadgen::writers(vec![channel], "t", &[1, 8], 0.3).await.unwrap();
    for p in &phases {
        assert!(p.ok > 0 && p.errors == 0, "{}: {} ok, {} errors", p.name, p.ok, p.errors);
    }
    server.shutdown().await;
}

/// A memory backend that keeps a copy of what it holds right after the
/// commit that writes the record of request id `watch`: the disk of a
/// server that died after that write's commit and before its answer left
/// (before any later commit, such as an answer saved apart).
#[derive(Default)]
struct DiskAtCommit {
    inner: MemoryBackend,
    watch: std::sync::Mutex<Option<Vec<u8>>>,
    image: std::sync::Mutex<Option<Vec<Entry>>>,
}

impl DiskAtCommit {
    fn watch(&self, request_id: &str) {
        *self.image.lock().unwrap() = None;
        *self.watch.lock().unwrap() = Some(keys::key(DEFAULT_TENANT, keys::Kind::Request, request_id));
    }

    /// A store holding what the disk held right after the watched commit.
    fn image(&self) -> StoreChoice {
        let entries = self.image.lock().unwrap().take().expect("the watched write committed");
        let copy = MemoryBackend::new();
        copy.commit(&Txn { puts: entries, ..Txn::default() }).unwrap();
        StoreChoice::Backend(Arc::new(copy))
    }
}

impl Backend for DiskAtCommit {
    fn commit(&self, txn: &Txn) -> Result<(), StorageError> {
        self.inner.commit(txn)?;
        let mut watch = self.watch.lock().unwrap();
        if watch.as_ref().is_some_and(|k| txn.puts.iter().any(|(p, _)| p == k)) {
            *watch = None;
            *self.image.lock().unwrap() = Some(self.inner.scan(b"")?);
        }
        Ok(())
    }
    fn scan(&self, prefix: &[u8]) -> Result<Vec<Entry>, StorageError> {
        self.inner.scan(prefix)
    }
    fn get(&self, key: &[u8]) -> Result<Option<Vec<u8>>, StorageError> {
        self.inner.get(key)
    }
    fn snapshot(&self) -> Result<Box<dyn Snapshot>, StorageError> {
        self.inner.snapshot()
    }
    fn describe(&self) -> String {
        "memory, imaged at a commit".into()
    }
}

/// A server restarted on `store` answers `retry` (the same request, the
/// same id) as the first server answered it; and the retry changed nothing.
async fn retried_after_the_crash<T, F, Fut>(store: StoreChoice, retry: F) -> T
where
    F: FnOnce(Client) -> Fut,
    Fut: std::future::Future<Output = Result<tonic::Response<T>, tonic::Status>>,
{
    let server = Server::start(on(store)).await;
    let answer = retry(server.client().await).await.map(|r| r.into_inner());
    server.shutdown().await;
    match answer {
        Ok(a) => a,
        Err(e) => panic!("the retry after the crash failed: {:?} {}", e.code(), e.message()),
    }
}

/// "Applied, answer lost": a server that dies after a write committed and
/// before its answer left has the answer in the write's own commit, so the
/// retry with the same `request_id` gets it: no second write, no error. For
/// every write RPC, on a copy of the store taken right after the commit.
#[tokio::test]
async fn a_write_whose_answer_never_left_is_answered_from_its_own_commit() {
    let disk = Arc::new(DiskAtCommit::default());
    let server = Server::start(on(StoreChoice::Backend(disk.clone()))).await;
    let mut c = server.client().await;

    let create =
        pb::CreateMapRequest { map_id: "m".into(), spec: Some(corridor()), request_id: "r-create".into() };
    disk.watch("r-create");
    let first = c.create_map(create.clone()).await.unwrap().into_inner();
    let again =
        retried_after_the_crash(disk.image(), |mut c| async move { c.create_map(create).await }).await;
    assert_eq!(again, first, "CreateMap");

    let update = pb::UpdateObstaclesRequest {
        map_id: "m".into(),
        expected_version: Some(1),
        changes: vec![add(circle(num(50), 200.0, 170.0, 5.0))],
        request_id: "r-update".into(),
    };
    disk.watch("r-update");
    let first = c.update_obstacles(update.clone()).await.unwrap().into_inner();
    let image = disk.image();
    let again =
        retried_after_the_crash(image.clone(), |mut c| async move { c.update_obstacles(update).await }).await;
    assert_eq!((again, first.version), (first, 2), "UpdateObstacles");
    let server2 = Server::start(on(image)).await;
    let m = server2.client().await.get_map(pb::GetMapRequest { map_id: "m".into(), version: 0 }).await;
    assert_eq!(m.unwrap().into_inner().version, 2, "the retry was not applied a second time");
    server2.shutdown().await;

    let start = pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "f".into(),
        start: Some(p(10.0, 20.0)),
        goal: Some(p(390.0, 20.0)),
        request_id: "r-start".into(),
        ..Default::default()
    };
    disk.watch("r-start");
    let first = c.start_flight(start.clone()).await.unwrap().into_inner();
    let again =
        retried_after_the_crash(disk.image(), |mut c| async move { c.start_flight(start).await }).await;
    // The flight as it committed: STARTED (and its number) came after the
    // commit, so only `seq` may be behind the answer given.
    assert!(again.seq <= first.seq, "{} > {}", again.seq, first.seq);
    assert_eq!(pb::Flight { seq: first.seq, ..again }, first, "StartFlight");

    let report = pb::ReportProgressRequest {
        flight_id: "f".into(),
        position: Some(p(60.0, 20.0)),
        sensed: vec![circle(num(99), 300.0, 170.0, 4.0)],
        request_id: "r-report".into(),
    };
    disk.watch("r-report");
    let first = c.report_progress(report.clone()).await.unwrap().into_inner();
    let again =
        retried_after_the_crash(disk.image(), |mut c| async move { c.report_progress(report).await }).await;
    assert_eq!(again, first, "ReportProgress");

    let end = pb::EndFlightRequest { flight_id: "f".into(), request_id: "r-end".into() };
    disk.watch("r-end");
    let first = c.end_flight(end.clone()).await.unwrap().into_inner();
    let again = retried_after_the_crash(disk.image(), |mut c| async move { c.end_flight(end).await }).await;
    // Recorded at the commit as ENDED; the ENDED event's number came after.
    let (again, first) = (again.flight.unwrap(), first.flight.unwrap());
    assert!(again.seq <= first.seq, "{} > {}", again.seq, first.seq);
    assert_eq!(pb::Flight { seq: first.seq, ..again }, first, "EndFlight (without the id, NOT_FOUND)");

    low_lane_flight(&mut c, "m", "g").await;
    let delete =
        pb::DeleteMapRequest { map_id: "m".into(), request_id: "r-delete".into(), ..Default::default() };
    disk.watch("r-delete");
    let first = c.delete_map(delete.clone()).await.unwrap().into_inner();
    let again =
        retried_after_the_crash(disk.image(), |mut c| async move { c.delete_map(delete).await }).await;
    assert_eq!((again, first.n_flights_ended), (first, 1), "DeleteMap");
    drop(c);
    server.shutdown().await;
}
