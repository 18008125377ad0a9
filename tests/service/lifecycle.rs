//! The server around the API: health and reflection, configured limits, load
//! shedding, and a shutdown that turns health NOT_SERVING and ends streams.

use std::time::Duration;
use tig_planner::service::pb;
use tig_planner::service::{self, ServiceConfig};
use tonic::Code;

use crate::support::{
    add, change, circle, code, config, corridor, create, lattice, low_lane_flight, next_event, num, p,
    plan_on, Server,
};

#[tokio::test]
async fn health_and_reflection() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;

    let server = Server::start(config()).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel.clone());
    for s in ["", service::SERVICE_NAME] {
        let r = health.check(HealthCheckRequest { service: s.into() }).await.unwrap().into_inner();
        assert_eq!(r.status, 1, "{s:?} is SERVING");
    }
    let mut reflection = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = reflection.server_reflection_info(tokio_stream::iter([req])).await.unwrap().into_inner();
    let Some(MessageResponse::ListServicesResponse(list)) =
        stream.message().await.unwrap().unwrap().message_response
    else {
        panic!("expected a service list")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(names.contains(&service::SERVICE_NAME.to_string()), "{names:?}");
    assert!(names.contains(&"grpc.health.v1.Health".to_string()), "{names:?}");
    server.shutdown().await;
}

#[tokio::test]
async fn configured_limits_answer_resource_exhausted() {
    let server = Server::start(ServiceConfig {
        max_maps: 2,
        max_obstacles: 3,
        max_flights: 1,
        max_watchers: 1,
        max_message_bytes: 4_000,
        ..config()
    })
    .await;
    let mut c = server.client().await;
    create(&mut c, "a", corridor()).await;
    create(&mut c, "b", corridor()).await;
    let (k, msg) = code(
        c.create_map(pb::CreateMapRequest {
            map_id: "c".into(),
            spec: Some(corridor()),
            ..Default::default()
        })
        .await,
    );
    assert_eq!(
        (k, msg.as_str()),
        (Code::ResourceExhausted, "limit of 2 maps reached (raise it with --max-maps)")
    );
    let three: Vec<_> = (10..13).map(|i| add(circle(num(i), 30.0 * i as f64 - 250.0, 30.0, 2.0))).collect();
    let (k, msg) = code(change(&mut c, "a", None, three).await);
    assert_eq!(k, Code::ResourceExhausted, "{msg}");
    assert!(msg.contains("--max-obstacles"), "{msg}");

    let start = |id: &str, y: f64| pb::StartFlightRequest {
        map_id: "a".into(),
        flight_id: id.into(),
        start: Some(p(10.0, y)),
        goal: Some(p(390.0, y)),
        ..Default::default()
    };
    c.start_flight(start("f1", 20.0)).await.unwrap();
    let (k, msg) = code(c.start_flight(start("f2", 40.0)).await);
    assert_eq!(
        (k, msg.as_str()),
        (Code::ResourceExhausted, "limit of 1 active flights reached (raise it with --max-flights)")
    );
    let _watch = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f1".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let (k, _) = code(c.watch_map(pb::WatchMapRequest { map_id: "a".into(), after_seq: None }).await);
    assert_eq!(k, Code::ResourceExhausted);
    // Ending the flight frees its slot.
    c.end_flight(pb::EndFlightRequest { flight_id: "f1".into(), ..Default::default() }).await.unwrap();
    c.start_flight(start("f2", 40.0)).await.unwrap();

    // An over-size message.
    let mut big = corridor();
    big.name = "x".repeat(5_000);
    let (k, _) = code(
        c.create_map(pb::CreateMapRequest { map_id: String::new(), spec: Some(big), ..Default::default() })
            .await,
    );
    assert_eq!(k, Code::ResourceExhausted);
    server.shutdown().await;
}

