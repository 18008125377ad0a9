//! The scenario of `tig loadgen`: load for a running `tig serve`. N concurrent clients send
//! back-to-back requests for a fixed time per phase: the health check (the
//! baseline), then PlanPath on a short and on a dense map, each twice: the
//! same query over and over (after the first answer, the server's plan cache
//! answers it) and distinct queries (start and goal moved by up to 25 m for
//! every request, so each one is planned). A fleet phase then measures how
//! long an obstacle update takes to reach a map watcher as a replanned
//! subpath, with many flights active on one map.
//!
//! Every answer is checked (a plan must be OK and run from the start to the
//! goal asked for, or be a NO_PATH answer for a moved query; each replan
//! must be the blocked flight's, on the new version), so a server that
//! answers fast but wrong fails the run instead of looking good.
//! Loops are bounded in time and count; point it only at your own server.

//!
//! This module is what the clients send, how each answer is checked and the
//! latency statistics; `cli/loadgen.rs` parses the flags, opens the
//! connections and prints.

pub mod fairness;

use crate::service::convert::{pb_map_spec, pb_point};
use crate::service::pb;
use crate::service::pb::planner_service_client::PlannerServiceClient;
use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_bench::stats::quantile;
use tig_core::geometry::Point;
use tig_core::map::MapFile;
use tig_core::mapgen::{generate, Family};
use tig_core::numeric::rng::SplitMix64;
use tonic::transport::Channel;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

/// A setup or fleet call that failed (the load phases count failures as
/// errors instead).
#[derive(Debug, thiserror::Error)]
pub enum LoadgenError {
    /// The server answered a setup or fleet call with an error.
    #[error(transparent)]
    Rpc(#[from] tonic::Status),
    /// None of the first generated maps of the family had a path.
    #[error("no solvable {0} map among seeds 1..=20")]
    NoSolvableMap(&'static str),
    /// A connection of the fairness run could not be opened.
    #[error(transparent)]
    Connect(#[from] tonic::transport::Error),
    /// The fairness run's probe thread failed.
    #[error("the probe: {0}")]
    Probe(String),
}

/// What to run: clients per phase, seconds per phase, the fleet's size.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Concurrent clients (requests in flight) per phase, at least 1.
    pub clients: usize,
    /// Seconds per phase, in (0, 600].
    pub duration_s: f64,
    /// Active flights on the fleet map, at least 1.
    pub flights: usize,
    /// Obstacle updates in the fleet phase (each waits for its replan).
    pub updates: usize,
}

/// Latencies of one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    pub name: Cow<'static, str>,
    pub ok: usize,
    pub errors: usize,
    /// Answers the server marked as served from its plan cache.
    pub cached: usize,
    pub elapsed: Duration,
    /// Sorted, ascending.
    pub latencies: Vec<Duration>,
}

impl Phase {
    pub fn named(name: impl Into<Cow<'static, str>>) -> Phase {
        Phase {
            name: name.into(),
            ok: 0,
            errors: 0,
            cached: 0,
            elapsed: Duration::ZERO,
            latencies: Vec::new(),
        }
    }

    /// The `p`-quantile (0 to 1) of the latencies; zero when there are none.
    pub fn percentile(&self, p: f64) -> Duration {
        quantile(&self.latencies, p).unwrap_or(Duration::ZERO)
    }

    /// Right answers per second.
    pub fn throughput(&self) -> f64 {
        self.ok as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// The phase in the `--json` summary.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "phase": self.name, "ok": self.ok, "errors": self.errors, "cached": self.cached,
            "throughput_per_s": self.throughput(),
            "p50_us": self.percentile(0.5).as_micros() as u64,
            "p99_us": self.percentile(0.99).as_micros() as u64,
            "max_us": self.latencies.last().map_or(0, |d| d.as_micros() as u64),
        })
    }
}

/// Runs `clients` loops of `call` for `duration`; `call` returns `None` for
/// a wrong answer or an error, else whether the answer came from a cache.
async fn closed_loop<F, Fut>(name: Cow<'static, str>, clients: usize, duration: Duration, call: F) -> Phase
where
    F: Fn(usize) -> Fut + Send + Sync + 'static,
    Fut: std::future::Future<Output = Option<bool>> + Send,
{
    let call = Arc::new(call);
    let stop = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let mut tasks = Vec::with_capacity(clients);
    for c in 0..clients {
        let (call, stop) = (call.clone(), stop.clone());
        tasks.push(tokio::spawn(async move {
            let (mut lat, mut errors, mut cached) = (Vec::new(), 0usize, 0usize);
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                match call(c).await {
                    Some(hit) => {
                        lat.push(t.elapsed());
                        cached += usize::from(hit);
                    }
                    None => errors += 1,
                }
            }
            (lat, errors, cached)
        }));
    }
    tokio::time::sleep(duration).await;
    stop.store(true, Ordering::Relaxed);
    let mut phase = Phase::named(name);
    for t in tasks {
        if let Ok((lat, errors, cached)) = t.await {
            phase.latencies.extend(lat);
            phase.errors += errors;
            phase.cached += cached;
        }
    }
    phase.elapsed = started.elapsed();
    phase.ok = phase.latencies.len();
    phase.latencies.sort();
    phase
}

