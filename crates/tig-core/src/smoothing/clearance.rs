//! Whether a candidate turn is clear: its curve, exactly (the control
//! triangle test of [`crate::geometry::triangle`] with de Casteljau
//! subdivision), and the chords sampled from it, under the scene's clearance
//! policy; against only the obstacles that can touch the control triangle of
//! the turn's largest cut, collected once per turn. The scene-wide reference
//! checks the direct ones must agree with live here too (test builds).

use super::cut_search::{search_cut_guided, Verdict};
use super::polyline::curve_chords;
use super::turns::Turn;
use crate::geometry::bezier::SampleBuffers;
use crate::geometry::boxes::Aabb;
use crate::geometry::tolerance::CLEAR_DEPTH_REL;
use crate::geometry::triangle::{triangle_is_clear, triangle_touches};
#[cfg(test)]
use crate::geometry::Vector;
use crate::geometry::{Ellipse, Point, QuadBezier, SegmentHit};
use crate::planner::Meter;
use crate::scene::Scene;

/// Exact ellipse tests (a chord or a subdivided piece against each obstacle
/// touching the candidate) between two looks at the deadline and the cancel
/// flag: some hundred microseconds of work.
pub(super) const TESTS_PER_CHECK: u32 = 4096;

/// De Casteljau subdivision depth beyond which a triangle that is still not
/// clear counts as a collision: `2^-30` of the curve is far below any
/// clearance that matters, and a curve that grazes an obstacle never clears.
const MAX_SUBDIVISION_DEPTH: u32 = 30;

/// Triangles examined per curve check before it gives up and calls the curve
/// colliding. A clear or grazing curve needs a few per level; only a curve
/// that runs along a boundary for a long way comes near this.
const MAX_SUBDIVISION_NODES: usize = 4096;

