//! "No path" names an inclusion-minimal wall (issue 13, item 8): on random
//! enclosures the named set separates start from goal and the set minus any
//! one member does not, both on the connectivity grid's own test and, for
//! the second, by an independent planner (the exact tangent graph finds a
//! path on a map of only the other members); the shipped unreachable map
//! names exactly its ring, in `plan` and in the simulator alike.

use proptest::prelude::*;
use std::f64::consts::{PI, TAU};
use tig_core::dynamic::{simulate, Mode, Outcome, SimParams};
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Map, MapFile, Obstacle, ObstacleId};
use tig_core::planner::connectivity::{separating_wall, SeparationTest, Wall};
use tig_core::planner::{Budget, NoPathReason, Planner, STig, TangentGraph};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

fn unreachable_a() -> MapFile {
    MapFile::from_json(include_str!("../../../examples/maps/unreachable_a.json")).unwrap()
}

fn ring_of(n: i64) -> Wall {
    Wall { obstacles: (0..n).map(ObstacleId::Int).collect(), minimal: true }
}

#[test]
fn unreachable_a_names_its_ring_of_ten() {
    let file = unreachable_a();
    let scene = Scene::new(file.map.clone()).unwrap();
    assert_eq!(scene.n_obstacles(), 53);
    let budget = Budget::default();
    assert_eq!(separating_wall(&scene, &file.start, &file.goal, &budget), Ok(Some(ring_of(10))));
    let planners: [&dyn Planner; 2] = [&STig::default(), &TangentGraph::default()];
    for planner in planners {
        let no = planner.plan(&scene, file.start, file.goal, &budget).unwrap_err();
        assert_eq!(no.reason.wall(), Some(ring_of(10)), "{}", planner.name());
        assert_eq!(
            no.reason.to_string(),
            "the start and the goal are separated by a closed wall of obstacles 0, 1, 2, 3, 4, 5, 6, 7, 8, 9"
        );
    }
}

#[test]
fn the_simulator_names_the_same_ring_in_both_modes() {
    let file = unreachable_a();
    for mode in [Mode::Partial, Mode::Unknown] {
        let params = SimParams { mode, ..SimParams::default() };
        match simulate(&file, &[], &params) {
            Ok(r) => match r.outcome {
                Outcome::Unreachable { wall, reason } => {
                    assert_eq!(wall, Some(ring_of(10)), "{mode:?}: {reason}");
                    assert!(reason.ends_with("obstacles 0, 1, 2, 3, 4, 5, 6, 7, 8, 9"), "{mode:?}: {reason}");
                }
                other => panic!("{mode:?}: {other:?}"),
            },
            // Known from the start, the map is walled off before take-off.
            Err(tig_core::dynamic::SimError::Flight(tig_core::dynamic::FlightError::NoInitialPath(
                reason,
            ))) => {
                assert_eq!(mode, Mode::Partial);
                assert_eq!(reason.wall(), Some(ring_of(10)));
            }
            Err(e) => panic!("{mode:?}: {e}"),
        }
    }
}

/// An enclosure: a closed ring of `k` overlapping ellipses (ids 0..k) about
/// (100, 100), clutter (ids 100..) anywhere, some of it across the ring,
/// none covering the two endpoints. `inside_is_start` puts the start in the
/// ring and the goal at a corner, else the other way round.
#[derive(Debug, Clone)]
struct Enclosure {
    k: usize,
    radius: f64,
    /// Ring member length over the spacing between members: above 1 they
    /// overlap, below 2 a missing member leaves a gap between its neighbours.
    overlap: f64,
    half_width: f64,
    twist: Vec<f64>,
    clutter: Vec<(f64, f64, f64, f64, f64)>,
    inside_is_start: bool,
}

