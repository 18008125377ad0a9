//! Probabilistic roadmap (PRM, Kavraki et al. 1996), the paper's PRM baseline
//! (section 5.3): a fixed number of uniform samples outside the inflated
//! obstacles, each joined to its nearest neighbours by clear straight edges,
//! start and goal added, shortest roadmap path by Dijkstra.
//!
//! The path is the roadmap path as is ("no path smoothing beyond what the
//! algorithm itself does", as in the paper); [`Prm::shortcut`] selects the
//! variant that pulls it taut with greedy visibility shortcuts afterwards,
//! for a fairer comparison (`prm-shortcut`).
//!
//! Samples come from a fixed seed, so the answer is the same on every run.

use super::{shortcut_polyline, Budget, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::Point;
use crate::numeric::rng::SplitMix64;
use crate::scene::Scene;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

/// Sample draws, roadmap edge tests or Dijkstra pops between two looks at
/// the deadline and the cancel flag: each draw is a containment query, each
/// edge a segment query, which cost up to milliseconds on a map of
/// thousands of overlapping obstacles.
const STEPS_PER_CHECK: u32 = 8;

/// Parameters of [`Prm`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrmParams {
    /// Free samples drawn (start and goal not counted). Default 1,500; the
    /// roadmap build is O(n^2) distance tests plus `n * k` segment tests.
    pub n_samples: usize,
    /// Neighbours each sample tries to connect to. Default 12.
    pub k_neighbours: usize,
    /// Seed of the sample sequence. Default 1.
    pub seed: u64,
    /// Pull the roadmap path taut afterwards (the `prm-shortcut` variant).
    pub shortcut: bool,
}

impl Default for PrmParams {
    fn default() -> Self {
        PrmParams { n_samples: 1_500, k_neighbours: 12, seed: 1, shortcut: false }
    }
}

#[derive(Debug, Clone, Default)]
pub struct Prm {
    pub params: PrmParams,
}

impl Prm {
    pub fn shortcut() -> Prm {
        Prm { params: PrmParams { shortcut: true, ..PrmParams::default() } }
    }
}

#[derive(PartialEq)]
struct Entry(f64, usize);
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl Planner for Prm {
    fn name(&self) -> &'static str {
        if self.params.shortcut {
            "prm-shortcut"
        } else {
            "prm"
        }
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        let t0 = Instant::now();
        let stats = |expansions| PlanStats { expansions, plan_time: t0.elapsed() };
        if scene.is_clear(&start, &goal) {
            return Ok(Plan { waypoints: vec![start, goal], stats: stats(0) });
        }
        let b = scene.map().bounds;
        let mut rng = SplitMix64::new(self.params.seed);
        let mut nodes = vec![start, goal];
        // Bounded draws: a map almost all under obstacles cannot loop forever.
        let mut draws = 0usize;
        let mut meter = budget.meter(STEPS_PER_CHECK);
        let stopped = |reason, expansions| NoPath { reason, stats: stats(expansions) };
        while nodes.len() < self.params.n_samples + 2 && draws < 50 * self.params.n_samples {
            meter.check().map_err(|r| stopped(r, 0))?;
            draws += 1;
            let p = Point::new(rng.range(b.min.x, b.max.x), rng.range(b.min.y, b.max.y));
            if scene.containing_shape(&p).is_none() {
                nodes.push(p);
            }
        }
        let n = nodes.len();
        let k = self.params.k_neighbours.min(n - 1);
        let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for i in 0..n {
            if let Some(reason) = budget.exhausted(0) {
                return Err(NoPath { reason, stats: stats(0) });
            }
            let mut near: Vec<(f64, usize)> =
                (0..n).filter(|&j| j != i).map(|j| ((nodes[j] - nodes[i]).norm_squared(), j)).collect();
            near.select_nth_unstable_by(k - 1, |x, y| x.0.total_cmp(&y.0));
            for &(d2, j) in &near[..k] {
                meter.check().map_err(|r| stopped(r, 0))?;
                // Each undirected edge is tested once, by its smaller end.
                if adj[i].iter().any(|&(m, _)| m == j) {
                    continue;
                }
                if scene.is_clear(&nodes[i], &nodes[j]) {
                    let d = d2.sqrt();
                    adj[i].push((j, d));
                    adj[j].push((i, d));
                }
            }
        }
        // Dijkstra from the start (node 0) to the goal (node 1).
        let mut dist = vec![f64::INFINITY; n];
        let mut parent = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        dist[0] = 0.0;
        heap.push(Entry(0.0, 0));
        let mut expansions = 0;
        while let Some(Entry(d, u)) = heap.pop() {
            meter.check().map_err(|r| stopped(r, expansions))?;
            if d > dist[u] {
                continue;
            }
            expansions += 1;
            if u == 1 {
                break;
            }
            for &(v, w) in &adj[u] {
                if d + w < dist[v] {
                    dist[v] = d + w;
                    parent[v] = u;
                    heap.push(Entry(d + w, v));
                }
            }
        }
        if !dist[1].is_finite() {
            return Err(NoPath {
                reason: NoPathReason::SamplesExhausted { samples: n - 2 },
                stats: stats(expansions),
            });
        }
        let mut waypoints = vec![nodes[1]];
        let mut u = 1;
        while u != 0 {
            u = parent[u];
            waypoints.push(nodes[u]);
        }
        waypoints.reverse();
        if self.params.shortcut {
            shortcut_polyline(scene, &mut waypoints, budget)
                .map_err(|reason| NoPath { reason, stats: stats(expansions) })?;
        }
        Ok(Plan { waypoints, stats: stats(expansions) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapgen::{generate, Family};
    use crate::verify::verify_polyline;

    #[test]
    fn same_seed_same_path_and_shortcut_is_never_longer() {
        let file = generate(Family::Short, 3);
        let scene = Scene::new(file.map.clone()).unwrap();
        let params = PrmParams { n_samples: 500, ..PrmParams::default() };
        let plain = Prm { params };
        let a = plain.plan(&scene, file.start, file.goal, &Budget::default()).unwrap();
        let b = plain.plan(&scene, file.start, file.goal, &Budget::default()).unwrap();
        assert_eq!(a.waypoints, b.waypoints);
        let short = Prm { params: PrmParams { shortcut: true, ..params } };
        let c = short.plan(&scene, file.start, file.goal, &Budget::default()).unwrap();
        verify_polyline(&scene, &a.waypoints).unwrap();
        verify_polyline(&scene, &c.waypoints).unwrap();
        assert!(crate::metrics::length(&c.waypoints) <= crate::metrics::length(&a.waypoints) + 1e-9);
    }
}
