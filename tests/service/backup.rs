//! Online backup and export/import (docs/backup.md): a running server's
//! `Backup` stream imported into a new data directory gives a server with
//! everything (versions, flights flying on, request-id answers), and a
//! stopped store's export is the same file.

use crate::durable::{on, released, TempDir};
use crate::support::*;
use std::io::BufRead;
use std::sync::Arc;
use tig_planner::service::pb;
use tig_planner::service::storage::export;
use tig_planner::service::storage::redb::RedbBackend;
use tig_planner::service::storage::{Backend, Storage, StoreChoice};
use tonic::Code;

async fn backup(client: &mut Client) -> Result<Vec<u8>, tonic::Status> {
    let mut stream = client.backup(pb::BackupRequest {}).await?.into_inner();
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.message().await? {
        bytes.extend_from_slice(&chunk.data);
    }
    Ok(bytes)
}

fn import_into(dir: &std::path::Path, file: &[u8]) -> export::Summary {
    let backend: Arc<dyn Backend> = Arc::new(RedbBackend::open(dir).unwrap());
    let file = file.to_vec();
    let mut open =
        || -> std::io::Result<Box<dyn BufRead>> { Ok(Box::new(std::io::Cursor::new(file.clone()))) };
    export::import(&mut open, backend, false).unwrap()
}

fn create_with_id(id: &str, request_id: &str) -> pb::CreateMapRequest {
    pb::CreateMapRequest { map_id: id.into(), spec: Some(corridor()), request_id: request_id.into() }
}

#[tokio::test]
async fn an_online_backup_imported_into_a_new_store_has_everything_and_equals_the_stopped_export() {
    let (source, target) = (TempDir::new("backup-src"), TempDir::new("backup-dst"));
    let server = Server::start(on(StoreChoice::Redb(source.0.clone()))).await;
    let mut c = server.client().await;
    create(&mut c, "m/1 é", corridor()).await;
    for i in 0..4 {
        let obstacle = circle(num(10 + i), 100.0 + 40.0 * i as f64, 170.0, 5.0);
        change(&mut c, "m/1 é", Some(i as u64 + 1), vec![add(obstacle)]).await.unwrap();
    }
    let first = c.create_map(create_with_id("r", "req-1")).await.unwrap().into_inner();
    low_lane_flight(&mut c, "m/1 é", "f1").await;
    let flight = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();

    let online = backup(&mut c).await.unwrap();
    let text = String::from_utf8(online.clone()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].contains(r#""format":"tig-export""#), "{}", lines[0]);
    assert!(lines.last().unwrap().starts_with(r#"{"record":"end""#), "{text}");
    drop(c);
    server.shutdown().await;
    released(&StoreChoice::Redb(source.0.clone())).await;

    // The stopped store exports the same lines: nothing was written after
    // the backup, and both read one snapshot in the same order.
    let stopped = {
        let storage = Storage::open(&StoreChoice::Redb(source.0.clone())).unwrap();
        let mut out = Vec::new();
        export::export(&*storage.snapshot().unwrap(), None, &mut out).unwrap();
        out
    };
    assert_eq!(String::from_utf8(stopped).unwrap(), text);

    let summary = import_into(&target.0, &online);
    assert_eq!((summary.maps, summary.versions, summary.flights, summary.requests), (2, 6, 1, 1));
    let server = Server::start(on(StoreChoice::Redb(target.0.clone()))).await;
    let mut c = server.client().await;
    let map = |version| pb::GetMapRequest { map_id: "m/1 é".into(), version };
    assert_eq!(c.get_map(map(0)).await.unwrap().into_inner().version, 5);
    // `on` keeps 3 versions: 3, 4 and 5 are there, 2 is not.
    assert_eq!(c.get_map(map(3)).await.unwrap().into_inner().version, 3);
    assert_eq!(code(c.get_map(map(2)).await).0, Code::NotFound);
    let restored = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();
    assert_eq!(
        (&restored.raw_path, restored.n_known_obstacles),
        (&flight.raw_path, flight.n_known_obstacles)
    );
    // The flight flies on: a wall across its lane is replanned around.
    let wall = circle(name("wall"), 200.0, 20.0, 8.0);
    change(&mut c, "m/1 é", Some(5), vec![add(wall)]).await.unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        let now = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap().into_inner();
        if now.map_version == 6 {
            assert_ne!(now.raw_path, flight.raw_path, "replanned around the wall");
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the restored flight was not replanned: {now:?}");
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    // A retry of the imported request id gets the stored answer, not ALREADY_EXISTS.
    let again = c.create_map(create_with_id("r", "req-1")).await.unwrap().into_inner();
    assert_eq!(again, first);
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn a_server_stays_writable_during_a_backup() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    for i in 0..30 {
        create(&mut c, &format!("m{i}"), lattice(20)).await;
    }
    // Writers go on while a backup streams; it holds what was there when it
    // began (a later map may or may not be in a snapshot taken before it).
    let mut stream = c.backup(pb::BackupRequest {}).await.unwrap().into_inner();
    create(&mut c, "during", corridor()).await;
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.message().await.unwrap() {
        bytes.extend_from_slice(&chunk.data);
    }
    let text = String::from_utf8(bytes).unwrap();
    for i in 0..30 {
        assert!(text.contains(&format!(r#""id":"m{i}""#)), "m{i} is in the backup");
    }
    drop(c);
    server.shutdown().await;
}

#[tokio::test]
async fn a_backup_cut_by_shutdown_ends_with_unavailable_not_a_silent_end() {
    let server = Server::start(config()).await;
    let mut c = server.client().await;
    // Some megabytes of lines: many more chunks than the stream buffers.
    for i in 0..40 {
        create(&mut c, &format!("m{i}"), lattice(30)).await;
    }
    let mut stream = c.backup(pb::BackupRequest {}).await.unwrap().into_inner();
    let first = stream.message().await.unwrap().unwrap();
    assert!(first.data.starts_with(br#"{"format":"tig-export""#));
    let stopping = tokio::spawn(server.shutdown());
    // Read on only once the server is stopping: a new call is refused (by
    // the handler, which sees the stop flag, or by the closing transport,
    // which closes after the flag is set).
    let mut probe = c.clone();
    let t = std::time::Instant::now();
    while probe.backup(pb::BackupRequest {}).await.is_ok() {
        assert!(t.elapsed() < std::time::Duration::from_secs(10), "the server does not stop");
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    drop(probe);
    let mut bytes = first.data;
    let end = loop {
        match stream.message().await {
            Ok(Some(chunk)) => bytes.extend_from_slice(&chunk.data),
            Ok(None) => break Ok(()),
            Err(status) => break Err(status),
        }
    };
    let status = end.expect_err("a cut backup must not end OK");
    assert_eq!(status.code(), Code::Unavailable, "{status:?}");
    assert!(!String::from_utf8_lossy(&bytes).contains(r#""record":"end""#), "what came has no end line");
    drop(c);
    stopping.await.unwrap();
}