#[tokio::test]
async fn excess_concurrent_requests_are_shed() {
    let server = Server::start(ServiceConfig { concurrency_limit: 1, ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "lattice", lattice(40)).await;
    let side = 20.0 * 41.0;
    let mut tasks = Vec::new();
    for _ in 0..6 {
        let mut c = server.client().await;
        tasks.push(tokio::spawn(async move {
            let mut req = tonic::Request::new(plan_on("lattice", 0, p(5.0, 5.0), p(side - 5.0, side - 5.0)));
            req.set_timeout(Duration::from_millis(400));
            c.plan_path(req).await.map(|_| ()).map_err(|e| e.code())
        }));
    }
    let mut shed = 0;
    for t in tasks {
        if t.await.unwrap() == Err(Code::ResourceExhausted) {
            shed += 1;
        }
    }
    assert!(shed >= 1, "with one slot, concurrent plans are shed");
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_turns_health_not_serving_and_ends_watches_with_unavailable() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;

    let server = Server::start(config()).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let mut wf = c
        .watch_flight(pb::WatchFlightRequest { flight_id: "f".into(), after_seq: None })
        .await
        .unwrap()
        .into_inner();
    let mut wm =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    next_event(&mut wf).await;
    next_event(&mut wm).await;
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    // The whole server ("") and the planner service: a load balancer may
    // watch either.
    let mut health = Vec::new();
    for s in ["", service::SERVICE_NAME] {
        let mut watch = HealthClient::new(channel.clone())
            .watch(HealthCheckRequest { service: s.into() })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(watch.message().await.unwrap().unwrap().status, 1, "{s:?} is SERVING");
        health.push((s, watch));
    }
    let addr = server.addr.clone();

    let took = server.shutdown().await;
    assert!(took < Duration::from_secs(5), "bounded drain, took {took:?}");
    for (s, watch) in &mut health {
        let next = tokio::time::timeout(Duration::from_secs(5), watch.message()).await;
        let status = next.expect("a status within 5 s").unwrap().map(|r| r.status);
        assert_eq!(status, Some(2), "{s:?} turned NOT_SERVING before the end");
    }
    // Not a clean end, which a client would take for the end of its flight
    // or map: UNAVAILABLE, "reconnect and resume".
    for w in [&mut wf, &mut wm] {
        let end = tokio::time::timeout(Duration::from_secs(5), w.message()).await.unwrap();
        let status = end.expect_err("the watch ends with an error status");
        assert_eq!(status.code(), Code::Unavailable, "{status:?}");
        assert!(status.message().contains("shutting down"), "{status:?}");
    }
    let refused = tonic::transport::Endpoint::from_shared(addr).unwrap().connect().await;
    assert!(refused.is_err(), "the listener is closed");
}

#[tokio::test]
async fn open_streams_do_not_hold_shutdown_to_the_drain_timeout() {
    use tonic_health::pb::health_client::HealthClient;
    use tonic_health::pb::HealthCheckRequest;

    // A drain timeout far beyond the bound below: the server must stop
    // because its streams ended, not because the drain gave up.
    let server = Server::start(ServiceConfig { drain_timeout: Duration::from_secs(30), ..config() }).await;
    let mut c = server.client().await;
    create(&mut c, "m", corridor()).await;
    low_lane_flight(&mut c, "m", "f").await;
    let mut wm =
        c.watch_map(pb::WatchMapRequest { map_id: "m".into(), after_seq: None }).await.unwrap().into_inner();
    next_event(&mut wm).await;
    // The health watch on a connection of its own, as a load balancer's.
    let channel =
        tonic::transport::Endpoint::from_shared(server.addr.clone()).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel)
        .watch(HealthCheckRequest { service: String::new() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(health.message().await.unwrap().unwrap().status, 1);

    let took = server.shutdown().await;
    assert!(took < Duration::from_secs(10), "shutdown waited for open streams: {took:?}");
    let mut statuses = Vec::new();
    loop {
        match tokio::time::timeout(Duration::from_secs(5), health.message()).await.unwrap() {
            Ok(Some(r)) => statuses.push(r.status),
            Ok(None) => break,
            Err(e) => panic!("the health watch ends with OK: {e}"),
        }
    }
    assert_eq!(statuses, vec![2], "NOT_SERVING, then the end");
    let end = tokio::time::timeout(Duration::from_secs(5), wm.message()).await.unwrap();
    assert_eq!(end.expect_err("UNAVAILABLE").code(), Code::Unavailable, "the map watch ends loudly");
}
