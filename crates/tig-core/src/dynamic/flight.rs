//! D-TIG's incremental replanner (paper section 4.2): the state of one flight
//! and the one entry point, [`Flight::update`], that takes what changed and
//! answers whether the remaining path is still clear or how it was repaired.
//!
//! A repair is local, as the paper describes: the unaffected prefix and
//! suffix of the remaining raw path are kept, the blocked stretch between the
//! last free vertex before it and the first free vertex after it is replanned
//! with S-TIG on the known obstacles, spliced in, and the remaining path is
//! smoothed again. Only when no local splice is clear does the flight replan
//! from its position to the goal.

use crate::geometry::Point;
use crate::map::{validate_obstacle, Map, MapError, Obstacle, ObstacleId};
use crate::planner::{shortcut_polyline, Budget, NoPath, NoPathReason, Planner, STig, STigParams};
use crate::scene::Scene;
use crate::smoothing::{resmooth_within, smooth_within, SmoothParams, SmoothedPath};
use crate::verify::verify_polyline;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Expansion budget of one local splice attempt.
const LOCAL_EXPANSIONS: usize = 5_000;

/// How a flight plans and smooths.
#[derive(Debug, Clone, Default)]
pub struct FlightParams {
    pub stig: STigParams,
    /// `None` flies the raw waypoints.
    pub smoothing: Option<SmoothParams>,
    /// Budget for each replan (the initial plan too).
    pub budget: Budget,
}

/// One change to what the flight knows about its obstacles.
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleChange {
    /// A new obstacle, or new geometry for a known id (moved or resized).
    Upsert(Obstacle),
    Remove(ObstacleId),
}

/// Why an update was refused. A refused update changes nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error(transparent)]
    Map(#[from] MapError),
    #[error("obstacle {0} is not known to this flight")]
    UnknownObstacle(ObstacleId),
    #[error("no initial path: {0}")]
    NoInitialPath(NoPathReason),
}

/// Which part of the remaining path a replan replaced.
#[derive(Debug, Clone, PartialEq)]
pub struct Replaced {
    /// Indices into the remaining raw path before the replan: vertices
    /// `from_idx..=to_idx` were the ends of the replaced stretch (both kept).
    pub from_idx: usize,
    pub to_idx: usize,
    /// The same stretch as arc length along the old remaining raw path from
    /// the vehicle's position, metres.
    pub from_s_m: f64,
    pub to_s_m: f64,
}

/// Whether the replan spliced a local detour or started over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplanKind {
    /// Only the blocked stretch was replanned.
    Splice,
    /// No local detour was clear: replanned from the position to the goal.
    FromPosition,
    /// The raw path was clear but the smoothed one was not: smoothed again.
    Resmooth,
}

/// A repaired path.
#[derive(Debug, Clone, PartialEq)]
pub struct Replan {
    pub kind: ReplanKind,
    pub replaced: Replaced,
    /// The new raw stretch, from the replaced stretch's first vertex to its last.
    pub subpath: Vec<Point>,
    /// The obstacles that blocked the old path.
    pub blocked_by: Vec<ObstacleId>,
    pub replan_time: Duration,
}

/// The answer to [`Flight::update`].
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    /// The remaining path is still clear.
    Clear,
    Replanned(Replan),
    /// The goal cannot be reached on the known map, or the replan (search or
    /// smoothing) was stopped by the budget's deadline or cancel flag (the
    /// reason says which); the flight keeps its old path, which is blocked.
    Unreachable {
        reason: NoPathReason,
        blocked_by: Vec<ObstacleId>,
    },
    /// The vehicle is inside an inflated obstacle (it appeared too close to
    /// stop or turn): nothing can be planned from here.
    VehicleInside {
        obstacle: ObstacleId,
    },
}

/// One flight: what it knows and the path it has left.
#[derive(Debug, Clone)]
pub struct Flight {
    scene: Arc<Scene>,
    goal: Point,
    /// Remaining raw path; `raw[0]` is the vehicle's position.
    raw: Vec<Point>,
    /// Remaining flyable polyline (smoothed, or the raw path); starts at the
    /// position too.
    flyable: Vec<Point>,
    /// For each flyable point, the index into `raw` of the corner it heads
    /// for: the raw vertex whose turn it has not finished. This is what keeps
    /// the raw path in step with a vehicle that cuts the corners.
    heads: Vec<usize>,
    /// The last smoothing and the raw path it smoothed, for reuse.
    last_smoothing: Option<(SmoothedPath, Vec<Point>)>,
    params: FlightParams,
}

