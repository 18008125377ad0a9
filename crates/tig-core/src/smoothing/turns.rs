//! The turns of a raw path: its legs with repeated waypoints merged, the
//! largest cut each turn's legs allow, the cut a minimum turning radius
//! needs, and the report of how each turn was flown.

use super::TurnReport;
use crate::geometry::{cross, Point, QuadBezier, Vector};

/// Relative slack when comparing a curve's radius with the requested one, so
/// that a cut of exactly `c_req` counts as meeting it despite rounding.
const RADIUS_REL_TOL: f64 = 1e-9;

/// A raw path with repeated consecutive waypoints merged (they have no leg
/// between them, hence no turn), and its legs.
pub(super) struct RawPath {
    /// Input index and position of each kept waypoint.
    pub(super) pts: Vec<(usize, Point)>,
    legs: Vec<Leg>,
}

impl RawPath {
    pub(super) fn new(waypoints: &[Point]) -> RawPath {
        let mut pts: Vec<(usize, Point)> = Vec::with_capacity(waypoints.len());
        for (i, p) in waypoints.iter().enumerate() {
            if pts.last().is_none_or(|(_, q)| q != p) {
                pts.push((i, *p));
            }
        }
        let legs = pts.windows(2).map(|w| Leg::new(w[0].1, w[1].1)).collect();
        RawPath { pts, legs }
    }

    pub(super) fn n_turns(&self) -> usize {
        self.pts.len().saturating_sub(2)
    }

    /// Turn `k`, at waypoint `pts[k + 1]`.
    pub(super) fn turn(&self, k: usize, radius: Option<f64>) -> Turn {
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
    pub(super) fn corner_key(&self, k: usize) -> [u64; 6] {
        let (a, b, c) = (self.pts[k].1, self.pts[k + 1].1, self.pts[k + 2].1);
        [a.x, a.y, b.x, b.y, c.x, c.y].map(f64::to_bits)
    }
}

/// One turn of a raw path: its legs and what they allow.
#[derive(Debug, Clone, Copy)]
pub(super) struct Turn {
    inc: Leg,
    out: Leg,
    /// The largest cut the legs allow.
    pub(super) max_cut: f64,
    pub(super) turn_rad: f64,
    pub(super) required_cut: Option<f64>,
}

impl Turn {
    pub(super) fn curve(&self, cut: f64) -> QuadBezier {
        turn_curve(&self.inc, &self.out, cut)
    }
}

/// The reports and curves of the turns, in path order.
pub(super) struct TurnsBuilder {
    pub(super) reports: Vec<TurnReport>,
    pub(super) curves: Vec<Option<QuadBezier>>,
}

impl TurnsBuilder {
    pub(super) fn with_capacity(n: usize) -> TurnsBuilder {
        TurnsBuilder { reports: Vec::with_capacity(n), curves: Vec::with_capacity(n) }
    }

    /// Records turn `k` of `raw` flown with `cut` (0 keeps the corner).
    pub(super) fn push(&mut self, raw: &RawPath, k: usize, turn: &Turn, cut: f64, radius: Option<f64>) {
        let curve = (cut > 0.0).then(|| turn.curve(cut));
        let min_radius_m = match curve {
            Some(c) => c.min_radius_m(),
            None if turn.turn_rad == 0.0 => f64::INFINITY,
            None => 0.0,
        };
        let meets_min_radius = radius.is_none_or(|r| min_radius_m >= r * (1.0 - RADIUS_REL_TOL));
        let tightest_point = curve.map_or(raw.pts[k + 1].1, |c| c.tightest_point());
        self.reports.push(TurnReport {
            waypoint_idx: raw.pts[k + 1].0,
            cut_m: cut,
            max_cut_m: turn.max_cut,
            required_cut_m: turn.required_cut,
            turn_rad: turn.turn_rad,
            min_radius_m,
            tightest_point,
            meets_min_radius,
        });
        self.curves.push(curve);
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

#[cfg(test)]
mod tests {
    use super::super::test_support::symmetric;
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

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

    }
}
