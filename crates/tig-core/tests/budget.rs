//! A deadline or a cancellation stops the work: every planner, the smoother,
//! the verifier, the connectivity proof and the pipeline answer a budget
//! whose deadline has passed, or whose cancel flag is set, with the typed
//! reason at once, on a tangle of thousands of long overlapping walls where
//! their unbudgeted work takes seconds to minutes. A deadline that passes
//! during the work stops it too. The bounds are loose (debug builds on a
//! loaded machine); the closing note has the measured figures.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
use tig_core::metrics::PathMetrics;
use tig_core::numeric::rng::SplitMix64;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::connectivity::separating_wall;
use tig_core::planner::{Budget, NoPath, NoPathReason, Plan, PlanStats, Planner, PlannerKind};
use tig_core::scene::Scene;
use tig_core::smoothing::{resmooth_within, smooth, smooth_within, SmoothParams};
use tig_core::verify::verify_polyline_within;

/// Far below what any of the stopped work would take unbudgeted.
const LOOSE: Duration = Duration::from_secs(2);

/// A 1 km square with `n` walls 2 m thick and 300-480 m long at random
/// positions and angles in its middle, margin 1 m: every segment query
/// meets dozens of them, and their boxes cover most of the map; a strip
/// 8 m wide along the bounds stays free. The start and the goal are free
/// points near opposite corners, not in sight of each other.
fn tangle(n: usize) -> (Scene, Point, Point) {
    let mut rng = SplitMix64::new(11);
    let obstacles = (0..n)
        .map(|i| Obstacle {
            id: ObstacleId::Int(i as i64),
            x: rng.range(250.0, 750.0),
            y: rng.range(250.0, 750.0),
            a: rng.range(150.0, 240.0),
            b: 1.0,
            theta: rng.range(0.0, std::f64::consts::PI),
        })
        .collect();
    let map = Map {
        name: "tangle".into(),
        bounds: Bounds::from([0.0, 0.0, 1000.0, 1000.0]),
        safety_margin: 1.0,
        clearance: Clearance::default(),
        obstacles,
    };
    let scene = Scene::new(map).unwrap();
    let free = |from: Point, step: f64| {
        (0..400)
            .map(|k| Point::new(from.x + step * k as f64, from.y + step * k as f64))
            .find(|p| scene.map().validate_endpoint("start", p).is_ok())
            .expect("a free point on the diagonal")
    };
    let (start, goal) = (free(Point::new(2.0, 2.0), 1.0), free(Point::new(998.0, 998.0), -1.0));
    assert!(!scene.is_clear(&start, &goal));
    (scene, start, goal)
}

/// The 3,000-wall tangle, built once for every test: under `offset` its
/// covers take most of a debug run to fit.
fn big_tangle() -> &'static (Scene, Point, Point) {
    static TANGLE: OnceLock<(Scene, Point, Point)> = OnceLock::new();
    TANGLE.get_or_init(|| tangle(3000))
}

fn expired() -> Budget {
    Budget { deadline: Some(Instant::now()), ..Budget::default() }
}

fn cancelled() -> Budget {
    Budget { cancel: Some(Arc::new(AtomicBool::new(true))), ..Budget::default() }
}

/// The two stopped budgets with the reason each must give.
fn stopped_budgets() -> [(Budget, NoPathReason); 2] {
    [(expired(), NoPathReason::DeadlineExceeded), (cancelled(), NoPathReason::Cancelled)]
}

/// A polyline of `n` points round the map just inside its bounds.
fn long_polyline(n: usize) -> Vec<Point> {
    (0..n)
        .map(|k| {
            let s = 4.0 * k as f64 / (n - 1) as f64;
            let (side, f) = (s.floor().min(3.0), s - s.floor().min(3.0));
            let (lo, hi) = (0.5, 999.5);
            let along = lo + (hi - lo) * f;
            match side as u8 {
                0 => Point::new(along, lo),
                1 => Point::new(hi, along),
                2 => Point::new(hi + lo - along, hi),
                _ => Point::new(lo, hi + lo - along),
            }
        })
        .collect()
}

#[test]
fn every_planner_stops_at_a_passed_deadline_and_at_a_cancellation() {
    let &(ref scene, start, goal) = big_tangle();
    for kind in PlannerKind::ALL {
        let planner = kind.planner();
        for (budget, want) in stopped_budgets() {
            let t = Instant::now();
            let got = planner.plan(scene, start, goal, &budget).map(|p| p.waypoints.len());
            assert_eq!(got.map_err(|no| no.reason), Err(want.clone()), "{kind}");
            assert!(t.elapsed() < LOOSE, "{kind} took {:?} to see {want}", t.elapsed());
        }
    }
}

#[test]
fn every_planner_stops_soon_after_a_deadline_passes_during_its_work() {
    let &(ref scene, start, goal) = big_tangle();
    for kind in PlannerKind::ALL {
        let planner = kind.planner();
        let budget = Budget::with_timeout(Duration::from_millis(100));
        let t = Instant::now();
        let got = planner.plan(scene, start, goal, &budget);
        // A planner may finish or give up for its own reasons first; if it
        // was still working at the deadline, it stopped then.
        if let Err(NoPath { reason, .. }) = &got {
            assert!(!matches!(reason, NoPathReason::Cancelled), "{kind}: {reason}");
        }
        assert!(t.elapsed() < LOOSE + Duration::from_millis(100), "{kind} took {:?}", t.elapsed());
    }
}

