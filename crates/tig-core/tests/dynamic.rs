//! D-TIG in the simulator: random maps of every family in both modes, pop-ups
//! dropped onto the planned path, U-traps and walled-off goals. The simulator
//! verifies every step against every obstacle that exists; these tests assert
//! the outcomes and check the flown trajectory once more on their own.

use tig_core::dynamic::{popups_across_path, simulate, Mode, Outcome, Popup, SimParams, SimResult, Trigger};
use tig_core::map::{MapFile, Obstacle, ObstacleId};
use tig_core::mapgen::{generate, Family};
use tig_core::planner::{Budget, Planner, STig};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

fn reachable(file: &MapFile) -> bool {
    let scene = Scene::new(file.map.clone()).unwrap();
    STig::default().plan(&scene, file.start, file.goal, &Budget::default()).is_ok()
}

/// The trajectory against the map plus the pop-ups that appeared.
fn check_trajectory(file: &MapFile, popups: &[Popup], r: &SimResult) {
    let mut world = file.map.clone();
    world
        .obstacles
        .extend(popups.iter().filter(|p| r.appeared.contains(&p.obstacle.id)).map(|p| p.obstacle.clone()));
    let scene = Scene::new(world).unwrap();
    verify_polyline(&scene, &r.trajectory).unwrap_or_else(|v| panic!("{}: {v}", file.map.name));
    assert_eq!(r.trajectory[0], file.start);
}

#[test]
fn partial_mode_avoids_popups_on_every_family() {
    let params = SimParams { mode: Mode::Partial, step_s: 0.2, ..SimParams::default() };
    for family in Family::ALL {
        for seed in 1..=6 {
            let file = generate(family, seed);
            if !reachable(&file) {
                continue;
            }
            let popups = popups_across_path(&file, params.sensor_range_m, 3);
            let r = simulate(&file, &popups, &params).unwrap();
            check_trajectory(&file, &popups, &r);
            match &r.outcome {
                Outcome::Reached => assert!(!popups.is_empty() || r.replans.is_empty()),
                // A pop-up may wall the goal off: then it must say so.
                Outcome::Unreachable { reason, .. } => assert!(!reason.is_empty()),
                Outcome::Collision { .. } => panic!("{family} seed {seed}: {:?}", r.outcome),
            }
            if !popups.is_empty() && r.outcome == Outcome::Reached {
                assert!(
                    !r.replans.is_empty(),
                    "{family} seed {seed}: pop-ups on the path must cause replans"
                );
            }
        }
    }
}

#[test]
fn unknown_mode_reaches_every_reachable_goal() {
    let params = SimParams { mode: Mode::Unknown, step_s: 0.2, ..SimParams::default() };
    for family in Family::ALL {
        for seed in 1..=6 {
            let file = generate(family, seed);
            let r = simulate(&file, &[], &params).unwrap();
            check_trajectory(&file, &[], &r);
            if reachable(&file) {
                assert_eq!(r.outcome, Outcome::Reached, "{family} seed {seed}");
                assert_eq!(*r.trajectory.last().unwrap(), file.goal);
            } else {
                assert!(
                    matches!(r.outcome, Outcome::Unreachable { .. }),
                    "{family} seed {seed}: {:?}",
                    r.outcome
                );
            }
        }
    }
}

