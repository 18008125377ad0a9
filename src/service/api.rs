//! The `tig.v1.PlannerService` handlers. Each one is the same frame
//! (`answer`: time it, log the outcome in the RPC's span, map the error in
//! one place, [`super::status`]) around the same three steps: validate and
//! convert the request ([`super::convert`]), call one domain function
//! ([`super::store`], [`super::flights`], [`super::planning`]), off the async
//! threads when it costs CPU, and convert the answer back.
//!
//! Whose resources a request sees is its tenant, read in one place
//! (`tenant_of`) from the verified caller the auth layer put in the
//! request ([`Identity`]); every lookup of a map, flight or request id is
//! by that tenant ([`super::tenant`]).
//!
//! Writes run inside a second frame, `Api::write`: the domain call
//! commits only while the caller still waits (see [`Caller`]), and an
//! answer given to a request with a `request_id` is remembered for its
//! retries ([`RequestIds`]).

use super::access_log::{Note, Subject};
use super::auth::Identity;
use super::config::ServiceConfig;
use super::convert;
use super::cpu::blocking;
use super::deadline::{request_deadline, Arrived, Caller, CommitGate};
use super::events::{FlightEvent, FlightView};
use super::fleet::Flights;
use super::flights::FlightSession;
use super::metrics::{Census, Metrics};
use super::page::{page_request, page_token};
use super::pb;
use super::pb::planner_service_server::PlannerService;
use super::plan_cache::PlanCache;
use super::planning::{check_endpoints, PlanAnswer, Planning};
use super::quota::{Quotas, TenantQuota};
use super::request_ids::{fingerprint as fnv_fingerprint, Begin, RequestIds};
use super::status::ServiceError;
use super::storage::{export, Storage, StorageError};
use super::store::{MapSession, MapVersion, Store};
use super::tenant::Tenant;
use super::watch::{watch_flight, watch_map, WatchItem, Watchers};
use prost::Message;
use std::future::Future;
use std::sync::Arc;
use std::time::Instant;
use tig_core::scene::Scene;
use tokio::sync::watch;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

/// The service state shared by every handler.
#[derive(Clone)]
pub struct Api {
    maps: Arc<Store>,
    flights: Arc<Flights>,
    watchers: Arc<Watchers>,
    planning: Planning,
    /// Per-tenant quotas: the limits, PlanPath buckets, watcher counts.
    quotas: Arc<Quotas>,
    /// PlanPath answers, as proto: a hit is an answer already converted, and
    /// the key is the request's canonical encoding (see [`PlanCache`]), so
    /// the cache lives here at the edge rather than in the domain.
    plan_cache: Arc<PlanCache>,
    /// The answers of writes sent with a `request_id`, as encoded proto
    /// (opaque bytes to the log).
    request_ids: Arc<RequestIds>,
    /// Turns true when the server begins to shut down.
    stop: watch::Receiver<bool>,
    metrics: Metrics,
}

/// What PlanPath plans on.
struct PlanTarget {
    /// Empty and 0 for an inline map.
    map_id: String,
    version: u64,
    scene: Arc<Scene>,
    /// Where a complete answer on a stored map is kept.
    cache_key: Option<Vec<u8>>,
}

enum Resolved {
    /// The answer this same request got before.
    Cached(Arc<pb::PlanPathResponse>),
    Plan(PlanTarget),
}

