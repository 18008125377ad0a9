//! The server's logs as an operator reads them (docs/observability.md): text
//! or JSON lines on stderr, colour only on a terminal and never under
//! `NO_COLOR`, the HTTP/2 and RPC libraries' internals held at `--log-deps`
//! whatever `--log` asks of ours, fatal start-up errors in the format the
//! other lines have, and the optional OTLP export of the spans.

use opentelemetry_sdk::trace::SdkTracerProvider;
use opentelemetry_sdk::Resource;
use std::ffi::OsString;
use std::io::IsTerminal as _;
use tracing::Level;
use tracing_subscriber::filter::{EnvFilter, LevelFilter, Targets};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::time::{FormatTime as _, SystemTime};
use tracing_subscriber::layer::SubscriberExt as _;
use tracing_subscriber::util::SubscriberInitExt as _;
use tracing_subscriber::{Layer, Registry};

/// The crates beneath the service whose debug logs are their own
/// internals (h2 logs every frame, hyper every connection state): they
/// stay at `--log-deps` unless `--log` names them itself.
pub const DEPENDENCIES: &[&str] = &[
    "h2",
    "hyper",
    "hyper_util",
    "tower",
    "tonic",
    "tonic_health",
    "tonic_reflection",
    "rustls",
    "tokio_rustls",
    "mio",
    "want",
    "opentelemetry",
    "opentelemetry_sdk",
    "opentelemetry_otlp",
];

/// How the logs are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    Text,
    /// One JSON object per line (tracing-subscriber's JSON format).
    Json,
}

impl LogFormat {
    pub fn parse(name: &str) -> LogFormat {
        if name == "json" {
            LogFormat::Json
        } else {
            LogFormat::Text
        }
    }
}

/// The filter of `--log` (`ours`) with every [`DEPENDENCIES`] crate it does
/// not name held at `deps`. A crate's own directive is more specific than
/// a bare level, so `--log debug` leaves h2 at `deps`.
pub fn filter(ours: &str, deps: &str) -> anyhow::Result<EnvFilter> {
    let deps: LevelFilter = deps
        .parse()
        .map_err(|_| anyhow::anyhow!("--log-deps: {deps:?} is not a level (off, error .. trace)"))?;
    let mut directives: Vec<String> = DEPENDENCIES
        .iter()
        .filter(|dep| !names_target(ours, dep))
        .map(|dep| format!("{dep}={deps}"))
        .collect();
    directives.push(ours.to_string());
    EnvFilter::try_new(directives.join(",")).map_err(|e| anyhow::anyhow!("--log {ours:?}: {e}"))
}

/// Whether a directive of `filter` is about `target` or one of its modules.
fn names_target(filter: &str, target: &str) -> bool {
    filter.split(',').any(|directive| {
        let name = directive.split(['=', '[']).next().unwrap_or_default().trim();
        name == target || name.strip_prefix(target).is_some_and(|rest| rest.starts_with("::"))
    })
}

/// Whether to colour the text logs: only on a terminal, and not when
/// `NO_COLOR` is set to anything but the empty string (no-color.org).
pub fn colour(terminal: bool, no_color: Option<OsString>) -> bool {
    terminal && no_color.is_none_or(|v| v.is_empty())
}

/// Sets up the process's logs: `format` on stderr through `filter`, and
/// `extra` (the OTLP export of the spans, with its own filter) beside it.
pub fn init(
    format: LogFormat,
    filter: EnvFilter,
    extra: Option<Box<dyn Layer<Registry> + Send + Sync>>,
) -> anyhow::Result<()> {
    let ansi = colour(std::io::stderr().is_terminal(), std::env::var_os("NO_COLOR"));
    let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    let fmt = match format {
        LogFormat::Json => fmt.json().boxed(),
        LogFormat::Text => fmt.with_ansi(ansi).boxed(),
    };
    let mut layers = vec![fmt.with_filter(filter).boxed()];
    layers.extend(extra);
    tracing_subscriber::registry().with(layers).try_init().map_err(|e| anyhow::anyhow!("logging: {e}"))
}

