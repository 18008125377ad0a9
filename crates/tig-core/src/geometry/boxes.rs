//! Axis-aligned boxes in plain numbers and a sweep index over them, for the
//! loops that test every (segment, ellipse) pair of a path: the exact
//! verifier and the clearance measure. Both must stay independent of the
//! scene's grid index, so they narrow their pairs with this instead: two
//! binary searches on the boxes' left edges, then a box test of a few flops
//! before any ellipse query. The smoother's obstacle prefilter uses the same
//! boxes (of control triangles and of ellipses).

use super::{Ellipse, Point};

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min_x: f64,
    pub min_y: f64,
    pub max_x: f64,
    pub max_y: f64,
}

impl Aabb {
    pub fn of_ellipse(e: &Ellipse) -> Aabb {
        let (lo, hi) = e.bounding_box();
        Aabb { min_x: lo.x, min_y: lo.y, max_x: hi.x, max_y: hi.y }
    }

    /// The box of the segment from `(ax, ay)` to `(bx, by)`.
    pub fn of_segment(ax: f64, ay: f64, bx: f64, by: f64) -> Aabb {
        Aabb { min_x: ax.min(bx), min_y: ay.min(by), max_x: ax.max(bx), max_y: ay.max(by) }
    }

    /// Distance between the boxes (0 when they overlap): a lower bound on the
    /// distance between anything inside them.
    pub fn distance(&self, o: &Aabb) -> f64 {
        let dx = (o.min_x - self.max_x).max(self.min_x - o.max_x).max(0.0);
        let dy = (o.min_y - self.max_y).max(self.min_y - o.max_y).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }

    /// The box of `points` (an empty slice gives an empty, inverted box).
    pub fn of_points(points: &[Point]) -> Aabb {
        points.iter().fold(
            Aabb {
                min_x: f64::INFINITY,
                min_y: f64::INFINITY,
                max_x: f64::NEG_INFINITY,
                max_y: f64::NEG_INFINITY,
            },
            |b, p| Aabb {
                min_x: b.min_x.min(p.x),
                min_y: b.min_y.min(p.y),
                max_x: b.max_x.max(p.x),
                max_y: b.max_y.max(p.y),
            },
        )
    }

    /// The box of the triangle `a b c`.
    pub fn of_triangle(a: &Point, b: &Point, c: &Point) -> Aabb {
        Aabb {
            min_x: a.x.min(b.x).min(c.x),
            min_y: a.y.min(b.y).min(c.y),
            max_x: a.x.max(b.x).max(c.x),
            max_y: a.y.max(b.y).max(c.y),
        }
    }

    /// The centre of the box.
    pub fn center(&self) -> Point {
        Point::new((self.min_x + self.max_x) * 0.5, (self.min_y + self.max_y) * 0.5)
    }

    /// Whether the closed boxes may share a point: [`Aabb::overlaps`], except
    /// that a NaN coordinate counts as overlapping, so a conservative reject
    /// test never drops a box it cannot compare.
    pub fn may_overlap(&self, o: &Aabb) -> bool {
        !(self.max_x < o.min_x || self.min_x > o.max_x || self.max_y < o.min_y || self.min_y > o.max_y)
    }

    /// Whether the closed boxes share a point.
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min_x <= o.max_x && o.min_x <= self.max_x && self.min_y <= o.max_y && o.min_y <= self.max_y
    }
}

/// Boxes ordered by their left edge.
#[derive(Debug, Clone)]
pub struct BoxSweep {
    boxes: Vec<Aabb>,
    /// Box indices in increasing `min_x`, and those `min_x` values.
    order: Vec<usize>,
    sorted_min_x: Vec<f64>,
    /// The widest box: a box reaching `lo` in x starts no further left than
    /// `lo - max_width`.
    max_width: f64,
}

impl BoxSweep {
    pub fn new(boxes: Vec<Aabb>) -> BoxSweep {
        let mut order: Vec<usize> = (0..boxes.len()).collect();
        order.sort_by(|&i, &j| boxes[i].min_x.total_cmp(&boxes[j].min_x));
        let sorted_min_x = order.iter().map(|&i| boxes[i].min_x).collect();
        let max_width = boxes.iter().map(|b| b.max_x - b.min_x).fold(0.0, f64::max);
        BoxSweep { boxes, order, sorted_min_x, max_width }
    }

    pub fn of_ellipses(ellipses: &[Ellipse]) -> BoxSweep {
        BoxSweep::new(ellipses.iter().map(Aabb::of_ellipse).collect())
    }

