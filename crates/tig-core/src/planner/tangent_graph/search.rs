//! A* over the tangent graph with the Euclidean heuristic: the optimum,
//! since every path in the graph is feasible.

use super::graph::{EdgeKind, Graph, GOAL, START};
use crate::planner::{Budget, NoPathReason, Open};
use std::collections::BinaryHeap;

impl Graph<'_> {
    /// A* from the start to the goal, and the expansions it used.
    pub(super) fn search(&self, budget: &Budget) -> (Result<Route, NoPathReason>, usize) {
        let goal = self.nodes[GOAL as usize];
        let n = self.nodes.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut parent: Vec<Option<(u32, EdgeKind)>> = vec![None; n];
        let mut closed = vec![false; n];
        let mut open = BinaryHeap::new();
        let mut expansions = 0;
        dist[START as usize] = 0.0;
        open.push(Open { key: (goal - self.nodes[START as usize]).norm(), node: START });
        while let Some(Open { node, .. }) = open.pop() {
            if closed[node as usize] {
                continue;
            }
            closed[node as usize] = true;
            if node == GOAL {
                let mut edges = Vec::new();
                let mut at = GOAL;
                while let Some((from, kind)) = parent[at as usize] {
                    edges.push((at, kind));
                    at = from;
                }
                edges.reverse();
                return (Ok(Route { steps: edges, length_m: dist[GOAL as usize] }), expansions);
            }
            if let Some(reason) = budget.exhausted(expansions) {
                return (Err(reason), expansions);
            }
            expansions += 1;
            let d = dist[node as usize];
            for edge in &self.adjacency[node as usize] {
                let to = edge.to as usize;
                let nd = d + edge.len;
                if !closed[to] && nd < dist[to] {
                    dist[to] = nd;
                    parent[to] = Some((node, edge.kind));
                    open.push(Open { key: nd + (goal - self.nodes[to]).norm(), node: edge.to });
                }
            }
        }
        (Err(NoPathReason::SearchExhausted), expansions)
    }
}

/// A shortest path through the graph.
pub(super) struct Route {
    /// Each step as the node it reaches and the edge it takes there.
    pub(super) steps: Vec<(u32, EdgeKind)>,
    pub(super) length_m: f64,
}
