//! The gRPC server metrics, named and labelled as go-grpc-prometheus names
//! them (`grpc_server_started_total`, `grpc_server_handled_total`,
//! `grpc_server_handling_seconds`, `grpc_server_msg_received_total`,
//! `grpc_server_msg_sent_total`, each with `grpc_type`, `grpc_service`,
//! `grpc_method`, and `grpc_code` on the handled count, spelled as Go spells
//! it: `OK`, `NotFound`, `Canceled`), so dashboards written for Go servers
//! read this one.
//!
//! [`GrpcMetricsLayer`] is a tower layer around every service of the
//! server. It reads the status where gRPC puts it: the `grpc-status` header
//! of a trailers-only answer (every error tonic returns before a message),
//! or the trailers at the end of the response body. A call is counted as
//! handled once, when its status is known; one whose response is dropped
//! before that (the client went away, or the server's timeout cancelled the
//! handler) is counted as `Canceled`, so streams that end without a status
//! still end their count. The handling time runs from the request's
//! arrival to that moment (for a stream: its end).
//!
//! Messages are counted from the gRPC framing of the bodies (a 5-byte
//! prefix carrying each message's length), whatever HTTP/2 frames carry
//! them: one each way for a unary call, as go-grpc-prometheus counts.
//!
//! The label values are bounded: the methods come from the descriptor sets
//! the server registers, and a path outside them is counted under
//! `grpc_service="unknown"`, `grpc_method="unknown"`.

use super::Metrics;
use bytes::Bytes;
use http_body::{Body as _, Frame, SizeHint};
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::{Registry, Unit};
use prost::Message;
use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;
use tonic::body::Body;
use tonic::codegen::http;
use tonic::{Code, Status};
use tower::{Layer, Service};

/// Each gRPC code as go-grpc-prometheus labels it (Go's `codes.Code.String()`),
/// by its number.
const CODE_NAMES: [&str; 17] = [
    "OK",
    "Canceled",
    "Unknown",
    "InvalidArgument",
    "DeadlineExceeded",
    "NotFound",
    "AlreadyExists",
    "PermissionDenied",
    "ResourceExhausted",
    "FailedPrecondition",
    "Aborted",
    "OutOfRange",
    "Unimplemented",
    "Internal",
    "Unavailable",
    "DataLoss",
    "Unauthenticated",
];

