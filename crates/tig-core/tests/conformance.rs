//! One harness, every planner (OMPL's `2dcircles_optimize` style): each
//! planner runs on the same seeded maps through `pipeline::plan_path`, so
//! every path it returns has passed the exact check; every path must run
//! from start to goal and be no shorter than the exact tangent-graph optimum
//! (less 1e-6 m: nothing beats the optimum); every failure must be a typed
//! "no path", never a rejected path.

use tig_core::map::MapFile;
use tig_core::mapgen::{generate, Family};
use tig_core::metrics;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{Budget, PlannerKind, TangentGraph};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

/// Runs every planner on the map; returns the names of those that found a path.
fn conform(file: &MapFile) -> Vec<&'static str> {
    let scene = Scene::new(file.map.clone()).unwrap();
    let optimum = TangentGraph::default()
        .optimal_path(&scene, file.start, file.goal, &Budget::default())
        .expect("generated maps are reachable")
        .exact_length_m;
    let mut solved = Vec::new();
    for kind in PlannerKind::ALL {
        let (name, planner) = (kind.name(), kind.planner());
        match plan_path(&scene, planner.as_ref(), file.start, file.goal, None, &Budget::default()) {
            Ok(path) => {
                verify_polyline(&scene, &path.waypoints).unwrap();
                assert_eq!(path.waypoints.first(), Some(&file.start), "{name} on {}", file.map.name);
                assert_eq!(path.waypoints.last(), Some(&file.goal), "{name} on {}", file.map.name);
                let len = metrics::length(&path.waypoints);
                assert!(
                    len >= optimum - 1e-6,
                    "{name} on {}: {len} m beats the optimum {optimum} m",
                    file.map.name
                );
                solved.push(name);
            }
            Err(PlanFailure::NoPath(_)) => {}
            Err(e @ PlanFailure::Rejected { .. }) => panic!("{name} on {}: {e}", file.map.name),
        }
    }
    solved
}

#[test]
fn every_planner_on_short_and_sparse_maps() {
    for (family, seed) in [(Family::Short, 1), (Family::Sparse, 2)] {
        let solved = conform(&generate(family, seed));
        // The complete planners must solve every (certified-reachable) map.
        for name in ["s-tig", "astar", "tangent-graph", "prm-shortcut"] {
            assert!(solved.contains(&name), "{name} failed on {family} {seed}: solved {solved:?}");
        }
    }
}

#[test]
fn every_planner_on_a_dense_map() {
    // Large maps are left to `tig bench paper` (a 1,000,000-cell A* grid is
    // slow in a debug build); dense maps exercise the overlaps.
    for (family, seed) in [(Family::Dense, 1)] {
        let solved = conform(&generate(family, seed));
        for name in ["s-tig", "astar", "tangent-graph"] {
            assert!(solved.contains(&name), "{name} failed on {family} {seed}: solved {solved:?}");
        }
    }
}
