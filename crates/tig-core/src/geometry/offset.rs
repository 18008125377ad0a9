//! The offset region of an ellipse, every point within `r` of it, and the
//! shapes the planners plan around in its place under
//! [`crate::map::Clearance::Offset`].
//!
//! The paper's Eq. 1 ellipse (semi-axes `a + r`, `b + r`) lies inside the
//! offset region: its point at eccentric angle `t` is the ellipse's point
//! there plus a vector of length `r`. So near the tips of an elongated
//! ellipse it is closer than `r` to it. The same reasoning puts the Eq. 1
//! ellipse of any ellipse inside the obstacle, grown by `r + tau`, inside
//! the offset region of `r + tau`: that is the rule every shape here obeys,
//! so no shape comes more than `r + tau` from its obstacle and a corridor
//! closes only when it is narrower than `2 (r + tau)`.
//!
//! [`cover`] returns the shapes of one obstacle:
//!
//! * one ellipse, [`offset_cover`], the smallest Eq. 1 ellipse
//!   `(a + r + s, b + r + s)` that contains the offset region, when its
//!   excess `s` ([`cover_excess`]) is at most [`overshoot_m`] (`tau`): every
//!   circle, every mildly elongated obstacle;
//! * otherwise the Eq. 1 ellipse grown by `r + tau`, which holds the obstacle
//!   and the offset region along its flanks, plus two mirrored chains toward
//!   the tips: the Eq. 1 ellipses (grown by `r + tau`) of sub-ellipses
//!   `(a', b sqrt(a' / a))` touching the tip, each osculating the obstacle
//!   there and so inside it. Each link is the shortest such sub-ellipse that
//!   still holds the offset point where the previous link's coverage ends,
//!   so the chain shortens geometrically toward the tip. At most
//!   [`MAX_SHAPES`] shapes; a chain that would need more is not fitted and
//!   the single cover stands ([`Cover::fitted`] says so).
//!
//! Why the union holds the offset region: every point within `r` of the
//! obstacle and outside it lies on the normal segment from its nearest
//! boundary point `p(t)` to `p(t) + r n(t)`; a link that holds both ends
//! holds the segment (it is convex), and the first shape holds the obstacle.
//! The chains are fitted on samples of the quarter curve (dense in both the
//! eccentric and the normal angle) with a small
//! margin, and the tests check the union on denser samples.

use super::{Ellipse, Point, Vector};
use crate::numeric::golden::{GoldenSection, INV_PHI};
use std::f64::consts::FRAC_PI_2;

/// Samples of the quarter offset curve before refining its local maxima.
const SAMPLES: usize = 32;

