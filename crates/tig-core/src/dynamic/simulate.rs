//! The flight simulator: a point-mass UAV flies its flyable path at a fixed
//! speed, senses obstacles within the sensor range at every step, pop-up
//! obstacles appear at given times or distances, and D-TIG reacts.
//!
//! Two modes, as in the paper's experiments (what each knows is
//! [`super::knowledge`]'s rule; [`Mode::Known`] also flies, learning every
//! pop-up the moment it appears):
//! * [`Mode::Partial`] (Algorithm 2): the map's obstacles are known from the
//!   start; pop-ups are unknown until they have appeared and are in range.
//! * [`Mode::Unknown`] (Algorithm 3): only start and goal are known; every
//!   obstacle, map or pop-up, becomes known when it comes within range.
//!
//! In both, the flight plans on what it knows and treats the unknown as free,
//! so the part of its path beyond the sensor circle is provisional, exactly
//! the paper's "maximum-range waypoint" toward the goal. What was sensed is
//! remembered, which is what rules out the traps of a memoryless local
//! planner: every replan is caused by an obstacle it had not known, so a
//! flight replans at most once per obstacle and change, reaches every goal the
//! real map lets it reach, and reports the others as unreachable once the
//! known obstacles alone prove it.
//!
//! Safety is checked, not assumed: every step of the trajectory is verified
//! against every obstacle that exists at that moment, known or not.

use super::flight::{Flight, FlightError, FlightParams, ObstacleChange, Replaced, ReplanKind, Update};
pub use super::knowledge::Mode;
use super::knowledge::Sensor;
use crate::geometry::Point;
use crate::map::{MapFile, Obstacle, ObstacleId};
use crate::metrics;
use crate::planner::connectivity::Wall;
use crate::scene::Scene;
use crate::verify::verify_polyline;
use std::collections::HashSet;
use std::time::Duration;

/// When a pop-up obstacle appears.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trigger {
    /// Seconds after take-off.
    AtTime(f64),
    /// When the vehicle comes this close to its inflated boundary, metres.
    WithinDistance(f64),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Popup {
    pub obstacle: Obstacle,
    pub trigger: Trigger,
}

#[derive(Debug, Clone)]
pub struct SimParams {
    pub mode: Mode,
    /// Sensor range R, metres (paper: 60).
    pub sensor_range_m: f64,
    /// Cruise speed, metres per second.
    pub speed_mps: f64,
    /// Simulation step, seconds.
    pub step_s: f64,
    /// The simulation gives up (as unreachable) after this long; default: the
    /// time to fly 50 times the straight distance.
    pub max_time_s: Option<f64>,
    pub flight: FlightParams,
}

impl SimParams {
    /// The flight's knowledge rule: its mode and sensor range.
    pub fn sensor(&self) -> Sensor {
        Sensor { mode: self.mode, range_m: self.sensor_range_m }
    }
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            mode: Mode::Partial,
            sensor_range_m: 60.0,
            speed_mps: 10.0,
            step_s: 0.1,
            max_time_s: None,
            flight: FlightParams::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Reached,
    Unreachable {
        reason: String,
        /// When the known obstacles prove the goal walled off: the
        /// inclusion-minimal wall ([`crate::planner::connectivity`]).
        wall: Option<Wall>,
    },
    /// The trajectory entered an inflated obstacle. `popup_too_close` says it
    /// appeared on or right next to the vehicle, where no turn could help.
    Collision {
        obstacle: ObstacleId,
        popup_too_close: bool,
    },
}

/// One reaction of the planner during the flight.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplanEvent {
    pub time_s: f64,
    pub position: Point,
    pub kind: ReplanKind,
    pub blocked_by: Vec<ObstacleId>,
    pub replaced: Replaced,
    pub replan_time: Duration,
    /// The flyable path after the replan.
    pub corrected: Vec<Point>,
}

/// What the vehicle learnt at one step of the flight: the obstacles it
/// sensed there for the first time.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensing {
    pub time_s: f64,
    /// Where the vehicle was.
    pub position: Point,
    /// The newly sensed obstacles, in the world's order (the map's, then
    /// the pop-ups in the order they appeared).
    pub obstacles: Vec<ObstacleId>,
}