impl Flight {
    /// Plans the initial path with S-TIG on the known `map`.
    pub fn new(map: Map, start: Point, goal: Point, params: FlightParams) -> Result<Flight, FlightError> {
        let budget = params.budget.clone();
        Flight::new_within(map, start, goal, params, &budget)
    }

    /// [`Flight::new`], planning and smoothing the initial path within
    /// `first` instead of `params.budget` (which the replans use): for a
    /// caller whose own deadline or presence bounds the start, not the
    /// flight's life.
    pub fn new_within(
        map: Map,
        start: Point,
        goal: Point,
        params: FlightParams,
        first: &Budget,
    ) -> Result<Flight, FlightError> {
        map.validate_endpoint("start", &start)?;
        map.validate_endpoint("goal", &goal)?;
        // Under the offset model a start or goal too close to an obstacle
        // lowers its clearance for this flight (`Scene::for_query`).
        let scene = Arc::new(Scene::new(map)?.into_query(&start, &goal).0);
        let stig = STig { params: params.stig.clone() };
        let plan = stig.plan(&scene, start, goal, first).map_err(|e| FlightError::NoInitialPath(e.reason))?;
        let mut flight = Flight {
            scene,
            goal,
            raw: plan.waypoints,
            flyable: Vec::new(),
            heads: Vec::new(),
            last_smoothing: None,
            params,
        };
        flight.resmooth(flight.raw.clone(), first).map_err(FlightError::NoInitialPath)?;
        Ok(flight)
    }

    /// A flight that already flew part of its way, from what a store kept
    /// of it: its known `map` and its remaining raw path (`raw[0]` is the
    /// position, the last point the goal). The flyable path is smoothed
    /// again from `raw`; the path is not checked here (a blocked flight is
    /// restored blocked, and its next [`Flight::update`] says so).
    pub fn resume(map: Map, raw: Vec<Point>, params: FlightParams) -> Result<Flight, FlightError> {
        let Some(&goal) = raw.last() else {
            return Err(FlightError::Map(MapError::Malformed("a resumed flight needs a raw path".into())));
        };
        if let Some(p) = raw.iter().find(|p| !map.bounds.contains(p)) {
            return Err(FlightError::Map(MapError::OutsideBounds { which: "waypoint", x: p.x, y: p.y }));
        }
        let scene = Arc::new(Scene::new(map)?);
        let mut flight =
            Flight { scene, goal, raw, flyable: Vec::new(), heads: Vec::new(), last_smoothing: None, params };
        let budget = flight.params.budget.clone();
        flight.resmooth(flight.raw.clone(), &budget).map_err(FlightError::NoInitialPath)?;
        Ok(flight)
    }

    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    pub fn position(&self) -> Point {
        self.raw[0]
    }

    pub fn goal(&self) -> Point {
        self.goal
    }

    /// The remaining raw waypoints, from the position to the goal.
    pub fn raw_path(&self) -> &[Point] {
        &self.raw
    }

    /// The remaining polyline the vehicle flies, from the position to the goal.
    pub fn flyable_path(&self) -> &[Point] {
        &self.flyable
    }