fn arb_enclosure() -> impl Strategy<Value = Enclosure> {
    (8usize..=14, 30.0..60.0, 1.25..1.7, 2.0..6.0, any::<bool>()).prop_flat_map(
        |(k, radius, overlap, half_width, inside_is_start)| {
            let twist = proptest::collection::vec(-0.03..0.03, k);
            let clutter =
                proptest::collection::vec((10.0..190.0, 10.0..190.0, 1.0..14.0, 1.0..8.0, -PI..PI), 0..10);
            (twist, clutter).prop_map(move |(twist, clutter)| Enclosure {
                k,
                radius,
                overlap,
                half_width,
                twist,
                clutter,
                inside_is_start,
            })
        },
    )
}

const MARGIN: f64 = 1.0;

impl Enclosure {
    fn ends(&self) -> (Point, Point) {
        let (inside, outside) = (Point::new(100.0, 100.0), Point::new(4.0, 4.0));
        if self.inside_is_start {
            (inside, outside)
        } else {
            (outside, inside)
        }
    }

    fn obstacles(&self) -> Vec<Obstacle> {
        let spacing = TAU * self.radius / self.k as f64;
        let a = 0.5 * spacing * self.overlap - MARGIN;
        let ring = (0..self.k).map(|i| {
            let phi = TAU * i as f64 / self.k as f64;
            let (x, y) = (100.0 + self.radius * phi.cos(), 100.0 + self.radius * phi.sin());
            let theta = phi + PI / 2.0 + self.twist[i];
            Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b: self.half_width, theta }
        });
        let (s, g) = self.ends();
        let clutter = self.clutter.iter().enumerate().map(|(j, &(x, y, a, b, theta))| Obstacle {
            id: ObstacleId::Int(100 + j as i64),
            x,
            y,
            a,
            b,
            theta,
        });
        ring.chain(clutter.filter(|o| {
            let e = o.ellipse().inflated(MARGIN + 0.5);
            !e.contains(&s) && !e.contains(&g)
        }))
        .collect()
    }

    fn scene(&self, keep: impl Fn(&ObstacleId) -> bool) -> Scene {
        Scene::new(Map {
            name: "enclosure".into(),
            bounds: Bounds::from([0.0, 0.0, 200.0, 200.0]),
            safety_margin: MARGIN,
            clearance: Default::default(),
            obstacles: self.obstacles().into_iter().filter(|o| keep(&o.id)).collect(),
        })
        .unwrap()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn the_named_wall_separates_and_no_member_can_be_dropped(e in arb_enclosure()) {
        let scene = e.scene(|_| true);
        let (start, goal) = e.ends();
        let budget = Budget::default();
        let wall = separating_wall(&scene, &start, &goal, &budget).unwrap();
        let wall = wall.expect("a closed ring separates");
        prop_assert!(wall.minimal);
        let mut sorted = wall.obstacles.clone();
        sorted.sort();
        sorted.dedup();
        prop_assert_eq!(&sorted, &wall.obstacles);
        let named: Vec<usize> =
            (0..scene.n_obstacles()).filter(|&i| wall.obstacles.contains(scene.obstacle_id(i))).collect();
        prop_assert_eq!(named.len(), wall.obstacles.len());
        let test = SeparationTest::new(&scene, &budget).unwrap();
        prop_assert!(test.separates(&named, &start, &goal, &budget).unwrap());
        for (drop, id) in named.iter().zip(&wall.obstacles) {
            let rest: Vec<usize> = named.iter().copied().filter(|i| i != drop).collect();
            prop_assert!(!test.separates(&rest, &start, &goal, &budget).unwrap(), "{} is needed", id);
            // The gap it leaves is real: the exact planner flies through it.
            let open = e.scene(|o| o != id && wall.obstacles.contains(o));
            match TangentGraph::default().plan(&open, start, goal, &budget) {
                Ok(plan) => prop_assert!(verify_polyline(&open, &plan.waypoints).is_ok()),
                Err(no) => prop_assert!(false, "without {} no path: {}", id, no.reason),
            }
        }
    }
}

#[test]
fn a_wall_reason_without_minimality_says_so() {
    let reason = NoPathReason::Separated { wall: vec![ObstacleId::Int(2)], minimal: false };
    assert!(reason.to_string().contains("before the wall was reduced to a minimal one"));
    assert_eq!(reason.wall().map(|w| w.minimal), Some(false));
}