/// The smallest `s >= 0` for which `e.inflated(r + s)` contains every point
/// within `r` of `e` (to within the bisection's width, rounded up).
///
/// ```
/// use tig_core::geometry::offset::cover_excess;
/// use tig_core::geometry::{Ellipse, Point};
///
/// let circle = Ellipse::new(Point::origin(), 5.0, 5.0, 0.3);
/// assert_eq!(cover_excess(&circle, 2.0), 0.0);
/// // A long thin ellipse: Eq. 1 alone would be far too close at its tips.
/// let wall = Ellipse::new(Point::origin(), 30.0, 1.0, 0.0);
/// let s = cover_excess(&wall, 3.0);
/// assert!(s > 1.0 && s < 10.0, "{s}");
/// ```
pub fn cover_excess(e: &Ellipse, r: f64) -> f64 {
    let (a, b) = if e.a >= e.b { (e.a, e.b) } else { (e.b, e.a) };
    if r <= 0.0 || a == b {
        return 0.0;
    }
    // With s = a - b the cover's smaller semi-axis is a + r, the radius of a
    // disk that holds the offset region.
    let (mut lo, mut hi) = (0.0, a - b);
    let width = (1e-4 * r).max(1e-12 * (a + r));
    for _ in 0..64 {
        if hi - lo <= width {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if quarter_max(a, b, r, a + r + mid, b + r + mid) <= 1.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    // The sampled maximum may sit a rounding below the true one.
    hi * (1.0 + 1e-9) + 1e-12 * (a + r)
}

/// The largest value of `(x / big)^2 + (y / small)^2` over the quarter of
/// the offset curve of the ellipse `(a, b)` at distance `r` with `x, y >= 0`.
fn quarter_max(a: f64, b: f64, r: f64, big: f64, small: f64) -> f64 {
    let f = |t: f64| {
        let (s, c) = t.sin_cos();
        let n = (b * b * c * c + a * a * s * s).sqrt();
        let x = (a + r * b / n) * c;
        let y = (b + r * a / n) * s;
        (x / big).powi(2) + (y / small).powi(2)
    };
    let step = FRAC_PI_2 / SAMPLES as f64;
    let values: Vec<f64> = (0..=SAMPLES).map(|k| f(k as f64 * step)).collect();
    let mut best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let neg = |t: f64| -f(t);
    for k in 0..=SAMPLES {
        let left = if k == 0 { f64::NEG_INFINITY } else { values[k - 1] };
        let right = values.get(k + 1).copied().unwrap_or(f64::NEG_INFINITY);
        if values[k] < left || values[k] < right {
            continue;
        }
        // A sampled local maximum: the true one is within a step of it.
        let lo = (k as f64 - 1.0).max(0.0) * step;
        let hi = (k as f64 + 1.0).min(SAMPLES as f64) * step;
        let mut g = GoldenSection::new(&neg, lo, hi, INV_PHI);
        while g.x2 - g.x1 > 1e-12 {
            if g.f1 <= g.f2 {
                g.keep_left(&neg);
            } else {
                g.keep_right(&neg);
            }
        }
        best = best.max(-g.f1).max(-g.f2);
    }
    best
}

/// The ellipse the planner avoids for `e` under the offset model at
/// distance `r`: [`cover_excess`] added to Eq. 1.
pub fn offset_cover(e: &Ellipse, r: f64) -> Ellipse {
    e.inflated(r + cover_excess(e, r))
}

/// Most shapes [`cover`] uses for one obstacle: the flank ellipse and 31
/// links toward each tip. The links shorten geometrically toward the tip
/// (by about 0.7 to 0.8 each on the suite's thin walls), so this fits the
/// walls of the suite and the shipped maps: a 120 m x 1 m wall at a 2 m
/// margin takes 27, the narrow-passage family's 700 m x 6 m at 5 m 43, and
/// narrow_a's 1,064 m x 12 m at 5 m 59.
pub const MAX_SHAPES: usize = 63;

/// Samples of the quarter offset curve the chains are fitted on, twice
/// over (see [`tip_chain`]).
const FIT_SAMPLES: usize = 2048;

/// How far past the offset region at distance `r` a planning shape may
/// reach, metres: `0.4 max(0.1 m, 0.05 r)`. A corridor between two
/// obstacles closes only where both shapes reach into it, so a corridor
/// wider than `2 r + max(0.1 m, 5 % r)` (issue 13's limit) stays open with
/// a fifth of that limit to spare.
pub fn overshoot_m(r: f64) -> f64 {
    0.4 * (0.05 * r).max(0.1)
}

/// The shapes the planners avoid for one obstacle under the offset model.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover {
    /// Their union holds every point within `r` of the obstacle; each lies
    /// within `r + tau` of it, or within `r + s` for an unfitted obstacle.
    pub shapes: Vec<Ellipse>,
    /// `false` when the single cover's excess is above `tau` and no chain
    /// of at most [`MAX_SHAPES`] fitted: the one shape may close corridors.
    pub fitted: bool,
}

/// The planning shapes of `e` at clearance `r`, with overshoot
/// [`overshoot_m`]`(r)` (see the module docs).
///
/// ```
/// use tig_core::geometry::offset::{cover, overshoot_m};
/// use tig_core::geometry::{Ellipse, Point};
///
/// // A circle needs one shape, its Eq. 1 circle.
/// let circle = cover(&Ellipse::new(Point::origin(), 5.0, 5.0, 0.3), 2.0);
/// assert_eq!(circle.shapes.len(), 1);
/// // A 60 m x 1 m wall with a 2 m margin needs a chain, each shape within
/// // 2 m + tau of the wall.
/// let wall = Ellipse::new(Point::origin(), 30.0, 0.5, 0.0);
/// let c = cover(&wall, 2.0);
/// assert!(c.fitted && c.shapes.len() > 1);
/// let tip = Point::new(30.0 + 2.0 + overshoot_m(2.0) + 1e-3, 0.0);
/// assert!(c.shapes.iter().all(|s| !s.contains(&tip)));
/// ```
pub fn cover(e: &Ellipse, r: f64) -> Cover {
    let tau = overshoot_m(r);
    if r <= 0.0 || cover_excess(e, r) <= tau {
        return Cover { shapes: vec![offset_cover(e, r)], fitted: true };
    }
    // The frame of the major axis: the chains run along local x.
    let major = if e.a >= e.b { *e } else { Ellipse::new(e.center, e.b, e.a, e.theta_rad + FRAC_PI_2) };
    match tip_chain(major.a, major.b, r, r + tau) {
        Some(links) => {
            let mut shapes = vec![major.inflated(r + tau)];
            for &(shift, a, b) in &links {
                for side in [1.0, -1.0] {
                    let center = major.local_to_world(&Vector::new(side * shift, 0.0));
                    shapes.push(Ellipse::new(center, a, b, major.theta_rad));
                }
            }
            Cover { shapes, fitted: true }
        }
        None => Cover { shapes: vec![offset_cover(e, r)], fitted: false },
    }
}

/// The links toward the tip `(a, 0)` of the axis-aligned ellipse `(a, b)`,
/// `a > b`, as `(centre x, semi-axis along x, across)`, after the flank
/// shape `(a + grow, b + grow)`; `None` past [`MAX_SHAPES`].
///
/// Each link is the Eq. 1 ellipse, grown by `grow`, of a sub-ellipse
/// `(sub, sub_b)` centred at `(c, 0)` inside the obstacle. Greedily from the
/// flank toward the tip, the next link holds the last sample the previous
/// one holds and reaches as far toward the tip as a search over `sub` (the
/// centre as far out as still holding that sample) finds.
fn tip_chain(a: f64, b: f64, r: f64, grow: f64) -> Option<Vec<(f64, f64, f64)>> {
    // Uniform in the eccentric angle (dense along the flanks) and in the
    // normal's angle (dense around the tip, where the normal turns fast),
    // merged in increasing eccentric angle.
    let step = FRAC_PI_2 / FIT_SAMPLES as f64;
    let mut angles: Vec<f64> = (0..=FIT_SAMPLES)
        .flat_map(|j| {
            let t = j as f64 * step;
            [t, (b / a * t.tan()).atan()]
        })
        .map(|t| if t.is_nan() { FRAC_PI_2 } else { t.clamp(0.0, FRAC_PI_2) })
        .collect();
    angles.sort_by(f64::total_cmp);
    angles.dedup();
    let last = angles.len() - 1;
    let samples: Vec<(f64, f64, f64, f64)> = angles
        .iter()
        .map(|&t| {
            let (s, co) = t.sin_cos();
            let n = (b * b * co * co + a * a * s * s).sqrt();
            let (px, py) = (a * co, b * s);
            (px, py, px + r * b * co / n, py + r * a * s / n)
        })
        .collect();
    let link = |c: f64, sub: f64| (c, sub + grow, inscribed_b(a, b, c, sub) + grow);
    // Both ends of the normal segment at sample `j` inside the link, with a
    // margin far above the planners' clearance band.
    let holds = |(c, ax, ay): (f64, f64, f64), j: usize| {
        let (px, py, ox, oy) = samples[j];
        let inside = |x: f64, y: f64| ((x - c) / ax).powi(2) + (y / ay).powi(2) <= 1.0 - 1e-6;
        inside(px, py) && inside(ox, oy)
    };
    // The lowest sample down to which the link holds every sample from `from`.
    let reach = |l: (f64, f64, f64), from: usize| {
        let mut j = from;
        while j > 0 && holds(l, j - 1) {
            j -= 1;
        }
        j
    };
    // For `sub`, the link centred as far toward the tip as still holds
    // sample `target`, and how far it reaches.
    let best_for = |sub: f64, target: usize| -> Option<((f64, f64, f64), usize)> {
        let c_hi = a - sub;
        let c_lo = samples[target].0.min(c_hi).max(sub - a);
        let mut l = link(c_hi, sub);
        if !holds(l, target) {
            if !holds(link(c_lo, sub), target) {
                return None;
            }
            let (mut lo, mut hi) = (c_lo, c_hi);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if holds(link(mid, sub), target) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            l = link(lo, sub);
        }
        let good = reach(l, target);
        Some((l, good))
    };
    let flank = (0.0, a + grow, b + grow);
    let mut low = reach(flank, last);
    let mut links = Vec::new();
    while low > 0 {
        if 1 + 2 * (links.len() + 1) > MAX_SHAPES {
            return None;
        }
        // Two samples of overlap with the link before, which holds them.
        let target = (low + 2).min(last);
        // A coarse geometric scan of lengths, then a golden refinement
        // around the best (the reach is close to unimodal in the length).
        let n_scan = 16;
        let lengths: Vec<f64> = (0..=n_scan).map(|k| a * (1e-4f64).powf(k as f64 / n_scan as f64)).collect();
        let score =
            |sub: f64| best_for(sub, target).map_or(f64::INFINITY, |(_, j)| j as f64 - 1e-9 * sub / a);
        let scores: Vec<f64> = lengths.iter().map(|&sub| score(sub)).collect();
        let k = (0..scores.len()).min_by(|&i, &j| scores[i].total_cmp(&scores[j]))?;
        if !scores[k].is_finite() {
            return None;
        }
        let (lo, hi) = (lengths[(k + 1).min(n_scan)], lengths[k.saturating_sub(1)]);
        let mut g = GoldenSection::new(&score, lo, hi, INV_PHI);
        for _ in 0..14 {
            if g.f1 <= g.f2 {
                g.keep_left(&score);
            } else {
                g.keep_right(&score);
            }
        }
        let candidates = [(lengths[k], scores[k]), (g.x1, g.f1), (g.x2, g.f2)];
        let &(sub, _) = candidates.iter().min_by(|x, y| x.1.total_cmp(&y.1))?;
        let (l, next) = best_for(sub, target)?;
        if next >= low {
            return None;
        }
        low = next;
        links.push(l);
    }
    Some(links)
}

/// The largest semi-axis across of an ellipse centred at `(c, 0)` with
/// semi-axis `sub` along x that fits in the ellipse `(a, b)` (both axis
/// aligned, `|c| + sub <= a`).
///
/// Containment is `f(x) = b^2 (1 - x^2/a^2) - v (1 - (x - c)^2/sub^2) >= 0`
/// on the sub-ellipse's span, `v` its semi-axis squared. With `v` at most
/// `b^2 sub^2 / a^2`, `f` is concave and the span's ends decide; beyond, `f`
/// is convex and its minimum over the line, `>= 0` exactly for `v` up to the
/// larger root of `k v^2 - (b^2 k + m - c^2 k m) v + b^2 m`
/// (`k = 1/sub^2`, `m = b^2/a^2`), is the binding condition: that root.
fn inscribed_b(a: f64, b: f64, c: f64, sub: f64) -> f64 {
    let (k, m) = (1.0 / (sub * sub), b * b / (a * a));
    let q = b * b * k + m - c * c * k * m;
    let disc = (q * q - 4.0 * k * b * b * m).max(0.0);
    let root = (q + disc.sqrt()) / (2.0 * k);
    // The concave case's bound is always admissible; rounding must not
    // take the root below it or past the obstacle itself.
    root.max(m / k).min(b * b).sqrt() * (1.0 - 1e-12)
}

/// The real ellipse's offset curve at distance `r`: the point at eccentric
/// angle `t` moved `r` along the outward normal.
pub fn offset_point(e: &Ellipse, r: f64, t: f64) -> Point {
    let (s, c) = t.sin_cos();
    let normal = Vector::new(e.b * c, e.a * s).normalize();
    e.local_to_world(&(Vector::new(e.a * c, e.b * s) + normal * r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;

    /// Points of the offset curve at distance `r`, densely.
    fn offset_points(e: &Ellipse, r: f64, n: usize) -> Vec<Point> {
        (0..n).map(|k| offset_point(e, r, k as f64 / n as f64 * std::f64::consts::TAU)).collect()
    }

    /// Checks a cover numerically: every normal segment from the obstacle
    /// to its offset curve (both ends and its middle) lies in one shape's
    /// closed interior, and every shape's boundary is within `reach` of the
    /// obstacle.
    fn check_cover(e: &Ellipse, r: f64, c: &Cover, reach: f64) -> Result<(), String> {
        let n = 6000;
        for k in 0..n {
            let t = k as f64 / n as f64 * std::f64::consts::TAU;
            let (p, o) = (offset_point(e, 0.0, t), offset_point(e, r, t));
            let mid = Point::from(0.5 * (p.coords + o.coords));
            let held = c.shapes.iter().any(|s| [p, mid, o].iter().all(|q| s.implicit(q) <= 1.0 + 1e-12));
            if !held {
                return Err(format!("the normal segment at t = {t} ({p} to {o}) is in no shape"));
            }
        }
        for (i, s) in c.shapes.iter().enumerate() {
            for k in 0..720 {
                let q = s.boundary_point(k as f64 / 720.0 * std::f64::consts::TAU);
                let d = e.signed_distance(&q);
                if d > reach * (1.0 + 1e-9) + 1e-9 {
                    return Err(format!("shape {i} reaches {d} m from the obstacle, more than {reach}"));
                }
            }
        }
        Ok(())
    }

    proptest::proptest! {
        #[test]
        fn the_cover_holds_the_offset_curve_and_is_tight(
            a in 0.01..200.0f64, b in 0.01..200.0f64, theta in -3.2..3.2f64, r in 0.0..20.0f64,
        ) {
            let e = Ellipse::new(Point::new(3.0, -7.0), a, b, theta);
            let cover = offset_cover(&e, r);
            for p in offset_points(&e, r, 2000) {
                proptest::prop_assert!(cover.implicit(&p) <= 1.0 + 1e-12, "{p} outside the cover");
            }
            // Tight: the Eq. 1 ellipse a little smaller no longer holds it.
            let s = cover_excess(&e, r);
            if s > 1e-3 * r {
                let smaller = e.inflated(r + s - 2e-3 * r);
                let out = offset_points(&e, r, 20000).iter().any(|p| smaller.implicit(p) > 1.0);
                proptest::prop_assert!(out, "s = {s} is not the smallest");
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config::with_cases(64))]
        /// Thin, rotated, short and long obstacles: the union holds the
        /// offset region and overshoots it by at most `tau`, with one shape
        /// whenever the single cover's excess is within `tau`.
        #[test]
        fn the_cover_holds_the_offset_region_within_tau(
            a in 0.05..400.0f64, ratio in 0.002..1.0f64, theta in -3.2..3.2f64, r in 0.0..20.0f64,
            swap in proptest::bool::ANY,
        ) {
            let b = (a * ratio).max(0.01);
            let (a, b) = if swap { (b, a) } else { (a, b) };
            let e = Ellipse::new(Point::new(-40.0, 12.0), a, b, theta);
            let c = cover(&e, r);
            proptest::prop_assert!(c.shapes.len() <= MAX_SHAPES);
            let tau = overshoot_m(r);
            let single = cover_excess(&e, r);
            if single <= tau {
                proptest::prop_assert_eq!(c.shapes.len(), 1);
            }
            let reach = if c.fitted { r + tau.max(single.min(tau)) } else { r + single };
            if let Err(why) = check_cover(&e, r, &c, reach) {
                proptest::prop_assert!(false, "{why} ({} shapes, fitted {})", c.shapes.len(), c.fitted);
            }
            // Thin obstacles (walls) up to 40 times longer than r + tau
            // fit; fat elongated ones may not (the sub-ellipses inside
            // them are too thin away from the centre), and keep one shape.
            if a.max(b) <= 40.0 * (r + tau) && a.min(b) <= 0.6 * r {
                proptest::prop_assert!(c.fitted, "{} x {} at r = {r} did not fit", a, b);
            }
        }
    }

    #[test]
    fn the_suites_thin_walls_fit_with_a_chain() {
        // (a, b, r): thin-walls, u-trap and narrow-passage extremes.
        for (a, b, r) in [
            (60.0, 0.5, 2.0),
            (20.0, 2.0, 2.0),
            (43.0, 2.0, 3.0),
            (350.0, 3.0, 5.0),
            (532.0, 6.0, 5.0),
            (357.0, 6.0, 5.0),
        ] {
            let e = Ellipse::new(Point::new(1.0, 2.0), a, b, 0.7);
            let c = cover(&e, r);
            assert!(c.fitted, "{a} x {b} at {r}");
            assert!(c.shapes.len() > 1 && c.shapes.len() <= MAX_SHAPES, "{} shapes", c.shapes.len());
            check_cover(&e, r, &c, r + overshoot_m(r)).unwrap();
            eprintln!("{a} x {b} at r = {r}: {} shapes", c.shapes.len());
        }
    }

    #[test]
    fn the_excess_grows_with_elongation() {
        let r = 2.0;
        let round = cover_excess(&Ellipse::new(Point::origin(), 10.0, 9.0, 0.0), r);
        let long = cover_excess(&Ellipse::new(Point::origin(), 10.0, 2.0, 0.0), r);
        assert!(round < 0.01 && long > round, "{round} {long}");
    }
}
