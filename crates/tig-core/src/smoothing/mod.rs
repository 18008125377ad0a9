//! Collision-checked quadratic Bézier smoothing of a waypoint path (paper
//! section 4.3).
//!
//! Every interior waypoint `A` of a raw path is a turn. It is replaced by the
//! quadratic Bézier with control points `A'`, `A`, `A''`, where `A'` lies on
//! the incoming leg and `A''` on the outgoing leg, both at the *cut* distance
//! `c` from `A`. The paper's Fig. 9 shows why the curve cannot simply be
//! trusted: the raw path of a tangent planner hugs the obstacles it turns
//! around, and cutting the corner swings the path into them. So each turn
//! starts from the largest cut the legs allow and shrinks it until both the
//! curve and the polyline sampled from it are clear.
//!
//! Why start from the largest cut rather than from the cut a minimum turning
//! radius needs: for a fixed turn angle the curve's minimum radius grows in
//! proportion to the cut (`R_min = c cos^2(phi/2) / sin(phi/2)`), and so does
//! the length it saves. A larger clear cut is never worse, so the search
//! looks for the largest it can find; the radius requirement decides what is
//! reported, and its cut `c_req` is tried once more if the search ends below
//! it (clearance need not be monotone in the cut). The largest allowed cut is
//! half of each interior leg and all of the first and last leg (start and goal
//! are not turns), so neighbouring curves never overlap.
//!
//! The polyline's chords cut inside the curve, toward the obstacle the turn
//! wraps, so each turn's chords are checked as well, under the clearance
//! policy of [`Scene::is_clear`]; straight pieces lie on the raw legs. Hence
//! the polyline passes [`crate::verify::verify_polyline`] whenever the raw
//! path does.
//!
//! The curve check is exact-sufficient, not sampled: a quadratic Bézier lies
//! in the triangle of its control points, and a triangle misses a convex
//! ellipse iff no edge enters it and the ellipse is not wholly inside (which,
//! once the edges miss, its centre decides). Triangles that are not clear are
//! split by de Casteljau until every piece is clear; a depth or work cap
//! counts as a collision, which only ever makes the cut smaller.
//!
//! Cost. Every candidate curve, every piece its check splits it into and
//! every chord sampled from it lies in the control triangle of the largest
//! cut, so each turn first collects the few inflated obstacles that can touch
//! that triangle ([`Scene::near_shapes`] on its box, then an exact triangle test with
//! a margin far above rounding) and checks its candidates against only those,
//! by the very tests the scene would apply: the verdicts are the scene-wide
//! ones. A turn that no obstacle touches takes its largest cut at once; the
//! others usually see one or two obstacles. The search between the largest
//! clear and the smallest colliding cut is guided by how deep the chords
//! pass (ITP, never slower than bisection by more than a step), stops once
//! the bracket is below a thousandth of the sample spacing, and allocates
//! nothing per candidate. [`resmooth`] reuses the turns of a previous result
//! that a replan left alone.
//!
//! A turn whose every positive cut collides keeps its sharp corner: the raw
//! legs are clear, so the corner is too. With exact arithmetic that cannot
//! happen while the waypoint lies strictly outside every inflated ellipse (a
//! small enough curve stays in a clear disc around it); it happens when the
//! waypoint touches an inflated boundary to rounding, or when the clear cut is
//! below `2^-MAX_HALVINGS` of the leg limit.

//!
//! # Layout
//! - [`params`]: [`SmoothParams`] and its validation.
//! - `turns`: the raw path's legs and turns, the largest and the required cut.
//! - `cut_search`: halving and ITP search for a turn's cut.
//! - `clearance`: whether a candidate curve and its chords are clear.
//! - `polyline`: the pieces and the sampled polyline of the result.
//!
//! The curve itself is [`crate::geometry::QuadBezier`]; the triangle tests
//! are [`crate::geometry::triangle`]'s.

mod clearance;
mod cut_search;
pub mod params;
mod polyline;
#[cfg(test)]
mod test_support;
#[cfg(test)]
mod tests;
mod turns;

pub use crate::geometry::QuadBezier;
pub use params::{SmoothParams, SmoothParamsError, DEFAULT_SAMPLE_SPACING_M};
pub use polyline::MAX_POLYLINE_CHORDS;
pub use turns::required_cut_m;

use crate::geometry::Point;
use crate::planner::{Budget, Meter, NoPathReason};
use crate::scene::Scene;
use clearance::{solve_turn, Scratch, TESTS_PER_CHECK};
use std::collections::HashMap;
use turns::{RawPath, TurnsBuilder};

/// One piece of a smoothed path, in order from start to goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathPiece {
    /// A straight part of a raw leg (never of zero length).
    Line { from: Point, to: Point },
    /// A smoothed turn: `p1` is the raw waypoint.
    Curve(QuadBezier),
}

