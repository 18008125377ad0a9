//! The server: the planner service plus `grpc.health.v1` and server
//! reflection (v1 and v1alpha, since grpcurl 1.8 speaks only v1alpha), with a
//! per-request timeout, a tracing span per RPC that continues the caller's
//! trace ([`super::trace`]), with metrics on every call counted
//! ([`super::metrics::grpc`]), an access log line per RPC
//! ([`super::access_log`]) and HTTP/2 keep-alive pings.
//!
//! Only the planner service sits behind the global concurrency limit
//! (`Shed`): a request that finds all `--concurrency-limit` slots taken is
//! shed at once with RESOURCE_EXHAUSTED. Health and reflection answer from
//! memory in microseconds and are not counted, so a saturated planner still
//! answers its liveness probe SERVING (when they shared the limit, a busy
//! server answered its probe RESOURCE_EXHAUSTED and got restarted, losing
//! every map).
//!
//! Shutdown ([`run`]'s `shutdown` future resolving): health turns
//! NOT_SERVING, the listener stops accepting, every watch stream (health
//! Watch included) ends cleanly (status OK after its last event), background
//! replans are cancelled, and in-flight requests get at most `drain_timeout`
//! to finish.

use super::access_log::AccessLogLayer;
use super::api::Api;
use super::auth::{warn_if_open, AuthMode, Authenticate};
use super::config::ServiceConfig;
use super::deadline::Arrived;
use super::health::health_server;
use super::metrics::grpc::GrpcMetricsLayer;
use super::pb;
use super::pb::planner_service_server::PlannerServiceServer;
use super::status::{to_status, Limit, ServiceError};
use super::tls::TlsError;
use super::trace::TraceLayer;
use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;
use tokio::net::TcpListener;
use tokio::sync::{oneshot, watch, Semaphore};
use tonic::body::Body;
use tonic::codegen::http;
use tonic::server::NamedService;
use tonic::transport::server::TcpIncoming;
use tower::{Service, ServiceBuilder, ServiceExt};

/// Why the server could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("reflection descriptors: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error(transparent)]
    Tls(#[from] TlsError),
    #[error(transparent)]
    Store(#[from] super::api::OpenError),
}

/// The planner service's full name, as health checks and reflection list it.
pub const SERVICE_NAME: &str = "tig.v1.PlannerService";

/// Serves on `listener` until `shutdown` resolves, then drains.
pub async fn run(
    listener: TcpListener,
    config: ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let (stop_tx, stop_rx) = watch::channel(false);
    let api = Api::open(config.clone(), stop_rx.clone())?;
    let planner = PlannerServiceServer::new(api.clone())
        // Over-size requests are answered RESOURCE_EXHAUSTED (see
        // `oversize_is_exhausted`).
        .max_decoding_message_size(config.max_message_bytes)
        .max_encoding_message_size(usize::MAX);
    let planner = Shed::new(planner, config.concurrency_limit);
    // Outside the limit: a request without a valid token takes no slot.
    let planner = Authenticate::new(planner, config.auth.clone());

    let health = tonic_health::server::HealthReporter::new();
    health.set_serving::<PlannerServiceServer<Api>>().await;
    tokio::spawn(follow_store(api.storage().clone(), health.clone(), stop_rx.clone()));
    let health_service = health_server(&health, stop_rx);

    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;

    // Outermost the trace (every line of a request is in its span), then
    // the metrics, which see each call as the client will (the codes
    // `oversize_is_exhausted` rewrites, auth's refusals, the limit's sheds),
    // then the access log, which reads the trace id the trace put in the
    // request.
    let metrics = GrpcMetricsLayer::new(
        &config.metrics,
        &[
            pb::FILE_DESCRIPTOR_SET,
            tonic_health::pb::FILE_DESCRIPTOR_SET,
            tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET,
            tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET,
        ],
    );
    let layers = ServiceBuilder::new()
        .layer(TraceLayer)
        .option_layer(metrics)
        .layer(AccessLogLayer::new(config.access_log_per_s, !matches!(config.auth, AuthMode::None)))
        .map_request(|mut request: http::Request<Body>| {
            request.extensions_mut().insert(Arrived(Instant::now()));
            request
        })
        .map_response(oversize_is_exhausted);

    let (fired_tx, fired_rx) = oneshot::channel::<()>();
    let signal = {
        let health = health.clone();
        async move {
            shutdown.await;
            tracing::info!("shutting down: health NOT_SERVING, ending streams");
            health.set_not_serving::<PlannerServiceServer<Api>>().await;
            health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
            let _ = stop_tx.send(true);
            api.cancel_flights();
            let _ = fired_tx.send(());
        }
    };

    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &config.tls {
        builder =
            // `server_config` has built this once already: not expected to fail.
            builder.tls_config(tls.server_config()?).map_err(|e| TlsError::Rejected(e.to_string()))?;
    }
    let addr = listener.local_addr().ok();
    let tls = match &config.tls {
        None => "off",
        Some(t) if t.mutual() => "mutual",
        Some(_) => "on",
    };
    let shown = addr.map_or_else(|| "unknown".to_string(), |a| a.to_string());
    tracing::info!(addr = %shown, tls, auth = config.auth.name(), "serving tig.v1.PlannerService");
    warn_if_open(addr, &config.auth, config.tls.is_some());
    let serve = builder
        .timeout(config.request_timeout)
        // A peer that vanished without closing its connection is found by
        // the ping it leaves unanswered; the connection's streams then end
        // and give back their watcher and planning slots.
        .http2_keepalive_interval(config.http2_keepalive_interval)
        .http2_keepalive_timeout(Some(config.http2_keepalive_timeout))
        .layer(layers)
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(planner)
        // Without TCP_NODELAY a small stream message after another waits for
        // the peer's delayed ACK (about 40 ms).
        .serve_with_incoming_shutdown(TcpIncoming::from(listener).with_nodelay(Some(true)), signal);
    tokio::pin!(serve);
    let drain = config.drain_timeout;
    tokio::select! {
        r = &mut serve => r?,
        _ = async {
            // Only after the signal: wait `drain` for the serve future.
            if fired_rx.await.is_ok() {
                tokio::time::sleep(drain).await;
            } else {
                std::future::pending::<()>().await;
            }
        } => tracing::warn!(
            drain_ms = drain.as_millis() as u64,
            "drain timeout: closing the remaining connections"
        ),
    }
    tracing::info!("stopped");
    Ok(())
}

/// A service behind the global concurrency limit: each request holds one of
/// `max` slots until its response (for a stream: its headers) is ready; a
/// request that finds none free is answered RESOURCE_EXHAUSTED at once,
/// naming `--concurrency-limit`, rather than queued. Clones share the slots.
#[derive(Clone)]
struct Shed<S> {
    inner: S,
    slots: Arc<Semaphore>,
    max: usize,
}

impl<S> Shed<S> {
    fn new(inner: S, max: usize) -> Shed<S> {
        let max = max.max(1);
        Shed { inner, slots: Arc::new(Semaphore::new(max)), max }
    }
}

impl<S: NamedService> NamedService for Shed<S> {
    const NAME: &'static str = S::NAME;
}

impl<S> Service<http::Request<Body>> for Shed<S>
where
    S: Service<http::Request<Body>, Response = http::Response<Body>, Error = Infallible>
        + Clone
        + Send
        + 'static,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<http::Response<Body>, Infallible>> + Send>>;

    fn poll_ready(&mut self, _cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        // Readiness is decided per request in `call`: a full limit sheds
        // that request instead of holding the connection's others back.
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, request: http::Request<Body>) -> Self::Future {
        let Ok(slot) = self.slots.clone().try_acquire_owned() else {
            let shed = to_status(ServiceError::LimitReached { limit: Limit::Requests, max: self.max });
            return Box::pin(std::future::ready(Ok(shed.into_http())));
        };
        let inner = self.inner.clone();
        Box::pin(async move {
            let response = inner.oneshot(request).await;
            drop(slot);
            response
        })
    }
}

