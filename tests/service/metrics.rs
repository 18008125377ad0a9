//! `--metrics-addr`: the `/metrics` listener scraped over HTTP after known
//! traffic, every count checked exactly; the gRPC codes of failures, of a
//! path the server does not serve and of a stream whose client went away;
//! the flight and watcher metrics; and the dashboard in deploy/ against what
//! the server exports.

use crate::support::*;
use std::collections::BTreeSet;
use std::time::{Duration, Instant};
use tig_planner::service::metrics::{http, Metrics};
use tig_planner::service::{pb, ServiceConfig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::task::JoinHandle;
use tonic::Code;

/// A server with metrics on, and its `/metrics` listener on port 0.
struct Scraped {
    server: Server,
    metrics_addr: String,
    listener: JoinHandle<()>,
}

impl Scraped {
    async fn start(config: ServiceConfig) -> Scraped {
        let metrics = Metrics::new();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let metrics_addr = listener.local_addr().unwrap().to_string();
        let listener = tokio::spawn(http::serve(listener, metrics.clone()));
        let server = Server::start(ServiceConfig { metrics, ..config }).await;
        Scraped { server, metrics_addr, listener }
    }

    async fn scrape(&self) -> Scrape {
        let (status, head, body) = get(&self.metrics_addr, "GET", "/metrics").await;
        assert_eq!(status, 200, "{head}\n{body}");
        assert!(head.to_ascii_lowercase().contains("content-type: text/plain; version=0.0.4"), "{head}");
        Scrape(body)
    }

    async fn shutdown(self) {
        self.server.shutdown().await;
        self.listener.abort();
    }
}

/// One HTTP/1.1 request; the status, the head and the body.
async fn get(addr: &str, method: &str, path: &str) -> (u16, String, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let request = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(request.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut raw)).await.unwrap().unwrap();
    let raw = String::from_utf8(raw).unwrap();
    let (head, body) = raw.split_once("\r\n\r\n").unwrap();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    (status, head.to_string(), body.to_string())
}

/// A scrape's text.
struct Scrape(String);

impl Scrape {
    /// The value of the series written exactly `series` (name and labels
    /// as the server prints them), or 0 when it has no such line.
    fn value(&self, series: &str) -> f64 {
        let found = self.0.lines().find_map(|l| l.rsplit_once(' ').filter(|(s, _)| *s == series));
        found.map_or(0.0, |(_, v)| v.parse().unwrap())
    }

    /// The sum of every series of `name` whose labels include each of `labels`.
    fn sum(&self, name: &str, labels: &[&str]) -> f64 {
        self.0
            .lines()
            .filter(|l| !l.starts_with('#'))
            .filter_map(|l| l.rsplit_once(' '))
            .filter(|(s, _)| {
                let (n, rest) = s.split_once('{').unwrap_or((s, ""));
                n == name && labels.iter().all(|want| rest.contains(want))
            })
            .map(|(_, v)| v.parse::<f64>().unwrap())
            .sum()
    }

    /// The names a query may use: each family's own, and a histogram's
    /// `_bucket`, `_sum` and `_count`.
    fn names(&self) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        for l in self.0.lines() {
            if let Some(rest) = l.strip_prefix("# TYPE ") {
                let (name, kind) = rest.split_once(' ').unwrap();
                if kind == "histogram" {
                    out.extend(["_bucket", "_sum", "_count"].map(|s| format!("{name}{s}")));
                } else {
                    out.insert(name.to_string());
                }
            }
        }
        out
    }

    /// The families, as their `# TYPE` lines name them.
    fn families(&self) -> BTreeSet<String> {
        let typed = self.0.lines().filter_map(|l| l.strip_prefix("# TYPE "));
        typed.map(|rest| rest.split(' ').next().unwrap().to_string()).collect()
    }
}

fn planner(method: &str, kind: &str) -> String {
    format!("grpc_type=\"{kind}\",grpc_service=\"tig.v1.PlannerService\",grpc_method=\"{method}\"")
}

fn handled(method: &str, kind: &str, code: &str) -> String {
    format!("grpc_server_handled_total{{{},grpc_code=\"{code}\"}}", planner(method, kind))
}

