//! RRT* (Karaman and Frazzoli 2011), the paper's RRT* baseline (section
//! 5.3): a tree grown from the start toward uniform samples (with a small
//! goal bias) in steps of at most `step_m`, each new node attached to the
//! cheapest clear parent among its neighbours and the neighbours rewired
//! through it when that is shorter. It runs for a fixed number of iterations
//! and returns the best path to the goal found by then.
//!
//! As with [`super::Prm`], the plain variant returns the tree path as is and
//! [`RrtStar::shortcut`] the taut version (`rrt-star-shortcut`). Fixed seed.

use super::{shortcut_polyline, Budget, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::Point;
use crate::numeric::rng::SplitMix64;
use crate::scene::Scene;
use std::time::Instant;

/// Segment queries between two looks at the deadline and the cancel flag:
/// an iteration makes one for its new node and one per neighbour, and each
/// costs up to milliseconds on a map of thousands of overlapping obstacles.
const QUERIES_PER_CHECK: u32 = 8;

/// Parameters of [`RrtStar`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtStarParams {
    /// Iterations (samples drawn). Default 3,000; each costs O(n) for the
    /// nearest-neighbour scan.
    pub iterations: usize,
    /// Longest extension, as a fraction of the map diagonal. Default 0.03
    /// (21 m on a 500 m map).
    pub step_frac: f64,
    /// Probability of sampling the goal. Default 0.05.
    pub goal_bias: f64,
    /// The rewiring radius is `gamma * diag * sqrt(ln n / n)`, capped below
    /// by the step. Default 0.5.
    pub gamma: f64,
    pub seed: u64,
    /// Pull the tree path taut afterwards (`rrt-star-shortcut`).
    pub shortcut: bool,
}

impl Default for RrtStarParams {
    fn default() -> Self {
        RrtStarParams {
            iterations: 3_000,
            step_frac: 0.03,
            goal_bias: 0.05,
            gamma: 0.5,
            seed: 1,
            shortcut: false,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct RrtStar {
    pub params: RrtStarParams,
}

impl RrtStar {
    pub fn shortcut() -> RrtStar {
        RrtStar { params: RrtStarParams { shortcut: true, ..RrtStarParams::default() } }
    }
}

impl Planner for RrtStar {
    fn name(&self) -> &'static str {
        if self.params.shortcut {
            "rrt-star-shortcut"
        } else {
            "rrt-star"
        }
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        let t0 = Instant::now();
        let stats = |expansions| PlanStats { expansions, plan_time: t0.elapsed() };
        if scene.is_clear(&start, &goal) {
            return Ok(Plan { waypoints: vec![start, goal], stats: stats(0) });
        }
        let p = &self.params;
        let b = scene.map().bounds;
        let diag = b.diagonal();
        let step = p.step_frac * diag;
        let mut rng = SplitMix64::new(p.seed);
        let mut pos = vec![start];
        let mut parent = vec![usize::MAX];
        let mut cost = vec![0.0f64];
        let mut children: Vec<Vec<usize>> = vec![Vec::new()];
        // Best (cost through node + straight clear hop to the goal, node).
        let mut best: Option<(f64, usize)> = None;
        let mut meter = budget.meter(QUERIES_PER_CHECK);
        for it in 0..p.iterations {
            if it.is_multiple_of(256) {
                if let Some(reason) = budget.exhausted(0) {
                    return Err(NoPath { reason, stats: stats(it) });
                }
            }
            let stopped = |reason| NoPath { reason, stats: stats(it) };
            meter.check().map_err(stopped)?;
            let sample = if rng.unit() < p.goal_bias {
                goal
            } else {
                Point::new(rng.range(b.min.x, b.max.x), rng.range(b.min.y, b.max.y))
            };
            let nearest = (0..pos.len())
                .min_by(|&i, &j| {
                    (pos[i] - sample).norm_squared().total_cmp(&(pos[j] - sample).norm_squared())
                })
                .expect("the tree has its root");
            let d = (sample - pos[nearest]).norm();
            if d < 1e-9 {
                continue;
            }
            let new = if d > step { pos[nearest] + (sample - pos[nearest]) * (step / d) } else { sample };
            if scene.containing_shape(&new).is_some() || !scene.is_clear(&pos[nearest], &new) {
                continue;
            }
            let n = pos.len() as f64 + 1.0;
            let radius = (p.gamma * diag * (n.ln() / n).sqrt()).max(step);
            let near: Vec<usize> = (0..pos.len()).filter(|&i| (pos[i] - new).norm() <= radius).collect();
            let mut par = nearest;
            let mut c_new = cost[nearest] + (new - pos[nearest]).norm();
            for &i in &near {
                meter.check().map_err(stopped)?;
                let c = cost[i] + (new - pos[i]).norm();
                if c < c_new && scene.is_clear(&pos[i], &new) {
                    par = i;
                    c_new = c;
                }
            }
            let idx = pos.len();
            pos.push(new);
            parent.push(par);
            cost.push(c_new);
            children.push(Vec::new());
            children[par].push(idx);
            for &i in &near {
                meter.check().map_err(stopped)?;
                let c = c_new + (pos[i] - new).norm();
                if c + 1e-9 < cost[i] && i != par && scene.is_clear(&new, &pos[i]) {
                    let delta = cost[i] - c;
                    children[parent[i]].retain(|&v| v != i);
                    parent[i] = idx;
                    children[idx].push(i);
                    propagate(&children, &mut cost, i, delta);
                }
            }
            if (goal - new).norm() <= step && scene.is_clear(&new, &goal) {
                let c = c_new + (goal - new).norm();
                if best.is_none_or(|(bc, _)| c < bc) {
                    best = Some((c, idx));
                }
            }
            // Rewiring may have made an earlier goal connection cheaper.
            if let Some((_, bi)) = best {
                best = Some((cost[bi] + (goal - pos[bi]).norm(), bi));
            }
        }
        let Some((_, mut u)) = best else {
            return Err(NoPath {
                reason: NoPathReason::SamplesExhausted { samples: p.iterations },
                stats: stats(p.iterations),
            });
        };
        let mut waypoints = vec![goal];
        loop {
            waypoints.push(pos[u]);
            if u == 0 {
                break;
            }
            u = parent[u];
        }
        waypoints.reverse();
        if p.shortcut {
            shortcut_polyline(scene, &mut waypoints, budget)
                .map_err(|reason| NoPath { reason, stats: stats(p.iterations) })?;
        }
        Ok(Plan { waypoints, stats: stats(p.iterations) })
    }
}

/// Lowers the cost of `root` and every descendant by `delta`.
fn propagate(children: &[Vec<usize>], cost: &mut [f64], root: usize, delta: f64) {
    let mut stack = vec![root];
    while let Some(u) = stack.pop() {
        cost[u] -= delta;
        stack.extend_from_slice(&children[u]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapgen::{generate, Family};
    use crate::verify::verify_polyline;

    #[test]
    fn tree_costs_stay_consistent_with_the_returned_path() {
        let file = generate(Family::Sparse, 2);
        let scene = Scene::new(file.map.clone()).unwrap();
        let small = RrtStar { params: RrtStarParams { iterations: 800, ..RrtStarParams::default() } };
        let plan = small.plan(&scene, file.start, file.goal, &Budget::default()).unwrap();
        verify_polyline(&scene, &plan.waypoints).unwrap();
        assert_eq!(plan.waypoints[0], file.start);
        assert_eq!(*plan.waypoints.last().unwrap(), file.goal);
    }
}