#[derive(Debug, Clone)]
pub struct SimResult {
    pub outcome: Outcome,
    /// The flown polyline from the start to where the flight ended.
    pub trajectory: Vec<Point>,
    /// The flyable path at take-off.
    pub initial_path: Vec<Point>,
    pub replans: Vec<ReplanEvent>,
    /// Pop-ups that appeared, in order.
    pub appeared: Vec<ObstacleId>,
    /// Every step at which the vehicle sensed an obstacle it had not known,
    /// in time order; obstacles known at take-off are not in it.
    pub sensed: Vec<Sensing>,
    pub flown_length_m: f64,
    pub turning_rad: f64,
    pub time_s: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Flight(#[from] FlightError),
    #[error("pop-up {0}: {1}")]
    BadPopup(ObstacleId, String),
    #[error("{0} must be a positive number")]
    BadParam(&'static str),
}

/// Flies `file.start` to `file.goal` on `file.map` with the given pop-ups.
pub fn simulate(file: &MapFile, popups: &[Popup], params: &SimParams) -> Result<SimResult, SimError> {
    for (name, v) in
        [("sensor range", params.sensor_range_m), ("speed", params.speed_mps), ("step", params.step_s)]
    {
        if !(v.is_finite() && v > 0.0) {
            return Err(SimError::BadParam(name));
        }
    }
    let ids: HashSet<&ObstacleId> = file.map.obstacles.iter().map(|o| &o.id).collect();
    for p in popups {
        crate::map::validate_obstacle(&p.obstacle)
            .map_err(|e| SimError::BadPopup(p.obstacle.id.clone(), e.to_string()))?;
        if ids.contains(&p.obstacle.id) {
            return Err(SimError::BadPopup(
                p.obstacle.id.clone(),
                "id is already used by a map obstacle".into(),
            ));
        }
    }
    let known = params.sensor().known_before_sensing(&file.map);
    let mut flight = Flight::new(known, file.start, file.goal, params.flight.clone())?;
    let mut sim = Sim {
        params,
        // Under the offset model the world keeps the clearance the flight
        // could keep from obstacles its start or goal is too close to.
        world: Scene::new(file.map.clone()).map_err(FlightError::from)?.into_query(&file.start, &file.goal).0,
        ends: (file.start, file.goal),
        pending: popups.to_vec(),
        appeared: Vec::new(),
        known: flight.scene().map().obstacles.iter().map(|o| o.id.clone()).collect(),
        replans: Vec::new(),
        sensed: Vec::new(),
        trajectory: vec![file.start],
        t: 0.0,
    };
    let initial_path = flight.flyable_path().to_vec();
    let straight = (file.goal - file.start).norm();
    let max_time = params.max_time_s.unwrap_or(50.0 * straight.max(1.0) / params.speed_mps);
    let outcome = sim.fly(&mut flight, file.goal, max_time)?;
    Ok(SimResult {
        outcome,
        flown_length_m: metrics::length(&sim.trajectory),
        turning_rad: metrics::turning(&sim.trajectory),
        trajectory: sim.trajectory,
        initial_path,
        replans: sim.replans,
        appeared: sim.appeared,
        sensed: sim.sensed,
        time_s: sim.t,
    })
}

struct Sim<'a> {
    params: &'a SimParams,
    /// Every obstacle that exists now: the map's and the appeared pop-ups.
    world: Scene,
    /// The flight's start and goal, which `world` keeps the clearance of.
    ends: (Point, Point),
    pending: Vec<Popup>,
    appeared: Vec<ObstacleId>,
    known: HashSet<ObstacleId>,
    replans: Vec<ReplanEvent>,
    sensed: Vec<Sensing>,
    trajectory: Vec<Point>,
    t: f64,
}

impl Sim<'_> {
    fn fly(&mut self, flight: &mut Flight, goal: Point, max_time: f64) -> Result<Outcome, SimError> {
        loop {
            let pos = flight.position();
            if let Some(o) = self.appear(&pos) {
                return Ok(o);
            }
            let changes = self.sense(&pos);
            match flight.update(None, &changes)? {
                Update::Clear => {}
                Update::Replanned(r) => self.replans.push(ReplanEvent {
                    time_s: self.t,
                    position: pos,
                    kind: r.kind,
                    blocked_by: r.blocked_by,
                    replaced: r.replaced,
                    replan_time: r.replan_time,
                    corrected: flight.flyable_path().to_vec(),
                }),
                Update::Unreachable { reason, .. } => {
                    return Ok(Outcome::Unreachable { wall: reason.wall(), reason: reason.to_string() })
                }
                Update::VehicleInside { obstacle } => {
                    return Ok(Outcome::Collision { obstacle, popup_too_close: true })
                }
            }
            if (pos - goal).norm() <= 1e-9 {
                return Ok(Outcome::Reached);
            }
            if self.t >= max_time {
                // Every replan is caused by an obstacle the flight had not
                // known, so this only trips on a flight that keeps flying
                // without ever reaching the goal: report it, never hang.
                return Ok(Outcome::Unreachable {
                    reason: format!(
                        "the goal was not reached within the flight time budget of {max_time:.0} s"
                    ),
                    wall: None,
                });
            }
            let (next, passed) = walk(flight.flyable_path(), self.params.speed_mps * self.params.step_s);
            let mut step = vec![pos];
            step.extend_from_slice(&passed);
            step.push(next);
            if let Some(obstacle_idx) =
                verify_polyline(&self.world, &step).err().and_then(|v| v.obstacle_idx())
            {
                let obstacle = self.world.obstacle_id(obstacle_idx).clone();
                let popup_too_close = self.appeared.contains(&obstacle);
                self.trajectory.extend_from_slice(&step[1..]);
                return Ok(Outcome::Collision { obstacle, popup_too_close });
            }
            self.trajectory.extend_from_slice(&step[1..]);
            self.t += self.params.step_s;
            if let Update::VehicleInside { obstacle } = flight.update(Some(next), &[])? {
                return Ok(Outcome::Collision { obstacle, popup_too_close: true });
            }
        }
    }