/// Whether the curve stays outside every inflated ellipse (touching allowed),
/// against the whole scene: the reference for [`curve_is_clear_among`].
#[cfg(test)]
pub(super) fn curve_is_clear(scene: &Scene, curve: &QuadBezier) -> bool {
    let ellipses = scene.shapes();
    let mut stack = vec![(*curve, 0u32)];
    let mut nodes = 0usize;
    while let Some((c, depth)) = stack.pop() {
        nodes += 1;
        if nodes > MAX_SUBDIVISION_NODES {
            return false;
        }
        let b = c.control_box();
        let centre = b.center();
        let radius = 0.5 * Vector::new(b.max_x - b.min_x, b.max_y - b.min_y).norm();
        let mut blocked = false;
        for idx in scene.near_shapes(&centre, radius) {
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

/// The chords of a sampled curve cut inside it, toward the obstacle a raw
/// path usually wraps, so they are checked on their own. Against the whole
/// scene: the reference for [`CandidateCheck::is_clear`].
#[cfg(test)]
pub(super) fn chords_are_clear(scene: &Scene, points: &[Point]) -> bool {
    points.windows(2).all(|w| scene.is_clear(&w[0], &w[1]))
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
///
/// Once `meter` stops, every further candidate counts as colliding, so the
/// search ends at once; the caller discards the result.
pub(super) fn solve_turn(
    scene: &Scene,
    turn: &Turn,
    spacing: f64,
    scratch: &mut Scratch,
    meter: &mut Meter,
) -> f64 {
    if turn.max_cut.is_nan() || turn.max_cut <= 0.0 {
        return 0.0;
    }
    let Scratch { nearby, candidate } = scratch;
    let examined = collect_nearby(scene, &turn.curve(turn.max_cut), nearby);
    if meter.spend(examined as u32).is_err() || nearby.is_empty() {
        return turn.max_cut;
    }
    search_cut_guided(turn.max_cut, turn.required_cut, CUT_TOL_SPACINGS * spacing, |c| {
        candidate.check(&turn.curve(c), spacing, nearby, meter)
    })
}

/// The cut search stops once the remaining bracket is narrower than this
/// many sample spacings: moving the curve's ends by less changes nothing the
/// sampled polyline can show.
pub(super) const CUT_TOL_SPACINGS: f64 = 1.0 / 1024.0;

/// Margin, relative to the largest coordinate of a turn's triangle, within
/// which an obstacle counts as touching it. Rounding moves the points of a
/// candidate (its subdivided pieces, its sample points) off the exact
/// triangle by some 1e-15 of their coordinates: a margin six orders above
/// that keeps every obstacle that any check could see, and costs nothing
/// else (a kept obstacle is only tested exactly).
const HULL_MARGIN_REL: f64 = 1e-9;

/// Scratch space reused across the turns of one smoothing.
#[derive(Debug, Default)]
pub(super) struct Scratch {
    /// The obstacles near the current turn's largest triangle.
    nearby: Vec<Nearby>,
    pub(super) candidate: CandidateCheck,
}

impl Scratch {
    /// Whether `curve` and its chords at `spacing` are clear in `scene`, by
    /// the same tests as a candidate of the cut search.
    pub(super) fn curve_is_clear(&mut self, scene: &Scene, curve: &QuadBezier, spacing: f64) -> bool {
        collect_nearby(scene, curve, &mut self.nearby);
        self.nearby.is_empty()
            || self.candidate.check(curve, spacing, &self.nearby, &mut Meter::unlimited()).clear
    }
}

/// An inflated obstacle near a turn, prepared for direct tests.
#[derive(Debug, Clone, Copy)]
struct Nearby {
    /// The inflated ellipse, tested exactly as [`Scene::is_clear`] and the
    /// curve check test it.
    e: Ellipse,
    /// `e.bounding_box()`, exactly as the scene's reject test uses it.
    bbox: Aabb,
    /// `e` scaled to contain every point within the turn's margin of it,
    /// for the conservative "may touch" tests, and its bounding box.
    grown: Ellipse,
    grown_box: Aabb,
}

impl Nearby {
    fn new(e: &Ellipse, margin: f64) -> Nearby {
        // A convex shape scaled about an inner point by 1 + s contains every
        // point within s times its inradius (here min(a, b)) of it.
        let grown = e.grown(margin / e.a.min(e.b));
        Nearby { e: *e, bbox: Aabb::of_ellipse(e), grown, grown_box: Aabb::of_ellipse(&grown) }
    }

    /// Whether the closed triangle of `c` may touch the obstacle: false only
    /// when it stays at least the margin away.
    fn may_touch(&self, c: &QuadBezier) -> bool {
        c.control_box().may_overlap(&self.grown_box) && triangle_touches(&self.grown, &c.p0, &c.p1, &c.p2)
    }

    /// Whether the segment `p`-`q` is blocked by this obstacle under the
    /// planner's clearance policy, exactly as in [`Scene::is_clear`] (an
    /// entry deeper than [`CLEAR_DEPTH_REL`]), with its margin: the
    /// segment's smallest implicit value less that limit. `None` when the
    /// scene's box reject skips it (then it is not blocked either).
    fn segment_check(&self, p: &Point, q: &Point) -> Option<(bool, f64)> {
        if !Aabb::of_segment(p.x, p.y, q.x, q.y).may_overlap(&self.bbox) {
            return None;
        }
        let depth = self.e.segment_min_implicit(p, q);
        let blocked =
            matches!(self.e.segment_hit(p, q), SegmentHit::Enters { .. }) && depth < 1.0 - CLEAR_DEPTH_REL;
        Some((blocked, depth - (1.0 - CLEAR_DEPTH_REL)))
    }
}

/// Collects into `out` the inflated obstacles that may touch the closed
/// control triangle of `hull`: a [`Scene::near_shapes`] query over its box, then a
/// box and an exact triangle test against each ellipse grown by the margin.
/// A triangle with a non-finite corner keeps every obstacle. Returns how
/// many obstacles it tested.
fn collect_nearby(scene: &Scene, hull: &QuadBezier, out: &mut Vec<Nearby>) -> usize {
    out.clear();
    let ellipses = scene.shapes();
    let b = hull.control_box();
    let corners = [b.min_x, b.min_y, b.max_x, b.max_y];
    if !corners.iter().all(|v| v.is_finite()) {
        out.extend(ellipses.iter().map(|e| Nearby::new(e, 0.0)));
        return ellipses.len();
    }
    let scale = corners.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let margin = HULL_MARGIN_REL * (1.0 + scale);
    let centre = b.center();
    let radius = 0.5 * (b.max_x - b.min_x).max(b.max_y - b.min_y) + margin;
    let candidates = scene.near_shapes(&centre, radius);
    for &idx in &candidates {
        let near = Nearby::new(&ellipses[idx], margin);
        if near.may_touch(hull) {
            out.push(near);
        }
    }
    candidates.len()
}

/// The checks of one candidate cut, with scratch space kept across calls.
#[derive(Debug, Default)]
pub(super) struct CandidateCheck {
    /// The nearby obstacles that may touch the candidate's own triangle.
    touching: Vec<Nearby>,
    stack: Vec<(QuadBezier, u32)>,
    points: Vec<Point>,
    pub(super) bufs: SampleBuffers,
}

impl CandidateCheck {
    /// Whether the curve is clear (exactly, by subdivision) and so is every
    /// chord of its sampling at `spacing`, given every obstacle that may touch
    /// its control triangle among `nearby`; with the chords' margin.
    /// A stopped `meter` makes it answer "colliding".
    fn check(&mut self, curve: &QuadBezier, spacing: f64, nearby: &[Nearby], meter: &mut Meter) -> Verdict {
        const STOPPED: Verdict = Verdict { clear: false, margin: None };
        if meter.spend(nearby.len() as u32).is_err() {
            return STOPPED;
        }
        self.touching.clear();
        self.touching.extend(nearby.iter().filter(|n| n.may_touch(curve)));
        if self.touching.is_empty() {
            return Verdict { clear: true, margin: None };
        }
        let n_chords = curve_chords(curve, spacing);
        let curve_first = n_chords > CHORDS_FIRST_MAX;
        if curve_first && !curve_is_clear_among(&self.touching, curve, &mut self.stack, meter) {
            return Verdict { clear: false, margin: None };
        }
        curve.sample_into(n_chords, &mut self.bufs, &mut self.points);
        let mut clear = true;
        let mut margin: Option<f64> = None;
        for w in self.points.windows(2) {
            if meter.spend(self.touching.len() as u32).is_err() {
                return STOPPED;
            }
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
        if curve_is_clear_among(&self.touching, curve, &mut self.stack, meter) {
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
/// includes every obstacle it can touch. A stopped `meter` makes it answer
/// "not clear".
fn curve_is_clear_among(
    obstacles: &[Nearby],
    curve: &QuadBezier,
    stack: &mut Vec<(QuadBezier, u32)>,
    meter: &mut Meter,
) -> bool {
    stack.clear();
    // Depth first, left to right: a blocked piece's left half is examined at
    // once and only its right half waits on the stack.
    let mut next = Some((*curve, 0u32));
    let mut nodes = 0usize;
    while let Some((c, depth)) = next.take().or_else(|| stack.pop()) {
        nodes += 1;
        if nodes > MAX_SUBDIVISION_NODES || meter.spend(obstacles.len() as u32).is_err() {
            return false;
        }
        let piece_box = c.control_box();
        let mut blocked = false;
        for near in obstacles.iter().filter(|n| piece_box.may_overlap(&n.grown_box)) {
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

/// Whether a candidate curve and its chords are clear, by the scene-wide
/// tests `smooth` used before the obstacles near a turn were collected: the
/// reference the direct tests must agree with.
#[cfg(test)]
pub(super) fn reference_is_clear(scene: &Scene, curve: &QuadBezier, spacing: f64) -> bool {
    curve_is_clear(scene, curve) && chords_are_clear(scene, &curve.sample(curve_chords(curve, spacing)))
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{arb_step, clear_zigzag, obstacle_strategy, scene};
    use super::super::turns::RawPath;
    use super::*;
    use proptest::prelude::*;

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
        assert_eq!(solve_turn(&s, &turn, 1.0, &mut scratch, &mut Meter::unlimited()), turn.max_cut);
        // An obstacle inside the triangle, touching neither leg nor the curve,
        // is still collected: the chords or a smaller curve might meet it.
        let s = scene([0.0, 0.0, 300.0, 300.0], 1.0, &[(100.0, 20.0, 3.0, 3.0, 0.0)]);
        collect_nearby(&s, &turn.curve(turn.max_cut), &mut scratch.nearby);
        assert_eq!(scratch.nearby.len(), 1);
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
            prop_assume!(s.containing_shape(&start).is_none());
            let raw = clear_zigzag(&s, start, &steps);
            let path = RawPath::new(&raw);
            let mut scratch = Scratch::default();
            for k in 0..path.n_turns() {
                let turn = path.turn(k, None);
                let hull = turn.curve(turn.max_cut);
                collect_nearby(&s, &hull, &mut scratch.nearby);
                // Every obstacle whose interior meets the hull is collected.
                for e in s.shapes() {
                    if triangle_touches(e, &hull.p0, &hull.p1, &hull.p2) {
                        prop_assert!(scratch.nearby.iter().any(|n| n.e == *e));
                    }
                }
                let mut cuts: Vec<f64> = (0..6).map(|h| turn.max_cut * 0.5f64.powi(h)).collect();
                cuts.extend(fractions.iter().map(|f| turn.max_cut * f));
                for c in cuts.into_iter().filter(|c| *c > 0.0) {
                    let curve = turn.curve(c);
                    let fast = scratch.nearby.is_empty() || scratch.candidate.check(&curve, spacing, &scratch.nearby, &mut Meter::unlimited()).clear;
                    prop_assert_eq!(fast, reference_is_clear(&s, &curve, spacing), "turn {} cut {}", k, c);
                }
                // The search on the direct verdicts equals the search on the
                // scene-wide ones (the margins only guide; give both the same).
                let cut = solve_turn(&s, &turn, spacing, &mut scratch, &mut Meter::unlimited());
                let Scratch { nearby, candidate } = &mut scratch;
                collect_nearby(&s, &hull, nearby);
                let reference = search_cut_guided(turn.max_cut, turn.required_cut, CUT_TOL_SPACINGS * spacing, |c| {
                    let curve = turn.curve(c);
                    let margin = if nearby.is_empty() { None } else { candidate.check(&curve, spacing, nearby, &mut Meter::unlimited()).margin };
                    Verdict { clear: reference_is_clear(&s, &curve, spacing), margin }
                });
                prop_assert_eq!(cut, reference);
            }
        }

    }
}