/// The OTLP export of the service's spans to the collector at `endpoint`
/// (gRPC, `http://host:port`): the layer that hands `tig_planner`'s spans
/// to OpenTelemetry, and the provider that batches and sends them (shut it
/// down at exit to send the last batch). Call it inside the runtime the
/// exporter's tonic channel is to run on.
pub fn otlp(endpoint: &str) -> anyhow::Result<(Box<dyn Layer<Registry> + Send + Sync>, SdkTracerProvider)> {
    use opentelemetry::trace::TracerProvider as _;
    use opentelemetry_otlp::WithExportConfig as _;
    let uri: tonic::codegen::http::Uri = endpoint.parse().map_err(|e| {
        anyhow::anyhow!("--otlp-endpoint {endpoint:?}: {e} (a URL like http://127.0.0.1:4317)")
    })?;
    match (uri.scheme_str(), uri.authority()) {
        (Some("http"), Some(_)) => {}
        (Some("https"), _) => anyhow::bail!(
            "--otlp-endpoint {endpoint:?}: TLS to the collector is not supported; send to a local \
             collector or sidecar over http://"
        ),
        _ => anyhow::bail!("--otlp-endpoint {endpoint:?}: not a URL like http://127.0.0.1:4317"),
    }
    let exporter = opentelemetry_otlp::SpanExporter::builder()
        .with_tonic()
        .with_endpoint(endpoint)
        .build()
        .map_err(|e| anyhow::anyhow!("--otlp-endpoint {endpoint:?}: {e}"))?;
    let provider = SdkTracerProvider::builder()
        .with_batch_exporter(exporter)
        .with_resource(Resource::builder().with_service_name("tig-planner").build())
        .build();
    // The service's own spans (`rpc`, `plan`), not the libraries' beneath it.
    let ours = Targets::new().with_target("tig_planner", Level::INFO);
    let layer = tracing_opentelemetry::layer().with_tracer(provider.tracer("tig-planner")).with_filter(ours);
    Ok((layer.boxed(), provider))
}

/// A fatal error as one JSON line in the shape of the JSON logs, with the
/// run's `status` (docs/cli.md). Written past every filter: `--log off`
/// silences the logs, not the reason the server did not start.
pub fn fatal_json(message: &str, status: &str) -> String {
    let mut timestamp = String::new();
    let _ = SystemTime.format_time(&mut Writer::new(&mut timestamp));
    serde_json::json!({
        "timestamp": timestamp,
        "level": "ERROR",
        "fields": { "message": message, "status": status },
        "target": "tig",
    })
    .to_string()
}

/// Whether a `tig serve` command line asks for JSON logs, by flag or by
/// `TIG_LOG_FORMAT` (`env`), for a command line that did not parse.
pub fn json_requested(args: impl IntoIterator<Item = OsString>, env: Option<OsString>) -> bool {
    let args: Vec<OsString> = args.into_iter().skip(1).take_while(|a| a != "--").collect();
    if args.iter().find(|a| !a.to_string_lossy().starts_with('-')).is_none_or(|a| a != "serve") {
        return false;
    }
    let mut flag = None;
    for (i, arg) in args.iter().enumerate() {
        let arg = arg.to_string_lossy();
        if let Some(v) = arg.strip_prefix("--log-format=") {
            flag = Some(v.to_string());
        } else if arg == "--log-format" {
            flag = args.get(i + 1).map(|v| v.to_string_lossy().into_owned());
        }
    }
    match flag {
        Some(v) => v == "json",
        None => env.is_some_and(|v| v == "json"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_stay_at_their_level_unless_named() {
        let f = filter("debug", "warn").unwrap().to_string();
        assert!(f.contains("h2=warn") && f.contains("hyper=warn") && f.contains("tonic=warn"), "{f}");
        // Named in --log: that directive alone decides, module paths included.
        let f = filter("info,h2::codec=trace,hyper=debug", "warn").unwrap().to_string();
        assert!(!f.contains("h2=warn") && !f.contains("hyper=warn") && f.contains("tower=warn"), "{f}");
        assert!(!names_target("hyper_util=debug", "hyper") && names_target("hyper_util=debug", "hyper_util"));
        assert!(filter("info", "loud").is_err());
        assert!(filter("info,[", "warn").is_err());
    }

    #[test]
    fn an_otlp_endpoint_is_an_http_url() {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let _inside = runtime.enter();
        for bad in ["collector:4317", "not a url", "https://collector:4317", "/v1/traces"] {
            assert!(otlp(bad).is_err(), "{bad}");
        }
        // Nothing listens there: the exporter connects lazily, so start-up does not wait for it.
        let (_, provider) = otlp("http://127.0.0.1:9").unwrap();
        let _ = provider.shutdown();
    }

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(colour(true, None));
        assert!(colour(true, Some("".into())));
        assert!(!colour(true, Some("1".into())));
        assert!(!colour(false, None));
    }

    #[test]
    fn json_is_requested_by_flag_or_environment_for_serve_only() {
        let args = |s: &str| s.split(' ').map(OsString::from).collect::<Vec<_>>();
        assert!(json_requested(args("tig serve --log-format json --max-maps x"), None));
        assert!(json_requested(args("tig serve --max-maps=x --log-format=json"), None));
        assert!(json_requested(args("tig serve --max-maps x"), Some("json".into())));
        assert!(!json_requested(args("tig serve --log-format text"), Some("json".into())));
        assert!(!json_requested(args("tig plan --log-format json"), None));
        assert!(!json_requested(args("tig serve -- --log-format json"), None));
        let line: serde_json::Value = serde_json::from_str(&fatal_json("cannot listen", "invalid")).unwrap();
        assert_eq!(line["fields"]["message"], "cannot listen");
        assert_eq!(
            (line["level"].as_str(), line["fields"]["status"].as_str()),
            (Some("ERROR"), Some("invalid"))
        );
    }
}
