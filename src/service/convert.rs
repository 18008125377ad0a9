//! Proto <-> domain conversion, at the edge: every proto message a handler
//! receives is checked and turned into core or domain types here (errors
//! name the request field), and every answer and event of the domain is
//! turned back into proto here. The domain modules never see a proto type.

use super::events::{Blocked, EventKind, FlightEvent, FlightView, MapEvent, Mode, Phase};
use super::flights::FlightSpec;
use super::pb;
use super::planning::{named_obstacles, PlanAnswer, PlanSetup};
use super::status::ServiceError;
use super::store::{MapSession, MapVersion, ObstacleEdit};
use std::time::Duration;
use tig_core::dynamic::ReplanKind;
use tig_core::geometry::Point;
use tig_core::map::{validate_id, Bounds, Clearance, Map, Obstacle, ObstacleId};
use tig_core::metrics::PathMetrics;
use tig_core::pipeline::PlannedPath;
use tig_core::planner::{Budget, NoPathReason, PlannerKind, STig, STigParams, Variant};
use tig_core::scene::EndpointWarning;
use tig_core::smoothing::{PathPiece, SmoothParams, SmoothedPath};

/// A smoothed polyline has at most about this many points per map diagonal:
/// finer sample spacings are refused so no request can make the server
/// build an unbounded polyline.
const MAX_SAMPLES_PER_DIAGONAL: f64 = 20_000.0;

fn finite(field: &str, v: f64) -> Result<f64, ServiceError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ServiceError::invalid(field, format!("must be a finite number, got {v}")))
    }
}

/// A required point.
pub fn point(field: &str, p: Option<&pb::Point>) -> Result<Point, ServiceError> {
    let p = p.ok_or_else(|| ServiceError::invalid(field, "is required"))?;
    Ok(Point::new(finite(&format!("{field}.x"), p.x)?, finite(&format!("{field}.y"), p.y)?))
}

pub fn obstacle_id(field: &str, id: Option<&pb::ObstacleId>) -> Result<ObstacleId, ServiceError> {
    match id.and_then(|i| i.kind.as_ref()) {
        None => Err(ServiceError::invalid(field, "is required (num or name)")),
        Some(pb::obstacle_id::Kind::Num(n)) => Ok(ObstacleId::Int(*n)),
        Some(pb::obstacle_id::Kind::Name(s)) => {
            validate_id(field, s)?;
            Ok(ObstacleId::Str(s.clone()))
        }
    }
}

/// An obstacle's id and numbers; its geometry (finite, positive axes) is
/// checked by the core with the obstacle's id in the message.
pub fn obstacle(field: &str, o: &pb::Obstacle) -> Result<Obstacle, ServiceError> {
    Ok(Obstacle {
        id: obstacle_id(&format!("{field}.id"), o.id.as_ref())?,
        x: o.x,
        y: o.y,
        a: o.a,
        b: o.b,
        theta: o.theta,
    })
}

/// A map spec; the core validates bounds, margin and obstacles.
pub fn map_spec(field: &str, spec: Option<&pb::MapSpec>) -> Result<Map, ServiceError> {
    let spec = spec.ok_or_else(|| ServiceError::invalid(field, "is required"))?;
    let b = spec
        .bounds
        .as_ref()
        .ok_or_else(|| ServiceError::invalid(format!("{field}.bounds"), "is required"))?;
    let obstacles = spec
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| obstacle(&format!("{field}.obstacles[{i}]"), o))
        .collect::<Result<_, _>>()?;
    Ok(Map {
        name: spec.name.clone(),
        bounds: Bounds::from([b.xmin, b.ymin, b.xmax, b.ymax]),
        safety_margin: spec.safety_margin,
        clearance: clearance_model(spec.clearance_model)?,
        obstacles,
    })
}

