//! Path quality measures of the paper's section 5.2: length (Eq. 4), total
//! turning (Eqs. 5 and 6), and the clearance the paper does not tabulate but
//! a safety case needs.
//!
//! Turning comes in two forms. [`turning`] measures each turn as the angle
//! between consecutive directions, `|atan2(cross, dot)|`, which is right
//! for every direction and every turn up to 180 degrees; it is the one to use.
//! [`turning_paper_eq6`] evaluates Eq. 6 as printed, from slopes, only so that
//! our numbers can be compared with the paper's tables: it is undefined on
//! vertical segments and folds a turn of more than 90 degrees to 180 minus
//! the turn, because slopes describe lines, not directions.
//!
//! Clearance is reported against both the inflated ellipses (what planners
//! and the verifier use) and the real ones. Eq. 1 inflates by adding `r` to
//! both semi-axes, which is not the curve at distance `r` from the real
//! ellipse: near the ends of a long thin obstacle the inflated tip is much
//! sharper than the true offset curve, so a path that touches the inflated
//! boundary there passes closer than `r` to the real obstacle.

use crate::geometry::boxes::{segment_runs, Aabb, BoxSweep};
use crate::geometry::{cross, Ellipse, Point, SegmentHit, Vector};
use crate::numeric::golden::{GoldenSection, INV_PHI};
use crate::planner::{Budget, Meter, NoPathReason};
use crate::scene::Scene;

