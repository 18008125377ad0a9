//! A rotated ellipse and its queries: inside test, segment and line
//! intersection, tangent points from an outside point, and distance.
//!
//! Every query maps the world point into the unit-circle frame (translate by
//! the centre, rotate by `-theta`, scale by `1/a`, `1/b`), answers there, and
//! maps the answer back. Translation happens first, in f64, so coordinates of
//! 1e6 m with an ellipse of 0.1 m keep their precision. Nothing assumes
//! `a >= b`.

use super::{cross, Point, Vector};

/// A rotated ellipse: centre, semi-axes along its own x and y axes, and the
/// counter-clockwise rotation of its x axis from the world x axis.
///
/// ```
/// use std::f64::consts::FRAC_PI_2;
/// use tig_core::geometry::{Ellipse, Point, SegmentHit};
///
/// // Semi-axes 4 (local x) and 2 (local y), turned a quarter turn: the long
/// // axis runs along the world y axis.
/// let e = Ellipse::new(Point::new(10.0, 10.0), 4.0, 2.0, FRAC_PI_2);
/// assert!(e.contains(&Point::new(10.0, 13.0)));
/// assert!(!e.contains(&Point::new(13.0, 10.0)));
///
/// // A horizontal segment through the centre is inside from x = 8 to 12.
/// let (p, q) = (Point::new(0.0, 10.0), Point::new(20.0, 10.0));
/// let SegmentHit::Enters { t_in, t_out } = e.segment_hit(&p, &q) else { panic!("it enters") };
/// assert!((t_in - 0.4).abs() < 1e-12 && (t_out - 0.6).abs() < 1e-12);
/// assert_eq!(e.segment_hit(&Point::new(0.0, 0.0), &Point::new(20.0, 0.0)), SegmentHit::Miss);
///
/// // From a point outside, two tangent points on the boundary, one each side.
/// let t = e.tangent_points(&Point::new(10.0, 0.0)).unwrap();
/// // Looking up the y axis from (10, 0), left is toward smaller x.
/// assert!((e.implicit(&t.left) - 1.0).abs() < 1e-12 && t.left.x < t.right.x);
/// assert!(e.tangent_points(&e.center).is_none());
///
/// // Signed distance: positive outside, negative inside.
/// assert!((e.signed_distance(&Point::new(15.0, 10.0)) - 3.0).abs() < 1e-12);
/// assert!((e.signed_distance(&e.center) + 2.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    pub center: Point,
    /// Semi-axis along the ellipse's local x axis, metres (> 0).
    pub a: f64,
    /// Semi-axis along the ellipse's local y axis, metres (> 0).
    pub b: f64,
    /// Rotation of the local x axis, radians counter-clockwise.
    pub theta_rad: f64,
    cos: f64,
    sin: f64,
}

/// How a segment meets the open interior of an ellipse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SegmentHit {
    /// The segment stays outside or only touches the boundary.
    Miss,
    /// The segment is inside on `[t_in, t_out]` (parameters along the segment,
    /// clipped to `[0, 1]`, `t_in < t_out`).
    Enters { t_in: f64, t_out: f64 },
}

/// How an infinite line `p + t * dir` meets the ellipse boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LineIntersection {
    Miss,
    /// The line touches the boundary at one parameter.
    Tangent(f64),
    /// The line crosses the boundary at `t1 < t2`.
    Secant(f64, f64),
}

/// The two tangent points from an outside point. `left` lies to the left of
/// the ray from the viewpoint through the centre, `right` to its right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentPair {
    pub left: Point,
    pub right: Point,
}

impl Ellipse {
    pub fn new(center: Point, a: f64, b: f64, theta_rad: f64) -> Self {
        let (sin, cos) = theta_rad.sin_cos();
        Ellipse { center, a, b, theta_rad, cos, sin }
    }

    /// The same ellipse with both semi-axes increased by `margin` (paper Eq. 1
    /// for the safety margin, Eq. 2 for the virtual ellipse).
    pub fn inflated(&self, margin: f64) -> Self {
        Ellipse { a: self.a + margin, b: self.b + margin, ..*self }
    }

