//! Building the tangent graph: its nodes (the start, the goal and tangent
//! points on the grown ellipses) and its clear edges (segments and boundary
//! arcs).

use super::arcs::{arc_in_bounds, arc_length, circumscribed, n_pieces, MAX_ARC_PIECES};
use super::MIN_ARC_TOLERANCE_M;
use crate::geometry::bitangent::{bitangents, BitangentShape};
use crate::geometry::tolerance::TANGENT_GROWTH;
use crate::geometry::{Ellipse, Point};
use crate::planner::{Budget, Meter, NoPathReason};
use crate::scene::Scene;
use std::f64::consts::TAU;

/// Pairs of obstacles processed between two looks at the deadline and the
/// cancel flag while the graph is built: each is up to four segment
/// queries, which cost up to milliseconds on a map of thousands of
/// overlapping obstacles.
const PAIRS_PER_BUDGET_CHECK: usize = 8;
/// Tangents from an end point, or arcs, between two looks at the budget.
const STEPS_PER_CHECK: u32 = 8;
/// How an edge of the graph runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum EdgeKind {
    Segment,
    /// Along the grown ellipse of `obstacle` from eccentric angle `phi_from`
    /// over `sweep` radians (negative: decreasing angle), drawn at `tol_m`.
    Arc {
        obstacle: u32,
        phi_from: f64,
        sweep: f64,
        tol_m: f64,
    },
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Edge {
    pub(super) to: u32,
    pub(super) len: f64,
    pub(super) kind: EdgeKind,
}

pub(super) const START: u32 = 0;
pub(super) const GOAL: u32 = 1;

pub(super) struct Graph<'a> {
    pub(super) scene: &'a Scene,
    pub(super) shapes: Vec<BitangentShape>,
    pub(super) nodes: Vec<Point>,
    pub(super) adjacency: Vec<Vec<Edge>>,
    /// Per obstacle, the tangent nodes on it with their eccentric angles.
    pub(super) on_obstacle: Vec<Vec<(f64, u32)>>,
}

impl<'a> Graph<'a> {
    pub(super) fn build(
        scene: &'a Scene,
        start: Point,
        goal: Point,
        tol_m: f64,
        budget: &Budget,
    ) -> Result<Self, NoPathReason> {
        let n = scene.n_shapes();
        // Under `offset` a map of walls has tens of thousands of shapes:
        // preparing them alone outlasts a short deadline.
        let mut shapes = Vec::with_capacity(n);
        for (k, e) in scene.shapes().iter().enumerate() {
            if k % PAIRS_PER_BUDGET_CHECK == 0 {
                if let Some(reason) = budget.exhausted(0) {
                    return Err(reason);
                }
            }
            shapes.push(BitangentShape::new(&e.grown(TANGENT_GROWTH)));
        }
        let mut g = Graph {
            scene,
            shapes,
            nodes: vec![start, goal],
            adjacency: vec![Vec::new(), Vec::new()],
            on_obstacle: vec![Vec::new(); n],
        };
        if scene.is_clear(&start, &goal) {
            g.add_segment(START, GOAL);
        }
        let mut meter = budget.meter(STEPS_PER_CHECK);
        for (node, p) in [(START, start), (GOAL, goal)] {
            for i in 0..n {
                meter.check()?;
                g.add_point_tangents(node, p, i);
            }
        }
        let mut pairs = 0;
        for i in 0..n {
            for j in i + 1..n {
                if pairs % PAIRS_PER_BUDGET_CHECK == 0 {
                    if let Some(reason) = budget.exhausted(0) {
                        return Err(reason);
                    }
                }
                pairs += 1;
                g.add_bitangents(i, j);
            }
        }
        for i in 0..n {
            if let Some(reason) = budget.exhausted(0) {
                return Err(reason);
            }
            g.add_arcs(i, tol_m, &mut meter)?;
        }
        Ok(g)
    }

    pub(super) fn add_node(&mut self, pos: Point) -> u32 {
        self.nodes.push(pos);
        self.adjacency.push(Vec::new());
        (self.nodes.len() - 1) as u32
    }

    pub(super) fn add_tangent_node(&mut self, obstacle: usize, phi: f64) -> u32 {
        let node = self.add_node(self.shapes[obstacle].ellipse.boundary_point(phi));
        self.on_obstacle[obstacle].push((phi, node));
        node
    }

    pub(super) fn add_edge(&mut self, a: u32, b: u32, len: f64, ab: EdgeKind, ba: EdgeKind) {
        self.adjacency[a as usize].push(Edge { to: b, len, kind: ab });
        self.adjacency[b as usize].push(Edge { to: a, len, kind: ba });
    }

