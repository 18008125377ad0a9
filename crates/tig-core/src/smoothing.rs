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
//! that triangle ([`Scene::near`] on its box, then an exact triangle test with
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

use crate::geometry::tolerance::CLEAR_DEPTH_REL;
use crate::geometry::{cross, Ellipse, Point, SegmentHit, Vector};
use crate::numeric::quadrature::{adaptive, gauss_legendre_5};
use crate::scene::Scene;
use std::collections::HashMap;

/// Halvings of the cut tried before the turn falls back to its sharp corner;
/// the smallest cut tried is `2^-30` (about 1e-9) of the leg limit.
const MAX_HALVINGS: u32 = 30;

/// Resolution of the search between the largest clear and the smallest
/// colliding cut found by halving: it ends within `2^-12` of that bracket
/// (or within [`CUT_TOL_SPACINGS`] of the sample spacing, if coarser), in as
/// many bisection steps at most, plus [`ITP_EXTRA_STEPS`].
const BISECTION_STEPS: u32 = 12;

/// De Casteljau subdivision depth beyond which a triangle that is still not
/// clear counts as a collision: `2^-30` of the curve is far below any
/// clearance that matters, and a curve that grazes an obstacle never clears.
const MAX_SUBDIVISION_DEPTH: u32 = 30;

/// Triangles examined per curve check before it gives up and calls the curve
/// colliding. A clear or grazing curve needs a few per level; only a curve
/// that runs along a boundary for a long way comes near this.
const MAX_SUBDIVISION_NODES: usize = 4096;

/// Chords per piece at most, so that a tiny spacing on a long leg cannot
/// exhaust memory.
const MAX_CHORDS_PER_PIECE: usize = 100_000;

/// Relative slack when comparing a curve's radius with the requested one, so
/// that a cut of exactly `c_req` counts as meeting it despite rounding.
const RADIUS_REL_TOL: f64 = 1e-9;

/// Parameters of [`smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothParams {
    /// The smallest turning radius the vehicle can fly, metres. `None`
    /// (the default) means no constraint. With `Some(r)`, a turn whose clear
    /// curve is tighter than `r` is reported in
    /// [`SmoothedPath::min_radius_violations`]; it is never silently kept as
    /// if it met `r`. Sane range: 0 to a few hundred metres. `Some(0.0)` is
    /// met by every turn; negative or NaN values are treated as `None`.
    pub min_turn_radius_m: Option<f64>,
    /// Target distance between consecutive points of the output polyline
    /// along curves (and along straight parts with `sample_lines`), metres.
    /// Default 1.0; sane range 0.1 to 10. Every curve gets at least two
    /// chords. Zero, negative or non-finite values are replaced by the
    /// default.
    pub sample_spacing_m: f64,
    /// Also sample straight pieces every `sample_spacing_m`. Off by default:
    /// a straight piece is one segment of the polyline, which is exact, and
    /// intermediate points on it only cost every consumer (the wire, the
    /// clearance and verification passes, a vehicle's waypoint list).
    pub sample_lines: bool,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            min_turn_radius_m: None,
            sample_spacing_m: DEFAULT_SAMPLE_SPACING_M,
            sample_lines: false,
        }
    }
}

/// The default [`SmoothParams::sample_spacing_m`], metres.
pub const DEFAULT_SAMPLE_SPACING_M: f64 = 1.0;

/// Why a [`SmoothParams`] is not acceptable, for edges (the service, the
/// command line) that want to reject bad input instead of relying on the
/// substitutions [`smooth`] makes.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SmoothParamsError {
    /// `sample_spacing_m` is zero, negative or not finite.
    #[error("sample_spacing_m must be a finite number > 0, got {0}")]
    BadSpacing(f64),
    /// `min_turn_radius_m` is negative or NaN.
    #[error("min_turn_radius_m must be >= 0, got {0}")]
    BadRadius(f64),
}

impl SmoothParams {
    /// Checks the parameters without substituting anything.
    pub fn validate(&self) -> Result<(), SmoothParamsError> {
        if !(self.sample_spacing_m.is_finite() && self.sample_spacing_m > 0.0) {
            return Err(SmoothParamsError::BadSpacing(self.sample_spacing_m));
        }
        match self.min_turn_radius_m {
            Some(r) if r.is_nan() || r < 0.0 => Err(SmoothParamsError::BadRadius(r)),
            _ => Ok(()),
        }
    }

    fn spacing(&self) -> f64 {
        let s = self.sample_spacing_m;
        if s.is_finite() && s > 0.0 {
            s
        } else {
            DEFAULT_SAMPLE_SPACING_M
        }
    }

    fn radius(&self) -> Option<f64> {
        self.min_turn_radius_m.filter(|r| *r >= 0.0)
    }
}

/// A quadratic Bézier curve `B(t) = (1-t)^2 p0 + 2t(1-t) p1 + t^2 p2`,
/// `t` in `[0, 1]`. For a smoothed turn `p1` is the waypoint and `p0`, `p2`
/// lie on its legs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadBezier {
    pub p0: Point,
    pub p1: Point,
    pub p2: Point,
}

impl QuadBezier {
    /// The point at parameter `t`; exactly `p0` at 0 and `p2` at 1.
    pub fn eval(&self, t: f64) -> Point {
        let s = 1.0 - t;
        Point::from(self.p0.coords * (s * s) + self.p1.coords * (2.0 * s * t) + self.p2.coords * (t * t))
    }

    /// `dB/dt` at `t`, metres per unit parameter.
    pub fn derivative(&self, t: f64) -> Vector {
        (self.p1 - self.p0) * (2.0 * (1.0 - t)) + (self.p2 - self.p1) * (2.0 * t)
    }

    /// `d^2B/dt^2`, the same for every `t`.
    pub fn second_derivative(&self) -> Vector {
        ((self.p2 - self.p1) - (self.p1 - self.p0)) * 2.0
    }

    /// The two halves at `t` (de Casteljau); each is again a quadratic Bézier
    /// and together they trace the same curve.
    pub fn split(&self, t: f64) -> (QuadBezier, QuadBezier) {
        let a = self.p0 + (self.p1 - self.p0) * t;
        let b = self.p1 + (self.p2 - self.p1) * t;
        let m = a + (b - a) * t;
        (QuadBezier { p0: self.p0, p1: a, p2: m }, QuadBezier { p0: m, p1: b, p2: self.p2 })
    }

    /// The smallest radius of curvature over `t` in `[0, 1]`, metres.
    ///
    /// Exact: `B' x B''` is the same for every `t` (B'' is constant and B' is
    /// linear in t), so the curvature `|B' x B''| / |B'|^3` is largest where
    /// the speed `|B'|` is smallest, which is the clamped minimiser of a
    /// quadratic. For the symmetric turn this is `t = 0.5` and
    /// `c cos^2(phi/2) / sin(phi/2)`. A straight (collinear) curve has an
    /// infinite radius; a curve whose speed vanishes (a cusp, e.g. a 180
    /// degree turn) has radius 0.
    pub fn min_radius_m(&self) -> f64 {
        let d0 = self.derivative(0.0);
        let dd = self.second_derivative();
        let speed = self.derivative(self.slowest_t()).norm();
        if speed == 0.0 {
            return 0.0;
        }
        let k = cross(&d0, &dd).abs();
        if k == 0.0 {
            return f64::INFINITY;
        }
        speed.powi(3) / k
    }

