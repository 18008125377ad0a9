//! APPATT / SETG-TG, the paper's tangent-intersection baseline (section 4.1's
//! discussion of Fig. 3 and section 5.3): from the current node toward the
//! current target, the first obstacle hit is passed by a single waypoint at
//! the intersection of the tangent from the current node and the tangent
//! from the target, on the side that gives the shorter detour.
//!
//! The waypoint then becomes the target of the leg from the current node
//! (another obstacle may cut that leg), and once reached the node moves on
//! toward the remaining targets. The construction fails exactly where the
//! paper says it does, and each failure is answered as
//! [`NoPathReason::Infeasible`] naming the case:
//! - the two tangents on a side are parallel (Fig. 3b) or meet behind the
//!   current node or the target (Fig. 3c), on both sides;
//! - the intersection lies outside the map or inside another obstacle
//!   (overlapping obstacles), on both sides;
//! - a waypoint repeats (the loop the paper describes on overlapping
//!   obstacles), or the work bound is spent. The work is bounded by
//!   `4 * (obstacles + 4)` waypoints, so the planner never loops.

use super::{Budget, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::tolerance::TANGENT_GROWTH;
use crate::geometry::{cross, Point, Vector};
use crate::scene::Scene;
use std::time::Instant;

#[derive(Debug, Clone, Default)]
pub struct Appatt;

/// Why one side's waypoint cannot be built.
fn side_waypoint(scene: &Scene, obstacle: usize, c: &Point, t: &Point, left: bool) -> Result<Point, String> {
    let e = scene.shapes()[obstacle].grown(TANGENT_GROWTH);
    let (Some(tc), Some(tt)) = (e.tangent_points(c), e.tangent_points(t)) else {
        return Err("the node or the target touches the obstacle".into());
    };
    let ct = t - c;
    let pick = |pair: crate::geometry::TangentPair| {
        let l = cross(&ct, &(pair.left - c)) > 0.0;
        if l == left {
            pair.left
        } else {
            pair.right
        }
    };
    let (pc, pt) = (pick(tc), pick(tt));
    // Lines c + s (pc - c) and t + u (pt - t).
    let (d1, d2): (Vector, Vector) = (pc - c, pt - t);
    let den = cross(&d1, &d2);
    if den.abs() <= 1e-12 * d1.norm() * d2.norm() {
        return Err("the tangents from the node and the target are parallel (Fig. 3b)".into());
    }
    let s = cross(&(t - c), &d2) / den;
    let u = cross(&(t - c), &d1) / den;
    if s <= 0.0 || u <= 0.0 {
        return Err("the tangents from the node and the target do not meet ahead of both (Fig. 3c)".into());
    }
    let w = c + d1 * s;
    if !scene.map().bounds.contains(&w) {
        return Err("the tangent intersection lies outside the map (Fig. 3a)".into());
    }
    if let Some(other) = scene.containing_shape(&w) {
        return Err(format!(
            "the tangent intersection lies inside obstacle {} (overlapping obstacles)",
            scene.shape_id(other)
        ));
    }
    Ok(w)
}

impl Planner for Appatt {
    fn name(&self) -> &'static str {
        "appatt"
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        let t0 = Instant::now();
        let stats = |expansions| PlanStats { expansions, plan_time: t0.elapsed() };
        let fail =
            |reason: String, n| Err(NoPath { reason: NoPathReason::Infeasible(reason), stats: stats(n) });
        let max_waypoints = 4 * (scene.n_obstacles() + 4);
        let mut path = vec![start];
        let mut targets = vec![goal];
        let mut made: Vec<Point> = Vec::new();
        let mut steps = 0;
        while let Some(&t) = targets.last() {
            steps += 1;
            if let Some(reason) = budget.exhausted(steps) {
                return Err(NoPath { reason, stats: stats(steps) });
            }
            let c = *path.last().expect("the path has its start");
            let Some(hit) = scene.first_hit(&c, &t) else {
                path.push(t);
                targets.pop();
                continue;
            };
            if made.len() >= max_waypoints {
                return fail(
                    format!("APPATT did not reach the goal within {max_waypoints} waypoints"),
                    steps,
                );
            }
            let sides = [true, false].map(|left| side_waypoint(scene, hit.shape_idx, &c, &t, left));
            let best = sides.iter().filter_map(|r| r.as_ref().ok()).min_by(|a, b| {
                ((*a - c).norm() + (t - *a).norm()).total_cmp(&((*b - c).norm() + (t - *b).norm()))
            });
            let Some(&w) = best else {
                let why =
                    sides.iter().filter_map(|r| r.as_ref().err()).cloned().collect::<Vec<_>>().join("; ");
                return fail(
                    format!("APPATT cannot pass obstacle {}: {why}", scene.obstacle_id(hit.obstacle_idx)),
                    steps,
                );
            };
            if made.iter().any(|m| (m - w).norm() <= 1e-6 * (1.0 + w.coords.norm())) {
                return fail(
                    format!(
                        "APPATT loops: the waypoint at obstacle {} repeats",
                        scene.obstacle_id(hit.obstacle_idx)
                    ),
                    steps,
                );
            }
            made.push(w);
            targets.push(w);
        }
        Ok(Plan { waypoints: path, stats: stats(steps) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::verify::verify_polyline;

    fn scene(obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
        crate::scene::test_scene(200.0, 0.0, obstacles)
    }

    #[test]
    fn one_circle_is_passed_with_one_waypoint_at_the_tangent_intersection() {
        let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
        let plan =
            Appatt.plan(&s, Point::new(20.0, 100.0), Point::new(180.0, 100.0), &Budget::default()).unwrap();
        assert_eq!(plan.waypoints.len(), 3);
        verify_polyline(&s, &plan.waypoints).unwrap();
        // Symmetric: the waypoint is above or below the centre at 80 / sqrt(80^2 - 20^2) * 20.
        let w = plan.waypoints[1];
        assert!((w.x - 100.0).abs() < 1e-6);
        assert!(((w.y - 100.0).abs() - 20.0 * 80.0 / (80.0f64 * 80.0 - 400.0).sqrt()).abs() < 1e-4);
    }

    #[test]
    fn a_wall_whose_tangents_meet_off_the_map_is_reported_with_its_fig_3_case() {
        // A wall x^2/16 + y^2/99^2 = 1 across the map, start and goal 10 m
        // either side: the tangents touch at x = -1.6, y = +-90.7 and meet at
        // y = +-108 from the centre, outside the 200 m map on both sides.
        let s = scene(&[(100.0, 100.0, 4.0, 99.0, 0.0)]);
        let r = Appatt.plan(&s, Point::new(90.0, 100.0), Point::new(110.0, 100.0), &Budget::default());
        match r {
            Err(NoPath { reason: NoPathReason::Infeasible(why), .. }) => {
                assert!(why.contains("Fig. 3"), "{why}")
            }
            other => panic!("expected an infeasible answer, got {other:?}"),
        }
    }
}
