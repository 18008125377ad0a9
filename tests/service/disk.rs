//! Disk faults against the real binary, on a real file system: a small
//! tmpfs mounted for the test (CI runs as root on a machine that allows it;
//! where `mount` fails, each test prints a SKIPPED line and passes).
//! - a read-only data directory: `tig serve` refuses to start, naming it;
//! - a full disk: writes fail with RESOURCE_EXHAUSTED or UNAVAILABLE, health
//!   is NOT_SERVING while the store cannot write, and after space is freed
//!   and the server restarted every acknowledged write is there.
//!
//! The injected write failures behind the storage interface are in
//! `durable.rs`.

use crate::crash::{connect, start};
use crate::durable::TempDir;
use crate::support::*;
use std::process::Command;
use std::time::{Duration, Instant};
use tig_planner::service::pb;
use tonic::Code;

/// A tmpfs of `size` mounted on a fresh directory, unmounted on drop.
struct Tmpfs {
    dir: TempDir,
}

impl Tmpfs {
    /// `None` (after printing SKIPPED) where this machine does not let the
    /// test mount one.
    fn mount(tag: &str, size: &str) -> Option<Tmpfs> {
        let dir = TempDir::new(tag);
        std::fs::create_dir_all(&dir.0).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir.0)
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            println!("SKIPPED: cannot mount a tmpfs on {} (not root, or no mount here)", dir.0.display());
            return None;
        }
        Some(Tmpfs { dir })
    }

    fn path(&self) -> &std::path::Path {
        &self.dir.0
    }

    fn remount(&self, mode: &str) {
        let out =
            Command::new("mount").args(["-o", &format!("remount,{mode}")]).arg(self.path()).output().unwrap();
        assert!(out.status.success(), "remount {mode}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        // Lazy: a server killed a moment ago may still hold the file.
        let _ = Command::new("umount").arg("-l").arg(self.path()).output();
    }
}

/// `tig serve` on `data_dir`: its exit code and what it printed, or a panic
/// if it started serving.
fn refused(data_dir: &std::path::Path) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tig"))
        .args(["serve", "--store", "redb", "--addr", "127.0.0.1:0"])
        .arg("--data-dir")
        .arg(data_dir)
        .output()
        .unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[tokio::test]
async fn a_read_only_data_dir_stops_the_server_naming_it() {
    let Some(fs) = Tmpfs::mount("ro", "4m") else { return };
    let data = fs.path().join("data");
    // A store written while the disk was writable...
    let mut tig = start(&data);
    create(&mut connect(&tig.addr).await, "m", corridor()).await;
    tig.child.kill().unwrap();
    let _ = tig.child.wait();
    fs.remount("ro");
    let (code, err) = refused(&data);
    assert_eq!(code, Some(1), "{err}");
    let file = data.join("tig.redb");
    assert!(err.contains(&file.display().to_string()) && err.contains("read-only"), "{err}");
    // ...and a data dir that does not exist yet on a read-only disk.
    let fresh = fs.path().join("new");
    let (code, err) = refused(&fresh);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains(&fresh.display().to_string()) && err.contains("read-only"), "{err}");
}

async fn planner_health(addr: &str) -> i32 {
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};
    let channel = tonic::transport::Endpoint::from_shared(addr.to_string()).unwrap().connect().await.unwrap();
    let req = HealthCheckRequest { service: tig_planner::service::SERVICE_NAME.into() };
    HealthClient::new(channel).check(req).await.unwrap().into_inner().status
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_writes_and_keeps_what_was_acknowledged() {
    let Some(fs) = Tmpfs::mount("full", "2m") else { return };
    let data = fs.path().join("data");
    // Room the test frees later, as an operator would.
    let ballast = fs.path().join("ballast");
    std::fs::write(&ballast, vec![1u8; 512 * 1024]).unwrap();
    let mut tig = start(&data);
    let mut c = connect(&tig.addr).await;
    let mut acked = Vec::new();
    let failed = loop {
        assert!(acked.len() < 1000, "2 MB never filled");
        let id = format!("m{}", acked.len());
        let r = c
            .create_map(pb::CreateMapRequest {
                map_id: id.clone(),
                spec: Some(lattice(10)),
                ..Default::default()
            })
            .await;
        match r {
            Ok(_) => acked.push(id),
            Err(e) => break (id, e),
        }
    };
    let (failed_id, e) = failed;
    assert!(matches!(e.code(), Code::ResourceExhausted | Code::Unavailable), "{e:?}");
    assert!(e.message().contains("tig.redb"), "{e:?}");
    eprintln!("{} maps acknowledged before: {} {}", acked.len(), e.code(), e.message());
    let t = Instant::now();
    while planner_health(&tig.addr).await != 2 {
        assert!(t.elapsed() < Duration::from_secs(10), "health stayed SERVING on a full disk");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // A small write fails too: the store stays unwritable, not half-working.
    let (got, msg) = code(change(&mut c, &acked[0], Some(1), vec![remove(num(0))]).await);
    assert!(matches!(got, Code::ResourceExhausted | Code::Unavailable), "{got:?} {msg}");
    // Health stays NOT_SERVING while the disk is full.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(planner_health(&tig.addr).await, 2);

    std::fs::remove_file(&ballast).unwrap();
    tig.child.kill().unwrap();
    let _ = tig.child.wait();
    let mut tig = start(&data);
    let mut c = connect(&tig.addr).await;
    assert_eq!(planner_health(&tig.addr).await, 1, "SERVING after a restart with room");
    let listed = c
        .list_maps(pb::ListMapsRequest { page_size: 1000, ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    let ids: Vec<&str> = listed.maps.iter().map(|m| m.map_id.as_str()).collect();
    for id in &acked {
        assert!(ids.contains(&id.as_str()), "acknowledged map {id} lost");
    }
    // The refused one is there whole or not at all.
    assert!(ids.len() == acked.len() || (ids.len() == acked.len() + 1 && ids.contains(&failed_id.as_str())));
    for id in [&acked[0], acked.last().unwrap()] {
        let m = c.get_map(pb::GetMapRequest { map_id: id.clone(), version: 0 }).await.unwrap().into_inner();
        assert_eq!((m.version, m.spec.unwrap().obstacles.len()), (1, 100), "{id}");
    }
    assert_eq!(change(&mut c, &acked[0], Some(1), vec![remove(num(0))]).await.unwrap().version, 2);
    tig.child.kill().unwrap();
    let _ = tig.child.wait();
}
