//! `tig serve`: the gRPC server, its state durable in `--data-dir` (redb, the
//! default) or in memory (`--store memory`). Every flag has an environment
//! variable (`TIG_*`), for containers.

use super::connect::read_pem;
use super::logging::{self, LogFormat};
use super::report::Status;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;
#[cfg(unix)]
use tig_planner::service::auth::reload_on_sighup;
use tig_planner::service::auth::{AuthMode, JwtVerifier, TokensFile};
use tig_planner::service::config::default_plan_slots;
use tig_planner::service::metrics::Metrics;
use tig_planner::service::quota::{QuotaConfig, QuotaFile, QuotaLimits};
use tig_planner::service::storage::StoreChoice;
use tig_planner::service::tls::TlsPem;
use tig_planner::service::{self, ServiceConfig};

#[derive(clap::Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port; the chosen address is logged).
    #[arg(long, env = "TIG_ADDR", default_value = "127.0.0.1:50051")]
    addr: String,
    /// Log format: text or json (one JSON object per line).
    #[arg(long, env = "TIG_LOG_FORMAT", default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
    /// Log filter (tracing-subscriber EnvFilter syntax), e.g. info or tig_planner=debug.
    #[arg(long, env = "TIG_LOG", default_value = "info")]
    log: String,
    /// Level of the HTTP/2, gRPC and TLS libraries' own logs (h2, hyper, tower, tonic, rustls),
    /// whatever --log says, unless --log names the crate itself (e.g. --log info,h2=debug).
    #[arg(long, env = "TIG_LOG_DEPS", default_value = "warn")]
    log_deps: String,
    /// Where maps, versions, flights and request ids are kept: redb (on disk in --data-dir, every
    /// acknowledged write fsynced) or memory (lost when the server stops).
    #[arg(long, env = "TIG_STORE", default_value = "redb", value_parser = ["redb", "memory"])]
    store: String,
    /// The directory of the redb store (created if missing; one server at a time: it is locked).
    #[arg(long, env = "TIG_DATA_DIR", default_value = "tig-data")]
    data_dir: PathBuf,
    /// Map sessions at most.
    #[arg(long, env = "TIG_MAX_MAPS", default_value_t = ServiceConfig::default().max_maps)]
    max_maps: usize,
    /// Obstacles per map (stored or inline) at most.
    #[arg(long, env = "TIG_MAX_OBSTACLES", default_value_t = ServiceConfig::default().max_obstacles)]
    max_obstacles: usize,
    /// Active flights at most.
    #[arg(long, env = "TIG_MAX_FLIGHTS", default_value_t = ServiceConfig::default().max_flights)]
    max_flights: usize,
    /// Open watch streams at most.
    #[arg(long, env = "TIG_MAX_WATCHERS", default_value_t = ServiceConfig::default().max_watchers)]
    max_watchers: usize,
    /// Largest request message, bytes.
    #[arg(long, env = "TIG_MAX_MESSAGE_BYTES", default_value_t = ServiceConfig::default().max_message_bytes)]
    max_message_bytes: usize,
    /// Versions of each map kept for planning at an older version (also what a restart restores).
    #[arg(long, env = "TIG_MAX_VERSIONS", default_value_t = ServiceConfig::default().max_versions)]
    max_versions: usize,
    /// Events buffered per watch stream before a slow watcher gets RESYNC.
    #[arg(long, env = "TIG_WATCH_BUFFER", default_value_t = ServiceConfig::default().watch_buffer)]
    watch_buffer: usize,
    /// Events kept per map for watches that resume with after_seq; from further back they get RESYNC and snapshots.
    #[arg(long, env = "TIG_EVENT_HISTORY", default_value_t = ServiceConfig::default().event_history)]
    event_history: usize,
    /// Events of one flight a WatchFlight resume with after_seq can be given; from further back it gets RESYNC and a snapshot.
    #[arg(long, env = "TIG_FLIGHT_EVENT_HISTORY", default_value_t = ServiceConfig::default().flight_event_history)]
    flight_event_history: usize,
    /// Longest a request may take, milliseconds (caps the client's deadline).
    #[arg(long, env = "TIG_REQUEST_TIMEOUT_MS", default_value_t = 30_000)]
    request_timeout_ms: u64,
    /// PlannerService requests in progress at once; more are shed with RESOURCE_EXHAUSTED (health and reflection are not counted).
    #[arg(long, env = "TIG_CONCURRENCY_LIMIT", default_value_t = ServiceConfig::default().concurrency_limit)]
    concurrency_limit: usize,
    /// Expansion budget of each background flight replan.
    #[arg(long, env = "TIG_FLIGHT_MAX_EXPANSIONS", default_value_t = ServiceConfig::default().flight_max_expansions)]
    flight_max_expansions: usize,
    /// How long shutdown waits for requests and streams, milliseconds.
    #[arg(long, env = "TIG_DRAIN_TIMEOUT_MS", default_value_t = 10_000)]
    drain_timeout_ms: u64,
    /// Memory for PlanPath answers kept for repeated queries, MiB (0: no plan cache).
    #[arg(long, env = "TIG_PLAN_CACHE_MB", default_value_t = 64)]
    plan_cache_mb: usize,
    /// PlanPath computations at once (default: two per core); more wait, within their deadline.
    #[arg(long, env = "TIG_PLAN_WORKERS", default_value_t = tig_planner::service::config::default_plan_workers())]
    plan_workers: usize,
    /// How long the answer to a write sent with a request_id is remembered for its retries, seconds.
    #[arg(long, env = "TIG_REQUEST_ID_TTL_S", default_value_t = 600)]
    request_id_ttl_s: u64,
    /// Memory for those answers, MiB; the oldest leave first (0: ids are checked, not remembered).
    #[arg(long, env = "TIG_REQUEST_ID_CACHE_MB", default_value_t = 64)]
    request_id_cache_mb: usize,
    /// Ping each HTTP/2 connection this often, milliseconds (0: never); a peer that does not
    /// answer within --http2-keepalive-timeout-ms is dropped and its streams and slots released.
    #[arg(long, env = "TIG_HTTP2_KEEPALIVE_INTERVAL_MS", default_value_t = 20_000)]
    http2_keepalive_interval_ms: u64,
    /// How long a keep-alive ping may go unanswered, milliseconds.
    #[arg(long, env = "TIG_HTTP2_KEEPALIVE_TIMEOUT_MS", default_value_t = 10_000)]
    http2_keepalive_timeout_ms: u64,
    /// Serve TLS with this certificate chain (PEM: the server's certificate first); needs --tls-key.
    #[arg(long, env = "TIG_TLS_CERT")]
    tls_cert: Option<PathBuf>,
    /// The private key of --tls-cert (PEM).
    #[arg(long, env = "TIG_TLS_KEY")]
    tls_key: Option<PathBuf>,
    /// Mutual TLS: accept only clients whose certificate this CA (PEM) signed; needs --tls-cert.
    #[arg(long, env = "TIG_TLS_CLIENT_CA")]
    tls_client_ca: Option<PathBuf>,
    /// How planner requests are authenticated: none (tenant `default`, every scope; for loopback),
    /// jwt (bearer JWTs, --jwt-*) or tokens (static tokens, --tokens-file). Health and reflection are open.
    #[arg(long, env = "TIG_AUTH", default_value = "none", value_parser = ["none", "jwt", "tokens"])]
    auth: String,
    /// With --auth jwt: the required `iss` claim.
    #[arg(long, env = "TIG_JWT_ISSUER")]
    jwt_issuer: Option<String>,
    /// With --auth jwt: the required `aud` claim (one of the token's audiences).
    #[arg(long, env = "TIG_JWT_AUDIENCE")]
    jwt_audience: Option<String>,
    /// With --auth jwt: the verification key, a PEM public key (RSA, P-256, Ed25519) or a JWKS file.
    #[arg(long, env = "TIG_JWT_KEY")]
    jwt_key: Option<PathBuf>,
    /// With --auth jwt: the claim that names the tenant.
    #[arg(long, env = "TIG_JWT_TENANT_CLAIM", default_value = "tenant")]
    jwt_tenant_claim: String,
    /// With --auth tokens: the tokens file (docs/service.md, Authentication), reloaded on SIGHUP.
    #[arg(long, env = "TIG_TOKENS_FILE")]
    tokens_file: Option<PathBuf>,
    /// Per-tenant quota: map sessions one tenant may hold (0: no quota; --max-maps still bounds the
    /// server). Every --quota-* left unset is the shared-service default under --auth jwt|tokens
    /// (docs/service.md, Quotas) and no quota under --auth none (one tenant: the --max-* limits).
    #[arg(long, env = "TIG_QUOTA_MAPS")]
    quota_maps: Option<usize>,
    /// Per-tenant quota: obstacles in one map of a tenant (0: no quota).
    #[arg(long, env = "TIG_QUOTA_OBSTACLES")]
    quota_obstacles: Option<usize>,
    /// Per-tenant quota: active flights of one tenant (0: no quota).
    #[arg(long, env = "TIG_QUOTA_FLIGHTS")]
    quota_flights: Option<usize>,
    /// Per-tenant quota: open watch streams of one tenant (0: no quota).
    #[arg(long, env = "TIG_QUOTA_WATCHERS")]
    quota_watchers: Option<usize>,
    /// Per-tenant quota: PlanPath requests per second, sustained (0: no rate limit); over it,
    /// RESOURCE_EXHAUSTED with a tig-retry-after-ms trailer.
    #[arg(long, env = "TIG_QUOTA_PLANS_PER_S")]
    quota_plans_per_s: Option<f64>,
    /// Per-tenant quota: PlanPath requests a tenant may send at once after being idle (>= 1).
    #[arg(long, env = "TIG_QUOTA_PLAN_BURST")]
    quota_plan_burst: Option<u32>,
    /// Per-tenant quota: PlanPath computations of one tenant at once (default: half of
    /// --plan-workers, rounded up; 0: all of them).
    #[arg(long, env = "TIG_QUOTA_PLAN_SLOTS")]
    quota_plan_slots: Option<usize>,
    /// Export the tracing spans (one `rpc` span per request, `plan` inside PlanPath) over OTLP/gRPC
    /// to this collector, e.g. http://127.0.0.1:4317 (off when unset).
    #[arg(long, env = "TIG_OTLP_ENDPOINT")]
    otlp_endpoint: Option<String>,
    /// Access log lines per second at most (one line per RPC at info, target tig::access); the
    /// lines over it are counted and one summary line a second says how many (0: no access log).
    #[arg(long, env = "TIG_ACCESS_LOG_PER_S", default_value_t = ServiceConfig::default().access_log_per_s)]
    access_log_per_s: u32,
    /// Per-tenant overrides of the --quota-* values (JSON, docs/service.md, Quotas), reloaded on SIGHUP.
    #[arg(long, env = "TIG_QUOTA_FILE")]
    quota_file: Option<PathBuf>,
    /// Serve Prometheus metrics at http://HOST:PORT/metrics, a plain HTTP listener of its own
    /// (docs/metrics.md); off when unset. Port 0 picks a free port (logged).
    #[arg(long, env = "TIG_METRICS_ADDR", value_name = "HOST:PORT")]
    metrics_addr: Option<String>,
}