/// What happened at one turn (interior waypoint) of the raw path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnReport {
    /// Index of the waypoint in the input slice.
    pub waypoint_idx: usize,
    /// The cut finally used, metres: the distance of the curve's end control
    /// points from the waypoint along each leg. 0 means the sharp corner was
    /// kept.
    pub cut_m: f64,
    /// The cut the search started from, metres: the largest the legs allow
    /// (half of an interior leg, all of the first or last leg). `cut_m <
    /// max_cut_m` means the larger cuts collided.
    pub max_cut_m: f64,
    /// The cut a minimum turning radius needs, `R sin(phi/2) / cos^2(phi/2)`,
    /// metres; `None` without a radius constraint.
    pub required_cut_m: Option<f64>,
    /// The turn angle `phi`: how far the heading changes, radians in `[0, pi]`
    /// (0 = straight on).
    pub turn_rad: f64,
    /// The smallest radius of curvature of the turn as flown, metres: of the
    /// curve, or 0 for a kept sharp corner (infinite if it is straight).
    pub min_radius_m: f64,
    /// Where the turn is tightest: the curve's point of `min_radius_m`, or
    /// the waypoint for a kept sharp corner.
    pub tightest_point: Point,
    /// Whether `min_radius_m` reaches the requested minimum turning radius
    /// (always true without one).
    pub meets_min_radius: bool,
}

/// The result of [`smooth`].
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothedPath {
    /// Lines and curves from start to goal; each piece starts where the
    /// previous one ends.
    pub pieces: Vec<PathPiece>,
    /// The pieces sampled about every `sample_spacing_m`, from the start to the
    /// goal inclusive, without repeated consecutive points. Every chord has
    /// been checked against the scene (curves) or lies on a raw leg (lines).
    pub polyline: Vec<Point>,
    /// One report per turn, in path order (repeated consecutive waypoints are
    /// merged and have no report of their own).
    pub turns: Vec<TurnReport>,
    /// Input indices of the waypoints whose turn could not meet
    /// `min_turn_radius_m`; empty without a radius constraint.
    pub min_radius_violations: Vec<usize>,
}

/// Smooths a raw waypoint path (start to goal inclusive, finite, every
/// segment clear in `scene`) with collision-checked quadratic Bézier curves
/// at its turns.
///
/// ```
/// use tig_core::geometry::Point;
/// use tig_core::smoothing::{smooth, PathPiece, SmoothParams};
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
/// // A raw path over the obstacle, turning once at (50, 70).
/// let raw = [Point::new(10.0, 50.0), Point::new(50.0, 70.0), Point::new(90.0, 50.0)];
/// let out = smooth(&scene, &raw, &SmoothParams::default());
/// assert_eq!(out.turns.len(), 1);
/// assert!(out.turns[0].cut_m > 0.0 && out.turns[0].cut_m <= out.turns[0].max_cut_m);
/// assert!(out.pieces.iter().any(|p| matches!(p, PathPiece::Curve(_))));
/// assert_eq!((out.polyline[0], *out.polyline.last().unwrap()), (raw[0], raw[2]));
/// assert_eq!(verify_polyline(&scene, &out.polyline), Ok(()));
/// ```
///
/// The returned polyline passes [`crate::verify::verify_polyline`] whenever the
/// raw path does. See the module docs for how each cut is chosen. Cost: one
/// [`Scene::near_shapes`] query and a triangle test per nearby obstacle for every
/// turn; a turn whose largest control triangle touches no inflated obstacle
/// is done then. The others search among the obstacles that touch it
/// (usually one or two): a few to a few dozen candidate cuts (about 45 at
/// worst), each a triangle test per such obstacle and, where one touches the
/// candidate, the exact curve check and a chord check against it.
pub fn smooth(scene: &Scene, waypoints: &[Point], params: &SmoothParams) -> SmoothedPath {
    match smooth_metered(scene, waypoints, params, &mut Meter::unlimited()) {
        Ok(path) => path,
        Err(reason) => unreachable!("a meter without a budget stopped: {reason}"),
    }
}

/// [`smooth`] within `budget`: `Err` when its deadline passes or its cancel
/// flag is set first (the work stops within about a millisecond of it).
/// The expansion cap does not apply.
pub fn smooth_within(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    budget: &Budget,
) -> Result<SmoothedPath, NoPathReason> {
    smooth_metered(scene, waypoints, params, &mut budget.meter(TESTS_PER_CHECK))
}

fn smooth_metered(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    meter: &mut Meter,
) -> Result<SmoothedPath, NoPathReason> {
    let raw = RawPath::new(waypoints);
    let mut scratch = Scratch::default();
    let mut turns = TurnsBuilder::with_capacity(raw.n_turns());
    for k in 0..raw.n_turns() {
        meter.check()?;
        let turn = raw.turn(k, params.radius());
        let cut = solve_turn(scene, &turn, params.spacing(), &mut scratch, meter);
        if let Some(reason) = meter.stopped() {
            return Err(reason.clone());
        }
        turns.push(&raw, k, &turn, cut, params.radius());
    }
    Ok(raw.finish(turns, params.spacing(), params.sample_lines, &mut scratch.candidate.bufs))
}

