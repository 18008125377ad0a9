//! Artificial potential field (Khatib 1986), the paper's APF baseline for
//! the dynamic comparisons (section 5.3): the vehicle descends a potential
//! made of a conic attraction to the goal and, within `influence_m` of each
//! inflated obstacle, the classic repulsion `k (1/d - 1/d0) / d^2` along the
//! outward normal. It moves in steps of `step_m` along the force.
//!
//! APF is memoryless and local, so it can stall in a local minimum (a
//! concave pocket, or an obstacle straight between the vehicle and the goal
//! where the forces cancel). Such a stall, detected as too little progress
//! over a window of steps, is answered as [`NoPathReason::LocalMinimum`]; a
//! step that would enter an obstacle is shortened, and if even a short step
//! would, that is a local minimum too. The walk is bounded by `max_steps`
//! and never takes more than [`MAX_STEPS`] steps (one waypoint each), so a
//! huge map cannot make one plan allocate without bound; past that it is
//! answered as [`NoPathReason::ExpansionLimit`].

use super::{Budget, Meter, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::{Point, Vector};
use crate::scene::Scene;
use std::time::Instant;

/// Steps (and raw waypoints) of one walk at most: 3.2 MB of waypoints, and
/// the smoothing and the answer built from them stay in the low hundreds of
/// MB. Far more than the paper's maps need at the default step (a 1 km map
/// takes about 4,000); a walk longer than about 200 km is answered as
/// [`NoPathReason::ExpansionLimit`].
pub const MAX_STEPS: usize = 200_000;

/// Obstacle terms of the force (or steps) between two looks at the
/// deadline and the cancel flag: a step sums the repulsion of every
/// obstacle within the influence distance, thousands on a crowded map.
const TERMS_PER_CHECK: u32 = 64;

/// Parameters of [`Apf`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApfParams {
    /// Step length, metres. Default 1.
    pub step_m: f64,
    /// Distance d0 within which an obstacle repels, metres. Default 15.
    pub influence_m: f64,
    /// Repulsion gain k, m^2 (the attraction has unit strength). Default 300.
    pub repulsion: f64,
    /// Progress window: after this many steps the vehicle must be this much
    /// closer to the goal than at the window's start. Default 60 steps, 5 m.
    pub window_steps: usize,
    pub window_progress_m: f64,
    /// Steps at most, as a multiple of the straight distance in steps. Default 4.
    pub max_steps_factor: f64,
}