    /// Applies obstacle changes and a new position (either may be empty), then
    /// checks the remaining path and repairs it if blocked. Invalid changes
    /// are refused as a whole and change nothing.
    pub fn update(
        &mut self,
        position: Option<Point>,
        changes: &[ObstacleChange],
    ) -> Result<Update, FlightError> {
        // Validate everything before touching anything.
        let scene = if changes.is_empty() {
            None
        } else {
            let at = position.unwrap_or(self.position());
            Some(Arc::new(apply_changes(self.scene.map(), changes)?.into_query(&at, &self.goal).0))
        };
        if let Some(p) = &position {
            let map = scene.as_ref().unwrap_or(&self.scene).map();
            match map.validate_endpoint("position", p) {
                Ok(()) | Err(MapError::InsideObstacle { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
        if let Some(scene) = scene {
            self.scene = scene;
        }
        if let Some(p) = position {
            self.move_to(p);
        }
        let t0 = Instant::now();
        if let Some(idx) = self.scene.containing_obstacle(&self.position()) {
            return Ok(Update::VehicleInside { obstacle: self.scene.obstacle_id(idx).clone() });
        }
        // With no obstacle change only the segments leaving the new position
        // are new; everything after them was clear at the last check.
        if changes.is_empty()
            && self.scene.is_clear(&self.raw[0], &self.raw[1])
            && self.scene.is_clear(&self.flyable[0], &self.flyable[1])
        {
            return Ok(Update::Clear);
        }
        let blocked = blocked_segments(&self.scene, &self.raw);
        if blocked.is_empty() {
            if self.scene.is_polyline_clear(&self.flyable) {
                return Ok(Update::Clear);
            }
            let n = self.raw.len() - 1;
            if let Err(reason) = self.resmooth(self.raw.clone(), &self.params.budget.clone()) {
                return Ok(Update::Unreachable {
                    reason,
                    blocked_by: self.blockers_of(&self.flyable.clone()),
                });
            }
            return Ok(Update::Replanned(Replan {
                kind: ReplanKind::Resmooth,
                replaced: self.replaced(0, n),
                subpath: self.raw.clone(),
                blocked_by: self.blockers_of(&self.flyable.clone()),
                replan_time: t0.elapsed(),
            }));
        }
        let blocked_by = self.blockers(&blocked);
        let (first, last) = (blocked[0], *blocked.last().unwrap());
        // The splice runs between vertices outside every obstacle: a pop-up
        // may have swallowed the vertices at the ends of the blocked stretch.
        let from =
            (0..=first).rev().find(|&i| self.scene.containing_shape(&self.raw[i]).is_none()).unwrap_or(0);
        let Some(to) =
            (last + 1..self.raw.len()).find(|&i| self.scene.containing_shape(&self.raw[i]).is_none())
        else {
            let obstacle = self
                .scene
                .containing_obstacle(&self.goal)
                .map_or_else(|| blocked_by[0].clone(), |i| self.scene.obstacle_id(i).clone());
            return Ok(Update::Unreachable { reason: NoPathReason::GoalCovered { obstacle }, blocked_by });
        };
        let stig = STig { params: self.params.stig.clone() };
        // A local attempt only needs "found or not", and should give up
        // early: the fallback from the position is there for the hard cases.
        // Splices are short local problems tried several at a time: one
        // direction each keeps the replan fast.
        let local = STig {
            params: STigParams { prove_no_path: false, both_directions: false, ..self.params.stig.clone() },
        };
        let local_budget = Budget {
            max_expansions: self.params.budget.max_expansions.min(LOCAL_EXPANSIONS),
            ..self.params.budget.clone()
        };
        let splice = |from: usize, to: usize| {
            local.plan(&self.scene, self.raw[from], self.raw[to], &local_budget).and_then(|plan| {
                let mut new_raw = self.raw[..from].to_vec();
                new_raw.extend_from_slice(&plan.waypoints);
                new_raw.extend_from_slice(&self.raw[to + 1..]);
                // The kept vertices at the junctions may now be detours (the
                // detour can pass beyond them and double back): drop them
                // where their neighbours see each other.
                shortcut_polyline(&self.scene, &mut new_raw, &local_budget)
                    .map_err(|reason| NoPath { reason, stats: plan.stats })?;
                Ok((from, to, plan.waypoints, new_raw))
            })
        };
        // The vertices next to a pop-up are often poor junctions: the old
        // path threaded a gap the pop-up now fills. So the splice may also
        // start at the vehicle and rejoin at the next free vertex; the
        // shortest of these local repairs wins.
        let next_free =
            (to + 1..self.raw.len()).find(|&i| self.scene.containing_shape(&self.raw[i]).is_none());
        let froms = if from > 0 { vec![from, 0] } else { vec![0] };
        let tos: Vec<usize> = std::iter::once(to).chain(next_free).collect();
        let best = froms
            .iter()
            .flat_map(|&f| tos.iter().map(move |&t| (f, t)))
            .filter_map(|(f, t)| splice(f, t).ok())
            .min_by(|a, b| crate::metrics::length(&a.3).total_cmp(&crate::metrics::length(&b.3)));
        let (kind, replaced, subpath, new_raw) = match best {
            Some((from, to, sub, new_raw)) => (ReplanKind::Splice, self.replaced(from, to), sub, new_raw),
            None => match stig.plan(&self.scene, self.position(), self.goal, &self.params.budget) {
                Ok(plan) => {
                    let replaced = self.replaced(0, self.raw.len() - 1);
                    (ReplanKind::FromPosition, replaced, plan.waypoints.clone(), plan.waypoints)
                }
                Err(no) => return Ok(Update::Unreachable { reason: no.reason, blocked_by }),
            },
        };
        debug_assert!(verify_polyline(&self.scene, &new_raw).is_ok());
        if let Err(reason) = self.resmooth(new_raw, &self.params.budget.clone()) {
            return Ok(Update::Unreachable { reason, blocked_by });
        }
        Ok(Update::Replanned(Replan { kind, replaced, subpath, blocked_by, replan_time: t0.elapsed() }))
    }

    /// Moves the vehicle to `p`: drops the parts of both remaining paths it
    /// has passed and starts them at `p`.
    fn move_to(&mut self, p: Point) {
        let k = locate(&self.flyable, &p);
        let mut head = self.heads[k];
        while head + 1 < self.raw.len() && on_segment(&p, &self.raw[head], &self.raw[head + 1]) {
            head += 1;
        }
        let mut next = k + 1;
        while next + 1 < self.flyable.len() && self.flyable[next] == p {
            next += 1;
        }
        let mut raw = Vec::with_capacity(self.raw.len() - head + 1);
        raw.push(p);
        raw.extend_from_slice(&self.raw[head..]);
        let mut flyable = Vec::with_capacity(self.flyable.len() - next + 1);
        flyable.push(p);
        flyable.extend_from_slice(&self.flyable[next..]);
        let mut heads = Vec::with_capacity(flyable.len());
        heads.push(1);
        heads.extend(self.heads[next..].iter().map(|h| (h + 1).saturating_sub(head).max(1)));
        (self.raw, self.flyable, self.heads) = (raw, flyable, heads);
    }

    /// Makes `raw` the remaining raw path and smooths it within `budget`. A
    /// smoothing stopped by the deadline or a cancellation changes nothing
    /// and says why.
    fn resmooth(&mut self, raw: Vec<Point>, budget: &Budget) -> Result<(), NoPathReason> {
        let flyable = match &self.params.smoothing {
            Some(params) => {
                // Turns whose corner and neighbours did not change, and whose
                // curve is still clear, are reused from the last smoothing.
                let smoothed = match &self.last_smoothing {
                    Some((prev, prev_raw)) => {
                        resmooth_within(&self.scene, &raw, params, prev, prev_raw, budget)?
                    }
                    None => smooth_within(&self.scene, &raw, params, budget)?,
                };
                let polyline = smoothed.polyline.clone();
                self.last_smoothing = Some((smoothed, raw.clone()));
                polyline
            }
            None => raw.clone(),
        };
        self.heads = heads(&raw, &flyable);
        (self.raw, self.flyable) = (raw, flyable);
        Ok(())
    }

    fn replaced(&self, from_idx: usize, to_idx: usize) -> Replaced {
        let s = |i: usize| self.raw[..=i].windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>();
        Replaced { from_idx, to_idx, from_s_m: s(from_idx), to_s_m: s(to_idx) }
    }

    fn blockers(&self, segments: &[usize]) -> Vec<ObstacleId> {
        let mut idx: Vec<usize> =
            segments.iter().flat_map(|&i| self.scene.obstacles_hit(&self.raw[i], &self.raw[i + 1])).collect();
        idx.sort_unstable();
        idx.dedup();
        idx.into_iter().map(|i| self.scene.obstacle_id(i).clone()).collect()
    }

    fn blockers_of(&self, polyline: &[Point]) -> Vec<ObstacleId> {
        let mut idx: Vec<usize> =
            polyline.windows(2).flat_map(|w| self.scene.obstacles_hit(&w[0], &w[1])).collect();
        idx.sort_unstable();
        idx.dedup();
        idx.into_iter().map(|i| self.scene.obstacle_id(i).clone()).collect()
    }
}

/// The map with the changes applied, as a new scene; nothing is kept if any
/// change is invalid.
fn apply_changes(map: &Map, changes: &[ObstacleChange]) -> Result<Scene, FlightError> {
    let mut map = map.clone();
    for change in changes {
        match change {
            ObstacleChange::Upsert(o) => {
                validate_obstacle(o)?;
                match map.obstacles.iter_mut().find(|k| k.id == o.id) {
                    Some(known) => *known = o.clone(),
                    None => map.obstacles.push(o.clone()),
                }
            }
            ObstacleChange::Remove(id) => {
                let before = map.obstacles.len();
                map.obstacles.retain(|k| &k.id != id);
                if map.obstacles.len() == before {
                    return Err(FlightError::UnknownObstacle(id.clone()));
                }
            }
        }
    }
    Ok(Scene::new(map)?)
}

/// Indices of the segments of `path` that enter an obstacle.
fn blocked_segments(scene: &Scene, path: &[Point]) -> Vec<usize> {
    path.windows(2).enumerate().filter(|(_, w)| !scene.is_clear(&w[0], &w[1])).map(|(i, _)| i).collect()
}

/// The segment of `path` a vehicle at `p` is on: the first one (from the
/// front) that `p` lies on, so a path that passes near itself never sends
/// the vehicle back; for an off-path report, the nearest one.
fn locate(path: &[Point], p: &Point) -> usize {
    if path.len() < 2 {
        return 0;
    }
    let dist = |w: &[Point]| crate::geometry::point_segment_distance(p, &w[0], &w[1]);
    path.windows(2).position(|w| on_segment(p, &w[0], &w[1])).unwrap_or_else(|| {
        path.windows(2).enumerate().min_by(|a, b| dist(a.1).total_cmp(&dist(b.1))).map_or(0, |(i, _)| i)
    })
}

fn on_segment(p: &Point, a: &Point, b: &Point) -> bool {
    crate::geometry::point_segment_distance(p, a, b) <= 1e-9 * (1.0 + p.coords.norm())
}

/// [`Flight::heads`] for a flyable polyline smoothed from `raw`: a point
/// heads for corner `h` until it lies on the leg leaving that corner.
fn heads(raw: &[Point], flyable: &[Point]) -> Vec<usize> {
    let mut head = 1.min(raw.len() - 1);
    flyable
        .iter()
        .map(|p| {
            while head + 1 < raw.len() && on_segment(p, &raw[head], &raw[head + 1]) {
                head += 1;
            }
            head
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance};

    fn obstacle(id: i64, x: f64, y: f64, a: f64, b: f64) -> Obstacle {
        Obstacle { id: ObstacleId::Int(id), x, y, a, b, theta: 0.0 }
    }

    fn map(obstacles: Vec<Obstacle>) -> Map {
        Map {
            name: "t".into(),
            bounds: Bounds::from([0.0, 0.0, 400.0, 200.0]),
            safety_margin: 2.0,
            clearance: Clearance::Eq1,
            obstacles,
        }
    }

    fn flight(obstacles: Vec<Obstacle>) -> Flight {
        let params = FlightParams { smoothing: Some(SmoothParams::default()), ..FlightParams::default() };
        Flight::new(map(obstacles), Point::new(10.0, 100.0), Point::new(390.0, 100.0), params).unwrap()
    }

    #[test]
    fn a_popup_on_the_path_is_spliced_around_locally() {
        // A detour round obstacle 0 near the start; the pop-up blocks the
        // straight stretch near the goal, which is the only part replaced.
        let mut f = flight(vec![obstacle(0, 80.0, 100.0, 20.0, 20.0)]);
        let before = f.raw_path().to_vec();
        assert!(before.len() > 2);
        let up = f.update(None, &[ObstacleChange::Upsert(obstacle(9, 300.0, 100.0, 15.0, 30.0))]).unwrap();
        let Update::Replanned(r) = up else { panic!("expected a replan, got {up:?}") };
        assert_eq!(r.kind, ReplanKind::Splice);
        assert_eq!(r.blocked_by, vec![ObstacleId::Int(9)]);
        assert!(r.replaced.from_idx > 0, "the detour round obstacle 0 is kept");
        assert_eq!(&f.raw_path()[..r.replaced.from_idx], &before[..r.replaced.from_idx]);
        assert!(r.replaced.from_s_m < r.replaced.to_s_m);
        verify_polyline(f.scene(), f.raw_path()).unwrap();
        verify_polyline(f.scene(), f.flyable_path()).unwrap();
        assert_eq!(f.update(None, &[]).unwrap(), Update::Clear);
    }

    #[test]
    fn moving_and_removing_obstacles() {
        let mut f = flight(vec![obstacle(0, 200.0, 100.0, 20.0, 20.0)]);
        let around = crate::metrics::length(f.raw_path());
        // Moving it out of the way leaves the path clear (the detour stays
        // until something blocks it); removing an unknown id is refused.
        let moved = obstacle(0, 200.0, 20.0, 10.0, 10.0);
        assert_eq!(f.update(None, &[ObstacleChange::Upsert(moved)]).unwrap(), Update::Clear);
        let err = f.update(None, &[ObstacleChange::Remove(ObstacleId::Int(5))]).unwrap_err();
        assert_eq!(err, FlightError::UnknownObstacle(ObstacleId::Int(5)));
        assert_eq!(f.update(None, &[ObstacleChange::Remove(ObstacleId::Int(0))]).unwrap(), Update::Clear);
        assert!((crate::metrics::length(f.raw_path()) - around).abs() < 1e-9);
    }

    #[test]
    fn an_invalid_batch_changes_nothing() {
        let mut f = flight(vec![]);
        let before = f.scene().map().clone();
        let bad = Obstacle { a: -1.0, ..obstacle(3, 200.0, 100.0, 5.0, 5.0) };
        let err = f.update(
            None,
            &[ObstacleChange::Upsert(obstacle(2, 100.0, 100.0, 5.0, 5.0)), ObstacleChange::Upsert(bad)],
        );
        assert!(matches!(err, Err(FlightError::Map(MapError::NonPositiveAxis { .. }))));
        assert_eq!(f.scene().map(), &before);
        // A bad position refuses the valid obstacle that came with it too.
        let err = f.update(
            Some(Point::new(-5.0, 100.0)),
            &[ObstacleChange::Upsert(obstacle(2, 100.0, 100.0, 5.0, 5.0))],
        );
        assert!(matches!(err, Err(FlightError::Map(MapError::OutsideBounds { which: "position", .. }))));
        assert_eq!(f.scene().map(), &before);
        assert_eq!(f.position(), Point::new(10.0, 100.0));
    }

    #[test]
    fn a_popup_on_the_goal_or_the_vehicle_is_reported() {
        let mut f = flight(vec![]);
        let up = f.update(None, &[ObstacleChange::Upsert(obstacle(1, 390.0, 100.0, 5.0, 5.0))]).unwrap();
        assert!(matches!(up, Update::Unreachable { reason: NoPathReason::GoalCovered { .. }, .. }), "{up:?}");
        let mut f = flight(vec![]);
        let up = f.update(None, &[ObstacleChange::Upsert(obstacle(1, 12.0, 100.0, 5.0, 5.0))]).unwrap();
        assert_eq!(up, Update::VehicleInside { obstacle: ObstacleId::Int(1) });
    }

    #[test]
    fn position_reports_trim_the_remaining_path() {
        let mut f = flight(vec![obstacle(0, 200.0, 100.0, 20.0, 20.0)]);
        let total = crate::metrics::length(f.flyable_path());
        let p = f.flyable_path()[5];
        assert_eq!(f.update(Some(p), &[]).unwrap(), Update::Clear);
        assert_eq!(f.position(), p);
        assert!(crate::metrics::length(f.flyable_path()) < total);
        assert_eq!(*f.raw_path().last().unwrap(), Point::new(390.0, 100.0));
    }
}
