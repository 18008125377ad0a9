//! What an operator reads and follows, from the real `tig serve`: logs
//! without colour codes when piped, plain addresses, dependencies quiet
//! under `--log debug`, fatal start-up errors as JSON lines under
//! `--log-format json`, one access log line per RPC (rate-limited), and
//! the trace of each request: `traceparent` in, `tig-trace-id` out, spans
//! exported over OTLP to an in-process collector.

use crate::support::{corridor, create, p, Client, Tig};
use opentelemetry_proto::tonic::collector::trace::v1::trace_service_server::{
    TraceService, TraceServiceServer,
};
use opentelemetry_proto::tonic::collector::trace::v1::{
    ExportTraceServiceRequest, ExportTraceServiceResponse,
};
use opentelemetry_proto::tonic::trace::v1::Span;
use serde_json::Value;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tig_planner::service::pb;
use tonic::Code;

const TRACE: &str = "4bf92f3577b34da6a3ce929d0e0e4736";
const PARENT: &str = "00f067aa0ba902b7";

fn traceparent() -> String {
    format!("00-{TRACE}-{PARENT}-01")
}

async fn connect(addr: &str) -> Client {
    let channel = tonic::transport::Endpoint::from_shared(addr.to_string()).unwrap().connect().await.unwrap();
    pb::planner_service_client::PlannerServiceClient::new(channel)
}

/// `msg` sent with a W3C `traceparent`.
fn traced<T>(msg: T) -> tonic::Request<T> {
    let mut r = tonic::Request::new(msg);
    r.metadata_mut().insert("traceparent", traceparent().parse().unwrap());
    r
}

fn trace_header(metadata: &tonic::metadata::MetadataMap) -> String {
    metadata.get("tig-trace-id").expect("a tig-trace-id header").to_str().unwrap().to_string()
}

fn plan_request(map_id: &str) -> pb::PlanPathRequest {
    pb::PlanPathRequest {
        target: Some(pb::plan_path_request::Target::MapId(map_id.into())),
        start: Some(p(10.0, 100.0)),
        goal: Some(p(390.0, 100.0)),
        ..Default::default()
    }
}

fn json(line: &str) -> Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not a JSON log line ({e}): {line:?}"))
}

/// The access log lines (one per RPC) among JSON `lines`, as their fields.
fn access_lines(lines: &[String]) -> Vec<Value> {
    lines
        .iter()
        .map(|l| json(l))
        .filter(|v| v["target"] == "tig::access" && v["fields"]["message"] == "rpc")
        .map(|v| v["fields"].clone())
        .collect()
}

/// A start-up that must fail: the arguments, the environment, the exit
/// code, and what the error must name.
type Refusal<'a> = (Vec<&'a str>, &'a [(&'a str, &'a str)], i32, &'a str);