impl ServeArgs {
    fn config(&self) -> anyhow::Result<ServiceConfig> {
        Ok(ServiceConfig {
            max_maps: self.max_maps,
            max_obstacles: self.max_obstacles,
            max_flights: self.max_flights,
            max_watchers: self.max_watchers,
            max_message_bytes: self.max_message_bytes,
            max_versions: self.max_versions,
            watch_buffer: self.watch_buffer,
            event_history: self.event_history,
            flight_event_history: self.flight_event_history,
            request_timeout: Duration::from_millis(self.request_timeout_ms),
            concurrency_limit: self.concurrency_limit,
            flight_max_expansions: self.flight_max_expansions,
            drain_timeout: Duration::from_millis(self.drain_timeout_ms),
            plan_cache_bytes: self.plan_cache_mb.saturating_mul(1024 * 1024),
            plan_workers: self.plan_workers.max(1),
            request_id_ttl: Duration::from_secs(self.request_id_ttl_s),
            request_id_cache_bytes: self.request_id_cache_mb.saturating_mul(1024 * 1024),
            http2_keepalive_interval: (self.http2_keepalive_interval_ms > 0)
                .then(|| Duration::from_millis(self.http2_keepalive_interval_ms)),
            http2_keepalive_timeout: Duration::from_millis(self.http2_keepalive_timeout_ms),
            tls: self.tls()?,
            store: match self.store.as_str() {
                "memory" => StoreChoice::Memory,
                _ => StoreChoice::Redb(self.data_dir.clone()),
            },
            auth: self.auth()?,
            quotas: self.quotas()?,
            metrics: if self.metrics_addr.is_some() { Metrics::new() } else { Metrics::default() },
            access_log_per_s: self.access_log_per_s,
        })
    }

