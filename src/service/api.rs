//! The `tig.v1.PlannerService` handlers. Each one does the same five steps:
//! validate and convert the request ([`super::convert`]), call the domain
//! ([`super::store`], [`super::flights`], [`tig_core::pipeline`]) off the async
//! threads when it costs CPU, map the error in one place
//! ([`super::status`]), and convert the answer back.

use super::convert;
use super::deadline::{request_deadline, CancelOnDrop};
use super::flights::{flight_worker, forget, FlightSession, FlightSpec, Mode};
use super::page::{page_request, page_token};
use super::pb;
use super::pb::planner_service_server::PlannerService;
use super::plan_cache::PlanCache;
use super::status::{Limit, ServiceError};
use super::store::{Change, MapEvent, MapSession, MapVersion, Store};
use super::watch::{watch_flight, watch_map, WatchItem, WatcherSlot};
use std::sync::Arc;
use std::time::Instant;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{NoPathReason, Planner};
use tig_core::scene::Scene;
use tokio::sync::watch;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

/// The service state shared by every handler.
#[derive(Clone)]
pub struct Api {
    store: Arc<Store>,
    /// Turns true when the server begins to shut down.
    stop: watch::Receiver<bool>,
}

impl Api {
    pub fn new(store: Arc<Store>, stop: watch::Receiver<bool>) -> Api {
        Api { store, stop }
    }

    fn pb_map(&self, session: &MapSession, version: &MapVersion) -> pb::Map {
        pb::Map {
            map_id: session.id.clone(),
            version: version.version,
            spec: Some(convert::pb_map_spec(version.map())),
            n_flights: session.n_flights() as u32,
        }
    }
}

/// Runs CPU-heavy domain work on the blocking pool; a panic there becomes
/// INTERNAL instead of taking the server down.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ServiceError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| ServiceError::Internal(format!("task failed: {e}")))?
}

/// Logs the outcome of one RPC inside the span the server opened for it.
fn outcome<T>(started: Instant, result: Result<T, ServiceError>) -> Result<Response<T>, Status> {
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

fn positive_or_zero(field: &str, v: f64) -> Result<f64, ServiceError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(ServiceError::invalid(field, format!("must be a finite number >= 0, got {v}")))
    }
}

#[tonic::async_trait]
impl PlannerService for Api {
    async fn create_map(&self, request: Request<pb::CreateMapRequest>) -> Result<Response<pb::Map>, Status> {
        let t = Instant::now();
        let r = async {
            let req = request.into_inner();
            let map = convert::map_spec("spec", req.spec.as_ref())?;
            self.store.check_obstacles(map.obstacles.len())?;
            let store = self.store.clone();
            let session = blocking(move || store.create_map(&req.map_id, map)).await?;
            tokio::spawn(flight_worker(
                Arc::downgrade(&session),
                session.changed.subscribe(),
                self.stop.clone(),
            ));
            Ok(self.pb_map(&session, &session.latest()))
        }
        .await;
        outcome(t, r)
    }

    async fn get_map(&self, request: Request<pb::GetMapRequest>) -> Result<Response<pb::Map>, Status> {
        let t = Instant::now();
        let r = (|| {
            let req = request.into_inner();
            let session = self.store.map(&req.map_id)?;
            let version = session.version(req.version)?;
            Ok(self.pb_map(&session, &version))
        })();
        outcome(t, r)
    }

    async fn list_maps(
        &self,
        request: Request<pb::ListMapsRequest>,
    ) -> Result<Response<pb::ListMapsResponse>, Status> {
        let t = Instant::now();
        let r = (|| {
            let req = request.into_inner();
            const SCOPE: &str = "ListMaps";
            let page = page_request(req.page_size, &req.page_token, SCOPE, |k| k.parse::<u64>().ok())?;
            let (sessions, next) = page.select(self.store.list_maps(), |s| s.created);
            let maps = sessions
                .iter()
                .map(|s| {
                    let v = s.latest();
                    pb::MapSummary {
                        map_id: s.id.clone(),
                        version: v.version,
                        name: v.map().name.clone(),
                        n_obstacles: v.map().obstacles.len() as u32,
                        n_flights: s.n_flights() as u32,
                    }
                })
                .collect();
            let next_page_token = next.map(|k| page_token(SCOPE, &k.to_string())).unwrap_or_default();
            Ok(pb::ListMapsResponse { maps, next_page_token })
        })();
        outcome(t, r)
    }