impl Default for ApfParams {
    fn default() -> Self {
        ApfParams {
            step_m: 1.0,
            influence_m: 15.0,
            repulsion: 300.0,
            window_steps: 60,
            window_progress_m: 5.0,
            max_steps_factor: 4.0,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct Apf {
    pub params: ApfParams,
}

impl Apf {
    fn force(
        &self,
        scene: &Scene,
        p: &Point,
        goal: &Point,
        meter: &mut Meter,
    ) -> Result<Vector, NoPathReason> {
        let to_goal = goal - p;
        let mut f = to_goal / to_goal.norm().max(1e-12);
        let d0 = self.params.influence_m;
        for idx in scene.near_shapes(p, d0) {
            meter.check()?;
            let e = &scene.shapes()[idx];
            let d = e.signed_distance(p);
            if d >= d0 {
                continue;
            }
            let d = d.max(1e-3);
            let q = e.closest_boundary_point(p);
            let away = p - q;
            let n = if away.norm() > 1e-12 { away / away.norm() } else { (p - e.center).normalize() };
            f += n * (self.params.repulsion * (1.0 / d - 1.0 / d0) / (d * d));
        }
        Ok(f)
    }
}

impl Planner for Apf {
    fn name(&self) -> &'static str {
        "apf"
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        let t0 = Instant::now();
        let stats = |expansions| PlanStats { expansions, plan_time: t0.elapsed() };
        let p = &self.params;
        let bounds = scene.map().bounds;
        let wanted = ((p.max_steps_factor * (goal - start).norm() / p.step_m).ceil() as usize)
            .saturating_add(p.window_steps);
        let max_steps = wanted.min(MAX_STEPS);
        let mut path = vec![start];
        let mut dist_hist = vec![(goal - start).norm()];
        let mut cur = start;
        let mut meter = budget.meter(TERMS_PER_CHECK);
        for step in 0..max_steps {
            let stopped = |reason| NoPath { reason, stats: stats(step) };
            // A step's own segment queries count as a few terms.
            meter.spend(8).map_err(stopped)?;
            if step.is_multiple_of(64) {
                if let Some(reason) = budget.exhausted(0) {
                    return Err(NoPath { reason, stats: stats(step) });
                }
            }
            if (goal - cur).norm() <= p.step_m && scene.is_clear(&cur, &goal) {
                path.push(goal);
                return Ok(Plan { waypoints: path, stats: stats(step) });
            }
            let local_min = |at: Point| NoPath {
                reason: NoPathReason::LocalMinimum { x: at.x, y: at.y },
                stats: stats(step),
            };
            let f = self.force(scene, &cur, &goal, &mut meter).map_err(stopped)?;
            if f.norm() < 1e-9 {
                return Err(local_min(cur));
            }
            let dir = f / f.norm();
            let mut len = p.step_m;
            let next = loop {
                let q = cur + dir * len;
                if bounds.contains(&q) && scene.is_clear(&cur, &q) {
                    break Some(q);
                }
                len *= 0.5;
                if len < p.step_m / 64.0 {
                    break None;
                }
            };
            let Some(next) = next else { return Err(local_min(cur)) };
            cur = next;
            path.push(cur);
            dist_hist.push((goal - cur).norm());
            let n = dist_hist.len();
            if n > p.window_steps
                && dist_hist[n - 1 - p.window_steps] - dist_hist[n - 1] < p.window_progress_m
            {
                return Err(local_min(cur));
            }
        }
        let reason = if wanted > MAX_STEPS {
            NoPathReason::ExpansionLimit { max_expansions: MAX_STEPS }
        } else {
            NoPathReason::LocalMinimum { x: cur.x, y: cur.y }
        };
        Err(NoPath { reason, stats: stats(max_steps) })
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
    fn an_off_axis_obstacle_is_skirted() {
        let s = scene(&[(100.0, 95.0, 15.0, 15.0, 0.0)]);
        let plan = Apf::default()
            .plan(&s, Point::new(20.0, 100.0), Point::new(180.0, 100.0), &Budget::default())
            .unwrap();
        verify_polyline(&s, &plan.waypoints).unwrap();
        assert_eq!(*plan.waypoints.last().unwrap(), Point::new(180.0, 100.0));
    }

    #[test]
    fn a_walk_across_a_huge_map_stops_at_the_step_cap() {
        // 1e7 m to go in 1 m steps: the walk stops after MAX_STEPS with a typed answer.
        let s = crate::scene::test_scene(2e7, 0.0, &[]);
        let r = Apf::default().plan(
            &s,
            Point::new(1.0, 1.0),
            Point::new(1e7, 1.0),
            &Budget { max_expansions: usize::MAX, ..Budget::default() },
        );
        let reason = r.unwrap_err().reason;
        assert_eq!(reason, NoPathReason::ExpansionLimit { max_expansions: MAX_STEPS });
    }

    #[test]
    fn a_u_trap_facing_the_goal_is_a_local_minimum() {
        // Three walls form a cup open toward the start; the goal is behind its bottom.
        let s = scene(&[
            (120.0, 100.0, 3.0, 40.0, 0.0),
            (95.0, 140.0, 25.0, 3.0, 0.0),
            (95.0, 60.0, 25.0, 3.0, 0.0),
        ]);
        let r =
            Apf::default().plan(&s, Point::new(100.0, 100.0), Point::new(180.0, 100.0), &Budget::default());
        assert!(matches!(r, Err(NoPath { reason: NoPathReason::LocalMinimum { .. }, .. })), "{r:?}");
    }
}