    /// The same ellipse with both semi-axes scaled by `1 + rel`.
    pub fn grown(&self, rel: f64) -> Self {
        Ellipse { a: self.a * (1.0 + rel), b: self.b * (1.0 + rel), ..*self }
    }

    /// World point to the ellipse's local (rotated, unscaled) frame.
    pub fn world_to_local(&self, p: &Point) -> Vector {
        let d = p - self.center;
        Vector::new(self.cos * d.x + self.sin * d.y, -self.sin * d.x + self.cos * d.y)
    }

    /// Local-frame vector back to a world point.
    pub fn local_to_world(&self, v: &Vector) -> Point {
        self.center + Vector::new(self.cos * v.x - self.sin * v.y, self.sin * v.x + self.cos * v.y)
    }

    /// World direction into the local frame (rotation only).
    fn dir_world_to_local(&self, d: &Vector) -> Vector {
        Vector::new(self.cos * d.x + self.sin * d.y, -self.sin * d.x + self.cos * d.y)
    }

    fn world_to_unit(&self, p: &Point) -> Vector {
        let l = self.world_to_local(p);
        Vector::new(l.x / self.a, l.y / self.b)
    }

    fn dir_world_to_unit(&self, d: &Vector) -> Vector {
        let l = self.dir_world_to_local(d);
        Vector::new(l.x / self.a, l.y / self.b)
    }

    fn unit_to_world(&self, u: &Vector) -> Point {
        self.local_to_world(&Vector::new(u.x * self.a, u.y * self.b))
    }

    /// The boundary point at eccentric angle `phi` (local frame parameter).
    pub fn boundary_point(&self, phi: f64) -> Point {
        self.unit_to_world(&Vector::new(phi.cos(), phi.sin()))
    }

    /// The eccentric angle of the boundary point whose ray from the centre
    /// passes through `p`.
    pub fn eccentric_angle(&self, p: &Point) -> f64 {
        let u = self.world_to_unit(p);
        u.y.atan2(u.x)
    }

    /// `(x/a)^2 + (y/b)^2` in the local frame: < 1 inside, 1 on, > 1 outside.
    pub fn implicit(&self, p: &Point) -> f64 {
        self.world_to_unit(p).norm_squared()
    }

