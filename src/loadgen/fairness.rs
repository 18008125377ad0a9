//! `tig loadgen --fairness`: whether one tenant flooding PlanPath slows
//! another tenant's plans. Tenant B sends distinct PlanPath queries at a
//! low, paced rate, first alone (its unloaded latency), then while tenant A
//! keeps many plans in flight (the same run, the same server). The figure is
//! B's p99 loaded over its p99 unloaded; issue 14 asks for at most 2.
//!
//! B's client runs on an OS thread with a runtime of its own, so the
//! flood's tasks do not delay B's sends or its clock readings. Each tenant
//! plans on a map it created, with its own token; every answer is checked
//! like the other phases' ([`super::plan_is_right`]).

use super::{moved_query, plan_is_right, plan_request, LoadgenError, Phase};
use crate::service::convert::pb_map_spec;
use crate::service::pb;
use crate::service::pb::planner_service_client::PlannerServiceClient;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_core::map::MapFile;
use tig_core::mapgen::{generate, Family};
use tonic::transport::{Channel, Endpoint};

/// What the fairness run does.
#[derive(Debug, Clone)]
pub struct Fairness {
    /// Tenant A's requests in flight during the loaded phase.
    pub flood_clients: usize,
    /// Tenant B's PlanPath per second (paced, one at a time).
    pub probe_per_s: f64,
    /// Seconds of each of B's phases.
    pub duration_s: f64,
    /// Bearer tokens of the flooding tenant (A) and the probing one (B).
    pub token_a: String,
    pub token_b: String,
}

/// B alone, B beside the flood, and the flood itself.
#[derive(Debug, Clone)]
pub struct FairnessResult {
    pub unloaded: Phase,
    pub loaded: Phase,
    pub flood: Phase,
    /// Tenant A's answers refused with RESOURCE_EXHAUSTED (a rate quota).
    pub flood_limited: usize,
}

impl FairnessResult {
    /// B's p99 beside the flood over its p99 alone.
    pub fn ratio(&self) -> f64 {
        self.loaded.percentile(0.99).as_secs_f64() / self.unloaded.percentile(0.99).as_secs_f64().max(1e-9)
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "unloaded": self.unloaded.json(), "loaded": self.loaded.json(), "flood": self.flood.json(),
            "flood_rate_limited": self.flood_limited, "p99_ratio": self.ratio(),
        })
    }
}

fn with_token<T>(token: &str, message: T) -> tonic::Request<T> {
    let mut r = tonic::Request::new(message);
    if let Ok(v) = format!("Bearer {token}").parse() {
        r.metadata_mut().insert("authorization", v);
    }
    r
}

/// Creates `map_id` from the first short-family map whose query has a path.
async fn tenant_map(
    client: &mut PlannerServiceClient<Channel>,
    token: &str,
    map_id: &str,
) -> Result<MapFile, LoadgenError> {
    for seed in 1..=20u64 {
        let mut file = generate(Family::Short, seed);
        let id = format!("{map_id}-{seed}");
        let spec = Some(pb_map_spec(&file.map));
        client
            .create_map(with_token(
                token,
                pb::CreateMapRequest { map_id: id.clone(), spec, ..Default::default() },
            ))
            .await?;
        let r = client
            .plan_path(with_token(token, plan_request(&id, &file.start, &file.goal)))
            .await?
            .into_inner();
        if plan_is_right((r.status, r.no_path.is_some(), &r.waypoints), &file.start, &file.goal, false) {
            file.map.name = id;
            return Ok(file);
        }
    }
    Err(LoadgenError::NoSolvableMap(Family::Short.name()))
}

/// One checked, distinct PlanPath of `token`'s tenant: `Ok(true)` right,
/// `Ok(false)` wrong, `Err` the status.
async fn plan_once(
    client: &mut PlannerServiceClient<Channel>,
    token: &str,
    file: &MapFile,
    i: u64,
) -> Result<bool, tonic::Status> {
    let (start, goal) = moved_query(file, i);
    let r =
        client.plan_path(with_token(token, plan_request(&file.map.name, &start, &goal))).await?.into_inner();
    Ok(plan_is_right((r.status, r.no_path.is_some(), &r.waypoints), &start, &goal, true))
}