    /// Makes due pop-ups exist. A pop-up that appears on top of the vehicle
    /// ends the flight: nothing can avoid it.
    fn appear(&mut self, pos: &Point) -> Option<Outcome> {
        let margin = self.world.map().safety_margin;
        let (due, later): (Vec<_>, Vec<_>) =
            std::mem::take(&mut self.pending).into_iter().partition(|p| match p.trigger {
                Trigger::AtTime(t) => self.t >= t,
                Trigger::WithinDistance(d) => p.obstacle.ellipse().inflated(margin).signed_distance(pos) <= d,
            });
        self.pending = later;
        if due.is_empty() {
            return None;
        }
        let mut map = self.world.map().clone();
        for p in &due {
            self.appeared.push(p.obstacle.id.clone());
            map.obstacles.push(p.obstacle.clone());
        }
        self.world =
            Scene::new(map).expect("pop-ups were validated").into_query(&self.ends.0, &self.ends.1).0;
        let inside = due.iter().find(|p| p.obstacle.ellipse().inflated(margin).contains(pos))?;
        Some(Outcome::Collision { obstacle: inside.obstacle.id.clone(), popup_too_close: true })
    }

    /// Newly sensed obstacles: every existing obstacle in sensor range
    /// ([`Sensor::sense_new`]) that the flight does not know yet, recorded
    /// in `sensed`.
    fn sense(&mut self, pos: &Point) -> Vec<ObstacleChange> {
        let sensed = self.params.sensor().sense_new(&self.world, pos, &mut self.known);
        if sensed.is_empty() {
            return Vec::new();
        }
        let obstacles: Vec<&Obstacle> = sensed.iter().map(|&idx| &self.world.map().obstacles[idx]).collect();
        self.sensed.push(Sensing {
            time_s: self.t,
            position: *pos,
            obstacles: obstacles.iter().map(|o| o.id.clone()).collect(),
        });
        obstacles.into_iter().map(|o| ObstacleChange::Upsert(o.clone())).collect()
    }
}

/// Walks `dist` metres along `path` from its start: the point reached and
/// the vertices passed on the way.
pub(crate) fn walk(path: &[Point], dist: f64) -> (Point, Vec<Point>) {
    let mut left = dist;
    let mut passed = Vec::new();
    for w in path.windows(2) {
        let len = (w[1] - w[0]).norm();
        if len >= left {
            return (w[0] + (w[1] - w[0]) * (left / len.max(f64::MIN_POSITIVE)), passed);
        }
        left -= len;
        passed.push(w[1]);
    }
    let end = *path.last().expect("a path has points");
    passed.pop();
    (end, passed)
}