/// A clearance model; unspecified is the core's default.
pub fn clearance_model(value: i32) -> Result<Clearance, ServiceError> {
    match pb::ClearanceModel::try_from(value) {
        Ok(pb::ClearanceModel::Unspecified) => Ok(Clearance::default()),
        Ok(pb::ClearanceModel::Offset) => Ok(Clearance::Offset),
        Ok(pb::ClearanceModel::Eq1) => Ok(Clearance::Eq1),
        Err(_) => {
            Err(ServiceError::invalid("spec.clearance_model", format!("unknown clearance model {value}")))
        }
    }
}

pub fn pb_clearance_model(c: Clearance) -> pb::ClearanceModel {
    match c {
        Clearance::Offset => pb::ClearanceModel::Offset,
        Clearance::Eq1 => pb::ClearanceModel::Eq1,
    }
}

fn pb_warning(w: &EndpointWarning) -> pb::EndpointWarning {
    pb::EndpointWarning {
        endpoint: w.which.to_string(),
        obstacle: Some(pb_obstacle_id(&w.obstacle)),
        distance_m: w.distance_m,
        kept_m: w.kept_m,
        message: w.to_string(),
    }
}

pub fn changes(list: &[pb::ObstacleChange]) -> Result<Vec<ObstacleEdit>, ServiceError> {
    if list.is_empty() {
        return Err(ServiceError::invalid("changes", "at least one change is required"));
    }
    list.iter()
        .enumerate()
        .map(|(i, c)| {
            let field = format!("changes[{i}]");
            match &c.change {
                None => Err(ServiceError::invalid(field, "is empty (set add, update or remove)")),
                Some(pb::obstacle_change::Change::Add(o)) => {
                    Ok(ObstacleEdit::add(obstacle(&format!("{field}.add"), o)?))
                }
                Some(pb::obstacle_change::Change::Update(o)) => {
                    Ok(ObstacleEdit::update(obstacle(&format!("{field}.update"), o)?))
                }
                Some(pb::obstacle_change::Change::Remove(id)) => {
                    Ok(ObstacleEdit::remove(obstacle_id(&format!("{field}.remove"), Some(id))?))
                }
            }
        })
        .collect()
}

/// Obstacles a vehicle reports, each added or updated.
pub fn sensed(list: &[pb::Obstacle]) -> Result<Vec<ObstacleEdit>, ServiceError> {
    list.iter()
        .enumerate()
        .map(|(i, o)| obstacle(&format!("sensed[{i}]"), o).map(ObstacleEdit::upsert))
        .collect()
}

/// A StartFlight request, checked up to the map it names.
pub struct FlightRequest {
    pub map_id: String,
    options: Option<pb::PlanOptions>,
    flight_id: String,
    vehicle_id: String,
    start: Point,
    goal: Point,
    mode: Mode,
    sensor_range_m: f64,
}

/// Checks a StartFlight request's fields, except its options, which depend
/// on the map (see [`FlightRequest::spec`]).
pub fn flight_request(req: pb::StartFlightRequest) -> Result<FlightRequest, ServiceError> {
    // Empty flight and vehicle ids are allowed: the server names the
    // flight, and the vehicle is anonymous.
    if !req.flight_id.is_empty() {
        validate_id("flight_id", &req.flight_id)?;
    }
    if !req.vehicle_id.is_empty() {
        validate_id("vehicle_id", &req.vehicle_id)?;
    }
    let mode = mode(req.mode)?;
    let sensor_range_m = req.sensor_range_m;
    if !(sensor_range_m.is_finite() && sensor_range_m >= 0.0) {
        return Err(ServiceError::invalid(
            "sensor_range_m",
            format!("must be a finite number >= 0, got {sensor_range_m}"),
        ));
    }
    if mode != Mode::Known && sensor_range_m == 0.0 {
        return Err(ServiceError::invalid("sensor_range_m", "must be > 0 for PARTIAL and UNKNOWN flights"));
    }
    Ok(FlightRequest {
        start: point("start", req.start.as_ref())?,
        goal: point("goal", req.goal.as_ref())?,
        map_id: req.map_id,
        options: req.options,
        flight_id: req.flight_id,
        vehicle_id: req.vehicle_id,
        mode,
        sensor_range_m,
    })
}

