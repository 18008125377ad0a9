//! The exact geometric check every returned path goes through: a polyline is
//! valid when it stays inside the bounds and keeps its clearance from every
//! obstacle, to within [`COLLISION_DEPTH_M`]. What the clearance is depends
//! on the scene's model: under [`Clearance::Eq1`] the polyline must not
//! enter an Eq. 1 ellipse; under [`Clearance::Offset`] the exact distance
//! from every segment to every real ellipse must be at least the required
//! clearance (the safety margin, or less beside an endpoint that is itself
//! closer, see [`Scene::for_query`]). The planners' shapes are not consulted
//! under offset: a cover that failed to cover would be caught here.
//!
//! It deliberately does not use the scene's grid, so that it also catches a
//! bug in the index the planners use: every obstacle whose bounding box meets
//! a segment's box is tested exactly, the boxes found by a sorted sweep
//! ([`crate::geometry::boxes`]) simple enough to check against brute force.

use crate::geometry::boxes::{segment_runs, Aabb, BoxSweep};
use crate::geometry::tolerance::COLLISION_DEPTH_M;
use crate::geometry::{Ellipse, Point, SegmentHit};
use crate::map::Clearance;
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
    /// Under [`Clearance::Offset`]: the segment comes closer to the real
    /// obstacle than its required clearance (`distance_m` is negative when
    /// it enters the obstacle itself).
    #[error("segment {segment} comes within {distance_m:.6} m of obstacle {obstacle_id}, closer than the required {required_m} m")]
    TooClose { segment: usize, obstacle_idx: usize, obstacle_id: String, distance_m: f64, required_m: f64 },
    #[error("vertex {vertex} ({x}, {y}) is outside the bounds")]
    OutOfBounds { vertex: usize, x: f64, y: f64 },
    #[error("vertex {vertex} is not a finite point")]
    NotFinite { vertex: usize },
}

impl Violation {
    /// The obstacle a collision or a too-close pass names (scene order).
    pub fn obstacle_idx(&self) -> Option<usize> {
        match self {
            Violation::Collision { obstacle_idx, .. } | Violation::TooClose { obstacle_idx, .. } => {
                Some(*obstacle_idx)
            }
            Violation::OutOfBounds { .. } | Violation::NotFinite { .. } => None,
        }
    }
}

/// Checks a polyline; `Ok` means collision-free and inside the bounds.
///
/// ```
/// use tig_core::geometry::Point;
/// use tig_core::verify::{verify_polyline, Violation};
/// use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
/// use tig_core::scene::Scene;
///
/// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin.
/// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
/// let map = Map {
///     name: "one".into(),
///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
///     safety_margin: 1.0,
///     clearance: Clearance::Eq1,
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
    if scene.clearance() == Clearance::Offset {
        return verify_offset(scene, path, meter);
    }
    // Shrinking both semi-axes by the allowed depth is the inflated ellipse
    // minus (about) a band of that depth: entering the shrunk ellipse means
    // entering the inflated one by more than the depth.
    // Under Eq. 1 each obstacle has one shape, its inflated ellipse.
    let shrunk: Vec<_> =
        scene.shapes().iter().map(|e| e.inflated(-COLLISION_DEPTH_M.min(0.5 * e.a.min(e.b)))).collect();
    let sweep = BoxSweep::of_ellipses(&shrunk);
    first_violation(path, &sweep, meter, |segment, shape, p, q| {
        let SegmentHit::Enters { t_in, t_out } = shrunk[shape].segment_hit(p, q) else { return None };
        let obstacle_idx = scene.shape_obstacle(shape);
        let obstacle_id = scene.obstacle_id(obstacle_idx).to_string();
        Some(Violation::Collision { segment, obstacle_idx, obstacle_id, t_in, t_out })
    })
}

/// The offset check: the exact distance from each segment to each real
/// ellipse whose box, grown by its required clearance, meets the segment's.
fn verify_offset(
    scene: &Scene,
    path: &[Point],
    meter: &mut Meter,
) -> Result<Result<(), Violation>, NoPathReason> {
    let real: Vec<Ellipse> = scene.map().obstacles.iter().map(|o| o.ellipse()).collect();
    let boxes = real
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let b = Aabb::of_ellipse(e);
            let r = scene.required_clearance(i);
            Aabb { min_x: b.min_x - r, min_y: b.min_y - r, max_x: b.max_x + r, max_y: b.max_y + r }
        })
        .collect();
    first_violation(path, &BoxSweep::new(boxes), meter, |segment, obstacle_idx, p, q| {
        let required_m = scene.required_clearance(obstacle_idx);
        let e = &real[obstacle_idx];
        let distance_m = match e.segment_distance_within(p, q, required_m) {
            Some(d) if d >= required_m - COLLISION_DEPTH_M => return None,
            Some(d) => d,
            // Inside the real ellipse: within the depth of its boundary is
            // still touching (a zero clearance allows it).
            None => {
                let shrunk = e.inflated(-COLLISION_DEPTH_M.min(0.5 * e.a.min(e.b)));
                if required_m <= COLLISION_DEPTH_M && !shrunk.segment_enters(p, q) {
                    return None;
                }
                deepest_signed_distance(e, p, q)
            }
        };
        let obstacle_id = scene.obstacle_id(obstacle_idx).to_string();
        Some(Violation::TooClose { segment, obstacle_idx, obstacle_id, distance_m, required_m })
    })
}

