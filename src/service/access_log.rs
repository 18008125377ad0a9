//! The access log: one line per RPC at info, target `tig::access`, when the
//! RPC ends (a stream when its last message and status are sent): method,
//! gRPC code, latency, the map or flight id the request names, the tenant
//! when auth is on, and the trace id ([`super::trace`]).
//!
//! The lines are rate-limited (`--access-log-per-s`) so a load test cannot
//! fill a disk: past the limit in a second, lines are counted, not
//! written, and one summary line says how many were dropped.
//!
//! The layer sees only bytes; which map, flight and tenant a request is
//! about the handler learns when it decodes it, and writes into the
//! request's [`Note`] ([`Note::record`]).

use super::trace::TraceId;
use bytes::Bytes;
use http_body::{Body as HttpBody, Frame, SizeHint};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, Weak};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tonic::body::Body;
use tonic::codegen::http;
use tonic::Code;
use tower::Service;

/// The target of the access log's lines (filter them with
/// `--log info,tig::access=off`).
pub const TARGET: &str = "tig::access";

/// The map and flight id a request message names ("" when it names none).
pub trait Subject {
    fn map_id(&self) -> &str {
        ""
    }
    fn flight_id(&self) -> &str {
        ""
    }
}

/// What a handler learned of its request for the access log, shared with
/// the layer through the request's extensions.
#[derive(Debug, Clone, Default)]
pub struct Note(Arc<Mutex<Noted>>);

#[derive(Debug, Default)]
struct Noted {
    tenant: Option<String>,
    map: Option<String>,
    flight: Option<String>,
}

impl Note {
    /// Records the verified caller's `tenant` and the ids `message` names.
    pub fn record(&self, tenant: &str, message: &impl Subject) {
        let some = |s: &str| (!s.is_empty()).then(|| s.to_string());
        let mut noted = self.0.lock().unwrap_or_else(|e| e.into_inner());
        *noted =
            Noted { tenant: some(tenant), map: some(message.map_id()), flight: some(message.flight_id()) };
    }
}

/// The per-second line budget: lines over `per_s` in a one-second window
/// are counted instead, and reported when the window closes.
struct Budget {
    per_s: u32,
    window: Mutex<Window>,
}

struct Window {
    start: Instant,
    written: u32,
    dropped: u64,
}

impl Budget {
    /// Whether the line at `now` may be written.
    fn admit(&self, now: Instant) -> bool {
        let mut w = self.window.lock().unwrap_or_else(|e| e.into_inner());
        if now.duration_since(w.start) >= Duration::from_secs(1) {
            Self::close(&mut w, now, self.per_s);
        }
        if w.written < self.per_s {
            w.written += 1;
            true
        } else {
            w.dropped += 1;
            false
        }
    }

    /// Closes the window if a second has passed since it opened, so lines
    /// dropped in a burst are reported even when no RPC follows it.
    fn tick(&self, now: Instant) {
        let mut w = self.window.lock().unwrap_or_else(|e| e.into_inner());
        if now.duration_since(w.start) >= Duration::from_secs(1) {
            Self::close(&mut w, now, self.per_s);
        }
    }

    fn close(w: &mut Window, now: Instant, per_s: u32) {
        if w.dropped > 0 {
            tracing::warn!(
                target: TARGET,
                dropped = w.dropped,
                written = w.written,
                per_s,
                "access log lines dropped over --access-log-per-s"
            );
        }
        *w = Window { start: now, written: 0, dropped: 0 };
    }
}

/// The tower layer that writes the access log, inside [`super::trace`]'s
/// layer (it reads the trace id that one put in the request). `per_s` 0
/// turns the log off. Spawns the task that reports dropped lines: call it
/// inside the server's runtime.
#[derive(Clone)]
pub struct AccessLogLayer {
    budget: Option<Arc<Budget>>,
    tenants: bool,
}

impl AccessLogLayer {
    /// `tenants`: whether to write the tenant (auth is on; under
    /// `--auth none` every request is tenant `default`).
    pub fn new(per_s: u32, tenants: bool) -> AccessLogLayer {
        if per_s == 0 {
            return AccessLogLayer { budget: None, tenants };
        }
        let window = Mutex::new(Window { start: Instant::now(), written: 0, dropped: 0 });
        let budget = Arc::new(Budget { per_s, window });
        tokio::spawn(report_dropped(Arc::downgrade(&budget)));
        AccessLogLayer { budget: Some(budget), tenants }
    }
}

/// Closes the budget's windows each second until the server drops it.
async fn report_dropped(budget: Weak<Budget>) {
    let mut every = tokio::time::interval(Duration::from_secs(1));
    loop {
        every.tick().await;
        let Some(budget) = budget.upgrade() else { return };
        budget.tick(Instant::now());
    }
}

impl<S> tower::Layer<S> for AccessLogLayer {
    type Service = AccessLog<S>;

    fn layer(&self, inner: S) -> AccessLog<S> {
        AccessLog { inner, layer: self.clone() }
    }
}

/// A service whose RPCs are each one access log line.
#[derive(Clone)]
pub struct AccessLog<S> {
    inner: S,
    layer: AccessLogLayer,
}