impl Api {
    /// Opens the store `config.store` names and restores what it holds:
    /// maps at their latest version with their retained history, flights
    /// (their map workers start at once and check every restored flight on
    /// the latest map in the background: the server may answer before every
    /// flight has been checked again), and the request-id log. Must run
    /// inside a tokio runtime (it spawns the map workers). CPU and I/O:
    /// call it before serving.
    pub fn open(config: ServiceConfig, stop: watch::Receiver<bool>) -> Result<Api, OpenError> {
        let storage = Arc::new(Storage::open(&config.store)?.measured(config.metrics.clone()));
        let loaded = storage.load()?;
        let (n_maps, n_flights, n_requests) =
            (loaded.maps.len(), loaded.flights.len(), loaded.requests.len());
        let maps = Arc::new(Store::new(config.clone(), storage.clone()));
        maps.restore(loaded.maps, &loaded.next_created)?;
        let flights = Arc::new(Flights::new(&config, storage.clone()));
        let restored = flights.restore(&maps, loaded.flights, &loaded.next_flight);
        let request_ids =
            Arc::new(RequestIds::new(config.request_id_ttl, config.request_id_cache_bytes, storage.clone()));
        request_ids.restore(loaded.requests);
        for session in maps.all_maps() {
            tokio::spawn(flights.worker(&session, stop.clone()));
        }
        tracing::info!(
            store = %storage.describe(),
            maps = n_maps,
            flights = restored,
            flights_dropped = n_flights - restored,
            request_ids = n_requests,
            "store opened"
        );
        let api = Api {
            flights,
            watchers: Arc::new(Watchers::new(
                config.max_watchers,
                config.max_message_bytes,
                config.metrics.clone(),
            )),
            planning: Planning::new(config.plan_workers),
            quotas: Arc::new(Quotas::new(config.quotas.clone())),
            plan_cache: Arc::new(PlanCache::new(config.plan_cache_bytes)),
            request_ids,
            maps,
            stop,
            metrics: config.metrics.clone(),
        };
        api.sample_census();
        Ok(api)
    }

    /// Has each scrape read what exists now from this server's registries
    /// (held weakly: once the server is gone, the gauges read 0).
    fn sample_census(&self) {
        let (maps, flights) = (Arc::downgrade(&self.maps), Arc::downgrade(&self.flights));
        let (watchers, quotas) = (Arc::downgrade(&self.watchers), Arc::downgrade(&self.quotas));
        self.metrics.sample_with(move || {
            let (maps, flights) = (maps.upgrade()?, flights.upgrade()?);
            let (watchers, quotas) = (watchers.upgrade()?, quotas.upgrade()?);
            let mut tenants: std::collections::BTreeMap<String, (usize, usize, usize)> = Default::default();
            for (tenant, n) in maps.tenant_counts() {
                tenants.entry(tenant.as_str().to_string()).or_default().0 = n;
            }
            for (tenant, n) in flights.tenant_counts() {
                tenants.entry(tenant.as_str().to_string()).or_default().1 = n;
            }
            for (tenant, n) in quotas.watchers_by_tenant() {
                tenants.entry(tenant).or_default().2 = n;
            }
            Some(Census {
                maps: maps.len(),
                flights: flights.len(),
                watchers: watchers.open(),
                tenants: tenants.into_iter().map(|(t, (m, f, w))| (t, m, f, w)).collect(),
            })
        });
    }

    /// `tenant`'s quotas (the flags', or its entry in the quota file).
    fn quota(&self, tenant: &Tenant) -> TenantQuota {
        self.quotas.of(tenant.as_str())
    }

    /// The instant `request` must be answered by, counted from its arrival.
    fn deadline<R>(&self, request: &Request<R>) -> Instant {
        let arrived = request.extensions().get::<Arrived>().map_or_else(Instant::now, |a| a.0);
        request_deadline(request.metadata(), arrived, self.maps.config().request_timeout)
    }

