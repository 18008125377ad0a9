//! Plane geometry for the planner: points, rotated ellipses, and the one
//! tolerance policy every query shares.
//!
//! Shapes are plain data; each query is written once in the ellipse's local
//! frame (or the unit-circle frame it scales to) and the world-frame entry
//! point transforms in and out, in the manner of parry's shape queries.

pub mod bezier;
pub mod bitangent;
pub mod boxes;
pub mod ellipse;
pub mod offset;
pub mod tolerance;
pub mod triangle;

pub use bezier::QuadBezier;
pub use ellipse::{Ellipse, LineIntersection, SegmentHit, TangentPair};

/// A position in the plane, metres.
///
/// ```
/// use tig_core::geometry::{point_segment_distance, Point};
///
/// let p = Point::new(3.0, 4.0);
/// assert_eq!((p - Point::origin()).norm(), 5.0);
/// assert_eq!(point_segment_distance(&p, &Point::new(0.0, 0.0), &Point::new(10.0, 0.0)), 4.0);
/// ```
pub type Point = nalgebra::Point2<f64>;
/// A displacement in the plane, metres.
pub type Vector = nalgebra::Vector2<f64>;

/// The z component of the 3D cross product: positive when `v` turns left of `u`.
pub fn cross(u: &Vector, v: &Vector) -> f64 {
    u.x * v.y - u.y * v.x
}

/// Shortest distance from `p` to the segment `a`-`b`.
pub fn point_segment_distance(p: &Point, a: &Point, b: &Point) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}
