//! The quadratic Bézier curve the smoother flies its turns on (paper
//! section 4.3): evaluation, de Casteljau splitting, the exact minimum radius
//! of curvature, the arc length and sampling about equally spaced in arc
//! length. Plain data with its own queries; what a curve must stay clear of
//! is the smoother's business ([`crate::smoothing`]).

use super::boxes::Aabb;
use super::{cross, Point, Vector};
use crate::numeric::quadrature::{adaptive, gauss_legendre_5};

/// A quadratic Bézier curve `B(t) = (1-t)^2 p0 + 2t(1-t) p1 + t^2 p2`,
/// `t` in `[0, 1]`. For a smoothed turn `p1` is the waypoint and `p0`, `p2`
/// lie on its legs.
///
/// ```
/// use tig_core::geometry::{Point, QuadBezier};
///
/// // The quarter turn from (0, 0) through the corner (1, 0) to (1, 1).
/// let c = QuadBezier { p0: Point::new(0.0, 0.0), p1: Point::new(1.0, 0.0), p2: Point::new(1.0, 1.0) };
/// assert_eq!(c.eval(0.5), Point::new(0.75, 0.25));
/// // Tightest at the apex: c cos^2(phi/2) / sin(phi/2) with c = 1, phi = 90 degrees.
/// assert!((c.min_radius_m() - 0.5f64.sqrt()).abs() < 1e-12);
/// // Longer than the chord, shorter than the control polygon.
/// let len = c.arc_length_m();
/// assert!(len > 2f64.sqrt() && len < 2.0);
/// let points = c.sample(4);
/// assert_eq!((points.len(), points[0], points[4]), (5, c.p0, c.p2));
/// ```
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

    /// The box of the control triangle, which holds the whole curve (and
    /// every piece [`QuadBezier::split`] cuts from it).
    pub fn control_box(&self) -> Aabb {
        Aabb::of_triangle(&self.p0, &self.p1, &self.p2)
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

    /// Where the curve is tightest: the point of [`QuadBezier::min_radius_m`].
    pub fn tightest_point(&self) -> Point {
        self.eval(self.slowest_t())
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
    pub(crate) fn arc_length_between(&self, t0: f64, t1: f64) -> f64 {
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
    pub(crate) fn sample_into(&self, n_chords: usize, bufs: &mut SampleBuffers, out: &mut Vec<Point>) {
        self.arc_length_params_into(n_chords, &mut bufs.cumulative, &mut bufs.params);
        out.clear();
        out.extend(bufs.params.iter().map(|&t| self.eval(t)));
    }

    /// The parameters of [`QuadBezier::sample`]: 0, 1 and `n - 1` between.
    #[cfg(test)]
    pub(crate) fn arc_length_params(&self, n_chords: usize) -> Vec<f64> {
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
    pub(crate) fn table_size(&self, n: usize) -> usize {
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
pub(crate) const TABLE_EVENNESS: f64 = 1e-3;

/// Reusable scratch space for [`QuadBezier::sample_into`].
#[derive(Debug, Default)]
pub(crate) struct SampleBuffers {
    cumulative: Vec<f64>,
    params: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Radius of the circle through three points.
    fn circumradius(a: &Point, b: &Point, c: &Point) -> f64 {
        let (ab, bc, ca) = ((b - a).norm(), (c - b).norm(), (a - c).norm());
        ab * bc * ca / (2.0 * cross(&(b - a), &(c - a)).abs())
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

    proptest! {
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
}
