//! Queries of a closed triangle against a rotated ellipse's open interior.
//!
//! The smoother's curve check rests on them: a quadratic Bézier lies in the
//! triangle of its control points, so a triangle that misses an obstacle
//! proves the whole curve does. A triangle misses a convex ellipse iff no
//! edge enters it and the ellipse is not wholly inside, which, once the
//! edges miss, its centre decides.

use super::{cross, Ellipse, Point};

/// Whether the closed triangle `a b c` misses the open interior of `e`.
///
/// ```
/// use tig_core::geometry::triangle::triangle_is_clear;
/// use tig_core::geometry::{Ellipse, Point};
///
/// let (a, b, c) = (Point::new(0.0, 0.0), Point::new(10.0, 0.0), Point::new(0.0, 10.0));
/// let inside = Ellipse::new(Point::new(2.0, 2.0), 0.5, 0.5, 0.0);
/// let beyond = Ellipse::new(Point::new(8.0, 8.0), 2.0, 2.0, 0.0);
/// assert!(!triangle_is_clear(&inside, &a, &b, &c));
/// assert!(triangle_is_clear(&beyond, &a, &b, &c));
/// ```
pub fn triangle_is_clear(e: &Ellipse, a: &Point, b: &Point, c: &Point) -> bool {
    if e.segment_enters(a, b) || e.segment_enters(b, c) || e.segment_enters(c, a) {
        return false;
    }
    // The edges miss the ellipse, so it is either wholly inside the triangle
    // or wholly outside; its centre tells which. The test is strict: a centre
    // on an edge would mean that edge enters, and a degenerate (flat)
    // triangle has no inside at all.
    !strictly_inside_triangle(&e.center, a, b, c)
}

/// Whether `p` lies strictly inside the triangle `a b c` (either orientation);
/// a flat triangle has no inside.
pub fn strictly_inside_triangle(p: &Point, a: &Point, b: &Point, c: &Point) -> bool {
    let d1 = cross(&(b - a), &(p - a));
    let d2 = cross(&(c - b), &(p - b));
    let d3 = cross(&(a - c), &(p - c));
    (d1 > 0.0 && d2 > 0.0 && d3 > 0.0) || (d1 < 0.0 && d2 < 0.0 && d3 < 0.0)
}

/// Whether the closed triangle `a b c` meets the open interior of `e`: an
/// edge enters it, a corner is inside, or (the edges missing it) it lies
/// wholly inside, which its centre decides. The centre test is closed, so a
/// flat triangle keeps whatever lies on its line; erring that way only ever
/// keeps an obstacle that needs no keeping.
pub fn triangle_touches(e: &Ellipse, a: &Point, b: &Point, c: &Point) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
