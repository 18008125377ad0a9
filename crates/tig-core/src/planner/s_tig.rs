//! S-TIG, the static Tangent Intersection Guidance planner (paper section 4.1,
//! Algorithm 1), followed by a tightening pass that pulls the path taut
//! around the obstacles it wraps.
//!
//! # The search (Algorithm 1)
//! A best-first search over waypoints. Expanding node `N` starts the
//! `to_Explore` recursion with the goal as the temporary target: when the
//! segment from `N` to the target is clear, the target becomes a candidate
//! waypoint; otherwise the two tangents from `N` to the first obstacle hit
//! give two waypoints on that obstacle's virtual ellipse (Eq. 2, axes
//! `a + d`, `b + d`, the intersection beyond the tangent point), which become
//! temporary targets in turn. A virtual waypoint that lands inside or behind
//! another obstacle keeps its faithful branch (tangents to that obstacle)
//! and also gets a clipped twin halfway between the tangent point and the
//! blocking obstacle, which is what handles overlapping and touching
//! obstacles (Fig. 3's failure cases never arise: no waypoint is ever an
//! intersection of two tangents).
//!
//! # Decisions where the paper is ambiguous
//! * `P` in Eq. 3 counts the obstacles the `to_Explore` recursion had to
//!   wrap to produce the waypoint (the segment `N -> w` itself is clear by
//!   construction, so counting obstacles "intersecting" it would always give
//!   zero).
//! * The two uses of alpha are two parameters: `alpha` weighs `P` in Eq. 3
//!   (metres per obstacle) and `max_turn_rad` is Alg. 1 line 10's angle test
//!   (a candidate whose turn at `N` exceeds it is dropped).
//! * The treatedSet is keyed by (obstacle, side, eccentric-angle bin of the
//!   waypoint on the virtual ellipse): exact points never repeat, so exact
//!   keys never stop a loop, while coarse bins close real corridors.
//! * [`Variant::CostSoFar`] (the default) ranks candidates by the length
//!   travelled so far plus Eq. 3, as A* would; [`Variant::Paper`] ranks by
//!   Eq. 3 exactly as printed (no cost so far), which is greedy and circles
//!   U-shaped traps.
//!
//! # Beyond the paper
//! * Dominance: a candidate that a node already on the same obstacle side
//!   reaches in a clear straight line for less is dropped. On dense maps this
//!   cuts the expansions, and the plan time with them, many times over.
//! * An endpoint hugging an inflated boundary is lifted off the tangent band
//!   first (see `lift`); the hop stays in the path.
//! * When the forward search exhausts its candidates without a proof of
//!   separation, the search runs once more from the goal: candidates are
//!   generated toward the target, so an endpoint tucked between obstacles and
//!   the bounds is often found from its own side.
//! * [`STigParams::neighbour_tangents`] also wraps the obstacles near the one
//!   being wrapped (`tig plan --thorough`).
//! * Under the offset model an elongated obstacle is a cover of many
//!   overlapping shapes; the recursion wraps the cover's convex hull (two
//!   tangents per obstacle, see `push_tangent_targets`), as it wraps a
//!   single ellipse, instead of each shape.
//!
//! # Tightening
//! Every vertex of the found path remembers the obstacle and side it wraps.
//! Passes alternate a shortcut (drop vertices whose neighbours see each other)
//! with re-wrapping each run of vertices on one obstacle: the run is replaced
//! by the polygon circumscribed about the obstacle between the tangent lines
//! from its neighbours, with a vertex at most every [`WRAP_STEP_RAD`] of
//! turn. Each change is kept only if it is clear and shorter, so the result is
//! never worse than the search's path.

use super::{connectivity, Budget, Meter, NoPath, NoPathReason, Open, Plan, PlanStats, Planner};
use crate::geometry::tolerance::TANGENT_GROWTH;
use crate::geometry::{cross, Ellipse, LineIntersection, Point, Vector};
use crate::scene::Scene;
use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::PI;
use std::time::Instant;

/// Largest turn one vertex of a re-wrapped obstacle may take. The polygon
/// circumscribed with this step is longer than the true arc by about
/// `step^2 / 12` of the arc (0.1% at 6 degrees).
pub const WRAP_STEP_RAD: f64 = 6.0 * PI / 180.0;

/// Tightening stops after this many passes or when a pass gains less than
/// 1e-7 of the length.
const TIGHTEN_PASSES: usize = 12;

/// The least step, in treatedSet bins, of a waypoint wrapping an obstacle
/// (see `wrap_margin_floor`).
const WRAP_STEP_BINS: f64 = 8.0;

/// How many earlier nodes on the same wrap a new node is tested against.
const DOMINANCE_CHECKS: usize = 8;

/// Scene queries (or candidates, each up to [`DOMINANCE_CHECKS`] queries)
/// between two looks at the deadline and the cancel flag, within one
/// expansion and in the tightening passes. A query costs about a
/// microsecond on the paper's maps and far more on a map of thousands of
/// overlapping obstacles; the look costs a few tens of nanoseconds.
const QUERIES_PER_CHECK: u32 = 8;

/// How S-TIG orders its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Variant {
    /// Cost so far plus Eq. 3: `g(w) + alpha * P + D(w, T)`. Shorter paths.
    #[default]
    CostSoFar,
    /// Eq. 3 as printed: `D(N, w) + alpha * P + D(w, T)`.
    Paper,
}