    /// The quota defaults from the flags, and the override file read and
    /// checked before the server starts.
    fn quotas(&self) -> anyhow::Result<QuotaConfig> {
        // Quotas keep tenants from each other; a server of one tenant
        // (`--auth none`) has only its `--max-*` limits unless asked.
        let (base, slots) = match self.auth.as_str() {
            "none" => (QuotaLimits::UNLIMITED, 0),
            _ => (QuotaLimits::DEFAULT, default_plan_slots(self.plan_workers.max(1))),
        };
        let defaults = QuotaLimits {
            maps: self.quota_maps.unwrap_or(base.maps),
            obstacles: self.quota_obstacles.unwrap_or(base.obstacles),
            flights: self.quota_flights.unwrap_or(base.flights),
            watchers: self.quota_watchers.unwrap_or(base.watchers),
            plans_per_s: self.quota_plans_per_s.unwrap_or(base.plans_per_s),
            plan_burst: self.quota_plan_burst.unwrap_or(base.plan_burst),
            plan_slots: self.quota_plan_slots.unwrap_or(slots),
        };
        anyhow::ensure!(
            defaults.plans_per_s.is_finite() && defaults.plans_per_s >= 0.0,
            "--quota-plans-per-s must be a number >= 0, got {}",
            defaults.plans_per_s
        );
        anyhow::ensure!(defaults.plan_burst >= 1, "--quota-plan-burst must be at least 1");
        let file = self.quota_file.as_deref().map(QuotaFile::load).transpose()?.map(Arc::new);
        Ok(QuotaConfig { defaults, file })
    }

