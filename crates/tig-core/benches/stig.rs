//! S-TIG plan time per map family on seeded maps. Before timing, the bench
//! verifies the path with the exact check and compares its length with the
//! tangent-graph optimum (within 5 %), so a fast wrong planner fails here.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tig_core::mapgen::{generate, Family};
use tig_core::metrics;
use tig_core::planner::{Budget, Planner, STig, TangentGraph};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

fn stig_per_family(c: &mut Criterion) {
    let mut group = c.benchmark_group("s-tig");
    group.sample_size(20);
    for family in Family::ALL {
        let file = generate(family, 1);
        let scene = Scene::new(file.map.clone()).unwrap();
        let stig = STig::default();
        let plan =
            stig.plan(&scene, file.start, file.goal, &Budget::default()).expect("family maps are reachable");
        verify_polyline(&scene, &plan.waypoints).expect("the timed path passes the exact check");
        let best =
            TangentGraph::default().optimal_path(&scene, file.start, file.goal, &Budget::default()).unwrap();
        let ratio = metrics::length(&plan.waypoints) / best.exact_length_m;
        assert!((1.0 - 1e-9..1.05).contains(&ratio), "{family}: {ratio}");
        group.bench_function(family.to_string(), |b| {
            b.iter(|| stig.plan(&scene, black_box(file.start), black_box(file.goal), &Budget::default()))
        });
    }
    group.finish();
}

criterion_group!(benches, stig_per_family);
criterion_main!(benches);