/// S-TIG's parameters. Serde form with defaults for missing fields, so a
/// stored flight's parameters survive new fields.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct STigParams {
    /// Weight of the obstacle count `P` in Eq. 3, metres per obstacle.
    /// Default 0; sane range 0 to a few metres (larger values trade length for
    /// fewer wrapped obstacles).
    pub alpha: f64,
    /// Alg. 1 line 10's angle test: candidates turning more than this at
    /// their parent are dropped. Radians, default pi (no limit).
    pub max_turn_rad: f64,
    /// `d` of Eq. 2: the virtual ellipse's margin beyond the inflated
    /// obstacle, metres. Default 1. Larger values cost length on every
    /// wrapped obstacle and close gaps narrower than `d`. Raised per obstacle
    /// to a floor proportional to its size (`wrap_margin_floor`), so that
    /// large obstacles are wrapped in steps wider than an angle bin.
    pub virtual_margin_m: f64,
    /// Width of the treatedSet's angle bins, radians. Default 0.5 degrees;
    /// bins above about 5 degrees make solvable dense maps fail.
    pub angle_bin_rad: f64,
    /// Run the tightening passes after the search. Default true.
    pub tighten: bool,
    pub variant: Variant,
    /// Weight on the cost-to-go in [`Variant::CostSoFar`] (weighted A*): 1 is
    /// plain A*; larger values expand fewer nodes and may return longer
    /// paths (at most this factor longer than the best the search can find).
    pub heuristic_weight: f64,
    /// Also wrap the obstacles near each expanded waypoint's own obstacle,
    /// not only those met toward the goal. Default false. On dense maps,
    /// with both directions, it brings the worst length over the optimum
    /// close to the optimum, at a many times higher plan time
    /// (docs/figures.md has the measurements).
    pub neighbour_tangents: bool,
    /// Expansions after which the connectivity proof is tried once, so an
    /// enclosed goal is answered fast. Default 2,000.
    pub connectivity_after: usize,
    /// Run the connectivity proof (cheap next to a failed search, though not
    /// free on a big map) to explain a failed search. Default true; callers that only need "found or not", like the
    /// replanner's local splice attempts, turn it off.
    pub prove_no_path: bool,
    /// Also search from the goal back to the start and keep the shorter of
    /// the two tightened paths. Default true: candidates are generated toward
    /// the search's goal, so each direction sees detours the other misses; on
    /// the paper's dense maps it lowers the worst length over the optimum,
    /// for about twice the plan time (docs/figures.md has the measurements;
    /// the factor of two is the second search). The paper's
    /// variant ([`Variant::Paper`]) stays one-directional, as printed.
    pub both_directions: bool,
}

impl Default for STigParams {
    fn default() -> Self {
        STigParams {
            alpha: 0.0,
            max_turn_rad: PI,
            virtual_margin_m: 1.0,
            angle_bin_rad: 0.5_f64.to_radians(),
            tighten: true,
            variant: Variant::CostSoFar,
            heuristic_weight: 1.0,
            neighbour_tangents: false,
            connectivity_after: 2_000,
            prove_no_path: true,
            both_directions: true,
        }
    }
}

/// The S-TIG planner.
///
/// ```
/// use tig_core::geometry::Point;
/// use tig_core::planner::{Budget, Planner, STig};
/// use tig_core::verify::verify_polyline;
/// use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
/// use tig_core::scene::Scene;
///
/// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin.
/// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
/// let map = Map {
///     name: "one".into(),
///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
///     safety_margin: 1.0,
///     clearance: Clearance::Eq1,
///     obstacles: vec![obstacle],
/// };
/// let scene = Scene::new(map).unwrap();
///
/// let (start, goal) = (Point::new(10.0, 50.0), Point::new(90.0, 50.0));
/// let planner: &dyn Planner = &STig::default();
/// let plan = planner.plan(&scene, start, goal, &Budget::default()).unwrap();
/// assert_eq!((plan.waypoints[0], *plan.waypoints.last().unwrap()), (start, goal));
/// // The straight line is blocked, so the path turns round the obstacle.
/// assert!(plan.waypoints.len() > 2);
/// assert_eq!(verify_polyline(&scene, &plan.waypoints), Ok(()));
/// ```
#[derive(Debug, Clone, Default)]
pub struct STig {
    pub params: STigParams,
}

/// Which obstacle a waypoint goes around, and on which side (+1: the
/// obstacle is on the left of the path, -1: on the right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Wrap {
    obstacle: u32,
    side: i8,
}

#[derive(Debug, Clone)]
struct Node {
    pos: Point,
    parent: Option<u32>,
    g: f64,
    wrap: Option<Wrap>,
}

/// A candidate produced by one `to_Explore` recursion.
struct Candidate {
    pos: Point,
    wrap: Option<Wrap>,
    depth: u32,
}

impl Planner for STig {
    fn name(&self) -> &'static str {
        match self.params.variant {
            Variant::CostSoFar => "s-tig",
            Variant::Paper => "s-tig-paper",
        }
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        let t0 = Instant::now();
        let (lifted_start, lifted_goal) = (lift(scene, start), lift(scene, goal));
        let mut search = Search::new(self, scene, lifted_goal);
        let mut outcome = search.run(lifted_start, budget);
        let mut expansions = search.expansions;
        let exhausted = outcome == Err(NoPathReason::SearchExhausted);
        if exhausted {
            // Candidates are generated toward the goal, so what one direction
            // misses (typically the approach to an endpoint tucked between
            // obstacles and the bounds) the other often finds.
            let (found, used) = self.search_back(scene, lifted_start, lifted_goal, budget, expansions);
            expansions += used;
            match found {
                Ok(path) => outcome = Ok(path),
                Err(reason) if reason.is_interruption() => outcome = Err(reason),
                Err(_) => {}
            }
        }
        let mut meter = budget.meter(QUERIES_PER_CHECK);
        let mut finish = |mut path: Route| -> Result<Route, NoPathReason> {
            if lifted_start != start {
                path.insert(0, (start, None));
            }
            if lifted_goal != goal {
                path.push((goal, None));
            }
            if self.params.tighten {
                tighten(scene, &mut path, &mut meter)?;
            }
            Ok(path)
        };
        let mut outcome = outcome.and_then(&mut finish);
        // The other direction, unless it already ran because this one failed.
        let both = self.params.both_directions && self.params.variant == Variant::CostSoFar && !exhausted;
        if let (true, Ok(forward)) = (both, &outcome) {
            // Only a shorter path matters here, not why there is none; but
            // a search cut short by the deadline or a cancellation is an
            // error, never the path found before it.
            let quiet = STig { params: STigParams { prove_no_path: false, ..self.params.clone() } };
            let (found, used) = quiet.search_back(scene, lifted_start, lifted_goal, budget, expansions);
            expansions += used;
            match found.and_then(&mut finish) {
                Ok(back) if path_length(&back) < path_length(forward) => outcome = Ok(back),
                Err(reason) if reason.is_interruption() => outcome = Err(reason),
                _ => {}
            }
        }
        let stats = |t0: Instant| PlanStats { expansions, plan_time: t0.elapsed() };
        match outcome {
            Ok(path) => Ok(Plan { waypoints: path.into_iter().map(|(p, _)| p).collect(), stats: stats(t0) }),
            Err(reason) => Err(NoPath { reason, stats: stats(t0) }),
        }
    }
}