/// Path length, Eq. 4: the sum of the segment lengths, metres.
pub fn length(path: &[Point]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The directions of the segments of nonzero length. A repeated point has no
/// direction, and taking it as one would hide the turn made at it.
fn directions(path: &[Point]) -> Vec<Vector> {
    path.windows(2).map(|w| w[1] - w[0]).filter(|d| d.x != 0.0 || d.y != 0.0).collect()
}

/// Total turning, Eq. 5 with each turn measured robustly: the sum over the
/// interior vertices of `|atan2(cross(d1, d2), dot(d1, d2))|`, radians. Each
/// term is the heading change in `[0, pi]`. Repeated consecutive points are
/// skipped. Fewer than three distinct points give 0.
pub fn turning(path: &[Point]) -> f64 {
    directions(path).windows(2).map(|w| cross(&w[0], &w[1]).atan2(w[0].dot(&w[1])).abs()).sum()
}

/// Total turning by Eq. 6 exactly as printed: for slopes `m1`, `m2` of
/// consecutive segments, `|atan((m1 - m2) / (1 + m1 m2))|`, summed, radians.
/// Kept to compare with the paper's tables; prefer [`turning`].
///
/// Two departures from the true heading change, both the formula's own:
/// - a turn of more than 90 degrees counts as 180 degrees minus the turn
///   (135 degrees gives 45; a reversal gives 0), since a slope does not know
///   which way along its line the path goes;
/// - a vertical segment has no slope: if the path has any turn to measure,
///   the whole result is NaN. That is also what evaluating the formula in
///   IEEE arithmetic gives (inf/inf or inf * 0), returned explicitly so that
///   it does not depend on that.
///
/// A right angle between non-vertical segments (`1 + m1 m2 = 0`) is fine:
/// the quotient is infinite and its arctangent 90 degrees. Repeated
/// consecutive points are skipped, as in [`turning`]; fewer than three
/// distinct points give 0.
pub fn turning_paper_eq6(path: &[Point]) -> f64 {
    let dirs = directions(path);
    if dirs.iter().any(|d| d.x == 0.0) && dirs.len() >= 2 {
        return f64::NAN;
    }
    dirs.windows(2)
        .map(|w| {
            let (m1, m2) = (w[0].y / w[0].x, w[1].y / w[1].x);
            ((m1 - m2) / (1.0 + m1 * m2)).atan().abs()
        })
        .sum()
}

/// A pair's search stops once its best value is within this of the proven
/// lower bound, metres. Far below anything a clearance is compared with, and
/// above the rounding of `signed_distance` at map coordinates.
pub const CLEARANCE_TOL_M: f64 = 1e-9;

/// Golden-section iterations per pair at most; 100 shrink the bracket by
/// 1e-21, past the precision of the parameter.
const MAX_GOLDEN_ITERS: usize = 100;

/// The smallest signed distance from the polyline to the boundaries of
/// `ellipses`, metres: positive when the path stays outside all of them, 0
/// when it touches one, negative (minus the deepest penetration) when it
/// enters one. `+inf` for an empty path or no ellipses; a single point is
/// measured as a point.
///
/// Exact to [`CLEARANCE_TOL_M`] and rounding, not sampled. A segment that
/// stays outside an ellipse is measured in closed form
/// ([`Ellipse::segment_distance_within`], which also stops at the first
/// bound proving the pair cannot beat the best so far). One that enters is
/// searched: the signed distance to a convex set is a convex function of
/// position, hence of the parameter along a segment, so golden-section search
/// with the secant lower bounds of a convex function finds its minimum and
/// proves when it cannot beat the best found so far. Pairs are first pruned
/// by bounding-box and bounding-circle lower bounds against the best so far
/// (seeded from the first vertex), per run of segments and then per segment,
/// so the cost follows the pairs that are actually close. The value returned
/// is the signed distance of a real point of the path (or 0 for a path that
/// enters an ellipse by less than rounding).
pub fn min_clearance(path: &[Point], ellipses: &[Ellipse]) -> f64 {
    match min_clearance_metered(path, ellipses, &mut Meter::unlimited()) {
        Ok(d) => d,
        Err(reason) => unreachable!("a meter without a budget stopped: {reason}"),
    }
}

/// (segment, ellipse) pairs measured between two looks at the deadline: a
/// pair costs up to about a hundred distance evaluations (the golden
/// section of a segment that enters), a few microseconds.
const PAIRS_PER_CHECK: u32 = 64;

fn min_clearance_metered(
    path: &[Point],
    ellipses: &[Ellipse],
    meter: &mut Meter,
) -> Result<f64, NoPathReason> {
    if path.is_empty() || ellipses.is_empty() {
        return Ok(f64::INFINITY);
    }
    if path.len() == 1 {
        return Ok(ellipses.iter().map(|e| e.signed_distance(&path[0])).fold(f64::INFINITY, f64::min));
    }
    let cands = Candidates::new(ellipses);

    // Seed with an achieved value: the first vertex against the ellipse
    // whose box is nearest to it.
    let p0 = Aabb::of_points(&path[..1]);
    let nearest = (0..ellipses.len())
        .min_by(|&i, &j| p0.distance(cands.sweep.get(i)).total_cmp(&p0.distance(cands.sweep.get(j))))
        .expect("ellipses is not empty");
    let mut best = ellipses[nearest].signed_distance(&path[0]);

    let mut near = Vec::new();
    for (_, points, run_box) in segment_runs(path) {
        near.clear();
        // Boxes that overlap the run's matter whatever the sign of best.
        for &ei in cands.sweep.window(run_box.min_x, run_box.max_x, best.max(0.0)) {
            if cands.lower_bound(ei, &run_box) <= best {
                near.push(ei);
            }
        }
        for w in points.windows(2) {
            meter.check()?;
            let (ax, ay, bx, by) = (w[0].x, w[0].y, w[1].x, w[1].y);
            let seg_box = Aabb::of_segment(ax, ay, bx, by);
            for &ei in &near {
                if cands.lower_bound(ei, &seg_box) > best {
                    continue;
                }
                // The ellipse lies in the disc of its longer semi-axis.
                let it = &cands.items[ei];
                if plain_point_segment_distance(it.cx, it.cy, ax, ay, bx, by) - it.max_axis > best {
                    continue;
                }
                meter.check()?;
                let e = &ellipses[ei];
                let d = e
                    .segment_distance_within(&w[0], &w[1], best)
                    .unwrap_or_else(|| golden_min(e, &w[0], &w[1], best));
                best = best.min(d);
            }
        }
    }
    Ok(best)
}

/// The ellipses in plain numbers for the pruning loops, which run for every
/// (segment, ellipse) pair near the path and so must cost a few flops each
/// (nalgebra's operators are far from free in a debug build), plus the sweep
/// over their boxes so a run of segments only looks at the ellipses whose
/// boxes come within the best distance so far in x.
struct Candidates {
    items: Vec<Candidate>,
    sweep: BoxSweep,
}

struct Candidate {
    cx: f64,
    cy: f64,
    max_axis: f64,
    min_axis: f64,
}

impl Candidates {
    fn new(ellipses: &[Ellipse]) -> Candidates {
        let items = ellipses
            .iter()
            .map(|e| Candidate {
                cx: e.center.x,
                cy: e.center.y,
                max_axis: e.a.max(e.b),
                min_axis: e.a.min(e.b),
            })
            .collect();
        Candidates { items, sweep: BoxSweep::of_ellipses(ellipses) }
    }

    /// A lower bound on the signed distance from anything in `b` to ellipse
    /// `ei`. Apart from the ellipse's box, `b` is at least that far outside;
    /// overlapping it, it can at worst reach the centre, `min(a, b)` deep.
    fn lower_bound(&self, ei: usize, b: &Aabb) -> f64 {
        let gap = b.distance(self.sweep.get(ei));
        if gap > 0.0 {
            gap
        } else {
            -self.items[ei].min_axis
        }
    }
}

/// [`crate::geometry::point_segment_distance`] on plain numbers.
fn plain_point_segment_distance(px: f64, py: f64, ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (ex, ey) = (px - ax - t * dx, py - ay - t * dy);
    (ex * ex + ey * ey).sqrt()
}

/// The smallest signed distance from the segment `p`-`q` to `e`, exact to
/// [`CLEARANCE_TOL_M`] when it is at most `cutoff`; otherwise some value above
/// `cutoff` (the search stops as soon as it proves the pair cannot matter).
/// Always the signed distance of a point of the segment. Used for segments
/// that enter `e`, where no closed form applies; correct for any segment.
fn golden_min(e: &Ellipse, p: &Point, q: &Point, cutoff: f64) -> f64 {
    let d = q - p;
    let f = |t: f64| e.signed_distance(&(p + d * t));
    let (mut fa, mut fb) = (f(0.0), f(1.0));
    let mut g = GoldenSection::new(&f, 0.0, 1.0, INV_PHI);
    let mut best = fa.min(fb).min(g.f1).min(g.f2);
    for _ in 0..MAX_GOLDEN_ITERS {
        let lb = convex_lower_bound([g.lo, g.x1, g.x2, g.hi], [fa, g.f1, g.f2, fb]);
        if lb > cutoff || best - lb <= CLEARANCE_TOL_M {
            break;
        }
        // Convexity: the side of the larger interior value cannot hold the
        // minimum.
        if g.f1 <= g.f2 {
            fb = g.f2;
            g.keep_left(&f);
            best = best.min(g.f1);
        } else {
            fa = g.f1;
            g.keep_right(&f);
            best = best.min(g.f2);
        }
    }
    // A segment that enters by a hair could still round to a positive
    // minimum; the middle of its inside part is a point of the segment whose
    // distance is not positive, so the sign promised to callers holds.
    if best > 0.0 {
        if let SegmentHit::Enters { t_in, t_out } = e.segment_hit(p, q) {
            best = best.min(f(0.5 * (t_in + t_out)).min(0.0));
        }
    }
    best
}

/// A lower bound on the minimum over `[t[0], t[3]]` of a convex function with
/// values `f` at the increasing parameters `t`: on each interval the function
/// lies above the extension of the neighbouring chords.
fn convex_lower_bound(t: [f64; 4], f: [f64; 4]) -> f64 {
    // The chord through points i and j, evaluated at x.
    let chord = |i: usize, j: usize, x: f64| {
        let dt = t[j] - t[i];
        if dt > 0.0 {
            f[i] + (x - t[i]) * (f[j] - f[i]) / dt
        } else {
            f64::NEG_INFINITY
        }
    };
    let first = chord(1, 2, t[0]).min(f[1]);
    let middle = chord(0, 1, t[2]).min(f[1]).max(chord(2, 3, t[1]).min(f[2]));
    let last = chord(1, 2, t[3]).min(f[2]);
    first.min(middle).min(last)
}

/// The section 5.2 measures of one path, plus its clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathMetrics {
    /// Eq. 4, metres.
    pub length_m: f64,
    /// Total turning by [`turning`] (atan2 per turn), radians.
    pub turning_rad: f64,
    /// Total turning by [`turning_paper_eq6`], radians; NaN when the path has
    /// a vertical segment. For comparison with the paper's tables only.
    pub turning_paper_rad: f64,
    /// [`min_clearance`] to the inflated ellipses, metres: >= 0 for a path the
    /// planners accept, negative when it enters one.
    pub min_clearance_inflated_m: f64,
    /// [`min_clearance`] to the real (uninflated) obstacles, metres. Can be
    /// below the safety margin even when the inflated clearance is >= 0 (see
    /// the module docs).
    pub min_clearance_real_m: f64,
    /// Points in the path.
    pub n_waypoints: usize,
}