impl FlightRequest {
    /// The flight to start on `map` (its size bounds the sample spacing).
    pub fn spec(self, map: &Map) -> Result<FlightSpec, ServiceError> {
        let setup = plan_options(self.options.as_ref(), map)?;
        if setup.baseline.is_some() {
            return Err(ServiceError::invalid(
                "options.planner",
                "flights replan with D-TIG, which plans with S-TIG: choose S_TIG or S_TIG_PAPER",
            ));
        }
        Ok(FlightSpec {
            flight_id: self.flight_id,
            vehicle_id: self.vehicle_id,
            start: self.start,
            goal: self.goal,
            mode: self.mode,
            sensor_range_m: self.sensor_range_m,
            setup,
        })
    }
}

/// A flight mode; unspecified is KNOWN.
pub fn mode(value: i32) -> Result<Mode, ServiceError> {
    match pb::FlightMode::try_from(value) {
        Ok(pb::FlightMode::Unspecified | pb::FlightMode::Known) => Ok(Mode::Known),
        Ok(pb::FlightMode::Partial) => Ok(Mode::Partial),
        Ok(pb::FlightMode::Unknown) => Ok(Mode::Unknown),
        Err(_) => Err(ServiceError::invalid("mode", format!("unknown flight mode {value}"))),
    }
}

/// The planner a request names; unspecified is S-TIG, the default.
fn planner_kind(value: i32) -> Result<PlannerKind, ServiceError> {
    Ok(match pb::PlannerKind::try_from(value) {
        Ok(pb::PlannerKind::Unspecified | pb::PlannerKind::STig) => PlannerKind::STig,
        Ok(pb::PlannerKind::STigPaper) => PlannerKind::STigPaper,
        Ok(pb::PlannerKind::Astar) => PlannerKind::AStar,
        Ok(pb::PlannerKind::Prm) => PlannerKind::Prm,
        Ok(pb::PlannerKind::PrmShortcut) => PlannerKind::PrmShortcut,
        Ok(pb::PlannerKind::RrtStar) => PlannerKind::RrtStar,
        Ok(pb::PlannerKind::RrtStarShortcut) => PlannerKind::RrtStarShortcut,
        Ok(pb::PlannerKind::TangentGraph) => PlannerKind::TangentGraph,
        Ok(pb::PlannerKind::Appatt) => PlannerKind::Appatt,
        Ok(pb::PlannerKind::Apf) => PlannerKind::Apf,
        Err(_) => return Err(ServiceError::invalid("options.planner", format!("unknown planner {value}"))),
    })
}