    /// The box with index `i` (its position in the vector given to `new`).
    pub fn get(&self, i: usize) -> &Aabb {
        &self.boxes[i]
    }

    /// Indices of the boxes that may come within `margin` of the x-range
    /// `[lo, hi]`: a superset, in no useful order; `margin` may be infinite.
    pub fn window(&self, lo: f64, hi: f64, margin: f64) -> &[usize] {
        let start = self.sorted_min_x.partition_point(|&x| x < lo - margin - self.max_width);
        let end = self.sorted_min_x.partition_point(|&x| x <= hi + margin);
        &self.order[start..end.max(start)]
    }

    /// Indices of the boxes that overlap `b`.
    pub fn overlapping<'a>(&'a self, b: &'a Aabb) -> impl Iterator<Item = usize> + 'a {
        self.window(b.min_x, b.max_x, 0.0).iter().copied().filter(move |&i| self.boxes[i].overlaps(b))
    }
}

/// Segments per run in [`segment_runs`]: at the 1 m sampling of a smoothed
/// path a run spans about as far as an obstacle, so its candidate list is
/// short, and there are few enough runs that finding the lists is cheap.
pub const RUN_SEGMENTS: usize = 16;

/// The path cut into runs of at most [`RUN_SEGMENTS`] consecutive segments:
/// `(index of the run's first segment, the run's points, their box)`. Pair
/// loops find the boxes near a run once and test its segments against those
/// alone, since neighbouring segments share their nearby obstacles.
pub fn segment_runs(path: &[Point]) -> impl Iterator<Item = (usize, &[Point], Aabb)> {
    let segments = path.len().saturating_sub(1);
    (0..segments).step_by(RUN_SEGMENTS).map(move |first| {
        let points = &path[first..=(first + RUN_SEGMENTS).min(segments)];
        (first, points, Aabb::of_points(points))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_box() -> impl Strategy<Value = Aabb> {
        (-100.0..100.0f64, -100.0..100.0f64, 0.0..40.0f64, 0.0..40.0f64).prop_map(|(x, y, w, h)| Aabb {
            min_x: x,
            min_y: y,
            max_x: x + w,
            max_y: y + h,
        })
    }

    proptest! {
        #[test]
        fn the_sweep_finds_every_box_brute_force_finds(
            boxes in prop::collection::vec(arb_box(), 0..30),
            query in arb_box(),
            margin in 0.0..20.0f64,
        ) {
            let sweep = BoxSweep::new(boxes.clone());
            let mut got: Vec<usize> = sweep.overlapping(&query).collect();
            got.sort();
            let want: Vec<usize> = (0..boxes.len()).filter(|&i| boxes[i].overlaps(&query)).collect();
            prop_assert_eq!(got, want);
            let window = sweep.window(query.min_x, query.max_x, margin);
            for (i, b) in boxes.iter().enumerate() {
                if b.distance(&query) <= margin {
                    prop_assert!(window.contains(&i), "box {} within the margin but outside the window", i);
                }
            }
        }
    }

    #[test]
    fn runs_cover_every_segment_once() {
        let path: Vec<Point> = (0..40).map(|i| Point::new(i as f64, (i * i) as f64)).collect();
        let mut next = 0;
        for (first, points, b) in segment_runs(&path) {
            assert_eq!(first, next);
            assert!(points.len() >= 2 && points.len() <= RUN_SEGMENTS + 1);
            assert_eq!(points, &path[first..first + points.len()]);
            assert!(points.iter().all(|p| b.overlaps(&Aabb::of_segment(p.x, p.y, p.x, p.y))));
            next = first + points.len() - 1;
        }
        assert_eq!(next, path.len() - 1);
        assert_eq!(segment_runs(&path[..1]).count(), 0);
    }

    #[test]
    fn distance_and_overlap() {
        let a = Aabb { min_x: 0.0, min_y: 0.0, max_x: 1.0, max_y: 1.0 };
        let b = Aabb { min_x: 4.0, min_y: 5.0, max_x: 6.0, max_y: 6.0 };
        assert_eq!(a.distance(&b), 5.0);
        assert!(!a.overlaps(&b));
        let touching = Aabb { min_x: 1.0, min_y: 1.0, max_x: 2.0, max_y: 2.0 };
        assert!(a.overlaps(&touching) && a.distance(&touching) == 0.0);
    }
}
