//! Per-tenant quotas end to end: each count quota refuses the request past
//! it with RESOURCE_EXHAUSTED naming the quota and its limit, and admits
//! again once something is deleted or ended; the PlanPath rate answers with
//! a `tig-retry-after-ms` trailer that is right; a watcher's slot comes back
//! when its client drops the stream or the connection; the quota file gives
//! one tenant other limits and a SIGHUP reload changes them.
//!
//! Every tenant works only on maps it created, so the tests stay true once
//! maps are kept per tenant.

use crate::auth::client;
use crate::support::{
    self, change, circle, code, corridor, create, low_lane_flight, num, p, plan_on, Server,
};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_planner::service::auth::{token_line, AuthMode, Scope, TokensFile};
use tig_planner::service::pb;
use tig_planner::service::quota::{QuotaConfig, QuotaFile, QuotaLimits};
use tig_planner::service::ServiceConfig;
use tonic::Code;

/// A server (under `--auth none`: one tenant, `default`) with `limits` as
/// every tenant's quotas.
async fn server(limits: QuotaLimits) -> Server {
    Server::start(ServiceConfig { quotas: QuotaConfig { defaults: limits, file: None }, ..support::config() })
        .await
}

fn only(f: impl FnOnce(&mut QuotaLimits)) -> QuotaLimits {
    let mut l = QuotaLimits::UNLIMITED;
    f(&mut l);
    l
}

fn assert_quota(r: Result<impl std::fmt::Debug, tonic::Status>, what: &str) {
    let (k, msg) = code(r);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains(what), "the message names the quota and its limit ({what}): {msg}");
}

#[tokio::test]
async fn the_map_quota_refuses_the_next_map_until_one_is_deleted() {
    let server = server(only(|l| l.maps = 2)).await;
    let mut c = server.client().await;
    create(&mut c, "a", corridor()).await;
    create(&mut c, "b", corridor()).await;
    let third = c
        .create_map(pb::CreateMapRequest { map_id: "c".into(), spec: Some(corridor()), ..Default::default() })
        .await;
    assert_quota(third, "tenant default: quota of 2 maps reached (set by --quota-maps");
    c.delete_map(pb::DeleteMapRequest { map_id: "a".into(), ..Default::default() }).await.unwrap();
    create(&mut c, "c", corridor()).await;
    server.shutdown().await;
}

#[tokio::test]
async fn the_obstacle_quota_holds_for_new_maps_updates_and_inline_maps() {
    let server = server(only(|l| l.obstacles = 2)).await;
    let mut c = server.client().await;
    let mut three = corridor();
    three.obstacles.push(circle(num(2), 100.0, 150.0, 5.0));
    three.obstacles.push(circle(num(3), 300.0, 150.0, 5.0));
    let r = c
        .create_map(pb::CreateMapRequest { map_id: "m".into(), spec: Some(three), ..Default::default() })
        .await;
    assert_quota(r, "quota of 2 obstacles per map reached (set by --quota-obstacles");

    create(&mut c, "m", corridor()).await;
    change(&mut c, "m", None, vec![support::add(circle(num(2), 100.0, 150.0, 5.0))]).await.unwrap();
    let over = change(&mut c, "m", None, vec![support::add(circle(num(3), 300.0, 150.0, 5.0))]).await;
    assert_quota(over, "quota of 2 obstacles per map");
    // Room again once one is removed, in the same batch even.
    let swap = vec![support::remove(num(2)), support::add(circle(num(3), 300.0, 150.0, 5.0))];
    let r = change(&mut c, "m", None, swap).await.unwrap();
    assert_eq!(r.n_obstacles, 2);

    let mut inline = corridor();
    inline.obstacles.push(circle(num(2), 100.0, 150.0, 5.0));
    inline.obstacles.push(circle(num(3), 300.0, 150.0, 5.0));
    let r = c
        .plan_path(pb::PlanPathRequest {
            target: Some(pb::plan_path_request::Target::InlineMap(inline)),
            start: Some(p(10.0, 20.0)),
            goal: Some(p(390.0, 20.0)),
            ..Default::default()
        })
        .await;
    assert_quota(r, "quota of 2 obstacles per map");
    server.shutdown().await;
}

#[tokio::test]
async fn the_flight_quota_refuses_the_next_flight_until_one_ends() {
    let server = server(only(|l| l.flights = 1)).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f1").await;
    let second = c
        .start_flight(pb::StartFlightRequest {
            map_id: "m".into(),
            flight_id: "f2".into(),
            start: Some(p(10.0, 20.0)),
            goal: Some(p(390.0, 20.0)),
            ..Default::default()
        })
        .await;
    assert_quota(second, "quota of 1 active flights reached (set by --quota-flights");
    let got = c.get_flight(pb::GetFlightRequest { flight_id: "f2".into() }).await;
    assert_eq!(got.unwrap_err().code(), Code::NotFound, "a refused start starts nothing");
    c.end_flight(pb::EndFlightRequest { flight_id: "f1".into(), ..Default::default() }).await.unwrap();
    low_lane_flight(&mut c, "m", "f2").await;
    server.shutdown().await;
}