fn plan_request(map_id: &str, start: &Point, goal: &Point) -> pb::PlanPathRequest {
    pb::PlanPathRequest {
        target: Some(pb::plan_path_request::Target::MapId(map_id.to_string())),
        start: Some(pb_point(start)),
        goal: Some(pb_point(goal)),
        ..Default::default()
    }
}

/// A right answer: OK, from `start` to `goal`; or, when `may_be_unreachable`,
/// NO_PATH with its reason.
pub fn plan_is_right(
    (status, has_reason, waypoints): (i32, bool, &[pb::Point]),
    start: &Point,
    goal: &Point,
    may_be_unreachable: bool,
) -> bool {
    let is = |p: Option<&pb::Point>, q: &Point| p.is_some_and(|p| p.x == q.x && p.y == q.y);
    (status == pb::PlanStatus::Ok as i32 && is(waypoints.first(), start) && is(waypoints.last(), goal))
        || (may_be_unreachable && status == pb::PlanStatus::NoPath as i32 && has_reason)
}

/// The fields of a PlanPath answer that the load phases check. Decoding
/// into this skips the smoothed path and the metrics in one step each, so
/// the load generator, which shares the machine with the server, spends its
/// CPU on requests rather than on decoding answers it does not look at.
#[derive(Clone, PartialEq, prost::Message)]
struct PlanCheck {
    #[prost(enumeration = "pb::PlanStatus", tag = "1")]
    status: i32,
    #[prost(message, optional, tag = "2")]
    no_path: Option<pb::NoPath>,
    #[prost(message, repeated, tag = "6")]
    waypoints: Vec<pb::Point>,
    #[prost(bool, tag = "13")]
    cached: bool,
}

impl PlanCheck {
    fn is_right(&self, start: &Point, goal: &Point, may_be_unreachable: bool) -> bool {
        plan_is_right((self.status, self.no_path.is_some(), &self.waypoints), start, goal, may_be_unreachable)
    }
}

/// PlanPath, decoding the answer as a [`PlanCheck`].
async fn plan_checked(
    grpc: &mut tonic::client::Grpc<Channel>,
    request: pb::PlanPathRequest,
) -> Result<PlanCheck, tonic::Status> {
    grpc.ready().await.map_err(|e| tonic::Status::unavailable(e.to_string()))?;
    let codec = tonic_prost::ProstCodec::<pb::PlanPathRequest, PlanCheck>::default();
    let path = tonic::codegen::http::uri::PathAndQuery::from_static("/tig.v1.PlannerService/PlanPath");
    Ok(grpc.unary(tonic::Request::new(request), path, codec).await?.into_inner())
}

/// Radius of the square the distinct queries move start and goal within,
/// metres: routes as long as the map's own query, never the same twice.
pub const MOVE_M: f64 = 25.0;

/// The `i`-th distinct query on `file`: its start and goal moved by up to
/// [`MOVE_M`] in x and y, redrawn until both are valid endpoints.
pub fn moved_query(file: &MapFile, i: u64) -> (Point, Point) {
    let mut rng = SplitMix64::new(i.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x7f4a_7c15);
    let mut moved = |p: &Point, which: &'static str| {
        for _ in 0..100 {
            let q = Point::new(p.x + rng.range(-MOVE_M, MOVE_M), p.y + rng.range(-MOVE_M, MOVE_M));
            if file.map.validate_endpoint(which, &q).is_ok() {
                return q;
            }
        }
        *p
    };
    (moved(&file.start, "start"), moved(&file.goal, "goal"))
}

