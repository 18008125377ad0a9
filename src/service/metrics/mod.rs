//! The server's Prometheus metrics (`--metrics-addr`, docs/metrics.md): the
//! gRPC server metrics under the names go-grpc-prometheus gives them, so the
//! dashboards written for it work ([`grpc`]), the planner's own under `tig_`
//! (here), and the `/metrics` listener that serves them in the Prometheus
//! text format ([`http`]).
//!
//! A [`Metrics`] is a cheap handle that is off unless made with
//! [`Metrics::new`]: every record on an off handle does nothing, and the
//! server then installs no gRPC layer, so a server without `--metrics-addr`
//! pays nothing. Counters and histograms live as long as the handle. The
//! gauges of what exists now (maps, flights, watchers) are not kept up by
//! the code that changes them: each scrape reads them from the server's
//! registries ([`Metrics::sample_with`]), so they cannot drift from what
//! they count.
//!
//! Label values come from closed sets (planner names, replan kinds, gRPC
//! codes, the methods the server registered) with one exception, the
//! tenant, which a token names: the per-tenant gauges keep the
//! [`TENANT_SERIES`] tenants that hold the most, and sum the rest under
//! `tenant="(other)"` (no tenant can be called that: tenant names are
//! letters, digits, `.`, `_` and `-`).

pub mod grpc;
pub mod http;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::{Registry, Unit};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tig_core::dynamic::ReplanKind;
use tig_core::planner::PlannerKind;

/// The `kind` label values of `tig_replans_total`.
const REPLAN_KINDS: [&str; 4] = ["splice", "from_position", "resmooth", "blocked"];

/// Tenants with series of their own in the per-tenant gauges; the others
/// are summed under `tenant="(other)"`.
pub const TENANT_SERIES: usize = 20;

/// The label value of the tenants past [`TENANT_SERIES`].
pub const OTHER_TENANTS: &str = "(other)";

/// Bucket bounds of the latency histograms, seconds: from the half
/// millisecond a cached PlanPath takes to the 30 s default request timeout.
const LATENCY_BUCKETS: [f64; 15] =
    [0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0];

/// Bucket bounds of the store's commit latency, seconds: an fsync here takes
/// about a quarter of a millisecond, a group commit under load tens of them.
const COMMIT_BUCKETS: [f64; 12] =
    [0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0];

/// What a scrape reads from the server: what exists now.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Census {
    pub maps: usize,
    pub flights: usize,
    pub watchers: usize,
    /// Per tenant that holds any: `(tenant, maps, flights, watchers)`.
    pub tenants: Vec<(String, usize, usize, usize)>,
}

/// Reads the [`Census`]; `None` once the server it reads is gone.
type Sampler = Box<dyn Fn() -> Option<Census> + Send + Sync>;

/// The server's metrics, or none (the default: every record is a no-op).
#[derive(Clone, Default)]
pub struct Metrics(Option<Arc<Inner>>);