    async fn delete_map(
        &self,
        request: Request<pb::DeleteMapRequest>,
    ) -> Result<Response<pb::DeleteMapResponse>, Status> {
        let t = Instant::now();
        let r = (|| {
            let req = request.into_inner();
            let (session, flights) = self.store.delete_map(&req.map_id, req.expected_version)?;
            for f in &flights {
                f.end();
                forget(&self.store, None, f);
            }
            // A send fails only when nobody watches.
            let _ = session.events.send(MapEvent::Deleted);
            Ok(pb::DeleteMapResponse { n_flights_ended: flights.len() as u32 })
        })();
        outcome(t, r)
    }

    async fn update_obstacles(
        &self,
        request: Request<pb::UpdateObstaclesRequest>,
    ) -> Result<Response<pb::UpdateObstaclesResponse>, Status> {
        let t = Instant::now();
        let r = async {
            let req = request.into_inner();
            let changes = convert::changes(&req.changes)?;
            let session = self.store.map(&req.map_id)?;
            let (store, s) = (self.store.clone(), session.clone());
            let version =
                blocking(move || store.update_obstacles(&s, req.expected_version, &changes)).await?;
            Ok(pb::UpdateObstaclesResponse {
                map_id: session.id.clone(),
                version: version.version,
                n_obstacles: version.map().obstacles.len() as u32,
                n_flights: session.n_flights() as u32,
            })
        }
        .await;
        outcome(t, r)
    }

    async fn plan_path(
        &self,
        request: Request<pb::PlanPathRequest>,
    ) -> Result<Response<pb::PlanPathResponse>, Status> {
        let t = Instant::now();
        let deadline = request_deadline(request.metadata(), t, self.store.config.request_timeout);
        let r = async {
            let req = request.into_inner();
            let (map_id, version, scene, cache_key) = match &req.target {
                None => return Err(ServiceError::invalid("target", "set map_id or inline_map")),
                Some(pb::plan_path_request::Target::MapId(id)) => {
                    let session = self.store.map(id)?;
                    let v = session.version(req.version)?;
                    // Only complete answers are stored, so a hit is the
                    // answer this same request got before, checks included.
                    let key = PlanCache::key(session.created, v.version, &req);
                    if let Some(hit) = self.store.plan_cache.get(&key) {
                        return Ok(pb::PlanPathResponse { cached: true, ..(*hit).clone() });
                    }
                    (v.map_id.clone(), v.version, v.scene.clone(), Some(key))
                }
                Some(pb::plan_path_request::Target::InlineMap(spec)) => {
                    if req.version != 0 {
                        return Err(ServiceError::invalid("version", "applies to stored maps only"));
                    }
                    let map = convert::map_spec("inline_map", Some(spec))?;
                    self.store.check_obstacles(map.obstacles.len())?;
                    (String::new(), 0, Arc::new(blocking(move || Ok(Scene::new(map)?)).await?), None)
                }
            };
            let start = convert::point("start", req.start.as_ref())?;
            let goal = convert::point("goal", req.goal.as_ref())?;
            scene.map().validate_endpoint("start", &start)?;
            scene.map().validate_endpoint("goal", &goal)?;
            let mut setup = convert::plan_options(req.options.as_ref(), scene.map())?;
            let cancel = CancelOnDrop::new();
            setup.budget.deadline = Some(deadline);
            setup.budget.cancel = Some(cancel.flag());
            let planner: Box<dyn Planner + Send + Sync> = match setup.baseline {
                None => Box::new(setup.stig.clone()),
                Some(kind) => kind.planner(),
            };
            let planner_name = planner.name();
            let slots = self.store.plan_slots.clone();
            let work = async move {
                // A slot first, so queued plans wait here, cheaply, instead
                // of as blocking threads that the OS keeps switching between.
                let slot = slots.acquire_owned().await.map_err(|_| ServiceError::ShuttingDown)?;
                blocking(move || {
                    let _slot = slot;
                    Ok(plan_path(
                        &scene,
                        planner.as_ref(),
                        start,
                        goal,
                        setup.smoothing.as_ref(),
                        &setup.budget,
                    ))
                })
                .await
            };
            // The planner checks the deadline itself; this answers on time
            // even when one step of its work overruns it (the guard then
            // cancels the abandoned plan).
            let planned = match tokio::time::timeout_at(deadline.into(), work).await {
                Ok(r) => r?,
                Err(_) => return Err(ServiceError::DeadlineExceeded),
            };
            drop(cancel);
            let mut response = match planned {
                Ok(path) => convert::pb_planned(&path),
                Err(PlanFailure::NoPath(no)) => match no.reason {
                    NoPathReason::DeadlineExceeded => return Err(ServiceError::DeadlineExceeded),
                    NoPathReason::Cancelled => return Err(ServiceError::Cancelled),
                    reason => pb::PlanPathResponse {
                        status: pb::PlanStatus::NoPath as i32,
                        no_path: Some(convert::pb_no_path(&reason)),
                        planner: planner_name.to_string(),
                        expansions: no.stats.expansions as u64,
                        plan_time: Some(convert::pb_duration(no.stats.plan_time)),
                        ..Default::default()
                    },
                },
                Err(e @ PlanFailure::Rejected { .. }) => return Err(ServiceError::Plan(e)),
            };
            response.map_id = map_id;
            response.map_version = version;
            if let Some(key) = cache_key.filter(|_| self.store.plan_cache.is_enabled()) {
                self.store.plan_cache.insert(key, Arc::new(response.clone()));
            }
            Ok(response)
        }
        .await;
        outcome(t, r)
    }