/// A path as the search builds it: each waypoint with the obstacle side it
/// wraps, if any.
type Route = Vec<(Point, Option<Wrap>)>;

impl STig {
    /// Searches from `goal` back to `start` with what `used` expansions left
    /// of `budget`; the path comes back start first. Also returns the
    /// expansions it took.
    fn search_back(
        &self,
        scene: &Scene,
        start: Point,
        goal: Point,
        budget: &Budget,
        used: usize,
    ) -> (Result<Route, NoPathReason>, usize) {
        let mut reverse = Search::new(self, scene, start);
        let rest = Budget { max_expansions: budget.max_expansions.saturating_sub(used), ..budget.clone() };
        let found = reverse.run(goal, &rest).map(|mut path| {
            path.reverse();
            path
        });
        (found, reverse.expansions)
    }
}

struct Search<'a> {
    params: &'a STigParams,
    scene: &'a Scene,
    goal: Point,
    nodes: Vec<Node>,
    open: BinaryHeap<Open>,
    closed: Vec<bool>,
    /// treatedSet: the best node per (wrap, angle bin).
    treated: HashMap<(Wrap, i64), u32>,
    /// Every node per wrap, for the dominance test.
    on_wrap: HashMap<Wrap, Vec<u32>>,
    expansions: usize,
    /// Tangent geometry per obstacle: the grown ellipse (for tangents) and
    /// the virtual ellipse (for waypoints), computed on first use.
    shapes: HashMap<u32, (Ellipse, Ellipse)>,
}

impl<'a> Search<'a> {
    fn new(stig: &'a STig, scene: &'a Scene, goal: Point) -> Self {
        Search {
            params: &stig.params,
            scene,
            goal,
            nodes: Vec::new(),
            open: BinaryHeap::new(),
            closed: Vec::new(),
            treated: HashMap::new(),
            on_wrap: HashMap::new(),
            expansions: 0,
            shapes: HashMap::new(),
        }
    }

    fn run(&mut self, start: Point, budget: &Budget) -> Result<Route, NoPathReason> {
        self.push(Node { pos: start, parent: None, g: 0.0, wrap: None }, 0.0);
        let mut checked_connectivity = false;
        let mut meter = budget.meter(QUERIES_PER_CHECK);
        while let Some(Open { node, .. }) = self.open.pop() {
            if self.closed[node as usize] {
                continue;
            }
            self.closed[node as usize] = true;
            if self.nodes[node as usize].pos == self.goal {
                return Ok(self.path_to(node));
            }
            if let Some(reason) = budget.exhausted(self.expansions) {
                return Err(self.explain(start, reason, budget));
            }
            if self.params.prove_no_path
                && !checked_connectivity
                && self.expansions >= self.params.connectivity_after
            {
                checked_connectivity = true;
                if let Some(wall) = connectivity::separating_wall(self.scene, &start, &self.goal, budget)? {
                    return Err(wall.into());
                }
            }
            self.expansions += 1;
            self.expand(node, &mut meter)?;
        }
        Err(self.explain(start, NoPathReason::SearchExhausted, budget))
    }

    /// Prefers the proof of separation, which names the wall, over "gave up".
    /// A search cut short by the deadline or a cancellation has no time left
    /// for the proof, and one the budget stops answers why it stopped.
    fn explain(&self, start: Point, reason: NoPathReason, budget: &Budget) -> NoPathReason {
        if !self.params.prove_no_path || reason.is_interruption() {
            return reason;
        }
        match connectivity::separating_wall(self.scene, &start, &self.goal, budget) {
            Ok(Some(wall)) => wall.into(),
            Ok(None) => reason,
            Err(stopped) => stopped,
        }
    }

    fn push(&mut self, node: Node, key: f64) -> u32 {
        let idx = self.nodes.len() as u32;
        self.nodes.push(node);
        self.closed.push(false);
        self.open.push(Open { key, node: idx });
        idx
    }

    fn path_to(&self, mut node: u32) -> Route {
        let mut path = Vec::new();
        loop {
            let n = &self.nodes[node as usize];
            path.push((n.pos, n.wrap));
            match n.parent {
                Some(p) => node = p,
                None => break,
            }
        }
        path.reverse();
        path
    }

    fn shapes(&mut self, obstacle: u32) -> (Ellipse, Ellipse) {
        let scene = self.scene;
        let (d, bin) = (self.params.virtual_margin_m, self.params.angle_bin_rad);
        *self.shapes.entry(obstacle).or_insert_with(|| {
            let e = scene.shapes()[obstacle as usize];
            let grown = e.grown(TANGENT_GROWTH);
            (grown, grown.inflated(d.max(wrap_margin_floor(&grown, bin))))
        })
    }

