//! The `tig.v1.PlannerService` handlers. Each one is the same frame
//! (`answer`: time it, log the outcome in the RPC's span, map the error in
//! one place, [`super::status`]) around the same three steps: validate and
//! convert the request ([`super::convert`]), call one domain function
//! ([`super::store`], [`super::flights`], [`super::planning`]), off the async
//! threads when it costs CPU, and convert the answer back.

use super::config::ServiceConfig;
use super::convert;
use super::cpu::blocking;
use super::deadline::request_deadline;
use super::fleet::Flights;
use super::page::{page_request, page_token};
use super::pb;
use super::pb::planner_service_server::PlannerService;
use super::plan_cache::PlanCache;
use super::planning::{check_endpoints, Planning};
use super::status::ServiceError;
use super::store::Store;
use super::watch::{watch_flight, watch_map, WatchItem, Watchers};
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
    /// PlanPath answers, as proto: a hit is an answer already converted, and
    /// the key is the request's canonical encoding (see [`PlanCache`]), so
    /// the cache lives here at the edge rather than in the domain.
    plan_cache: Arc<PlanCache>,
    /// Turns true when the server begins to shut down.
    stop: watch::Receiver<bool>,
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
    pub fn new(config: ServiceConfig, stop: watch::Receiver<bool>) -> Api {
        Api {
            flights: Arc::new(Flights::new(&config)),
            watchers: Arc::new(Watchers::new(config.max_watchers)),
            planning: Planning::new(config.plan_workers),
            plan_cache: Arc::new(PlanCache::new(config.plan_cache_bytes)),
            maps: Arc::new(Store::new(config)),
            stop,
        }
    }

    /// Stops every flight replan in progress (the server is shutting down).
    pub fn cancel_flights(&self) {
        self.flights.cancel_all();
    }

    /// The stored map version or the inline map the request names, or the
    /// cached answer to it.
    async fn plan_target(&self, req: &pb::PlanPathRequest) -> Result<Resolved, ServiceError> {
        match &req.target {
            None => Err(ServiceError::invalid("target", "set map_id or inline_map")),
            Some(pb::plan_path_request::Target::MapId(id)) => {
                let session = self.maps.map(id)?;
                let v = session.version(req.version)?;
                // Only complete answers are stored, so a hit is the
                // answer this same request got before, checks included.
                let key = PlanCache::key(session.created(), v.version(), req);
                if let Some(hit) = self.plan_cache.get(&key) {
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
                self.maps.check_obstacles(map.obstacles.len())?;
                let scene = Arc::new(blocking(move || Ok(Scene::new(map)?)).await?);
                Ok(Resolved::Plan(PlanTarget { map_id: String::new(), version: 0, scene, cache_key: None }))
            }
        }
    }
}