    async fn start_flight(
        &self,
        request: Request<pb::StartFlightRequest>,
    ) -> Result<Response<pb::Flight>, Status> {
        let t = Instant::now();
        let r = async {
            let req = request.into_inner();
            if !req.flight_id.is_empty() {
                super::store::validate_id("flight_id", &req.flight_id)?;
            }
            let mode = match pb::FlightMode::try_from(req.mode) {
                Ok(pb::FlightMode::Unspecified | pb::FlightMode::Known) => Mode::Known,
                Ok(pb::FlightMode::Partial) => Mode::Partial,
                Ok(pb::FlightMode::Unknown) => Mode::Unknown,
                Err(_) => {
                    return Err(ServiceError::invalid("mode", format!("unknown flight mode {}", req.mode)))
                }
            };
            let sensor_range_m = positive_or_zero("sensor_range_m", req.sensor_range_m)?;
            if mode != Mode::Known && sensor_range_m == 0.0 {
                return Err(ServiceError::invalid(
                    "sensor_range_m",
                    "must be > 0 for PARTIAL and UNKNOWN flights",
                ));
            }
            let start = convert::point("start", req.start.as_ref())?;
            let goal = convert::point("goal", req.goal.as_ref())?;
            let session = self.store.map(&req.map_id)?;
            let setup = convert::plan_options(req.options.as_ref(), session.latest().map())?;
            if setup.baseline.is_some() {
                return Err(ServiceError::invalid(
                    "options.planner",
                    "flights replan with D-TIG, which plans with S-TIG: choose S_TIG or S_TIG_PAPER",
                ));
            }
            let spec = FlightSpec {
                flight_id: req.flight_id,
                vehicle_id: req.vehicle_id,
                start,
                goal,
                mode,
                sensor_range_m,
                setup,
            };
            let store = self.store.clone();
            let flight = blocking(move || FlightSession::start(&store, &session, spec)).await?;
            Ok(flight.snapshot())
        }
        .await;
        outcome(t, r)
    }

    async fn get_flight(
        &self,
        request: Request<pb::GetFlightRequest>,
    ) -> Result<Response<pb::Flight>, Status> {
        let t = Instant::now();
        let r = self.store.flight(&request.into_inner().flight_id).map(|f| f.snapshot());
        outcome(t, r)
    }