    /// The parameter in `[0, 1]` where the speed `|B'(t)|` is smallest.
    fn slowest_t(&self) -> f64 {
        let dd = self.second_derivative();
        let dd2 = dd.norm_squared();
        if dd2 > 0.0 {
            (-self.derivative(0.0).dot(&dd) / dd2).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The arc length, metres, to about 1e-10 of the control polygon's
    /// length. Adaptive Gauss-Legendre, split where the speed is smallest:
    /// near a cusp the speed has a sharp corner there that a fixed rule
    /// integrates badly.
    pub fn arc_length_m(&self) -> f64 {
        self.arc_length_between(0.0, 1.0)
    }

    /// The arc length from parameter `t0` to `t1 >= t0`, metres.
    fn arc_length_between(&self, t0: f64, t1: f64) -> f64 {
        let speed = |t: f64| self.derivative(t).norm();
        let tol = 1e-10 * ((self.p1 - self.p0).norm() + (self.p2 - self.p1).norm());
        let t_slow = self.slowest_t().clamp(t0, t1);
        // Each side is split once more before the error estimate is trusted:
        // on a sharp curve the speed's complex singularities come close to
        // the real axis, and one 5-point panel can agree with its two halves
        // by chance while all three are off by 1e-8 of the length.
        [(t0, t_slow), (t_slow, t1)]
            .into_iter()
            .filter(|(a, b)| b > a)
            .flat_map(|(a, b)| {
                let m = 0.5 * (a + b);
                [(a, m), (m, b)]
            })
            .filter(|(a, b)| b > a)
            .map(|(a, b)| {
                adaptive(gauss_legendre_5, &speed, a, b, gauss_legendre_5(&speed, a, b), 0.25 * tol, 40)
            })
            .sum()
    }

    /// `n_chords + 1` points from `p0` to `p2` (both exact), about equally
    /// spaced along the arc.
    pub fn sample(&self, n_chords: usize) -> Vec<Point> {
        let mut out = Vec::new();
        self.sample_into(n_chords, &mut SampleBuffers::default(), &mut out);
        out
    }

    /// [`QuadBezier::sample`] into `out` (cleared first), with scratch space
    /// that the caller keeps across calls so that the hot loop of the cut
    /// search never allocates. The points are bit for bit those of `sample`.
    fn sample_into(&self, n_chords: usize, bufs: &mut SampleBuffers, out: &mut Vec<Point>) {
        self.arc_length_params_into(n_chords, &mut bufs.cumulative, &mut bufs.params);
        out.clear();
        out.extend(bufs.params.iter().map(|&t| self.eval(t)));
    }

    /// The parameters of [`QuadBezier::sample`]: 0, 1 and `n - 1` between.
    #[cfg(test)]
    fn arc_length_params(&self, n_chords: usize) -> Vec<f64> {
        let mut out = Vec::new();
        self.arc_length_params_into(n_chords, &mut Vec::new(), &mut out);
        out
    }

    /// Chords in the table that [`QuadBezier::arc_length_params_into`]
    /// inverts the arc length through, for `n` output chords.
    ///
    /// Interpolating linearly in a table of `m` equal parameter steps places
    /// a sample at most `h^2 / 8 * max |d|B'|/dt| <= |B''| / (8 m^2)` off in
    /// arc length, so the arc between two samples is off by at most
    /// `|B''| / (4 m^2)`, or `n |B''| / (4 m^2 L)` of the `L / n` it should
    /// span. The table is the smallest that keeps this below
    /// [`TABLE_EVENNESS`] (with the chord for `L`, which is shorter), and
    /// never finer than `4n + 16`: that handles a near-cusp, where the
    /// bound is loose and the table's own chords fall short of the arc, to a
    /// few percent, which is all "about the spacing" asks for. A gentle turn
    /// needs about `n` entries; a sharp one gets the full table.
    fn table_size(&self, n: usize) -> usize {
        let full = 4 * n + 16;
        let chord = (self.p2 - self.p0).norm();
        let need = (n as f64 * self.second_derivative().norm() / (4.0 * TABLE_EVENNESS * chord)).sqrt();
        if need.is_finite() && chord > 0.0 {
            // One more than the whole part: at least the bound, without a
            // call to `ceil`.
            (need as usize + 1).clamp(n, full)
        } else {
            full
        }
    }

    /// The parameters of [`QuadBezier::sample`] into `out`, using
    /// `cumulative` as scratch (both cleared first).
    fn arc_length_params_into(&self, n_chords: usize, cumulative: &mut Vec<f64>, out: &mut Vec<f64>) {
        let n = n_chords.max(1);
        let m = self.table_size(n);
        cumulative.clear();
        cumulative.reserve(m + 1);
        cumulative.push(0.0);
        let mut prev = self.p0;
        let mut total = 0.0;
        for i in 1..=m {
            let p = self.eval(i as f64 / m as f64);
            total += (p - prev).norm();
            cumulative.push(total);
            prev = p;
        }
        out.clear();
        out.reserve(n + 1);
        out.push(0.0);
        let mut j = 0;
        for k in 1..n {
            let target = total * k as f64 / n as f64;
            while j + 1 < m && cumulative[j + 1] < target {
                j += 1;
            }
            let span = cumulative[j + 1] - cumulative[j];
            let frac = if span > 0.0 { (target - cumulative[j]) / span } else { 0.0 };
            out.push((j as f64 + frac) / m as f64);
        }
        out.push(1.0);
    }
}

/// The largest relative error in the arc between consecutive samples that
/// the arc-length table's interpolation may add (see
/// [`QuadBezier::table_size`]).
const TABLE_EVENNESS: f64 = 1e-3;

/// Reusable scratch space for [`QuadBezier::sample_into`].
#[derive(Debug, Default)]
struct SampleBuffers {
    cumulative: Vec<f64>,
    params: Vec<f64>,
}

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
/// The returned polyline passes [`crate::verify::verify_polyline`] whenever the
/// raw path does. See the module docs for how each cut is chosen. Cost: one
/// [`Scene::near`] query and a triangle test per nearby obstacle for every
/// turn; a turn whose largest control triangle touches no inflated obstacle
/// is done then. The others search among the obstacles that touch it
/// (usually one or two): a few to a few dozen candidate cuts (about 45 at
/// worst), each a triangle test per such obstacle and, where one touches the
/// candidate, the exact curve check and a chord check against it.
pub fn smooth(scene: &Scene, waypoints: &[Point], params: &SmoothParams) -> SmoothedPath {
    let raw = RawPath::new(waypoints);
    let mut scratch = Scratch::default();
    let mut turns = TurnsBuilder::with_capacity(raw.n_turns());
    for k in 0..raw.n_turns() {
        let turn = raw.turn(k, params.radius());
        let cut = solve_turn(scene, &turn, params.spacing(), &mut scratch);
        turns.push(&raw, k, &turn, cut, params.radius());
    }
    raw.finish(turns, params.spacing(), params.sample_lines, &mut scratch.candidate.bufs)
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

/// [`resmooth`], with whether each turn was reused.
fn resmooth_reusing(
    scene: &Scene,
    waypoints: &[Point],
    params: &SmoothParams,
    previous: &SmoothedPath,
    previous_waypoints: &[Point],
) -> (SmoothedPath, Vec<bool>) {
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
        let cut = kept.unwrap_or_else(|| solve_turn(scene, &turn, spacing, &mut scratch));
        reused.push(kept.is_some());
        turns.push(&raw, k, &turn, cut, radius);
    }
    (raw.finish(turns, spacing, params.sample_lines, &mut scratch.candidate.bufs), reused)
}

/// A raw path with repeated consecutive waypoints merged (they have no leg
/// between them, hence no turn), and its legs.
struct RawPath {
    /// Input index and position of each kept waypoint.
    pts: Vec<(usize, Point)>,
    legs: Vec<Leg>,
}

impl RawPath {
    fn new(waypoints: &[Point]) -> RawPath {
        let mut pts: Vec<(usize, Point)> = Vec::with_capacity(waypoints.len());
        for (i, p) in waypoints.iter().enumerate() {
            if pts.last().is_none_or(|(_, q)| q != p) {
                pts.push((i, *p));
            }
        }
        let legs = pts.windows(2).map(|w| Leg::new(w[0].1, w[1].1)).collect();
        RawPath { pts, legs }
    }

    fn n_turns(&self) -> usize {
        self.pts.len().saturating_sub(2)
    }

    /// Turn `k`, at waypoint `pts[k + 1]`.
    fn turn(&self, k: usize, radius: Option<f64>) -> Turn {
        let n = self.pts.len();
        let i = k + 1;
        let (inc, out) = (self.legs[i - 1], self.legs[i]);
        // Start and goal are not turns, so the first and last legs belong
        // wholly to their one turn; an interior leg is shared by two turns and
        // each may take half, so curves never overlap.
        let limit_in = if i == 1 { inc.len } else { 0.5 * inc.len };
        let limit_out = if i == n - 2 { out.len } else { 0.5 * out.len };
        let turn_rad = cross(&inc.dir, &out.dir).abs().atan2(inc.dir.dot(&out.dir));
        Turn {
            inc,
            out,
            max_cut: limit_in.min(limit_out),
            turn_rad,
            required_cut: radius.map(|r| required_cut_m(r, turn_rad)),
        }
    }

    /// The exact bits of turn `k`'s waypoint and its two neighbours, which
    /// fix its legs.
    fn corner_key(&self, k: usize) -> [u64; 6] {
        let (a, b, c) = (self.pts[k].1, self.pts[k + 1].1, self.pts[k + 2].1);
        [a.x, a.y, b.x, b.y, c.x, c.y].map(f64::to_bits)
    }

    /// The pieces and the sampled polyline of the path with these turns.
    fn finish(
        &self,
        turns: TurnsBuilder,
        spacing: f64,
        sample_lines: bool,
        bufs: &mut SampleBuffers,
    ) -> SmoothedPath {
        let TurnsBuilder { reports: turns, curves } = turns;
        let n = self.pts.len();
        if n < 2 {
            let polyline = self.pts.iter().map(|(_, p)| *p).collect();
            return SmoothedPath {
                pieces: Vec::new(),
                polyline,
                turns: Vec::new(),
                min_radius_violations: Vec::new(),
            };
        }
        let mut pieces = Vec::with_capacity(2 * n);
        let mut cursor = self.pts[0].1;
        for (i, curve) in curves.iter().enumerate() {
            match curve {
                Some(c) => {
                    push_line(&mut pieces, cursor, c.p0);
                    pieces.push(PathPiece::Curve(*c));
                    cursor = c.p2;
                }
                None => {
                    let corner = self.pts[i + 1].1;
                    push_line(&mut pieces, cursor, corner);
                    cursor = corner;
                }
            }
        }
        push_line(&mut pieces, cursor, self.pts[n - 1].1);

        let mut polyline = vec![self.pts[0].1];
        let mut points = Vec::new();
        let push = |p: Point, polyline: &mut Vec<Point>| {
            if polyline.last() != Some(&p) {
                polyline.push(p);
            }
        };
        for piece in &pieces {
            match piece {
                PathPiece::Line { from, to } => {
                    if sample_lines {
                        let d = to - from;
                        let n = chord_count(d.norm(), spacing);
                        for k in 1..n {
                            push(from + d * (k as f64 / n as f64), &mut polyline);
                        }
                    }
                    push(*to, &mut polyline);
                }
                PathPiece::Curve(c) => {
                    c.sample_into(curve_chords(c, spacing), bufs, &mut points);
                    for p in &points {
                        push(*p, &mut polyline);
                    }
                }
            }
        }

        let min_radius_violations =
            turns.iter().filter(|t| !t.meets_min_radius).map(|t| t.waypoint_idx).collect();
        SmoothedPath { pieces, polyline, turns, min_radius_violations }
    }
}

/// One turn of a raw path: its legs and what they allow.
#[derive(Debug, Clone, Copy)]
struct Turn {
    inc: Leg,
    out: Leg,
    /// The largest cut the legs allow.
    max_cut: f64,
    turn_rad: f64,
    required_cut: Option<f64>,
}

impl Turn {
    fn curve(&self, cut: f64) -> QuadBezier {
        turn_curve(&self.inc, &self.out, cut)
    }
}

/// The reports and curves of the turns, in path order.
struct TurnsBuilder {
    reports: Vec<TurnReport>,
    curves: Vec<Option<QuadBezier>>,
}

impl TurnsBuilder {
    fn with_capacity(n: usize) -> TurnsBuilder {
        TurnsBuilder { reports: Vec::with_capacity(n), curves: Vec::with_capacity(n) }
    }

    /// Records turn `k` of `raw` flown with `cut` (0 keeps the corner).
    fn push(&mut self, raw: &RawPath, k: usize, turn: &Turn, cut: f64, radius: Option<f64>) {
        let curve = (cut > 0.0).then(|| turn.curve(cut));
        let min_radius_m = match curve {
            Some(c) => c.min_radius_m(),
            None if turn.turn_rad == 0.0 => f64::INFINITY,
            None => 0.0,
        };
        let meets_min_radius = radius.is_none_or(|r| min_radius_m >= r * (1.0 - RADIUS_REL_TOL));
        self.reports.push(TurnReport {
            waypoint_idx: raw.pts[k + 1].0,
            cut_m: cut,
            max_cut_m: turn.max_cut,
            required_cut_m: turn.required_cut,
            turn_rad: turn.turn_rad,
            min_radius_m,
            meets_min_radius,
        });
        self.curves.push(curve);
    }
}

fn push_line(pieces: &mut Vec<PathPiece>, from: Point, to: Point) {
    if from != to {
        pieces.push(PathPiece::Line { from, to });
    }
}

/// The cut at which a symmetric turn of angle `turn_rad` reaches radius `r`:
/// the inverse of `R_min = c cos^2(phi/2) / sin(phi/2)`. Grows without bound
/// toward a reversal (no cut makes a U-turn on the spot gentle).
pub fn required_cut_m(r: f64, turn_rad: f64) -> f64 {
    let half = 0.5 * turn_rad;
    let cos = half.cos();
    if cos <= 0.0 {
        return f64::INFINITY;
    }
    r * half.sin() / (cos * cos)
}

/// A raw leg: where it starts, its displacement, length and direction.
#[derive(Debug, Clone, Copy)]
struct Leg {
    from: Point,
    d: Vector,
    len: f64,
    dir: Vector,
}

impl Leg {
    fn new(from: Point, to: Point) -> Leg {
        let d = to - from;
        let len = d.norm();
        Leg { from, d, len, dir: d / len }
    }

    /// The point at distance `s` from the start. Computed as a fraction of
    /// `d` so that `s = len` gives the end and `s = len / 2` reached from
    /// either side gives the same point, exactly.
    fn at(&self, s: f64) -> Point {
        self.from + self.d * (s / self.len)
    }
}

/// The symmetric turn curve at the waypoint joining `inc` and `out`.
fn turn_curve(inc: &Leg, out: &Leg, cut: f64) -> QuadBezier {
    QuadBezier { p0: inc.at(inc.len - cut), p1: out.from, p2: out.at(cut) }
}

fn curve_chords(c: &QuadBezier, spacing: f64) -> usize {
    // The arc lies between the chord and the control polygon in length; when
    // both give the same count (most short curves), the quadrature that
    // would pin it down is not needed. The slack covers its tolerance.
    let chord = (c.p2 - c.p0).norm();
    let polygon = (c.p1 - c.p0).norm() + (c.p2 - c.p1).norm();
    let slack = 1e-9 * polygon;
    let fewest = chord_count(chord - slack, spacing);
    if fewest == chord_count(polygon + slack, spacing) {
        return fewest.max(2);
    }
    chord_count(c.arc_length_m(), spacing).max(2)
}

fn chord_count(len: f64, spacing: f64) -> usize {
    let n = (len / spacing).ceil();
    if n.is_finite() && n >= 1.0 {
        (n as usize).min(MAX_CHORDS_PER_PIECE)
    } else {
        1
    }
}

/// What one candidate check found.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Verdict {
    /// Whether the candidate's curve and chords are clear: the only thing
    /// the search decides by.
    clear: bool,
    /// When the chords decided, how far the nearest chord stays from the
    /// clearance limit (positive) or how far the deepest passes it
    /// (negative), in the ellipse's implicit function: a hint where the limit
    /// lies, used only to place the next candidate. `None` when unknown.
    margin: Option<f64>,
}

/// [`search_cut_guided`] with verdicts only, no margins: plain halving and
/// bisection.
#[cfg(test)]
fn search_cut(max_cut: f64, required_cut: Option<f64>, mut clear: impl FnMut(f64) -> bool) -> f64 {
    search_cut_guided(max_cut, required_cut, 0.0, |c| Verdict { clear: clear(c), margin: None })
}

/// Extra steps the guided search may take over plain bisection (ITP's `n0`).
const ITP_EXTRA_STEPS: i32 = 1;

/// ITP's truncation factor, relative to the starting bracket: how far past
/// the regula falsi point a step leans toward the bisection point.
const ITP_KAPPA1: f64 = 0.1;

/// Finds the cut for one turn: the largest cut `check` calls clear, searched
/// from `max_cut` by halving and then by closing the bracket between the
/// largest clear and the smallest colliding cut, or 0 (keep the corner) when
/// no halving down to `2^-MAX_HALVINGS` of `max_cut` is clear. Clearance
/// need not be monotone: the result is always a cut `check` called clear (or
/// 0); the margins only guide where to look. When a radius is requested and
/// the search lands below `required_cut`, the required cut itself is tried
/// before giving up on the radius.
///
/// The bracket is closed by ITP (Oliveira and Takahashi, 2020): each step
/// goes to the regula falsi point of the two margins, truncated and
/// projected so that the bracket never shrinks slower than bisection allows
/// (at most [`ITP_EXTRA_STEPS`] more steps than bisection in the worst
/// case); with the chords' margins, close to linear in the cut, it typically
/// closes in a few steps. Without margins every step is a bisection. It
/// stops when the bracket is no wider than `2^-BISECTION_STEPS` of its start
/// or than `min_tol`.
fn search_cut_guided(
    max_cut: f64,
    required_cut: Option<f64>,
    min_tol: f64,
    mut check: impl FnMut(f64) -> Verdict,
) -> f64 {
    if max_cut.is_nan() || max_cut <= 0.0 {
        return 0.0;
    }
    let first = check(max_cut);
    if first.clear {
        return max_cut;
    }
    let (mut hi, mut f_hi) = (max_cut, first.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
    let (mut lo, mut f_lo) = (0.0, None);
    for _ in 0..MAX_HALVINGS {
        let c = 0.5 * hi;
        let v = check(c);
        if v.clear {
            (lo, f_lo) = (c, v.margin.map(|m| m.max(f64::MIN_POSITIVE)));
            break;
        }
        (hi, f_hi) = (c, v.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
    }
    if lo > 0.0 {
        let width0 = hi - lo;
        let tol = (width0 * 0.5f64.powi(BISECTION_STEPS as i32)).max(min_tol);
        let eps = 0.5 * tol;
        let n_max = (width0 / tol).log2().ceil().max(0.0) as i32 + ITP_EXTRA_STEPS;
        let kappa1 = ITP_KAPPA1 / width0;
        for j in 0..n_max {
            let width = hi - lo;
            if width <= tol {
                break;
            }
            let mid = 0.5 * (lo + hi);
            let mut x = mid;
            if let (Some(a), Some(b)) = (f_lo, f_hi) {
                if a.is_finite() && b.is_finite() {
                    let falsi = (hi * a - lo * b) / (a - b);
                    let sigma = if mid >= falsi { 1.0 } else { -1.0 };
                    let delta = kappa1 * width * width;
                    let truncated = if delta <= (mid - falsi).abs() { falsi + sigma * delta } else { mid };
                    let r = (eps * 2f64.powi(n_max - j) - 0.5 * width).max(0.0);
                    x = if (truncated - mid).abs() <= r { truncated } else { mid - sigma * r };
                }
            }
            if !(x > lo && x < hi) {
                x = mid;
            }
            // The verdict decides the side; a margin that disagrees with it
            // (zero at the limit itself, or off by rounding) is clamped.
            let v = check(x);
            if v.clear {
                (lo, f_lo) = (x, v.margin.map(|m| m.max(f64::MIN_POSITIVE)));
            } else {
                (hi, f_hi) = (x, v.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
            }
        }
    }
    match required_cut {
        Some(req) if lo < req && req < max_cut && check(req).clear => req,
        _ => lo,
    }
}

/// Whether the curve stays outside every inflated ellipse (touching allowed),
/// against the whole scene: the reference for [`curve_is_clear_among`].
#[cfg(test)]
fn curve_is_clear(scene: &Scene, curve: &QuadBezier) -> bool {
    let ellipses = scene.inflated();
    let mut stack = vec![(*curve, 0u32)];
    let mut nodes = 0usize;
    while let Some((c, depth)) = stack.pop() {
        nodes += 1;
        if nodes > MAX_SUBDIVISION_NODES {
            return false;
        }
        let (lo, hi) = triangle_box(&c);
        let centre = Point::from((lo.coords + hi.coords) * 0.5);
        let radius = 0.5 * (hi - lo).norm();
        let mut blocked = false;
        for idx in scene.near(&centre, radius) {
            let e = &ellipses[idx];
            // The piece's end points lie on the curve: inside means a real
            // collision, and no amount of subdividing will clear it.
            if e.contains(&c.p0) || e.contains(&c.p2) {
                return false;
            }
            blocked = blocked || !triangle_is_clear(e, &c.p0, &c.p1, &c.p2);
        }
        if blocked {
            if depth >= MAX_SUBDIVISION_DEPTH {
                return false;
            }
            let (left, right) = c.split(0.5);
            stack.push((right, depth + 1));
            stack.push((left, depth + 1));
        }
    }
    true
}

fn triangle_box(c: &QuadBezier) -> (Point, Point) {
    let lo = Point::new(c.p0.x.min(c.p1.x).min(c.p2.x), c.p0.y.min(c.p1.y).min(c.p2.y));
    let hi = Point::new(c.p0.x.max(c.p1.x).max(c.p2.x), c.p0.y.max(c.p1.y).max(c.p2.y));
    (lo, hi)
}

/// Whether the closed triangle `a b c` misses the open interior of `e`.
fn triangle_is_clear(e: &Ellipse, a: &Point, b: &Point, c: &Point) -> bool {
    if e.segment_enters(a, b) || e.segment_enters(b, c) || e.segment_enters(c, a) {
        return false;
    }
    // The edges miss the ellipse, so it is either wholly inside the triangle
    // or wholly outside; its centre tells which. The test is strict: a centre
    // on an edge would mean that edge enters, and a degenerate (flat)
    // triangle has no inside at all.
    !strictly_inside_triangle(&e.center, a, b, c)
}

fn strictly_inside_triangle(p: &Point, a: &Point, b: &Point, c: &Point) -> bool {
    let d1 = cross(&(b - a), &(p - a));
    let d2 = cross(&(c - b), &(p - b));
    let d3 = cross(&(a - c), &(p - c));
    (d1 > 0.0 && d2 > 0.0 && d3 > 0.0) || (d1 < 0.0 && d2 < 0.0 && d3 < 0.0)
}

/// The chords of a sampled curve cut inside it, toward the obstacle a raw
/// path usually wraps, so they are checked on their own. Against the whole
/// scene: the reference for [`CandidateCheck::is_clear`].
#[cfg(test)]
fn chords_are_clear(scene: &Scene, points: &[Point]) -> bool {
    points.windows(2).all(|w| scene.is_clear(&w[0], &w[1]))
}

/// Whether the closed triangle `a b c` meets the open interior of `e`: an
/// edge enters it, a corner is inside, or (the edges missing it) it lies
/// wholly inside, which its centre decides. The centre test is closed, so a
/// flat triangle keeps whatever lies on its line; erring that way only ever
/// keeps an obstacle that needs no keeping.
fn triangle_touches(e: &Ellipse, a: &Point, b: &Point, c: &Point) -> bool {
    e.contains(a)
        || e.contains(b)
        || e.contains(c)
        || e.segment_enters(a, b)
        || e.segment_enters(b, c)
        || e.segment_enters(c, a)
        || {
            let p = &e.center;
            let d1 = cross(&(b - a), &(p - a));
            let d2 = cross(&(c - b), &(p - b));
            let d3 = cross(&(a - c), &(p - c));
            (d1 >= 0.0 && d2 >= 0.0 && d3 >= 0.0) || (d1 <= 0.0 && d2 <= 0.0 && d3 <= 0.0)
        }
}

/// The cut for one turn: [`search_cut_guided`] over the candidates the turn's
/// legs allow, each checked against only the inflated obstacles that can touch
/// the control triangle of the largest cut.
///
/// Every candidate curve, every piece its check subdivides it into and every
/// chord sampled from it lies in its own control triangle, which lies in that
/// largest triangle (its end control points are nearer the waypoint on the
/// same legs). An obstacle that stays [`HULL_MARGIN_REL`]-far from the
/// largest triangle therefore cannot block any of them, in the scene-wide
/// tests or here: checking only the others gives the very answers a check
/// against the whole scene gives, at the cost of a few direct ellipse tests.
/// With none near, the largest cut is clear and the search would take it at
/// its first call.
fn solve_turn(scene: &Scene, turn: &Turn, spacing: f64, scratch: &mut Scratch) -> f64 {
    if turn.max_cut.is_nan() || turn.max_cut <= 0.0 {
        return 0.0;
    }
    let Scratch { nearby, candidate } = scratch;
    collect_nearby(scene, &turn.curve(turn.max_cut), nearby);
    if nearby.is_empty() {
        return turn.max_cut;
    }
    search_cut_guided(turn.max_cut, turn.required_cut, CUT_TOL_SPACINGS * spacing, |c| {
        candidate.check(&turn.curve(c), spacing, nearby)
    })
}

/// The cut search stops once the remaining bracket is narrower than this
/// many sample spacings: moving the curve's ends by less changes nothing the
/// sampled polyline can show.
const CUT_TOL_SPACINGS: f64 = 1.0 / 1024.0;

/// Margin, relative to the largest coordinate of a turn's triangle, within
/// which an obstacle counts as touching it. Rounding moves the points of a
/// candidate (its subdivided pieces, its sample points) off the exact
/// triangle by some 1e-15 of their coordinates: a margin six orders above
/// that keeps every obstacle that any check could see, and costs nothing
/// else (a kept obstacle is only tested exactly).
const HULL_MARGIN_REL: f64 = 1e-9;

/// Scratch space reused across the turns of one smoothing.
#[derive(Debug, Default)]
struct Scratch {
    /// The obstacles near the current turn's largest triangle.
    nearby: Vec<Nearby>,
    candidate: CandidateCheck,
}

impl Scratch {
    /// Whether `curve` and its chords at `spacing` are clear in `scene`, by
    /// the same tests as a candidate of the cut search.
    fn curve_is_clear(&mut self, scene: &Scene, curve: &QuadBezier, spacing: f64) -> bool {
        collect_nearby(scene, curve, &mut self.nearby);
        self.nearby.is_empty() || self.candidate.check(curve, spacing, &self.nearby).clear
    }
}

/// An inflated obstacle near a turn, prepared for direct tests.
#[derive(Debug, Clone, Copy)]
struct Nearby {
    /// The inflated ellipse, tested exactly as [`Scene::is_clear`] and the
    /// curve check test it.
    e: Ellipse,
    /// `e.bounding_box()`, exactly as the scene's reject test uses it.
    lo: Point,
    hi: Point,
    /// `e` scaled to contain every point within the turn's margin of it,
    /// for the conservative "may touch" tests, and its bounding box.
    grown: Ellipse,
    grown_lo: Point,
    grown_hi: Point,
}

impl Nearby {
    fn new(e: &Ellipse, margin: f64) -> Nearby {
        // A convex shape scaled about an inner point by 1 + s contains every
        // point within s times its inradius (here min(a, b)) of it.
        let grown = e.grown(margin / e.a.min(e.b));
        let (lo, hi) = e.bounding_box();
        let (grown_lo, grown_hi) = grown.bounding_box();
        Nearby { e: *e, lo, hi, grown, grown_lo, grown_hi }
    }

    /// Whether the closed triangle of `c` may touch the obstacle: false only
    /// when it stays at least the margin away.
    fn may_touch(&self, c: &QuadBezier) -> bool {
        let (lo, hi) = triangle_box(c);
        boxes_overlap(lo, hi, self.grown_lo, self.grown_hi)
            && triangle_touches(&self.grown, &c.p0, &c.p1, &c.p2)
    }

    /// Whether the segment `p`-`q` is blocked by this obstacle under the
    /// planner's clearance policy, exactly as in [`Scene::is_clear`] (an
    /// entry deeper than [`CLEAR_DEPTH_REL`]), with its margin: the
    /// segment's smallest implicit value less that limit. `None` when the
    /// scene's box reject skips it (then it is not blocked either).
    fn segment_check(&self, p: &Point, q: &Point) -> Option<(bool, f64)> {
        let (seg_lo, seg_hi) =
            (Point::new(p.x.min(q.x), p.y.min(q.y)), Point::new(p.x.max(q.x), p.y.max(q.y)));
        if seg_hi.x < self.lo.x || seg_lo.x > self.hi.x || seg_hi.y < self.lo.y || seg_lo.y > self.hi.y {
            return None;
        }
        let depth = self.e.segment_min_implicit(p, q);
        let blocked =
            matches!(self.e.segment_hit(p, q), SegmentHit::Enters { .. }) && depth < 1.0 - CLEAR_DEPTH_REL;
        Some((blocked, depth - (1.0 - CLEAR_DEPTH_REL)))
    }
}

/// Collects into `out` the inflated obstacles that may touch the closed
/// control triangle of `hull`: a [`Scene::near`] query over its box, then a
/// box and an exact triangle test against each ellipse grown by the margin.
/// A triangle with a non-finite corner keeps every obstacle.
fn collect_nearby(scene: &Scene, hull: &QuadBezier, out: &mut Vec<Nearby>) {
    out.clear();
    let ellipses = scene.inflated();
    let (lo, hi) = triangle_box(hull);
    let corners = [lo.x, lo.y, hi.x, hi.y];
    if !corners.iter().all(|v| v.is_finite()) {
        out.extend(ellipses.iter().map(|e| Nearby::new(e, 0.0)));
        return;
    }
    let scale = corners.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let margin = HULL_MARGIN_REL * (1.0 + scale);
    let centre = Point::from((lo.coords + hi.coords) * 0.5);
    let radius = 0.5 * (hi.x - lo.x).max(hi.y - lo.y) + margin;
    for idx in scene.near(&centre, radius) {
        let near = Nearby::new(&ellipses[idx], margin);
        if near.may_touch(hull) {
            out.push(near);
        }
    }
}

/// The checks of one candidate cut, with scratch space kept across calls.
#[derive(Debug, Default)]
struct CandidateCheck {
    /// The nearby obstacles that may touch the candidate's own triangle.
    touching: Vec<Nearby>,
    stack: Vec<(QuadBezier, u32)>,
    points: Vec<Point>,
    bufs: SampleBuffers,
}

impl CandidateCheck {
    /// Whether the curve is clear (exactly, by subdivision) and so is every
    /// chord of its sampling at `spacing`, given every obstacle that may touch
    /// its control triangle among `nearby`; with the chords' margin.
    fn check(&mut self, curve: &QuadBezier, spacing: f64, nearby: &[Nearby]) -> Verdict {
        self.touching.clear();
        self.touching.extend(nearby.iter().filter(|n| n.may_touch(curve)));
        if self.touching.is_empty() {
            return Verdict { clear: true, margin: None };
        }
        let n_chords = curve_chords(curve, spacing);
        let curve_first = n_chords > CHORDS_FIRST_MAX;
        if curve_first && !curve_is_clear_among(&self.touching, curve, &mut self.stack) {
            return Verdict { clear: false, margin: None };
        }
        curve.sample_into(n_chords, &mut self.bufs, &mut self.points);
        let mut clear = true;
        let mut margin: Option<f64> = None;
        for w in self.points.windows(2) {
            for near in &self.touching {
                if let Some((blocked, m)) = near.segment_check(&w[0], &w[1]) {
                    clear &= !blocked;
                    margin = Some(margin.map_or(m, |x| x.min(m)));
                }
            }
        }
        if !clear || curve_first {
            return Verdict { clear, margin };
        }
        if curve_is_clear_among(&self.touching, curve, &mut self.stack) {
            Verdict { clear, margin }
        } else {
            Verdict { clear: false, margin: None }
        }
    }
}

/// Above this many chords a candidate's curve is checked before its chords
/// are sampled. Both must pass, so the order changes only the cost: the
/// chords bind first near the limit (they cut inside the curve, toward the
/// obstacle), so checking them first saves the curve check there, but a
/// long curve that swings through an obstacle fails its curve check in a
/// few subdivisions, far cheaper than sampling it.
const CHORDS_FIRST_MAX: usize = 16;

/// Whether the curve stays outside every ellipse of `obstacles` (touching
/// allowed). Sufficient, never sampled: see the module docs. A piece is
/// tested against an obstacle whose grown box its box overlaps, which
/// includes every obstacle it can touch.
fn curve_is_clear_among(
    obstacles: &[Nearby],
    curve: &QuadBezier,
    stack: &mut Vec<(QuadBezier, u32)>,
) -> bool {
    stack.clear();
    // Depth first, left to right: a blocked piece's left half is examined at
    // once and only its right half waits on the stack.
    let mut next = Some((*curve, 0u32));
    let mut nodes = 0usize;
    while let Some((c, depth)) = next.take().or_else(|| stack.pop()) {
        nodes += 1;
        if nodes > MAX_SUBDIVISION_NODES {
            return false;
        }
        let (lo, hi) = triangle_box(&c);
        let mut blocked = false;
        for near in obstacles.iter().filter(|n| boxes_overlap(lo, hi, n.grown_lo, n.grown_hi)) {
            let e = &near.e;
            // The piece's end points lie on the curve: inside means a real
            // collision, and no amount of subdividing will clear it.
            if e.contains(&c.p0) || e.contains(&c.p2) {
                return false;
            }
            blocked = blocked || !triangle_is_clear(e, &c.p0, &c.p1, &c.p2);
        }
        if blocked {
            if depth >= MAX_SUBDIVISION_DEPTH {
                return false;
            }
            let (left, right) = c.split(0.5);
            stack.push((right, depth + 1));
            next = Some((left, depth + 1));
        }
    }
    true
}

fn boxes_overlap(lo: Point, hi: Point, other_lo: Point, other_hi: Point) -> bool {
    !(hi.x < other_lo.x || lo.x > other_hi.x || hi.y < other_lo.y || lo.y > other_hi.y)
}

/// Whether a candidate curve and its chords are clear, by the scene-wide
/// tests `smooth` used before the obstacles near a turn were collected: the
/// reference the direct tests must agree with.
#[cfg(test)]
fn reference_is_clear(scene: &Scene, curve: &QuadBezier, spacing: f64) -> bool {
    curve_is_clear(scene, curve) && chords_are_clear(scene, &curve.sample(curve_chords(curve, spacing)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::verify::verify_polyline;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// A scene from `(x, y, a, b, theta)` obstacles (real, uninflated).
    fn scene(bounds: [f64; 4], margin: f64, obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
        crate::scene::test_scene_in(bounds, margin, obstacles)
    }

    /// Independent of the triangle test: whether any of `n + 1` evenly spaced
    /// points of the curve lies inside an inflated ellipse by more than
    /// rounding.
    fn dense_sampling_collides(scene: &Scene, curve: &QuadBezier, n: usize) -> bool {
        (0..=n).any(|i| {
            let p = curve.eval(i as f64 / n as f64);
            scene.inflated().iter().any(|e| e.implicit(&p) < 1.0 - 1e-9)
        })
    }

    fn symmetric(corner: Point, u: Vector, v: Vector, c: f64) -> QuadBezier {
        QuadBezier { p0: corner - u * c, p1: corner, p2: corner + v * c }
    }

    /// Radius of the circle through three points.
    fn circumradius(a: &Point, b: &Point, c: &Point) -> f64 {
        let (ab, bc, ca) = ((b - a).norm(), (c - b).norm(), (a - c).norm());
        ab * bc * ca / (2.0 * cross(&(b - a), &(c - a)).abs())
    }

    #[test]
    fn right_angle_in_open_space_matches_the_radius_formula() {
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
        let raw = [Point::new(10.0, 10.0), Point::new(110.0, 10.0), Point::new(110.0, 110.0)];
        let out = smooth(&s, &raw, &SmoothParams::default());
        let turn = out.turns[0];
        // Both legs end at the start or goal, so the whole leg is available.
        assert_eq!((turn.waypoint_idx, turn.cut_m, turn.max_cut_m), (1, 100.0, 100.0));
        assert!((turn.turn_rad - FRAC_PI_2).abs() < 1e-15);
        let half = FRAC_PI_2 / 2.0;
        let formula = 100.0 * half.cos().powi(2) / half.sin();
        assert!((turn.min_radius_m - formula).abs() < 1e-9, "{} vs {formula}", turn.min_radius_m);
        assert!((formula - 50.0 * 2f64.sqrt()).abs() < 1e-9);
        // The whole path is one curve from start to goal.
        let [PathPiece::Curve(c)] = out.pieces[..] else { panic!("expected one curve: {:?}", out.pieces) };
        assert_eq!((c.p0, c.p1, c.p2), (raw[0], raw[1], raw[2]));
        // The sampled polyline runs from start to goal about 1 m apart.
        assert_eq!((out.polyline[0], *out.polyline.last().unwrap()), (raw[0], raw[2]));
        let chords: Vec<f64> = out.polyline.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        assert!(
            chords.iter().all(|&d| d > 0.95 && d <= 1.0),
            "{:?}",
            chords.iter().fold((9.0f64, 0.0f64), |m, &d| (m.0.min(d), m.1.max(d)))
        );
        assert!(out.min_radius_violations.is_empty());
        assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
    }

    #[test]
    fn arc_length_known_answers() {
        // B(t) = (2t - t^2, t^2): speed 2 sqrt(2t^2 - 2t + 1), whose integral
        // is 1 + asinh(1) / sqrt 2.
        let quarter =
            QuadBezier { p0: Point::new(0.0, 0.0), p1: Point::new(1.0, 0.0), p2: Point::new(1.0, 1.0) };
        assert!((quarter.arc_length_m() - (1.0 + 1f64.asinh() / 2f64.sqrt())).abs() < 1e-12);
        // A straight curve with p1 off-centre: the length is still the chord.
        let line =
            QuadBezier { p0: Point::new(0.0, 0.0), p1: Point::new(9.0, 0.0), p2: Point::new(10.0, 0.0) };
        assert!((line.arc_length_m() - 10.0).abs() < 1e-9);
        // A near-cusp that a fixed 40-point rule got wrong in the 6th digit;
        // reference by composite Simpson on 2e6 panels.
        let cusp = QuadBezier {
            p0: Point::new(-38.92191838623045, -55.20385159271114),
            p1: Point::new(-64.85147155921828, -94.18114093871014),
            p2: Point::new(0.0, 0.0),
        };
        assert!((cusp.arc_length_m() - 94.752_526_652_279_4).abs() < 1e-8);
        // A sharp turn where a single panel per side once agreed with its
        // halves while 4e-6 short; reference by composite Simpson on 2e6
        // panels.
        let sharp = QuadBezier {
            p0: Point::new(-45.63769698969097, -40.06756021585006),
            p1: Point::new(50.15201606265652, 71.00181200798242),
            p2: Point::new(61.57253824948471, -22.36507473359721),
        };
        assert!((sharp.arc_length_m() - 157.652_974_950_551_5).abs() < 1e-9, "{}", sharp.arc_length_m());
    }

    #[test]
    fn interior_legs_are_shared_half_and_half() {
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
        // A zig-zag: the middle leg (40 m) is shared by two turns.
        let raw =
            [Point::new(0.0, 0.0), Point::new(100.0, 0.0), Point::new(100.0, 40.0), Point::new(190.0, 40.0)];
        let out = smooth(&s, &raw, &SmoothParams::default());
        assert_eq!(out.turns.iter().map(|t| t.cut_m).collect::<Vec<_>>(), vec![20.0, 20.0]);
        // Curve, curve and the two outer lines; the curves meet exactly.
        assert_eq!(out.pieces.len(), 4);
        let (PathPiece::Curve(a), PathPiece::Curve(b)) = (out.pieces[1], out.pieces[2]) else { panic!() };
        assert_eq!(a.p2, b.p0);
        assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn tight_wrap_around_an_obstacle_shrinks_the_cut_until_clear() {
        // Inflated radius 10 (minus a hair so the tangent legs are clear, not
        // merely touching), centred at (50, 50). The raw path runs along
        // y = 40 and x = 60, tangent to it on both legs, turning at (60, 40).
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
        let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 120.0)];
        assert!(raw.windows(2).all(|w| s.is_clear(&w[0], &w[1])));
        let out = smooth(&s, &raw, &SmoothParams::default());
        let turn = out.turns[0];
        assert_eq!(turn.max_cut_m, 60.0);
        // The naive cut swings the curve through the obstacle.
        let naive = symmetric(raw[1], Vector::x(), Vector::y(), turn.max_cut_m);
        assert!(dense_sampling_collides(&s, &naive, 2000));
        // The largest cut whose curve clears the circle, by dense sampling.
        // (Not where the apex touches: the curve bends tighter than the
        // circle, so its closest points lie either side of the apex.)
        let curve_collides =
            |c: f64| dense_sampling_collides(&s, &symmetric(raw[1], Vector::x(), Vector::y(), c), 4000);
        let (mut lo, mut hi) = (1.0, 60.0);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if curve_collides(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        assert!((lo - 10.0045).abs() < 1e-3, "{lo}");
        // The chords of the sampled polyline cut inside the curve, toward the
        // circle, so they bind a little before the curve does; halving and
        // bisection get within a few percent of it.
        assert!(turn.cut_m <= lo && turn.cut_m > 0.95 * lo, "{} vs {lo}", turn.cut_m);
        let fine = smooth(&s, &raw, &SmoothParams { sample_spacing_m: 0.1, ..SmoothParams::default() });
        assert!(fine.turns[0].cut_m <= lo && fine.turns[0].cut_m > turn.cut_m, "{}", fine.turns[0].cut_m);
        let [PathPiece::Line { .. }, PathPiece::Curve(c), PathPiece::Line { .. }] = out.pieces[..] else {
            panic!("{:?}", out.pieces)
        };
        assert!(!dense_sampling_collides(&s, &c, 20000));
        assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
        // Every chord of the output, not just the curve, is strictly clear.
        assert!(out.polyline.windows(2).all(|w| s.is_clear(&w[0], &w[1])));
    }

    #[test]
    fn a_curve_clipping_an_obstacle_between_its_samples_is_caught() {
        // A small obstacle (inflated radius 0.3) on the corner side of the
        // naive curve's apex (45, 55), which the curve enters by 0.05 m. With
        // 11 m spacing the 9 chords straddle the apex and pass 0.3 m inside
        // the curve, clear of it: only the exact curve check sees the hit.
        let n = Vector::new(1.0, -1.0).normalize();
        let c = Point::new(45.0, 55.0) + n * 0.25;
        let s = scene([0.0, 0.0, 200.0, 200.0], 0.1, &[(c.x, c.y, 0.2, 0.2, 0.0)]);
        let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 100.0)];
        let params = SmoothParams { sample_spacing_m: 11.0, ..SmoothParams::default() };
        let naive = symmetric(raw[1], Vector::x(), Vector::y(), 60.0);
        assert!(dense_sampling_collides(&s, &naive, 20000));
        let naive_chords = naive.sample(curve_chords(&naive, params.sample_spacing_m));
        assert_eq!(naive_chords.len(), 10);
        assert!(chords_are_clear(&s, &naive_chords), "the chords alone would accept it");

        let out = smooth(&s, &raw, &params);
        let t = out.turns[0];
        assert!(t.cut_m < 60.0 && t.cut_m > 50.0, "{}", t.cut_m);
        let [PathPiece::Line { .. }, PathPiece::Curve(curve), PathPiece::Line { .. }] = out.pieces[..] else {
            panic!("{:?}", out.pieces)
        };
        assert!(!dense_sampling_collides(&s, &curve, 20000));
        assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
    }

    #[test]
    fn triangle_test_knows_all_three_cases() {
        let (a, b, c) = (Point::new(0.0, 0.0), Point::new(10.0, 0.0), Point::new(0.0, 10.0));
        let at = |x, y, r| Ellipse::new(Point::new(x, y), r, r, 0.0);
        assert!(!triangle_is_clear(&at(2.0, 2.0, 0.5), &a, &b, &c), "wholly inside");
        assert!(!triangle_is_clear(&at(5.0, -0.5, 1.0), &a, &b, &c), "across an edge");
        assert!(triangle_is_clear(&at(8.0, 8.0, 2.0), &a, &b, &c), "outside, beyond the hypotenuse");
        assert!(triangle_is_clear(&at(5.0, -1.0, 1.0), &a, &b, &c), "touching an edge from outside");
        // A flat triangle has no inside: a centre on its line, beyond its
        // ends, is not "inside".
        assert!(triangle_is_clear(&at(20.0, 0.0, 1.0), &a, &b, &Point::new(5.0, 0.0)));
    }

    #[test]
    fn min_turn_radius_is_met_or_reported() {
        let open = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
        let raw = [Point::new(10.0, 10.0), Point::new(110.0, 10.0), Point::new(110.0, 110.0)];
        let with_radius = |r| SmoothParams { min_turn_radius_m: Some(r), ..SmoothParams::default() };

        // R = 50 needs c = 50 sin 45 / cos^2 45 = 70.7 of the 100 available.
        let out = smooth(&open, &raw, &with_radius(50.0));
        let t = out.turns[0];
        assert!((t.required_cut_m.unwrap() - 50.0 * 2f64.sqrt()).abs() < 1e-9);
        assert!(t.meets_min_radius && t.min_radius_m >= 50.0 && out.min_radius_violations.is_empty());

        // R = 100 needs c = 141 > 100: the legs are too short. The largest cut
        // is still used, and the violation is reported.
        let out = smooth(&open, &raw, &with_radius(100.0));
        let t = out.turns[0];
        assert_eq!(t.cut_m, 100.0);
        assert!(!t.meets_min_radius && t.min_radius_m < 100.0);
        assert_eq!(out.min_radius_violations, vec![1]);

        // With an obstacle in the corner the legs would allow R = 20 (c = 28.3
        // of 60) but the clear cut (about 11.7) does not.
        let wrapped = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
        let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 120.0)];
        let out = smooth(&wrapped, &raw, &with_radius(20.0));
        let t = out.turns[0];
        assert!(t.required_cut_m.unwrap() < t.max_cut_m && t.cut_m < t.required_cut_m.unwrap());
        assert!(!t.meets_min_radius);
        assert_eq!(out.min_radius_violations, vec![1]);
        assert_eq!(verify_polyline(&wrapped, &out.polyline), Ok(()));
        // The same turn meets a radius its clear cut can give.
        let out = smooth(&wrapped, &raw, &with_radius(5.0));
        assert!(out.turns[0].meets_min_radius && out.min_radius_violations.is_empty());
    }

    #[test]
    fn cut_search_keeps_the_corner_when_nothing_is_clear() {
        let mut calls = 0;
        let cut = search_cut(50.0, None, |_| {
            calls += 1;
            false
        });
        assert_eq!(cut, 0.0);
        assert_eq!(calls, 1 + MAX_HALVINGS as usize, "the search is bounded");
        assert_eq!(search_cut(0.0, None, |_| true), 0.0);
    }

    #[test]
    fn cut_search_finds_a_threshold_and_tries_the_required_cut() {
        assert_eq!(search_cut(8.0, None, |_| true), 8.0);
        // Clear iff c <= 3: halving finds 2, bisection closes in on 3.
        let cut = search_cut(8.0, None, |c| c <= 3.0);
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0, "{cut}");
        // Not monotone: clear below 1 and on [5, 6]. Halving stops near 1,
        // but the required 5.5 is tried and taken.
        let clear = |c: f64| c < 1.0 || (5.0..=6.0).contains(&c);
        assert!(search_cut(8.0, None, clear) < 1.0);
        assert_eq!(search_cut(8.0, Some(5.5), clear), 5.5);
        // A required cut beyond the legs is not tried (the legs cannot hold it).
        assert!(search_cut(8.0, Some(9.0), |c| c <= 3.0 || c == 9.0) <= 3.0);
    }

    #[test]
    fn reversal_and_straight_waypoints() {
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
        // A collinear waypoint is a turn of 0: its "curve" is straight.
        let raw = [Point::new(0.0, 0.0), Point::new(50.0, 50.0), Point::new(100.0, 100.0)];
        let out = smooth(&s, &raw, &SmoothParams { min_turn_radius_m: Some(1e3), ..SmoothParams::default() });
        assert!(out.turns[0].turn_rad.abs() < 1e-15 && out.turns[0].meets_min_radius);
        // A U-turn on the spot cannot be made gentle: reported, radius 0.
        let raw = [Point::new(0.0, 0.0), Point::new(50.0, 0.0), Point::new(0.0, 0.0)];
        let out = smooth(&s, &raw, &SmoothParams { min_turn_radius_m: Some(1.0), ..SmoothParams::default() });
        assert_eq!(out.turns[0].turn_rad, PI);
        assert_eq!(out.turns[0].min_radius_m, 0.0);
        assert_eq!(out.min_radius_violations, vec![1]);
        assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
    }

    #[test]
    fn repeated_and_degenerate_inputs() {
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
        let p = SmoothParams::default();
        assert!(smooth(&s, &[], &p).polyline.is_empty());
        assert_eq!(smooth(&s, &[Point::new(1.0, 1.0)], &p).polyline, vec![Point::new(1.0, 1.0)]);
        let raw =
            [Point::new(0.0, 0.0), Point::new(10.0, 0.0), Point::new(10.0, 0.0), Point::new(10.0, 10.0)];
        let out = smooth(&s, &raw, &p);
        assert_eq!(out.turns.len(), 1);
        assert_eq!(out.turns[0].waypoint_idx, 1);
        assert_eq!(*out.polyline.last().unwrap(), raw[3]);
        assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn params_validate_and_fall_back() {
        assert_eq!(SmoothParams::default().validate(), Ok(()));
        let bad = SmoothParams { sample_spacing_m: 0.0, ..SmoothParams::default() };
        assert_eq!(bad.validate(), Err(SmoothParamsError::BadSpacing(0.0)));
        assert_eq!(bad.spacing(), DEFAULT_SAMPLE_SPACING_M);
        let bad = SmoothParams { min_turn_radius_m: Some(-1.0), ..SmoothParams::default() };
        assert_eq!(bad.validate(), Err(SmoothParamsError::BadRadius(-1.0)));
        assert_eq!(bad.radius(), None);
        assert!(SmoothParams { min_turn_radius_m: Some(f64::NAN), ..SmoothParams::default() }
            .validate()
            .is_err());
    }

    proptest! {
        #[test]
        fn symmetric_min_radius_matches_the_formula(phi in 0.01..PI - 0.01, c in 0.1..100.0f64, heading in -PI..PI) {
            let u = Vector::new(heading.cos(), heading.sin());
            let v = Vector::new((heading + phi).cos(), (heading + phi).sin());
            let curve = symmetric(Point::new(3.0, -7.0), u, v, c);
            let formula = c * (phi / 2.0).cos().powi(2) / (phi / 2.0).sin();
            prop_assert!((curve.min_radius_m() - formula).abs() <= 1e-9 * formula);
            prop_assert!((required_cut_m(formula, phi) - c).abs() <= 1e-9 * c);
        }

        #[test]
        fn min_radius_matches_circumradius_sampling(
            p in prop::array::uniform6(-100.0..100.0f64),
        ) {
            let curve = QuadBezier { p0: Point::new(p[0], p[1]), p1: Point::new(p[2], p[3]), p2: Point::new(p[4], p[5]) };
            let (a, b) = (curve.p1 - curve.p0, curve.p2 - curve.p1);
            prop_assume!(cross(&a, &b).abs() > 0.05 * a.norm() * b.norm() && a.norm() > 1.0 && b.norm() > 1.0);
            let exact = curve.min_radius_m();
            // No point of the curve is tighter: circles through three nearby
            // points (the polynomial extends past [0, 1], so they can
            // straddle the ends, where a cusp-like curve is tightest).
            let h = 1e-4;
            let n = 2000;
            let sampled = (0..=n)
                .map(|i| i as f64 / n as f64)
                .map(|t| circumradius(&curve.eval(t - h), &curve.eval(t), &curve.eval(t + h)))
                .fold(f64::INFINITY, f64::min);
            prop_assert!(exact <= sampled * (1.0 + 1e-4), "{} vs {}", exact, sampled);
            // And the minimum is attained: ternary search of the textbook
            // curvature |B'|^3 / |B' x B''|, unimodal in t, finds the same.
            let radius_at = |t: f64| curve.derivative(t).norm().powi(3) / cross(&curve.derivative(t), &curve.second_derivative()).abs();
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..200 {
                let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                if radius_at(m1) <= radius_at(m2) { hi = m2 } else { lo = m1 }
            }
            let t_min = 0.5 * (lo + hi);
            prop_assert!((radius_at(t_min) - exact).abs() <= 1e-9 * exact, "{} vs {}", radius_at(t_min), exact);
            // Where the tightest point is not a near-cusp, three points
            // resolve it and confirm the value independently.
            if exact > 0.05 * (curve.p2 - curve.p0).norm() {
                let r3 = circumradius(&curve.eval(t_min - h), &curve.eval(t_min), &curve.eval(t_min + h));
                prop_assert!((r3 - exact).abs() <= 1e-4 * exact, "{} vs {}", r3, exact);
            }
        }

        #[test]
        fn arc_length_sampling_is_even(p in prop::array::uniform6(-100.0..100.0f64), n in 2usize..200) {
            let curve = QuadBezier { p0: Point::new(p[0], p[1]), p1: Point::new(p[2], p[3]), p2: Point::new(p[4], p[5]) };
            prop_assume!((curve.p2 - curve.p0).norm() > 1.0);
            let pts = curve.sample(n);
            prop_assert_eq!(pts.len(), n + 1);
            prop_assert_eq!((pts[0], pts[n]), (curve.p0, curve.p2));
            let len = curve.arc_length_m();
            // Chords are never longer than the arc, and 4000 of them come
            // close (they fall short most where the curve turns sharply).
            let fine: f64 = (0..4000).map(|i| (curve.eval((i + 1) as f64 / 4000.0) - curve.eval(i as f64 / 4000.0)).norm()).sum();
            prop_assert!(fine <= len * (1.0 + 1e-12) && len - fine <= 1e-4 * len, "{} vs {}", len, fine);
            let params = curve.arc_length_params(n);
            let mut worst = 0.0f64;
            for w in params.windows(2) {
                let arc = curve.arc_length_between(w[0], w[1]);
                worst = worst.max((arc * n as f64 / len - 1.0).abs());
            }
            prop_assert!(worst < 0.05, "arc between samples off by {}", worst);
            // Chords are never longer than their arcs.
            prop_assert!(pts.windows(2).all(|w| (w[1] - w[0]).norm() <= len / n as f64 * 1.05));
        }
    }

    /// Candidate legs for random raw paths: to a random point; past the
    /// tangent point of a random obstacle; or around an obstacle the way a
    /// tangent planner goes, turning where two of its tangents meet. The last
    /// is what makes naive smoothing collide.
    #[derive(Debug, Clone)]
    enum Step {
        To(f64, f64),
        Tangent { obstacle: usize, left: bool, beyond: f64 },
        Wrap { obstacle: usize, left: bool, sweep_rad: f64, beyond_m: f64 },
    }

    fn arb_step() -> impl Strategy<Value = Step> {
        prop_oneof![
            1 => (0.0..300.0f64, 0.0..300.0f64).prop_map(|(x, y)| Step::To(x, y)),
            1 => (0usize..100, any::<bool>(), 1.0..1.5f64)
                .prop_map(|(obstacle, left, beyond)| Step::Tangent { obstacle, left, beyond }),
            3 => (0usize..100, any::<bool>(), 0.2..1.8f64, 1.0..60.0f64)
                .prop_map(|(obstacle, left, sweep_rad, beyond_m)| Step::Wrap { obstacle, left, sweep_rad, beyond_m }),
        ]
    }

    /// The unit tangent of `e`'s boundary at eccentric angle `phi`, in the
    /// direction of increasing `phi`.
    fn boundary_tangent(e: &Ellipse, phi: f64) -> Vector {
        (e.local_to_world(&Vector::new(-e.a * phi.sin(), e.b * phi.cos())) - e.center).normalize()
    }

    /// The next waypoints for one step from `p`, before any clearance check.
    fn step_targets(s: &Scene, p: Point, step: &Step) -> Vec<Point> {
        match *step {
            Step::To(x, y) => vec![Point::new(x, y)],
            Step::Tangent { obstacle, left, beyond } => {
                let e = s.inflated()[obstacle % s.n_obstacles()].grown(1e-6);
                let Some(t) = e.tangent_points(&p) else { return vec![] };
                vec![p + ((if left { t.left } else { t.right }) - p) * beyond]
            }
            Step::Wrap { obstacle, left, sweep_rad, beyond_m } => {
                let e = s.inflated()[obstacle % s.n_obstacles()].grown(1e-6);
                let Some(t) = e.tangent_points(&p) else { return vec![] };
                let t1 = if left { t.left } else { t.right };
                let d1 = (t1 - p).normalize();
                // Keep going round the way the first tangent travels.
                let phi1 = e.eccentric_angle(&t1);
                let sense = if boundary_tangent(&e, phi1).dot(&d1) > 0.0 { 1.0 } else { -1.0 };
                let phi2 = phi1 + sense * sweep_rad;
                let t2 = e.boundary_point(phi2);
                let d2 = boundary_tangent(&e, phi2) * sense;
                let denom = cross(&d1, &d2);
                if denom.abs() < 1e-9 {
                    return vec![];
                }
                let corner = p + d1 * (cross(&(t2 - p), &d2) / denom);
                vec![corner, t2 + d2 * beyond_m]
            }
        }
    }

    /// A raw path whose every leg `scene.is_clear` accepts, built by keeping
    /// only the candidate legs that are clear and stay in the bounds.
    fn clear_zigzag(s: &Scene, start: Point, steps: &[Step]) -> Vec<Point> {
        let mut path = vec![start];
        let b = s.map().bounds;
        for step in steps {
            for q in step_targets(s, *path.last().unwrap(), step) {
                let p = *path.last().unwrap();
                if !(b.contains(&q) && q != p && s.is_clear(&p, &q)) {
                    break;
                }
                path.push(q);
            }
        }
        path
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
        #[test]
        fn smoothed_random_paths_are_clear_and_well_formed(
            obstacles in prop::collection::vec((20.0..280.0f64, 20.0..280.0f64, 1.0..30.0f64, 1.0..30.0f64, -PI..PI), 5..40),
            start in (0.0..300.0f64, 0.0..300.0f64),
            steps in prop::collection::vec(arb_step(), 8..30),
            radius in prop::option::of(0.0..40.0f64),
            spacing in 0.5..4.0f64,
            sample_lines in any::<bool>(),
        ) {
            let s = scene([0.0, 0.0, 300.0, 300.0], 2.0, &obstacles);
            let start = Point::new(start.0, start.1);
            prop_assume!(s.containing(&start).is_none());
            let raw = clear_zigzag(&s, start, &steps);
            prop_assert_eq!(verify_polyline(&s, &raw), Ok(()));
            let params = SmoothParams { min_turn_radius_m: radius, sample_spacing_m: spacing, sample_lines };
            let out = smooth(&s, &raw, &params);

            prop_assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
            prop_assert_eq!(out.polyline[0], raw[0]);
            prop_assert_eq!(*out.polyline.last().unwrap(), *raw.last().unwrap());
            prop_assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
            // Curves are sampled at the spacing; a longer step is a whole
            // straight piece, and only when lines are not sampled.
            for w in out.polyline.windows(2) {
                if (w[1] - w[0]).norm() > spacing * 1.01 {
                    prop_assert!(!sample_lines);
                    let whole_line = out.pieces.iter().any(|piece| {
                        matches!(piece, PathPiece::Line { from, to } if *from == w[0] && *to == w[1])
                    });
                    prop_assert!(whole_line, "a long step {:?} that is no straight piece", w);
                }
            }

            // Pieces join up from start to goal; every curve is clear by an
            // independent dense sampling and keeps within its legs.
            let mut cursor = raw[0];
            for piece in &out.pieces {
                match piece {
                    PathPiece::Line { from, to } => {
                        prop_assert_eq!(*from, cursor);
                        cursor = *to;
                    }
                    PathPiece::Curve(c) => {
                        prop_assert_eq!(c.p0, cursor);
                        prop_assert!(!dense_sampling_collides(&s, c, 2000), "curve {:?} collides", c);
                        cursor = c.p2;
                    }
                }
            }
            prop_assert_eq!(cursor, *raw.last().unwrap());

            prop_assert_eq!(out.turns.len(), raw.len().saturating_sub(2));
            for (k, t) in out.turns.iter().enumerate() {
                prop_assert_eq!(t.waypoint_idx, k + 1);
                prop_assert!(t.cut_m >= 0.0 && t.cut_m <= t.max_cut_m);
                prop_assert_eq!(t.meets_min_radius, !out.min_radius_violations.contains(&t.waypoint_idx));
                match radius {
                    Some(r) if !t.meets_min_radius => prop_assert!(t.min_radius_m < r),
                    Some(r) => prop_assert!(t.min_radius_m >= r * (1.0 - 1e-9)),
                    None => prop_assert!(t.meets_min_radius),
                }
            }
            // Adjacent cuts never overlap on the leg they share.
            for (k, w) in out.turns.windows(2).enumerate() {
                let leg = (raw[k + 2] - raw[k + 1]).norm();
                prop_assert!(w[0].cut_m + w[1].cut_m <= leg);
            }
        }
    }

    #[test]
    fn guided_search_closes_in_faster_than_bisection_and_only_on_verdicts() {
        // Clear iff c <= 3, with a margin that says so: far fewer calls than
        // the 1 + 1 + 12 of halving and bisection, and as close.
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: Some(3.0 - c) }
        });
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0, "{cut}");
        assert!(calls <= 8, "{calls} calls");
        // A curved margin (the chords' depth is not linear in the cut).
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.3, margin: Some(3.3f64.powi(2) - c * c) }
        });
        assert!(cut <= 3.3 && cut > 3.3 - 4.0 / 4096.0 && calls <= 9, "{cut} after {calls} calls");
        // Margins that lie (clear where they say blocked and the reverse)
        // cannot make it return a cut that was not clear, nor run longer
        // than bisection and one step (after the three calls that bracket).
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: Some(c - 3.0 + 1e-3) }
        });
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0 && calls <= 3 + 13, "{cut} after {calls} calls");
        // A tolerance ends the search early, still on a clear cut.
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.5, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: None }
        });
        assert!((2.5..=3.0).contains(&cut) && calls <= 5, "{cut} after {calls} calls");
    }

    #[test]
    fn short_curves_count_chords_without_quadrature_and_agree_with_it() {
        for (p1, p2) in [((3.0, 0.2), (6.0, 0.0)), ((1.0, 0.0), (1.0, 1.0)), ((50.0, 0.0), (50.0, 50.0))] {
            let c =
                QuadBezier { p0: Point::origin(), p1: Point::new(p1.0, p1.1), p2: Point::new(p2.0, p2.1) };
            for spacing in [0.1, 0.37, 1.0, 2.5] {
                assert_eq!(curve_chords(&c, spacing), chord_count(c.arc_length_m(), spacing).max(2));
            }
        }
    }

    #[test]
    fn gentle_curves_use_a_small_table_and_stay_even() {
        // A 10 degree turn, 4 m of curve at 1 m spacing: the bound needs
        // about a dozen table entries where 4n + 16 = 32 were used.
        let u = Vector::x();
        let v = Vector::new(10f64.to_radians().cos(), 10f64.to_radians().sin());
        let curve = symmetric(Point::new(5.0, 5.0), u, v, 2.0);
        let n = curve_chords(&curve, 1.0);
        assert!(curve.table_size(n) < 4 * n + 16, "{}", curve.table_size(n));
        let len = curve.arc_length_m();
        let params = curve.arc_length_params(n);
        for w in params.windows(2) {
            let arc = curve.arc_length_between(w[0], w[1]);
            assert!((arc * n as f64 / len - 1.0).abs() < 2.0 * TABLE_EVENNESS, "{arc}");
        }
        // A near-cusp keeps the full table.
        let cusp =
            QuadBezier { p0: Point::new(0.0, 0.0), p1: Point::new(10.0, 0.0), p2: Point::new(0.1, 0.5) };
        assert_eq!(cusp.table_size(12), 4 * 12 + 16);
    }

    #[test]
    fn a_turn_clear_of_every_obstacle_takes_its_largest_cut_without_a_search() {
        let s = scene(
            [0.0, 0.0, 300.0, 300.0],
            1.0,
            &[(250.0, 250.0, 20.0, 10.0, 0.3), (50.0, 200.0, 5.0, 5.0, 0.0)],
        );
        let raw = [Point::new(10.0, 10.0), Point::new(110.0, 10.0), Point::new(110.0, 110.0)];
        let path = RawPath::new(&raw);
        let turn = path.turn(0, None);
        let mut scratch = Scratch::default();
        collect_nearby(&s, &turn.curve(turn.max_cut), &mut scratch.nearby);
        assert!(scratch.nearby.is_empty());
        assert_eq!(solve_turn(&s, &turn, 1.0, &mut scratch), turn.max_cut);
        // An obstacle inside the triangle, touching neither leg nor the curve,
        // is still collected: the chords or a smaller curve might meet it.
        let s = scene([0.0, 0.0, 300.0, 300.0], 1.0, &[(100.0, 20.0, 3.0, 3.0, 0.0)]);
        collect_nearby(&s, &turn.curve(turn.max_cut), &mut scratch.nearby);
        assert_eq!(scratch.nearby.len(), 1);
    }

    #[test]
    fn resmooth_of_an_unchanged_path_reuses_every_turn() {
        let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
        let raw = [
            Point::new(0.0, 40.0),
            Point::new(60.0, 40.0),
            Point::new(60.0, 120.0),
            Point::new(150.0, 130.0),
        ];
        let params = SmoothParams::default();
        let previous = smooth(&s, &raw, &params);
        let (again, reused) = resmooth_reusing(&s, &raw, &params, &previous, &raw);
        assert_eq!(again, previous);
        assert_eq!(reused, vec![true, true]);

        // The vehicle has flown half the first leg: the first turn has a
        // shorter leg and is searched again; the second is kept.
        let mut flown = raw.to_vec();
        flown[0] = Point::new(30.0, 40.0);
        let (out, reused) = resmooth_reusing(&s, &flown, &params, &previous, &raw);
        assert_eq!(reused, vec![false, true]);
        assert_eq!(out, smooth(&s, &flown, &params));

        // An obstacle pops up on the second curve (not on the raw legs): that
        // turn is searched again, the first is kept.
        let second = previous
            .pieces
            .iter()
            .filter_map(|p| if let PathPiece::Curve(c) = p { Some(*c) } else { None })
            .nth(1);
        let on_curve = second.unwrap().eval(0.5);
        let popped = scene(
            [0.0, 0.0, 200.0, 200.0],
            1.0,
            &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0), (on_curve.x, on_curve.y, 0.5, 0.5, 0.0)],
        );
        assert!(popped.is_polyline_clear(&raw));
        let (out, reused) = resmooth_reusing(&popped, &raw, &params, &previous, &raw);
        assert_eq!(reused, vec![true, false]);
        assert_eq!(out, smooth(&popped, &raw, &params));
        assert_eq!(verify_polyline(&popped, &out.polyline), Ok(()));

        // A previous result that does not belong to the previous waypoints
        // is not trusted.
        let (out, reused) = resmooth_reusing(&s, &raw, &params, &previous, &raw[..3]);
        assert_eq!(reused, vec![false, false]);
        assert_eq!(out, previous);
        // Another radius changes the required cut: nothing is reused.
        let radius = SmoothParams { min_turn_radius_m: Some(5.0), ..params };
        let (out, reused) = resmooth_reusing(&s, &raw, &radius, &previous, &raw);
        assert_eq!(reused, vec![false, false]);
        assert_eq!(out, smooth(&s, &raw, &radius));
    }

    fn obstacle_strategy() -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
        (20.0..280.0f64, 20.0..280.0f64, 1.0..30.0f64, 1.0..30.0f64, -PI..PI)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// The direct tests against the collected obstacles give exactly the
        /// verdicts of the scene-wide tests, for every candidate the search
        /// could try, so the search with them finds exactly the cut the
        /// scene-wide search would.
        #[test]
        fn direct_checks_agree_with_scene_wide_checks(
            obstacles in prop::collection::vec(obstacle_strategy(), 5..40),
            start in (0.0..300.0f64, 0.0..300.0f64),
            steps in prop::collection::vec(arb_step(), 8..30),
            fractions in prop::collection::vec(0.0..1.0f64, 12),
            spacing in 0.5..4.0f64,
        ) {
            let s = scene([0.0, 0.0, 300.0, 300.0], 2.0, &obstacles);
            let start = Point::new(start.0, start.1);
            prop_assume!(s.containing(&start).is_none());
            let raw = clear_zigzag(&s, start, &steps);
            let path = RawPath::new(&raw);
            let mut scratch = Scratch::default();
            for k in 0..path.n_turns() {
                let turn = path.turn(k, None);
                let hull = turn.curve(turn.max_cut);
                collect_nearby(&s, &hull, &mut scratch.nearby);
                // Every obstacle whose interior meets the hull is collected.
                for e in s.inflated() {
                    if triangle_touches(e, &hull.p0, &hull.p1, &hull.p2) {
                        prop_assert!(scratch.nearby.iter().any(|n| n.e == *e));
                    }
                }
                let mut cuts: Vec<f64> = (0..6).map(|h| turn.max_cut * 0.5f64.powi(h)).collect();
                cuts.extend(fractions.iter().map(|f| turn.max_cut * f));
                for c in cuts.into_iter().filter(|c| *c > 0.0) {
                    let curve = turn.curve(c);
                    let fast = scratch.nearby.is_empty() || scratch.candidate.check(&curve, spacing, &scratch.nearby).clear;
                    prop_assert_eq!(fast, reference_is_clear(&s, &curve, spacing), "turn {} cut {}", k, c);
                }
                // The search on the direct verdicts equals the search on the
                // scene-wide ones (the margins only guide; give both the same).
                let cut = solve_turn(&s, &turn, spacing, &mut scratch);
                let Scratch { nearby, candidate } = &mut scratch;
                collect_nearby(&s, &hull, nearby);
                let reference = search_cut_guided(turn.max_cut, turn.required_cut, CUT_TOL_SPACINGS * spacing, |c| {
                    let curve = turn.curve(c);
                    let margin = if nearby.is_empty() { None } else { candidate.check(&curve, spacing, nearby).margin };
                    Verdict { clear: reference_is_clear(&s, &curve, spacing), margin }
                });
                prop_assert_eq!(cut, reference);
            }
        }

        /// Random paths are smoothed, then an obstacle pops up and the
        /// vehicle moves on; `resmooth` of the new path from the old result
        /// equals `smooth` of it in every turn it recomputes, keeps the old
        /// turn where it reuses one, equals `smooth` outright whenever the
        /// reused turns come out the same, and is always clear.
        #[test]
        fn resmooth_equals_smooth_where_reuse_changes_nothing(
            obstacles in prop::collection::vec(obstacle_strategy(), 5..40),
            popup in obstacle_strategy(),
            start in (0.0..300.0f64, 0.0..300.0f64),
            steps in prop::collection::vec(arb_step(), 8..30),
            change in 0usize..4,
            flown in 0.0..1.0f64,
            tail in prop::collection::vec(arb_step(), 0..8),
            radius in prop::option::of(0.0..40.0f64),
            spacing in 0.5..4.0f64,
        ) {
            let old_scene = scene([0.0, 0.0, 300.0, 300.0], 2.0, &obstacles);
            let start = Point::new(start.0, start.1);
            prop_assume!(old_scene.containing(&start).is_none());
            let raw = clear_zigzag(&old_scene, start, &steps);
            prop_assume!(raw.len() >= 3);
            let params = SmoothParams { min_turn_radius_m: radius, sample_spacing_m: spacing, sample_lines: false };
            let previous = smooth(&old_scene, &raw, &params);

            let mut all = obstacles.clone();
            all.push(popup);
            let new_scene = scene([0.0, 0.0, 300.0, 300.0], 2.0, &all);
            let mut new_raw = match change {
                // The same path.
                0 => raw.clone(),
                // The vehicle is part way along its first leg.
                1 => {
                    let mut r = raw.clone();
                    r[0] = raw[0] + (raw[1] - raw[0]) * flown;
                    r
                }
                // It has passed some waypoints.
                2 => raw[((flown * (raw.len() - 1) as f64) as usize).min(raw.len() - 2)..].to_vec(),
                // A replan changed the tail.
                _ => {
                    let keep = 1 + ((flown * (raw.len() - 1) as f64) as usize).min(raw.len() - 1);
                    let mut r = raw[..keep].to_vec();
                    let rest = clear_zigzag(&new_scene, *r.last().unwrap(), &tail);
                    r.extend_from_slice(&rest[1..]);
                    r
                }
            };
            // Keep the part that is still clear in the new scene.
            let clear_legs = new_raw.windows(2).take_while(|w| new_scene.is_clear(&w[0], &w[1])).count();
            new_raw.truncate(clear_legs + 1);
            prop_assume!(new_raw.len() >= 2 && new_scene.containing(&new_raw[0]).is_none());

            let fresh = smooth(&new_scene, &new_raw, &params);
            let (out, reused) = resmooth_reusing(&new_scene, &new_raw, &params, &previous, &raw);
            prop_assert_eq!(verify_polyline(&new_scene, &out.polyline), Ok(()));
            prop_assert_eq!(out.turns.len(), fresh.turns.len());
            prop_assert_eq!(reused.len(), fresh.turns.len());
            let old_path = RawPath::new(&raw);
            let new_path = RawPath::new(&new_raw);
            let mut same = true;
            for (k, (got, want)) in out.turns.iter().zip(&fresh.turns).enumerate() {
                let turn = new_path.turn(k, params.radius());
                let old = (0..old_path.n_turns())
                    .find(|&j| old_path.corner_key(j) == new_path.corner_key(k))
                    .map(|j| previous.turns[j]);
                // Reused exactly when allowed: the same corner and cuts, and
                // the old curve and chords still clear by the scene-wide tests.
                let allowed = old.is_some_and(|o| {
                    o.max_cut_m == turn.max_cut
                        && o.required_cut_m == turn.required_cut
                        && (o.cut_m == 0.0 || reference_is_clear(&new_scene, &turn.curve(o.cut_m), spacing))
                });
                prop_assert_eq!(reused[k], allowed, "turn {}", k);
                if reused[k] {
                    prop_assert_eq!(got.cut_m, old.unwrap().cut_m);
                    same &= got == want;
                } else {
                    prop_assert_eq!(got, want, "turn {} was recomputed", k);
                }
            }
            if same {
                prop_assert_eq!(&out, &fresh);
            }
        }
    }
}