    /// One pass of Alg. 1 lines 7-19 from `node`.
    fn expand(&mut self, node: u32, meter: &mut Meter) -> Result<(), NoPathReason> {
        let n = self.nodes[node as usize].clone();
        let p = n.pos;
        let incoming = n.parent.map(|q| p - self.nodes[q as usize].pos);
        for c in self.explore_from(p, n.wrap, meter)? {
            meter.check()?;
            if let Some(dir) = incoming.filter(|_| self.params.max_turn_rad < PI) {
                let out = c.pos - p;
                if cross(&dir, &out).atan2(dir.dot(&out)).abs() > self.params.max_turn_rad {
                    continue;
                }
            }
            let step = (c.pos - p).norm();
            let g = n.g + step;
            let h = (self.goal - c.pos).norm() + self.params.alpha * c.depth as f64;
            let key = match self.params.variant {
                Variant::CostSoFar => g + self.params.heuristic_weight * h,
                Variant::Paper => step + h,
            };
            let child = Node { pos: c.pos, parent: Some(node), g, wrap: c.wrap };
            match c.wrap {
                None => {
                    self.push(child, key);
                }
                Some(wrap) => {
                    let (_, virt) = self.shapes(wrap.obstacle);
                    let bin = (virt.eccentric_angle(&c.pos) / self.params.angle_bin_rad).floor() as i64;
                    if let Some(&old) = self.treated.get(&(wrap, bin)) {
                        if self.params.variant == Variant::Paper || self.nodes[old as usize].g <= g {
                            continue;
                        }
                    }
                    if self.params.variant == Variant::CostSoFar && self.dominated(wrap, node, &c.pos, g) {
                        continue;
                    }
                    let idx = self.push(child, key);
                    self.treated.insert((wrap, bin), idx);
                    self.on_wrap.entry(wrap).or_default().push(idx);
                }
            }
        }
        Ok(())
    }

    /// Whether a node already wrapping the same obstacle on the same side can
    /// reach `pos` in a straight clear line for no more than `g`: then every
    /// continuation from `pos` is at least as cheap from that node.
    fn dominated(&self, wrap: Wrap, parent: u32, pos: &Point, g: f64) -> bool {
        let Some(list) = self.on_wrap.get(&wrap) else { return false };
        list.iter().rev().filter(|&&u| u != parent).take(DOMINANCE_CHECKS).any(|&u| {
            let u = &self.nodes[u as usize];
            let d = (u.pos - pos).norm();
            u.g + d < g * (1.0 - 1e-9) && self.scene.is_clear(&u.pos, pos)
        })
    }

    /// The `to_Explore` recursion (Alg. 1 lines 8-18): every clear candidate
    /// waypoint reachable from `p` by wrapping first-hit obstacles.
    fn explore_from(
        &mut self,
        p: Point,
        wrapped: Option<Wrap>,
        meter: &mut Meter,
    ) -> Result<Vec<Candidate>, NoPathReason> {
        let mut out = Vec::new();
        // Temporary targets: (point, its wrap, recursion depth).
        let mut to_explore: Vec<(Point, Option<Wrap>, u32)> = vec![(self.goal, None, 0)];
        let mut explored_obstacles: Vec<u32> = Vec::new();
        if let (Some(w), true) = (wrapped, self.params.neighbour_tangents) {
            // Tangents only toward the goal miss corridors that start by
            // leaving the goal's direction; the neighbours of the obstacle
            // being wrapped are where such corridors begin.
            // The other shapes of the wrapped one's obstacle (under the
            // offset model) are no neighbours: they are met as blockers.
            let e = self.scene.shapes()[w.obstacle as usize];
            let own = self.scene.shape_obstacle(w.obstacle as usize);
            for m in self.scene.near_shapes(&p, e.a.max(e.b)) {
                meter.check()?;
                if self.scene.shape_obstacle(m) == own {
                    continue;
                }
                let m = m as u32;
                if !explored_obstacles.contains(&m) {
                    self.push_tangent_targets(&p, m, 1, &mut to_explore, &mut explored_obstacles);
                }
            }
        }
        while let Some((target, wrap, depth)) = to_explore.pop() {
            meter.check()?;
            let Some(hit) = self.scene.first_hit(&p, &target) else {
                out.push(Candidate { pos: target, wrap, depth });
                continue;
            };
            let blocker = hit.shape_idx as u32;
            // The clipped twin of a virtual waypoint blocked beyond its own
            // tangent point: halfway between passing its obstacle and the
            // obstacle that blocks it.
            if let Some(w) = wrap {
                let (grown, _) = self.shapes(w.obstacle);
                let t_tangent = tangent_parameter(&grown, &p, &target);
                if hit.t > t_tangent {
                    let t = 0.5 * (t_tangent + hit.t);
                    out.push(Candidate { pos: p + (target - p) * t, wrap, depth });
                }
            }
            if explored_obstacles.contains(&blocker) {
                continue;
            }
            self.push_tangent_targets(&p, blocker, depth + 1, &mut to_explore, &mut explored_obstacles);
        }
        Ok(out)
    }