/// B's paced probe for `duration`, on its own thread and runtime.
fn probe(
    endpoint: Endpoint,
    token: String,
    file: Arc<MapFile>,
    per_s: f64,
    duration: Duration,
    first: u64,
) -> std::thread::JoinHandle<Result<Phase, LoadgenError>> {
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| LoadgenError::Probe(e.to_string()))?;
        runtime.block_on(async move {
            let mut client = PlannerServiceClient::new(endpoint.connect().await?);
            let mut phase = Phase::named("B");
            let period = Duration::from_secs_f64(1.0 / per_s);
            let started = Instant::now();
            let mut next = started;
            let mut i = first;
            while started.elapsed() < duration {
                tokio::time::sleep_until(next.into()).await;
                next += period;
                let t = Instant::now();
                match plan_once(&mut client, &token, &file, i).await {
                    Ok(true) => phase.latencies.push(t.elapsed()),
                    _ => phase.errors += 1,
                }
                i += 1;
            }
            phase.elapsed = started.elapsed();
            phase.ok = phase.latencies.len();
            phase.latencies.sort();
            Ok(phase)
        })
    })
}

/// Runs the two phases against `endpoint`: B alone, then B beside A's
/// flood of `flood_clients` requests in flight over `connections`.
pub async fn run(
    endpoint: Endpoint,
    connections: usize,
    run_id: &str,
    f: &Fairness,
) -> Result<FairnessResult, LoadgenError> {
    let mut setup = PlannerServiceClient::new(endpoint.connect().await?);
    let map_a = Arc::new(tenant_map(&mut setup, &f.token_a, &format!("{run_id}-a")).await?);
    let map_b = Arc::new(tenant_map(&mut setup, &f.token_b, &format!("{run_id}-b")).await?);
    let duration = Duration::from_secs_f64(f.duration_s);
    let join = |h: std::thread::JoinHandle<Result<Phase, LoadgenError>>| {
        h.join().map_err(|_| LoadgenError::Probe("the probe thread panicked".into()))?
    };

    let mut unloaded =
        join(probe(endpoint.clone(), f.token_b.clone(), map_b.clone(), f.probe_per_s, duration, 0))?;
    unloaded.name = "B alone".into();

    let mut channels = Vec::new();
    for _ in 0..connections.max(1) {
        channels.push(endpoint.connect().await?);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let (next, limited) = (Arc::new(AtomicU64::new(1 << 32)), Arc::new(AtomicUsize::new(0)));
    let started = Instant::now();
    let mut tasks = Vec::new();
    for c in 0..f.flood_clients {
        let mut client = PlannerServiceClient::new(channels[c % channels.len()].clone());
        let (stop, next, limited, file, token) =
            (stop.clone(), next.clone(), limited.clone(), map_a.clone(), f.token_a.clone());
        tasks.push(tokio::spawn(async move {
            let (mut lat, mut errors) = (Vec::new(), 0usize);
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                match plan_once(&mut client, &token, &file, next.fetch_add(1, Ordering::Relaxed)).await {
                    Ok(true) => lat.push(t.elapsed()),
                    Err(s) if s.code() == tonic::Code::ResourceExhausted => {
                        limited.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => errors += 1,
                }
            }
            (lat, errors)
        }));
    }
    // The flood reaches its steady state before B measures.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let probe_b = probe(endpoint.clone(), f.token_b.clone(), map_b.clone(), f.probe_per_s, duration, 1 << 20);
    let mut loaded = tokio::task::spawn_blocking(move || join(probe_b))
        .await
        .map_err(|e| LoadgenError::Probe(e.to_string()))??;
    loaded.name = "B beside A's flood".into();
    stop.store(true, Ordering::Relaxed);
    let mut flood = Phase::named("A flood");
    for t in tasks {
        if let Ok((lat, errors)) = t.await {
            flood.latencies.extend(lat);
            flood.errors += errors;
        }
    }
    flood.elapsed = started.elapsed();
    flood.ok = flood.latencies.len();
    flood.latencies.sort();
    for (token, file) in [(&f.token_a, &map_a), (&f.token_b, &map_b)] {
        let req = pb::DeleteMapRequest { map_id: file.map.name.clone(), ..Default::default() };
        setup.delete_map(with_token(token, req)).await?;
    }
    Ok(FairnessResult { unloaded, loaded, flood, flood_limited: limited.load(Ordering::Relaxed) })
}