/// Smooths `waypoints` again after a replan, reusing what still holds of
/// `previous`, the result of [`smooth`] (or of `resmooth`) on
/// `previous_waypoints` with the same `params` in an earlier scene.
///
/// A turn of the new path is taken over from `previous` when its waypoint
/// and both neighbouring waypoints are unchanged (the same points, so the
/// same legs), its largest and required cuts are the same, and its curve
/// and the chords sampled from it are still clear in `scene`, checked
/// exactly as [`smooth`] checks a candidate (a kept sharp corner needs no
/// check: its legs are the raw path's). Every other turn is searched
/// afresh. So the result has all the guarantees of [`smooth`]'s, and it is
/// identical to `smooth(scene, waypoints, params)` whenever the reused
/// turns would have been computed the same way: always for a turn that
/// took its largest cut, and whenever the scene changed only away from the
/// control triangles of the reused turns (a pop-up obstacle that lies
/// across a reused turn's triangle but misses its curve can make `smooth`
/// search to a different cut, which `resmooth` does not).
///
/// If `previous` does not match `previous_waypoints` (a different number of
/// turns or other waypoint indices), nothing is reused.
pub fn resmooth(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    previous: &SmoothedPath,
    previous_waypoints: &[Point],
) -> SmoothedPath {
    resmooth_reusing(scene, waypoints, params, previous, previous_waypoints).0
}

/// [`resmooth`] within `budget`, as [`smooth_within`] is [`smooth`]
/// within it: `Err` when its deadline passes or its cancel flag is set first.
pub fn resmooth_within(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    previous: &SmoothedPath,
    previous_waypoints: &[Point],
    budget: &Budget,
) -> Result<SmoothedPath, NoPathReason> {
    let mut meter = budget.meter(TESTS_PER_CHECK);
    resmooth_metered(scene, waypoints, params, previous, previous_waypoints, &mut meter).map(|(path, _)| path)
}

/// [`resmooth`], with whether each turn was reused.
fn resmooth_reusing(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    previous: &SmoothedPath,
    previous_waypoints: &[Point],
) -> (SmoothedPath, Vec<bool>) {
    match resmooth_metered(scene, waypoints, params, previous, previous_waypoints, &mut Meter::unlimited()) {
        Ok(out) => out,
        Err(reason) => unreachable!("a meter without a budget stopped: {reason}"),
    }
}

fn resmooth_metered(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    previous: &SmoothedPath,
    previous_waypoints: &[Point],
    meter: &mut Meter,
) -> Result<(SmoothedPath, Vec<bool>), NoPathReason> {
    let (spacing, radius) = (params.spacing(), params.radius());
    let raw = RawPath::new(waypoints);
    let old = RawPath::new(previous_waypoints);
    let consistent = previous.turns.len() == old.n_turns()
        && previous.turns.iter().enumerate().all(|(k, t)| t.waypoint_idx == old.pts[k + 1].0);
    let mut by_corner: HashMap<[u64; 6], usize> = HashMap::new();
    if consistent {
        for k in 0..old.n_turns() {
            by_corner.entry(old.corner_key(k)).or_insert(k);
        }
    }
    let mut scratch = Scratch::default();
    let mut turns = TurnsBuilder::with_capacity(raw.n_turns());
    let mut reused = Vec::with_capacity(raw.n_turns());
    for k in 0..raw.n_turns() {
        meter.check()?;
        let turn = raw.turn(k, radius);
        let kept = by_corner
            .get(&raw.corner_key(k))
            .map(|&j| &previous.turns[j])
            .filter(|prev| {
                let cut = prev.cut_m;
                turn.max_cut.is_finite()
                    && prev.max_cut_m.to_bits() == turn.max_cut.to_bits()
                    && prev.required_cut_m.map(f64::to_bits) == turn.required_cut.map(f64::to_bits)
                    && (0.0..=turn.max_cut).contains(&cut)
                    && (cut == 0.0 || scratch.curve_is_clear(scene, &turn.curve(cut), spacing))
            })
            .map(|prev| prev.cut_m);
        let cut = kept.unwrap_or_else(|| solve_turn(scene, &turn, spacing, &mut scratch, meter));
        if let Some(reason) = meter.stopped() {
            return Err(reason.clone());
        }
        reused.push(kept.is_some());
        turns.push(&raw, k, &turn, cut, radius);
    }
    Ok((raw.finish(turns, spacing, params.sample_lines, &mut scratch.candidate.bufs), reused))
}
