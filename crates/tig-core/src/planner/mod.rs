//! The planner interface every planner implements, its budget, and its typed
//! answers: a path, or "no path" with a reason that names what blocked it.
//!
//! Like OMPL's `Planner::solve` under a termination condition, a planner gets
//! the prepared scene, the query and a [`Budget`], and returns a value; it
//! never blocks on anything but its own computation.

pub mod apf;
pub mod appatt;
pub mod astar;
pub mod connectivity;
pub mod prm;
pub mod registry;
pub mod rrt_star;
pub mod s_tig;
pub mod tangent_graph;

use crate::geometry::Point;
use crate::map::ObstacleId;
use crate::scene::Scene;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub use s_tig::{shortcut_polyline, STig, STigParams, Variant};
pub use tangent_graph::{OptimalPath, TangentGraph, TangentGraphParams};

pub use apf::{Apf, ApfParams};
pub use appatt::Appatt;
pub use astar::{AStar, AStarParams, GridPlan};
pub use prm::{Prm, PrmParams};
pub use registry::{PlannerKind, UnknownPlanner};
pub use rrt_star::{RrtStar, RrtStarParams};

/// An entry of a best-first search's open set: `BinaryHeap` is a max-heap,
/// so the order is reversed on the key; ties go to the newer node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Open {
    pub key: f64,
    pub node: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.key.total_cmp(&self.key).then(self.node.cmp(&other.node))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// How much work a planner may do before it gives up.
#[derive(Debug, Clone)]
pub struct Budget {
    /// Node expansions at most. Default 200,000.
    pub max_expansions: usize,
    /// Wall-clock deadline, checked every few expansions.
    pub deadline: Option<Instant>,
    /// Set by another thread to abandon the search.
    pub cancel: Option<Arc<AtomicBool>>,
}

impl Default for Budget {
    fn default() -> Self {
        Budget { max_expansions: 200_000, deadline: None, cancel: None }
    }
}

impl Budget {
    pub fn with_timeout(timeout: Duration) -> Self {
        Budget { deadline: Some(Instant::now() + timeout), ..Budget::default() }
    }

    /// Why the search must stop now, if it must.
    pub fn exhausted(&self, expansions: usize) -> Option<NoPathReason> {
        if expansions >= self.max_expansions {
            return Some(NoPathReason::ExpansionLimit { max_expansions: self.max_expansions });
        }
        self.interrupted()
    }

    /// Whether the work must stop whatever it has done: the cancel flag is
    /// set ([`NoPathReason::Cancelled`]) or the deadline has passed
    /// ([`NoPathReason::DeadlineExceeded`]).
    pub fn interrupted(&self) -> Option<NoPathReason> {
        if self.cancel.as_ref().is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Some(NoPathReason::Cancelled);
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Some(NoPathReason::DeadlineExceeded);
        }
        None
    }

    /// A [`Meter`] over this budget that looks every `every` calls.
    pub fn meter(&self, every: u32) -> Meter<'_> {
        Meter::new(self, every)
    }
}

/// Looks at a [`Budget`]'s deadline and cancel flag once every `every` calls
/// of [`Meter::check`], so that a loop can ask on every iteration for the
/// price of a counter (reading the clock costs some tens of nanoseconds).
/// Each loop picks `every` so that that many of its iterations take well
/// under a millisecond on the worst maps it meets: then the work stops within
/// about a millisecond of the deadline or the cancellation. The first call
/// looks, so an already expired budget stops a loop at once; once stopped, a
/// meter stays stopped.
#[derive(Debug, Clone)]
pub struct Meter<'a> {
    budget: Option<&'a Budget>,
    every: u32,
    count: u32,
    stopped: Option<NoPathReason>,
}

impl<'a> Meter<'a> {
    pub fn new(budget: &'a Budget, every: u32) -> Meter<'a> {
        let every = every.max(1);
        Meter { budget: Some(budget), every, count: every - 1, stopped: None }
    }

    /// A meter that never stops, for the callers without a budget.
    pub fn unlimited() -> Meter<'static> {
        Meter { budget: None, every: u32::MAX, count: 0, stopped: None }
    }

    /// `Err` with the reason once the deadline has passed or the cancel flag
    /// is set, and on every call after that.
    pub fn check(&mut self) -> Result<(), NoPathReason> {
        self.spend(1)
    }