/// A generated map of `family` whose query has a path (seeds tried in order).
async fn solvable_map(
    client: &mut PlannerServiceClient<Channel>,
    family: Family,
    id: &str,
) -> Result<MapFile, LoadgenError> {
    for seed in 1..=20u64 {
        let file = generate(family, seed);
        let map_id = format!("{id}-{seed}");
        client
            .create_map(pb::CreateMapRequest {
                map_id: map_id.clone(),
                spec: Some(pb_map_spec(&file.map)),
                ..Default::default()
            })
            .await?;
        let r = client.plan_path(plan_request(&map_id, &file.start, &file.goal)).await?.into_inner();
        if plan_is_right((r.status, r.no_path.is_some(), &r.waypoints), &file.start, &file.goal, false) {
            let mut file = file;
            file.map.name = map_id;
            return Ok(file);
        }
    }
    Err(LoadgenError::NoSolvableMap(family.name()))
}

/// The fleet phase: `n` flights on parallel lanes; each update moves one
/// probe obstacle onto one lane and waits for that flight's replan at a map
/// watcher.
async fn fleet_phase(
    mut client: PlannerServiceClient<Channel>,
    run_id: &str,
    n: usize,
    updates: usize,
) -> Result<(Phase, Phase), LoadgenError> {
    let lane_m = 10.0;
    let height = lane_m * (n as f64 + 1.0);
    let map_id = format!("{run_id}-fleet");
    let probe = |x: f64, y: f64| pb::Obstacle {
        id: Some(pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Name("probe".into())) }),
        x,
        y,
        a: 2.0,
        b: 2.0,
        theta: 0.0,
    };
    let spec = pb::MapSpec {
        name: map_id.clone(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 1000.0, ymax: height }),
        safety_margin: 1.0,
        // The probe starts in a corner no lane passes.
        obstacles: vec![probe(5.0, 5.0)],
        ..Default::default()
    };
    client
        .create_map(pb::CreateMapRequest { map_id: map_id.clone(), spec: Some(spec), ..Default::default() })
        .await?;
    let lane_y = |i: usize| lane_m * (i as f64 + 1.0);
    for i in 0..n {
        client
            .start_flight(pb::StartFlightRequest {
                map_id: map_id.clone(),
                flight_id: format!("{run_id}-f{i}"),
                start: Some(pb::Point { x: 20.0, y: lane_y(i) }),
                goal: Some(pb::Point { x: 980.0, y: lane_y(i) }),
                ..Default::default()
            })
            .await?;
    }
    let mut stream =
        client.watch_map(pb::WatchMapRequest { map_id: map_id.clone(), after_seq: None }).await?.into_inner();
    // The snapshots first.
    for _ in 0..n {
        stream.message().await?;
    }
    let mut rpc = Phase::named("UpdateObstacles rpc");
    let mut replan = Phase::named("update -> watcher replan");
    let started = Instant::now();
    for k in 0..updates {
        let lane = (k * 37) % n;
        let flight_id = format!("{run_id}-f{lane}");
        // Along the lane, away from the start, goal and earlier detours.
        let x = 100.0 + ((k / n) as f64 * 61.0) % 780.0;
        let t = Instant::now();
        let r = client
            .update_obstacles(pb::UpdateObstaclesRequest {
                map_id: map_id.clone(),
                changes: vec![pb::ObstacleChange {
                    change: Some(pb::obstacle_change::Change::Update(probe(x, lane_y(lane)))),
                }],
                ..Default::default()
            })
            .await?
            .into_inner();
        rpc.latencies.push(t.elapsed());
        let wait = tokio::time::timeout(Duration::from_secs(5), async {
            while let Some(ev) = stream.message().await? {
                if ev.flight_id == flight_id
                    && ev.kind == pb::EventKind::Replanned as i32
                    && ev.map_version == r.version
                    && !ev.subpath.is_empty()
                {
                    return Ok::<bool, tonic::Status>(true);
                }
            }
            Ok(false)
        })
        .await;
        match wait {
            Ok(Ok(true)) => replan.latencies.push(t.elapsed()),
            _ => replan.errors += 1,
        }
    }
    rpc.elapsed = started.elapsed();
    replan.elapsed = rpc.elapsed;
    for p in [&mut rpc, &mut replan] {
        p.ok = p.latencies.len();
        p.latencies.sort();
    }
    client.delete_map(pb::DeleteMapRequest { map_id, expected_version: None, ..Default::default() }).await?;
    Ok((rpc, replan))
}