/// The label of a path outside the registered methods.
const UNKNOWN: &str = "unknown";

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct MethodLabels {
    grpc_type: &'static str,
    grpc_service: String,
    grpc_method: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct HandledLabels {
    grpc_type: &'static str,
    grpc_service: String,
    grpc_method: String,
    grpc_code: &'static str,
}

/// The five families, registered once per [`Metrics`].
pub(super) struct Families {
    started: Family<MethodLabels, Counter>,
    handled: Family<HandledLabels, Counter>,
    handling: Family<MethodLabels, Histogram, fn() -> Histogram>,
    received: Family<MethodLabels, Counter>,
    sent: Family<MethodLabels, Counter>,
}

impl Families {
    pub(super) fn register(registry: &mut Registry) -> Families {
        let families = Families {
            started: Family::default(),
            handled: Family::default(),
            handling: Family::new_with_constructor(super::latency_histogram as fn() -> _),
            received: Family::default(),
            sent: Family::default(),
        };
        registry.register(
            "grpc_server_started",
            "Total number of RPCs started on the server",
            families.started.clone(),
        );
        registry.register(
            "grpc_server_handled",
            "Total number of RPCs completed on the server, regardless of success or failure",
            families.handled.clone(),
        );
        registry.register_with_unit(
            "grpc_server_handling",
            "Response latency of RPCs handled by the server, to the end of the response (of a stream: its end)",
            Unit::Seconds,
            families.handling.clone(),
        );
        registry.register(
            "grpc_server_msg_received",
            "Total number of RPC messages received on the server",
            families.received.clone(),
        );
        registry.register(
            "grpc_server_msg_sent",
            "Total number of RPC messages sent by the server",
            families.sent.clone(),
        );
        families
    }

    /// One method's series, created now so that they read 0 before its
    /// first call (as go-grpc-prometheus pre-registers them).
    fn method(&self, grpc_type: &'static str, service: &str, method: &str) -> Arc<MethodMetrics> {
        let labels =
            MethodLabels { grpc_type, grpc_service: service.to_string(), grpc_method: method.to_string() };
        let handled = CODE_NAMES.map(|grpc_code| {
            self.handled.get_or_create_owned(&HandledLabels {
                grpc_type,
                grpc_service: labels.grpc_service.clone(),
                grpc_method: labels.grpc_method.clone(),
                grpc_code,
            })
        });
        Arc::new(MethodMetrics {
            started: self.started.get_or_create_owned(&labels),
            handled,
            handling: self.handling.get_or_create_owned(&labels),
            received: self.received.get_or_create_owned(&labels),
            sent: self.sent.get_or_create_owned(&labels),
        })
    }
}

/// One method's series (clones of the families' own, so a call records
/// without a lookup).
struct MethodMetrics {
    started: Counter,
    handled: [Counter; 17],
    handling: Histogram,
    received: Counter,
    sent: Counter,
}

/// Every registered method by its path (`/package.Service/Method`).
struct Methods {
    by_path: HashMap<String, Arc<MethodMetrics>>,
    unknown: Arc<MethodMetrics>,
}

impl Methods {
    fn of(&self, path: &str) -> &Arc<MethodMetrics> {
        self.by_path.get(path).unwrap_or(&self.unknown)
    }
}

/// The services and methods in encoded `FileDescriptorSet`s:
/// `(path, service, method, grpc_type)`.
fn methods_of(descriptor_sets: &[&[u8]]) -> Vec<(String, String, String, &'static str)> {
    let mut out = Vec::new();
    for set in descriptor_sets {
        let set = match prost_types::FileDescriptorSet::decode(*set) {
            Ok(set) => set,
            // Compiled in: cannot fail short of a build bug, and then its
            // methods are counted as `unknown`, not lost.
            Err(e) => {
                tracing::error!(error = %e, "metrics: a descriptor set does not decode");
                continue;
            }
        };
        for file in &set.file {
            for service in &file.service {
                let full = match file.package() {
                    "" => service.name().to_string(),
                    package => format!("{package}.{}", service.name()),
                };
                for m in &service.method {
                    let kind = match (m.client_streaming(), m.server_streaming()) {
                        (false, false) => "unary",
                        (true, false) => "client_stream",
                        (false, true) => "server_stream",
                        (true, true) => "bidi_stream",
                    };
                    out.push((format!("/{full}/{}", m.name()), full.clone(), m.name().to_string(), kind));
                }
            }
        }
    }
    out
}

/// The tower layer that counts every call (see the module docs).
#[derive(Clone)]
pub struct GrpcMetricsLayer {
    methods: Arc<Methods>,
}

impl GrpcMetricsLayer {
    /// The layer for the services described in `descriptor_sets` (encoded
    /// `FileDescriptorSet`s), or `None` when `metrics` is off.
    pub fn new(metrics: &Metrics, descriptor_sets: &[&[u8]]) -> Option<GrpcMetricsLayer> {
        let families = metrics.grpc()?;
        let by_path = methods_of(descriptor_sets)
            .into_iter()
            .map(|(path, service, method, kind)| (path, families.method(kind, &service, &method)))
            .collect();
        let unknown = families.method(UNKNOWN, UNKNOWN, UNKNOWN);
        Some(GrpcMetricsLayer { methods: Arc::new(Methods { by_path, unknown }) })
    }
}

impl<S> Layer<S> for GrpcMetricsLayer {
    type Service = GrpcMetrics<S>;

    fn layer(&self, inner: S) -> GrpcMetrics<S> {
        GrpcMetrics { inner, methods: self.methods.clone() }
    }
}

/// A service whose calls are counted.
#[derive(Clone)]
pub struct GrpcMetrics<S> {
    inner: S,
    methods: Arc<Methods>,
}

impl<S> Service<http::Request<Body>> for GrpcMetrics<S>
where
    S: Service<http::Request<Body>, Response = http::Response<Body>>,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<http::Response<Body>, S::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<Body>) -> Self::Future {
        let method = self.methods.of(request.uri().path()).clone();
        method.started.inc();
        let call = Call { method, arrived: Instant::now(), done: false };
        let counter = call.method.received.clone();
        let request =
            request.map(|body| Body::new(Counted { inner: body, framing: Framing::default(), on: counter }));
        let response = self.inner.call(request);
        // Dropped before the response (a timeout, a client gone), the call
        // drops with this future and counts as Canceled.
        Box::pin(async move {
            match response.await {
                Ok(response) => Ok(call.follow(response)),
                Err(e) => {
                    call.finish(Code::Unknown);
                    Err(e)
                }
            }
        })
    }
}

/// One call between its arrival and its status.
struct Call {
    method: Arc<MethodMetrics>,
    arrived: Instant,
    done: bool,
}

impl Call {
    /// Counts the call as handled with `code` (the first time only).
    fn finish(mut self, code: Code) {
        self.record(code);
    }

    fn record(&mut self, code: Code) {
        if std::mem::replace(&mut self.done, true) {
            return;
        }
        let i = code as usize;
        self.method.handled[if i < CODE_NAMES.len() { i } else { Code::Unknown as usize }].inc();
        self.method.handling.observe(self.arrived.elapsed().as_secs_f64());
    }

    /// The response, its status followed to the end of its body.
    fn follow(self, response: http::Response<Body>) -> http::Response<Body> {
        if let Some(status) = response.headers().get("grpc-status") {
            // Trailers-only: the status is all there is.
            self.finish(Code::from_bytes(status.as_bytes()));
            return response;
        }
        if response.body().is_end_stream() {
            // No status in headers, no body to carry trailers.
            self.finish(Code::Unknown);
            return response;
        }
        let sent = self.method.sent.clone();
        response.map(|body| {
            Body::new(Answer {
                body: Counted { inner: body, framing: Framing::default(), on: sent },
                call: self,
            })
        })
    }
}