/// `tig serve ARGS` that must fail to start: its exit code and stderr.
fn refused(args: &[&str], env: &[(&str, &str)]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tig"))
        .arg("serve")
        .args(args)
        .env_remove("TIG_LOG_FORMAT")
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (out.status.code(), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn fatal_start_up_errors_are_json_lines_under_log_format_json() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let taken = taken.local_addr().unwrap().to_string();
    let dir = std::env::temp_dir().join(format!("tig-observability-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let not_a_dir = dir.join("file");
    std::fs::write(&not_a_dir, "not a directory").unwrap();
    let not_a_dir = not_a_dir.to_str().unwrap();
    let missing = dir.join("missing.pem");
    let missing = missing.to_str().unwrap();
    let json_env = [("TIG_LOG_FORMAT", "json")];
    let cases: Vec<Refusal> = vec![
        (vec!["--log-format", "json", "--max-maps", "x"], &[], 64, "--max-maps"),
        (vec!["--max-maps=x"], &json_env, 64, "--max-maps"),
        (vec!["--log-format=json", "--store", "memory", "--addr", &taken], &[], 1, "cannot listen on"),
        (vec!["--log-format", "json", "--addr", "127.0.0.1:0", "--data-dir", not_a_dir], &[], 1, not_a_dir),
        (vec!["--store", "memory", "--tls-cert", missing, "--tls-key", missing], &json_env, 1, "--tls-cert"),
        (vec!["--log-format", "json", "--log", "info,["], &[], 1, "--log"),
        (vec!["--log-format", "json", "--log-deps", "loud"], &[], 1, "--log-deps"),
        (vec!["--log-format", "json", "--otlp-endpoint", "collector:4317"], &[], 1, "--otlp-endpoint"),
    ];
    for (args, env, code, names) in cases {
        let (got, err) = refused(&args, env);
        assert_eq!(got, Some(code), "{args:?}: {err}");
        assert!(!err.contains('\x1b'), "{args:?}: {err:?}");
        // Every line is JSON (a store that fails opens after "listening"),
        // and the last one is the error.
        let lines: Vec<Value> = err.lines().map(json).collect();
        let last = lines.last().unwrap_or_else(|| panic!("{args:?}: nothing on stderr"));
        assert_eq!(last["level"], "ERROR", "{args:?}: {err}");
        let message = last["fields"]["message"].as_str().unwrap();
        assert!(message.contains(names), "{args:?}: wanted {names:?} in {message:?}");
        let status = if code == 64 { "usage" } else { "invalid" };
        assert_eq!(last["fields"]["status"], status, "{args:?}");
    }
    // Text logs keep the plain line.
    let (code, err) = refused(&["--max-maps", "x"], &[]);
    assert_eq!(code, Some(64));
    assert!(err.starts_with("error:") && err.contains("--max-maps"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test]
async fn piped_text_logs_have_no_colour_plain_addresses_and_no_h2_frames_under_debug() {
    let traffic = |tig: &Tig| {
        let addr = tig.addr.clone();
        async move {
            let mut c = connect(&addr).await;
            create(&mut c, "m", corridor()).await;
            c.plan_path(plan_request("m")).await.unwrap();
        }
    };
    let tig = Tig::serve_with(&["--addr", "127.0.0.1:0", "--log", "debug"], &[]);
    traffic(&tig).await;
    let quiet = tig.stop();
    assert!(quiet.iter().all(|l| !l.contains('\x1b')), "{quiet:#?}");
    let serving = quiet.iter().find(|l| l.contains("serving tig.v1.PlannerService")).expect("serving line");
    assert!(serving.contains("addr=127.0.0.1:") && !serving.contains("Some("), "{serving}");
    assert!(quiet.iter().any(|l| l.contains("DEBUG") && l.contains("tig_planner")), "{quiet:#?}");
    assert!(!quiet.iter().any(|l| l.contains("h2::") || l.contains("hyper")), "{quiet:#?}");
    // The same traffic with the dependencies at debug: what was kept out.
    let tig = Tig::serve_with(&["--addr", "127.0.0.1:0", "--log", "debug", "--log-deps", "debug"], &[]);
    traffic(&tig).await;
    let loud = tig.stop();
    assert!(loud.iter().any(|l| l.contains("h2::")), "{loud:#?}");
}

#[tokio::test]
async fn each_rpc_is_one_access_log_line_with_its_ids_code_and_trace() {
    let tig = Tig::serve(&["--addr", "127.0.0.1:0"]);
    let mut c = connect(&tig.addr).await;
    let mut ids = Vec::new();
    let created = c
        .create_map(pb::CreateMapRequest { map_id: "m".into(), spec: Some(corridor()), ..Default::default() })
        .await
        .unwrap();
    ids.push(trace_header(created.metadata()));
    let missing = c.get_map(pb::GetMapRequest { map_id: "nope".into(), version: 0 }).await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound);
    ids.push(trace_header(missing.metadata()));
    let planned = c.plan_path(traced(plan_request("m"))).await.unwrap();
    assert_eq!(trace_header(planned.metadata()), TRACE, "the client's trace continues");
    ids.push(trace_header(planned.metadata()));
    let start = pb::StartFlightRequest {
        map_id: "m".into(),
        flight_id: "f1".into(),
        start: Some(p(10.0, 20.0)),
        goal: Some(p(390.0, 20.0)),
        ..Default::default()
    };
    ids.push(trace_header(c.start_flight(start).await.unwrap().metadata()));
    let got = c.get_flight(pb::GetFlightRequest { flight_id: "f1".into() }).await.unwrap();
    ids.push(trace_header(got.metadata()));
    ids.push(trace_header(c.list_maps(pb::ListMapsRequest::default()).await.unwrap().metadata()));
    let mut tig = tig;
    tig.read_for(Duration::from_millis(300));
    let lines = tig.stop();
    let planner: Vec<Value> = access_lines(&lines)
        .into_iter()
        .filter(|f| f["method"].as_str().unwrap().starts_with("tig.v1.PlannerService/"))
        .collect();
    let want = [
        ("CreateMap", "OK", Some("m"), None),
        ("GetMap", "NOT_FOUND", Some("nope"), None),
        ("PlanPath", "OK", Some("m"), None),
        ("StartFlight", "OK", Some("m"), Some("f1")),
        ("GetFlight", "OK", None, Some("f1")),
        ("ListMaps", "OK", None, None),
    ];
    assert_eq!(planner.len(), want.len(), "{lines:#?}");
    for ((line, (method, code, map, flight)), id) in planner.iter().zip(want).zip(&ids) {
        assert_eq!(line["method"], format!("tig.v1.PlannerService/{method}"), "{line}");
        assert_eq!(line["code"], code, "{line}");
        assert_eq!(line["map"].as_str(), map, "{line}");
        assert_eq!(line["flight"].as_str(), flight, "{line}");
        assert_eq!(line["trace_id"].as_str(), Some(id.as_str()), "{line}");
        assert!(id.len() == 32 && id.bytes().all(|b| b.is_ascii_hexdigit()), "{id}");
        assert!(line["latency_ms"].as_f64().is_some_and(|ms| ms >= 0.0), "{line}");
        assert!(line.get("tenant").is_none(), "no tenant under --auth none: {line}");
    }
    // Every request has its own id, and the handler's own lines carry it.
    let distinct: std::collections::HashSet<&String> = ids.iter().collect();
    assert_eq!(distinct.len(), ids.len(), "{ids:?}");
    let refused =
        lines.iter().map(|l| json(l)).find(|v| v["fields"]["message"] == "refused").expect("refused");
    assert_eq!(refused["span"]["trace_id"].as_str(), Some(ids[1].as_str()), "{refused}");
}

#[tokio::test]
async fn the_access_log_names_the_tenant_when_auth_is_on() {
    use tig_planner::service::auth::{token_line, Scope};
    let dir = std::env::temp_dir().join(format!("tig-observability-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tokens.txt");
    std::fs::write(&path, token_line("tig_acme", &[5u8; 16], "acme", "dispatcher", &Scope::ALL)).unwrap();
    let tig =
        Tig::serve(&["--addr", "127.0.0.1:0", "--auth", "tokens", "--tokens-file", path.to_str().unwrap()]);
    let mut c = connect(&tig.addr).await;
    let mut by_acme = tonic::Request::new(pb::ListMapsRequest::default());
    by_acme.metadata_mut().insert("authorization", "Bearer tig_acme".parse().unwrap());
    c.list_maps(by_acme).await.unwrap();
    let refused = c.list_maps(pb::ListMapsRequest::default()).await.unwrap_err();
    assert_eq!(refused.code(), Code::Unauthenticated);
    let mut tig = tig;
    tig.read_for(Duration::from_millis(300));
    let lines = access_lines(&tig.stop());
    let list: Vec<&Value> =
        lines.iter().filter(|f| f["method"] == "tig.v1.PlannerService/ListMaps").collect();
    assert_eq!(list.len(), 2, "{lines:#?}");
    assert_eq!((list[0]["code"].as_str(), list[0]["tenant"].as_str()), (Some("OK"), Some("acme")));
    // No verified caller, no tenant.
    assert_eq!((list[1]["code"].as_str(), list[1].get("tenant")), (Some("UNAUTHENTICATED"), None));
    std::fs::remove_dir_all(dir).unwrap();
}

#[tokio::test]
async fn a_flood_over_the_limit_writes_at_most_the_limit_and_counts_the_rest() {
    const PER_S: u64 = 5;
    const CALLS: u64 = 60;
    let mut tig = Tig::serve(&["--addr", "127.0.0.1:0", "--access-log-per-s", &PER_S.to_string()]);
    let c = connect(&tig.addr).await;
    let t = Instant::now();
    let calls = (0..CALLS).map(|_| {
        let mut c = c.clone();
        tokio::spawn(async move { c.list_maps(pb::ListMapsRequest::default()).await.unwrap() })
    });
    for call in calls.collect::<Vec<_>>() {
        call.await.unwrap();
    }
    let flood = t.elapsed();
    // The summary of the last window comes within a second or two, with
    // no RPC after it to trigger it.
    tig.read_for(Duration::from_millis(2500));
    let lines: Vec<Value> = tig.lines.iter().map(|l| json(l)).collect();
    let written = access_lines(&tig.lines).len() as u64;
    let summaries: Vec<&Value> =
        lines.iter().filter(|v| v["target"] == "tig::access" && v["fields"]["dropped"].is_u64()).collect();
    let dropped: u64 = summaries.iter().map(|v| v["fields"]["dropped"].as_u64().unwrap()).sum();
    assert_eq!(written + dropped, CALLS, "every RPC is written or counted: {:#?}", tig.lines);
    assert!(dropped > 0, "{:#?}", tig.lines);
    // One window per second the flood lasted, at most `PER_S` lines each.
    let windows = flood.as_secs() + 2;
    assert!(written <= PER_S * windows, "{written} lines in {flood:?}");
    for s in &summaries {
        assert!(s["fields"]["written"].as_u64().unwrap() <= PER_S, "{s}");
    }
    tig.stop();
}

/// An OTLP collector's trace service that keeps what it is sent.
#[derive(Clone, Default)]
struct Collector(Arc<Mutex<Vec<Span>>>);

#[tonic::async_trait]
impl TraceService for Collector {
    async fn export(
        &self,
        request: tonic::Request<ExportTraceServiceRequest>,
    ) -> Result<tonic::Response<ExportTraceServiceResponse>, tonic::Status> {
        let spans = request.into_inner().resource_spans.into_iter().flat_map(|r| r.scope_spans);
        self.0.lock().unwrap().extend(spans.flat_map(|s| s.spans));
        Ok(tonic::Response::new(ExportTraceServiceResponse { partial_success: None }))
    }
}

impl Collector {
    /// Waits until a span named `name` of trace `trace_id` has arrived.
    async fn span(&self, name: &str, trace_id: &[u8]) -> Span {
        let t = Instant::now();
        loop {
            let found =
                self.0.lock().unwrap().iter().find(|s| s.name == name && s.trace_id == trace_id).cloned();
            if let Some(span) = found {
                return span;
            }
            assert!(t.elapsed() < Duration::from_secs(30), "no span {name:?}: {:#?}", self.0.lock().unwrap());
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

fn bytes(hex: &str) -> Vec<u8> {
    (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_path_spans_are_exported_over_otlp_under_the_clients_trace() {
    let collector = Collector::default();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let endpoint = format!("http://{}", listener.local_addr().unwrap());
    let server = tonic::transport::Server::builder()
        .add_service(TraceServiceServer::new(collector.clone()))
        .serve_with_incoming(tonic::transport::server::TcpIncoming::from(listener));
    tokio::spawn(server);
    // The SDK's batch delay (default 5 s), shortened by its own variable.
    let tig = Tig::serve_with(
        &["--log-format", "json", "--addr", "127.0.0.1:0", "--otlp-endpoint", &endpoint],
        &[("OTEL_BSP_SCHEDULE_DELAY", "100")],
    );
    let mut c = connect(&tig.addr).await;
    create(&mut c, "m", corridor()).await;
    let planned = c.plan_path(traced(plan_request("m"))).await.unwrap();
    assert_eq!(trace_header(planned.metadata()), TRACE);
    let rpc = collector.span("rpc", &bytes(TRACE)).await;
    assert_eq!(rpc.parent_span_id, bytes(PARENT), "the client's span is the parent");
    let plan = collector.span("plan", &bytes(TRACE)).await;
    assert_eq!(plan.parent_span_id, rpc.span_id, "planning is inside the request's span");
    let method = rpc.attributes.iter().find(|a| a.key == "method").expect("method attribute");
    assert!(format!("{:?}", method.value).contains("/tig.v1.PlannerService/PlanPath"), "{method:?}");
    // Without a traceparent: a new trace, its id the one the header gives.
    let own = c.list_maps(pb::ListMapsRequest::default()).await.unwrap();
    let own = trace_header(own.metadata());
    assert_ne!(own, TRACE);
    let root = collector.span("rpc", &bytes(&own)).await;
    assert!(root.parent_span_id.is_empty(), "{root:?}");
    tig.stop();
}
