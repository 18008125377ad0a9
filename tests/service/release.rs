//! Released resources are released: a watch stream whose client is gone
//! gives its `--max-watchers` slot back at once, on an idle map where no
//! event would ever wake it, and a peer that vanishes without closing its
//! connection is dropped by the server's HTTP/2 keep-alive.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_planner::service::{pb, ServiceConfig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tonic::Code;

use crate::support::{code, config, corridor, create, low_lane_flight, next_event, Client, Server};

/// Opens a watch on `map_id` (or on flight `f` when `flight`), and reads
/// its first event (the stream is live on the server).
async fn watch(c: &mut Client, flight: bool) -> Result<tonic::Streaming<pb::FlightEvent>, tonic::Status> {
    let mut stream = if flight {
        c.watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None }).await?.into_inner()
    } else {
        c.watch_map(pb::WatchMapRequest { map_id: "idle".into(), after_seq: None }).await?.into_inner()
    };
    next_event(&mut stream).await;
    Ok(stream)
}

/// Retries `watch` until a slot is free, for at most `bound`.
async fn watch_within(c: &mut Client, bound: Duration) -> (tonic::Streaming<pb::FlightEvent>, Duration) {
    let t = Instant::now();
    loop {
        match watch(c, false).await {
            Ok(s) => return (s, t.elapsed()),
            Err(e) if e.code() == Code::ResourceExhausted && t.elapsed() < bound => {
                tokio::time::sleep(Duration::from_millis(20)).await
            }
            Err(e) => panic!("no watcher slot came back within {bound:?}: {e}"),
        }
    }
}

#[tokio::test]
async fn watchers_of_killed_clients_free_their_slots_without_any_event() {
    let server = Server::start(ServiceConfig { max_watchers: 3, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "idle", corridor()).await;
    low_lane_flight(&mut c, "idle", "f").await;
    // Every slot taken, each by a client on its own connection: one flight
    // watcher and two map watchers.
    let mut killed = Vec::new();
    for i in 0..3 {
        let mut w = server.client().await;
        let stream = watch(&mut w, i == 0).await.unwrap();
        killed.push((w, stream));
    }
    let (k, msg) = code(watch(&mut c, false).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    // The clients die: their connections close. Nothing happens on the map
    // afterwards, so no event can wake the watcher tasks.
    drop(killed);
    let mut again = Vec::new();
    let mut slowest = Duration::ZERO;
    for _ in 0..3 {
        let (s, took) = watch_within(&mut c, Duration::from_secs(5)).await;
        slowest = slowest.max(took);
        again.push(s);
    }
    eprintln!("all 3 slots back {slowest:?} after the clients died");
    let (k, _) = code(watch(&mut c, false).await);
    assert_eq!(k, Code::ResourceExhausted, "the three new watchers hold the slots again");
    // The map is as idle as before: no flight event moved anything along.
    let f = c.get_flight(pb::GetFlightRequest { flight_id: "f".into() }).await.unwrap().into_inner();
    assert_eq!(f.seq, 1, "only STARTED was ever published");
    drop(again);
    server.shutdown().await;
}

/// A TCP relay that can go silent: it then neither forwards nor closes
/// anything, like a peer whose host lost power.
struct Relay {
    addr: String,
    silent: Arc<AtomicBool>,
}

impl Relay {
    async fn start(to: &str) -> Relay {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = format!("http://{}", listener.local_addr().unwrap());
        let to = to.trim_start_matches("http://").to_string();
        let silent = Arc::new(AtomicBool::new(false));
        let flag = silent.clone();
        tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                let server = TcpStream::connect(&to).await.unwrap();
                let (cr, cw) = client.into_split();
                let (sr, sw) = server.into_split();
                tokio::spawn(pump(cr, sw, flag.clone()));
                tokio::spawn(pump(sr, cw, flag.clone()));
            }
        });
        Relay { addr, silent }
    }
}

/// Copies `from` to `to` until the relay goes silent, then holds both
/// halves open forever without reading or writing.
async fn pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    silent: Arc<AtomicBool>,
) {
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let read = tokio::select! {
            r = from.read(&mut buf) => r,
            _ = async { while !silent.load(Ordering::Relaxed) { tokio::time::sleep(Duration::from_millis(10)).await } } => break,
        };
        let n = match read {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        if silent.load(Ordering::Relaxed) || to.write_all(&buf[..n]).await.is_err() {
            break;
        }
    }
    let _held = (from, to);
    std::future::pending::<()>().await;
}

#[tokio::test]
async fn keep_alive_drops_a_vanished_peer_and_frees_its_slot() {
    let server = Server::start(ServiceConfig {
        max_watchers: 1,
        http2_keepalive_interval: Some(Duration::from_millis(200)),
        http2_keepalive_timeout: Duration::from_millis(300),
        ..config()
    })
    .await;
    let mut c = server.client().await;
    create(&mut c, "idle", corridor()).await;
    low_lane_flight(&mut c, "idle", "f").await;
    let relay = Relay::start(&server.addr).await;
    let channel =
        tonic::transport::Endpoint::from_shared(relay.addr.clone()).unwrap().connect().await.unwrap();
    let mut far = pb::planner_service_client::PlannerServiceClient::new(channel);
    let stream = watch(&mut far, false).await.unwrap();
    let (k, _) = code(watch(&mut c, false).await);
    assert_eq!(k, Code::ResourceExhausted, "the far watcher holds the only slot");
    // The far peer vanishes: its connection stays open but answers nothing,
    // not even the server's pings.
    relay.silent.store(true, Ordering::Relaxed);
    let (_s, took) = watch_within(&mut c, Duration::from_secs(5)).await;
    eprintln!("the vanished peer's slot came back after {took:?}");
    drop((stream, far));
    server.shutdown().await;
}