    pub(super) fn add_segment(&mut self, a: u32, b: u32) {
        let len = (self.nodes[b as usize] - self.nodes[a as usize]).norm();
        self.add_edge(a, b, len, EdgeKind::Segment, EdgeKind::Segment);
    }

    /// The tangents from `p` (node `node`) to obstacle `i`. A point on or
    /// just inside the grown ellipse (it is outside the exact one) has no
    /// tangents; it joins the ellipse at its radial projection instead, so
    /// that paths hugging the obstacle from there are in the graph.
    pub(super) fn add_point_tangents(&mut self, node: u32, p: Point, i: usize) {
        let e = self.shapes[i].ellipse;
        let touch_points = match e.tangent_points(&p) {
            Some(t) => vec![t.left, t.right],
            None => vec![p],
        };
        for q in touch_points {
            let phi = e.eccentric_angle(&q);
            let q = e.boundary_point(phi);
            if self.scene.map().bounds.contains(&q) && self.scene.is_clear(&p, &q) {
                let m = self.add_tangent_node(i, phi);
                self.add_segment(node, m);
            }
        }
    }

    pub(super) fn add_bitangents(&mut self, i: usize, j: usize) {
        let bounds = self.scene.map().bounds;
        for bt in bitangents(&self.shapes[i], &self.shapes[j]) {
            let pa = self.shapes[i].ellipse.boundary_point(bt.phi_a);
            let pb = self.shapes[j].ellipse.boundary_point(bt.phi_b);
            if pa != pb && bounds.contains(&pa) && bounds.contains(&pb) && self.scene.is_clear(&pa, &pb) {
                let na = self.add_tangent_node(i, bt.phi_a);
                let nb = self.add_tangent_node(j, bt.phi_b);
                self.add_segment(na, nb);
            }
        }
    }

    /// The arcs between consecutive tangent nodes on obstacle `i` (both arcs
    /// when there are two nodes), where clear.
    pub(super) fn add_arcs(&mut self, i: usize, tol_m: f64, meter: &mut Meter) -> Result<(), NoPathReason> {
        let mut on = std::mem::take(&mut self.on_obstacle[i]);
        on.sort_by(|x, y| x.0.total_cmp(&y.0));
        if on.len() >= 2 {
            let e = self.shapes[i].ellipse;
            for k in 0..on.len() {
                meter.check()?;
                let (phi0, a) = on[k];
                let (phi1, b) = on[(k + 1) % on.len()];
                let sweep = if k + 1 < on.len() { phi1 - phi0 } else { phi1 + TAU - phi0 };
                if let Some(tol) = self.clear_arc(&e, a, b, phi0, sweep, tol_m) {
                    let len = arc_length(&e, phi0, sweep);
                    let obstacle = i as u32;
                    self.add_edge(
                        a,
                        b,
                        len,
                        EdgeKind::Arc { obstacle, phi_from: phi0, sweep, tol_m: tol },
                        EdgeKind::Arc { obstacle, phi_from: phi0 + sweep, sweep: -sweep, tol_m: tol },
                    );
                }
            }
        }
        self.on_obstacle[i] = on;
        Ok(())
    }

    /// The tolerance at which the arc's circumscribed polygon from node `a`
    /// to node `b` is clear and inside the bounds, or `None` when the arc is
    /// blocked. A polygon blocked while no sample of the arc itself is inside
    /// an obstacle only grazes something the arc misses, so the tolerance is
    /// tightened before giving up.
    pub(super) fn clear_arc(
        &self,
        e: &Ellipse,
        a: u32,
        b: u32,
        phi0: f64,
        sweep: f64,
        tol_m: f64,
    ) -> Option<f64> {
        let bounds = self.scene.map().bounds;
        if !arc_in_bounds(e, phi0, sweep, &bounds) {
            return None;
        }
        let (from, to) = (self.nodes[a as usize], self.nodes[b as usize]);
        let mut tol = tol_m;
        loop {
            let k = n_pieces(e, sweep, tol);
            if k > MAX_ARC_PIECES {
                return None;
            }
            let chain: Vec<Point> = std::iter::once(from)
                .chain(circumscribed(e, phi0, sweep, tol))
                .chain(std::iter::once(to))
                .collect();
            if chain.iter().all(|v| bounds.contains(v))
                && chain.windows(2).all(|w| self.scene.is_clear(&w[0], &w[1]))
            {
                return Some(tol);
            }
            let delta = sweep / k.max(1) as f64;
            let arc_blocked = (0..=k)
                .any(|j| self.scene.containing_shape(&e.boundary_point(phi0 + j as f64 * delta)).is_some());
            if arc_blocked || tol <= MIN_ARC_TOLERANCE_M {
                return None;
            }
            tol = (0.1 * tol).max(MIN_ARC_TOLERANCE_M);
        }
    }
}
