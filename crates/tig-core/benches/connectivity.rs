//! The connectivity proof of "no path" and its minimal wall: the proof alone
//! ([`separates`] on every obstacle: the grid and one flood fill) against the
//! proof with the wall reduced to an inclusion-minimal one
//! ([`separating_wall`]), on `examples/maps/unreachable_a.json` and on a ring
//! of 40 ellipses around the goal among 1,000 obstacles. Before timing, the
//! bench checks the wall it names: the ring and nothing else.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use std::f64::consts::TAU;
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Map, MapFile, Obstacle, ObstacleId};
use tig_core::planner::connectivity::{separates, separating_wall};
use tig_core::planner::Budget;
use tig_core::scene::Scene;

/// Ids 0-39: a ring of radius 150 m about (1000, 1000); ids 40-999: circles
/// of radius 4-12 m on a jittered lattice over the 2 km map, none near the
/// goal or the start, many on or across the ring.
fn enclosure_1000() -> (Scene, Point, Point) {
    let ring = (0..40).map(|i| {
        let phi = TAU * i as f64 / 40.0;
        let (x, y) = (1000.0 + 150.0 * phi.cos(), 1000.0 + 150.0 * phi.sin());
        Obstacle { id: ObstacleId::Int(i), x, y, a: 16.0, b: 6.0, theta: phi + TAU / 4.0 }
    });
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut unit = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (goal, start) = (Point::new(1000.0, 1000.0), Point::new(20.0, 20.0));
    let mut clutter = Vec::new();
    while clutter.len() < 960 {
        let (x, y, r) = (40.0 + 1920.0 * unit(), 40.0 + 1920.0 * unit(), 4.0 + 8.0 * unit());
        let p = Point::new(x, y);
        if (p - goal).norm() > r + 30.0 && (p - start).norm() > r + 30.0 {
            let id = ObstacleId::Int(40 + clutter.len() as i64);
            clutter.push(Obstacle { id, x, y, a: r, b: r, theta: 0.0 });
        }
    }
    let map = Map {
        name: "enclosure-1000".into(),
        bounds: Bounds::from([0.0, 0.0, 2000.0, 2000.0]),
        safety_margin: 2.0,
        clearance: Default::default(),
        obstacles: ring.chain(clutter).collect(),
    };
    (Scene::new(map).unwrap(), start, goal)
}

fn wall(c: &mut Criterion) {
    let file = MapFile::from_json(include_str!("../../../examples/maps/unreachable_a.json")).unwrap();
    let unreachable = (Scene::new(file.map).unwrap(), file.start, file.goal);
    let mut group = c.benchmark_group("connectivity");
    group.sample_size(20);
    for (name, (scene, start, goal), ring) in
        [("unreachable_a", unreachable, 10), ("enclosure_1000", enclosure_1000(), 40)]
    {
        let budget = Budget::default();
        let named = separating_wall(&scene, &start, &goal, &budget).unwrap().expect("walled off");
        let want: Vec<ObstacleId> = (0..ring).map(ObstacleId::Int).collect();
        assert_eq!((named.obstacles, named.minimal), (want, true), "{name}");
        let all: Vec<usize> = (0..scene.n_obstacles()).collect();
        group.bench_function(format!("{name}/proof"), |b| {
            b.iter(|| separates(&scene, &all, black_box(&start), &goal, &budget))
        });
        group.bench_function(format!("{name}/minimal_wall"), |b| {
            b.iter(|| separating_wall(&scene, black_box(&start), &goal, &budget))
        });
    }
    group.finish();
}

criterion_group!(benches, wall);
criterion_main!(benches);
