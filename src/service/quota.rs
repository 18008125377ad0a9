//! Per-tenant quotas: how many maps, obstacles per map, active flights and
//! open watch streams a tenant may hold, how fast it may send PlanPath (a
//! token bucket with a burst), and how many of its plans run at once (the
//! fair planning admission, [`super::fair`], enforces that one).
//!
//! The limits of a tenant are the `tig serve --quota-*` defaults, overridden
//! per tenant by the quota file ([`QuotaFile`], reloaded on SIGHUP with the
//! mechanism of the tokens file, [`super::auth::reload_on_sighup`]). A
//! request reads its tenant's limits once, as a [`TenantQuota`], and every
//! count check goes through [`TenantQuota::admit`] with the count the tenant
//! would hold: the store and the fleet call it where they take a unit of
//! their own counters, so concurrent creations cannot pass it together.
//!
//! Quotas are per server (per replica): two replicas each admit a tenant's
//! full quota. The watcher counts and the token buckets live here, in
//! memory; the map and flight counts are the store's and the fleet's.

use super::auth::{valid_tenant, Reload};
use super::status::{Quota, ServiceError};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

/// The limits of one tenant. `0` means no limit, for each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuotaLimits {
    /// Map sessions.
    pub maps: usize,
    /// Obstacles in one map (stored or inline).
    pub obstacles: usize,
    /// Active flights.
    pub flights: usize,
    /// Open WatchFlight and WatchMap streams.
    pub watchers: usize,
    /// PlanPath requests per second, sustained (cache hits included: the
    /// rate is what a client may send, whatever it costs).
    pub plans_per_s: f64,
    /// PlanPath requests a tenant may send at once after being idle (the
    /// bucket's size), at least 1.
    pub plan_burst: u32,
    /// PlanPath computations of the tenant running at once, of the
    /// server's `--plan-workers`.
    pub plan_slots: usize,
}

impl QuotaLimits {
    /// The defaults of `tig serve`: sized for a shared server of a few
    /// cores, where one tenant should not be able to take the memory or the
    /// CPU of all. A tenant that needs more gets an override in the quota
    /// file.
    pub const DEFAULT: QuotaLimits = QuotaLimits {
        maps: 100,
        obstacles: 20_000,
        flights: 1_000,
        watchers: 100,
        plans_per_s: 100.0,
        plan_burst: 200,
        plan_slots: 2,
    };

    /// No limit at all (a test, or a server of one trusted tenant).
    pub const UNLIMITED: QuotaLimits = QuotaLimits {
        maps: 0,
        obstacles: 0,
        flights: 0,
        watchers: 0,
        plans_per_s: 0.0,
        plan_burst: 1,
        plan_slots: 0,
    };

    fn count(&self, quota: Quota) -> usize {
        match quota {
            Quota::Maps => self.maps,
            Quota::ObstaclesPerMap => self.obstacles,
            Quota::Flights => self.flights,
            Quota::Watchers => self.watchers,
            Quota::PlanSlots => self.plan_slots,
        }
    }
}

impl Default for QuotaLimits {
    fn default() -> Self {
        QuotaLimits::DEFAULT
    }
}

/// One tenant's entry in the quota file: what it sets, the rest from the
/// flags.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Override {
    maps: Option<usize>,
    obstacles: Option<usize>,
    flights: Option<usize>,
    watchers: Option<usize>,
    plans_per_s: Option<f64>,
    plan_burst: Option<u32>,
    plan_slots: Option<usize>,
}

impl Override {
    fn over(&self, d: QuotaLimits) -> QuotaLimits {
        QuotaLimits {
            maps: self.maps.unwrap_or(d.maps),
            obstacles: self.obstacles.unwrap_or(d.obstacles),
            flights: self.flights.unwrap_or(d.flights),
            watchers: self.watchers.unwrap_or(d.watchers),
            plans_per_s: self.plans_per_s.unwrap_or(d.plans_per_s),
            plan_burst: self.plan_burst.unwrap_or(d.plan_burst),
            plan_slots: self.plan_slots.unwrap_or(d.plan_slots),
        }
    }
}

/// The per-tenant overrides of `--quota-file`.
///
/// # Format
///
/// JSON: an object `tenants` from tenant name to the quotas it overrides;
/// a quota not named keeps the `--quota-*` flag's value, `0` means no limit,
/// an unknown key is an error:
///
/// ```json
/// {"tenants": {
///     "acme":  {"maps": 500, "plans_per_s": 400, "plan_burst": 800},
///     "trial": {"maps": 3, "flights": 10, "watchers": 5}
/// }}
/// ```
///
/// Keys: `maps`, `obstacles`, `flights`, `watchers`, `plans_per_s` (a
/// number), `plan_burst`, `plan_slots`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct QuotaTable {
    tenants: HashMap<String, Override>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct QuotaTableFile {
    tenants: BTreeMap<String, Override>,
}

