//! Every map the repository ships is planned, and its `expect` field holds:
//! invalid maps are rejected with a named error, unreachable goals get "no
//! path" with the wall, and every returned path passes the exact check.

use tig_core::map::MapFile;
use tig_core::planner::{Budget, NoPathReason, Planner, STig};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

// Reading the shipped example maps is this test's job; the core itself reads no files.
#[allow(clippy::disallowed_methods)]
fn example_maps() -> Vec<(String, String)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/maps");
    let mut maps: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| {
            (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    maps.sort();
    assert!(maps.len() >= 10);
    maps
}

#[test]
fn example_maps_meet_their_expectations() {
    for (name, text) in example_maps() {
        let expect: serde_json::Value =
            serde_json::from_str::<serde_json::Value>(&text).unwrap()["expect"].clone();
        let parsed = MapFile::from_json(&text);
        if expect["start_goal_valid"] == false {
            let err = parsed.expect_err(&name);
            assert!(!err.to_string().is_empty());
            continue;
        }
        let file = parsed.unwrap_or_else(|e| panic!("{name}: {e}"));
        let scene = Scene::new(file.map.clone()).unwrap();
        let result = STig::default().plan(&scene, file.start, file.goal, &Budget::default());
        match (expect["reachable"].as_bool().unwrap(), result) {
            (true, Ok(plan)) => {
                verify_polyline(&scene, &plan.waypoints).unwrap_or_else(|v| panic!("{name}: {v}"));
                assert_eq!(plan.waypoints.first(), Some(&file.start));
                assert_eq!(plan.waypoints.last(), Some(&file.goal));
                let len: f64 = plan.waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                eprintln!(
                    "{name}: length {len:.2} expansions {} time {:?}",
                    plan.stats.expansions, plan.stats.plan_time
                );
            }
            (false, Err(no)) => {
                assert!(
                    matches!(no.reason, NoPathReason::Separated { ref wall, .. } if !wall.is_empty()),
                    "{name}: {:?}",
                    no.reason
                );
            }
            (want, got) => panic!("{name}: expected reachable={want}, got {got:?}"),
        }
    }
}
