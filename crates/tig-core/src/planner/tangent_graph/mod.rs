//! The tangent graph: the exact shortest path among the inflated ellipses.
//!
//! The project uses it for two things: as the yardstick for S-TIG's path
//! lengths (how far above the true optimum S-TIG lands) and as the
//! `tangent-graph` baseline planner, the "Tangent Graph" of the paper's
//! section 5 comparisons, here computed exactly instead of through tangent
//! intersections.
//!
//! # Why the graph holds the optimum
//! Among convex obstacles a shortest path is taut: it consists of straight
//! segments that are tangent to the obstacles at both ends (or end at the
//! start or the goal) and of boundary arcs between such tangent points; it
//! never touches an obstacle anywhere else, and never visits a point where two
//! boundaries cross (the free space is not locally convex there). So the graph
//! whose nodes are all tangent points
//! * of the two tangents from the start and from the goal to every obstacle,
//! * of the up to four bitangents of every pair of obstacles,
//!
//! and whose edges are those clear segments, the clear boundary arcs between
//! consecutive tangent points on one ellipse, and the direct start-goal
//! segment, contains a shortest path. Every path in the graph is feasible, so
//! A* with the Euclidean heuristic over it returns the optimum. An "expansion"
//! of the [`Budget`] is one A* pop.
//!
//! # Tolerance policy
//! As in S-TIG, every tangent point lies on the inflated ellipse grown by
//! [`TANGENT_GROWTH`](crate::geometry::tolerance::TANGENT_GROWTH), so that the tangent segments miss the exact inflated
//! ellipse instead of grazing it and [`Scene::is_clear`] (the strict interior
//! test) accepts them. The optimum reported is therefore the optimum around
//! the grown ellipses; it exceeds the optimum around the exact ones by about
//! `TANGENT_GROWTH` times the size of the wrapped obstacles (micrometres on
//! the paper's maps).
//!
//!
//! # Bitangents
//! The common tangents of two grown ellipses are
//! [`crate::geometry::bitangent`]'s: support functions sampled densely where
//! either ellipse is flat, every root refined with a fixed iteration cap.
//!
//!
//! # The returned polyline
//! Each arc is replaced by the polygon circumscribed about the grown ellipse
//! (its edges lie on tangent lines, so it stays outside), with vertices close
//! enough that it stays within [`TangentGraphParams::arc_tolerance_m`] of the
//! arc. An arc is an edge only when that polygon is clear and inside the
//! bounds; when the polygon clips something the arc itself misses, the
//! tolerance is tightened (down to [`MIN_ARC_TOLERANCE_M`]) before the arc is
//! given up. The exact length integrates the ellipse's speed over the
//! eccentric angle (adaptive Gauss-Legendre), it is not the polyline's length.
//!
//! # Cost
//! Building the graph is `O(n^2)` bitangent computations and clearance tests
//! for `n` obstacles (all pairs; no pruning), then one A* over at most
//! `4 n^2 + 2` nodes (8 per pair, 4 per obstacle for the start and goal, and
//! the start and goal themselves).
//!
//! # Layout
//! `graph` builds the nodes and clear edges, `arcs` handles boundary arcs
//! (polygon, bounds, exact length), `search` runs A*.

mod arcs;
mod graph;
mod search;
#[cfg(test)]
mod tests;

use super::{connectivity, Budget, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::Point;
use crate::scene::Scene;
use arcs::circumscribed;
use graph::{EdgeKind, Graph};
use std::time::Instant;

/// Default of [`TangentGraphParams::arc_tolerance_m`], metres.
pub const DEFAULT_ARC_TOLERANCE_M: f64 = 0.05;

/// The finest arc tolerance used, metres: requested tolerances below it are
/// raised to it, and an arc whose polygon is still blocked at it is dropped.
pub const MIN_ARC_TOLERANCE_M: f64 = 1e-6;
/// The tangent graph's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct TangentGraphParams {
    /// Largest distance between the returned polyline and the true arcs of
    /// the optimal path, metres. Default 0.05; sane range 1e-4 to 1. Smaller
    /// values give more vertices (about `sqrt(1 / tolerance)` per arc) and a
    /// polyline length closer to the exact length. Values below
    /// [`MIN_ARC_TOLERANCE_M`] are raised to it; non-finite ones mean the
    /// default. The exact length does not depend on it: an arc whose polygon
    /// is blocked is retried finer down to [`MIN_ARC_TOLERANCE_M`] whatever
    /// tolerance it started from.
    pub arc_tolerance_m: f64,
}