// Reading the shipped example maps is this test's job; the core itself reads no files.
#[allow(clippy::disallowed_methods)]
fn example(name: &str) -> MapFile {
    let path = format!("{}/../../examples/maps/{name}.json", env!("CARGO_MANIFEST_DIR"));
    MapFile::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn unknown_mode_escapes_the_u_trap_and_reports_the_walled_goal() {
    let params = SimParams { mode: Mode::Unknown, ..SimParams::default() };
    let utrap = example("utrap_a");
    let r = simulate(&utrap, &[], &params).unwrap();
    check_trajectory(&utrap, &[], &r);
    assert_eq!(r.outcome, Outcome::Reached);
    let walled = example("unreachable_a");
    let r = simulate(&walled, &[], &params).unwrap();
    check_trajectory(&walled, &[], &r);
    assert!(matches!(r.outcome, Outcome::Unreachable { .. }), "{:?}", r.outcome);
}

#[test]
fn the_simulator_records_what_was_sensed_when() {
    let params = SimParams { mode: Mode::Unknown, ..SimParams::default() };
    let file = example("dense_a");
    let r = simulate(&file, &[], &params).unwrap();
    assert_eq!(r.outcome, Outcome::Reached);
    assert!(r.sensed.len() >= 2, "a dense unknown map is sensed step by step: {:?}", r.sensed);
    let mut seen = std::collections::HashSet::new();
    for (k, s) in r.sensed.iter().enumerate() {
        assert!(!s.obstacles.is_empty());
        assert!(k == 0 || s.time_s > r.sensed[k - 1].time_s, "one event per step, in time order");
        assert!(r.trajectory.contains(&s.position), "sensed where the vehicle was");
        for id in &s.obstacles {
            assert!(seen.insert(id.clone()), "{id} sensed twice");
            let o = file.map.obstacles.iter().find(|o| &o.id == id).expect("a map obstacle");
            assert!(params.sensor().in_range(o, file.map.safety_margin, &s.position), "{id} out of range");
        }
    }
    // Every replan is caused by something sensed at or before it.
    for e in &r.replans {
        for id in &e.blocked_by {
            let when = r.sensed.iter().find(|s| s.obstacles.contains(id)).map(|s| s.time_s);
            assert!(
                when.is_some_and(|t| t <= e.time_s),
                "{id} blocked a replan at {} s before it was sensed",
                e.time_s
            );
        }
    }
    // In partial mode the map is known at take-off: only pop-ups are sensed.
    let params = SimParams { mode: Mode::Partial, ..SimParams::default() };
    let popups = popups_across_path(&file, params.sensor_range_m, 3);
    let r = simulate(&file, &popups, &params).unwrap();
    let popup_ids: Vec<&ObstacleId> = popups.iter().map(|p| &p.obstacle.id).collect();
    assert!(!r.sensed.is_empty());
    assert!(r.sensed.iter().flat_map(|s| &s.obstacles).all(|id| popup_ids.contains(&id)), "{:?}", r.sensed);
}

#[test]
fn a_popup_on_top_of_the_vehicle_is_reported_not_hidden() {
    let file = example("short_a");
    let popup = Popup {
        obstacle: Obstacle {
            id: ObstacleId::Str("drop".into()),
            x: file.start.x + 1.0,
            y: file.start.y,
            a: 4.0,
            b: 4.0,
            theta: 0.0,
        },
        trigger: Trigger::AtTime(0.0),
    };
    let r = simulate(&file, &[popup], &SimParams::default()).unwrap();
    assert_eq!(
        r.outcome,
        Outcome::Collision { obstacle: ObstacleId::Str("drop".into()), popup_too_close: true }
    );
}

/// Issue 13, item 6: sensed and pop-up obstacles and the simulator's
/// per-step check follow the map's clearance model. On walls_a (long thin
/// walls, margin 3 m) under the default, offset, the trajectory flown with
/// every wall sensed in flight (unknown mode) and the one flown round three
/// pop-ups dropped across the path (partial mode) keep the margin from every
/// real obstacle that exists, pop-ups included. The same unknown-mode flight
/// under eq1 comes closer than the margin near a wall's tip: the model, not
/// luck, is what keeps the margin.
#[test]
fn sensed_and_popup_obstacles_and_the_step_check_follow_the_map_model() {
    use tig_core::geometry::tolerance::COLLISION_DEPTH_M;
    use tig_core::map::Clearance;
    use tig_core::metrics::min_clearance;
    let file = example("walls_a");
    assert_eq!(file.map.clearance, Clearance::Offset, "a map file without the field is offset");
    let r_safe = file.map.safety_margin;
    let flown_clearance = |file: &MapFile, popups: &[Popup], mode: Mode| {
        let params = SimParams { mode, step_s: 0.5, ..SimParams::default() };
        let r = simulate(file, popups, &params).unwrap();
        assert_eq!(r.outcome, Outcome::Reached, "{mode:?} under {}", file.map.clearance);
        check_trajectory(file, popups, &r);
        let appeared = popups.iter().filter(|p| r.appeared.contains(&p.obstacle.id)).map(|p| &p.obstacle);
        let real: Vec<_> = file.map.obstacles.iter().chain(appeared).map(Obstacle::ellipse).collect();
        (min_clearance(&r.trajectory, &real), r.appeared.len())
    };
    let (d, _) = flown_clearance(&file, &[], Mode::Unknown);
    assert!(d >= r_safe - COLLISION_DEPTH_M, "unknown mode: {d} m from a real wall, margin {r_safe}");
    let popups = popups_across_path(&file, SimParams::default().sensor_range_m, 3);
    let (d, appeared) = flown_clearance(&file, &popups, Mode::Partial);
    assert!(appeared > 0, "the pop-ups appeared");
    assert!(d >= r_safe - COLLISION_DEPTH_M, "partial mode: {d} m from a real obstacle, margin {r_safe}");
    let mut eq1 = file.clone();
    eq1.map.clearance = Clearance::Eq1;
    let (d, _) = flown_clearance(&eq1, &[], Mode::Unknown);
    assert!(d < r_safe - 0.1, "under eq1 the flight passes {d} m from a wall's tip, margin {r_safe}");
}
