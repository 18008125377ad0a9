//! The `/metrics` listener (`--metrics-addr`): plain HTTP/1.1 on an address
//! of its own, so a scraper needs neither gRPC nor a token, and the port can
//! stay inside the cluster while the gRPC port faces clients. hyper serves
//! it (already in the tree under tonic, so this adds no crate).
//!
//! It answers `GET /metrics` (and `HEAD`) with the Prometheus text format,
//! 405 to another method there and 404 elsewhere. A scraper is one client
//! that asks every few seconds, so the listener holds at most
//! [`MAX_CONNECTIONS`] connections (more are closed at once), gives a client
//! [`HEADER_TIMEOUT`] to send its request head and closes a connection after
//! [`CONNECTION_LIFETIME`]: a client that opens many, or dribbles, costs a
//! bounded amount.

use super::Metrics;
use bytes::Bytes;
use http_body_util::Full;
use hyper::{header, Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

/// Connections served at once.
pub const MAX_CONNECTIONS: usize = 16;

/// How long a client may take to send its request head.
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(10);

/// How long one connection (with keep-alive: many scrapes) is served.
pub const CONNECTION_LIFETIME: Duration = Duration::from_secs(300);

/// Serves `/metrics` from `metrics` on `listener` until the task is
/// dropped (the `tig serve` process ends; a test aborts it).
pub async fn serve(listener: TcpListener, metrics: Metrics) {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors, typically: let some close.
                tracing::warn!(error = %e, "metrics listener: accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            drop(stream);
            continue;
        };
        let metrics = metrics.clone();
        tokio::spawn(async move {
            let _slot = slot;
            let service = hyper::service::service_fn(move |request: Request<hyper::body::Incoming>| {
                let response = respond(&metrics, request.method(), request.uri().path());
                async move { Ok::<_, Infallible>(response) }
            });
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(HEADER_TIMEOUT)
                .serve_connection(TokioIo::new(stream), service);
            // An error is the client's (a bad request, a reset): nothing to do.
            let _ = tokio::time::timeout(CONNECTION_LIFETIME, connection).await;
        });
    }
}

fn respond(metrics: &Metrics, method: &Method, path: &str) -> Response<Full<Bytes>> {
    let reply = |status: StatusCode, text: String| {
        let mut r = Response::new(Full::new(Bytes::from(text)));
        *r.status_mut() = status;
        r
    };
    if path != "/metrics" {
        return reply(StatusCode::NOT_FOUND, "not found: the metrics are at /metrics\n".into());
    }
    if method != Method::GET && method != Method::HEAD {
        let mut r = reply(StatusCode::METHOD_NOT_ALLOWED, "only GET /metrics\n".into());
        r.headers_mut().insert(header::ALLOW, header::HeaderValue::from_static("GET, HEAD"));
        return r;
    }
    match metrics.encode() {
        Some(text) => {
            let mut r = reply(StatusCode::OK, text);
            r.headers_mut().insert(
                header::CONTENT_TYPE,
                header::HeaderValue::from_static(prometheus_client::encoding::prometheus_text::CONTENT_TYPE),
            );
            r
        }
        None => reply(StatusCode::NOT_FOUND, "metrics are off\n".into()),
    }
}
