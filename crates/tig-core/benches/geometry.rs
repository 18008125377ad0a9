//! Hot geometry paths: the segment-ellipse test and the scene's first-hit
//! query, on seeded inputs. Each bench first checks its inputs give the
//! known answer, so it cannot time a broken query.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tig_core::geometry::{Ellipse, Point, SegmentHit};
use tig_core::mapgen::{generate, Family};
use tig_core::scene::Scene;

fn segment_ellipse(c: &mut Criterion) {
    let e = Ellipse::new(Point::new(50.0, 50.0), 20.0, 8.0, 0.7);
    let (p, q) = (Point::new(0.0, 50.0), Point::new(100.0, 50.0));
    let (miss_p, miss_q) = (Point::new(0.0, 90.0), Point::new(100.0, 90.0));
    assert!(matches!(e.segment_hit(&p, &q), SegmentHit::Enters { .. }));
    assert_eq!(e.segment_hit(&miss_p, &miss_q), SegmentHit::Miss);
    c.bench_function("segment_hit secant", |b| {
        b.iter(|| black_box(&e).segment_hit(black_box(&p), black_box(&q)))
    });
    c.bench_function("segment_hit miss", |b| {
        b.iter(|| black_box(&e).segment_hit(black_box(&miss_p), black_box(&miss_q)))
    });
    c.bench_function("tangent_points", |b| b.iter(|| black_box(&e).tangent_points(black_box(&p))));
}

fn first_hit(c: &mut Criterion) {
    for family in [Family::Short, Family::Dense] {
        let file = generate(family, 1);
        let scene = Scene::new(file.map.clone()).unwrap();
        // The start-goal segment of a generated map is blocked (checked), and
        // the brute-force first hit agrees with the grid's.
        let hit = scene.first_hit(&file.start, &file.goal).expect("the straight line is blocked");
        let brute = scene
            .shapes()
            .iter()
            .enumerate()
            .filter_map(|(i, e)| match e.segment_hit(&file.start, &file.goal) {
                SegmentHit::Enters { t_in, .. } => Some((t_in, i)),
                SegmentHit::Miss => None,
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert_eq!(hit.shape_idx, brute.1);
        c.bench_function(&format!("first_hit {family}"), |b| {
            b.iter(|| scene.first_hit(black_box(&file.start), black_box(&file.goal)))
        });
    }
}

criterion_group!(benches, segment_ellipse, first_hit);
criterion_main!(benches);