/// Waits (10 s at most) until `check` holds on a scrape, and returns it.
async fn eventually(s: &Scraped, what: &str, check: impl Fn(&Scrape) -> bool) -> Scrape {
    let t = Instant::now();
    loop {
        let scrape = s.scrape().await;
        if check(&scrape) {
            return scrape;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "{what} within 10 s:\n{}", scrape.0);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn known_traffic_gives_exact_counts() {
    let s = Scraped::start(config()).await;
    let mut c = s.server.client().await;
    for id in ["a", "b", "c"] {
        create(&mut c, id, corridor()).await;
    }
    let low = plan_on("a", 0, p(10.0, 20.0), p(390.0, 20.0));
    let high = plan_on("a", 0, p(10.0, 180.0), p(390.0, 180.0));
    for request in [low.clone(), high, low] {
        c.plan_path(request).await.unwrap();
    }
    let (k, _) = code(c.get_map(pb::GetMapRequest { map_id: "nope".into(), version: 0 }).await);
    assert_eq!(k, Code::NotFound);

    let m = s.scrape().await;
    let unary = |method: &str| planner(method, "unary");
    assert_eq!(m.value(&format!("grpc_server_started_total{{{}}}", unary("CreateMap"))), 3.0);
    assert_eq!(m.value(&handled("CreateMap", "unary", "OK")), 3.0);
    assert_eq!(m.value(&format!("grpc_server_started_total{{{}}}", unary("PlanPath"))), 3.0);
    assert_eq!(m.value(&handled("PlanPath", "unary", "OK")), 3.0);
    assert_eq!(m.value(&format!("grpc_server_started_total{{{}}}", unary("GetMap"))), 1.0);
    assert_eq!(m.value(&handled("GetMap", "unary", "NotFound")), 1.0);
    assert_eq!(m.value(&handled("GetMap", "unary", "OK")), 0.0);
    // Every code of every method exists from the start, at 0.
    assert!(m.0.contains(&handled("DeleteMap", "unary", "Unavailable")), "{}", m.0);
    assert_eq!(m.sum("grpc_server_handled_total", &[]), 7.0);
    assert_eq!(m.sum("grpc_server_started_total", &[]), 7.0);
    assert_eq!(m.value(&format!("grpc_server_handling_seconds_count{{{}}}", unary("PlanPath"))), 3.0);
    assert_eq!(m.value(&format!("grpc_server_msg_received_total{{{}}}", unary("CreateMap"))), 3.0);
    assert_eq!(m.value(&format!("grpc_server_msg_sent_total{{{}}}", unary("CreateMap"))), 3.0);
    // A refused unary call sends no message.
    assert_eq!(m.value(&format!("grpc_server_msg_sent_total{{{}}}", unary("GetMap"))), 0.0);
    assert_eq!(m.value(&format!("grpc_server_msg_received_total{{{}}}", unary("GetMap"))), 1.0);

    // Two plans (the third was the first again: a cache hit).
    let path = "planner=\"s-tig\",outcome=\"path\"";
    assert_eq!(m.value(&format!("tig_plan_seconds_count{{{path}}}")), 2.0);
    assert_eq!(m.sum("tig_plan_seconds_count", &[]), 2.0);
    assert_eq!(m.value("tig_plan_expansions_count{planner=\"s-tig\"}"), 2.0);
    assert_eq!(m.value("tig_plan_cache_hits_total"), 1.0);
    assert_eq!(m.value("tig_plan_cache_misses_total"), 2.0);
    assert_eq!(m.value("tig_maps"), 3.0);
    assert_eq!(m.value("tig_tenant_maps{tenant=\"default\"}"), 3.0);
    assert_eq!(m.value("tig_flights"), 0.0);
    // Each CreateMap committed once; reads commit nothing.
    assert_eq!(m.value("tig_store_commit_seconds_count"), 3.0);
    s.shutdown().await;
}

#[tokio::test]
async fn a_path_the_server_does_not_serve_is_counted_as_unknown() {
    let s = Scraped::start(config()).await;
    let channel =
        tonic::transport::Endpoint::from_shared(s.server.addr.clone()).unwrap().connect().await.unwrap();
    let mut grpc = tonic::client::Grpc::new(channel);
    for path in ["/tig.v1.PlannerService/NoSuchMethod", "/no.such.Service/X", "/x"] {
        grpc.ready().await.unwrap();
        let codec = tonic_prost::ProstCodec::<(), ()>::default();
        let r = grpc.unary(tonic::Request::new(()), path.parse().unwrap(), codec).await;
        assert_eq!(r.unwrap_err().code(), Code::Unimplemented, "{path}");
    }
    let m = s.scrape().await;
    let unknown = "grpc_type=\"unknown\",grpc_service=\"unknown\",grpc_method=\"unknown\"";
    assert_eq!(m.value(&format!("grpc_server_started_total{{{unknown}}}")), 3.0);
    assert_eq!(m.value(&format!("grpc_server_handled_total{{{unknown},grpc_code=\"Unimplemented\"}}")), 3.0);
    // No series for the paths themselves.
    assert!(!m.0.contains("NoSuchMethod") && !m.0.contains("no.such.Service"), "{}", m.0);
    s.shutdown().await;
}

#[tokio::test]
async fn a_stream_ends_its_count_when_its_client_goes_away_or_the_server_stops() {
    let s = Scraped::start(config()).await;
    let mut c = s.server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let watch = || pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None };
    let mut gone = c.watch_flight(watch()).await.unwrap().into_inner();
    assert_eq!(next_event(&mut gone).await.kind, pb::EventKind::Snapshot as i32);
    let mut open = c.watch_flight(watch()).await.unwrap().into_inner();
    assert_eq!(next_event(&mut open).await.kind, pb::EventKind::Snapshot as i32);
    let m = s.scrape().await;
    let stream = planner("WatchFlight", "server_stream");
    assert_eq!(m.value(&format!("grpc_server_started_total{{{stream}}}")), 2.0);
    assert_eq!(m.sum("grpc_server_handled_total", &[&stream]), 0.0);
    assert_eq!(m.value(&format!("grpc_server_msg_sent_total{{{stream}}}")), 2.0);
    assert_eq!(m.value(&format!("grpc_server_msg_received_total{{{stream}}}")), 2.0);
    assert_eq!((m.value("tig_watchers"), m.value("tig_flights")), (2.0, 1.0));
    assert_eq!(m.value("tig_tenant_flights{tenant=\"default\"}"), 1.0);

    drop(gone);
    let m = eventually(&s, "the dropped stream counted", |m| {
        m.value(&handled("WatchFlight", "server_stream", "Canceled")) == 1.0
    })
    .await;
    assert_eq!(m.sum("grpc_server_handled_total", &[&stream]), 1.0);
    let m = eventually(&s, "its watcher slot given back", |m| m.value("tig_watchers") == 1.0).await;
    assert_eq!(m.value("tig_tenant_watchers{tenant=\"default\"}"), 1.0);

    // At shutdown the open stream ends UNAVAILABLE, counted before the
    // client reads it.
    let Scraped { server, metrics_addr, listener } = s;
    server.shutdown().await;
    assert_eq!(open.message().await.unwrap_err().code(), Code::Unavailable);
    let (_, _, body) = get(&metrics_addr, "GET", "/metrics").await;
    let m = Scrape(body);
    assert_eq!(m.value(&handled("WatchFlight", "server_stream", "Unavailable")), 1.0);
    assert_eq!(m.sum("grpc_server_handled_total", &[&stream]), 2.0);
    listener.abort();
}

#[tokio::test]
async fn replans_and_resyncs_are_counted_by_kind_and_cause() {
    let s = Scraped::start(ServiceConfig { event_history: 4, ..config() }).await;
    let mut c = s.server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "low").await;
    let watch = c.watch_flight(pb::WatchFlightRequest { flight_id: "low".into(), after_seq: None });
    let mut watch = watch.await.unwrap().into_inner();
    assert_eq!(next_event(&mut watch).await.kind, pb::EventKind::Snapshot as i32);
    // A pop-up on the lane: one replan, counted before its event is sent.
    change(&mut c, "m", None, vec![add(circle(name("popup"), 300.0, 20.0, 8.0))]).await.unwrap();
    let replanned = loop {
        let ev = next_event(&mut watch).await;
        if ev.kind == pb::EventKind::Replanned as i32 {
            break ev;
        }
    };
    let kind = match pb::ReplanKind::try_from(replanned.replan_kind).unwrap() {
        pb::ReplanKind::Splice => "splice",
        pb::ReplanKind::FromPosition => "from_position",
        pb::ReplanKind::Resmooth => "resmooth",
        other => panic!("a replan of kind {other:?}"),
    };
    let m = s.scrape().await;
    assert_eq!(m.value(&format!("tig_replans_total{{kind=\"{kind}\"}}")), 1.0, "{}", m.0);
    assert_eq!(m.sum("tig_replans_total", &[]), 1.0);
    // A wall over the goal: BLOCKED, counted once.
    change(&mut c, "m", None, vec![add(circle(name("wall"), 390.0, 20.0, 6.0))]).await.unwrap();
    loop {
        if next_event(&mut watch).await.kind == pb::EventKind::Blocked as i32 {
            break;
        }
    }
    let m = s.scrape().await;
    assert_eq!(m.value("tig_replans_total{kind=\"blocked\"}"), 1.0, "{}", m.0);

    // Versions far from the lane push the first events out of a 4-event
    // log: a resume from there is a RESYNC.
    for k in 0..6 {
        change(&mut c, "m", None, vec![add(circle(num(100 + k), 40.0 + 40.0 * k as f64, 180.0, 3.0))])
            .await
            .unwrap();
    }
    let mut resumed = c
        .watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: Some(1) })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(next_event(&mut resumed).await.kind, pb::EventKind::Resync as i32);
    let m = s.scrape().await;
    assert_eq!(m.value("tig_watchers_resynced_total{stream=\"map\",cause=\"compacted\"}"), 1.0);
    assert_eq!(m.sum("tig_watchers_resynced_total", &[]), 1.0);
    s.shutdown().await;
}