/// WatchMap of `map` on any client (plain or with a token).
macro_rules! watch {
    ($c:expr, $map:expr) => {
        $c.watch_map(pb::WatchMapRequest { map_id: $map.into(), after_seq: None })
            .await
            .map(|r| r.into_inner())
    };
}

/// Opens a watch of `map` until one is admitted, within 10 s (a slot comes
/// back when the server's watcher task sees its stream closed).
macro_rules! watch_when_free {
    ($c:expr, $map:expr, $why:expr) => {{
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match watch!($c, $map) {
                Ok(s) => break s,
                Err(e) if e.code() == Code::ResourceExhausted && Instant::now() < deadline => {
                    tokio::time::sleep(Duration::from_millis(20)).await
                }
                Err(e) => panic!("{}: {e:?}", $why),
            }
        }
    }};
}

#[tokio::test]
async fn a_watcher_slot_comes_back_when_the_client_drops_its_stream_or_vanishes() {
    let server = server(only(|l| l.watchers = 1)).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let open = watch!(c, "m").unwrap();
    assert_quota(watch!(c, "m"), "quota of 1 watch streams reached (set by --quota-watchers");
    drop(open);
    let open = watch_when_free!(c, "m", "the watcher slot did not come back");

    // A client whose whole connection goes away, stream and all.
    let mut gone = server.client().await;
    drop(open);
    let held = watch_when_free!(gone, "m", "the watcher slot did not come back");
    assert_quota(watch!(c, "m"), "quota of 1 watch streams");
    drop((held, gone));
    let _again = watch_when_free!(c, "m", "the watcher slot did not come back");
    server.shutdown().await;
}

#[tokio::test]
async fn the_plan_rate_answers_with_a_retry_after_that_is_enough_to_wait() {
    let server = server(only(|l| {
        l.plans_per_s = 4.0;
        l.plan_burst = 2;
    }))
    .await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    let plan = || plan_on("m", 0, p(10.0, 20.0), p(390.0, 20.0));
    c.plan_path(plan()).await.unwrap();
    c.plan_path(plan()).await.unwrap();
    let e = c.plan_path(plan()).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted);
    assert!(e.message().contains("PlanPath rate quota of 4/s (burst 2)"), "{}", e.message());
    let ms: u64 = e
        .metadata()
        .get("tig-retry-after-ms")
        .expect("the trailer is there")
        .to_str()
        .unwrap()
        .parse()
        .expect("an integer of milliseconds");
    // A token every 250 ms: the wait is under that, and not nothing.
    assert!((1..=250).contains(&ms), "{ms}");
    tokio::time::sleep(Duration::from_millis(ms)).await;
    c.plan_path(plan()).await.expect("admitted once the retry-after passed");
    server.shutdown().await;
}

#[cfg(unix)]
#[tokio::test]
async fn the_quota_file_overrides_one_tenant_and_a_sighup_reload_changes_it() {
    let dir = std::env::temp_dir().join(format!("tig-quota-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tokens = dir.join("tokens.txt");
    let scopes = [Scope::Read, Scope::Write];
    let lines = [
        token_line("tig_big-token", &[1u8; 16], "big", "dispatcher", &scopes),
        token_line("tig_small-token", &[2u8; 16], "small", "dispatcher", &scopes),
    ];
    std::fs::write(&tokens, lines.join("\n")).unwrap();
    let quota_path = dir.join("quotas.json");
    std::fs::write(&quota_path, r#"{"tenants": {"big": {"watchers": 3}}}"#).unwrap();
    let file = Arc::new(QuotaFile::load(&quota_path).unwrap());
    let hup = tig_planner::service::auth::reload_on_sighup(file.clone()).unwrap();
    let config = ServiceConfig {
        auth: AuthMode::Tokens(Arc::new(TokensFile::load(&tokens).unwrap())),
        quotas: QuotaConfig { defaults: only(|l| l.watchers = 1), file: Some(file) },
        ..support::config()
    };
    let server = Server::start(config).await;
    let (mut big, mut small) = (
        client(&server, Some("tig_big-token".into())).await,
        client(&server, Some("tig_small-token".into())).await,
    );
    for (c, id) in [(&mut big, "big-depot"), (&mut small, "small-depot")] {
        c.create_map(pb::CreateMapRequest {
            map_id: id.into(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await
        .unwrap();
    }
    let mut held = Vec::new();
    for _ in 0..3 {
        held.push(watch!(big, "big-depot").expect("big may hold 3"));
    }
    assert_quota(watch!(big, "big-depot"), "tenant big: quota of 3 watch streams");
    held.push(watch!(small, "small-depot").unwrap());
    assert_quota(watch!(small, "small-depot"), "tenant small: quota of 1 watch streams");

    std::fs::write(&quota_path, r#"{"tenants": {"big": {"watchers": 3}, "small": {"watchers": 2}}}"#)
        .unwrap();
    let ok = std::process::Command::new("kill")
        .args(["-HUP", &std::process::id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    held.push(watch_when_free!(small, "small-depot", "the reload did not raise small's quota"));
    assert_quota(watch!(small, "small-depot"), "tenant small: quota of 2 watch streams");
    hup.abort();
    drop(held);
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(dir);
}
