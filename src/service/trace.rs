//! Each RPC's trace: the span `rpc` every log line of the request is
//! written in, the W3C trace context (`traceparent`) a client sent as its
//! parent, and the trace id that span carries, which the response returns
//! in its `tig-trace-id` header.
//!
//! With OTLP export on (`tig serve --otlp-endpoint`, docs/observability.md)
//! the span is an OpenTelemetry span too: a client's `traceparent` is its
//! remote parent, and its trace id is the one the exporter sends. Without
//! export the id is the client's, or a new random one, so a request's log
//! lines can be found by the id its caller was given either way.

use opentelemetry::trace::{
    SpanContext, SpanId, TraceContextExt as _, TraceFlags, TraceId as OtelTraceId, TraceState,
};
use opentelemetry_sdk::trace::{IdGenerator as _, RandomIdGenerator};
use std::fmt;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use tonic::codegen::http;
use tower::Service;
use tracing::Instrument as _;
use tracing_opentelemetry::OpenTelemetrySpanExt as _;

/// The response header that carries the request's trace id.
pub const TRACE_ID_HEADER: &str = "tig-trace-id";

/// A W3C trace id (16 bytes, written as 32 lowercase hex digits), in the
/// request's extensions for the layers and handlers after this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TraceId(pub [u8; 16]);

impl fmt::Display for TraceId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

/// A `traceparent` header (W3C Trace Context, level 1): the caller's
/// trace, and its span this request is a child of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TraceParent {
    pub trace_id: [u8; 16],
    pub span_id: [u8; 8],
    pub sampled: bool,
}

/// Reads a `traceparent` value: `version-traceid-parentid-flags` in
/// lowercase hex. A malformed one, version `ff`, or an all-zero id is no
/// parent (the spec's rule: start a new trace), never an error to the
/// caller. A version above 00 may append fields after a `-`; 00 may not.
pub fn parse_traceparent(value: &str) -> Option<TraceParent> {
    let value = value.trim_matches([' ', '\t']);
    if !value.is_ascii() || value.len() < 55 {
        return None;
    }
    let (head, rest) = value.split_at(55);
    let [version] = hex::<1>(&head[0..2])?;
    let dashes = [2, 35, 52].iter().all(|&i| head.as_bytes()[i] == b'-');
    let tail_ok = rest.is_empty() || (version != 0 && rest.starts_with('-'));
    if version == 0xff || !dashes || !tail_ok {
        return None;
    }
    let trace_id = hex::<16>(&head[3..35])?;
    let span_id = hex::<8>(&head[36..52])?;
    let [flags] = hex::<1>(&head[53..55])?;
    if trace_id == [0; 16] || span_id == [0; 8] {
        return None;
    }
    Some(TraceParent { trace_id, span_id, sampled: flags & 1 == 1 })
}

/// `N` bytes from exactly `2 N` lowercase hex digits.
fn hex<const N: usize>(digits: &str) -> Option<[u8; N]> {
    let digits = digits.as_bytes();
    if digits.len() != 2 * N {
        return None;
    }
    let mut out = [0u8; N];
    for (byte, pair) in out.iter_mut().zip(digits.chunks(2)) {
        let nibble = |c: u8| match c {
            b'0'..=b'9' => Some(c - b'0'),
            b'a'..=b'f' => Some(c - b'a' + 10),
            _ => None,
        };
        *byte = nibble(pair[0])? << 4 | nibble(pair[1])?;
    }
    Some(out)
}

/// Makes `span` continue `parent`'s trace and returns the span's trace id:
/// the exported one when OpenTelemetry is on (the parent's, or the one
/// the SDK started), else the parent's or a new random id.
fn continue_trace(span: &tracing::Span, parent: Option<TraceParent>) -> TraceId {
    if let Some(p) = parent {
        let flags = if p.sampled { TraceFlags::SAMPLED } else { TraceFlags::default() };
        let remote = SpanContext::new(
            OtelTraceId::from_bytes(p.trace_id),
            SpanId::from_bytes(p.span_id),
            flags,
            true,
            TraceState::default(),
        );
        // Without the OpenTelemetry layer (no --otlp-endpoint) there is
        // nothing to parent: the id below is the parent's all the same.
        let _ = span.set_parent(opentelemetry::Context::new().with_remote_span_context(remote));
    }
    let exported = span.context().span().span_context().trace_id();
    if exported != OtelTraceId::INVALID {
        return TraceId(exported.to_bytes());
    }
    match parent {
        Some(p) => TraceId(p.trace_id),
        None => TraceId(RandomIdGenerator::default().new_trace_id().to_bytes()),
    }
}