    /// The frame of every write. With a `request_id` `tenant` sent before
    /// for the same request (`fingerprint`), answers what the first one got; else
    /// runs `work` as a task of its own, which commits through its gate only
    /// while the caller waits (with the answer as of the commit recorded
    /// under the id in the same transaction) and, on success, remembers the
    /// answer under the id. The task outlives a caller that went away, so an
    /// answer that was committed is always remembered.
    async fn write<T, W, F>(
        &self,
        deadline: Instant,
        tenant: &Tenant,
        request_id: &str,
        fingerprint: u64,
        work: W,
    ) -> Result<T, ServiceError>
    where
        T: Message + Default + 'static,
        W: FnOnce(CommitGate) -> F,
        F: Future<Output = Result<T, ServiceError>> + Send + 'static,
    {
        let ticket = match self.request_ids.begin(tenant, request_id, fingerprint)? {
            Begin::Replay(answer) => {
                return T::decode(&*answer).map_err(|e| ServiceError::Internal(format!("replay: {e}")))
            }
            Begin::Fresh(ticket) => ticket,
        };
        let caller = Caller::new(deadline);
        let run = work(caller.gate().with_request(ticket.key()));
        let mut task = tokio::spawn(async move {
            let result = run.await;
            if let Ok(answer) = &result {
                if let Some(saving) = ticket.finish(answer.encode_to_vec()) {
                    // Saved before the answer leaves, so a retry after a
                    // restart gets it; a crash before this save leaves the
                    // answer recorded with the write (see `request_ids`).
                    let _ = tokio::task::spawn_blocking(move || saving.run()).await;
                }
            }
            result
        });
        let joined = match tokio::time::timeout_at(caller.deadline().into(), &mut task).await {
            Ok(joined) => joined,
            Err(_) if caller.time_out() => return Err(ServiceError::NotCommitted { deadline: true }),
            // Committed just before the deadline: the answer is on its way.
            Err(_) => task.await,
        };
        joined.map_err(|e| ServiceError::Internal(format!("task failed: {e}")))?
    }

    pub fn storage(&self) -> &Arc<Storage> {
        self.maps.storage()
    }

    /// Stops every flight replan in progress (the server is shutting down).
    pub fn cancel_flights(&self) {
        self.flights.cancel_all();
    }

    /// The stored map version (of `tenant`) or the inline map the request
    /// names, or the cached answer to it.
    async fn plan_target(
        &self,
        tenant: &Tenant,
        req: &pb::PlanPathRequest,
        quota: &TenantQuota,
    ) -> Result<Resolved, ServiceError> {
        match &req.target {
            None => Err(ServiceError::invalid("target", "set map_id or inline_map")),
            Some(pb::plan_path_request::Target::MapId(id)) => {
                let session = self.maps.map(tenant, id)?;
                let v = session.version(req.version)?;
                // Only complete answers are stored, so a hit is the
                // answer this same request got before, checks included.
                let key = PlanCache::key(session.tenant().as_str(), session.created(), v.version(), req);
                let hit = self.plan_cache.get(&key);
                if self.plan_cache.is_enabled() {
                    self.metrics.plan_cache(hit.is_some());
                }
                if let Some(hit) = hit {
                    return Ok(Resolved::Cached(hit));
                }
                Ok(Resolved::Plan(PlanTarget {
                    map_id: v.map_id().to_string(),
                    version: v.version(),
                    scene: v.scene().clone(),
                    cache_key: Some(key),
                }))
            }
            Some(pb::plan_path_request::Target::InlineMap(spec)) => {
                if req.version != 0 {
                    return Err(ServiceError::invalid("version", "applies to stored maps only"));
                }
                let map = convert::map_spec("inline_map", Some(spec))?;
                self.maps.check_obstacles(map.obstacles.len(), quota)?;
                let scene = Arc::new(blocking(move || Ok(Scene::new(map)?)).await?);
                Ok(Resolved::Plan(PlanTarget { map_id: String::new(), version: 0, scene, cache_key: None }))
            }
        }
    }
}

/// `answer`, unless its encoding is over `max` bytes (`--max-message-bytes`):
/// then RESOURCE_EXHAUSTED naming the limit. The answer is refused whole,
/// never cut: a truncated path would not reach the goal. For the answers
/// to reads (PlanPath, GetFlight, ListFlights), and for StartFlight's before
/// its commit (refusing a write's answer after the commit would report a
/// failure that changed something).
fn fit<T: prost::Message>(answer: T, max: usize) -> Result<T, ServiceError> {
    let bytes = answer.encoded_len();
    if bytes > max {
        return Err(ServiceError::ResponseTooLarge { bytes, max });
    }
    Ok(answer)
}

