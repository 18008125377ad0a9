//! The one place a query goes from map to flyable path: plan, verify the raw
//! path, smooth, verify the sampled smoothed path, and measure. The CLI and
//! the service both call [`plan_path`], so no path reaches a user without
//! passing the exact check of [`crate::verify`]. The budget's deadline and
//! cancel flag bound every stage, not only the search: smoothing, both
//! checks and the metrics stop within about a millisecond of them, and a plan stopped at
//! any stage is a [`PlanFailure::NoPath`] with the reason, never a path.

use crate::geometry::Point;
use crate::map::Clearance;
use crate::metrics::PathMetrics;
use crate::planner::{Budget, NoPath, Planner};
use crate::scene::{EndpointWarning, Scene};
use crate::smoothing::{smooth_within, SmoothParams, SmoothedPath};
use crate::verify::{verify_polyline_within, Violation};
use std::time::{Duration, Instant};

/// A planned, verified and (optionally) smoothed path with its metrics.
#[derive(Debug, Clone)]
pub struct PlannedPath {
    pub planner: &'static str,
    /// Raw waypoints, start to goal inclusive.
    pub waypoints: Vec<Point>,
    /// The smoothed path, when smoothing was asked for.
    pub smoothed: Option<SmoothedPath>,
    /// Metrics of the raw path (length, turning, clearances).
    pub raw: PathMetrics,
    /// Metrics of the sampled smoothed polyline, when smoothed.
    pub smooth: Option<PathMetrics>,
    pub expansions: usize,
    pub plan_time: Duration,
    pub smooth_time: Duration,
    /// Time spent in the exact verification of both polylines.
    pub verify_time: Duration,
    /// The clearance model the path was planned and verified under.
    pub clearance: Clearance,
    /// Endpoints closer than the safety margin to a real obstacle, and the
    /// clearance the path keeps from it instead ([`Scene::for_query`]).
    pub warnings: Vec<EndpointWarning>,
}

impl PlannedPath {
    /// The polyline a vehicle flies: the smoothed one, or the raw one.
    pub fn flyable(&self) -> &[Point] {
        self.smoothed.as_ref().map_or(&self.waypoints, |s| &s.polyline)
    }
}

/// Why [`plan_path`] returned no path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanFailure {
    /// The planner's answer: no path, with the reason; or the budget's
    /// deadline or cancel flag stopped a later stage (the reason says which,
    /// the stats are the planner's).
    #[error("no path: {}", .0.reason)]
    NoPath(NoPath),
    /// The planner returned a path that fails the exact check. This is a bug
    /// in a planner; the path is withheld rather than handed out.
    #[error("the {planner} path failed verification ({stage}): {violation}")]
    Rejected { planner: &'static str, stage: &'static str, violation: Violation },
}

/// Plans from `start` to `goal`, verifies, smooths (when `smoothing` is
/// given) and measures.
///
/// ```
/// use tig_core::geometry::Point;
/// use tig_core::pipeline::plan_path;
/// use tig_core::planner::{Budget, STig};
/// use tig_core::smoothing::SmoothParams;
/// use tig_core::verify::verify_polyline;
/// use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
/// use tig_core::scene::Scene;
///
/// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin,
/// // kept from every point of it (the offset model).
/// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
/// let map = Map {
///     name: "one".into(),
///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
///     safety_margin: 1.0,
///     clearance: Clearance::Offset,
///     obstacles: vec![obstacle],
/// };
/// let scene = Scene::new(map).unwrap();
///
/// let (start, goal) = (Point::new(10.0, 50.0), Point::new(90.0, 50.0));
/// let smoothing = SmoothParams::default();
/// let path = plan_path(&scene, &STig::default(), start, goal, Some(&smoothing), &Budget::default()).unwrap();
/// assert_eq!(path.planner, "s-tig");
/// assert_eq!((path.waypoints[0], *path.waypoints.last().unwrap()), (start, goal));
/// // The flyable (smoothed) polyline has passed the exact check, and is no
/// // longer than the raw path it smooths.
/// assert_eq!(verify_polyline(&scene, path.flyable()), Ok(()));
/// assert!(path.smooth.unwrap().length_m <= path.raw.length_m + 1e-9);
/// assert!(path.smooth.unwrap().min_clearance_real_m >= 1.0 - 1e-6);
/// ```
pub fn plan_path(
    scene: &Scene,
    planner: &dyn Planner,
    start: Point,
    goal: Point,
    smoothing: Option<&SmoothParams>,
    budget: &Budget,
) -> Result<PlannedPath, PlanFailure> {
    let (scene, warnings) = scene.for_query(&start, &goal);
    let scene: &Scene = &scene;
    let plan = planner.plan(scene, start, goal, budget).map_err(PlanFailure::NoPath)?;
    let name = planner.name();
    let stopped = |reason| PlanFailure::NoPath(NoPath { reason, stats: plan.stats });
    let t = Instant::now();
    verify_polyline_within(scene, &plan.waypoints, budget)
        .map_err(stopped)?
        .map_err(|violation| PlanFailure::Rejected { planner: name, stage: "raw waypoints", violation })?;
    let mut verify_time = t.elapsed();
    let t = Instant::now();
    let smoothed = match smoothing {
        Some(params) => Some(smooth_within(scene, &plan.waypoints, params, budget).map_err(stopped)?),
        None => None,
    };
    let smooth_time = t.elapsed();
    if let Some(s) = &smoothed {
        let t = Instant::now();
        verify_polyline_within(scene, &s.polyline, budget).map_err(stopped)?.map_err(|violation| {
            PlanFailure::Rejected { planner: name, stage: "smoothed polyline", violation }
        })?;
        verify_time += t.elapsed();
    }
    let raw = PathMetrics::compute_within(scene, &plan.waypoints, budget).map_err(stopped)?;
    let smooth = match &smoothed {
        Some(s) => Some(PathMetrics::compute_within(scene, &s.polyline, budget).map_err(stopped)?),
        None => None,
    };
    Ok(PlannedPath {
        planner: name,
        raw,
        smooth,
        waypoints: plan.waypoints,
        smoothed,
        expansions: plan.stats.expansions,
        plan_time: plan.stats.plan_time,
        smooth_time,
        verify_time,
        clearance: scene.clearance(),
        warnings,
    })
}
