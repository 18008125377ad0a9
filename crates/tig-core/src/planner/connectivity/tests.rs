use super::*;
use crate::map::{Bounds, Clearance, Map, Obstacle};
use std::f64::consts::PI;

fn circle(id: ObstacleId, x: f64, y: f64, r: f64) -> Obstacle {
    Obstacle { id, x, y, a: r, b: r, theta: 0.0 }
}

/// Twelve overlapping circles of radius 12 on a ring of radius 40 about
/// (100, 100), ids 0-11, with `more` after them.
fn ring_scene(gap: bool, more: Vec<Obstacle>) -> Scene {
    let obstacles = (0..12)
        .filter(|i| !(gap && *i == 0))
        .map(|i| {
            let phi = 2.0 * PI * i as f64 / 12.0;
            circle(ObstacleId::Int(i), 100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 12.0)
        })
        .chain(more)
        .collect();
    Scene::new(Map {
        name: "ring".into(),
        bounds: Bounds::from([0.0, 0.0, 200.0, 200.0]),
        safety_margin: 1.0,
        clearance: Clearance::Eq1,
        obstacles,
    })
    .unwrap()
}

fn ints(ids: impl IntoIterator<Item = i64>) -> Vec<ObstacleId> {
    ids.into_iter().map(ObstacleId::Int).collect()
}

fn indices_of(scene: &Scene, ids: &[ObstacleId]) -> Vec<usize> {
    (0..scene.n_obstacles()).filter(|&i| ids.contains(scene.obstacle_id(i))).collect()
}

fn inside() -> Point {
    Point::new(100.0, 100.0)
}

fn outside() -> Point {
    Point::new(5.0, 5.0)
}

#[test]
fn a_closed_ring_separates_and_names_its_obstacles() {
    let s = ring_scene(false, Vec::new());
    for (a, b) in [(inside(), outside()), (outside(), inside())] {
        let wall = separating_wall(&s, &a, &b, &Budget::default()).unwrap().unwrap();
        assert_eq!(wall, Wall { obstacles: ints(0..12), minimal: true });
    }
}

#[test]
fn clutter_inside_outside_and_on_the_ring_is_not_named() {
    // Inside and outside the ring, and overlapping it on both sides, with
    // ids that sort before and after the ring's.
    let clutter = vec![
        circle(ObstacleId::Int(-5), 100.0, 100.0, 6.0),
        circle(ObstacleId::Int(20), 160.0, 100.0, 15.0),
        circle(ObstacleId::Int(21), 100.0, 62.0, 8.0),
        circle(ObstacleId::Str("tower".into()), 30.0, 170.0, 10.0),
        circle(ObstacleId::Int(-1), 135.0, 135.0, 5.0),
    ];
    let s = ring_scene(false, clutter);
    for (a, b) in [(Point::new(100.0, 85.0), outside()), (outside(), Point::new(100.0, 85.0))] {
        let wall = separating_wall(&s, &a, &b, &Budget::default()).unwrap().unwrap();
        assert_eq!(wall, Wall { obstacles: ints(0..12), minimal: true });
    }
}

#[test]
fn a_wall_with_a_spare_member_names_one_minimal_wall() {
    // A larger circle swallowing the ring's member 3: 30 borders both
    // regions and 3 neither, so 30 stands in for 3.
    let phi = 2.0 * PI * 3.0 / 12.0;
    let spare = circle(ObstacleId::Int(30), 100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 13.0);
    let s = ring_scene(false, vec![spare]);
    let wall = separating_wall(&s, &inside(), &outside(), &Budget::default()).unwrap().unwrap();
    assert_eq!(wall, Wall { obstacles: ints((0..12).filter(|&i| i != 3).chain([30])), minimal: true });
    let budget = Budget::default();
    let named = indices_of(&s, &wall.obstacles);
    assert!(separates(&s, &named, &inside(), &outside(), &budget).unwrap());
    for drop in 0..named.len() {
        let mut rest = named.clone();
        rest.remove(drop);
        assert!(!separates(&s, &rest, &inside(), &outside(), &budget).unwrap(), "{drop}");
    }
}