impl Drop for Call {
    fn drop(&mut self) {
        self.record(Code::Cancelled);
    }
}

/// A body whose gRPC messages are counted on `on`.
struct Counted {
    inner: Body,
    framing: Framing,
    on: Counter,
}

impl Counted {
    fn poll(&mut self, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        let polled = Pin::new(&mut self.inner).poll_frame(cx);
        if let Poll::Ready(Some(Ok(frame))) = &polled {
            if let Some(data) = frame.data_ref() {
                let n = self.framing.feed(data);
                if n > 0 {
                    self.on.inc_by(n);
                }
            }
        }
        polled
    }
}

impl http_body::Body for Counted {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        self.get_mut().poll(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// A response body whose end (its trailers, an error, or its drop) ends
/// the call's count.
struct Answer {
    body: Counted,
    call: Call,
}

impl http_body::Body for Answer {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        let this = self.get_mut();
        let polled = this.body.poll(cx);
        match &polled {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(trailers) = frame.trailers_ref() {
                    let code =
                        trailers.get("grpc-status").map_or(Code::Unknown, |s| Code::from_bytes(s.as_bytes()));
                    this.call.record(code);
                }
            }
            Poll::Ready(Some(Err(status))) => this.call.record(status.code()),
            // Ended without trailers: no status was sent.
            Poll::Ready(None) => this.call.record(Code::Unknown),
            Poll::Pending => {}
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.body.size_hint()
    }
}

/// Where a body is in the gRPC framing: each message is a 1-byte flag, a
/// 4-byte big-endian length, then that many bytes.
#[derive(Debug, Default)]
struct Framing {
    prefix: [u8; 5],
    /// Bytes of the current prefix read so far.
    prefix_len: usize,
    /// Bytes of the current message still to come.
    remaining: u64,
}

impl Framing {
    /// Reads `data`; the number of messages it completed.
    fn feed(&mut self, mut data: &[u8]) -> u64 {
        let mut done = 0;
        while !data.is_empty() {
            if self.remaining > 0 {
                let n = (data.len() as u64).min(self.remaining);
                self.remaining -= n;
                data = &data[n as usize..];
                done += u64::from(self.remaining == 0);
                continue;
            }
            let n = data.len().min(5 - self.prefix_len);
            self.prefix[self.prefix_len..self.prefix_len + n].copy_from_slice(&data[..n]);
            self.prefix_len += n;
            data = &data[n..];
            if self.prefix_len == 5 {
                self.prefix_len = 0;
                let len =
                    u32::from_be_bytes([self.prefix[1], self.prefix[2], self.prefix[3], self.prefix[4]]);
                self.remaining = u64::from(len);
                done += u64::from(len == 0);
            }
        }
        done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(len: u32) -> Vec<u8> {
        let mut m = vec![0];
        m.extend_from_slice(&len.to_be_bytes());
        m.extend(std::iter::repeat_n(7u8, len as usize));
        m
    }

    #[test]
    fn framing_counts_messages_however_the_bytes_are_cut() {
        let mut all = Vec::new();
        for len in [0, 1, 300, 5, 0, 70_000] {
            all.extend(message(len));
        }
        // Whole, then in pieces of every size from 1 byte to a few messages.
        for piece in [all.len(), 1, 2, 3, 4, 5, 6, 7, 301, 4096] {
            let mut f = Framing::default();
            let n: u64 = all.chunks(piece).map(|c| f.feed(c)).sum();
            assert_eq!(n, 6, "pieces of {piece}");
            assert_eq!((f.prefix_len, f.remaining), (0, 0));
        }
        // A message cut short is not counted.
        let mut f = Framing::default();
        assert_eq!(f.feed(&message(10)[..12]), 0);
        assert_eq!(f.feed(&[0; 3]), 1);
    }

    #[test]
    fn methods_come_from_the_descriptor_sets_with_their_kind() {
        let methods = methods_of(&[tonic_health::pb::FILE_DESCRIPTOR_SET, b"not a descriptor set \xff"]);
        let find = |m: &str| methods.iter().find(|x| x.2 == m).map(|x| (x.0.as_str(), x.1.as_str(), x.3));
        assert_eq!(find("Check"), Some(("/grpc.health.v1.Health/Check", "grpc.health.v1.Health", "unary")));
        assert_eq!(
            find("Watch"),
            Some(("/grpc.health.v1.Health/Watch", "grpc.health.v1.Health", "server_stream"))
        );
    }

    #[test]
    fn code_names_are_in_code_order() {
        assert_eq!(CODE_NAMES[Code::Ok as usize], "OK");
        assert_eq!(CODE_NAMES[Code::Cancelled as usize], "Canceled");
        assert_eq!(CODE_NAMES[Code::NotFound as usize], "NotFound");
        assert_eq!(CODE_NAMES[Code::Unauthenticated as usize], "Unauthenticated");
    }
}