/// Checks the options against `map` (the sample spacing's floor depends on
/// its size).
pub fn plan_options(o: Option<&pb::PlanOptions>, map: &Map) -> Result<PlanSetup, ServiceError> {
    let default = pb::PlanOptions::default();
    let o = o.unwrap_or(&default);
    let kind = planner_kind(o.planner)?;
    // A baseline still carries an S-TIG setup: flights always fly S-TIG.
    let (variant, baseline) = match kind.stig_variant() {
        Some(variant) => (variant, None),
        None => (Variant::CostSoFar, Some(kind)),
    };
    if baseline.is_some() {
        let stig_only = [
            ("options.alpha", o.alpha.is_some()),
            ("options.virtual_margin_m", o.virtual_margin_m.is_some()),
        ];
        if let Some((field, _)) = stig_only.iter().find(|(_, set)| *set) {
            return Err(ServiceError::invalid(*field, "applies to S-TIG only"));
        }
    }
    let non_negative = |field: &str, v: Option<f64>, default: f64| -> Result<f64, ServiceError> {
        match v {
            None => Ok(default),
            Some(v) if v.is_finite() && v >= 0.0 => Ok(v),
            Some(v) => Err(ServiceError::invalid(field, format!("must be a finite number >= 0, got {v}"))),
        }
    };
    let defaults = STigParams::default();
    let stig = STig {
        params: STigParams {
            alpha: non_negative("options.alpha", o.alpha, defaults.alpha)?,
            virtual_margin_m: non_negative(
                "options.virtual_margin_m",
                o.virtual_margin_m,
                defaults.virtual_margin_m,
            )?,
            variant,
            ..defaults
        },
    };
    let min_turn_radius_m =
        o.min_turn_radius_m.map(|r| non_negative("options.min_turn_radius_m", Some(r), 0.0)).transpose()?;
    let sample_spacing_m = match o.sample_spacing_m {
        None => tig_core::smoothing::DEFAULT_SAMPLE_SPACING_M,
        Some(s) if s.is_finite() && s > 0.0 => s,
        Some(s) => {
            return Err(ServiceError::invalid(
                "options.sample_spacing_m",
                format!("must be a finite number > 0, got {s}"),
            ))
        }
    };
    let floor = map.bounds.diagonal() / MAX_SAMPLES_PER_DIAGONAL;
    if o.smoothing != Some(false) && sample_spacing_m < floor {
        return Err(ServiceError::invalid(
            "options.sample_spacing_m",
            format!("{sample_spacing_m} m is too fine for this map: at least {floor:.3e} m"),
        ));
    }
    let smoothing = (o.smoothing != Some(false)).then_some(SmoothParams {
        min_turn_radius_m,
        sample_spacing_m,
        sample_lines: o.sample_lines.unwrap_or(false),
    });
    let mut budget = Budget::default();
    match o.max_expansions {
        Some(0) => return Err(ServiceError::invalid("options.max_expansions", "must be >= 1")),
        Some(n) => budget.max_expansions = n as usize,
        None => {}
    }
    Ok(PlanSetup { stig, baseline, smoothing, budget })
}

pub fn pb_point(p: &Point) -> pb::Point {
    pb::Point { x: p.x, y: p.y }
}

pub fn pb_points(ps: &[Point]) -> Vec<pb::Point> {
    ps.iter().map(pb_point).collect()
}

pub fn pb_obstacle_id(id: &ObstacleId) -> pb::ObstacleId {
    pb::ObstacleId {
        kind: Some(match id {
            ObstacleId::Int(n) => pb::obstacle_id::Kind::Num(*n),
            ObstacleId::Str(s) => pb::obstacle_id::Kind::Name(s.clone()),
        }),
    }
}

pub fn pb_obstacle(o: &Obstacle) -> pb::Obstacle {
    pb::Obstacle { id: Some(pb_obstacle_id(&o.id)), x: o.x, y: o.y, a: o.a, b: o.b, theta: o.theta }
}

pub fn pb_map_spec(map: &Map) -> pb::MapSpec {
    pb::MapSpec {
        name: map.name.clone(),
        bounds: Some(pb::Bounds {
            xmin: map.bounds.min.x,
            ymin: map.bounds.min.y,
            xmax: map.bounds.max.x,
            ymax: map.bounds.max.y,
        }),
        safety_margin: map.safety_margin,
        obstacles: map.obstacles.iter().map(pb_obstacle).collect(),
        clearance_model: pb_clearance_model(map.clearance) as i32,
    }
}

/// A map version as CreateMap and GetMap answer it.
pub fn pb_map(session: &MapSession, version: &MapVersion, n_flights: usize) -> pb::Map {
    pb::Map {
        map_id: session.id().to_string(),
        version: version.version(),
        spec: Some(pb_map_spec(version.map())),
        n_flights: n_flights as u32,
    }
}

