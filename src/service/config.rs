//! The service's limits and tunables. `tig serve` fills them from flags and
//! environment variables; tests build them directly.

use super::auth::AuthMode;
use super::metrics::Metrics;
use super::quota::{QuotaConfig, QuotaLimits};
use super::storage::StoreChoice;
use super::tls::TlsPem;
use std::time::Duration;

/// Limits and tunables of one server. Every limit, when reached, answers
/// RESOURCE_EXHAUSTED naming the flag that raises it.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// Map sessions at most.
    pub max_maps: usize,
    /// Obstacles in one map (stored or inline) at most.
    pub max_obstacles: usize,
    /// Active flights at most, over all maps.
    pub max_flights: usize,
    /// Open watch streams at most, over all maps and flights.
    pub max_watchers: usize,
    /// Largest request message, bytes.
    pub max_message_bytes: usize,
    /// Versions of each map kept for planning at an older version.
    pub max_versions: usize,
    /// Events buffered per watch stream before the watcher is told to resync.
    pub watch_buffer: usize,
    /// Events kept per map for watchers that resume (`after_seq`); a resume
    /// from further back gets RESYNC and snapshots.
    pub event_history: usize,
    /// Events of one flight a WatchFlight resume (`after_seq`) can be given,
    /// at most: from further back it gets RESYNC and a snapshot (within the
    /// map's `event_history`, which holds every flight's events).
    pub flight_event_history: usize,
    /// Longest a unary request may take (the planner's deadline when the
    /// client sets none or a later one).
    pub request_timeout: Duration,
    /// PlannerService requests in progress at once; more are shed with
    /// RESOURCE_EXHAUSTED. Health checks and reflection are not counted (a
    /// busy planner still answers its liveness probe).
    pub concurrency_limit: usize,
    /// Expansion budget of each flight replan (flights replan in the
    /// background, where no client deadline applies).
    pub flight_max_expansions: usize,
    /// How long shutdown waits for requests and streams to finish.
    pub drain_timeout: Duration,
    /// Memory for PlanPath answers kept for repeated queries, bytes; 0 turns
    /// the plan cache off.
    pub plan_cache_bytes: usize,
    /// PlanPath computations running at once; more wait for a slot (within
    /// their deadline). A few per core: enough that one long plan does not
    /// hold up short ones, few enough that the OS is not switching between
    /// dozens of planning threads.
    pub plan_workers: usize,
    /// How long the answer to a write with a `request_id` is remembered for
    /// a retry with the same id.
    pub request_id_ttl: Duration,
    /// Memory for those answers, bytes; the oldest leave first when it is
    /// full (0: ids are checked but not remembered).
    pub request_id_cache_bytes: usize,
    /// How often the server pings each HTTP/2 connection (`None`: never). A
    /// peer that vanished without closing its connection (a host powered
    /// off, a cable pulled) is found by the ping it does not answer, and its
    /// streams, plans and watcher slots are released.
    pub http2_keepalive_interval: Option<Duration>,
    /// How long a ping may go unanswered before the connection is closed.
    pub http2_keepalive_timeout: Duration,
    /// Serve TLS (mutual with a client CA) instead of plaintext.
    pub tls: Option<TlsPem>,
    /// Where maps, versions, flights and request ids are kept. The library
    /// default is memory (tests); `tig serve` defaults to redb in
    /// `./tig-data`.
    pub store: StoreChoice,
    /// How planner requests are authenticated (`--auth`); health and
    /// reflection never are.
    pub auth: AuthMode,
    /// Per-tenant quotas (`--quota-*`, `--quota-file`), under the limits
    /// above, which bound the server as a whole.
    pub quotas: QuotaConfig,
    /// Where the server records its metrics (`--metrics-addr`); off by
    /// default, and then nothing is recorded. The `/metrics` listener is
    /// its caller's ([`super::metrics::http::serve`]).
    pub metrics: Metrics,
    /// Access log lines per second at most (`--access-log-per-s`); the
    /// rest are counted in a summary line. 0: no access log.
    pub access_log_per_s: u32,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            max_maps: 1_000,
            max_obstacles: 20_000,
            max_flights: 10_000,
            max_watchers: 1_000,
            max_message_bytes: 4 * 1024 * 1024,
            max_versions: 16,
            watch_buffer: 256,
            event_history: 1024,
            flight_event_history: 256,
            request_timeout: Duration::from_secs(30),
            concurrency_limit: 256,
            flight_max_expansions: 50_000,
            drain_timeout: Duration::from_secs(10),
            plan_cache_bytes: 64 * 1024 * 1024,
            plan_workers: default_plan_workers(),
            request_id_ttl: Duration::from_secs(600),
            request_id_cache_bytes: 64 * 1024 * 1024,
            http2_keepalive_interval: Some(Duration::from_secs(20)),
            http2_keepalive_timeout: Duration::from_secs(10),
            tls: None,
            store: StoreChoice::Memory,
            auth: AuthMode::None,
            quotas: QuotaConfig {
                defaults: QuotaLimits {
                    plan_slots: default_plan_slots(default_plan_workers()),
                    ..QuotaLimits::DEFAULT
                },
                file: None,
            },
            metrics: Metrics::default(),
            access_log_per_s: 100,
        }
    }
}

/// A tenant's plans at once by default: half of `plan_workers` (rounded
/// up), so another tenant always finds a slot free of the first one's.
pub fn default_plan_slots(plan_workers: usize) -> usize {
    plan_workers.div_ceil(2).max(1)
}

/// Two PlanPath computations per core.
pub fn default_plan_workers() -> usize {
    2 * std::thread::available_parallelism().map_or(1, |n| n.get())
}