    /// [`Meter::check`] for a step worth `units` calls: for loops whose
    /// steps vary in cost, with `every` counted in units.
    pub fn spend(&mut self, units: u32) -> Result<(), NoPathReason> {
        if let Some(reason) = &self.stopped {
            return Err(reason.clone());
        }
        self.count = self.count.saturating_add(units);
        if self.count < self.every {
            return Ok(());
        }
        self.count = 0;
        match self.budget.and_then(Budget::interrupted) {
            Some(reason) => {
                self.stopped = Some(reason.clone());
                Err(reason)
            }
            None => Ok(()),
        }
    }

    /// Why the meter stopped, if it has.
    pub fn stopped(&self) -> Option<&NoPathReason> {
        self.stopped.as_ref()
    }
}

/// What every planner reports about its own work.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanStats {
    pub expansions: usize,
    pub plan_time: Duration,
}

/// A collision-free polyline from start to goal inclusive.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub waypoints: Vec<Point>,
    pub stats: PlanStats,
}

/// Why there is no path. "No path" is an answer, not an error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoPathReason {
    /// Overlapping obstacles (and possibly the bounds) wall the start off from
    /// the goal. `wall` names the obstacles forming the wall, sorted by
    /// [`ObstacleId`]'s order; it is inclusion-minimal (no member can be
    /// dropped with the rest still separating, on the connectivity grid's
    /// test: [`connectivity`]) unless `minimal` is false, when the budget ran
    /// out while reducing it and the message says so.
    #[error(
        "the start and the goal are separated by a closed wall of obstacles {}{}",
        join_ids(.wall),
        if *.minimal { "" } else { " (the deadline passed before the wall was reduced to a minimal one)" }
    )]
    Separated { wall: Vec<ObstacleId>, minimal: bool },
    /// An obstacle that appeared or moved covers the goal.
    #[error("the goal is inside obstacle {obstacle}")]
    GoalCovered { obstacle: ObstacleId },
    /// The search tried every candidate it generates without reaching the goal.
    #[error("the search exhausted its candidates without reaching the goal")]
    SearchExhausted,
    #[error("the search used its budget of {max_expansions} expansions")]
    ExpansionLimit { max_expansions: usize },
    #[error("the planning deadline passed")]
    DeadlineExceeded,
    #[error("planning was cancelled")]
    Cancelled,
    /// A grid planner's grid would exceed its cell budget.
    #[error("the {cells}-cell grid exceeds the budget of {max_cells} cells")]
    GridTooLarge { cells: usize, max_cells: usize },
    /// A potential-field planner stopped making progress toward the goal.
    #[error("the potential field has a local minimum near ({x:.1}, {y:.1})")]
    LocalMinimum { x: f64, y: f64 },
    /// A sampling planner's roadmap or tree never connected start and goal
    /// within its sample budget.
    #[error("{samples} samples did not connect the start to the goal")]
    SamplesExhausted { samples: usize },
    /// A planner met a configuration its construction cannot handle (e.g.
    /// APPATT's tangent lines that do not intersect, paper Fig. 3).
    #[error("{0}")]
    Infeasible(String),
}

impl NoPathReason {
    /// The wall a [`NoPathReason::Separated`] names, `None` for the others.
    pub fn wall(&self) -> Option<connectivity::Wall> {
        match self {
            NoPathReason::Separated { wall, minimal } => {
                Some(connectivity::Wall { obstacles: wall.clone(), minimal: *minimal })
            }
            _ => None,
        }
    }

    /// Whether the work was cut short by the deadline or a cancellation,
    /// which makes the answer an error rather than a "no path".
    pub fn is_interruption(&self) -> bool {
        matches!(self, NoPathReason::DeadlineExceeded | NoPathReason::Cancelled)
    }
}

fn join_ids(ids: &[ObstacleId]) -> String {
    ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

/// A failed plan: the reason and the work spent finding it out.
#[derive(Debug, Clone, PartialEq)]
pub struct NoPath {
    pub reason: NoPathReason,
    pub stats: PlanStats,
}

/// A path planner over a prepared scene. `start` and `goal` must already be
/// validated (inside the bounds, outside every inflated obstacle).
pub trait Planner {
    /// The name the CLI and the service select it by (`s-tig`, ...).
    fn name(&self) -> &'static str;
    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath>;
}