/// CreateMap's answer: the map as it is now.
fn map_answer(session: &MapSession, flights: &Flights) -> pb::Map {
    convert::pb_map(session, &session.latest(), flights.count(session))
}

fn deleted_answer(n_flights_ended: usize) -> pb::DeleteMapResponse {
    pb::DeleteMapResponse { n_flights_ended: n_flights_ended as u32 }
}

fn updated_answer(
    session: &MapSession,
    version: &MapVersion,
    flights: &Flights,
) -> pb::UpdateObstaclesResponse {
    pb::UpdateObstaclesResponse {
        map_id: session.id().to_string(),
        version: version.version(),
        n_obstacles: version.map().obstacles.len() as u32,
        n_flights: flights.count(session) as u32,
    }
}

fn reported_answer(
    flight: pb::Flight,
    event: Option<&FlightEvent>,
    map_version: u64,
) -> pb::ReportProgressResponse {
    pb::ReportProgressResponse {
        flight: Some(flight),
        event: event.map(convert::pb_flight_event),
        map_version,
    }
}

/// What a retry must match to be answered from the request-id log: the RPC
/// and the request's encoding (its `request_id` already taken out). A 64-bit
/// hash ([`super::request_ids::fingerprint`], fixed since it is stored), so
/// the log keeps 8 bytes per request rather than a copy of it.
fn fingerprint(rpc: &str, request: &impl Message) -> u64 {
    fnv_fingerprint(rpc, &request.encode_to_vec())
}

/// The tenant of `request`: only ever its verified caller's, which the
/// auth layer puts in every planner request (tenant `default` under
/// `--auth none`). A request without one did not pass that layer: refused,
/// never served as some tenant.
///
/// Also notes the tenant and the map or flight the request names for its
/// access log line ([`Note`]): every handler reads its tenant first.
fn tenant_of<R: Subject>(request: &Request<R>) -> Result<Tenant, ServiceError> {
    match request.extensions().get::<Identity>() {
        Some(identity) => {
            if let Some(note) = request.extensions().get::<Note>() {
                note.record(&identity.tenant, request.get_ref());
            }
            Ok(Tenant::new(&identity.tenant))
        }
        None => Err(ServiceError::Internal("a planner request without a verified caller".into())),
    }
}

/// The map and flight ids each request names, for the access log.
macro_rules! subjects {
    ($($request:ident: $map:expr, $flight:expr;)*) => {$(
        impl Subject for pb::$request {
            fn map_id(&self) -> &str {
                let f: fn(&pb::$request) -> &str = $map;
                f(self)
            }
            fn flight_id(&self) -> &str {
                let f: fn(&pb::$request) -> &str = $flight;
                f(self)
            }
        }
    )*};
}

subjects! {
    CreateMapRequest: |r| &r.map_id, |_| "";
    GetMapRequest: |r| &r.map_id, |_| "";
    ListMapsRequest: |_| "", |_| "";
    DeleteMapRequest: |r| &r.map_id, |_| "";
    UpdateObstaclesRequest: |r| &r.map_id, |_| "";
    PlanPathRequest: |r| match &r.target {
        Some(pb::plan_path_request::Target::MapId(id)) => id.as_str(),
        _ => "",
    }, |_| "";
    StartFlightRequest: |r| &r.map_id, |r| &r.flight_id;
    GetFlightRequest: |_| "", |r| &r.flight_id;
    ListFlightsRequest: |r| &r.map_id, |_| "";
    ReportProgressRequest: |_| "", |r| &r.flight_id;
    EndFlightRequest: |_| "", |r| &r.flight_id;
    WatchFlightRequest: |_| "", |r| &r.flight_id;
    WatchMapRequest: |r| &r.map_id, |_| "";
    BackupRequest: |_| "", |_| "";
}

