//! What one PlanPath costs, stage by stage, on the first map of each paper
//! family: the full pipeline (plan, verify, smooth, verify, measure) and each
//! stage alone on the same path. The service answers every PlanPath with
//! this pipeline, so these are the figures behind its throughput.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tig_core::mapgen::{generate, Family};
use tig_core::metrics::PathMetrics;
use tig_core::pipeline::plan_path;
use tig_core::planner::{Budget, Planner, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::{smooth, SmoothParams};
use tig_core::verify::verify_polyline;

fn pipeline_stages(c: &mut Criterion) {
    let mut group = c.benchmark_group("pipeline");
    group.sample_size(30);
    for family in [Family::Short, Family::Dense] {
        let file = generate(family, 1);
        let scene = Scene::new(file.map.clone()).unwrap();
        let stig = STig::default();
        let params = SmoothParams::default();
        let budget = Budget::default();
        let full = plan_path(&scene, &stig, file.start, file.goal, Some(&params), &budget)
            .expect("family maps are reachable");
        let raw = full.waypoints.clone();
        let sampled = full.flyable().to_vec();
        group.bench_function(format!("{family}/full"), |b| {
            b.iter(|| plan_path(&scene, &stig, black_box(file.start), file.goal, Some(&params), &budget))
        });
        group.bench_function(format!("{family}/plan"), |b| {
            b.iter(|| stig.plan(&scene, black_box(file.start), file.goal, &budget))
        });
        group.bench_function(format!("{family}/smooth"), |b| {
            b.iter(|| smooth(&scene, black_box(&raw), &params))
        });
        group.bench_function(format!("{family}/verify-smoothed"), |b| {
            b.iter(|| verify_polyline(&scene, black_box(&sampled)))
        });
        group.bench_function(format!("{family}/metrics-smoothed"), |b| {
            b.iter(|| PathMetrics::compute(&scene, black_box(&sampled)))
        });
    }
    group.finish();
}

criterion_group!(benches, pipeline_stages);
criterion_main!(benches);