    /// The two virtual waypoints (Eq. 2) on the tangents from `p` to
    /// shape `shape`, as temporary targets for the `to_Explore` recursion;
    /// the shapes whose tangents were taken join `explored`.
    ///
    /// A shape of a multi-shape cover (the offset model) is wrapped as its
    /// whole cover: the tangents are the two supporting lines from `p` of the
    /// convex hull of the obstacle's shapes ([`Search::cover_tangents`]), each
    /// touching the shape that is extreme on its side, and every shape of the
    /// obstacle counts as explored. A tangent to one shape of a wall runs
    /// into the wall's next shape, so taken one by one the shapes only feed
    /// the recursion dead ends and clipped twins (tens per wall, each a node
    /// to expand); the hull's two tangents are the ones a path round the
    /// obstacle can use. The hull lies within `r + tau` of the obstacle as
    /// each shape does (the offset region grown by `tau` is convex), so this
    /// closes no corridor the shapes leave open. Where `p` sees the cover
    /// over half a turn or more (it is in a notch of the hull, or inside a
    /// grown shape) there are no hull tangents and the shape is wrapped alone.
    fn push_tangent_targets(
        &mut self,
        p: &Point,
        shape: u32,
        depth: u32,
        to_explore: &mut Vec<(Point, Option<Wrap>, u32)>,
        explored: &mut Vec<u32>,
    ) {
        let own = self.scene.obstacle_shape_range(self.scene.shape_obstacle(shape as usize));
        if own.len() > 1 {
            if let Some([left, right]) = self.cover_tangents(p, shape, own.clone()) {
                for s in own.map(|s| s as u32) {
                    if !explored.contains(&s) {
                        explored.push(s);
                    }
                }
                // Left tangent point: the obstacle is on the right of the path.
                for ((s, tp), side) in [(left, -1i8), (right, 1i8)] {
                    self.push_waypoint(p, s, tp, side, depth, to_explore);
                }
                return;
            }
        }
        explored.push(shape);
        let (grown, _) = self.shapes(shape);
        let Some(tangents) =
            grown.tangent_points(p).or_else(|| self.scene.shapes()[shape as usize].tangent_points(p))
        else {
            return;
        };
        for (tp, side) in [(tangents.left, -1i8), (tangents.right, 1i8)] {
            self.push_waypoint(p, shape, tp, side, depth, to_explore);
        }
    }

    /// The virtual waypoint on the tangent from `p` touching shape `shape`
    /// at `tp`: where the tangent leaves the shape's virtual ellipse beyond
    /// `tp`, clipped to the bounds; nothing when that is not beyond `tp`.
    fn push_waypoint(
        &mut self,
        p: &Point,
        shape: u32,
        tp: Point,
        side: i8,
        depth: u32,
        to_explore: &mut Vec<(Point, Option<Wrap>, u32)>,
    ) {
        let bounds = self.scene.map().bounds;
        let (_, virt) = self.shapes(shape);
        let dir = tp - p;
        let LineIntersection::Secant(_, t_far) = virt.line_intersections(p, &dir) else {
            return;
        };
        let t = clip_to_bounds(&bounds, p, &dir, t_far);
        if t > 1.0 {
            to_explore.push((p + dir * t, Some(Wrap { obstacle: shape, side }), depth));
        }
    }

    /// The supporting lines from `p` of the convex hull of the shapes
    /// `own` (one obstacle's cover, `shape` among them), as
    /// `[left, right]`, each the extreme shape on that side and its tangent
    /// point on the grown ellipse. `None` when `p` is inside a grown shape
    /// or the shapes span half a turn or more as seen from `p`.
    ///
    /// Directions are ordered by their turn from the direction to
    /// `shape`'s centre, which lies inside that shape's cone of directions:
    /// each shape's cone is an interval of less than half a turn, one that
    /// holds the direction straight back (its left end below its right end)
    /// gives up, and otherwise the hull's cone runs from the least right end
    /// to the greatest left end, if that is less than half a turn.
    fn cover_tangents(
        &self,
        p: &Point,
        shape: u32,
        own: std::ops::Range<usize>,
    ) -> Option<[(u32, Point); 2]> {
        let shapes = self.scene.shapes();
        let reference = shapes[shape as usize].center - p;
        let turn = |q: &Point| pseudo_angle(&reference, &(q - p));
        let (mut left, mut right) = ((f64::NEG_INFINITY, shape, *p), (f64::INFINITY, shape, *p));
        for s in own {
            let t = shapes[s].grown(TANGENT_GROWTH).tangent_points(p)?;
            let (a_left, a_right) = (turn(&t.left), turn(&t.right));
            if a_left < a_right {
                return None;
            }
            if a_left > left.0 {
                left = (a_left, s as u32, t.left);
            }
            if a_right < right.0 {
                right = (a_right, s as u32, t.right);
            }
        }
        let (l, r) = (left.2 - p, right.2 - p);
        // Counter-clockwise from right to left by less than half a turn
        // (less a hair, so a nearly straight-through view gives up too).
        (cross(&r, &l) > 1e-9 * r.norm() * l.norm()).then_some([(left.1, left.2), (right.1, right.2)])
    }
}

/// A number that increases with the counter-clockwise angle from `from` to
/// `v` over (-pi, pi], without trigonometry: in (-2, 2], 0 along `from`,
/// +-1 square to it, 2 straight back.
fn pseudo_angle(from: &Vector, v: &Vector) -> f64 {
    let (c, d) = (cross(from, v), from.dot(v));
    let t = c / (c.abs() + d.abs());
    if d >= 0.0 {
        t
    } else if c >= 0.0 {
        2.0 - t
    } else {
        -2.0 - t
    }
}

/// The smallest virtual margin (Eq. 2's `d`) that moves a waypoint wrapping
/// `e` by at least [`WRAP_STEP_BINS`] treatedSet bins per expansion.
///
/// From a waypoint on the virtual ellipse the next tangent meets that
/// ellipse again about `2 * sqrt(2 d / a)` radians of eccentric angle further
/// on (least at the ends of the major axis). A fixed `d` in metres is
/// therefore a smaller and smaller step as obstacles grow: with the default
/// 1 m, an obstacle of 200 km takes steps smaller than one 0.5 degree bin,
/// each step lands in the bin of the waypoint before it with a longer path,
/// the treatedSet drops it, and the search runs out of candidates on a clear
/// map. Raising `d` to this floor keeps the step a fixed angle at every
/// scale; on the paper's maps (axes up to about 100 m) the floor is below a
/// centimetre and the 1 m default stands.
fn wrap_margin_floor(e: &Ellipse, angle_bin_rad: f64) -> f64 {
    let step = WRAP_STEP_BINS * angle_bin_rad;
    e.a.max(e.b) * step * step / 8.0
}