impl<S, ReqBody> Service<http::Request<ReqBody>> for AccessLog<S>
where
    S: Service<http::Request<ReqBody>, Response = http::Response<Body>> + Clone + Send + 'static,
    S::Future: Send + 'static,
    ReqBody: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<http::Response<Body>, S::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut request: http::Request<ReqBody>) -> Self::Future {
        let clone = self.inner.clone();
        let mut inner = std::mem::replace(&mut self.inner, clone);
        let Some(budget) = self.layer.budget.clone() else {
            return Box::pin(inner.call(request));
        };
        let note = Note::default();
        request.extensions_mut().insert(note.clone());
        let line = Line {
            started: Instant::now(),
            method: request.uri().path().trim_start_matches('/').to_string(),
            trace_id: request.extensions().get::<TraceId>().copied(),
            note,
            tenants: self.layer.tenants,
            budget,
        };
        Box::pin(async move {
            let response = inner.call(request).await?;
            let (parts, body) = response.into_parts();
            // An error is answered in the headers alone (trailers-only).
            let code = parts.headers.get("grpc-status").map(|v| Code::from_bytes(v.as_bytes()));
            let body = Logged { inner: body, code, line: Some(line) };
            Ok(http::Response::from_parts(parts, Body::new(body)))
        })
    }
}

/// The line of one RPC, written once its status is known.
struct Line {
    started: Instant,
    method: String,
    trace_id: Option<TraceId>,
    note: Note,
    tenants: bool,
    budget: Arc<Budget>,
}

impl Line {
    fn write(self, code: Code) {
        if !self.budget.admit(Instant::now()) {
            return;
        }
        let latency_ms = (self.started.elapsed().as_secs_f64() * 1e6).round() / 1e3;
        let noted = self.note.0.lock().unwrap_or_else(|e| e.into_inner());
        tracing::info!(
            target: TARGET,
            method = %self.method,
            code = code_name(code),
            latency_ms,
            map = noted.map.as_deref(),
            flight = noted.flight.as_deref(),
            tenant = noted.tenant.as_deref().filter(|_| self.tenants),
            trace_id = self.trace_id.map(tracing::field::display),
            "rpc"
        );
    }
}

/// A response body that writes its RPC's line at its end: at the
/// trailers (where a gRPC status is sent after messages), at the end of a
/// trailers-only answer, or when the body is dropped unfinished (the
/// client went away: CANCELLED, as the client sees it).
struct Logged {
    inner: Body,
    code: Option<Code>,
    line: Option<Line>,
}

impl Logged {
    fn finish(&mut self, code: Code) {
        if let Some(line) = self.line.take() {
            line.write(code);
        }
    }
}

impl HttpBody for Logged {
    type Data = Bytes;
    type Error = tonic::Status;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, tonic::Status>>> {
        let polled = Pin::new(&mut self.inner).poll_frame(cx);
        match &polled {
            Poll::Ready(Some(Ok(frame))) => {
                if let Some(status) = frame.trailers_ref().and_then(|t| t.get("grpc-status")) {
                    self.finish(Code::from_bytes(status.as_bytes()));
                }
            }
            Poll::Ready(Some(Err(status))) => self.finish(status.code()),
            Poll::Ready(None) => {
                let code = self.code.unwrap_or(Code::Unknown);
                self.finish(code);
            }
            Poll::Pending => {}
        }
        polled
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

impl Drop for Logged {
    fn drop(&mut self) {
        let code = self.code.unwrap_or(Code::Cancelled);
        self.finish(code);
    }
}

/// The canonical name of a gRPC code, as the gRPC docs and grpcurl write it.
pub fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "OK",
        Code::Cancelled => "CANCELLED",
        Code::Unknown => "UNKNOWN",
        Code::InvalidArgument => "INVALID_ARGUMENT",
        Code::DeadlineExceeded => "DEADLINE_EXCEEDED",
        Code::NotFound => "NOT_FOUND",
        Code::AlreadyExists => "ALREADY_EXISTS",
        Code::PermissionDenied => "PERMISSION_DENIED",
        Code::ResourceExhausted => "RESOURCE_EXHAUSTED",
        Code::FailedPrecondition => "FAILED_PRECONDITION",
        Code::Aborted => "ABORTED",
        Code::OutOfRange => "OUT_OF_RANGE",
        Code::Unimplemented => "UNIMPLEMENTED",
        Code::Internal => "INTERNAL",
        Code::Unavailable => "UNAVAILABLE",
        Code::DataLoss => "DATA_LOSS",
        Code::Unauthenticated => "UNAUTHENTICATED",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_writes_per_s_lines_a_second_and_counts_the_rest() {
        let t0 = Instant::now();
        let budget = Budget { per_s: 3, window: Mutex::new(Window { start: t0, written: 0, dropped: 0 }) };
        let admitted = (0..10).filter(|_| budget.admit(t0)).count();
        assert_eq!(admitted, 3);
        assert_eq!(budget.window.lock().unwrap().dropped, 7);
        // Still the same second: the window stays.
        budget.tick(t0 + Duration::from_millis(999));
        assert_eq!(budget.window.lock().unwrap().dropped, 7);
        // The next second opens a fresh window.
        budget.tick(t0 + Duration::from_secs(1));
        let w = budget.window.lock().unwrap();
        assert_eq!((w.written, w.dropped), (0, 0));
        drop(w);
        assert!(budget.admit(t0 + Duration::from_millis(1500)));
    }

    #[test]
    fn every_code_has_its_canonical_name() {
        for n in 0..=16 {
            let name = code_name(Code::from_i32(n));
            assert!(name.chars().all(|c| c.is_ascii_uppercase() || c == '_'), "{n}: {name}");
        }
        assert_eq!(code_name(Code::from_bytes(b"5")), "NOT_FOUND");
    }
}