    /// The auth mode, its key or tokens read and checked before the server
    /// listens; a flag of another mode is a mistake, not ignored.
    fn auth(&self) -> anyhow::Result<AuthMode> {
        let jwt_flags = self.jwt_issuer.is_some() || self.jwt_audience.is_some() || self.jwt_key.is_some();
        match self.auth.as_str() {
            "jwt" => {
                anyhow::ensure!(self.tokens_file.is_none(), "--tokens-file needs --auth tokens");
                let (Some(issuer), Some(audience), Some(key)) =
                    (&self.jwt_issuer, &self.jwt_audience, &self.jwt_key)
                else {
                    anyhow::bail!("--auth jwt needs --jwt-issuer, --jwt-audience and --jwt-key");
                };
                Ok(AuthMode::Jwt(Arc::new(JwtVerifier::from_file(
                    key,
                    issuer,
                    audience,
                    &self.jwt_tenant_claim,
                )?)))
            }
            "tokens" => {
                anyhow::ensure!(!jwt_flags, "--jwt-issuer, --jwt-audience and --jwt-key need --auth jwt");
                let file = self
                    .tokens_file
                    .as_ref()
                    .ok_or_else(|| anyhow::anyhow!("--auth tokens needs --tokens-file"))?;
                Ok(AuthMode::Tokens(Arc::new(TokensFile::load(file)?)))
            }
            _ => {
                anyhow::ensure!(
                    !jwt_flags && self.tokens_file.is_none(),
                    "--jwt-* and --tokens-file need --auth jwt or --auth tokens"
                );
                Ok(AuthMode::None)
            }
        }
    }

    /// The TLS files, read and checked: a missing half or a bad file stops
    /// the server before it listens.
    fn tls(&self) -> anyhow::Result<Option<TlsPem>> {
        let (cert, key) = match (&self.tls_cert, &self.tls_key) {
            (None, None) => {
                anyhow::ensure!(
                    self.tls_client_ca.is_none(),
                    "--tls-client-ca needs --tls-cert and --tls-key (mutual TLS is TLS first)"
                );
                return Ok(None);
            }
            (Some(cert), Some(key)) => (cert, key),
            (Some(_), None) => {
                anyhow::bail!("--tls-cert needs --tls-key (TIG_TLS_KEY): the certificate's private key")
            }
            (None, Some(_)) => {
                anyhow::bail!("--tls-key needs --tls-cert (TIG_TLS_CERT): the certificate it belongs to")
            }
        };
        let pem = TlsPem {
            cert: read_pem("--tls-cert", cert)?,
            key: read_pem("--tls-key", key)?,
            client_ca: self.tls_client_ca.as_deref().map(|ca| read_pem("--tls-client-ca", ca)).transpose()?,
        };
        pem.check()?;
        Ok(Some(pem))
    }
}