/// `p` moved off any inflated boundary it hugs: a point within the
/// [`TANGENT_GROWTH`] band of an obstacle has no usable tangents to it (they
/// degenerate to the point itself), so the search starts from its radial
/// image just outside the band, a hop of a few 1e-7 of the semi-axes that the
/// path keeps as its first segment.
fn lift(scene: &Scene, p: Point) -> Point {
    let mut q = p;
    for _ in 0..4 {
        let hugged: Vec<usize> = scene
            .near_shapes(&q, 0.0)
            .into_iter()
            .filter(|&i| scene.shapes()[i].grown(TANGENT_GROWTH).contains(&q))
            .collect();
        let Some(&i) = hugged.first() else { return q };
        let e = scene.shapes()[i];
        q = e.grown(3.0 * TANGENT_GROWTH).boundary_point(e.eccentric_angle(&q));
    }
    if scene.near_shapes(&q, 0.0).iter().any(|&i| scene.shapes()[i].grown(TANGENT_GROWTH).contains(&q)) {
        p
    } else {
        q
    }
}

/// The parameter along `p -> q` of the point closest to `e` along the line,
/// i.e. where a tangent from `p` touches: the projection of the ellipse's
/// nearest line point. Used only to tell "beyond the tangent point".
fn tangent_parameter(e: &Ellipse, p: &Point, q: &Point) -> f64 {
    let d = q - p;
    let len2 = d.norm_squared();
    if len2 == 0.0 {
        return 0.0;
    }
    // The tangent point is where the line comes closest to the centre in the
    // ellipse's unit frame.
    let l0 = e.world_to_local(p);
    let ld = e.world_to_local(q) - l0;
    let (u0, ud) = (Vector::new(l0.x / e.a, l0.y / e.b), Vector::new(ld.x / e.a, ld.y / e.b));
    let udd = ud.norm_squared();
    if udd == 0.0 {
        return 0.0;
    }
    -u0.dot(&ud) / udd
}

/// Shrinks `t_max` so that `p + dir * t` stays inside the bounds.
fn clip_to_bounds(b: &crate::map::Bounds, p: &Point, dir: &Vector, t_max: f64) -> f64 {
    let mut t = t_max;
    for (pc, dc, lo, hi) in [(p.x, dir.x, b.min.x, b.max.x), (p.y, dir.y, b.min.y, b.max.y)] {
        if dc > 0.0 {
            t = t.min((hi - pc) / dc);
        } else if dc < 0.0 {
            t = t.min((lo - pc) / dc);
        }
    }
    t
}

fn path_length(path: &[(Point, Option<Wrap>)]) -> f64 {
    path.windows(2).map(|w| (w[1].0 - w[0].0).norm()).sum()
}

/// Pulls the path taut: shortcuts and re-wrapping until neither shortens it.
fn tighten(scene: &Scene, path: &mut Route, meter: &mut Meter) -> Result<(), NoPathReason> {
    let mut len = path_length(path);
    for _ in 0..TIGHTEN_PASSES {
        shortcut(scene, path, |v| v.0, meter)?;
        rewrap(scene, path, meter)?;
        let new_len = path_length(path);
        if new_len > len - 1e-7 * len.max(1.0) {
            break;
        }
        len = new_len;
    }
    shortcut(scene, path, |v| v.0, meter)
}

/// Drops vertices greedily: from each kept vertex, jump to the last vertex of
/// the longest run ahead that it sees directly.
fn shortcut<T: Copy>(
    scene: &Scene,
    path: &mut Vec<T>,
    pos: impl Fn(&T) -> Point,
    meter: &mut Meter,
) -> Result<(), NoPathReason> {
    if path.len() <= 2 {
        return Ok(());
    }
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = i + 1;
        while j + 1 < path.len() && {
            meter.check()?;
            scene.is_clear(&pos(&path[i]), &pos(&path[j + 1]))
        } {
            j += 1;
        }
        out.push(path[j]);
        i = j;
    }
    *path = out;
    Ok(())
}

/// `shortcut` on a plain polyline: a vertex goes when the kept vertex
/// before it sees the one after it. The ends stay. `Err` (the path
/// unchanged) when the budget's deadline passes or its cancel flag is set
/// first.
pub fn shortcut_polyline(scene: &Scene, path: &mut Vec<Point>, budget: &Budget) -> Result<(), NoPathReason> {
    shortcut(scene, path, |p| *p, &mut budget.meter(QUERIES_PER_CHECK))
}

/// Replaces each run of vertices wrapping one obstacle on one side by the
/// circumscribed polygon between its neighbours' tangents, when that is clear
/// and shorter.
fn rewrap(scene: &Scene, path: &mut Route, meter: &mut Meter) -> Result<(), NoPathReason> {
    let mut i = 1;
    while i + 1 < path.len() {
        meter.check()?;
        let Some(wrap) = path[i].1 else {
            i += 1;
            continue;
        };
        let mut j = i;
        while j + 2 < path.len() && path[j + 1].1 == Some(wrap) {
            j += 1;
        }
        let (prev, next) = (path[i - 1].0, path[j + 1].0);
        let grown = scene.shapes()[wrap.obstacle as usize].grown(TANGENT_GROWTH);
        if let Some(chain) = wrap_chain(&grown, &prev, &path[i].0, &next) {
            let old: f64 = std::iter::once(prev)
                .chain(path[i..=j].iter().map(|v| v.0))
                .chain(std::iter::once(next))
                .collect::<Vec<_>>()
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .sum();
            let new_pts: Vec<Point> =
                std::iter::once(prev).chain(chain.iter().copied()).chain(std::iter::once(next)).collect();
            let new: f64 = new_pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let bounds = scene.map().bounds;
            if new < old - 1e-12 * old.max(1.0)
                && chain.iter().all(|c| bounds.contains(c))
                && new_pts.windows(2).all(|w| scene.is_clear(&w[0], &w[1]))
            {
                let n_new = chain.len();
                path.splice(i..=j, chain.into_iter().map(|c| (c, Some(wrap))));
                i += n_new;
                continue;
            }
        }
        i = j + 1;
    }
    Ok(())
}