/// Why the service could not start on its store.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error(transparent)]
    Storage(#[from] StorageError),
    /// A stored map did not rebuild (it was valid when stored: a bug, or a
    /// file edited by hand).
    #[error("restoring the store: {0}")]
    Restore(#[from] ServiceError),
}

/// The frame of every handler: runs `work`, logs its outcome and time inside
/// the span the server opened for the RPC, and maps its error to a status.
async fn answer<T>(work: impl Future<Output = Result<T, ServiceError>>) -> Result<Response<T>, Status> {
    let started = Instant::now();
    let result = work.await;
    let elapsed_us = started.elapsed().as_micros() as u64;
    match result {
        Ok(v) => {
            tracing::debug!(elapsed_us, "ok");
            Ok(Response::new(v))
        }
        Err(e) => {
            let code = e.code();
            match code {
                tonic::Code::Internal => tracing::error!(?code, error = %e, elapsed_us, "failed"),
                _ => tracing::info!(?code, error = %e, elapsed_us, "refused"),
            }
            Err(e.into())
        }
    }
}

#[tonic::async_trait]
impl PlannerService for Api {
    async fn create_map(&self, request: Request<pb::CreateMapRequest>) -> Result<Response<pb::Map>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("CreateMap", &req);
            let map = convert::map_spec("spec", req.spec.as_ref())?;
            self.maps.check_obstacles(map.obstacles.len(), &quota)?;
            let api = self.clone();
            self.write(deadline, &tenant.clone(), &request_id, fingerprint, move |gate| async move {
                let (maps, flights) = (api.maps.clone(), api.flights.clone());
                let answer = move |s: &MapSession| map_answer(s, &flights).encode_to_vec();
                let session =
                    blocking(move || maps.create_map(&tenant, &req.map_id, map, &gate, &quota, &answer))
                        .await?;
                tokio::spawn(api.flights.worker(&session, api.stop.clone()));
                Ok(map_answer(&session, &api.flights))
            })
            .await
        })
        .await
    }

    async fn get_map(&self, request: Request<pb::GetMapRequest>) -> Result<Response<pb::Map>, Status> {
        answer(async {
            let tenant = tenant_of(&request)?;
            let req = request.into_inner();
            let session = self.maps.map(&tenant, &req.map_id)?;
            let version = session.version(req.version)?;
            Ok(convert::pb_map(&session, &version, self.flights.count(&session)))
        })
        .await
    }

    async fn list_maps(
        &self,
        request: Request<pb::ListMapsRequest>,
    ) -> Result<Response<pb::ListMapsResponse>, Status> {
        answer(async {
            let tenant = tenant_of(&request)?;
            let req = request.into_inner();
            // A token walks one tenant's listing (its keys count that
            // tenant's maps only).
            let scope = format!("ListMaps tenant={tenant}");
            let page = page_request(req.page_size, &req.page_token, &scope, |k| k.parse::<u64>().ok())?;
            let (sessions, next) = page.select(self.maps.list_maps(&tenant), |s| s.created());
            let maps = sessions.iter().map(|s| convert::pb_map_summary(s, self.flights.count(s))).collect();
            let next_page_token = next.map(|k| page_token(&scope, &k.to_string())).unwrap_or_default();
            Ok(pb::ListMapsResponse { maps, next_page_token })
        })
        .await
    }

    async fn delete_map(
        &self,
        request: Request<pb::DeleteMapRequest>,
    ) -> Result<Response<pb::DeleteMapResponse>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("DeleteMap", &req);
            let api = self.clone();
            self.write(deadline, &tenant.clone(), &request_id, fingerprint, move |gate| async move {
                let (flights, maps) = (api.flights.clone(), api.maps.clone());
                let answer = |n: usize| deleted_answer(n).encode_to_vec();
                let ended = blocking(move || {
                    flights.delete_map(&maps, &tenant, &req.map_id, req.expected_version, &gate, &answer)
                })
                .await?;
                Ok(deleted_answer(ended))
            })
            .await
        })
        .await
    }

    async fn update_obstacles(
        &self,
        request: Request<pb::UpdateObstaclesRequest>,
    ) -> Result<Response<pb::UpdateObstaclesResponse>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("UpdateObstacles", &req);
            let changes = convert::changes(&req.changes)?;
            let session = self.maps.map(&tenant, &req.map_id)?;
            let api = self.clone();
            self.write(deadline, &tenant, &request_id, fingerprint, move |gate| async move {
                let (maps, s, flights) = (api.maps.clone(), session.clone(), api.flights.clone());
                let expected = req.expected_version;
                let version = blocking(move || {
                    let answer = |v: &MapVersion| updated_answer(&s, v, &flights).encode_to_vec();
                    maps.update_obstacles(&s, expected, &changes, &gate, &quota, &answer)
                })
                .await?;
                // On the map's stream before the answer: a watcher that
                // resumes after it finds MAP_UPDATED.
                api.flights.note_version(&session);
                Ok(updated_answer(&session, &version, &api.flights))
            })
            .await
        })
        .await
    }

    async fn plan_path(
        &self,
        request: Request<pb::PlanPathRequest>,
    ) -> Result<Response<pb::PlanPathResponse>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            self.quotas.take_plan(&quota, Instant::now())?;
            let req = request.into_inner();
            let target = match self.plan_target(&tenant, &req, &quota).await? {
                Resolved::Cached(hit) => return Ok(pb::PlanPathResponse { cached: true, ..(*hit).clone() }),
                Resolved::Plan(target) => target,
            };
            let start = convert::point("start", req.start.as_ref())?;
            let goal = convert::point("goal", req.goal.as_ref())?;
            check_endpoints(target.scene.map(), &start, &goal)?;
            let setup = convert::plan_options(req.options.as_ref(), target.scene.map())?;
            let planned = self.planning.plan(target.scene, start, goal, setup, deadline, &quota).await?;
            match &planned {
                PlanAnswer::Path(p) => self.metrics.plan(p.planner, true, p.plan_time, p.expansions),
                PlanAnswer::NoPath { planner, plan_time, expansions, .. } => {
                    self.metrics.plan(planner, false, *plan_time, *expansions)
                }
            }
            let response = convert::pb_plan_answer(&planned, target.map_id, target.version);
            let response = fit(response, self.maps.config().max_message_bytes)?;
            if let Some(key) = target.cache_key {
                self.plan_cache.keep(key, &response);
            }
            Ok(response)
        })
        .await
    }

    async fn start_flight(
        &self,
        request: Request<pb::StartFlightRequest>,
    ) -> Result<Response<pb::Flight>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("StartFlight", &req);
            let checked = convert::flight_request(req)?;
            let session = self.maps.map(&tenant, &checked.map_id)?;
            let spec = checked.spec(session.latest().map())?;
            let flights = self.flights.clone();
            let max = self.maps.config().max_message_bytes;
            self.write(deadline, &tenant, &request_id, fingerprint, move |gate| async move {
                // The answer's size is checked before the commit: refused
                // after it, the flight would exist though the call failed.
                let answer =
                    move |f: &FlightSession| Ok(fit(f.view(convert::pb_flight), max)?.encode_to_vec());
                let flight = blocking(move || flights.start(&session, spec, &gate, &answer, &quota)).await?;
                Ok(flight.view(convert::pb_flight))
            })
            .await
        })
        .await
    }

    async fn get_flight(
        &self,
        request: Request<pb::GetFlightRequest>,
    ) -> Result<Response<pb::Flight>, Status> {
        answer(async {
            let tenant = tenant_of(&request)?;
            let flight = self.flights.get(&tenant, &request.into_inner().flight_id)?;
            fit(flight.view(convert::pb_flight), self.maps.config().max_message_bytes)
        })
        .await
    }

    async fn list_flights(
        &self,
        request: Request<pb::ListFlightsRequest>,
    ) -> Result<Response<pb::ListFlightsResponse>, Status> {
        answer(async {
            let tenant = tenant_of(&request)?;
            let req = request.into_inner();
            // The tenant and the filter are part of the scope: a token
            // walks one listing.
            let scope = format!("ListFlights tenant={tenant} map={}", req.map_id);
            let page = page_request(req.page_size, &req.page_token, &scope, |k| Some(k.to_string()))?;
            let flights = if req.map_id.is_empty() {
                self.flights.list_all(&tenant)
            } else {
                self.flights.list_map(&*self.maps.map(&tenant, &req.map_id)?)
            };
            let (flights, next) = page.select(flights, |f| f.id().to_string());
            let response = pb::ListFlightsResponse {
                flights: flights.iter().map(|f| f.view(convert::pb_flight)).collect(),
                next_page_token: next.map(|k| page_token(&scope, &k)).unwrap_or_default(),
            };
            fit(response, self.maps.config().max_message_bytes)
        })
        .await
    }

    async fn report_progress(
        &self,
        request: Request<pb::ReportProgressRequest>,
    ) -> Result<Response<pb::ReportProgressResponse>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("ReportProgress", &req);
            let position = req.position.as_ref().map(|p| convert::point("position", Some(p))).transpose()?;
            let sensed = convert::sensed(&req.sensed)?;
            let flight = self.flights.get(&tenant, &req.flight_id)?;
            let map = self.maps.map(&tenant, flight.map_id())?;
            let maps = self.maps.clone();
            let registry = self.flights.clone();
            self.write(deadline, &tenant, &request_id, fingerprint, move |gate| async move {
                let (f, m) = (flight.clone(), map.clone());
                let (event, map_version) = blocking(move || {
                    let answer = |view: &FlightView<'_>, event: Option<&FlightEvent>, map_version| {
                        reported_answer(convert::pb_flight(view), event, map_version).encode_to_vec()
                    };
                    f.report(&maps, &m, position, &sensed, &gate, &quota, &answer)
                })
                .await?;
                registry.note_version(&map);
                Ok(reported_answer(flight.view(convert::pb_flight), event.as_deref(), map_version))
            })
            .await
        })
        .await
    }

    async fn end_flight(
        &self,
        request: Request<pb::EndFlightRequest>,
    ) -> Result<Response<pb::EndFlightResponse>, Status> {
        let deadline = self.deadline(&request);
        answer(async {
            let tenant = tenant_of(&request)?;
            let mut req = request.into_inner();
            let request_id = std::mem::take(&mut req.request_id);
            let fingerprint = fingerprint("EndFlight", &req);
            let api = self.clone();
            self.write(deadline, &tenant.clone(), &request_id, fingerprint, move |gate| async move {
                let (flights, maps) = (api.flights.clone(), api.maps.clone());
                // Recorded with the commit, before the flight's ENDED event:
                // the state it is committed to, the number it had.
                let answer = |f: &FlightSession| {
                    let flight = pb::Flight {
                        state: pb::FlightState::Ended as i32,
                        blocked: None,
                        ..f.view(convert::pb_flight)
                    };
                    pb::EndFlightResponse { flight: Some(flight) }.encode_to_vec()
                };
                let ended =
                    blocking(move || flights.end(&maps, &tenant, &req.flight_id, &gate, &answer)).await?;
                Ok(pb::EndFlightResponse { flight: Some(ended.view(convert::pb_flight)) })
            })
            .await
        })
        .await
    }

    type WatchFlightStream = ReceiverStream<WatchItem>;

    async fn watch_flight(
        &self,
        request: Request<pb::WatchFlightRequest>,
    ) -> Result<Response<Self::WatchFlightStream>, Status> {
        answer(async {
            if *self.stop.borrow() {
                return Err(ServiceError::ShuttingDown);
            }
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let req = request.into_inner();
            let flight = self.flights.get(&tenant, &req.flight_id)?;
            let slot = self.watchers.reserve(self.quotas.open_watcher(&quota)?)?;
            Ok(ReceiverStream::new(watch_flight(slot, flight, req.after_seq, self.stop.clone())?))
        })
        .await
    }

    type WatchMapStream = ReceiverStream<WatchItem>;

    async fn watch_map(
        &self,
        request: Request<pb::WatchMapRequest>,
    ) -> Result<Response<Self::WatchMapStream>, Status> {
        answer(async {
            if *self.stop.borrow() {
                return Err(ServiceError::ShuttingDown);
            }
            let tenant = tenant_of(&request)?;
            let quota = self.quota(&tenant);
            let req = request.into_inner();
            let map = self.maps.map(&tenant, &req.map_id)?;
            let flights = self.flights.of_map(&map)?;
            let slot = self.watchers.reserve(self.quotas.open_watcher(&quota)?)?;
            Ok(ReceiverStream::new(watch_map(slot, map, flights, req.after_seq, self.stop.clone())?))
        })
        .await
    }

    type BackupStream = ReceiverStream<Result<pb::BackupChunk, Status>>;

    /// Streams from a snapshot taken before the answer, so a store that
    /// cannot be read is this call's error; the export then runs on a
    /// blocking thread, one chunk ahead of the client at most. The
    /// operator's tenant (`default`: the tenant of `--auth none` and of data
    /// stored before auth) backs up every tenant; any other tenant, even
    /// with `planner.admin`, only its own records, so the scope given to a
    /// tenant's token cannot read another tenant.
    async fn backup(
        &self,
        request: Request<pb::BackupRequest>,
    ) -> Result<Response<Self::BackupStream>, Status> {
        answer(async {
            let tenant = tenant_of(&request)?;
            let only = (tenant != Tenant::default_tenant()).then(|| tenant.as_str().to_string());
            if *self.stop.borrow() {
                return Err(ServiceError::ShuttingDown);
            }
            let storage = self.storage().clone();
            let snapshot = blocking(move || Ok(storage.snapshot()?)).await?;
            let (tx, rx) = tokio::sync::mpsc::channel(2);
            let stop = self.stop.clone();
            tokio::task::spawn_blocking(move || {
                let send = |data: Vec<u8>| {
                    if *stop.borrow() {
                        return Err(std::io::Error::other(BACKUP_STOPPED));
                    }
                    tx.blocking_send(Ok(pb::BackupChunk { data })).map_err(|_| {
                        std::io::Error::new(std::io::ErrorKind::BrokenPipe, "the client went away")
                    })
                };
                let result = export::export(
                    &*snapshot,
                    only.as_deref(),
                    &mut export::Chunks::new(BACKUP_CHUNK_BYTES, send),
                );
                let status = match result {
                    Ok(summary) => {
                        tracing::info!(maps = summary.maps, flights = summary.flights, "backup sent");
                        return;
                    }
                    Err(export::ExportError::Storage(e)) => ServiceError::Storage(e).into(),
                    Err(export::ExportError::Write(e)) if e.to_string() == BACKUP_STOPPED => {
                        ServiceError::ShuttingDown.into()
                    }
                    // The client is gone: nobody to tell.
                    Err(export::ExportError::Write(_)) => return,
                };
                let _ = tx.blocking_send(Err(status));
            });
            Ok(ReceiverStream::new(rx))
        })
        .await
    }
}

/// The size of a Backup chunk: well under the default message limit.
const BACKUP_CHUNK_BYTES: usize = 256 << 10;

const BACKUP_STOPPED: &str = "the server is shutting down";