impl PathMetrics {
    /// Measures `path` in `scene`.
    pub fn compute(scene: &Scene, path: &[Point]) -> PathMetrics {
        match PathMetrics::compute_metered(scene, path, &mut Meter::unlimited()) {
            Ok(m) => m,
            Err(reason) => unreachable!("a meter without a budget stopped: {reason}"),
        }
    }

    /// [`PathMetrics::compute`] within `budget`: `Err` when its deadline
    /// passes or its cancel flag is set first (the clearances, the costly
    /// part, stop within about a millisecond of it).
    pub fn compute_within(
        scene: &Scene,
        path: &[Point],
        budget: &Budget,
    ) -> Result<PathMetrics, NoPathReason> {
        PathMetrics::compute_metered(scene, path, &mut budget.meter(PAIRS_PER_CHECK))
    }

    fn compute_metered(
        scene: &Scene,
        path: &[Point],
        meter: &mut Meter,
    ) -> Result<PathMetrics, NoPathReason> {
        let real: Vec<Ellipse> = scene.map().obstacles.iter().map(|o| o.ellipse()).collect();
        Ok(PathMetrics {
            length_m: length(path),
            turning_rad: turning(path),
            turning_paper_rad: turning_paper_eq6(path),
            min_clearance_inflated_m: min_clearance_metered(path, scene.shapes(), meter)?,
            min_clearance_real_m: min_clearance_metered(path, &real, meter)?,
            n_waypoints: path.len(),
        })
    }
}