/// The polygon circumscribed about `e` from the tangent line through `prev`
/// to the tangent line through `next`, going round `e` the short way that
/// the path from `prev` to `next` bends. `None` when there is no such wrap
/// (either point inside, `via` on the chord, or a wrap of half a turn or more).
fn wrap_chain(e: &Ellipse, prev: &Point, via: &Point, next: &Point) -> Option<Vec<Point>> {
    let from_prev = e.tangent_points(prev)?;
    let from_next = e.tangent_points(next)?;
    // The path bends the way `via` lies from the chord prev -> next. Bending
    // left puts e on the path's right: it passes e's left flank as seen from
    // prev, which is e's right flank as seen from next.
    let side = cross(&(next - prev), &(via - prev));
    if side == 0.0 {
        return None;
    }
    let (t1, t2) =
        if side > 0.0 { (from_prev.left, from_next.right) } else { (from_prev.right, from_next.left) };
    let phi1 = e.eccentric_angle(&t1);
    let phi2 = e.eccentric_angle(&t2);
    // With e on its right the path runs clockwise round it, and the affine
    // map to the unit frame keeps orientation, so the eccentric angle falls.
    let mut sweep = phi2 - phi1;
    if side > 0.0 {
        while sweep > 0.0 {
            sweep -= 2.0 * PI;
        }
    } else {
        while sweep < 0.0 {
            sweep += 2.0 * PI;
        }
    }
    if sweep.abs() >= PI - 1e-9 {
        return None;
    }
    // The turn of the path equals the sweep of the eccentric angle only for
    // circles; for an ellipse split by the eccentric angle finely enough
    // that no vertex turns much more than the step.
    let k = ((sweep.abs() / WRAP_STEP_RAD).ceil() as usize).max(1);
    let delta = sweep / k as f64;
    let r = 1.0 / (0.5 * delta).cos();
    Some(
        (0..k)
            .map(|i| {
                let m = phi1 + (i as f64 + 0.5) * delta;
                e.local_to_world(&Vector::new(e.a * r * m.cos(), e.b * r * m.sin()))
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
    use crate::verify::verify_polyline;

    fn scene(obstacles: &[(f64, f64, f64, f64, f64)], size: f64) -> Scene {
        let obstacles = obstacles
            .iter()
            .enumerate()
            .map(|(i, &(x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
            .collect();
        Scene::new(Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, size, size]),
            safety_margin: 2.0,
            clearance: Clearance::Eq1,
            obstacles,
        })
        .unwrap()
    }

    fn plan(s: &Scene, start: (f64, f64), goal: (f64, f64)) -> Result<Plan, NoPath> {
        STig::default().plan(s, Point::new(start.0, start.1), Point::new(goal.0, goal.1), &Budget::default())
    }

    #[test]
    fn open_space_is_a_straight_line() {
        let s = scene(&[(50.0, 80.0, 5.0, 5.0, 0.0)], 100.0);
        let p = plan(&s, (10.0, 10.0), (90.0, 10.0)).unwrap();
        assert_eq!(p.waypoints, vec![Point::new(10.0, 10.0), Point::new(90.0, 10.0)]);
    }

    #[test]
    fn wraps_one_circle_close_to_the_true_optimum() {
        // Circle of radius 20 + 2 margin centred between start and goal.
        let s = scene(&[(50.0, 50.0, 20.0, 20.0, 0.0)], 100.0);
        let p = plan(&s, (0.0, 50.0), (100.0, 50.0)).unwrap();
        verify_polyline(&s, &p.waypoints).unwrap();
        // Optimum: two tangents of length sqrt(50^2 - 22^2) and the arc between.
        let r = 22.0f64;
        let tangent = (50.0f64 * 50.0 - r * r).sqrt();
        let arc = r * (PI - 2.0 * (r / 50.0).acos());
        let optimum = 2.0 * tangent + arc;
        let len: f64 = p.waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        assert!(len >= optimum - 1e-6, "{len} below the optimum {optimum}");
        assert!(len < optimum * 1.002, "{len} vs optimum {optimum}");
    }

    #[test]
    fn goal_inside_a_closed_ring_is_reported_with_the_wall() {
        let ring: Vec<_> = (0..10)
            .map(|i| {
                let phi = 2.0 * PI * i as f64 / 10.0;
                (100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 16.0, 10.0, phi + PI / 2.0)
            })
            .collect();
        let s = scene(&ring, 200.0);
        let err = plan(&s, (5.0, 5.0), (100.0, 100.0)).unwrap_err();
        match err.reason {
            NoPathReason::Separated { wall, minimal } => {
                assert_eq!(wall, (0..10).map(ObstacleId::Int).collect::<Vec<_>>());
                assert!(minimal);
            }
            other => panic!("expected a wall, got {other:?}"),
        }
    }

    #[test]
    fn fig3_scenarios_are_solved() {
        // (a) S and T hug one long obstacle: the tangent intersection would be
        // far away; (b) the tangents from S and T are parallel; (c) they do
        // not meet ahead. In each S-TIG finds a valid path.
        let cases = [
            (vec![(50.0, 50.0, 40.0, 3.0, 0.0)], (5.0, 50.0), (95.0, 50.0)),
            (vec![(50.0, 50.0, 3.0, 30.0, 0.0)], (44.0, 20.0), (56.0, 20.0)),
            (vec![(50.0, 50.0, 30.0, 10.0, 0.3), (50.0, 75.0, 30.0, 8.0, -0.3)], (10.0, 60.0), (90.0, 60.0)),
        ];
        for (obstacles, start, goal) in cases {
            let s = scene(&obstacles, 100.0);
            let p = plan(&s, start, goal).unwrap();
            verify_polyline(&s, &p.waypoints).unwrap();
        }
    }

    #[test]
    fn paper_variant_also_finds_paths() {
        let s = scene(&[(50.0, 50.0, 20.0, 10.0, 0.4), (70.0, 70.0, 10.0, 15.0, 0.0)], 100.0);
        let stig = STig { params: STigParams { variant: Variant::Paper, ..STigParams::default() } };
        let p = stig.plan(&s, Point::new(5.0, 5.0), Point::new(95.0, 95.0), &Budget::default()).unwrap();
        verify_polyline(&s, &p.waypoints).unwrap();
    }

    #[test]
    fn both_directions_keep_the_shorter_path() {
        use crate::mapgen::{generate, Family};
        let length = |w: &[Point]| w.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>();
        let one_way = STig { params: STigParams { both_directions: false, ..STigParams::default() } };
        let mut shorter = 0;
        for seed in 1..=12 {
            let file = generate(Family::Dense, seed);
            let s = Scene::new(file.map).unwrap();
            let both = STig::default().plan(&s, file.start, file.goal, &Budget::default()).unwrap();
            let one = one_way.plan(&s, file.start, file.goal, &Budget::default()).unwrap();
            let (both_len, one_len) = (length(&both.waypoints), length(&one.waypoints));
            assert!(both_len <= one_len + 1e-9, "seed {seed}: {both_len} > {one_len}");
            // Equal only where the forward search failed and the reverse one
            // already ran as its fallback.
            assert!(both.stats.expansions >= one.stats.expansions, "seed {seed}: expansions add up");
            shorter += usize::from(both_len < one_len - 1e-6);
        }
        assert!(shorter > 0, "on some dense map the reverse search finds the shorter path");
    }

    #[test]
    fn pseudo_angle_increases_with_the_angle() {
        let from = Vector::new(0.6, -0.8);
        let values: Vec<f64> = (-179..=180)
            .map(|deg| {
                let phi = -0.8f64.atan2(0.6) + (deg as f64).to_radians();
                pseudo_angle(&from, &(Vector::new(phi.cos(), phi.sin()) * 7.0))
            })
            .collect();
        assert!(values.windows(2).all(|w| w[0] < w[1]), "{values:?}");
        assert!(values[0] > -2.0 && (values[359] - 2.0).abs() < 1e-12 && values[179].abs() < 1e-12);
    }

    #[test]
    fn cover_tangents_support_the_whole_cover() {
        // A thin rotated wall: under offset tens of overlapping shapes.
        let mut map = scene(&[(150.0, 150.0, 60.0, 1.0, 0.3)], 300.0).map().clone();
        map.clearance = Clearance::Offset;
        let s = Scene::new(map).unwrap();
        let own = s.obstacle_shape_range(0);
        assert!(own.len() > 10, "{} shapes", own.len());
        let stig = STig::default();
        let search = Search::new(&stig, &s, Point::new(0.0, 0.0));
        for k in 0..72 {
            let phi = k as f64 * 5.0f64.to_radians();
            let p = Point::new(150.0 + 90.0 * phi.cos(), 150.0 + 90.0 * phi.sin());
            for shape in own.clone() {
                let [(l, tl), (r, tr)] = search.cover_tangents(&p, shape as u32, own.clone()).unwrap();
                assert!(own.contains(&(l as usize)) && own.contains(&(r as usize)));
                // Left is counter-clockwise of right, less than half a turn.
                assert!(cross(&(tr - p), &(tl - p)) > 0.0, "at {phi}");
                // Each line, run well past its tangent point, enters no shape.
                for t in [tl, tr] {
                    let far = p + (t - p) * 3.0;
                    for e in &s.shapes()[own.clone()] {
                        assert!(e.segment_min_implicit(&p, &far) >= 1.0, "at {phi}: a tangent cuts a shape");
                    }
                }
            }
        }
        // From inside a grown shape there are none.
        let inside = s.shapes()[own.start].center;
        assert!(search.cover_tangents(&inside, own.start as u32, own.clone()).is_none());
    }

    #[test]
    fn walls_under_offset_take_about_the_expansions_of_eq1() {
        // Each shape of a wall wrapped on its own fed the search tens of
        // dead-end waypoints per wall (the u-trap maps took about four times
        // the expansions of eq1); wrapped as one cover they take about eq1's.
        use crate::mapgen::{generate_hard, HardFamily};
        let (mut eq1, mut offset) = (0, 0);
        for seed in 1..=4 {
            let file = generate_hard(HardFamily::UTrap, seed);
            for (clearance, total) in [(Clearance::Eq1, &mut eq1), (Clearance::Offset, &mut offset)] {
                let mut map = file.map.clone();
                map.clearance = clearance;
                let (s, _) = Scene::new(map).unwrap().into_query(&file.start, &file.goal);
                let p = STig::default().plan(&s, file.start, file.goal, &Budget::default()).unwrap();
                verify_polyline(&s, &p.waypoints).unwrap();
                *total += p.stats.expansions;
            }
        }
        assert!(offset * 4 <= eq1 * 5, "offset {offset} expansions, eq1 {eq1}");
    }

    #[test]
    fn expansion_budget_is_honoured() {
        let s = scene(&[(50.0, 50.0, 20.0, 10.0, 0.4)], 100.0);
        let budget = Budget { max_expansions: 0, ..Budget::default() };
        let err =
            STig::default().plan(&s, Point::new(5.0, 5.0), Point::new(95.0, 95.0), &budget).unwrap_err();
        assert_eq!(err.reason, NoPathReason::ExpansionLimit { max_expansions: 0 });
    }
}