#[test]
fn the_connectivity_proof_stops_at_a_passed_deadline_and_at_a_cancellation() {
    let &(ref scene, start, goal) = big_tangle();
    for (budget, want) in stopped_budgets() {
        let t = Instant::now();
        assert_eq!(separating_wall(scene, &start, &goal, &budget), Err(want));
        assert!(t.elapsed() < LOOSE, "took {:?}", t.elapsed());
    }
}

#[test]
fn the_smoother_and_the_verifier_stop_at_a_passed_deadline_and_at_a_cancellation() {
    let (scene, _, _) = big_tangle();
    let path = long_polyline(200_001);
    let zigzag = zigzag(400);
    for (budget, want) in stopped_budgets() {
        let t = Instant::now();
        assert_eq!(verify_polyline_within(scene, &path, &budget), Err(want.clone()));
        let smoothed = smooth_within(scene, &zigzag, &SmoothParams::default(), &budget);
        assert_eq!(smoothed.map(|s| s.polyline.len()), Err(want));
        assert!(t.elapsed() < LOOSE, "took {:?}", t.elapsed());
    }
    // Unbudgeted, the same check runs to its verdict.
    assert_eq!(verify_polyline_within(scene, &path, &Budget::default()), Ok(Ok(())));
}

/// A zigzag of `n` points through the middle of the tangle: every segment
/// crosses dozens of walls and every turn has walls round it.
fn zigzag(n: usize) -> Vec<Point> {
    (0..n)
        .map(|k| Point::new(100.0 + 800.0 * k as f64 / n as f64, if k % 2 == 0 { 300.0 } else { 700.0 }))
        .collect()
}

#[test]
fn resmoothing_and_the_metrics_stop_at_a_passed_deadline_and_at_a_cancellation() {
    let (scene, _, _) = big_tangle();
    let path = zigzag(400);
    let params = SmoothParams::default();
    // The previous smoothing shares only its first turns with the new path,
    // so resmoothing has most of the turns to search afresh.
    let previous = smooth(scene, &path[..4], &params);
    for (budget, want) in stopped_budgets() {
        let t = Instant::now();
        let again = resmooth_within(scene, &path, &params, &previous, &path[..4], &budget);
        assert_eq!(again.map(|s| s.polyline.len()), Err(want.clone()));
        assert_eq!(PathMetrics::compute_within(scene, &path, &budget), Err(want));
        assert!(t.elapsed() < LOOSE, "took {:?}", t.elapsed());
    }
    // A deadline that passes during the work stops it: unbudgeted, the
    // clearances of these (segment, crossed wall) pairs take about a minute
    // in a debug build, and so does resmoothing the 398 turns.
    for which in ["metrics", "resmooth"] {
        let budget = Budget::with_timeout(Duration::from_millis(50));
        let t = Instant::now();
        let got = match which {
            "metrics" => PathMetrics::compute_within(scene, &path, &budget).map(|m| m.n_waypoints),
            _ => resmooth_within(scene, &path, &params, &previous, &path[..4], &budget)
                .map(|s| s.polyline.len()),
        };
        assert_eq!(got, Err(NoPathReason::DeadlineExceeded), "{which}");
        assert!(t.elapsed() < LOOSE + Duration::from_millis(50), "{which} took {:?}", t.elapsed());
    }
    // Unbudgeted, the same measure runs to its value: the zigzag enters walls.
    let unbudgeted = PathMetrics::compute_within(scene, &path[..3], &Budget::default()).unwrap();
    assert!(unbudgeted.min_clearance_inflated_m < 0.0);
}

/// Returns a fixed path, and sets the cancel flag on its way out: as if the
/// client went away just as the search finished.
struct CancelledAfterPlanning {
    path: Vec<Point>,
    cancel: Arc<AtomicBool>,
}

impl Planner for CancelledAfterPlanning {
    fn name(&self) -> &'static str {
        "fixed"
    }

    fn plan(&self, _: &Scene, _: Point, _: Point, _: &Budget) -> Result<Plan, NoPath> {
        self.cancel.store(true, Ordering::Relaxed);
        Ok(Plan { waypoints: self.path.clone(), stats: PlanStats::default() })
    }
}

#[test]
fn a_plan_stopped_after_its_search_is_an_error_not_a_path() {
    let (scene, start, goal) = tangle(300);
    let cancel = Arc::new(AtomicBool::new(false));
    let planner = CancelledAfterPlanning { path: long_polyline(20_001), cancel: cancel.clone() };
    let budget = Budget { cancel: Some(cancel), ..Budget::default() };
    let smoothing = SmoothParams::default();
    match plan_path(&scene, &planner, start, goal, Some(&smoothing), &budget) {
        Err(PlanFailure::NoPath(no)) => assert_eq!(no.reason, NoPathReason::Cancelled),
        other => panic!("expected a cancellation, got {:?}", other.map(|p| p.waypoints.len())),
    }
    // The same plan without the flag passes.
    let planner =
        CancelledAfterPlanning { path: long_polyline(20_001), cancel: Arc::new(AtomicBool::new(false)) };
    let path = plan_path(&scene, &planner, start, goal, Some(&smoothing), &Budget::default()).unwrap();
    assert_eq!(path.waypoints.len(), 20_001);
}