impl QuotaTable {
    pub fn parse(text: &str, path: &Path) -> Result<QuotaTable, QuotaFileError> {
        let bad = |message: String| QuotaFileError::Invalid { path: path.into(), message };
        let file: QuotaTableFile = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        for (tenant, o) in &file.tenants {
            if !valid_tenant(tenant) {
                return Err(bad(format!(
                    "tenants.{tenant}: not a tenant name (1 to 64 of A-Z a-z 0-9 . _ -)"
                )));
            }
            if o.plans_per_s.is_some_and(|r| !(r.is_finite() && r >= 0.0)) {
                return Err(bad(format!("tenants.{tenant}.plans_per_s: a number >= 0")));
            }
            if o.plan_burst == Some(0) {
                return Err(bad(format!("tenants.{tenant}.plan_burst: at least 1")));
            }
        }
        Ok(QuotaTable { tenants: file.tenants.into_iter().collect() })
    }

    pub fn len(&self) -> usize {
        self.tenants.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tenants.is_empty()
    }

    fn limits(&self, tenant: &str, defaults: QuotaLimits) -> QuotaLimits {
        self.tenants.get(tenant).map_or(defaults, |o| o.over(defaults))
    }
}

/// A quota file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum QuotaFileError {
    #[error("--quota-file {path}: {error}")]
    Read { path: PathBuf, error: std::io::Error },
    #[error("--quota-file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// `--quota-file`: the overrides in force and the file they came from.
#[derive(Debug)]
pub struct QuotaFile {
    path: PathBuf,
    table: RwLock<Arc<QuotaTable>>,
}

impl QuotaFile {
    pub fn load(path: &Path) -> Result<QuotaFile, QuotaFileError> {
        let table = Self::read(path)?;
        Ok(QuotaFile { path: path.into(), table: RwLock::new(Arc::new(table)) })
    }

    fn read(path: &Path) -> Result<QuotaTable, QuotaFileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|error| QuotaFileError::Read { path: path.into(), error })?;
        QuotaTable::parse(&text, path)
    }

    fn current(&self) -> Arc<QuotaTable> {
        self.table.read().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

impl Reload for QuotaFile {
    /// Reads the file again; one that does not parse leaves the overrides in
    /// force (a typo must not drop a paying tenant to the defaults).
    fn reload(&self) {
        match Self::read(&self.path) {
            Ok(table) => {
                let n = table.len();
                *self.table.write().unwrap_or_else(|e| e.into_inner()) = Arc::new(table);
                tracing::info!(path = %self.path.display(), tenants = n, "quota file reloaded");
            }
            Err(e) => tracing::error!(error = %e, "QUOTA FILE NOT RELOADED: keeping the quotas in force"),
        }
    }

    fn what(&self) -> &'static str {
        "the quota file"
    }
}

/// The quota settings of a server (`ServiceConfig::quotas`).
#[derive(Debug, Clone, Default)]
pub struct QuotaConfig {
    /// Every tenant's limits unless the file says otherwise.
    pub defaults: QuotaLimits,
    pub file: Option<Arc<QuotaFile>>,
}

/// A token bucket: `burst` tokens at most, refilled at `per_s`.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl Bucket {
    /// Takes a token at `now`, or says how long until one is there.
    fn take(&mut self, per_s: f64, burst: u32, now: Instant) -> Result<(), Duration> {
        let burst = f64::from(burst.max(1));
        let elapsed = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + per_s * elapsed).min(burst);
        self.at = self.at.max(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - self.tokens) / per_s))
        }
    }
}

/// The quota state of one server: the settings, each tenant's PlanPath
/// bucket and open watch streams.
///
/// Both maps are behind one plain mutex each, held for a few arithmetic
/// operations and never across an `.await`. They hold one entry per tenant
/// seen (a bucket) or per tenant with open streams, so they grow with the
/// number of tenants, which the token table or the JWT issuer bounds.
#[derive(Debug)]
pub struct Quotas {
    config: QuotaConfig,
    buckets: Mutex<HashMap<String, Bucket>>,
    watchers: Mutex<HashMap<String, usize>>,
}