    /// Whether `p` is in the open interior.
    pub fn contains(&self, p: &Point) -> bool {
        self.implicit(p) < 1.0
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn bounding_box(&self) -> (Point, Point) {
        let hx = ((self.a * self.cos).powi(2) + (self.b * self.sin).powi(2)).sqrt();
        let hy = ((self.a * self.sin).powi(2) + (self.b * self.cos).powi(2)).sqrt();
        (
            Point::new(self.center.x - hx, self.center.y - hy),
            Point::new(self.center.x + hx, self.center.y + hy),
        )
    }

    /// Where the infinite line `p + t * dir` crosses the boundary.
    pub fn line_intersections(&self, p: &Point, dir: &Vector) -> LineIntersection {
        let u0 = self.world_to_unit(p);
        let d = self.dir_world_to_unit(dir);
        let aa = d.norm_squared();
        if aa == 0.0 {
            return LineIntersection::Miss;
        }
        // |u0 + t d|^2 - 1 = aa (t - t_star)^2 + m, with m evaluated at the
        // closest approach directly rather than as c - b^2/a, which cancels.
        let t_star = -u0.dot(&d) / aa;
        let m = (u0 + d * t_star).norm_squared() - 1.0;
        if m > 0.0 {
            LineIntersection::Miss
        } else if m == 0.0 {
            LineIntersection::Tangent(t_star)
        } else {
            let h = (-m / aa).sqrt();
            LineIntersection::Secant(t_star - h, t_star + h)
        }
    }

    /// How the segment `p`-`q` meets the open interior.
    pub fn segment_hit(&self, p: &Point, q: &Point) -> SegmentHit {
        match self.line_intersections(p, &(q - p)) {
            LineIntersection::Secant(t1, t2) => {
                let t_in = t1.max(0.0);
                let t_out = t2.min(1.0);
                if t_in < t_out {
                    SegmentHit::Enters { t_in, t_out }
                } else {
                    SegmentHit::Miss
                }
            }
            _ => SegmentHit::Miss,
        }
    }

    /// The smallest value of [`Ellipse::implicit`] along the segment `p`-`q`:
    /// how deep the segment reaches, in the unit frame (below 1 is inside).
    pub fn segment_min_implicit(&self, p: &Point, q: &Point) -> f64 {
        let u0 = self.world_to_unit(p);
        let d = self.dir_world_to_unit(&(q - p));
        let aa = d.norm_squared();
        let t = if aa == 0.0 { 0.0 } else { (-u0.dot(&d) / aa).clamp(0.0, 1.0) };
        (u0 + d * t).norm_squared()
    }

    /// The Euclidean distance from the segment `p`-`q` to the ellipse when the
    /// segment stays out of the open interior (0 when it touches), `None`
    /// when it enters.
    ///
    /// Closed form, no iteration beyond at most one [`Ellipse::signed_distance`]:
    /// the distance to a convex set is convex along the line, so its minimum
    /// over the segment is at the clamp of the line's own minimiser. A line
    /// that misses is closest at the foot of the support point facing it, at
    /// the support-function gap; a line that crosses is closest on its chord,
    /// so an outside segment is closest at the end nearer the chord.
    pub fn segment_distance(&self, p: &Point, q: &Point) -> Option<f64> {
        self.segment_distance_within(p, q, f64::INFINITY)
    }

    /// [`Ellipse::segment_distance`] when it is at most `cutoff`; otherwise
    /// some lower bound on it above `cutoff`, found without the iterative
    /// point distance where a cheap bound already proves it.
    pub fn segment_distance_within(&self, p: &Point, q: &Point, cutoff: f64) -> Option<f64> {
        let d = q - p;
        let len2 = d.norm_squared();
        if len2 == 0.0 {
            return (!self.contains(p)).then(|| self.outside_distance_within(p, cutoff));
        }
        match self.line_intersections(p, &d) {
            LineIntersection::Secant(t1, t2) => {
                if t2 <= 0.0 {
                    Some(self.outside_distance_within(p, cutoff))
                } else if t1 >= 1.0 {
                    Some(self.outside_distance_within(q, cutoff))
                } else {
                    None
                }
            }
            LineIntersection::Tangent(_) | LineIntersection::Miss => {
                let n = Vector::new(-d.y, d.x) / len2.sqrt();
                let n = if n.dot(&(p - self.center)) < 0.0 { -n } else { n };
                let nl = self.dir_world_to_local(&n);
                let (sx, sy) = (self.a * nl.x, self.b * nl.y);
                let h = (sx * sx + sy * sy).sqrt();
                // The line's gap bounds every point of it from below.
                let gap = (n.dot(&(p - self.center)) - h).max(0.0);
                if gap > cutoff {
                    return Some(gap);
                }
                let support = self.local_to_world(&Vector::new(self.a * sx / h, self.b * sy / h));
                let t = (support - p).dot(&d) / len2;
                if t <= 0.0 {
                    Some(self.outside_distance_within(p, cutoff))
                } else if t >= 1.0 {
                    Some(self.outside_distance_within(q, cutoff))
                } else {
                    Some(gap)
                }
            }
        }
    }

    /// The distance from a point outside (or on) the boundary, exact when at
    /// most `cutoff`. Before any bisection it tries the support-line bound:
    /// with `u` the point in the unit frame, the tangent line at the boundary
    /// point `u / |u|` separates the point from the ellipse by
    /// `|u| (|u| - 1) / |(u_x / a, u_y / b)|`, which is exact at the axis ends
    /// and tight near the boundary, where clearance is decided.
    fn outside_distance_within(&self, p: &Point, cutoff: f64) -> f64 {
        let u = self.world_to_unit(p);
        let r = u.norm();
        let lower = r * (r - 1.0) / (u.x / self.a).hypot(u.y / self.b);
        if lower > cutoff {
            lower
        } else {
            self.signed_distance(p).max(0.0)
        }
    }

    /// Whether the segment enters the open interior.
    pub fn segment_enters(&self, p: &Point, q: &Point) -> bool {
        matches!(self.segment_hit(p, q), SegmentHit::Enters { .. })
    }

    /// The two tangent points from `p`, or `None` when `p` is inside or on the
    /// boundary (no tangent line leaves the ellipse from there).
    pub fn tangent_points(&self, p: &Point) -> Option<TangentPair> {
        let u = self.world_to_unit(p);
        let rho2 = u.norm_squared();
        if rho2 <= 1.0 {
            return None;
        }
        // In the unit frame the tangent points are where the circle meets the
        // polar line of u: t = (u +- perp(u) sqrt(rho2 - 1)) / rho2.
        let s = (rho2 - 1.0).sqrt();
        let perp = Vector::new(-u.y, u.x);
        let t1 = (u + perp * s) / rho2;
        let t2 = (u - perp * s) / rho2;
        let (p1, p2) = (self.unit_to_world(&t1), self.unit_to_world(&t2));
        // Scaling and rotation keep orientation, so the side test can be done
        // in the world frame once.
        let to_center = self.center - p;
        if cross(&to_center, &(p1 - p)) > 0.0 {
            Some(TangentPair { left: p1, right: p2 })
        } else {
            Some(TangentPair { left: p2, right: p1 })
        }
    }

    /// Signed Euclidean distance from `p` to the boundary: positive outside,
    /// negative inside. Uses Eberly's robust bisection, exact to rounding for
    /// any axis ratio.
    pub fn signed_distance(&self, p: &Point) -> f64 {
        let l = self.world_to_local(p);
        let (e0, e1, y0, y1) = if self.a >= self.b {
            (self.a, self.b, l.x.abs(), l.y.abs())
        } else {
            (self.b, self.a, l.y.abs(), l.x.abs())
        };
        let d = distance_first_quadrant(e0, e1, y0, y1);
        if self.contains(p) {
            -d
        } else {
            d
        }
    }

    /// The closest boundary point to `p`.
    pub fn closest_boundary_point(&self, p: &Point) -> Point {
        let l = self.world_to_local(p);
        let swap = self.a < self.b;
        let (e0, e1, y0, y1) = if swap { (self.b, self.a, l.y, l.x) } else { (self.a, self.b, l.x, l.y) };
        let (x0, x1) = closest_first_quadrant(e0, e1, y0.abs(), y1.abs());
        let (x0, x1) = (x0.copysign(y0), x1.copysign(y1));
        let local = if swap { Vector::new(x1, x0) } else { Vector::new(x0, x1) };
        self.local_to_world(&local)
    }
}

fn distance_first_quadrant(e0: f64, e1: f64, y0: f64, y1: f64) -> f64 {
    let (x0, x1) = closest_first_quadrant(e0, e1, y0, y1);
    ((x0 - y0).powi(2) + (x1 - y1).powi(2)).sqrt()
}

/// Closest point on the ellipse `(x0/e0)^2 + (x1/e1)^2 = 1` (e0 >= e1 > 0) to
/// `(y0, y1)` with `y0, y1 >= 0` (D. Eberly, "Distance from a Point to an
/// Ellipse, an Ellipsoid, or a Hyperellipsoid").
fn closest_first_quadrant(e0: f64, e1: f64, y0: f64, y1: f64) -> (f64, f64) {
    if y1 > 0.0 {
        if y0 > 0.0 {
            let z0 = y0 / e0;
            let z1 = y1 / e1;
            let g = z0 * z0 + z1 * z1 - 1.0;
            if g != 0.0 {
                let r0 = (e0 / e1).powi(2);
                // r0 - 1 without the cancellation of nearly equal axes.
                let r0m1 = (e0 - e1) * (e0 + e1) / (e1 * e1);
                let u = if g > 0.0 {
                    newton_root_outside(r0, r0m1, z0, z1)
                } else {
                    bisect_root(r0, r0m1, z0, z1, g)
                };
                (r0 * y0 / (u + r0m1), y1 / u)
            } else {
                (y0, y1)
            }
        } else {
            (0.0, e1)
        }
    } else {
        let numer0 = e0 * y0;
        let denom0 = e0 * e0 - e1 * e1;
        if numer0 < denom0 {
            let xde0 = numer0 / denom0;
            (e0 * xde0, e1 * (1.0 - xde0 * xde0).max(0.0).sqrt())
        } else {
            (e0, 0.0)
        }
    }
}

/// The root of [`bisect_root`]'s function for a point outside (`g > 0`), by
/// Newton's method from `u = 1`, where the function equals `g > 0`. The
/// function is convex and decreasing in `u > 0`, so every Newton step lands
/// left of the root and the iterates climb to it monotonically: no bracket
/// to keep, a few steps instead of bisection's fifty or more. A step that no
/// longer moves `u` (or, by rounding, would pass the root) ends it.
fn newton_root_outside(r0: f64, r0m1: f64, z0: f64, z1: f64) -> f64 {
    let n0 = r0 * z0;
    let mut u = 1.0f64;
    for _ in 0..200 {
        let (d0, d1) = (u + r0m1, u);
        let (ratio0, ratio1) = (n0 / d0, z1 / d1);
        let g = ratio0 * ratio0 + ratio1 * ratio1 - 1.0;
        if g <= 0.0 {
            break;
        }
        let slope = -2.0 * (ratio0 * ratio0 / d0 + ratio1 * ratio1 / d1);
        let next = u - g / slope;
        if next.partial_cmp(&u) != Some(std::cmp::Ordering::Greater) || next.is_infinite() {
            break;
        }
        u = next;
    }
    u
}

/// The root `u = s + 1` of Eberly's `G(s) = (r0 z0 / (s + r0))^2 + (z1 / (s + 1))^2 - 1`,
/// by bisection in `u` rather than `s`. For interior points next to the major
/// axis the root has `s` within about `z1` of -1, where `s + 1` computed from
/// `s` keeps only a digit or two and the closest point (`y1 / (s + 1)`) and
/// the distance come out metres wrong; `u` itself keeps full relative
/// precision however small it is.
fn bisect_root(r0: f64, r0m1: f64, z0: f64, z1: f64, g: f64) -> f64 {
    let n0 = r0 * z0;
    let mut u0 = z1;
    let mut u1 = if g < 0.0 { 1.0 } else { n0.hypot(z1) };
    let mut u = 0.0;
    // Halving from width 1 down to the spacing of doubles near a root as
    // small as 1e-300 takes about 2100 steps; in practice it stops far
    // sooner, when the midpoint no longer moves.
    for _ in 0..2200 {
        u = 0.5 * (u0 + u1);
        if u == u0 || u == u1 {
            break;
        }
        let ratio0 = n0 / (u + r0m1);
        let ratio1 = z1 / u;
        let g = ratio0 * ratio0 + ratio1 * ratio1 - 1.0;
        if g > 0.0 {
            u0 = u;
        } else if g < 0.0 {
            u1 = u;
        } else {
            break;
        }
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn circle(r: f64) -> Ellipse {
        Ellipse::new(Point::origin(), r, r, 0.0)
    }

    #[test]
    fn contains_respects_rotation() {
        let e = Ellipse::new(Point::new(10.0, 5.0), 4.0, 1.0, FRAC_PI_2);
        assert!(e.contains(&Point::new(10.0, 8.5)));
        assert!(!e.contains(&Point::new(13.0, 5.0)));
        assert!(!e.contains(&Point::new(10.0, 9.0)), "the boundary is not interior");
    }

    #[test]
    fn segment_through_circle_has_known_parameters() {
        let e = circle(1.0);
        match e.segment_hit(&Point::new(-2.0, 0.0), &Point::new(2.0, 0.0)) {
            SegmentHit::Enters { t_in, t_out } => {
                assert!((t_in - 0.25).abs() < 1e-15 && (t_out - 0.75).abs() < 1e-15);
            }
            SegmentHit::Miss => panic!("expected a hit"),
        }
        assert_eq!(e.segment_hit(&Point::new(-2.0, 1.0), &Point::new(2.0, 1.0)), SegmentHit::Miss);
        assert_eq!(e.segment_hit(&Point::new(-3.0, 0.0), &Point::new(-1.0, 0.0)), SegmentHit::Miss);
    }

    #[test]
    fn tangent_points_of_unit_circle_from_two() {
        let e = circle(1.0);
        let t = e.tangent_points(&Point::new(2.0, 0.0)).unwrap();
        // cos(angle) = 1/2 -> tangent points at (1/2, +-sqrt(3)/2). Looking from
        // (2, 0) toward the origin (the -x direction), left is -y.
        assert!((t.left - Point::new(0.5, -(3f64).sqrt() / 2.0)).norm() < 1e-15);
        assert!((t.right - Point::new(0.5, (3f64).sqrt() / 2.0)).norm() < 1e-15);
        assert!(e.tangent_points(&Point::new(0.5, 0.0)).is_none());
        assert!(e.tangent_points(&Point::new(1.0, 0.0)).is_none());
    }

    #[test]
    fn distance_known_answers() {
        let e = Ellipse::new(Point::new(1.0, 2.0), 3.0, 1.0, 0.0);
        assert!((e.signed_distance(&Point::new(6.0, 2.0)) - 2.0).abs() < 1e-12);
        assert!((e.signed_distance(&Point::new(1.0, 5.0)) - 2.0).abs() < 1e-12);
        assert!((e.signed_distance(&Point::new(1.0, 2.5)) + 0.5).abs() < 1e-12);
        // a < b is the same shape rotated by 90 degrees.
        let f = Ellipse::new(Point::new(1.0, 2.0), 1.0, 3.0, FRAC_PI_2);
        for p in [Point::new(6.0, 2.0), Point::new(3.0, 4.0), Point::new(0.5, 2.2)] {
            assert!((e.signed_distance(&p) - f.signed_distance(&p)).abs() < 1e-9);
        }
    }

    #[test]
    fn segment_distance_known_answers() {
        let e = Ellipse::new(Point::new(1.0, 2.0), 3.0, 1.0, 0.0);
        let d =
            |p: (f64, f64), q: (f64, f64)| e.segment_distance(&Point::new(p.0, p.1), &Point::new(q.0, q.1));
        // Foot of the support point inside the segment: the line's gap.
        assert!((d((-9.0, 5.0), (9.0, 5.0)).unwrap() - 2.0).abs() < 1e-12);
        // The line misses, but the foot lies beyond the segment's end.
        assert!(
            (d((6.0, 2.5), (9.0, 2.5)).unwrap() - e.signed_distance(&Point::new(6.0, 2.5))).abs() < 1e-12
        );
        // The line crosses, the segment stops short: the nearer end counts.
        assert!((d((9.0, 2.0), (6.0, 2.0)).unwrap() - 2.0).abs() < 1e-12);
        // Touching is distance 0; crossing or starting inside is None.
        assert!(d((-9.0, 3.0), (9.0, 3.0)).unwrap().abs() < 1e-12);
        assert_eq!(d((-9.0, 2.0), (9.0, 2.0)), None);
        assert_eq!(d((1.0, 2.0), (9.0, 9.0)), None);
        assert!((d((6.0, 2.0), (6.0, 2.0)).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(d((1.0, 2.0), (1.0, 2.0)), None);
    }

    #[test]
    fn interior_points_next_to_the_major_axis() {
        // Inside the evolute (|x| < (a^2 - b^2) / a) the nearest boundary
        // points of (x, 0) are at x' = a^2 x / (a^2 - b^2), at distance
        // b sqrt(1 - x^2 / (a^2 - b^2)). Bisecting in s = u - 1 once got
        // points within 1e-11 of the axis wrong by metres (-15.4 for -21.56
        // here), which is exactly where the deepest point of a segment
        // crossing the ellipse lies.
        let (a, b) = (29.311106700055426, 21.57154391988491);
        let e = Ellipse::new(Point::new(13.6, 82.9), a, b, 0.36453737261144836);
        let x = -0.5648809155139;
        let want = -b * (1.0 - x * x / (a * a - b * b)).sqrt();
        for y in [0.0, 3e-15, -1e-14, 1e-13, -1e-12, 1e-10, 1e-8] {
            let p = e.local_to_world(&Vector::new(x, y));
            let got = e.signed_distance(&p);
            assert!((got - want).abs() < 1e-8, "y = {y:e}: {got} vs {want}");
            let c = e.closest_boundary_point(&p);
            assert!((e.implicit(&c) - 1.0).abs() < 1e-12 && ((c - p).norm() + got).abs() < 1e-8);
        }
    }

    #[test]
    fn extreme_scale_stays_consistent() {
        // A 0.1 m by 100 m wall at 1e6 m from the origin.
        let e = Ellipse::new(Point::new(1e6, -1e6), 100.0, 0.1, 0.3);
        let p = Point::new(1e6 + 150.0, -1e6 + 40.0);
        let t = e.tangent_points(&p).unwrap();
        for tp in [t.left, t.right] {
            assert!((e.implicit(&tp) - 1.0).abs() < 1e-9);
            // The tangent line at tp is perpendicular to the gradient there.
            let l = e.world_to_local(&tp);
            let grad = e.dir_world_to_local(&(tp - p));
            assert!((l.x / (e.a * e.a) * grad.x + l.y / (e.b * e.b) * grad.y).abs() < 1e-6);
        }
    }

    fn brute_distance(e: &Ellipse, p: &Point) -> f64 {
        let n = 20000;
        let mut best = f64::INFINITY;
        for i in 0..n {
            let phi = 2.0 * PI * i as f64 / n as f64;
            best = best.min((e.boundary_point(phi) - p).norm());
        }
        best
    }

    fn arb_ellipse() -> impl Strategy<Value = Ellipse> {
        (-1e3..1e3f64, -1e3..1e3f64, 0.1..50.0f64, 0.1..50.0f64, -PI..PI)
            .prop_map(|(x, y, a, b, th)| Ellipse::new(Point::new(x, y), a, b, th))
    }

    fn arb_point_near(e: Ellipse) -> impl Strategy<Value = (Ellipse, Point)> {
        let r = e.a.max(e.b) * 3.0;
        (-r..r, -r..r).prop_map(move |(dx, dy)| (e, e.center + Vector::new(dx, dy)))
    }

    proptest! {
        #[test]
        fn signed_distance_matches_brute_force((e, p) in arb_ellipse().prop_flat_map(arb_point_near)) {
            let exact = e.signed_distance(&p);
            let brute = brute_distance(&e, &p);
            // The sampled boundary overestimates by at most the chord sagitta.
            let step = 2.0 * PI * e.a.max(e.b) / 20000.0;
            prop_assert!(exact.abs() <= brute + 1e-9);
            prop_assert!(brute - exact.abs() <= step);
            prop_assert_eq!(exact < 0.0, e.contains(&p));
        }

        #[test]
        fn segment_hit_matches_sampling((e, p) in arb_ellipse().prop_flat_map(arb_point_near),
                                        (dx, dy) in (-200.0..200.0f64, -200.0..200.0f64)) {
            let q = p + Vector::new(dx, dy);
            let n = 4000;
            let sampled_inside = (0..=n).any(|i| e.implicit(&(p + (q - p) * (i as f64 / n as f64))) < 1.0 - 1e-9);
            match e.segment_hit(&p, &q) {
                SegmentHit::Enters { t_in, t_out } => {
                    let mid = p + (q - p) * (0.5 * (t_in + t_out));
                    prop_assert!(e.implicit(&mid) < 1.0);
                }
                SegmentHit::Miss => prop_assert!(!sampled_inside),
            }
        }

        #[test]
        fn segment_distance_matches_sampling((e, p) in arb_ellipse().prop_flat_map(arb_point_near),
                                             (dx, dy) in (-200.0..200.0f64, -200.0..200.0f64)) {
            let q = p + Vector::new(dx, dy);
            let n = 2000;
            let sampled = (0..=n)
                .map(|i| e.signed_distance(&(p + (q - p) * (i as f64 / n as f64))))
                .fold(f64::INFINITY, f64::min);
            match e.segment_distance(&p, &q) {
                Some(got) => {
                    prop_assert!(!e.segment_enters(&p, &q));
                    // Exact minimum <= every sample; signed distance is
                    // 1-Lipschitz, so the nearest sample is within half a step.
                    prop_assert!(got >= 0.0 && got <= sampled.max(0.0) + 1e-9, "{} vs {}", got, sampled);
                    prop_assert!(sampled - got <= 0.5 * (q - p).norm() / n as f64 + 1e-9, "{} vs {}", got, sampled);
                }
                None => prop_assert!(e.segment_enters(&p, &q)),
            }
        }

        #[test]
        fn segment_distance_within_is_exact_below_the_cutoff_and_a_bound_above(
            (e, p) in arb_ellipse().prop_flat_map(arb_point_near),
            (dx, dy) in (-200.0..200.0f64, -200.0..200.0f64),
            cutoff in 0.0..100.0f64,
        ) {
            let q = p + Vector::new(dx, dy);
            let exact = e.segment_distance(&p, &q);
            let within = e.segment_distance_within(&p, &q, cutoff);
            prop_assert_eq!(exact.is_some(), within.is_some());
            if let (Some(exact), Some(within)) = (exact, within) {
                if exact <= cutoff {
                    prop_assert_eq!(within, exact);
                } else {
                    prop_assert!(within > cutoff && within <= exact + 1e-9, "{} vs {}", within, exact);
                }
            }
        }

        #[test]
        fn newton_outside_matches_bisection(
            e1 in 1e-2..1e2f64,
            ratio in 1.0..1e3f64,
            (y0, y1) in (0.0..1.0f64, 0.0..1.0f64),
            far in 1e-9..1e3f64,
        ) {
            // A first-quadrant point outside the ellipse, from just off the
            // boundary to a thousand axes away, for axis ratios up to 1000.
            let e0 = e1 * ratio;
            let dir = (y0 / e0).hypot(y1 / e1);
            prop_assume!(y0 > 0.0 && y1 > 0.0 && dir > 0.0);
            let (y0, y1) = (y0 / dir * (1.0 + far), y1 / dir * (1.0 + far));
            let (z0, z1) = (y0 / e0, y1 / e1);
            let g = z0 * z0 + z1 * z1 - 1.0;
            prop_assume!(g > 0.0);
            let r0 = (e0 / e1).powi(2);
            let r0m1 = (e0 - e1) * (e0 + e1) / (e1 * e1);
            let newton = newton_root_outside(r0, r0m1, z0, z1);
            let bisect = bisect_root(r0, r0m1, z0, z1, g);
            prop_assert!((newton - bisect).abs() <= 1e-12 * bisect, "{} vs {}", newton, bisect);
        }

        #[test]
        fn tangent_lines_touch_without_entering((e, p) in arb_ellipse().prop_flat_map(arb_point_near)) {
            prop_assume!(e.implicit(&p) > 1.0 + 1e-6);
            let t = e.tangent_points(&p).unwrap();
            for tp in [t.left, t.right] {
                prop_assert!((e.implicit(&tp) - 1.0).abs() < 1e-9);
                // Extending the tangent beyond its point never enters the slightly
                // shrunken ellipse.
                let beyond = tp + (tp - p) * 2.0;
                prop_assert!(!e.grown(-1e-7).segment_enters(&p, &beyond));
            }
            let c = e.center - p;
            prop_assert!(cross(&c, &(t.left - p)) > 0.0);
            prop_assert!(cross(&c, &(t.right - p)) < 0.0);
        }
    }
}