/// A map's latest version as ListMaps lists it.
pub fn pb_map_summary(session: &MapSession, n_flights: usize) -> pb::MapSummary {
    let v = session.latest();
    pb::MapSummary {
        map_id: session.id().to_string(),
        version: v.version(),
        name: v.map().name.clone(),
        n_obstacles: v.map().obstacles.len() as u32,
        n_flights: n_flights as u32,
    }
}

pub fn pb_duration(d: Duration) -> prost_types::Duration {
    prost_types::Duration { seconds: d.as_secs() as i64, nanos: d.subsec_nanos() as i32 }
}

fn pb_metrics(m: &PathMetrics) -> pb::PathMetrics {
    pb::PathMetrics {
        length_m: m.length_m,
        turning_rad: m.turning_rad,
        min_clearance_inflated_m: m.min_clearance_inflated_m,
        min_clearance_real_m: m.min_clearance_real_m,
        n_points: m.n_waypoints as u32,
    }
}

fn pb_smoothed(s: &SmoothedPath) -> pb::SmoothedPath {
    let pieces = s
        .pieces
        .iter()
        .map(|piece| pb::PathPiece {
            piece: Some(match piece {
                PathPiece::Line { from, to } => pb::path_piece::Piece::Line(pb::LineSegment {
                    from: Some(pb_point(from)),
                    to: Some(pb_point(to)),
                }),
                PathPiece::Curve(c) => pb::path_piece::Piece::Curve(pb::QuadBezier {
                    p0: Some(pb_point(&c.p0)),
                    p1: Some(pb_point(&c.p1)),
                    p2: Some(pb_point(&c.p2)),
                }),
            }),
        })
        .collect();
    pb::SmoothedPath {
        pieces,
        polyline: pb_points(&s.polyline),
        min_radius_violations: s.min_radius_violations.iter().map(|&i| i as u32).collect(),
    }
}

/// A found path.
pub fn pb_planned(path: &PlannedPath) -> pb::PlanPathResponse {
    pb::PlanPathResponse {
        status: pb::PlanStatus::Ok as i32,
        planner: path.planner.to_string(),
        waypoints: pb_points(&path.waypoints),
        smoothed: path.smoothed.as_ref().map(pb_smoothed),
        raw_metrics: Some(pb_metrics(&path.raw)),
        smoothed_metrics: path.smooth.as_ref().map(pb_metrics),
        expansions: path.expansions as u64,
        plan_time: Some(pb_duration(path.plan_time)),
        total_time: Some(pb_duration(path.plan_time + path.smooth_time + path.verify_time)),
        clearance_model: pb_clearance_model(path.clearance) as i32,
        warnings: path.warnings.iter().map(pb_warning).collect(),
        ..Default::default()
    }
}

/// "No path" as an answer. The deadline and cancellation reasons are
/// errors, not answers: the caller maps those before calling this.
pub fn pb_no_path(reason: &NoPathReason) -> pb::NoPath {
    let code = match reason {
        NoPathReason::Separated { .. } => pb::NoPathCode::Separated,
        NoPathReason::GoalCovered { .. } => pb::NoPathCode::GoalCovered,
        NoPathReason::SearchExhausted => pb::NoPathCode::SearchExhausted,
        NoPathReason::ExpansionLimit { .. } => pb::NoPathCode::ExpansionLimit,
        NoPathReason::GridTooLarge { .. } => pb::NoPathCode::GridTooLarge,
        NoPathReason::LocalMinimum { .. } => pb::NoPathCode::LocalMinimum,
        NoPathReason::SamplesExhausted { .. } => pb::NoPathCode::SamplesExhausted,
        NoPathReason::Infeasible(_) => pb::NoPathCode::Infeasible,
        NoPathReason::DeadlineExceeded | NoPathReason::Cancelled => pb::NoPathCode::Unspecified,
    };
    pb::NoPath {
        code: code as i32,
        message: reason.to_string(),
        obstacles: named_obstacles(reason).iter().map(pb_obstacle_id).collect(),
    }
}