/// `answer`, unless its encoding is over `max` bytes (`--max-message-bytes`):
/// then RESOURCE_EXHAUSTED naming the limit. The answer is refused whole,
/// never cut: a truncated path would not reach the goal. Only for answers
/// to reads (PlanPath, GetFlight, ListFlights): a write's answer comes after
/// its commit, and refusing it then would report a failure that changed
/// something.
fn fit<T: prost::Message>(answer: T, max: usize) -> Result<T, ServiceError> {
    let bytes = answer.encoded_len();
    if bytes > max {
        return Err(ServiceError::ResponseTooLarge { bytes, max });
    }
    Ok(answer)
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
        answer(async {
            let req = request.into_inner();
            let map = convert::map_spec("spec", req.spec.as_ref())?;
            self.maps.check_obstacles(map.obstacles.len())?;
            let maps = self.maps.clone();
            let session = blocking(move || maps.create_map(&req.map_id, map)).await?;
            tokio::spawn(self.flights.worker(&session, self.stop.clone()));
            Ok(convert::pb_map(&session, &session.latest(), self.flights.count(&session)))
        })
        .await
    }

    async fn get_map(&self, request: Request<pb::GetMapRequest>) -> Result<Response<pb::Map>, Status> {
        answer(async {
            let req = request.into_inner();
            let session = self.maps.map(&req.map_id)?;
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
            let req = request.into_inner();
            const SCOPE: &str = "ListMaps";
            let page = page_request(req.page_size, &req.page_token, SCOPE, |k| k.parse::<u64>().ok())?;
            let (sessions, next) = page.select(self.maps.list_maps(), |s| s.created());
            let maps = sessions.iter().map(|s| convert::pb_map_summary(s, self.flights.count(s))).collect();
            let next_page_token = next.map(|k| page_token(SCOPE, &k.to_string())).unwrap_or_default();
            Ok(pb::ListMapsResponse { maps, next_page_token })
        })
        .await
    }

    async fn delete_map(
        &self,
        request: Request<pb::DeleteMapRequest>,
    ) -> Result<Response<pb::DeleteMapResponse>, Status> {
        answer(async {
            let req = request.into_inner();
            let ended = self.flights.delete_map(&self.maps, &req.map_id, req.expected_version)?;
            Ok(pb::DeleteMapResponse { n_flights_ended: ended as u32 })
        })
        .await
    }

    async fn update_obstacles(
        &self,
        request: Request<pb::UpdateObstaclesRequest>,
    ) -> Result<Response<pb::UpdateObstaclesResponse>, Status> {
        answer(async {
            let req = request.into_inner();
            let changes = convert::changes(&req.changes)?;
            let session = self.maps.map(&req.map_id)?;
            let (maps, s) = (self.maps.clone(), session.clone());
            let version = blocking(move || maps.update_obstacles(&s, req.expected_version, &changes)).await?;
            Ok(pb::UpdateObstaclesResponse {
                map_id: session.id().to_string(),
                version: version.version(),
                n_obstacles: version.map().obstacles.len() as u32,
                n_flights: self.flights.count(&session) as u32,
            })
        })
        .await
    }

    async fn plan_path(
        &self,
        request: Request<pb::PlanPathRequest>,
    ) -> Result<Response<pb::PlanPathResponse>, Status> {
        let timeout = self.maps.config().request_timeout;
        let deadline = request_deadline(request.metadata(), Instant::now(), timeout);
        answer(async {
            let req = request.into_inner();
            let target = match self.plan_target(&req).await? {
                Resolved::Cached(hit) => return Ok(pb::PlanPathResponse { cached: true, ..(*hit).clone() }),
                Resolved::Plan(target) => target,
            };
            let start = convert::point("start", req.start.as_ref())?;
            let goal = convert::point("goal", req.goal.as_ref())?;
            check_endpoints(target.scene.map(), &start, &goal)?;
            let setup = convert::plan_options(req.options.as_ref(), target.scene.map())?;
            let planned = self.planning.plan(target.scene, start, goal, setup, deadline).await?;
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
        answer(async {
            let checked = convert::flight_request(request.into_inner())?;
            let session = self.maps.map(&checked.map_id)?;
            let spec = checked.spec(session.latest().map())?;
            let flights = self.flights.clone();
            let flight = blocking(move || flights.start(&session, spec)).await?;
            Ok(flight.view(convert::pb_flight))
        })
        .await
    }

    async fn get_flight(
        &self,
        request: Request<pb::GetFlightRequest>,
    ) -> Result<Response<pb::Flight>, Status> {
        answer(async {
            let flight = self.flights.get(&request.into_inner().flight_id)?;
            fit(flight.view(convert::pb_flight), self.maps.config().max_message_bytes)
        })
        .await
    }

    async fn list_flights(
        &self,
        request: Request<pb::ListFlightsRequest>,
    ) -> Result<Response<pb::ListFlightsResponse>, Status> {
        answer(async {
            let req = request.into_inner();
            // The filter is part of the scope: a token walks one listing.
            let scope = format!("ListFlights map={}", req.map_id);
            let page = page_request(req.page_size, &req.page_token, &scope, |k| Some(k.to_string()))?;
            let flights = if req.map_id.is_empty() {
                self.flights.list_all()
            } else {
                self.flights.list_map(&*self.maps.map(&req.map_id)?)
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
        answer(async {
            let req = request.into_inner();
            let position = req.position.as_ref().map(|p| convert::point("position", Some(p))).transpose()?;
            let sensed = convert::sensed(&req.sensed)?;
            let flight = self.flights.get(&req.flight_id)?;
            let map = self.maps.map(flight.map_id())?;
            let (maps, f) = (self.maps.clone(), flight.clone());
            let (event, map_version) = blocking(move || f.report(&maps, &map, position, &sensed)).await?;
            Ok(pb::ReportProgressResponse {
                flight: Some(flight.view(convert::pb_flight)),
                event: event.map(|e| convert::pb_flight_event(&e)),
                map_version,
            })
        })
        .await
    }

    async fn end_flight(
        &self,
        request: Request<pb::EndFlightRequest>,
    ) -> Result<Response<pb::EndFlightResponse>, Status> {
        answer(async {
            self.flights.end(&self.maps, &request.into_inner().flight_id)?;
            Ok(pb::EndFlightResponse {})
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
            let flight = self.flights.get(&request.into_inner().flight_id)?;
            let slot = self.watchers.reserve()?;
            Ok(ReceiverStream::new(watch_flight(slot, flight, self.stop.clone())))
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
            let map = self.maps.map(&request.into_inner().map_id)?;
            let flights = self.flights.of_map(&map)?;
            let slot = self.watchers.reserve()?;
            Ok(ReceiverStream::new(watch_map(slot, map, flights, self.stop.clone())))
        })
        .await
    }
}