#[test]
fn names_sort_after_numbers() {
    let obstacles = (0..12)
        .map(|i| {
            let phi = 2.0 * PI * i as f64 / 12.0;
            let id = if i % 2 == 0 { ObstacleId::Int(100 - i) } else { ObstacleId::Str(format!("z{i}")) };
            circle(id, 100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 12.0)
        })
        .collect();
    let s = Scene::new(Map { obstacles, ..ring_scene(false, Vec::new()).map().clone() }).unwrap();
    let wall = separating_wall(&s, &inside(), &outside(), &Budget::default()).unwrap().unwrap();
    let mut want: Vec<ObstacleId> = s.map().obstacles.iter().map(|o| o.id.clone()).collect();
    want.sort();
    assert_eq!(want[0], ObstacleId::Int(90));
    assert_eq!(want[6], ObstacleId::Str("z1".into()));
    assert_eq!(wall.obstacles, want);
}

#[test]
fn a_reduction_out_of_time_still_names_a_separating_wall_and_says_so() {
    let clutter =
        vec![circle(ObstacleId::Int(40), 100.0, 100.0, 6.0), circle(ObstacleId::Int(41), 160.0, 100.0, 15.0)];
    let s = ring_scene(false, clutter);
    let expired = Budget { deadline: Some(std::time::Instant::now()), ..Budget::default() };
    let start = Point::new(100.0, 85.0);
    let wall = wall_within(&s, &start, &outside(), &Budget::default(), &expired).unwrap().unwrap();
    assert!(!wall.minimal);
    // Not reduced: the ring and the clutter inside it (the goal's side is
    // the larger one here, so the candidates border the start's region).
    assert_eq!(wall.obstacles, ints((0..12).chain([40])));
    let named = indices_of(&s, &wall.obstacles);
    assert!(separates(&s, &named, &start, &outside(), &Budget::default()).unwrap());
    let reason = NoPathReason::from(wall);
    assert!(reason.to_string().contains("before the wall was reduced to a minimal one"), "{reason}");
    // A proof out of time is no answer at all.
    assert_eq!(separating_wall(&s, &start, &outside(), &expired), Err(NoPathReason::DeadlineExceeded));
}

#[test]
fn a_needle_thin_map_stays_within_the_cell_cap() {
    // 1 m wide and 2e9 m long: square cells would number 1.8e7.
    let wall = Obstacle { id: ObstacleId::Int(0), x: 0.5, y: 0.0, a: 3.0, b: 3.0, theta: 0.0 };
    let s = Scene::new(Map {
        name: "needle".into(),
        bounds: Bounds::from([0.0, -1e9, 1.0, 1e9]),
        safety_margin: 0.0,
        clearance: Clearance::Eq1,
        obstacles: vec![wall],
    })
    .unwrap();
    let (below, above) = (Point::new(0.5, -1e9 + 1.0), Point::new(0.5, 1e9 - 1.0));
    assert_eq!(grid_cells(&s), (1, MAX_CELLS));
    // The wall is 6 m tall, thinner than a stretched cell: not proven, but answered.
    assert_eq!(separating_wall(&s, &below, &above, &Budget::default()), Ok(None));
    let empty = Scene::new(Map { obstacles: Vec::new(), ..s.map().clone() }).unwrap();
    assert_eq!(separating_wall(&empty, &below, &above, &Budget::default()), Ok(None));
}

#[test]
fn an_open_ring_is_not_separated() {
    let s = ring_scene(true, Vec::new());
    let budget = Budget::default();
    assert_eq!(separating_wall(&s, &inside(), &outside(), &budget), Ok(None));
    let all: Vec<usize> = (0..s.n_obstacles()).collect();
    assert_eq!(separates(&s, &all, &inside(), &outside(), &budget), Ok(false));
}

#[test]
fn stacked_copies_of_a_ring_member_keep_the_grid_small() {
    // Member 5 three hundred times over: every cell it swallows remembers
    // only MAX_SWALLOWERS of them, and the copies (names, so dropped before
    // any number) are not named.
    let phi = 2.0 * PI * 5.0 / 12.0;
    let (x, y) = (100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin());
    let copies = (0..300).map(|i| circle(ObstacleId::Str(format!("copy{i:03}")), x, y, 12.0)).collect();
    let s = ring_scene(false, copies);
    let grid = Grid::build(&s, &Budget::default()).unwrap();
    // Member 5 and the first copies fill every cell's list; the rest hold none.
    assert!(!grid.swallowed_by(12).is_empty());
    assert!((12 + MAX_SWALLOWERS..s.n_obstacles()).all(|i| grid.swallowed_by(i).is_empty()));
    let wall = separating_wall(&s, &inside(), &outside(), &Budget::default()).unwrap().unwrap();
    assert_eq!(wall, Wall { obstacles: ints(0..12), minimal: true });
}
