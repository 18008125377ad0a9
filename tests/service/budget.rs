//! A deadline stops the work: after PlanPath calls on a pathological map
//! were answered DEADLINE_EXCEEDED, their planning slots are free again at
//! once (a trivial plan sent right after succeeds) and the server burns no
//! more CPU on them; nor on a StartFlight whose caller gave up.
//!
//! The server runs on a runtime of its own whose threads (the async workers
//! and the blocking pool the plans run on) carry one name, so the CPU time
//! measured is the server's alone, not that of the tests running beside it
//! in this process.

use std::time::{Duration, Instant};
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;

use crate::support::{code, config, corridor, create, num, p, plan_on, Server};

/// The name of the server's threads (at most 15 bytes: the kernel's limit).
const SERVER_THREADS: &str = "tig-budget-srv";

/// CPU seconds (user + system) used so far by this process's threads named
/// [`SERVER_THREADS`], from `/proc/self/task/*/stat` (in clock ticks of
/// 1/100 s, Linux's fixed `USER_HZ`).
fn server_cpu_s() -> f64 {
    let mut ticks = 0u64;
    for task in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if comm.trim_end() != SERVER_THREADS {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else { continue };
        // The fields after the parenthesised name: state is the 3rd field of
        // the line, utime and stime the 14th and 15th.
        let rest = &stat[stat.rfind(')').unwrap() + 2..];
        let fields: Vec<&str> = rest.split_whitespace().collect();
        ticks += fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap();
    }
    ticks as f64 / 100.0
}

/// A 1 km square with `n` walls 2 m thick and 300-600 m long at seeded
/// positions and angles in its middle: every query meets dozens of them, and
/// the proof that start and goal are not walled apart examines hundreds of
/// thousands of cells among them. Start and goal sit in free corners.
fn tangle(n: usize) -> pb::MapSpec {
    let mut rng = tig_core::numeric::rng::SplitMix64::new(11);
    let obstacles = (0..n)
        .map(|i| pb::Obstacle {
            id: Some(num(i as i64)),
            x: rng.range(200.0, 800.0),
            y: rng.range(200.0, 800.0),
            a: rng.range(150.0, 300.0),
            b: 1.0,
            theta: rng.range(0.0, std::f64::consts::PI),
        })
        .collect();
    pb::MapSpec {
        name: "tangle".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 1000.0, ymax: 1000.0 }),
        safety_margin: 1.0,
        // Eq. 1: these tests are about planning budgets, and the offset
        // covers of 2,000 long walls take seconds to fit in a debug build.
        clearance_model: pb::ClearanceModel::Eq1 as i32,
        obstacles,
    }
}

/// Runs `body` against a server on a runtime of its own, whose threads are
/// named [`SERVER_THREADS`] so that [`server_cpu_s`] counts them alone.
fn with_measured_server<F: std::future::Future<Output = ()>>(
    config: ServiceConfig,
    body: impl FnOnce(crate::support::Client) -> F,
) {
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name(SERVER_THREADS)
        .enable_all()
        .build()
        .unwrap();
    let client_rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let server = server_rt.block_on(async { Server::start(config).await });
    client_rt.block_on(async { body(server.client().await).await });
    client_rt.block_on(server.shutdown());
    server_rt.shutdown_background();
}

/// Waits `window` and fails if the server used `max_cpu_s` CPU seconds or
/// more in that time: work abandoned by its caller must have stopped.
async fn assert_idle_after(what: &str, window: Duration, max_cpu_s: f64) {
    let (t0, cpu0) = (Instant::now(), server_cpu_s());
    tokio::time::sleep(window).await;
    let burnt = server_cpu_s() - cpu0;
    assert!(burnt < max_cpu_s, "the server used {burnt:.2} CPU s in the {:?} after {what}", t0.elapsed());
}

