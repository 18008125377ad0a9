//! Every map the repository ships is planned, and its `expect` field holds:
//! invalid maps are rejected with a named error, unreachable goals get "no
//! path" with the wall, and every returned path passes the exact check.

use tig_core::map::{Bounds, MapFile, MAX_COORD_M, MIN_BOUNDS_SIDE_M};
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

/// `map` with every length (bounds, centres, semi-axes, margin, endpoints)
/// multiplied by `k`.
fn scaled(file: &MapFile, k: f64) -> MapFile {
    let mut out = file.clone();
    out.map.bounds = Bounds { min: file.map.bounds.min * k, max: file.map.bounds.max * k };
    out.map.safety_margin *= k;
    for o in &mut out.map.obstacles {
        (o.x, o.y, o.a, o.b) = (o.x * k, o.y * k, o.a * k, o.b * k);
    }
    (out.start, out.goal) = (out.start * k, out.goal * k);
    out
}

fn length(plan: &tig_core::planner::Plan) -> f64 {
    plan.waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The problem has no length scale of its own: the same map drawn a million
/// times larger (or a thousand times smaller) is the same problem. Every
/// reachable shipped map, scaled by each factor the documented coordinate
/// ranges allow, still gets a verified path, about `k` times as long as at
/// scale 1. (S-TIG once answered no_path on a clear 2,000 km map,
/// `bigscale_a.json`: its 1 m virtual margin made every wrap step smaller
/// than a treatedSet bin.) Below scale 1 the default 1 m virtual margin is
/// large next to the obstacles and costs some length, hence the looser bound
/// there. Under `eq1`: the offset model is not scale-free by design (its
/// covers may overshoot by `0.4 max(0.1 m, 0.05 r)`, an absolute floor), so
/// narrow_a's corridor, 1 m wider than `2 r`, is 1 mm wider at scale 1e-3
/// and may close under offset (it does: "separated by 0, 1").
#[test]
fn scaled_maps_get_paths_whose_length_scales() {
    const FACTORS: [f64; 10] = [1e-3, 1e-2, 0.1, 1.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6];
    let mut planned = 0;
    for (name, text) in example_maps() {
        let expect: serde_json::Value =
            serde_json::from_str::<serde_json::Value>(&text).unwrap()["expect"].clone();
        // The dense maps take seconds per plan in a debug build at large
        // scales; the sparse, short, large, narrow, U-trap and wall maps cover
        // the geometry.
        if expect["reachable"] != true || name.starts_with("dense") {
            continue;
        }
        let mut file = MapFile::from_json(&text).unwrap();
        file.map.clearance = tig_core::map::Clearance::Eq1;
        let base = {
            let scene = Scene::new(file.map.clone()).unwrap();
            length(&STig::default().plan(&scene, file.start, file.goal, &Budget::default()).unwrap())
        };
        for k in FACTORS {
            let at = scaled(&file, k);
            let Ok(scene) = at.validate().and_then(|()| Scene::new(at.map.clone())) else {
                // Outside the documented ranges (a side under 1 m, a
                // coordinate over 1e9 m): validation's business, not this test's.
                let b = at.map.bounds;
                let side = b.width().min(b.height());
                let obstacles = at.map.obstacles.iter().flat_map(|o| [o.x, o.y, o.a, o.b]);
                let far = obstacles
                    .chain([b.min.x, b.min.y, b.max.x, b.max.y, at.map.safety_margin])
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(
                    side < MIN_BOUNDS_SIDE_M || far > MAX_COORD_M,
                    "{name} x{k}: refused inside the ranges"
                );
                continue;
            };
            let plan = STig::default()
                .plan(&scene, at.start, at.goal, &Budget::default())
                .unwrap_or_else(|e| panic!("{name} x{k}: {e:?}"));
            verify_polyline(&scene, &plan.waypoints).unwrap_or_else(|v| panic!("{name} x{k}: {v}"));
            let ratio = length(&plan) / k / base;
            let (lo, hi) = if k >= 1.0 { (0.99, 1.01) } else { (0.95, 1.10) };
            assert!((lo..=hi).contains(&ratio), "{name} x{k}: length {ratio} times the scaled length at 1");
            planned += 1;
        }
    }
    assert!(planned >= 40, "only {planned} scaled maps planned");
}

/// Plans `file` under its own clearance model, which must be the default
/// (`offset`: the shipped maps and `tig gen`'s have no `clearance` field),
/// with S-TIG and smoothing; `false` when there is no path, else checks that
/// the raw and the smoothed path keep the margin from every real obstacle
/// (less the verifier's tolerance) and that no endpoint asked for less.
fn default_keeps_the_margin(name: &str, file: MapFile) -> bool {
    use tig_core::geometry::tolerance::COLLISION_DEPTH_M;
    use tig_core::map::Clearance;
    use tig_core::metrics::min_clearance;
    use tig_core::pipeline::plan_path;
    use tig_core::smoothing::SmoothParams;
    assert_eq!(file.map.clearance, Clearance::Offset, "{name}: the default model is offset");
    let scene = Scene::new(file.map.clone()).unwrap();
    let smoothing = SmoothParams::default();
    let Ok(path) =
        plan_path(&scene, &STig::default(), file.start, file.goal, Some(&smoothing), &Budget::default())
    else {
        return false;
    };
    assert_eq!(path.clearance, Clearance::Offset, "{name}");
    assert!(path.warnings.is_empty(), "{name}: {:?}", path.warnings);
    let real: Vec<_> = file.map.obstacles.iter().map(|o| o.ellipse()).collect();
    let r = file.map.safety_margin;
    for (poly, which) in [(&path.waypoints[..], "raw"), (path.flyable(), "smoothed")] {
        let d = min_clearance(poly, &real);
        assert!(
            d >= r - COLLISION_DEPTH_M,
            "{name}: the {which} path is {d} m from a real obstacle, margin {r}"
        );
    }
    true
}

/// Under the default model (offset) every solvable shipped map gets raw
/// and smoothed paths at least the margin from every real obstacle
/// (`min_clearance_real >= r_safe`), narrow_a (a corridor 2 r + 1 m wide
/// between two long walls, which the one-ellipse cover closed) included.
#[test]
fn example_maps_under_the_default_keep_the_margin_from_the_real_obstacles() {
    let mut planned = 0;
    for (name, text) in example_maps() {
        let Ok(file) = MapFile::from_json(&text) else { continue };
        if default_keeps_the_margin(&name, file) {
            planned += 1;
        } else {
            assert_eq!(name, "unreachable_a.json", "{name} has no path under offset");
        }
    }
    assert!(planned >= 9, "{planned}");
}

/// Under the default model (offset), a generated map of every `tig gen`
/// family and every hard family of `tig bench suite` (one seed each) gets
/// raw and smoothed paths at least the margin from every real obstacle.
/// (Fat elongated obstacles of the random families may keep the single
/// cover, `Scene::unfitted_obstacles`; that costs corridors, never
/// clearance.)
#[test]
fn generated_maps_under_the_default_keep_the_margin_from_the_real_obstacles() {
    use tig_core::mapgen::{generate, generate_hard, Family, HardFamily};
    let files: Vec<MapFile> = Family::ALL
        .iter()
        .map(|&f| generate(f, 7))
        .chain(HardFamily::ALL.iter().map(|&f| generate_hard(f, 7)))
        .collect();
    for file in files {
        let name = file.map.name.clone();
        assert!(default_keeps_the_margin(&name, file), "{name} has no path under offset");
    }
}