/// tonic answers a request over `max_decoding_message_size` with
/// OUT_OF_RANGE; gRPC's convention (and grpc-go, grpc-java) is
/// RESOURCE_EXHAUSTED, which is what the API documents.
fn oversize_is_exhausted(
    mut response: http::Response<tonic::body::Body>,
) -> http::Response<tonic::body::Body> {
    let headers = response.headers_mut();
    let oversize = headers.get("grpc-status").is_some_and(|s| s == "11")
        && headers.get("grpc-message").and_then(|m| m.to_str().ok()).is_some_and(|m| {
            m.contains("message%20length%20too%20large") || m.contains("message length too large")
        });
    if oversize {
        headers.insert("grpc-status", http::HeaderValue::from_static("8"));
    }
    response
}

/// Health follows the store: NOT_SERVING while it cannot write (a failing
/// disk, a full disk), with a probe write every second until it can again,
/// then SERVING. Ends at shutdown, which sets NOT_SERVING itself.
async fn follow_store(
    storage: Arc<super::storage::Storage>,
    health: tonic_health::server::HealthReporter,
    mut stop: watch::Receiver<bool>,
) {
    let mut writable = storage.writable();
    loop {
        tokio::select! {
            r = writable.changed() => if r.is_err() { return },
            _ = stop.wait_for(|s| *s) => return,
        }
        if *writable.borrow_and_update() {
            continue;
        }
        tracing::error!("the store cannot write: health NOT_SERVING until a probe write succeeds");
        health.set_not_serving::<PlannerServiceServer<Api>>().await;
        health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
        loop {
            tokio::select! {
                _ = tokio::time::sleep(std::time::Duration::from_secs(1)) => {}
                _ = stop.wait_for(|s| *s) => return,
            }
            let s = storage.clone();
            if matches!(tokio::task::spawn_blocking(move || s.probe()).await, Ok(Ok(()))) {
                break;
            }
        }
        if *stop.borrow() {
            return;
        }
        tracing::info!("the store writes again: health SERVING");
        health.set_serving::<PlannerServiceServer<Api>>().await;
        health.set_service_status("", tonic_health::ServingStatus::Serving).await;
        writable.borrow_and_update();
    }
}