#[test]
fn after_deadlines_pass_the_slots_are_free_and_the_work_has_stopped() {
    let workers = 4;
    with_measured_server(ServiceConfig { plan_workers: workers, ..config() }, |mut c| async move {
        create(&mut c, "tangle", tangle(2000)).await;
        create(&mut c, "corridor", corridor()).await;

        // One long plan per slot, each with a short deadline.
        let deadline = Duration::from_millis(700);
        let calls: Vec<_> = (0..workers)
            .map(|k| {
                let mut c = c.clone();
                let mut req = tonic::Request::new(plan_on(
                    "tangle",
                    0,
                    p(2.0 + k as f64, 2.0),
                    p(998.0, 998.0 - k as f64),
                ));
                req.set_timeout(deadline);
                tokio::spawn(async move { c.plan_path(req).await })
            })
            .collect();
        for call in calls {
            let (k, _) = code(call.await.unwrap());
            assert_eq!(k, Code::DeadlineExceeded);
        }
        let t0 = Instant::now();

        // A trivial plan right after gets a slot and is answered at once.
        let mut trivial = tonic::Request::new(plan_on("corridor", 0, p(10.0, 100.0), p(390.0, 100.0)));
        trivial.set_timeout(Duration::from_secs(10));
        let ok = c.plan_path(trivial).await.unwrap().into_inner();
        assert_eq!(ok.status, pb::PlanStatus::Ok as i32);
        assert!(t0.elapsed() < Duration::from_secs(3), "the trivial plan waited {:?}", t0.elapsed());

        // And the abandoned plans burn nothing more: without the budget checks
        // in every stage each kept a core busy for many seconds.
        assert_idle_after("the deadlines", Duration::from_millis(1500), 1.0).await;
    });
}

/// A StartFlight whose initial plan outlasts its caller stops planning when
/// the caller gives up (the deadline passes, or the client goes away),
/// rather than planning to its expansion cap only for the commit gate to
/// throw the flight away: on this map that was seconds of CPU per call.
#[test]
fn an_abandoned_start_flight_stops_planning() {
    // An expansion cap high enough that the cap does not end the plan first.
    let config = ServiceConfig { flight_max_expansions: 1_000_000, ..config() };
    with_measured_server(config, |mut c| async move {
        create(&mut c, "tangle", tangle(2000)).await;
        let start = |k: f64| pb::StartFlightRequest {
            map_id: "tangle".into(),
            start: Some(p(2.0 + k, 2.0)),
            goal: Some(p(998.0, 998.0 - k)),
            ..Default::default()
        };
        // Calls whose deadline passes during the plan. Unbudgeted, each
        // plans for many seconds; three keep more than the machine's share
        // of a core busy even on a loaded 2-core machine.
        let calls: Vec<_> = (0..3)
            .map(|k| {
                let mut c = c.clone();
                let mut req = tonic::Request::new(start(k as f64));
                req.set_timeout(Duration::from_millis(300));
                tokio::spawn(async move { code(c.start_flight(req).await) })
            })
            .collect();
        for call in calls {
            let (k, msg) = call.await.unwrap();
            assert!(
                k == Code::DeadlineExceeded || (k == Code::Cancelled && msg == "Timeout expired"),
                "{k:?} {msg}"
            );
        }
        assert_idle_after("the StartFlight deadlines", Duration::from_secs(2), 0.3).await;
        // Clients that go away (their calls dropped mid-plan) stop it too.
        let calls: Vec<_> = (3..6)
            .map(|k| {
                let mut c = c.clone();
                tokio::spawn(async move { c.start_flight(start(k as f64)).await })
            })
            .collect();
        tokio::time::sleep(Duration::from_millis(300)).await;
        calls.iter().for_each(|call| call.abort());
        assert_idle_after("the clients went away", Duration::from_secs(2), 0.3).await;
        let flights = c.list_flights(pb::ListFlightsRequest::default()).await.unwrap().into_inner();
        assert!(flights.flights.is_empty(), "no abandoned flight started");
    });
}