/// Where a polyline turns tightest, from [`tightest_turn`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TightestTurn {
    /// The vertex.
    pub at: Point,
    /// The radius of curvature there, metres: 0 at a sharp corner, else the
    /// radius of the circle through the vertex and the points the window's
    /// length before and after it along the path.
    pub radius_m: f64,
    /// The heading change at the vertex, radians in `[0, pi]`.
    pub turn_rad: f64,
    /// Whether the vertex is a sharp corner: both its segments are at least
    /// the window long, so the path as drawn has radius 0 there (a polyline
    /// sampled from a curve has shorter chords).
    pub corner: bool,
}

/// The vertex where `path` turns tightest: the smallest [`TightestTurn::radius_m`],
/// and among sharp corners the largest heading change. `None` for a path
/// without a turn (fewer than three distinct points, or straight).
///
/// A flown path is a polyline, which has no curvature of its own; the
/// radius at a vertex is estimated over `window_m` metres on either side
/// (clamped to the path's ends): exact on a sampled circle, and on a
/// sampled smooth curve its radius of curvature to within the sampling once
/// the window spans a few chords. A window of 0 or less, or not finite,
/// counts every vertex as a corner.
pub fn tightest_turn(path: &[Point], window_m: f64) -> Option<TightestTurn> {
    let mut pts: Vec<Point> = Vec::with_capacity(path.len());
    for p in path {
        if pts.last() != Some(p) {
            pts.push(*p);
        }
    }
    let window = if window_m.is_finite() { window_m.max(0.0) } else { 0.0 };
    let mut arc = Vec::with_capacity(pts.len());
    let mut s = 0.0;
    for (i, p) in pts.iter().enumerate() {
        if i > 0 {
            s += (p - pts[i - 1]).norm();
        }
        arc.push(s);
    }
    let at_arc = |s: f64| -> Point {
        let s = s.clamp(0.0, arc[arc.len() - 1]);
        let j = arc.partition_point(|a| *a < s).clamp(1, arc.len() - 1);
        let len = arc[j] - arc[j - 1];
        let t = if len > 0.0 { (s - arc[j - 1]) / len } else { 1.0 };
        pts[j - 1] + (pts[j] - pts[j - 1]) * t
    };
    let mut best: Option<TightestTurn> = None;
    for i in 1..pts.len().saturating_sub(1) {
        let (d1, d2) = (pts[i] - pts[i - 1], pts[i + 1] - pts[i]);
        let turn_rad = cross(&d1, &d2).atan2(d1.dot(&d2)).abs();
        if turn_rad == 0.0 {
            continue;
        }
        let corner = window == 0.0 || (d1.norm() >= window && d2.norm() >= window);
        let radius_m = if corner {
            0.0
        } else {
            let (a, c) = (at_arc(arc[i] - window), at_arc(arc[i] + window));
            circumradius(&a, &pts[i], &c)
        };
        let turn = TightestTurn { at: pts[i], radius_m, turn_rad, corner };
        let tighter = match &best {
            None => true,
            Some(b) => radius_m < b.radius_m || (radius_m == b.radius_m && turn_rad > b.turn_rad),
        };
        if tighter {
            best = Some(turn);
        }
    }
    best
}

