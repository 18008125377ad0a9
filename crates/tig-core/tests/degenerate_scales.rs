//! Maps at degenerate scales (1e-300 to 1e308 m) for the bounds, the
//! obstacle centres, the semi-axes and the margin: each is either refused by
//! validation with an error naming the field, or planned in bounded work to
//! a verified path or a typed "no path". Never a panic, never an allocation
//! sized by an absurd number (the no-path grid once asked for tens of GB for
//! bounds a fraction of a millimetre wide).

use proptest::prelude::*;
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Clearance, Map, MapError, Obstacle, ObstacleId};
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::connectivity::separating_wall;
use tig_core::planner::{Budget, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;

/// A length at any scale from 1e-300 to 1e308 m (one draw in eight), or a
/// sane one (1 to 1e4 m), so that most cases hold a degenerate number
/// somewhere and about a quarter pass validation and get planned.
fn scale() -> impl Strategy<Value = f64> {
    prop_oneof![1 => (-300.0f64..308.0).prop_map(|e| 10f64.powf(e)), 7 => 1.0f64..1e4]
}

fn signed_scale() -> impl Strategy<Value = f64> {
    (scale(), any::<bool>()).prop_map(|(v, neg)| if neg { -v } else { v })
}

/// Whether the error names what is wrong: a field of the bounds, the margin,
/// an obstacle, or the start or goal.
fn names_a_field(e: &MapError) -> bool {
    let msg = e.to_string();
    ["bounds", "safety_margin", "obstacle", "start", "goal"].iter().any(|f| msg.contains(f))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn degenerate_scales_are_refused_or_planned_in_bounded_work(
        (x0, y0) in (signed_scale(), signed_scale()),
        (w, h) in (scale(), scale()),
        margin in prop_oneof![scale(), Just(0.0)],
        obstacles in prop::collection::vec(
            ((0.0f64..1.0, 0.0f64..1.0), (scale(), scale()), -3.0f64..3.0), 0..6),
        (fs, fg) in ((0.0f64..1.0, 0.0f64..1.0), (0.0f64..1.0, 0.0f64..1.0)),
    ) {
        let bounds = Bounds::from([x0, y0, x0 + w, y0 + h]);
        let obstacles = obstacles
            .into_iter()
            .enumerate()
            .map(|(i, ((fx, fy), (a, b), theta))| Obstacle {
                id: ObstacleId::Int(i as i64),
                x: x0 + fx * w,
                y: y0 + fy * h,
                a,
                b,
                theta,
            })
            .collect();
        let map = Map { name: "degenerate".into(), bounds, safety_margin: margin, clearance: Clearance::default(), obstacles };
        let scene = match Scene::new(map) {
            Ok(scene) => scene,
            Err(e) => {
                prop_assert!(names_a_field(&e), "{}", e);
                return Ok(());
            }
        };
        let at = |(fx, fy): (f64, f64)| Point::new(x0 + fx * w, y0 + fy * h);
        let (start, goal) = (at(fs), at(fg));
        for (which, p) in [("start", &start), ("goal", &goal)] {
            if let Err(e) = scene.map().validate_endpoint(which, p) {
                prop_assert!(names_a_field(&e), "{}", e);
                return Ok(());
            }
        }
        // The no-path proof alone, whatever it says, in bounded memory.
        let _ = separating_wall(&scene, &start, &goal, &Budget::default());
        let budget = Budget { max_expansions: 20_000, ..Budget::default() };
        let smoothing = SmoothParams::default();
        match plan_path(&scene, &STig::default(), start, goal, Some(&smoothing), &budget) {
            Ok(path) => {
                // plan_path verified the raw and the smoothed polyline.
                prop_assert_eq!(path.waypoints.first(), Some(&start));
                prop_assert_eq!(path.waypoints.last(), Some(&goal));
            }
            Err(PlanFailure::NoPath(_)) => {}
            Err(e @ PlanFailure::Rejected { .. }) => return Err(TestCaseError::fail(e.to_string())),
        }
    }
}
