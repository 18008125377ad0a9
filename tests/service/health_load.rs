//! Health tells the truth under load: with every request slot of the
//! planner (`--concurrency-limit`) and every planning slot (`--plan-workers`)
//! held by slow plans, so that PlanPath is being shed, the liveness probe
//! still answers SERVING, and quickly.

use std::time::{Duration, Instant};
use tig_planner::service::{pb, ServiceConfig};
use tonic::Code;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

use crate::support::{code, config, corridor, create, lattice, p, plan_on, Client, Server};

/// Whether a trivial plan is shed now (with a short deadline: a probe that
/// got a request slot must not keep it from the slow plans for long).
async fn shed(c: &mut Client) -> bool {
    let mut req = tonic::Request::new(plan_on("corridor", 0, p(10.0, 20.0), p(390.0, 20.0)));
    req.set_timeout(Duration::from_millis(100));
    matches!(c.plan_path(req).await, Err(e) if e.code() == Code::ResourceExhausted)
}

#[tokio::test]
async fn a_saturated_planner_still_answers_health_checks_at_once() {
    let server = Server::start(ServiceConfig { concurrency_limit: 2, plan_workers: 1, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "lattice", lattice(60)).await;
    create(&mut c, "corridor", corridor()).await;
    // Two exact optima among 3,600 obstacles, far longer than their
    // deadline: one plans, one waits for the planning slot, and together
    // they hold both request slots.
    let side = 20.0 * 61.0;
    let mut slow = Vec::new();
    for _ in 0..2 {
        let mut plan = plan_on("lattice", 0, p(5.0, 5.0), p(side - 5.0, side - 5.0));
        plan.options =
            Some(pb::PlanOptions { planner: pb::PlannerKind::TangentGraph as i32, ..Default::default() });
        let mut c = c.clone();
        slow.push(tokio::spawn(async move {
            loop {
                let mut req = tonic::Request::new(plan.clone());
                req.set_timeout(Duration::from_secs(5));
                match c.plan_path(req).await {
                    // A probe held the slot this one wanted: again.
                    Err(e) if e.code() == Code::ResourceExhausted => {}
                    r => return r.map(|_| ()),
                }
            }
        }));
    }
    let t = Instant::now();
    while !shed(&mut c).await {
        assert!(t.elapsed() < Duration::from_secs(3), "the two slow plans never filled the limit");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let (k, msg) = code(c.plan_path(plan_on("corridor", 0, p(10.0, 20.0), p(390.0, 20.0))).await);
    // Shed at once, naming the flag.
    assert_eq!(k, Code::ResourceExhausted);
    assert!(msg.contains("--concurrency-limit"), "{msg}");

    // The probe, on a connection of its own as an orchestrator's would be.
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel);
    let mut took = Vec::new();
    for i in 0..100 {
        let service = if i % 2 == 0 { "" } else { tig_planner::service::SERVICE_NAME };
        let t = Instant::now();
        let r = health.check(HealthCheckRequest { service: service.into() }).await;
        took.push(t.elapsed());
        assert_eq!(r.expect("health answers while the planner is saturated").into_inner().status, 1);
    }
    took.sort();
    let (p50, p99, max) = (took[49], took[98], took[99]);
    eprintln!("health under saturation: p50 {p50:?}, p99 {p99:?}, max {max:?}");
    assert!(max < Duration::from_secs(1), "a health check took {max:?}");
    assert!(shed(&mut c).await, "the planner was saturated throughout");
    for s in slow {
        let r = s.await.unwrap();
        assert!(r.as_ref().err().is_none_or(|e| e.code() == Code::DeadlineExceeded), "{r:?}");
    }
    server.shutdown().await;
}