/// The first violation `test(segment, obstacle, p, q)` reports, trying
/// each segment against the obstacles whose boxes in `sweep` meet its box.
/// A segment can only come near an obstacle whose box its own box overlaps;
/// the sweep finds those without the scene's grid, which this check must
/// not trust.
fn first_violation(
    path: &[Point],
    sweep: &BoxSweep,
    meter: &mut Meter,
    mut test: impl FnMut(usize, usize, &Point, &Point) -> Option<Violation>,
) -> Result<Result<(), Violation>, NoPathReason> {
    let (mut near, mut hits) = (Vec::new(), Vec::new());
    for (first, points, run_box) in segment_runs(path) {
        meter.spend(sweep.window(run_box.min_x, run_box.max_x, 0.0).len() as u32)?;
        near.clear();
        near.extend(sweep.overlapping(&run_box));
        for (k, w) in points.windows(2).enumerate() {
            meter.spend(near.len() as u32 + 1)?;
            let seg_box = Aabb::of_segment(w[0].x, w[0].y, w[1].x, w[1].y);
            // Lowest index first, so the obstacle named is the one a plain
            // scan over all of them would name.
            hits.clear();
            hits.extend(near.iter().copied().filter(|&i| sweep.get(i).overlaps(&seg_box)));
            hits.sort_unstable();
            if let Some(v) = hits.iter().find_map(|&i| test(first + k, i, &w[0], &w[1])) {
                return Ok(Err(v));
            }
        }
    }
    Ok(Ok(()))
}

/// The signed distance at the segment's point deepest in the unit frame: a
/// real point inside the ellipse, for the message.
fn deepest_signed_distance(e: &Ellipse, p: &Point, q: &Point) -> f64 {
    let (u, d) = (e.world_to_local(p), e.world_to_local(q) - e.world_to_local(p));
    let (ua, da) =
        (nalgebra::Vector2::new(u.x / e.a, u.y / e.b), nalgebra::Vector2::new(d.x / e.a, d.y / e.b));
    let aa = da.norm_squared();
    let t = if aa == 0.0 { 0.0 } else { (-ua.dot(&da) / aa).clamp(0.0, 1.0) };
    e.signed_distance(&(p + (q - p) * t)).min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};

    fn one_circle() -> Scene {
        let o = Obstacle { id: ObstacleId::Int(7), x: 50.0, y: 50.0, a: 10.0, b: 10.0, theta: 0.0 };
        Scene::new(Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 0.0,
            clearance: Clearance::Eq1,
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
                s.shapes().iter().enumerate().find_map(|(i, e)| {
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
    fn offset_measures_the_distance_to_the_real_ellipse() {
        // A 30 x 1 m wall, 3 m margin: a segment grazing its Eq. 1 ellipse
        // (33 x 4) at 45 degrees of eccentric angle is much closer than 3 m
        // to the wall itself.
        let wall =
            Obstacle { id: ObstacleId::Str("wall".into()), x: 50.0, y: 50.0, a: 30.0, b: 1.0, theta: 0.0 };
        let map = |clearance| Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 3.0,
            clearance,
            obstacles: vec![wall.clone()],
        };
        let eq1 = Scene::new(map(Clearance::Eq1)).unwrap();
        let offset = Scene::new(map(Clearance::Offset)).unwrap();
        let e = eq1.shapes()[0];
        let t = std::f64::consts::FRAC_PI_4 * 0.4;
        let touch = e.boundary_point(t);
        // The tangent there, as a long segment.
        let dir = nalgebra::Vector2::new(-33.0 * t.sin(), 4.0 * t.cos()).normalize() * 10.0;
        let graze = [touch - dir, touch + dir];
        assert_eq!(verify_polyline(&eq1, &graze), Ok(()));
        let d = wall.ellipse().segment_distance(&graze[0], &graze[1]).unwrap();
        assert!(d < 2.9, "{d}");
        match verify_polyline(&offset, &graze) {
            Err(Violation::TooClose { obstacle_idx: 0, distance_m, required_m, .. }) => {
                assert!((distance_m - d).abs() < 1e-9 && required_m == 3.0, "{distance_m} {required_m}");
            }
            other => panic!("{other:?}"),
        }
        // 3 m from the wall's flank, exactly: allowed; a micrometre closer
        // than the tolerance: not.
        let flank = |y: f64| [Point::new(40.0, y), Point::new(60.0, y)];
        assert_eq!(verify_polyline(&offset, &flank(54.0)), Ok(()));
        assert_eq!(verify_polyline(&offset, &flank(54.0 - 5e-7)), Ok(()));
        assert!(matches!(verify_polyline(&offset, &flank(54.0 - 2e-6)), Err(Violation::TooClose { .. })));
        // Through the wall: a negative distance.
        let through = [Point::new(50.0, 40.0), Point::new(50.0, 60.0)];
        let Err(Violation::TooClose { distance_m, .. }) = verify_polyline(&offset, &through) else {
            panic!()
        };
        assert!(distance_m < -0.9, "{distance_m}");
    }

    #[test]
    fn leaving_the_bounds_is_reported() {
        let s = one_circle();
        let out = [Point::new(1.0, 1.0), Point::new(1.0, -1.0)];
        assert!(matches!(verify_polyline(&s, &out), Err(Violation::OutOfBounds { vertex: 1, .. })));
    }
}