#[tokio::test]
async fn the_listener_answers_only_get_and_head_of_metrics() {
    let s = Scraped::start(config()).await;
    let (status, head, _) = get(&s.metrics_addr, "POST", "/metrics").await;
    assert_eq!(status, 405);
    assert!(head.to_ascii_lowercase().contains("allow: get, head"), "{head}");
    assert_eq!(get(&s.metrics_addr, "GET", "/").await.0, 404);
    assert_eq!(get(&s.metrics_addr, "GET", "/metrics/../x").await.0, 404);
    let (status, _, body) = get(&s.metrics_addr, "HEAD", "/metrics").await;
    assert_eq!((status, body.as_str()), (200, ""));
    // Garbage is refused and the listener goes on serving.
    let mut raw = tokio::net::TcpStream::connect(&s.metrics_addr).await.unwrap();
    raw.write_all(b"\x00\x01 not http\r\n\r\n").await.unwrap();
    let mut answer = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), raw.read_to_end(&mut answer)).await.unwrap();
    s.scrape().await;
    s.shutdown().await;
}

/// The metric names a Grafana dashboard's queries use: every
/// `grpc_server_*` or `tig_*` identifier in a target's `expr`.
fn dashboard_names(dashboard: &serde_json::Value) -> BTreeSet<String> {
    fn walk(v: &serde_json::Value, out: &mut BTreeSet<String>) {
        match v {
            serde_json::Value::Object(o) => {
                if let Some(serde_json::Value::String(expr)) = o.get("expr") {
                    let is_name = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
                    for word in expr.split(|c: char| !is_name(c)) {
                        if word.starts_with("grpc_server_") || word.starts_with("tig_") {
                            out.insert(word.to_string());
                        }
                    }
                }
                o.values().for_each(|v| walk(v, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| walk(v, out)),
            _ => {}
        }
    }
    let mut out = BTreeSet::new();
    walk(dashboard, &mut out);
    out
}

#[test]
fn the_name_extraction_finds_names_in_queries() {
    let d = serde_json::json!({"panels": [{"targets": [
        {"expr": "sum by (grpc_code) (rate(grpc_server_handled_total{grpc_service=\"x\"}[5m]))"},
        {"expr": "histogram_quantile(0.99, rate(tig_plan_seconds_bucket[5m])) / tig_maps"}
    ]}]});
    let names: Vec<String> = dashboard_names(&d).into_iter().collect();
    assert_eq!(names, ["grpc_server_handled_total", "tig_maps", "tig_plan_seconds_bucket"]);
}

#[tokio::test]
async fn the_dashboard_queries_only_exported_metrics_and_shows_them_all() {
    let path = format!("{}/deploy/grafana-dashboard.json", env!("CARGO_MANIFEST_DIR"));
    let dashboard: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let used = dashboard_names(&dashboard);
    // A server with something in every family: maps, a flight, a watcher.
    let s = Scraped::start(config()).await;
    let mut c = s.server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let w = c.watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None });
    let mut w = w.await.unwrap().into_inner();
    next_event(&mut w).await;
    let m = s.scrape().await;
    let exported = m.names();
    let unknown: Vec<&String> = used.difference(&exported).collect();
    assert!(unknown.is_empty(), "{path} queries metrics the server does not export: {unknown:?}");
    let families = m.families();
    assert!(families.len() >= 18, "{families:?}");
    let shown =
        |f: &String| ["", "_bucket", "_sum", "_count"].iter().any(|s| used.contains(&format!("{f}{s}")));
    let unshown: Vec<&String> = families.iter().filter(|f| !shown(f)).collect();
    assert!(unshown.is_empty(), "{path} has no panel for {unshown:?}");
    s.shutdown().await;
}
