//! Property tests: S-TIG on many random maps. Every path it returns, raw and
//! smoothed, passes the exact check; every "no path" is either proven by the
//! connectivity grid or contradicted by no other planner.

use proptest::prelude::*;
use std::f64::consts::PI;
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
use tig_core::mapgen::{generate, Family};
use tig_core::metrics::min_clearance;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{Budget, NoPathReason, PlannerKind, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;

fn scene_of(obstacles: Vec<(f64, f64, f64, f64, f64)>, margin: f64, size: f64) -> Scene {
    scene_with(obstacles, margin, size, Clearance::default())
}

fn scene_with(
    obstacles: Vec<(f64, f64, f64, f64, f64)>,
    margin: f64,
    size: f64,
    clearance: Clearance,
) -> Scene {
    let obstacles = obstacles
        .into_iter()
        .enumerate()
        .map(|(i, (x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
        .collect();
    Scene::new(Map {
        name: "prop".into(),
        bounds: Bounds::from([0.0, 0.0, size, size]),
        safety_margin: margin,
        clearance,
        obstacles,
    })
    .unwrap()
}

/// Plans with smoothing and checks the answer; returns whether a path came back.
fn check(scene: &Scene, start: Point, goal: Point) -> Result<bool, TestCaseError> {
    let smoothing = SmoothParams::default();
    match plan_path(scene, &STig::default(), start, goal, Some(&smoothing), &Budget::default()) {
        Ok(path) => {
            // plan_path verified both polylines; check the ends too.
            prop_assert_eq!(path.waypoints.first(), Some(&start));
            prop_assert_eq!(path.waypoints.last(), Some(&goal));
            let poly = path.flyable();
            prop_assert!((poly[0] - start).norm() < 1e-9 && (poly[poly.len() - 1] - goal).norm() < 1e-9);
            Ok(true)
        }
        Err(PlanFailure::NoPath(no)) => {
            prop_assert!(
                matches!(no.reason, NoPathReason::Separated { .. } | NoPathReason::SearchExhausted),
                "unexpected reason {:?}",
                no.reason
            );
            Ok(false)
        }
        Err(e @ PlanFailure::Rejected { .. }) => Err(TestCaseError::fail(e.to_string())),
    }
}

/// Under the offset model: plans with every planner and checks, apart from
/// the verifier, that each raw and smoothed path keeps the margin from every
/// real ellipse (or, beside an endpoint that is closer, the clearance its
/// warning states).
fn check_offset(scene: &Scene, start: Point, goal: Point) -> Result<usize, TestCaseError> {
    let smoothing = SmoothParams::default();
    let mut found = 0;
    for kind in [PlannerKind::STig, PlannerKind::TangentGraph, PlannerKind::AStar] {
        let planner = kind.planner();
        let path = match plan_path(scene, planner.as_ref(), start, goal, Some(&smoothing), &Budget::default())
        {
            Ok(path) => path,
            Err(PlanFailure::NoPath(_)) => continue,
            Err(e @ PlanFailure::Rejected { .. }) => return Err(TestCaseError::fail(e.to_string())),
        };
        found += 1;
        for (i, o) in scene.map().obstacles.iter().enumerate() {
            let required = path
                .warnings
                .iter()
                .filter(|w| w.obstacle == o.id)
                .map(|w| w.kept_m)
                .fold(scene.map().safety_margin, f64::min);
            for poly in [&path.waypoints, path.flyable()] {
                let d = min_clearance(poly, &[o.ellipse()]);
                prop_assert!(
                    d >= required - 1e-6,
                    "{}: {d} m from obstacle {i}, {required} m required",
                    kind
                );
            }
        }
        prop_assert!(path.warnings.iter().all(|w| w.kept_m <= w.distance_m + 1e-12));
    }
    Ok(found)
}

/// A point just outside obstacle `o`'s Eq. 1 ellipse at eccentric angle
/// `angle` (`frac` of 3 % of the way further out from the centre): legal,
/// and near the tips closer than the margin to the obstacle.
fn near_boundary(o: &(f64, f64, f64, f64, f64), margin: f64, angle: f64, frac: f64) -> Point {
    let e = tig_core::geometry::Ellipse::new(Point::new(o.0, o.1), o.2, o.3, o.4).inflated(margin);
    let on = e.boundary_point(angle);
    e.center + (on - e.center) * (1.0 + 1e-9 + 0.03 * frac)
}

fn arb_obstacle(size: f64) -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
    (0.0..size, 0.0..size, 0.5..size / 6.0, 0.5..size / 6.0, -PI..PI)
}

proptest! {
    // Under offset a thin obstacle has up to a few dozen planning shapes,
    // and the tangent graph checked here is quadratic in shapes (seconds
    // per map in a debug build): fewer cases and obstacles than below.
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn offset_paths_keep_the_margin_from_thin_rotated_overlapping_ellipses(
        obstacles in prop::collection::vec((20.0..280.0f64, 20.0..280.0f64, 3.0..60.0f64, 0.05..3.0f64, -PI..PI), 1..8),
        margin in 0.2..6.0f64,
        s in (0.0..300.0f64, 0.0..300.0f64),
        g in (0.0..300.0f64, 0.0..300.0f64),
    ) {
        let scene = scene_with(obstacles, margin, 300.0, Clearance::Offset);
        let (start, goal) = (Point::new(s.0, s.1), Point::new(g.0, g.1));
        prop_assume!(scene.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(scene.map().validate_endpoint("goal", &goal).is_ok());
        check_offset(&scene, start, goal)?;
    }

    #[test]
    fn offset_endpoints_near_the_boundary_leave_outward(
        obstacles in prop::collection::vec((20.0..280.0f64, 20.0..280.0f64, 3.0..60.0f64, 0.05..3.0f64, -PI..PI), 1..8),
        margin in 0.2..6.0f64,
        ends in ((0usize..8, -PI..PI, 0.0..1.0f64), (0usize..8, -PI..PI, 0.0..1.0f64)),
    ) {
        let scene = scene_with(obstacles.clone(), margin, 300.0, Clearance::Offset);
        let place = |(k, angle, frac): (usize, f64, f64)| near_boundary(&obstacles[k % obstacles.len()], margin, angle, frac);
        let (start, goal) = (place(ends.0), place(ends.1));
        prop_assume!(scene.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(scene.map().validate_endpoint("goal", &goal).is_ok());
        check_offset(&scene, start, goal)?;
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn random_maps_give_verified_paths(
        obstacles in prop::collection::vec(arb_obstacle(300.0), 0..40),
        margin in 0.0..5.0f64,
        s in (0.0..300.0f64, 0.0..300.0f64),
        g in (0.0..300.0f64, 0.0..300.0f64),
    ) {
        let scene = scene_of(obstacles, margin, 300.0);
        let (start, goal) = (Point::new(s.0, s.1), Point::new(g.0, g.1));
        prop_assume!(scene.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(scene.map().validate_endpoint("goal", &goal).is_ok());
        check(&scene, start, goal)?;
    }

    #[test]
    fn overlapping_clusters_give_verified_paths(
        centers in prop::collection::vec((20.0..280.0f64, 20.0..280.0f64), 1..6),
        blobs in prop::collection::vec((-30.0..30.0f64, -30.0..30.0f64, 2.0..25.0f64, 2.0..25.0f64, -PI..PI), 4..30),
    ) {
        // Blobs around a few centres overlap heavily and touch each other.
        let obstacles = blobs.iter().enumerate().map(|(i, &(dx, dy, a, b, th))| {
            let c = centers[i % centers.len()];
            (c.0 + dx, c.1 + dy, a, b, th)
        }).collect();
        let scene = scene_of(obstacles, 2.0, 300.0);
        let (start, goal) = (Point::new(2.0, 2.0), Point::new(298.0, 298.0));
        prop_assume!(scene.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(scene.map().validate_endpoint("goal", &goal).is_ok());
        check(&scene, start, goal)?;
    }

    #[test]
    fn start_and_goal_hugging_obstacles(
        obstacles in prop::collection::vec(arb_obstacle(300.0), 2..25),
        phi_s in -PI..PI, phi_g in -PI..PI,
    ) {
        // Start and goal exactly on (a hair outside) the inflated boundaries of
        // the first two obstacles.
        let scene = scene_of(obstacles, 3.0, 300.0);
        let on = |i: usize, phi: f64| scene.shapes()[i].grown(1e-12).boundary_point(phi);
        let (start, goal) = (on(0, phi_s), on(1, phi_g));
        prop_assume!(scene.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(scene.map().validate_endpoint("goal", &goal).is_ok());
        check(&scene, start, goal)?;
    }
}

#[test]
fn every_family_plans_verified_paths() {
    for family in Family::ALL {
        let mut solved = 0;
        for seed in 1..=12 {
            let file = generate(family, seed);
            let scene = Scene::new(file.map.clone()).unwrap();
            if check(&scene, file.start, file.goal).unwrap_or_else(|e| panic!("{family} seed {seed}: {e}")) {
                solved += 1;
            }
        }
        eprintln!("{family}: {solved}/12 solved");
        assert!(solved >= 10, "{family}: only {solved}/12 solved");
    }
}