impl std::fmt::Debug for Metrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "Metrics(on)" } else { "Metrics(off)" })
    }
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct PlanLabels {
    planner: &'static str,
    /// `path` or `no_path`.
    outcome: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct PlannerLabels {
    planner: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct KindLabels {
    kind: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ResyncLabels {
    /// `flight` or `map`.
    stream: &'static str,
    /// `lagged` (the client fell behind) or `compacted` (a resume from
    /// further back than the event log holds).
    cause: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct TenantLabels {
    tenant: String,
}

type HistogramFamily<L> = Family<L, Histogram, fn() -> Histogram>;

struct Inner {
    registry: Registry,
    grpc: grpc::Families,
    plan_seconds: HistogramFamily<PlanLabels>,
    plan_expansions: HistogramFamily<PlannerLabels>,
    plan_cache_hits: Counter,
    plan_cache_misses: Counter,
    replans: Family<KindLabels, Counter>,
    resynced: Family<ResyncLabels, Counter>,
    store_commit: Histogram,
    maps: Gauge,
    flights: Gauge,
    watchers: Gauge,
    tenant_maps: Family<TenantLabels, Gauge>,
    tenant_flights: Family<TenantLabels, Gauge>,
    tenant_watchers: Family<TenantLabels, Gauge>,
    sampler: Mutex<Option<Sampler>>,
}

fn latency_histogram() -> Histogram {
    Histogram::new(LATENCY_BUCKETS)
}

fn expansions_histogram() -> Histogram {
    // 1, 4, 16, ... about a million: the default budget is 200 000.
    Histogram::new(exponential_buckets(1.0, 4.0, 11))
}

impl Metrics {
    /// Metrics that record, with every metric registered (so a scrape lists
    /// each one, with no samples until it has some).
    pub fn new() -> Metrics {
        let mut registry = Registry::default();
        let grpc = grpc::Families::register(&mut registry);
        let plan_seconds =
            HistogramFamily::<PlanLabels>::new_with_constructor(latency_histogram as fn() -> _);
        registry.register_with_unit(
            "tig_plan",
            "Planning time of each PlanPath that planned (not a cache hit), as the planner measured it",
            Unit::Seconds,
            plan_seconds.clone(),
        );
        let plan_expansions =
            HistogramFamily::<PlannerLabels>::new_with_constructor(expansions_histogram as fn() -> _);
        registry.register(
            "tig_plan_expansions",
            "Search expansions of each PlanPath that planned",
            plan_expansions.clone(),
        );
        let plan_cache_hits = Counter::default();
        registry.register(
            "tig_plan_cache_hits",
            "PlanPath requests on a stored map answered from the plan cache",
            plan_cache_hits.clone(),
        );
        let plan_cache_misses = Counter::default();
        registry.register(
            "tig_plan_cache_misses",
            "PlanPath requests on a stored map the plan cache did not hold (not counted with --plan-cache-mb 0)",
            plan_cache_misses.clone(),
        );
        let replans = Family::<KindLabels, Counter>::default();
        registry.register(
            "tig_replans",
            "Flight replans by kind: splice, from_position, resmooth, or blocked (no path on what the flight knows)",
            replans.clone(),
        );
        let resynced = Family::<ResyncLabels, Counter>::default();
        registry.register(
            "tig_watchers_resynced",
            "RESYNC markers sent to watch streams, by stream and cause",
            resynced.clone(),
        );
        let store_commit = Histogram::new(COMMIT_BUCKETS);
        registry.register_with_unit(
            "tig_store_commit",
            "Time a write waits for its store commit (with redb: the group commit's queue and fsync)",
            Unit::Seconds,
            store_commit.clone(),
        );
        let gauge = |registry: &mut Registry, name: &str, help: &str| {
            let g = Gauge::default();
            registry.register(name, help, g.clone());
            g
        };
        let maps = gauge(&mut registry, "tig_maps", "Map sessions now");
        let flights = gauge(&mut registry, "tig_flights", "Active flights now");
        let watchers = gauge(&mut registry, "tig_watchers", "Open watch streams now");
        let tenant_gauge = |registry: &mut Registry, name: &str, help: &str| {
            let g = Family::<TenantLabels, Gauge>::default();
            registry.register(name, help, g.clone());
            g
        };
        let per = "per tenant (the 20 that hold the most; the rest under tenant=\"(other)\")";
        let tenant_maps = tenant_gauge(&mut registry, "tig_tenant_maps", &format!("Map sessions now, {per}"));
        let tenant_flights =
            tenant_gauge(&mut registry, "tig_tenant_flights", &format!("Active flights now, {per}"));
        let tenant_watchers =
            tenant_gauge(&mut registry, "tig_tenant_watchers", &format!("Open watch streams now, {per}"));
        // Series of closed label sets exist from the start, at 0, so a
        // dashboard's rate() has a series before the first event (a family
        // without one is not listed at all). Other planners' plan series
        // appear at their first plan.
        let default_planner = PlannerKind::STig.name();
        for outcome in ["path", "no_path"] {
            drop(plan_seconds.get_or_create(&PlanLabels { planner: default_planner, outcome }));
        }
        drop(plan_expansions.get_or_create(&PlannerLabels { planner: default_planner }));
        for kind in REPLAN_KINDS {
            drop(replans.get_or_create(&KindLabels { kind }));
        }
        for stream in ["flight", "map"] {
            for cause in ["lagged", "compacted"] {
                drop(resynced.get_or_create(&ResyncLabels { stream, cause }));
            }
        }
        Metrics(Some(Arc::new(Inner {
            registry,
            grpc,
            plan_seconds,
            plan_expansions,
            plan_cache_hits,
            plan_cache_misses,
            replans,
            resynced,
            store_commit,
            maps,
            flights,
            watchers,
            tenant_maps,
            tenant_flights,
            tenant_watchers,
            sampler: Mutex::new(None),
        })))
    }

    /// Whether this handle records.
    pub fn is_on(&self) -> bool {
        self.0.is_some()
    }

    /// Where scrapes read the gauges from: the server that calls it last
    /// (a server restarted on the same handle replaces the one before).
    pub fn sample_with(&self, sampler: impl Fn() -> Option<Census> + Send + Sync + 'static) {
        if let Some(m) = &self.0 {
            *m.sampler.lock().unwrap_or_else(|e| e.into_inner()) = Some(Box::new(sampler));
        }
    }

    /// One PlanPath that planned: its planner, whether it found a path, and
    /// what the planner reported.
    pub fn plan(&self, planner: &'static str, found: bool, plan_time: Duration, expansions: usize) {
        if let Some(m) = &self.0 {
            let outcome = if found { "path" } else { "no_path" };
            m.plan_seconds.get_or_create(&PlanLabels { planner, outcome }).observe(plan_time.as_secs_f64());
            m.plan_expansions.get_or_create(&PlannerLabels { planner }).observe(expansions as f64);
        }
    }

    /// One plan-cache lookup.
    pub fn plan_cache(&self, hit: bool) {
        if let Some(m) = &self.0 {
            if hit { &m.plan_cache_hits } else { &m.plan_cache_misses }.inc();
        }
    }

    /// One flight replan: its kind, or `None` when it found no path (or the
    /// vehicle was inside an obstacle) and the flight is blocked.
    pub fn replan(&self, kind: Option<ReplanKind>) {
        if let Some(m) = &self.0 {
            let kind = match kind {
                Some(ReplanKind::Splice) => REPLAN_KINDS[0],
                Some(ReplanKind::FromPosition) => REPLAN_KINDS[1],
                Some(ReplanKind::Resmooth) => REPLAN_KINDS[2],
                None => REPLAN_KINDS[3],
            };
            m.replans.get_or_create(&KindLabels { kind }).inc();
        }
    }

    /// One RESYNC sent on a flight's (`map: false`) or a map's stream,
    /// because its client fell behind (`lagged`) or resumed from before the
    /// log.
    pub fn resynced(&self, map: bool, lagged: bool) {
        if let Some(m) = &self.0 {
            let labels = ResyncLabels {
                stream: if map { "map" } else { "flight" },
                cause: if lagged { "lagged" } else { "compacted" },
            };
            m.resynced.get_or_create(&labels).inc();
        }
    }

    /// One store commit, as long as its writer waited for it.
    pub fn store_commit(&self, waited: Duration) {
        if let Some(m) = &self.0 {
            m.store_commit.observe(waited.as_secs_f64());
        }
    }

    /// The metrics in the Prometheus text format (version 0.0.4), with the
    /// gauges read now; `None` when off.
    pub fn encode(&self) -> Option<String> {
        let m = self.0.as_ref()?;
        m.refresh();
        let mut text = String::new();
        // Writing to a String does not fail.
        prometheus_client::encoding::prometheus_text::encode(&mut text, &m.registry).ok()?;
        Some(text)
    }

    fn grpc(&self) -> Option<&grpc::Families> {
        self.0.as_ref().map(|m| &m.grpc)
    }
}

impl Inner {
    /// Sets the gauges from the sampler (all zero when the server is gone).
    fn refresh(&self) {
        let census = {
            let sampler = self.sampler.lock().unwrap_or_else(|e| e.into_inner());
            sampler.as_ref().and_then(|s| s()).unwrap_or_default()
        };
        self.maps.set(census.maps as i64);
        self.flights.set(census.flights as i64);
        self.watchers.set(census.watchers as i64);
        let families = [&self.tenant_maps, &self.tenant_flights, &self.tenant_watchers];
        for f in families {
            f.clear();
        }
        for (tenant, counts) in bounded_tenants(census.tenants) {
            let labels = TenantLabels { tenant };
            for (family, n) in families.iter().zip(counts) {
                family.get_or_create(&labels).set(n as i64);
            }
        }
    }
}

/// The per-tenant counts as series: the [`TENANT_SERIES`] tenants holding
/// the most (maps, flights and watchers together; ties by name), then the
/// rest summed as [`OTHER_TENANTS`].
fn bounded_tenants(mut tenants: Vec<(String, usize, usize, usize)>) -> Vec<(String, [usize; 3])> {
    tenants.sort_by(|a, b| (b.1 + b.2 + b.3).cmp(&(a.1 + a.2 + a.3)).then_with(|| a.0.cmp(&b.0)));
    let rest = tenants.split_off(tenants.len().min(TENANT_SERIES));
    let mut series: Vec<(String, [usize; 3])> =
        tenants.into_iter().map(|(t, m, f, w)| (t, [m, f, w])).collect();
    if !rest.is_empty() {
        let sum = rest.iter().fold([0; 3], |s, (_, m, f, w)| [s[0] + m, s[1] + f, s[2] + w]);
        series.push((OTHER_TENANTS.to_string(), sum));
    }
    series
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_off_handle_records_nothing_and_encodes_nothing() {
        let off = Metrics::default();
        off.plan("s-tig", true, Duration::from_millis(1), 10);
        off.plan_cache(true);
        off.store_commit(Duration::from_millis(1));
        assert!(!off.is_on());
        assert_eq!(off.encode(), None);
    }

    #[test]
    fn every_metric_is_listed_before_it_has_a_sample() {
        let m = Metrics::new();
        // The gRPC series are made per method, when the server's layer is.
        assert!(grpc::GrpcMetricsLayer::new(&m, &[tonic_health::pb::FILE_DESCRIPTOR_SET]).is_some());
        // The per-tenant ones per tenant that holds anything.
        m.sample_with(|| Some(Census { tenants: vec![("a".into(), 1, 0, 0)], ..Census::default() }));
        let text = m.encode().unwrap();
        for name in [
            "grpc_server_started_total",
            "grpc_server_handled_total",
            "grpc_server_handling_seconds",
            "grpc_server_msg_received_total",
            "grpc_server_msg_sent_total",
            "tig_plan_seconds",
            "tig_plan_expansions",
            "tig_plan_cache_hits_total",
            "tig_plan_cache_misses_total",
            "tig_replans_total",
            "tig_watchers_resynced_total",
            "tig_store_commit_seconds",
            "tig_maps",
            "tig_flights",
            "tig_watchers",
            "tig_tenant_maps",
            "tig_tenant_flights",
            "tig_tenant_watchers",
        ] {
            assert!(text.contains(&format!("# TYPE {name} ")), "{name} missing from:\n{text}");
        }
    }

    #[test]
    fn records_show_in_the_text() {
        let m = Metrics::new();
        m.plan("s-tig", true, Duration::from_millis(3), 5);
        m.plan("s-tig", false, Duration::from_millis(1), 100);
        m.plan_cache(true);
        m.plan_cache(false);
        m.plan_cache(false);
        m.replan(Some(ReplanKind::Splice));
        m.replan(None);
        m.resynced(true, true);
        m.store_commit(Duration::from_micros(300));
        m.sample_with(|| Some(Census { maps: 3, flights: 2, watchers: 1, tenants: Vec::new() }));
        let text = m.encode().unwrap();
        for line in [
            "tig_plan_seconds_count{planner=\"s-tig\",outcome=\"path\"} 1",
            "tig_plan_seconds_count{planner=\"s-tig\",outcome=\"no_path\"} 1",
            "tig_plan_expansions_count{planner=\"s-tig\"} 2",
            "tig_plan_expansions_sum{planner=\"s-tig\"} 105.0",
            "tig_plan_cache_hits_total 1",
            "tig_plan_cache_misses_total 2",
            "tig_replans_total{kind=\"splice\"} 1",
            "tig_replans_total{kind=\"blocked\"} 1",
            "tig_watchers_resynced_total{stream=\"map\",cause=\"lagged\"} 1",
            "tig_store_commit_seconds_bucket{le=\"0.0005\"} 1",
            "tig_store_commit_seconds_bucket{le=\"0.00025\"} 0",
            "tig_maps 3",
            "tig_flights 2",
            "tig_watchers 1",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} missing from:\n{text}");
        }
    }

    #[test]
    fn gauges_follow_the_sampler_and_read_zero_once_it_is_gone() {
        let m = Metrics::new();
        let alive = Arc::new(());
        let weak = Arc::downgrade(&alive);
        m.sample_with(move || {
            weak.upgrade().map(|_| Census { maps: 7, flights: 0, watchers: 0, tenants: Vec::new() })
        });
        assert!(m.encode().unwrap().lines().any(|l| l == "tig_maps 7"));
        drop(alive);
        assert!(m.encode().unwrap().lines().any(|l| l == "tig_maps 0"));
    }

    #[test]
    fn tenant_series_are_bounded_with_the_rest_summed() {
        let tenants: Vec<_> = (0..TENANT_SERIES + 5).map(|i| (format!("t{i:02}"), i, 1, 0)).collect();
        let series = bounded_tenants(tenants);
        assert_eq!(series.len(), TENANT_SERIES + 1);
        // The largest first; the five smallest (t00..t04: 0..4 maps, 1 flight each) summed.
        assert_eq!(series[0], (format!("t{:02}", TENANT_SERIES + 4), [TENANT_SERIES + 4, 1, 0]));
        assert_eq!(series[TENANT_SERIES], (OTHER_TENANTS.to_string(), [10, 5, 0]));
        assert!(bounded_tenants(vec![("a".into(), 1, 0, 0)]).iter().all(|(t, _)| t != OTHER_TENANTS));

        let m = Metrics::new();
        let many: Vec<_> = (0..100).map(|i| (format!("t{i:03}"), 1, 0, 0)).collect();
        m.sample_with(move || Some(Census { maps: 100, tenants: many.clone(), ..Census::default() }));
        let text = m.encode().unwrap();
        let n = text.lines().filter(|l| l.starts_with("tig_tenant_maps{")).count();
        assert_eq!(n, TENANT_SERIES + 1, "{text}");
        assert!(text.lines().any(|l| l == "tig_tenant_maps{tenant=\"(other)\"} 80"), "{text}");
    }
}