impl Quotas {
    pub fn new(config: QuotaConfig) -> Quotas {
        Quotas { config, buckets: Mutex::default(), watchers: Mutex::default() }
    }

    /// The limits `tenant` has now.
    pub fn of(&self, tenant: &str) -> TenantQuota {
        let defaults = self.config.defaults;
        let limits = match &self.config.file {
            Some(file) => file.current().limits(tenant, defaults),
            None => defaults,
        };
        TenantQuota { tenant: tenant.into(), limits }
    }

    /// One PlanPath of `quota`'s tenant at `now`, or RESOURCE_EXHAUSTED with
    /// the time until its bucket holds a token again.
    pub fn take_plan(&self, quota: &TenantQuota, now: Instant) -> Result<(), ServiceError> {
        let TenantQuota { tenant, limits } = quota;
        if limits.plans_per_s <= 0.0 {
            return Ok(());
        }
        let mut buckets = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        let bucket = buckets
            .entry(tenant.clone())
            .or_insert(Bucket { tokens: f64::from(limits.plan_burst.max(1)), at: now });
        bucket.take(limits.plans_per_s, limits.plan_burst, now).map_err(|wait| ServiceError::RateLimited {
            tenant: tenant.clone(),
            per_s: limits.plans_per_s,
            burst: limits.plan_burst,
            retry_after_ms: (wait.as_nanos().div_ceil(1_000_000) as u64).max(1),
        })
    }

    /// A slot for one more watch stream of `quota`'s tenant, held until the
    /// stream ends (its task drops it), or RESOURCE_EXHAUSTED.
    pub fn open_watcher(self: &Arc<Self>, quota: &TenantQuota) -> Result<TenantWatcher, ServiceError> {
        let mut open = self.watchers.lock().unwrap_or_else(|e| e.into_inner());
        let n = open.entry(quota.tenant.clone()).or_insert(0);
        quota.admit(Quota::Watchers, *n + 1)?;
        *n += 1;
        Ok(TenantWatcher { quotas: self.clone(), tenant: quota.tenant.clone() })
    }

    /// Open watch streams per tenant that has any.
    pub fn watchers_by_tenant(&self) -> Vec<(String, usize)> {
        let open = self.watchers.lock().unwrap_or_else(|e| e.into_inner());
        open.iter().filter(|(_, n)| **n > 0).map(|(t, n)| (t.clone(), *n)).collect()
    }

    /// Open watch streams of `tenant`.
    pub fn watchers_open(&self, tenant: &str) -> usize {
        self.watchers.lock().unwrap_or_else(|e| e.into_inner()).get(tenant).copied().unwrap_or(0)
    }
}

/// One tenant's limits, read once per request.
#[derive(Debug, Clone, PartialEq)]
pub struct TenantQuota {
    tenant: String,
    limits: QuotaLimits,
}

impl TenantQuota {
    /// A tenant without limits: restoring the store, and tests of the
    /// domain.
    pub fn unlimited(tenant: &str) -> TenantQuota {
        TenantQuota { tenant: tenant.into(), limits: QuotaLimits::UNLIMITED }
    }

    pub fn tenant(&self) -> &str {
        &self.tenant
    }

    pub fn limits(&self) -> &QuotaLimits {
        &self.limits
    }

    /// Whether the tenant may hold `count` of `quota` (the count with the
    /// request's addition): RESOURCE_EXHAUSTED naming the quota and its
    /// limit if not.
    pub fn admit(&self, quota: Quota, count: usize) -> Result<(), ServiceError> {
        let limit = self.limits.count(quota);
        if limit != 0 && count > limit {
            return Err(ServiceError::QuotaExceeded { tenant: self.tenant.clone(), quota, limit });
        }
        Ok(())
    }

    /// Plans of this tenant at once, of `workers` slots.
    pub fn plan_slots(&self, workers: usize) -> usize {
        match self.limits.plan_slots {
            0 => workers,
            n => n.min(workers),
        }
        .max(1)
    }
}

/// A tenant's slot of its watcher quota; dropping it frees the slot.
#[derive(Debug)]
pub struct TenantWatcher {
    quotas: Arc<Quotas>,
    tenant: String,
}

impl Drop for TenantWatcher {
    fn drop(&mut self) {
        let mut open = self.quotas.watchers.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = open.get_mut(&self.tenant) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.tenant);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(plans_per_s: f64, plan_burst: u32) -> QuotaLimits {
        QuotaLimits { plans_per_s, plan_burst, ..QuotaLimits::DEFAULT }
    }