    async fn list_flights(
        &self,
        request: Request<pb::ListFlightsRequest>,
    ) -> Result<Response<pb::ListFlightsResponse>, Status> {
        let t = Instant::now();
        let r = (|| {
            let req = request.into_inner();
            // The filter is part of the scope: a token walks one listing.
            let scope = format!("ListFlights map={}", req.map_id);
            let page = page_request(req.page_size, &req.page_token, &scope, |k| Some(k.to_string()))?;
            let mut flights: Vec<Arc<FlightSession>> = if req.map_id.is_empty() {
                self.store.flights.iter().map(|f| f.value().clone()).collect()
            } else {
                self.store.map(&req.map_id)?.flight_list()
            };
            flights.sort_by(|a, b| a.id.cmp(&b.id));
            let (flights, next) = page.select(flights, |f| f.id.clone());
            Ok(pb::ListFlightsResponse {
                flights: flights.iter().map(|f| f.snapshot()).collect(),
                next_page_token: next.map(|k| page_token(&scope, &k)).unwrap_or_default(),
            })
        })();
        outcome(t, r)
    }

    async fn report_progress(
        &self,
        request: Request<pb::ReportProgressRequest>,
    ) -> Result<Response<pb::ReportProgressResponse>, Status> {
        let t = Instant::now();
        let r = async {
            let req = request.into_inner();
            let position = req.position.as_ref().map(|p| convert::point("position", Some(p))).transpose()?;
            let sensed = req
                .sensed
                .iter()
                .enumerate()
                .map(|(i, o)| convert::obstacle(&format!("sensed[{i}]"), o).map(Change::Upsert))
                .collect::<Result<Vec<_>, _>>()?;
            let flight = self.store.flight(&req.flight_id)?;
            let map = self.store.map(&flight.map_id)?;
            let store = self.store.clone();
            let f = flight.clone();
            let (event, map_version) = blocking(move || f.report(&store, &map, position, &sensed)).await?;
            Ok(pb::ReportProgressResponse {
                flight: Some(flight.snapshot()),
                event: event.map(|e| (*e).clone()),
                map_version,
            })
        }
        .await;
        outcome(t, r)
    }

    async fn end_flight(
        &self,
        request: Request<pb::EndFlightRequest>,
    ) -> Result<Response<pb::EndFlightResponse>, Status> {
        let t = Instant::now();
        let r = (|| {
            let flight = self.store.flight(&request.into_inner().flight_id)?;
            if !flight.end() {
                return Err(ServiceError::not_found("flight", flight.id.clone()));
            }
            forget(&self.store, self.store.map(&flight.map_id).ok().as_deref(), &flight);
            Ok(pb::EndFlightResponse {})
        })();
        outcome(t, r)
    }

    type WatchFlightStream = ReceiverStream<WatchItem>;

    async fn watch_flight(
        &self,
        request: Request<pb::WatchFlightRequest>,
    ) -> Result<Response<Self::WatchFlightStream>, Status> {
        let t = Instant::now();
        let r = (|| {
            if *self.stop.borrow() {
                return Err(ServiceError::ShuttingDown);
            }
            let flight = self.store.flight(&request.into_inner().flight_id)?;
            self.store.reserve(Limit::Watchers)?;
            let slot = WatcherSlot(self.store.clone());
            Ok(ReceiverStream::new(watch_flight(slot, flight, self.stop.clone())))
        })();
        outcome(t, r)
    }

    type WatchMapStream = ReceiverStream<WatchItem>;

    async fn watch_map(
        &self,
        request: Request<pb::WatchMapRequest>,
    ) -> Result<Response<Self::WatchMapStream>, Status> {
        let t = Instant::now();
        let r = (|| {
            if *self.stop.borrow() {
                return Err(ServiceError::ShuttingDown);
            }
            let map = self.store.map(&request.into_inner().map_id)?;
            self.store.reserve(Limit::Watchers)?;
            let slot = WatcherSlot(self.store.clone());
            Ok(ReceiverStream::new(watch_map(slot, map, self.stop.clone())))
        })();
        outcome(t, r)
    }
}
