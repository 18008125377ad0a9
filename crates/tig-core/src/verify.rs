//! The exact geometric check every returned path goes through: a polyline is
//! valid when it stays inside the bounds and never enters an inflated
//! obstacle by more than [`COLLISION_DEPTH_M`].
//!
//! It deliberately does not use the scene's grid, so that it also catches a
//! bug in the index the planners use: every obstacle whose bounding box meets
//! a segment's box is tested exactly, the boxes found by a sorted sweep
//! ([`crate::geometry::boxes`]) simple enough to check against brute force.

use crate::geometry::boxes::{segment_runs, Aabb, BoxSweep};
use crate::geometry::tolerance::COLLISION_DEPTH_M;
use crate::geometry::{Point, SegmentHit};
use crate::planner::{Budget, Meter, NoPathReason};
use crate::scene::Scene;

/// Box or exact tests between two looks at the deadline and the cancel
/// flag: some hundred microseconds of work.
const TESTS_PER_CHECK: u32 = 4096;

/// Why a polyline fails verification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("segment {segment} enters inflated obstacle {obstacle_id} (from t = {t_in:.6} to {t_out:.6})")]
    Collision { segment: usize, obstacle_idx: usize, obstacle_id: String, t_in: f64, t_out: f64 },
    #[error("vertex {vertex} ({x}, {y}) is outside the bounds")]
    OutOfBounds { vertex: usize, x: f64, y: f64 },
    #[error("vertex {vertex} is not a finite point")]
    NotFinite { vertex: usize },
}

/// Checks a polyline; `Ok` means collision-free and inside the bounds.
///
/// ```
/// use tig_core::geometry::Point;
/// use tig_core::verify::{verify_polyline, Violation};
/// use tig_core::map::{Bounds, Map, Obstacle, ObstacleId};
/// use tig_core::scene::Scene;
///
/// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin.
/// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
/// let map = Map {
///     name: "one".into(),
///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
///     safety_margin: 1.0,
///     obstacles: vec![obstacle],
/// };
/// let scene = Scene::new(map).unwrap();
///
/// let around = [Point::new(10.0, 50.0), Point::new(50.0, 80.0), Point::new(90.0, 50.0)];
/// assert_eq!(verify_polyline(&scene, &around), Ok(()));
/// let through = [Point::new(10.0, 50.0), Point::new(90.0, 50.0)];
/// assert!(matches!(verify_polyline(&scene, &through), Err(Violation::Collision { segment: 0, .. })));
/// ```
pub fn verify_polyline(scene: &Scene, path: &[Point]) -> Result<(), Violation> {
    match verify_metered(scene, path, &mut Meter::unlimited()) {
        Ok(verdict) => verdict,
        Err(reason) => unreachable!("a meter without a budget stopped: {reason}"),
    }
}

/// [`verify_polyline`] within `budget`: the outer `Err` when its deadline
/// passes or its cancel flag is set before the check is done (the work
/// stops within about a millisecond of it), else the verdict.
pub fn verify_polyline_within(
    scene: &Scene,
    path: &[Point],
    budget: &Budget,
) -> Result<Result<(), Violation>, NoPathReason> {
    verify_metered(scene, path, &mut budget.meter(TESTS_PER_CHECK))
}