/// Runs every phase on `channels` (at least one; the clients share them
/// round robin), naming its maps and flights after `run_id`, and deletes its
/// maps at the end. The phases in order: health, four PlanPath phases, the
/// fleet's update RPC and update-to-replan latency.
pub async fn run(
    channels: Vec<Channel>,
    run_id: &str,
    scenario: &Scenario,
) -> Result<Vec<Phase>, LoadgenError> {
    let duration = Duration::from_secs_f64(scenario.duration_s);
    let mut setup = PlannerServiceClient::new(channels[0].clone());
    let short = Arc::new(solvable_map(&mut setup, Family::Short, &format!("{run_id}-short")).await?);
    let dense = Arc::new(solvable_map(&mut setup, Family::Dense, &format!("{run_id}-dense")).await?);
    let channels = Arc::new(channels);
    let mut phases = Vec::new();

    let ch = channels.clone();
    phases.push(
        closed_loop("health Check".into(), scenario.clients, duration, move |c| {
            let mut client = HealthClient::new(ch[c % ch.len()].clone());
            async move {
                let r = client.check(HealthCheckRequest { service: String::new() }).await;
                r.is_ok_and(|r| r.into_inner().status == 1).then_some(false)
            }
        })
        .await,
    );
    let plans = [
        ("PlanPath short, repeated", short.clone(), false),
        ("PlanPath short, distinct", short.clone(), true),
        ("PlanPath dense, repeated", dense.clone(), false),
        ("PlanPath dense, distinct", dense.clone(), true),
    ];
    for (name, file, distinct) in plans {
        let ch = channels.clone();
        let next = Arc::new(AtomicU64::new(0));
        phases.push(
            closed_loop(name.into(), scenario.clients, duration, move |c| {
                let mut client = tonic::client::Grpc::new(ch[c % ch.len()].clone());
                let file = file.clone();
                let (start, goal) = if distinct {
                    moved_query(&file, next.fetch_add(1, Ordering::Relaxed))
                } else {
                    (file.start, file.goal)
                };
                async move {
                    let r =
                        plan_checked(&mut client, plan_request(&file.map.name, &start, &goal)).await.ok()?;
                    r.is_right(&start, &goal, distinct).then_some(r.cached)
                }
            })
            .await,
        );
    }
    let (rpc, replan) = fleet_phase(setup.clone(), run_id, scenario.flights, scenario.updates).await?;
    phases.push(rpc);
    phases.push(replan);
    delete_maps(&mut setup, [&short.map.name, &dense.map.name]).await?;

    Ok(phases)
}

/// Deletes the maps a run made.
async fn delete_maps<'a>(
    client: &mut PlannerServiceClient<Channel>,
    ids: impl IntoIterator<Item = &'a String>,
) -> Result<(), LoadgenError> {
    for id in ids {
        client
            .delete_map(pb::DeleteMapRequest {
                map_id: id.clone(),
                expected_version: None,
                ..Default::default()
            })
            .await?;
    }
    Ok(())
}

/// Obstacles on each writer's map in [`writers`] (the size of the scene an
/// update rebuilds).
pub const WRITER_MAP_OBSTACLES: usize = 100;

/// The writers mode (`tig loadgen --writers 1,8,64`): for each count `n`, a
/// phase of `n` clients each sending UpdateObstacles back to back to a map
/// of its own (one obstacle moved per update, with the expected version, so
/// every answer must be the next version: a lost or doubled update fails
/// the run). Writers of different maps never wait for each other in the
/// service; what they share is the store's commit path.
pub async fn writers(
    channels: Vec<Channel>,
    run_id: &str,
    counts: &[usize],
    duration_s: f64,
) -> Result<Vec<Phase>, LoadgenError> {
    let duration = Duration::from_secs_f64(duration_s);
    let mut setup = PlannerServiceClient::new(channels[0].clone());
    let channels = Arc::new(channels);
    let circle = |id: i64, x: f64, y: f64| pb::Obstacle {
        id: Some(pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Num(id)) }),
        x,
        y,
        a: 3.0,
        b: 3.0,
        theta: 0.0,
    };
    let mut phases = Vec::new();
    for &n in counts {
        let ids: Arc<Vec<String>> = Arc::new((0..n).map(|c| format!("{run_id}-w{n}-{c}")).collect());
        for id in ids.iter() {
            let obstacles = (0..WRITER_MAP_OBSTACLES as i64)
                .map(|i| circle(i, 20.0 + 40.0 * (i % 10) as f64, 20.0 + 40.0 * (i / 10) as f64))
                .collect();
            let spec = pb::MapSpec {
                name: id.clone(),
                bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 400.0, ymax: 400.0 }),
                safety_margin: 1.0,
                obstacles,
                ..Default::default()
            };
            setup
                .create_map(pb::CreateMapRequest {
                    map_id: id.clone(),
                    spec: Some(spec),
                    ..Default::default()
                })
                .await?;
        }
        let versions: Arc<Vec<AtomicU64>> = Arc::new((0..n).map(|_| AtomicU64::new(1)).collect());
        let name = format!("UpdateObstacles, {n} writers").into();
        let (ch, map_ids) = (channels.clone(), ids.clone());
        phases.push(
            closed_loop(name, n, duration, move |c| {
                let mut client = PlannerServiceClient::new(ch[c % ch.len()].clone());
                let (map_id, versions) = (map_ids[c].clone(), versions.clone());
                async move {
                    let at = versions[c].load(Ordering::Relaxed);
                    // Obstacle 0 steps along the map's empty bottom row.
                    let moved = circle(0, 10.0 + (at % 30) as f64 * 12.0, 5.0);
                    let r = client
                        .update_obstacles(pb::UpdateObstaclesRequest {
                            map_id,
                            expected_version: Some(at),
                            changes: vec![pb::ObstacleChange {
                                change: Some(pb::obstacle_change::Change::Update(moved)),
                            }],
                            ..Default::default()
                        })
                        .await
                        .ok()?;
                    let version = r.into_inner().version;
                    versions[c].store(version, Ordering::Relaxed);
                    (version == at + 1).then_some(false)
                }
            })
            .await,
        );
        delete_maps(&mut setup, ids.iter()).await?;
    }
    Ok(phases)
}