/// Resolves on SIGINT or SIGTERM.
async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                let _ = interrupt.await;
                return;
            }
        };
        tokio::select! {
            _ = interrupt => tracing::info!("SIGINT"),
            _ = term.recv() => tracing::info!("SIGTERM"),
        }
    }
    #[cfg(not(unix))]
    {
        let _ = interrupt.await;
    }
}

/// Serves until SIGINT or SIGTERM. A failure to start is the run's error,
/// which under `--log-format json` is one JSON line on stderr like every
/// other log line (exit 1) rather than the plain `tig: ...` line.
pub fn run(args: &ServeArgs) -> anyhow::Result<ExitCode> {
    match serve(args) {
        Err(e) if LogFormat::parse(&args.log_format) == LogFormat::Json => {
            eprintln!("{}", logging::fatal_json(&format!("{e:#}"), Status::Invalid.as_str()));
            Ok(Status::Invalid.exit())
        }
        result => result.map(|()| ExitCode::SUCCESS),
    }
}

fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    // The OTLP exporter's channel runs on this runtime.
    let inside = runtime.enter();
    let (export, provider) = match args.otlp_endpoint.as_deref().map(logging::otlp).transpose()? {
        Some((layer, provider)) => (Some(layer), Some(provider)),
        None => (None, None),
    };
    let format = LogFormat::parse(&args.log_format);
    logging::init(format, logging::filter(&args.log, &args.log_deps)?, export)?;
    if let Some(endpoint) = &args.otlp_endpoint {
        tracing::info!(endpoint = %endpoint, "exporting spans over OTLP");
    }
    let config = args.config()?;
    let served = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(&args.addr)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", args.addr))?;
        tracing::info!(addr = %listener.local_addr()?, "listening");
        if let Some(addr) = &args.metrics_addr {
            let metrics = tokio::net::TcpListener::bind(addr)
                .await
                .map_err(|e| anyhow::anyhow!("cannot listen on --metrics-addr {addr}: {e}"))?;
            tracing::info!(addr = %metrics.local_addr()?, "serving metrics at /metrics");
            // Ends with the runtime, after the server has stopped.
            tokio::spawn(service::metrics::http::serve(metrics, config.metrics.clone()));
        }
        #[cfg(unix)]
        {
            let sighup = |e: std::io::Error| anyhow::anyhow!("cannot listen for SIGHUP: {e}");
            if let AuthMode::Tokens(file) = &config.auth {
                reload_on_sighup(file.clone()).map_err(sighup)?;
            }
            if let Some(file) = &config.quotas.file {
                reload_on_sighup(file.clone()).map_err(sighup)?;
            }
        }
        service::run(listener, config, shutdown_signal()).await?;
        anyhow::Ok(())
    });
    // The last batch of spans, sent while the runtime still runs.
    if let Err(e) = provider.map_or(Ok(()), |p| p.shutdown()) {
        tracing::warn!(error = %e, "OTLP: the last spans were not exported");
    }
    drop(inside);
    // Blocking tasks still finishing a cancelled plan are not waited for.
    runtime.shutdown_timeout(Duration::from_millis(100));
    served
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        serve: ServeArgs,
    }

    fn quotas(args: &[&str]) -> QuotaLimits {
        let cmd = Cmd::try_parse_from(std::iter::once("serve").chain(args.iter().copied())).unwrap();
        cmd.serve.quotas().unwrap().defaults
    }

    #[test]
    fn unset_quotas_are_the_shared_defaults_with_auth_and_none_without() {
        let open = quotas(&[]);
        assert_eq!((open.maps, open.flights, open.plans_per_s, open.plan_slots), (0, 0, 0.0, 0));
        let shared = quotas(&["--auth", "tokens", "--plan-workers", "4"]);
        assert_eq!(shared.maps, QuotaLimits::DEFAULT.maps);
        assert_eq!(shared.plans_per_s, QuotaLimits::DEFAULT.plans_per_s);
        assert_eq!(shared.plan_slots, 2);
        // A flag set is kept in either mode.
        let asked = quotas(&["--quota-maps", "3", "--quota-plans-per-s", "5"]);
        assert_eq!((asked.maps, asked.plans_per_s, asked.flights), (3, 5.0, 0));
        assert!(
            Cmd::try_parse_from(["serve", "--quota-plans-per-s=-1"]).is_ok_and(|c| c.serve.quotas().is_err())
        );
    }
}