/// The radius of the circle through three points; infinite when they are
/// collinear.
fn circumradius(a: &Point, b: &Point, c: &Point) -> f64 {
    let area2 = cross(&(b - a), &(c - a)).abs();
    if area2 == 0.0 {
        return f64::INFINITY;
    }
    (b - a).norm() * (c - b).norm() * (a - c).norm() / (2.0 * area2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
    use crate::verify::verify_polyline;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn pts(xy: &[(f64, f64)]) -> Vec<Point> {
        xy.iter().map(|&(x, y)| Point::new(x, y)).collect()
    }

    #[test]
    fn square_length_and_turning() {
        let square = pts(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]);
        assert_eq!(length(&square), 40.0);
        assert!((turning(&square) - 3.0 * FRAC_PI_2).abs() < 1e-15);
        // The same square turned by 45 degrees has no vertical side, and there
        // Eq. 6 agrees (each corner has 1 + m1 m2 = 0: an infinite quotient).
        let diamond = pts(&[(0.0, 0.0), (1.0, 1.0), (0.0, 2.0), (-1.0, 1.0), (0.0, 0.0)]);
        assert!((length(&diamond) - 4.0 * 2f64.sqrt()).abs() < 1e-14);
        assert!((turning(&diamond) - 3.0 * FRAC_PI_2).abs() < 1e-14);
        assert!((turning_paper_eq6(&diamond) - 3.0 * FRAC_PI_2).abs() < 1e-14);
    }

    #[test]
    fn a_vertical_segment_breaks_eq6_but_not_atan2() {
        let path = pts(&[(0.0, 0.0), (0.0, 10.0), (10.0, 20.0)]);
        assert!((turning(&path) - FRAC_PI_4).abs() < 1e-15);
        assert!(turning_paper_eq6(&path).is_nan());
        // The axis-aligned square too.
        assert!(turning_paper_eq6(&pts(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)])).is_nan());
        // A straight vertical path has no turn either way you look, but Eq. 6
        // still has no slope to work with.
        assert_eq!(turning(&pts(&[(0.0, 0.0), (0.0, 1.0), (0.0, 3.0)])), 0.0);
    }

    #[test]
    fn a_135_degree_turn_is_45_degrees_to_eq6() {
        let path = pts(&[(0.0, 0.0), (2.0, 0.0), (1.0, 1.0)]);
        assert!((turning(&path) - 3.0 * FRAC_PI_4).abs() < 1e-15);
        assert!((turning_paper_eq6(&path) - FRAC_PI_4).abs() < 1e-15);
        // Below 90 degrees they agree, whichever way the path turns.
        let gentle = pts(&[(0.0, 0.0), (2.0, 1.0), (3.0, 3.0), (5.0, 2.0)]);
        assert!((turning(&gentle) - turning_paper_eq6(&gentle)).abs() < 1e-14);
        // A reversal is a half turn, and nothing to Eq. 6.
        let back = pts(&[(0.0, 0.0), (2.0, 1.0), (-2.0, -1.0)]);
        assert!((turning(&back) - PI).abs() < 1e-15 && turning_paper_eq6(&back).abs() < 1e-15);
    }

    #[test]
    fn repeated_points_neither_turn_nor_hide_a_turn() {
        let path = pts(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (2.0, 1.0)]);
        assert!((turning(&path) - FRAC_PI_4).abs() < 1e-15);
        assert!((turning_paper_eq6(&path) - FRAC_PI_4).abs() < 1e-15);
        assert_eq!(turning(&path[..2]), 0.0);
        assert_eq!(length(&[]), 0.0);
    }

    #[test]
    fn clearance_known_answers() {
        let unit = [Ellipse::new(Point::new(0.0, 0.0), 1.0, 1.0, 0.0)];
        assert!((min_clearance(&pts(&[(-5.0, 2.0), (5.0, 2.0)]), &unit) - 1.0).abs() < 1e-9);
        // Through the centre: one radius deep.
        assert!((min_clearance(&pts(&[(-5.0, 0.0), (5.0, 0.0)]), &unit) + 1.0).abs() < 1e-9);
        // The closest point is a vertex, not inside a segment.
        let ell = [Ellipse::new(Point::new(0.0, 0.0), 3.0, 1.0, FRAC_PI_2)];
        assert!((min_clearance(&pts(&[(4.0, 0.0), (9.0, 5.0)]), &ell) - 3.0).abs() < 1e-9);
        assert!((min_clearance(&pts(&[(0.0, 5.0)]), &ell) - 2.0).abs() < 1e-9);
        assert_eq!(min_clearance(&[], &ell), f64::INFINITY);
        assert_eq!(min_clearance(&pts(&[(0.0, 5.0), (1.0, 5.0)]), &[]), f64::INFINITY);
    }

    #[test]
    fn a_hair_deep_cut_is_not_positive() {
        // 1e-12 m into a circle of radius 10: the sign must survive rounding.
        let e = [Ellipse::new(Point::new(0.0, 0.0), 10.0, 10.0, 0.0)];
        let path = pts(&[(-20.0, 10.0 - 1e-12), (20.0, 10.0 - 1e-12)]);
        assert!(e[0].segment_enters(&path[0], &path[1]));
        assert!(min_clearance(&path, &e) <= 0.0);
    }

    /// Seeded random numbers for the larger fixed cases (xorshift64*).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn random_field(rng: &mut Rng, n: usize) -> Vec<Ellipse> {
        (0..n)
            .map(|_| {
                let c = Point::new(rng.range(0.0, 1000.0), rng.range(0.0, 1000.0));
                Ellipse::new(c, rng.range(2.0, 40.0), rng.range(2.0, 40.0), rng.range(-PI, PI))
            })
            .collect()
    }

    fn random_walk(rng: &mut Rng, n: usize, step: f64) -> Vec<Point> {
        let mut p = Point::new(500.0, 500.0);
        let mut heading = 0.0f64;
        (0..n)
            .map(|_| {
                heading += rng.range(-0.5, 0.5);
                p += Vector::new(heading.cos(), heading.sin()) * step;
                p
            })
            .collect()
    }

    #[test]
    fn pruning_never_loses_the_minimum() {
        // Every pair searched in full by golden section, with no cut-off, no
        // pruning and no closed form.
        let unpruned = |path: &[Point], ellipses: &[Ellipse]| {
            path.windows(2)
                .flat_map(|w| ellipses.iter().map(|e| golden_min(e, &w[0], &w[1], f64::INFINITY)))
                .fold(f64::INFINITY, f64::min)
        };
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for case in 0..6 {
            let ellipses = random_field(&mut rng, 40);
            let path = random_walk(&mut rng, 60, 6.0);
            let fast = min_clearance(&path, &ellipses);
            let slow = unpruned(&path, &ellipses);
            assert!((fast - slow).abs() <= 2.0 * CLEARANCE_TOL_M, "case {case}: {fast} vs {slow}");
        }
    }

    #[test]
    fn thin_obstacle_ends_are_closer_than_the_margin() {
        // A 100 m by 2 m wall, inflated by r = 5 to semi-axes 55 and 6.
        let r = 5.0;
        let wall = Obstacle { id: ObstacleId::Int(1), x: 100.0, y: 100.0, a: 50.0, b: 1.0, theta: 0.0 };
        let scene = Scene::new(Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 200.0, 200.0]),
            safety_margin: r,
            clearance: Clearance::Eq1,
            obstacles: vec![wall.clone()],
        })
        .unwrap();
        let inflated = scene.shapes()[0];
        // A path tangent to the inflated boundary just off the tip.
        let phi = 0.3f64;
        let touch = inflated.boundary_point(phi);
        let tangent = Vector::new(-inflated.a * phi.sin(), inflated.b * phi.cos()).normalize();
        let path = [touch - tangent * 10.0, touch + tangent * 10.0];
        assert_eq!(verify_polyline(&scene, &path), Ok(()));
        let m = PathMetrics::compute(&scene, &path);
        assert!(m.min_clearance_inflated_m.abs() < 1e-6, "{}", m.min_clearance_inflated_m);
        // The real tip at (150, 100) is only about 3.1 m from the touching point.
        let tip = Point::new(150.0, 100.0);
        assert!(m.min_clearance_real_m <= (touch - tip).norm() + 1e-9);
        assert!(
            m.min_clearance_real_m > 0.0 && m.min_clearance_real_m < 0.7 * r,
            "{}",
            m.min_clearance_real_m
        );
        // At the ends of the axes, the tip included, the inflation is exact.
        let at_tip = [Point::new(155.0, 80.0), Point::new(155.0, 120.0)];
        let m = PathMetrics::compute(&scene, &at_tip);
        assert!(m.min_clearance_inflated_m.abs() < 1e-9 && (m.min_clearance_real_m - r).abs() < 1e-9);
        assert_eq!((m.n_waypoints, m.length_m, m.turning_rad), (2, 40.0, 0.0));
        // No interior vertex, so no slope is ever taken: the sum is empty.
        assert_eq!(m.turning_paper_rad, 0.0);
    }

    #[test]
    fn measure_a_planner_sized_path() {
        // 500 points against 130 ellipses: the size of a smoothed path on the
        // paper's maps. The time is printed, not asserted; the value is checked
        // against sampling of the pairs that matter.
        let mut rng = Rng(42);
        let ellipses = random_field(&mut rng, 130);
        let path = random_walk(&mut rng, 500, 1.0);
        let started = std::time::Instant::now();
        let got = min_clearance(&path, &ellipses);
        let elapsed = started.elapsed();
        eprintln!("min_clearance: 500 points x 130 ellipses in {elapsed:?}");
        // Independent check: sample every segment finely against every
        // ellipse whose box is within reach (the rest are farther than `got`
        // by the box bound, which the sampling does not rely on).
        let n = 50;
        let mut sampled = f64::INFINITY;
        let mut step = 0.0f64;
        for w in path.windows(2) {
            step = step.max((w[1] - w[0]).norm() / n as f64);
            for e in &ellipses {
                let (lo, hi) = e.bounding_box();
                let far = |p: &Point| {
                    p.x < lo.x - 50.0 || p.x > hi.x + 50.0 || p.y < lo.y - 50.0 || p.y > hi.y + 50.0
                };
                if far(&w[0]) && far(&w[1]) {
                    continue;
                }
                for i in 0..=n {
                    sampled = sampled.min(e.signed_distance(&(w[0] + (w[1] - w[0]) * (i as f64 / n as f64))));
                }
            }
        }
        assert!(sampled.is_finite(), "the walk should come within 50 m of some ellipse");
        assert!(got <= sampled + 1e-9 && sampled - got <= 0.5 * step + 1e-9, "{got} vs sampled {sampled}");
    }

    fn arb_ellipse() -> impl Strategy<Value = Ellipse> {
        (0.0..100.0f64, 0.0..100.0f64, 0.2..30.0f64, 0.2..30.0f64, -PI..PI)
            .prop_map(|(x, y, a, b, th)| Ellipse::new(Point::new(x, y), a, b, th))
    }

    proptest! {
        #[test]
        fn min_clearance_matches_sampling(
            ellipses in prop::collection::vec(arb_ellipse(), 1..6),
            path in prop::collection::vec((-20.0..120.0f64, -20.0..120.0f64), 2..6),
        ) {
            let path: Vec<Point> = path.into_iter().map(|(x, y)| Point::new(x, y)).collect();
            let got = min_clearance(&path, &ellipses);
            let n = 500;
            let mut sampled = f64::INFINITY;
            let mut step = 0.0f64;
            for w in path.windows(2) {
                step = step.max((w[1] - w[0]).norm() / n as f64);
                for i in 0..=n {
                    let p = w[0] + (w[1] - w[0]) * (i as f64 / n as f64);
                    for e in &ellipses {
                        sampled = sampled.min(e.signed_distance(&p));
                    }
                }
            }
            // The exact minimum is at most any sample, and the signed distance
            // is 1-Lipschitz, so the nearest sample is at most half a step worse.
            prop_assert!(got <= sampled + 1e-9, "{} vs sampled {}", got, sampled);
            prop_assert!(sampled - got <= 0.5 * step + 1e-9, "{} vs sampled {}", got, sampled);
            let enters = path.windows(2).any(|w| ellipses.iter().any(|e| e.segment_enters(&w[0], &w[1])));
            if enters {
                prop_assert!(got <= 0.0);
            } else {
                prop_assert!(got >= -1e-9);
            }
        }
    }

    #[test]
    fn the_tightest_turn_of_a_sampled_circle_is_its_radius() {
        // A quarter circle of radius 20 m sampled every ~1 m between two
        // straight legs.
        let mut path = vec![Point::new(-50.0, 20.0)];
        path.extend((0..=31).map(|i| {
            let a = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / 31.0);
            Point::new(20.0 * a.cos(), 20.0 * a.sin())
        }));
        path.push(Point::new(20.0, -50.0));
        let t = tightest_turn(&path, 3.0).unwrap();
        assert!(!t.corner);
        assert!((t.radius_m - 20.0).abs() < 0.5, "{t:?}");
        // A tighter bend of 5 m later on wins.
        path.extend((1..=8).map(|i| {
            let a = std::f64::consts::PI * i as f64 / 8.0;
            Point::new(25.0 - 5.0 * a.cos(), -50.0 - 5.0 * a.sin())
        }));
        let t = tightest_turn(&path, 2.0).unwrap();
        assert!(t.radius_m > 4.5 && t.radius_m < 5.5, "{t:?}");
        assert!(t.at.x > 20.0 && t.at.y < -50.0);
    }

    #[test]
    fn the_sharpest_corner_of_a_polyline_is_its_tightest_turn() {
        let path = [
            Point::new(0.0, 0.0),
            Point::new(10.0, 0.0),
            Point::new(10.0, 0.0),
            Point::new(20.0, 5.0),
            Point::new(20.0, 15.0),
            Point::new(30.0, 15.0),
        ];
        let t = tightest_turn(&path, 1.0).unwrap();
        assert!(t.corner && t.radius_m == 0.0);
        assert_eq!(t.at, Point::new(20.0, 15.0), "the right angle beats 63 and 27 degrees");
        assert!((t.turn_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(tightest_turn(&path[..2], 1.0), None);
        assert_eq!(
            tightest_turn(&[Point::new(0.0, 0.0), Point::new(1.0, 1.0), Point::new(2.0, 2.0)], 1.0),
            None
        );
        assert_eq!(tightest_turn(&[], 1.0), None);
        // A window longer than every segment estimates instead.
        let t = tightest_turn(&path, 100.0).unwrap();
        assert!(!t.corner && t.radius_m > 0.0 && t.radius_m.is_finite());
        assert!(tightest_turn(&path, f64::NAN).unwrap().corner);
    }
}
