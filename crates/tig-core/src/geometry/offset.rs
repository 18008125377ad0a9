//! The offset region of an ellipse, every point within `r` of it, and the
//! ellipse the planner plans around in its place under
//! [`crate::map::Clearance::Offset`].
//!
//! The paper's Eq. 1 ellipse (semi-axes `a + r`, `b + r`) lies inside the
//! offset region: its point at eccentric angle `t` is the ellipse's point
//! there plus a vector of length `r`. So near the tips of an elongated
//! ellipse it is closer than `r` to it. The cover here is the smallest Eq. 1
//! ellipse `(a + r + s, b + r + s)` that contains the offset region: the same
//! reasoning puts it inside the offset region of `r + s`, so it keeps every
//! path at least `r` and at most `r + s` from the ellipse where it binds, and
//! `s` is the most it can close a corridor by on each side. Among ellipses
//! with the obstacle's centre and axes it is the one whose excess over the
//! offset region is smallest (any other containing one has a semi-axis at
//! least `s` too long). For a circle, or a zero margin, `s` is 0.

use super::Ellipse;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;

    /// Points of the offset curve at distance `r`, densely.
    fn offset_points(e: &Ellipse, r: f64, n: usize) -> Vec<Point> {
        (0..n)
            .map(|k| {
                let t = k as f64 / n as f64 * std::f64::consts::TAU;
                let (s, c) = t.sin_cos();
                let normal = nalgebra::Vector2::new(e.b * c, e.a * s).normalize();
                let local = nalgebra::Vector2::new(e.a * c, e.b * s) + normal * r;
                e.local_to_world(&local)
            })
            .collect()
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

    #[test]
    fn the_excess_grows_with_elongation() {
        let r = 2.0;
        let round = cover_excess(&Ellipse::new(Point::origin(), 10.0, 9.0, 0.0), r);
        let long = cover_excess(&Ellipse::new(Point::origin(), 10.0, 2.0, 0.0), r);
        assert!(round < 0.01 && long > round, "{round} {long}");
    }
}