/// A PlanPath answer on version `version` of `map_id` (empty and 0 for an
/// inline map).
pub fn pb_plan_answer(answer: &PlanAnswer, map_id: String, version: u64) -> pb::PlanPathResponse {
    let response = match answer {
        PlanAnswer::Path(path) => pb_planned(path),
        PlanAnswer::NoPath { planner, reason, expansions, plan_time, clearance } => pb::PlanPathResponse {
            status: pb::PlanStatus::NoPath as i32,
            clearance_model: pb_clearance_model(*clearance) as i32,
            no_path: Some(pb_no_path(reason)),
            planner: planner.to_string(),
            expansions: *expansions as u64,
            plan_time: Some(pb_duration(*plan_time)),
            ..Default::default()
        },
    };
    pb::PlanPathResponse { map_id, map_version: version, ..response }
}

fn pb_blocked(blocked: &Blocked) -> pb::NoPath {
    match blocked {
        Blocked::NoPath(reason) => pb_no_path(reason),
        Blocked::VehicleInside(_) => pb::NoPath {
            code: pb::NoPathCode::VehicleInside as i32,
            message: blocked.to_string(),
            obstacles: blocked.obstacles().iter().map(pb_obstacle_id).collect(),
        },
    }
}

pub fn pb_mode(mode: Mode) -> pb::FlightMode {
    match mode {
        Mode::Known => pb::FlightMode::Known,
        Mode::Partial => pb::FlightMode::Partial,
        Mode::Unknown => pb::FlightMode::Unknown,
    }
}

fn pb_phase(phase: Phase) -> pb::FlightState {
    match phase {
        Phase::Active => pb::FlightState::Active,
        Phase::Blocked => pb::FlightState::Blocked,
        Phase::Ended => pb::FlightState::Ended,
    }
}

/// A flight as GetFlight and the other flight answers show it.
pub fn pb_flight(f: &FlightView<'_>) -> pb::Flight {
    pb::Flight {
        flight_id: f.flight_id.to_string(),
        map_id: f.map_id.to_string(),
        vehicle_id: f.vehicle_id.to_string(),
        mode: pb_mode(f.mode) as i32,
        state: pb_phase(f.phase) as i32,
        position: Some(pb_point(&f.position)),
        goal: Some(pb_point(&f.goal)),
        raw_path: pb_points(f.raw_path),
        flyable_path: pb_points(f.flyable_path),
        map_version: f.map_version,
        seq: f.seq,
        n_known_obstacles: f.n_known_obstacles as u32,
        blocked: f.blocked.map(pb_blocked),
    }
}

/// The flight's current state as a SNAPSHOT event.
pub fn pb_snapshot_event(f: &FlightView<'_>) -> pb::FlightEvent {
    pb::FlightEvent {
        kind: pb::EventKind::Snapshot as i32,
        flight_id: f.flight_id.to_string(),
        map_id: f.map_id.to_string(),
        seq: f.seq,
        map_version: f.map_version,
        state: pb_phase(f.phase) as i32,
        position: Some(pb_point(&f.position)),
        flyable_path: pb_points(f.flyable_path),
        raw_path: pb_points(f.raw_path),
        no_path: f.blocked.map(pb_blocked),
        ..Default::default()
    }
}