fn verify_metered(
    scene: &Scene,
    path: &[Point],
    meter: &mut Meter,
) -> Result<Result<(), Violation>, NoPathReason> {
    let b = scene.map().bounds;
    for (vertex, p) in path.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Ok(Err(Violation::NotFinite { vertex }));
        }
        let tol = COLLISION_DEPTH_M;
        if p.x < b.min.x - tol || p.x > b.max.x + tol || p.y < b.min.y - tol || p.y > b.max.y + tol {
            return Ok(Err(Violation::OutOfBounds { vertex, x: p.x, y: p.y }));
        }
    }
    // Shrinking both semi-axes by the allowed depth is the inflated ellipse
    // minus (about) a band of that depth: entering the shrunk ellipse means
    // entering the inflated one by more than the depth.
    let shrunk: Vec<_> =
        scene.inflated().iter().map(|e| e.inflated(-COLLISION_DEPTH_M.min(0.5 * e.a.min(e.b)))).collect();
    // A segment can only enter an ellipse whose box its own box overlaps; the
    // sweep finds those without the scene's grid, which this check must not
    // trust.
    let sweep = BoxSweep::of_ellipses(&shrunk);
    let (mut near, mut hits) = (Vec::new(), Vec::new());
    for (first, points, run_box) in segment_runs(path) {
        meter.spend(sweep.window(run_box.min_x, run_box.max_x, 0.0).len() as u32)?;
        near.clear();
        near.extend(sweep.overlapping(&run_box));
        for (k, w) in points.windows(2).enumerate() {
            meter.spend(near.len() as u32 + 1)?;
            let segment = first + k;
            let seg_box = Aabb::of_segment(w[0].x, w[0].y, w[1].x, w[1].y);
            // Lowest index first, so the obstacle named is the one a plain
            // scan over all of them would name.
            hits.clear();
            hits.extend(near.iter().copied().filter(|&i| sweep.get(i).overlaps(&seg_box)));
            hits.sort_unstable();
            for &obstacle_idx in &hits {
                let e = &shrunk[obstacle_idx];
                if let SegmentHit::Enters { t_in, t_out } = e.segment_hit(&w[0], &w[1]) {
                    return Ok(Err(Violation::Collision {
                        segment,
                        obstacle_idx,
                        obstacle_id: scene.obstacle_id(obstacle_idx).to_string(),
                        t_in,
                        t_out,
                    }));
                }
            }
        }
    }
    Ok(Ok(()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Map, Obstacle, ObstacleId};

    fn one_circle() -> Scene {
        let o = Obstacle { id: ObstacleId::Int(7), x: 50.0, y: 50.0, a: 10.0, b: 10.0, theta: 0.0 };
        Scene::new(Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 0.0,
            obstacles: vec![o],
        })
        .unwrap()
    }

    #[test]
    fn grazing_is_fine_but_a_micrometre_cut_is_not() {
        let s = one_circle();
        let graze = [Point::new(0.0, 60.0), Point::new(100.0, 60.0)];
        assert_eq!(verify_polyline(&s, &graze), Ok(()));
        let shallow = [Point::new(0.0, 60.0 - 5e-7), Point::new(100.0, 60.0 - 5e-7)];
        assert_eq!(verify_polyline(&s, &shallow), Ok(()));
        let cut = [Point::new(0.0, 60.0 - 2e-6), Point::new(100.0, 60.0 - 2e-6)];
        assert!(matches!(verify_polyline(&s, &cut), Err(Violation::Collision { obstacle_idx: 0, .. })));
    }

    proptest::proptest! {
        #[test]
        fn the_box_sweep_names_what_a_scan_of_every_obstacle_names(
            obstacles in proptest::collection::vec(
                (0.0..100.0f64, 0.0..100.0f64, 0.5..15.0f64, 0.5..15.0f64, -3.2..3.2f64), 0..12),
            path in proptest::collection::vec((0.0..100.0f64, 0.0..100.0f64), 2..8),
        ) {
            let s = crate::scene::test_scene(100.0, 1.0, &obstacles);
            let path: Vec<Point> = path.into_iter().map(|(x, y)| Point::new(x, y)).collect();
            let scan = path.windows(2).enumerate().find_map(|(segment, w)| {
                s.inflated().iter().enumerate().find_map(|(i, e)| {
                    let e = e.inflated(-COLLISION_DEPTH_M.min(0.5 * e.a.min(e.b)));
                    e.segment_enters(&w[0], &w[1]).then_some((segment, i))
                })
            });
            let got = match verify_polyline(&s, &path) {
                Ok(()) => None,
                Err(Violation::Collision { segment, obstacle_idx, .. }) => Some((segment, obstacle_idx)),
                Err(other) => panic!("unexpected {other}"),
            };
            proptest::prop_assert_eq!(got, scan);
        }
    }

    #[test]
    fn leaving_the_bounds_is_reported() {
        let s = one_circle();
        let out = [Point::new(1.0, 1.0), Point::new(1.0, -1.0)];
        assert!(matches!(verify_polyline(&s, &out), Err(Violation::OutOfBounds { vertex: 1, .. })));
    }
}