    #[test]
    fn the_bucket_gives_a_burst_then_the_rate_and_says_when_the_next_token_comes() {
        let quotas = Quotas::new(QuotaConfig { defaults: limits(10.0, 3), file: None });
        let q = quotas.of("acme");
        let t0 = Instant::now();
        for _ in 0..3 {
            quotas.take_plan(&q, t0).unwrap();
        }
        let Err(ServiceError::RateLimited { retry_after_ms, per_s, burst, .. }) = quotas.take_plan(&q, t0)
        else {
            panic!("the 4th plan of a burst of 3 is refused")
        };
        // Rounded up to the millisecond, so the float may add one.
        assert!((100..=101).contains(&retry_after_ms), "{retry_after_ms}");
        assert_eq!((per_s, burst), (10.0, 3));
        // 60 ms later, 0.6 of a token: 40 ms to wait.
        let e = quotas.take_plan(&q, t0 + Duration::from_millis(60)).unwrap_err();
        assert!(matches!(e, ServiceError::RateLimited { retry_after_ms: 40 | 41, .. }), "{e:?}");
        quotas.take_plan(&q, t0 + Duration::from_millis(100)).unwrap();
        // Idle for long: no more than the burst again.
        let later = t0 + Duration::from_secs(60);
        for _ in 0..3 {
            quotas.take_plan(&q, later).unwrap();
        }
        assert!(quotas.take_plan(&q, later).is_err());
        // Another tenant has a bucket of its own.
        quotas.take_plan(&quotas.of("other"), later).unwrap();
    }

    #[test]
    fn counts_refuse_past_the_limit_naming_it_and_zero_is_no_limit() {
        let quotas = Quotas::new(QuotaConfig::default());
        let q = quotas.of("acme");
        q.admit(Quota::Maps, 100).unwrap();
        let e = q.admit(Quota::Maps, 101).unwrap_err();
        assert_eq!(e.code(), tonic::Code::ResourceExhausted);
        assert_eq!(
            e.to_string(),
            "tenant acme: quota of 100 maps reached (set by --quota-maps, or `maps` in the quota file)"
        );
        let free = TenantQuota::unlimited("t");
        free.admit(Quota::Maps, usize::MAX).unwrap();
        free.admit(Quota::Watchers, usize::MAX).unwrap();
        assert_eq!(free.plan_slots(4), 4);
        assert_eq!(q.plan_slots(4), 2);
        assert_eq!(q.plan_slots(1), 1);
    }

    #[test]
    fn the_file_overrides_named_quotas_of_named_tenants() {
        let path = Path::new("q.json");
        let table =
            QuotaTable::parse(r#"{"tenants": {"trial": {"maps": 2, "plans_per_s": 0.5}}}"#, path).unwrap();
        let d = QuotaLimits::DEFAULT;
        assert_eq!(table.limits("trial", d), QuotaLimits { maps: 2, plans_per_s: 0.5, ..d });
        assert_eq!(table.limits("acme", d), d);
        for (bad, what) in [
            (r#"{"tenants": {"t": {"map": 2}}}"#, "unknown field `map`"),
            (r#"{"tenants": {"a/b": {}}}"#, "tenants.a/b"),
            (r#"{"tenants": {"t": {"plan_burst": 0}}}"#, "plan_burst"),
            (r#"{"tenants": {"t": {"plans_per_s": -1}}}"#, "plans_per_s"),
            (r#"{"tenant": {}}"#, "unknown field"),
            ("maps = 3", "expected"),
        ] {
            let e = QuotaTable::parse(bad, path).unwrap_err().to_string();
            assert!(e.starts_with("--quota-file q.json: ") && e.contains(what), "{bad}: {e}");
        }
    }

    #[test]
    fn watcher_slots_are_per_tenant_and_freed_on_drop() {
        let quotas = Arc::new(Quotas::new(QuotaConfig {
            defaults: QuotaLimits { watchers: 2, ..QuotaLimits::DEFAULT },
            file: None,
        }));
        let (a, b) = (quotas.of("a"), quotas.of("b"));
        let first = quotas.open_watcher(&a).unwrap();
        let _second = quotas.open_watcher(&a).unwrap();
        let e = quotas.open_watcher(&a).unwrap_err();
        assert!(matches!(e, ServiceError::QuotaExceeded { quota: Quota::Watchers, limit: 2, .. }), "{e:?}");
        let _other = quotas.open_watcher(&b).unwrap();
        drop(first);
        assert_eq!(quotas.watchers_open("a"), 1);
        let _again = quotas.open_watcher(&a).unwrap();
    }
}
