//! The dynamic baselines of the paper's tables 3 and 4 (APF and APPATT /
//! DETG-TG): a flight that replans from scratch with a static planner on
//! the obstacles it knows, every time a newly sensed or popped-up obstacle
//! cuts the rest of its path.
//!
//! It mirrors [`super::simulate()`]: the same modes, sensor rule
//! ([`super::knowledge`]: an obstacle becomes known when its inflated
//! boundary is within the sensor range),
//! pop-up triggers, step, time budget and safety check of every step against
//! every obstacle that exists, so its results sit beside D-TIG's in one
//! table. Unlike D-TIG it has no incremental repair: a replan that fails is
//! the end of the flight (reported as unreachable, the tables' N/A).

use super::simulate::{walk, Outcome, Popup, SimError, SimParams, Trigger};
use crate::geometry::Point;
use crate::map::{MapFile, ObstacleId};
use crate::metrics;
use crate::planner::{Budget, Planner};
use crate::scene::Scene;
use crate::verify::verify_polyline;
use std::collections::HashSet;
use std::time::Duration;

/// What a baseline flight did.
#[derive(Debug, Clone)]
pub struct BaselineFlight {
    pub outcome: Outcome,
    pub trajectory: Vec<Point>,
    pub flown_length_m: f64,
    pub turning_rad: f64,
    /// Plans made, the initial one included.
    pub n_plans: usize,
    /// Planning time summed over every plan.
    pub plan_time: Duration,
}

/// Flies `file.start` to `file.goal` replanning with `planner`.
pub fn fly_with_planner(
    file: &MapFile,
    popups: &[Popup],
    params: &SimParams,
    planner: &dyn Planner,
    budget: &Budget,
) -> Result<BaselineFlight, SimError> {
    for (name, v) in
        [("sensor range", params.sensor_range_m), ("speed", params.speed_mps), ("step", params.step_s)]
    {
        if !(v.is_finite() && v > 0.0) {
            return Err(SimError::BadParam(name));
        }
    }
    let mut world =
        Scene::new(file.map.clone()).map_err(super::FlightError::from)?.into_query(&file.start, &file.goal).0;
    let sensor = params.sensor();
    let mut known = sensor.known_before_sensing(&file.map);
    let mut known_ids: HashSet<ObstacleId> = known.obstacles.iter().map(|o| o.id.clone()).collect();
    let mut pending = popups.to_vec();
    let mut appeared: Vec<ObstacleId> = Vec::new();
    let margin = file.map.safety_margin;
    let straight = (file.goal - file.start).norm();
    let max_time = params.max_time_s.unwrap_or(50.0 * straight.max(1.0) / params.speed_mps);
    let mut out = BaselineFlight {
        outcome: Outcome::Reached,
        trajectory: vec![file.start],
        flown_length_m: 0.0,
        turning_rad: 0.0,
        n_plans: 0,
        plan_time: Duration::ZERO,
    };
    let mut pos = file.start;
    let mut path: Vec<Point> = Vec::new();
    let mut t = 0.0;
    let outcome = loop {
        // Pop-ups that are due come into existence.
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut pending).into_iter().partition(|p| match p
            .trigger
        {
            Trigger::AtTime(at) => t >= at,
            Trigger::WithinDistance(d) => p.obstacle.ellipse().inflated(margin).signed_distance(&pos) <= d,
        });
        pending = later;
        if !due.is_empty() {
            let mut map = world.map().clone();
            for p in &due {
                appeared.push(p.obstacle.id.clone());
                map.obstacles.push(p.obstacle.clone());
            }
            world =
                Scene::new(map).expect("pop-ups are valid obstacles").into_query(&file.start, &file.goal).0;
        }
        // Sensing.
        let sensed_idx = sensor.sense_new(&world, &pos, &mut known_ids);
        let sensed = !sensed_idx.is_empty();
        known.obstacles.extend(sensed_idx.into_iter().map(|idx| world.map().obstacles[idx].clone()));
        let scene = Scene::new(known.clone()).expect("known obstacles are valid");
        if let Some(idx) = scene.containing_obstacle(&pos) {
            let obstacle = scene.obstacle_id(idx).clone();
            break Outcome::Collision { popup_too_close: appeared.contains(&obstacle), obstacle };
        }
        if path.is_empty() || (sensed && !scene.is_polyline_clear(&path)) {
            out.n_plans += 1;
            match planner.plan(&scene, pos, file.goal, budget) {
                Ok(plan) => {
                    out.plan_time += plan.stats.plan_time;
                    path = plan.waypoints;
                }
                Err(no) => {
                    out.plan_time += no.stats.plan_time;
                    break Outcome::Unreachable { wall: no.reason.wall(), reason: no.reason.to_string() };
                }
            }
        }
        if (pos - file.goal).norm() <= 1e-9 {
            break Outcome::Reached;
        }
        if t >= max_time {
            break Outcome::Unreachable {
                reason: format!("the goal was not reached within the flight time budget of {max_time:.0} s"),
                wall: None,
            };
        }
        let (next, passed) = walk(&path, params.speed_mps * params.step_s);
        let mut step = vec![pos];
        step.extend_from_slice(&passed);
        step.push(next);
        let collided = verify_polyline(&world, &step);
        out.trajectory.extend_from_slice(&step[1..]);
        if let Some(obstacle_idx) = collided.err().and_then(|v| v.obstacle_idx()) {
            let obstacle = world.obstacle_id(obstacle_idx).clone();
            break Outcome::Collision { popup_too_close: appeared.contains(&obstacle), obstacle };
        }
        // The rest of the path from the new position.
        let k = passed.len();
        let mut rest = vec![next];
        rest.extend_from_slice(&path[(k + 1).min(path.len() - 1)..]);
        if rest.len() >= 2 && rest[rest.len() - 1] == rest[rest.len() - 2] {
            rest.pop();
        }
        path = if rest.len() == 1 { vec![next, next] } else { rest };
        pos = next;
        t += params.step_s;
    };
    out.outcome = outcome;
    out.flown_length_m = metrics::length(&out.trajectory);
    out.turning_rad = metrics::turning(&out.trajectory);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamic::Mode;
    use crate::mapgen::{generate, Family};
    use crate::planner::{Appatt, STig};

    #[test]
    fn appatt_flies_an_unknown_sparse_map_safely_and_no_shorter_than_the_known_map_optimum() {
        let file = generate(Family::Sparse, 25);
        let params = SimParams { mode: Mode::Unknown, ..SimParams::default() };
        for planner in [&Appatt as &dyn Planner, &STig::default()] {
            let r = fly_with_planner(&file, &[], &params, planner, &Budget::default()).unwrap();
            assert!(!matches!(r.outcome, Outcome::Collision { .. }), "{:?}", r.outcome);
            if r.outcome == Outcome::Reached {
                assert!((r.trajectory.last().unwrap() - file.goal).norm() < 1e-9);
                let scene = Scene::new(file.map.clone()).unwrap();
                let best = crate::planner::TangentGraph::default()
                    .optimal_path(&scene, file.start, file.goal, &Budget::default())
                    .unwrap();
                assert!(r.flown_length_m >= best.exact_length_m - 1e-6);
                assert!(r.n_plans >= 1);
            }
        }
    }
}
