//! Boundary arcs of the tangent graph: the circumscribed polygon that stands
//! in for an arc in the returned polyline, whether an arc stays in the
//! bounds, and its exact length (adaptive Gauss-Legendre over the eccentric
//! angle).

use crate::geometry::{Ellipse, Point, Vector};
use crate::map::Bounds;
use crate::numeric::quadrature::{adaptive, gauss_legendre_8};
use std::f64::consts::{PI, TAU};

/// Largest half-turn of one polygon piece in the ellipse's unit frame, so
/// that tiny ellipses with a coarse tolerance still get a polygon hugging them.
const MAX_HALF_STEP_RAD: f64 = PI / 8.0;
/// An arc needing more polygon pieces than this is given up (it would only
/// happen at the finest tolerance on a huge, very eccentric ellipse).
pub(super) const MAX_ARC_PIECES: usize = 200_000;
/// The vertices (without the two end points) of the polygon circumscribed
/// about `e` from eccentric angle `phi0` over `sweep` radians, within `tol_m`
/// of the arc. In the unit frame the tangent lines at `m - h` and `m + h`
/// meet at radius `1 / cos h` at angle `m`; the affine map to the world
/// stretches distances by at most `max(a, b)`.
pub(super) fn circumscribed(e: &Ellipse, phi0: f64, sweep: f64, tol_m: f64) -> Vec<Point> {
    let k = n_pieces(e, sweep, tol_m);
    if k == 0 {
        return Vec::new();
    }
    let delta = sweep / k as f64;
    let r = 1.0 / (0.5 * delta).cos();
    (0..k)
        .map(|i| {
            let m = phi0 + (i as f64 + 0.5) * delta;
            e.local_to_world(&Vector::new(e.a * r * m.cos(), e.b * r * m.sin()))
        })
        .collect()
}

pub(super) fn n_pieces(e: &Ellipse, sweep: f64, tol_m: f64) -> usize {
    let h_max = (1.0 / (1.0 + tol_m / e.a.max(e.b))).acos().min(MAX_HALF_STEP_RAD);
    (sweep.abs() / (2.0 * h_max)).ceil() as usize
}

/// Whether the true arc stays inside the closed bounds: each world coordinate
/// along the ellipse is `c + R cos(t - tau)`, whose extremes on the arc are
/// at its ends or at `tau`, `tau + pi` when the arc contains them.
pub(super) fn arc_in_bounds(e: &Ellipse, phi0: f64, sweep: f64, bounds: &Bounds) -> bool {
    let (sin, cos) = e.theta_rad.sin_cos();
    let (lo, len) = if sweep >= 0.0 { (phi0, sweep) } else { (phi0 + sweep, -sweep) };
    let contains = |t: f64| (t - lo).rem_euclid(TAU) <= len;
    let ends = [e.boundary_point(phi0), e.boundary_point(phi0 + sweep)];
    let axes = [
        (e.center.x, e.a * cos, -e.b * sin, ends.map(|p| p.x), bounds.min.x, bounds.max.x),
        (e.center.y, e.a * sin, e.b * cos, ends.map(|p| p.y), bounds.min.y, bounds.max.y),
    ];
    axes.into_iter().all(|(c, p, q, ends, min, max)| {
        // c + p cos t + q sin t = c + R cos(t - tau).
        let (r, tau) = (p.hypot(q), q.atan2(p));
        let hi = if contains(tau) { c + r } else { ends[0].max(ends[1]) };
        let lo = if contains(tau + PI) { c - r } else { ends[0].min(ends[1]) };
        lo >= min && hi <= max
    })
}

/// The length of the arc of `e` from eccentric angle `phi0` over `sweep`:
/// the integral of the speed `sqrt(a^2 sin^2 t + b^2 cos^2 t)`, by adaptive
/// 8-point Gauss-Legendre on panels of at most an eighth of a turn.
pub(super) fn arc_length(e: &Ellipse, phi0: f64, sweep: f64) -> f64 {
    let speed = |t: f64| (e.a * t.sin()).hypot(e.b * t.cos());
    let n = ((sweep.abs() / (PI / 4.0)).ceil() as usize).max(1);
    let w = sweep.abs() / n as f64;
    let lo = phi0.min(phi0 + sweep);
    (0..n)
        .map(|i| {
            let (x0, x1) = (lo + i as f64 * w, lo + (i + 1) as f64 * w);
            let whole = gauss_legendre_8(&speed, x0, x1);
            adaptive(gauss_legendre_8, &speed, x0, x1, whole, 1e-14 * e.a.max(e.b) * w.max(1e-3), 40)
        })
        .sum()
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;

    #[test]
    fn arc_length_of_an_ellipse_matches_a_known_perimeter() {
        // Perimeter of the 2:1 ellipse with a = 2, b = 1: 9.688448220547675...
        let e = Ellipse::new(Point::new(3.0, -1.0), 2.0, 1.0, 0.7);
        assert!((arc_length(&e, 0.3, TAU) - 9.688_448_220_547_676).abs() < 1e-12);
        assert!((arc_length(&e, 1.0, -0.5) - arc_length(&e, 0.5, 0.5)).abs() < 1e-15);
        let thin = Ellipse::new(Point::origin(), 1.0, 1e-3, 0.0);
        // 4 a E(e) for a = 1, b = 1e-3 (mpmath): the flat sides dominate.
        let p = arc_length(&thin, 0.0, TAU);
        assert!((p - 4.000_015_588_104_69).abs() < 1e-9, "{p}");
    }
}