/// The tower layer that opens each request's `rpc` span (see the module
/// docs). Outermost, so the access log and every handler run inside it.
#[derive(Debug, Clone, Copy, Default)]
pub struct TraceLayer;

impl<S> tower::Layer<S> for TraceLayer {
    type Service = Traced<S>;

    fn layer(&self, inner: S) -> Traced<S> {
        Traced { inner }
    }
}

/// A service whose requests each run in their own `rpc` span.
#[derive(Debug, Clone)]
pub struct Traced<S> {
    inner: S,
}

impl<S, ReqBody, ResBody> Service<http::Request<ReqBody>> for Traced<S>
where
    S: Service<http::Request<ReqBody>, Response = http::Response<ResBody>> + Clone + Send + 'static,
    S::Future: Send + 'static,
    ReqBody: Send + 'static,
{
    type Response = http::Response<ResBody>;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, S::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut request: http::Request<ReqBody>) -> Self::Future {
        let parent =
            request.headers().get("traceparent").and_then(|v| v.to_str().ok()).and_then(parse_traceparent);
        let span =
            tracing::info_span!("rpc", method = %request.uri().path(), trace_id = tracing::field::Empty);
        let trace_id = continue_trace(&span, parent);
        span.record("trace_id", tracing::field::display(trace_id));
        request.extensions_mut().insert(trace_id);
        // The clone that was made ready is the one that serves (tower's
        // rule for a service called from a future).
        let clone = self.inner.clone();
        let mut inner = std::mem::replace(&mut self.inner, clone);
        Box::pin(
            async move {
                let mut response = inner.call(request).await?;
                let value = http::HeaderValue::from_str(&trace_id.to_string())
                    .expect("hex digits are a valid header value");
                response.headers_mut().insert(TRACE_ID_HEADER, value);
                Ok(response)
            }
            .instrument(span),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "00-4bf92f3577b34da6a3ce929d0e0e4736-00f067aa0ba902b7-01";

    #[test]
    fn a_valid_traceparent_is_read() {
        let p = parse_traceparent(GOOD).unwrap();
        assert_eq!(TraceId(p.trace_id).to_string(), "4bf92f3577b34da6a3ce929d0e0e4736");
        assert_eq!(p.span_id, [0x00, 0xf0, 0x67, 0xaa, 0x0b, 0xa9, 0x02, 0xb7]);
        assert!(p.sampled);
        assert!(!parse_traceparent(&GOOD.replace("-01", "-00")).unwrap().sampled);
        // A later version may carry more fields; 00 may not.
        assert!(parse_traceparent(&format!("01{}-extra", &GOOD[2..])).is_some());
        assert!(parse_traceparent(&format!("{GOOD}-extra")).is_none());
    }

    #[test]
    fn a_malformed_traceparent_is_no_parent() {
        let zero_trace = "00-00000000000000000000000000000000-00f067aa0ba902b7-01";
        let zero_span = "00-4bf92f3577b34da6a3ce929d0e0e4736-0000000000000000-01";
        for bad in [
            "",
            "garbage",
            zero_trace,
            zero_span,
            &GOOD.replace("00-", "ff-"),
            &GOOD.to_uppercase(),
            &GOOD.replace('-', "_"),
            &GOOD[..54],
            &GOOD.replace("4bf9", "4bfé"),
            &GOOD.replace("4bf9", "4bfz"),
        ] {
            assert_eq!(parse_traceparent(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn without_a_parent_or_exporter_each_request_gets_a_new_id() {
        let span = tracing::Span::none();
        let a = continue_trace(&span, None);
        let b = continue_trace(&span, None);
        assert_ne!(a, b);
        assert_ne!(a.0, [0; 16]);
        let parent = parse_traceparent(GOOD).unwrap();
        assert_eq!(continue_trace(&span, Some(parent)), TraceId(parent.trace_id));
    }
}