impl Default for TangentGraphParams {
    fn default() -> Self {
        TangentGraphParams { arc_tolerance_m: DEFAULT_ARC_TOLERANCE_M }
    }
}

/// The exact shortest-path planner over the tangent graph.
#[derive(Debug, Clone, Default)]
pub struct TangentGraph {
    pub params: TangentGraphParams,
}

/// The optimum found by [`TangentGraph::optimal_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct OptimalPath {
    /// Start to goal inclusive; arcs replaced by circumscribed polygons. Its
    /// length is at least `exact_length_m` and at most about
    /// `exact_length_m + 2 * pi * arc_tolerance_m * n_arcs`.
    pub polyline: Vec<Point>,
    /// The length of the true optimum (segments plus arcs integrated
    /// numerically), metres.
    pub exact_length_m: f64,
    /// How many boundary arcs of non-zero length the optimum follows.
    pub n_arcs: usize,
    pub stats: PlanStats,
}

impl Planner for TangentGraph {
    fn name(&self) -> &'static str {
        "tangent-graph"
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        self.optimal_path(scene, start, goal, budget)
            .map(|opt| Plan { waypoints: opt.polyline, stats: opt.stats })
    }
}

impl TangentGraph {
    /// The shortest path from `start` to `goal` with its exact length.
    /// `start` and `goal` must be validated (inside the bounds, outside every
    /// inflated obstacle; on a boundary is fine).
    pub fn optimal_path(
        &self,
        scene: &Scene,
        start: Point,
        goal: Point,
        budget: &Budget,
    ) -> Result<OptimalPath, NoPath> {
        let t0 = Instant::now();
        let tol = arc_tolerance(self.params.arc_tolerance_m);
        let fail =
            |reason, expansions| NoPath { reason, stats: PlanStats { expansions, plan_time: t0.elapsed() } };
        let graph = Graph::build(scene, start, goal, tol, budget).map_err(|r| fail(r, 0))?;
        let (found, expansions) = graph.search(budget);
        let route = found.map_err(|reason| {
            let reason = match reason {
                NoPathReason::SearchExhausted => {
                    match connectivity::separating_wall(scene, &start, &goal, budget) {
                        Ok(Some(wall)) => wall.into(),
                        Ok(None) => NoPathReason::SearchExhausted,
                        Err(stopped) => stopped,
                    }
                }
                other => other,
            };
            fail(reason, expansions)
        })?;
        let mut polyline = vec![start];
        let mut n_arcs = 0;
        for (to, kind) in route.steps {
            if let EdgeKind::Arc { obstacle, phi_from, sweep, tol_m } = kind {
                let e = &graph.shapes[obstacle as usize].ellipse;
                polyline.extend(circumscribed(e, phi_from, sweep, tol_m));
                n_arcs += usize::from(sweep != 0.0);
            }
            polyline.push(graph.nodes[to as usize]);
        }
        polyline.dedup();
        if polyline.len() == 1 {
            polyline.push(goal);
        }
        Ok(OptimalPath {
            polyline,
            exact_length_m: route.length_m,
            n_arcs,
            stats: PlanStats { expansions, plan_time: t0.elapsed() },
        })
    }
}

fn arc_tolerance(requested: f64) -> f64 {
    if requested.is_finite() {
        requested.max(MIN_ARC_TOLERANCE_M)
    } else {
        DEFAULT_ARC_TOLERANCE_M
    }
}
