//! Acknowledged = durable, against the real binary: a client writes
//! continuously (maps, obstacle batches, flights, progress reports, ends,
//! deletions) to `tig serve --store redb`, the test SIGKILLs the server at a
//! random moment, restarts it on the same data directory and checks that
//! every acknowledged write is there, that the one write in flight at the
//! kill is there whole or not at all (no half batch), that each map's
//! retained versions are contiguous and hold exactly the obstacles the
//! client wrote, and that every flight is back with its last reported
//! position and a clear path. Every write carries a `request_id`, and the
//! write in flight at the kill is retried with it after the restart: the
//! retry succeeds and the write is then there exactly once, whether it had
//! committed before the kill (its answer lost: the retry gets the answer
//! recorded with the commit) or not (the retry applies it). 20 kills by
//! default; `TIG_CRASH_KILLS=N` for a longer run.

use crate::durable::TempDir;
use crate::support::*;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tig_core::numeric::rng::SplitMix64;
use tig_planner::service::pb;
use tonic::Code;

const MAX_VERSIONS: u64 = 4;

pub(crate) struct Tig {
    pub(crate) child: Child,
    pub(crate) addr: String,
}

pub(crate) fn start(dir: &std::path::Path) -> Tig {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tig"))
        .args(["serve", "--store", "redb", "--addr", "127.0.0.1:0", "--log-format", "json"])
        .arg("--data-dir")
        .arg(dir)
        .args(["--max-versions", &MAX_VERSIONS.to_string()])
        // These tests fill a store, not a tenant's quota.
        .args(["--quota-maps", "0", "--quota-flights", "0", "--quota-plans-per-s", "0"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tig serve starts");
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("the server logs its address").unwrap();
        if let Some(i) = line.find("\"addr\":\"") {
            let rest = &line[i + 8..];
            break rest[..rest.find('"').unwrap()].to_string();
        }
    };
    // Keep draining its log so the server never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines.by_ref() {});
    Tig { child, addr: format!("http://{addr}") }
}

pub(crate) async fn connect(addr: &str) -> Client {
    let t = Instant::now();
    loop {
        if let Ok(ch) = tonic::transport::Endpoint::from_shared(addr.to_string()).unwrap().connect().await {
            let mut c = pb::planner_service_client::PlannerServiceClient::new(ch);
            // The store opens before the first answer.
            if c.list_maps(pb::ListMapsRequest::default()).await.is_ok() {
                return c;
            }
        }
        assert!(t.elapsed() < Duration::from_secs(20), "the restarted server did not answer within 20 s");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// What the client knows was acknowledged, and the one write that may or
/// may not have happened.
#[derive(Default, Clone)]
struct Model {
    /// Map id -> obstacle ids by version (index 0 is version 1).
    maps: BTreeMap<String, Vec<BTreeSet<i64>>>,
    /// Flight id -> (map id, last acknowledged x).
    flights: BTreeMap<String, (String, f64)>,
}

enum Op {
    CreateMap(String),
    Update { map: String, add: Vec<i64> },
    Start { map: String, flight: String },
    Report { flight: String, x: f64 },
    End(String),
    Delete(String),
}

impl Model {
    fn apply(&mut self, op: &Op) {
        match op {
            Op::CreateMap(id) => {
                self.maps.insert(id.clone(), vec![BTreeSet::from([1])]);
            }
            Op::Update { map, add } => {
                let v = self.maps.get_mut(map).unwrap();
                let mut next = v.last().unwrap().clone();
                next.extend(add);
                v.push(next);
            }
            Op::Start { map, flight } => {
                self.flights.insert(flight.clone(), (map.clone(), 10.0));
            }
            Op::Report { flight, x } => self.flights.get_mut(flight).unwrap().1 = *x,
            Op::End(id) => {
                self.flights.remove(id);
            }
            Op::Delete(id) => {
                self.maps.remove(id);
                self.flights.retain(|_, (m, _)| m != id);
            }
        }
    }
}

/// The next write, chosen from what exists.
fn next_op(model: &Model, rng: &mut SplitMix64, n: &mut u64) -> Op {
    *n += 1;
    let pick = |rng: &mut SplitMix64, len: usize| (rng.next_u64() % len as u64) as usize;
    let r = rng.next_u64() % 100;
    let maps: Vec<&String> = model.maps.keys().collect();
    let flights: Vec<&String> = model.flights.keys().collect();
    if maps.is_empty() || (r < 8 && maps.len() < 6) {
        return Op::CreateMap(format!("m{n}"));
    }
    if r < 45 {
        let map = maps[pick(rng, maps.len())].clone();
        return Op::Update { map, add: vec![(*n * 10) as i64, (*n * 10 + 1) as i64, (*n * 10 + 2) as i64] };
    }
    if r < 60 && flights.len() < 8 {
        return Op::Start { map: maps[pick(rng, maps.len())].clone(), flight: format!("f{n}") };
    }
    if r < 90 && !flights.is_empty() {
        let f = flights[pick(rng, flights.len())].clone();
        let x = (model.flights[&f].1 + 5.0).min(380.0);
        return Op::Report { flight: f, x };
    }
    if r < 95 && !flights.is_empty() {
        return Op::End(flights[pick(rng, flights.len())].clone());
    }
    if maps.len() > 2 {
        return Op::Delete(maps[pick(rng, maps.len())].clone());
    }
    Op::CreateMap(format!("m{n}"))
}

/// Sends `op` with request id `rid`.
async fn send(c: &mut Client, model: &Model, op: &Op, rid: &str) -> Result<(), tonic::Status> {
    let request_id = rid.to_string();
    match op {
        Op::CreateMap(id) => {
            c.create_map(pb::CreateMapRequest { map_id: id.clone(), spec: Some(corridor()), request_id })
                .await?;
        }
        Op::Update { map, add: ids } => {
            let version = model.maps[map].len() as u64;
            // A batch of three obstacles in the top lane, clear of the flights.
            let changes =
                ids.iter().map(|&i| add(circle(num(i), 20.0 + (i % 360) as f64, 175.0, 3.0))).collect();
            c.update_obstacles(pb::UpdateObstaclesRequest {
                map_id: map.clone(),
                expected_version: Some(version),
                changes,
                request_id,
            })
            .await?;
        }
        Op::Start { map, flight } => {
            c.start_flight(pb::StartFlightRequest {
                map_id: map.clone(),
                flight_id: flight.clone(),
                start: Some(p(10.0, 20.0)),
                goal: Some(p(390.0, 20.0)),
                request_id,
                ..Default::default()
            })
            .await?;
        }
        Op::Report { flight, x } => {
            c.report_progress(pb::ReportProgressRequest {
                flight_id: flight.clone(),
                position: Some(p(*x, 20.0)),
                sensed: vec![],
                request_id,
            })
            .await?;
        }
        Op::End(id) => {
            c.end_flight(pb::EndFlightRequest { flight_id: id.clone(), request_id }).await?;
        }
        Op::Delete(id) => {
            c.delete_map(pb::DeleteMapRequest { map_id: id.clone(), expected_version: None, request_id })
                .await?;
        }
    }
    Ok(())
}

fn ids(m: &pb::Map) -> BTreeSet<i64> {
    m.spec
        .as_ref()
        .unwrap()
        .obstacles
        .iter()
        .map(|o| match o.id.as_ref().unwrap().kind.as_ref().unwrap() {
            pb::obstacle_id::Kind::Num(n) => *n,
            pb::obstacle_id::Kind::Name(_) => panic!("only numbered obstacles are written"),
        })
        .collect()
}

/// Whether the server holds exactly `model`.
async fn matches(c: &mut Client, model: &Model) -> Result<(), String> {
    let listed = c.list_maps(pb::ListMapsRequest { page_size: 1000, ..Default::default() }).await.unwrap();
    let listed: BTreeSet<String> = listed.into_inner().maps.into_iter().map(|m| m.map_id).collect();
    let want: BTreeSet<String> = model.maps.keys().cloned().collect();
    if listed != want {
        return Err(format!("maps {listed:?}, acknowledged {want:?}"));
    }
    for (id, versions) in &model.maps {
        let latest = versions.len() as u64;
        let first = latest.saturating_sub(MAX_VERSIONS - 1).max(1);
        for v in first..=latest {
            let m = c.get_map(pb::GetMapRequest { map_id: id.clone(), version: v }).await;
            let m = m.map_err(|e| format!("map {id} version {v} of {latest}: {}", e.message()))?.into_inner();
            if ids(&m) != versions[v as usize - 1] {
                return Err(format!(
                    "map {id} version {v}: obstacles {:?}, written {:?}",
                    ids(&m),
                    versions[v as usize - 1]
                ));
            }
        }
        let newer = c.get_map(pb::GetMapRequest { map_id: id.clone(), version: latest + 1 }).await;
        if newer.is_ok() {
            return Err(format!("map {id} has a version {} never acknowledged", latest + 1));
        }
    }
    let all = c.list_flights(pb::ListFlightsRequest { page_size: 1000, ..Default::default() }).await.unwrap();
    let all: BTreeMap<String, pb::Flight> =
        all.into_inner().flights.into_iter().map(|f| (f.flight_id.clone(), f)).collect();
    let want: BTreeSet<&String> = model.flights.keys().collect();
    if all.keys().collect::<BTreeSet<_>>() != want {
        return Err(format!("flights {:?}, acknowledged {want:?}", all.keys().collect::<Vec<_>>()));
    }
    for (id, (map, x)) in &model.flights {
        let f = &all[id];
        let pos = f.position.unwrap();
        if f.map_id != *map || (pos.x - x).abs() > 1e-9 {
            return Err(format!("flight {id}: on {} at x {}, acknowledged {map} at x {x}", f.map_id, pos.x));
        }
    }
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_acknowledged_write_survives_sigkill() {
    let kills: u32 = std::env::var("TIG_CRASH_KILLS").ok().and_then(|v| v.parse().ok()).unwrap_or(20);
    let dir = TempDir::new("crash");
    let mut rng = SplitMix64::new(0x5eed_c4a5);
    let mut model = Model::default();
    let mut n = 0;
    let (mut acked_total, mut pending_seen, mut retried) = (0, 0, 0);
    for round in 0..kills {
        let mut tig = start(&dir.0);
        let mut c = connect(&tig.addr).await;
        if let Err(e) = matches(&mut c, &model).await {
            panic!("round {round}, after a restart: {e}");
        }
        check_flights_clear(&mut c, &model).await;
        // Write until the kill, which comes 30 to 250 ms into the round.
        let kill_after = Duration::from_millis(30 + rng.next_u64() % 220);
        let t = Instant::now();
        let pending = loop {
            let op = next_op(&model, &mut rng, &mut n);
            let rid = format!("w{n}");
            if t.elapsed() >= kill_after {
                // Kill while this write is on its way.
                let mut c2 = c.clone();
                let m2 = model.clone();
                let send_task = tokio::spawn(async move {
                    let op = op;
                    let r = send(&mut c2, &m2, &op, &rid).await;
                    (op, rid, r)
                });
                tokio::time::sleep(Duration::from_micros(rng.next_u64() % 3000)).await;
                tig.child.kill().unwrap();
                let _ = tig.child.wait();
                let (op, rid, r) = send_task.await.unwrap();
                match r {
                    Ok(()) => {
                        model.apply(&op);
                        acked_total += 1;
                        break None;
                    }
                    Err(_) => break Some((op, rid)),
                }
            }
            match send(&mut c, &model, &op, &rid).await {
                Ok(()) => {
                    model.apply(&op);
                    acked_total += 1;
                }
                Err(e) if e.code() == Code::ResourceExhausted || e.code() == Code::FailedPrecondition => {}
                Err(e) => panic!("round {round}: {e:?}"),
            }
        };
        // The write that got no answer happened whole or not at all, and
        // its retry under the same id makes it happen exactly once.
        if let Some((op, rid)) = pending {
            let tig = start(&dir.0);
            let mut c = connect(&tig.addr).await;
            let mut after = model.clone();
            after.apply(&op);
            let applied = match (matches(&mut c, &model).await, matches(&mut c, &after).await) {
                (Ok(()), _) => false,
                (_, Ok(())) => true,
                (Err(a), Err(b)) => {
                    panic!("round {round}: neither before ({a}) nor after ({b}) the unanswered write")
                }
            };
            pending_seen += usize::from(applied);
            match send(&mut c, &model, &op, &rid).await {
                Ok(()) => {
                    model = after;
                    retried += 1;
                }
                // Refused as any first attempt may be (a limit): only a
                // write that had not been applied. An applied one must get
                // its answer, not an error.
                Err(e)
                    if !applied
                        && (e.code() == Code::ResourceExhausted || e.code() == Code::FailedPrecondition) => {}
                Err(e) => panic!(
                    "round {round}: the retry of the unanswered write (applied: {applied}) failed: {e:?}"
                ),
            }
            if let Err(e) = matches(&mut c, &model).await {
                panic!("round {round}, after the retry: {e}");
            }
            let mut tig = tig;
            tig.child.kill().unwrap();
            let _ = tig.child.wait();
        }
    }
    let mut tig = start(&dir.0);
    let mut c = connect(&tig.addr).await;
    matches(&mut c, &model).await.unwrap();
    check_flights_clear(&mut c, &model).await;
    eprintln!(
        "{kills} kills, {acked_total} acknowledged writes, {pending_seen} unanswered writes found applied, \
         {retried} retried under their id"
    );
    assert!(acked_total > kills as usize, "the client wrote between the kills");
    tig.child.kill().unwrap();
    let _ = tig.child.wait();
}

/// Every restored flight flies a path that is clear on its map's latest
/// version (replanning resumed after the restart).
async fn check_flights_clear(c: &mut Client, model: &Model) {
    for id in model.flights.keys() {
        let f = c.get_flight(pb::GetFlightRequest { flight_id: id.clone() }).await.unwrap().into_inner();
        let m =
            c.get_map(pb::GetMapRequest { map_id: f.map_id.clone(), version: 0 }).await.unwrap().into_inner();
        let scene = scene_at(c, &f.map_id, m.version).await;
        let path = core_points(&f.flyable_path);
        assert!(
            tig_core::verify::verify_polyline(&scene, &path).is_ok(),
            "flight {id}: its path is not clear on map {} version {}",
            f.map_id,
            m.version
        );
    }
}