/// A published flight event.
pub fn pb_flight_event(ev: &FlightEvent) -> pb::FlightEvent {
    let kind = match &ev.kind {
        EventKind::Started => pb::EventKind::Started,
        EventKind::Replanned(_) => pb::EventKind::Replanned,
        EventKind::Blocked { .. } => pb::EventKind::Blocked,
        EventKind::Cleared => pb::EventKind::Cleared,
        EventKind::Ended => pb::EventKind::Ended,
    };
    let mut out = pb::FlightEvent {
        kind: kind as i32,
        flight_id: ev.flight_id.clone(),
        map_id: ev.map_id.clone(),
        seq: ev.seq,
        map_version: ev.map_version,
        state: pb_phase(ev.phase) as i32,
        position: Some(pb_point(&ev.position)),
        ..Default::default()
    };
    if let Some(paths) = &ev.paths {
        out.flyable_path = pb_points(&paths.flyable);
        out.raw_path = pb_points(&paths.raw);
    }
    match &ev.kind {
        EventKind::Replanned(r) => {
            out.replan_kind = match r.kind {
                ReplanKind::Splice => pb::ReplanKind::Splice,
                ReplanKind::FromPosition => pb::ReplanKind::FromPosition,
                ReplanKind::Resmooth => pb::ReplanKind::Resmooth,
            } as i32;
            out.replaced = Some(pb::Replaced {
                from_idx: r.replaced.from_idx as u32,
                to_idx: r.replaced.to_idx as u32,
                from_s_m: r.replaced.from_s_m,
                to_s_m: r.replaced.to_s_m,
            });
            out.subpath = pb_points(&r.subpath);
            out.blocked_by = r.blocked_by.iter().map(pb_obstacle_id).collect();
            out.replan_time = Some(pb_duration(r.replan_time));
        }
        EventKind::Blocked { reason, blocked_by } => {
            out.no_path = Some(pb_blocked(reason));
            out.blocked_by = blocked_by.iter().map(pb_obstacle_id).collect();
        }
        EventKind::Started | EventKind::Cleared | EventKind::Ended => {}
    }
    out
}

/// An event of map `map_id`'s stream.
pub fn pb_map_event(map_id: &str, ev: &MapEvent) -> pb::FlightEvent {
    let (kind, seq, version) = match ev {
        MapEvent::Flight(ev) => return pb_flight_event(ev),
        MapEvent::Updated { seq, version } => (pb::EventKind::MapUpdated, *seq, *version),
        MapEvent::Deleted { seq, version } => (pb::EventKind::MapDeleted, *seq, *version),
    };
    pb::FlightEvent {
        kind: kind as i32,
        map_id: map_id.to_string(),
        seq,
        map_version: version,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_map() -> Map {
        Map {
            name: "t".into(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 1.0,
            clearance: Clearance::default(),
            obstacles: vec![],
        }
    }

    #[test]
    fn bad_options_name_their_field() {
        let map = small_map();
        let bad = |o: pb::PlanOptions| plan_options(Some(&o), &map).unwrap_err().to_string();
        assert!(bad(pb::PlanOptions { alpha: Some(f64::NAN), ..Default::default() })
            .starts_with("options.alpha:"));
        assert!(bad(pb::PlanOptions { sample_spacing_m: Some(0.0), ..Default::default() })
            .starts_with("options.sample_spacing_m:"));
        assert!(
            bad(pb::PlanOptions { sample_spacing_m: Some(1e-6), ..Default::default() }).contains("too fine")
        );
        assert!(bad(pb::PlanOptions { planner: 99, ..Default::default() }).starts_with("options.planner:"));
        let ok = plan_options(None, &map).unwrap();
        assert_eq!(ok.smoothing, Some(SmoothParams::default()));
        let raw = plan_options(Some(&pb::PlanOptions { smoothing: Some(false), ..Default::default() }), &map)
            .unwrap();
        assert_eq!(raw.smoothing, None);
    }

    #[test]
    fn obstacle_ids_must_be_set_and_short() {
        assert!(obstacle_id("id", None).is_err());
        assert!(obstacle_id("id", Some(&pb::ObstacleId { kind: None })).is_err());
        let empty = pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Name(String::new())) };
        assert!(
            obstacle_id("x.id", Some(&empty)).unwrap_err().to_string().starts_with("x.id \"\" is empty"),
            "the core's id rule, naming the field"
        );
        let long = pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Name("n".repeat(129))) };
        assert!(obstacle_id("id", Some(&long)).is_err());
        let seven = pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Num(7)) };
        assert_eq!(obstacle_id("id", Some(&seven)).unwrap(), ObstacleId::Int(7));
    }
}