/// The `--json` summary: the scenario and every phase.
pub fn summary_json(scenario: &Scenario, connections: usize, phases: &[Phase]) -> serde_json::Value {
    let all: Vec<_> = phases.iter().map(Phase::json).collect();
    serde_json::json!({"clients": scenario.clients, "connections": connections,
        "duration_s": scenario.duration_s, "flights": scenario.flights, "phases": all})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phase(latencies_ms: &[u64], elapsed_s: u64) -> Phase {
        let mut p = Phase::named("test");
        p.latencies = latencies_ms.iter().map(|&ms| Duration::from_millis(ms)).collect();
        p.ok = p.latencies.len();
        p.elapsed = Duration::from_secs(elapsed_s);
        p
    }

    #[test]
    fn percentiles_take_the_nearest_rank_of_the_sorted_latencies() {
        let p = phase(&(1..=100).collect::<Vec<_>>(), 4);
        assert_eq!(p.percentile(0.5), Duration::from_millis(51));
        assert_eq!(p.percentile(0.99), Duration::from_millis(99));
        assert_eq!(p.percentile(1.0), Duration::from_millis(100));
        assert_eq!(p.throughput(), 25.0);
        let json = p.json();
        assert_eq!(json["p50_us"], 51_000);
        assert_eq!(json["p99_us"], 99_000);
        assert_eq!(json["max_us"], 100_000);
        let empty = phase(&[], 1);
        assert_eq!(empty.percentile(0.99), Duration::ZERO);
        assert_eq!(empty.json()["max_us"], 0);
    }

    #[test]
    fn a_plan_is_right_only_from_the_start_to_the_goal_or_as_an_allowed_no_path() {
        let (start, goal) = (Point::new(1.0, 2.0), Point::new(3.0, 4.0));
        let path = [pb_point(&start), pb::Point { x: 2.0, y: 2.0 }, pb_point(&goal)];
        let ok = pb::PlanStatus::Ok as i32;
        let no_path = pb::PlanStatus::NoPath as i32;
        assert!(plan_is_right((ok, false, &path), &start, &goal, false));
        assert!(!plan_is_right((ok, false, &path[..2]), &start, &goal, false));
        assert!(!plan_is_right((ok, false, &path), &goal, &start, false));
        assert!(!plan_is_right((no_path, true, &[]), &start, &goal, false));
        assert!(plan_is_right((no_path, true, &[]), &start, &goal, true));
        assert!(!plan_is_right((no_path, false, &[]), &start, &goal, true));
    }

    #[test]
    fn moved_queries_are_valid_distinct_and_within_the_move_radius() {
        let file = generate(Family::Short, 1);
        let queries: Vec<_> = (0..20).map(|i| moved_query(&file, i)).collect();
        assert_eq!(queries[3], moved_query(&file, 3), "the i-th query is the same every run");
        for (s, g) in &queries {
            assert!(file.map.validate_endpoint("start", s).is_ok());
            assert!(file.map.validate_endpoint("goal", g).is_ok());
            assert!((s.x - file.start.x).abs() <= MOVE_M && (g.y - file.goal.y).abs() <= MOVE_M);
        }
        assert_ne!(queries[0], queries[1]);
    }
}
