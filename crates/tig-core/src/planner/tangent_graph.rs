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
//! [`TANGENT_GROWTH`], so that the tangent segments miss the exact inflated
//! ellipse instead of grazing it and [`Scene::is_clear`] (the strict interior
//! test) accepts them. The optimum reported is therefore the optimum around
//! the grown ellipses; it exceeds the optimum around the exact ones by about
//! `TANGENT_GROWTH` times the size of the wrapped obstacles (micrometres on
//! the paper's maps).
//!
//! # Bitangents
//! A line with unit normal `n(psi)` is tangent to ellipse `A`, with `A` on its
//! negative side, when its offset is `A`'s support function
//! `h_A(psi) = n.c_A + sqrt(n^T M_A n)`. Outer bitangents (both ellipses on the
//! same side) are the roots of `h_A(psi) - h_B(psi)`; inner ones (opposite
//! sides) are the roots of `h_A(psi) + h_B(psi + pi)`, which is the support
//! function of the Minkowski difference `A - B`. Both are sampled on normal
//! angles that are dense where either ellipse is flat (the eccentric angles of
//! each ellipse map to normals crowded where it is flat, which is where its
//! support function bends sharply) plus a uniform grid, then refined:
//! * outer roots: every sign change is refined (Illinois regula falsi, which
//!   keeps the bracket), and every sampled local minimum of `|f|` is
//!   searched by golden section for a dip across zero, which reveals a pair
//!   of close roots hidden between two samples;
//! * inner roots: the support function of `A - B` is negative on exactly one
//!   arc of directions when the ellipses are disjoint and nowhere when they
//!   overlap, so a negative value is looked for (the lowest sample, else a
//!   golden-section search of each sampled local minimum) and, when found,
//!   the two roots are refined on the half turns either side (where the sign
//!   change is guaranteed: `f(psi) + f(psi + pi) > 0`).
//!
//! Every loop has a fixed iteration cap. Tangent points are then the support
//! points, named by their eccentric angle on each ellipse.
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

use super::{connectivity, Budget, NoPath, NoPathReason, Open, Plan, PlanStats, Planner};
use crate::geometry::tolerance::TANGENT_GROWTH;
use crate::geometry::{Ellipse, Point, Vector};
use crate::map::Bounds;
use crate::numeric::golden::{GoldenSection, INV_PHI_FROM_SQRT5};
use crate::numeric::quadrature::{adaptive, gauss_legendre_8};
use crate::scene::Scene;
use std::collections::BinaryHeap;
use std::f64::consts::{PI, TAU};
use std::time::Instant;

/// Default of [`TangentGraphParams::arc_tolerance_m`], metres.
pub const DEFAULT_ARC_TOLERANCE_M: f64 = 0.05;

/// The finest arc tolerance used, metres: requested tolerances below it are
/// raised to it, and an arc whose polygon is still blocked at it is dropped.
pub const MIN_ARC_TOLERANCE_M: f64 = 1e-6;

/// Largest half-turn of one polygon piece in the ellipse's unit frame, so
/// that tiny ellipses with a coarse tolerance still get a polygon hugging them.
const MAX_HALF_STEP_RAD: f64 = PI / 8.0;

/// An arc needing more polygon pieces than this is given up (it would only
/// happen at the finest tolerance on a huge, very eccentric ellipse).
const MAX_ARC_PIECES: usize = 200_000;

/// Normal-angle samples per ellipse for the bitangent search: a uniform grid
/// and the normals at uniformly spaced eccentric angles.
const N_UNIFORM_SAMPLES: usize = 128;
const N_ECCENTRIC_SAMPLES: usize = 64;

/// Pairs of obstacles processed between two looks at the deadline and the
/// cancel flag while the graph is built.
const PAIRS_PER_BUDGET_CHECK: usize = 64;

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
                NoPathReason::SearchExhausted => match connectivity::separating_wall(scene, &start, &goal) {
                    Some(wall) => NoPathReason::Separated { wall },
                    None => NoPathReason::SearchExhausted,
                },
                other => other,
            };
            fail(reason, expansions)
        })?;
        let mut polyline = vec![start];
        let mut n_arcs = 0;
        for (to, kind) in route.steps {
            if let EdgeKind::Arc { obstacle, phi_from, sweep, tol_m } = kind {
                let e = &graph.shapes[obstacle as usize].grown;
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

/// A grown inflated ellipse with what the bitangent search needs of it.
struct Shape {
    grown: Ellipse,
    cos: f64,
    sin: f64,
    /// Normal angles in `[0, 2 pi)`, sorted, at which to sample support
    /// functions involving this ellipse, with their cosines and sines.
    samples: Vec<Sample>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    psi: f64,
    cos: f64,
    sin: f64,
}

impl Sample {
    fn new(psi: f64) -> Sample {
        let (sin, cos) = psi.sin_cos();
        Sample { psi, cos, sin }
    }
}

impl Shape {
    fn new(inflated: &Ellipse) -> Shape {
        let grown = inflated.grown(TANGENT_GROWTH);
        let (sin, cos) = grown.theta_rad.sin_cos();
        let mut psis: Vec<f64> =
            (0..N_UNIFORM_SAMPLES).map(|k| TAU * k as f64 / N_UNIFORM_SAMPLES as f64).collect();
        for k in 0..N_ECCENTRIC_SAMPLES {
            let t = TAU * k as f64 / N_ECCENTRIC_SAMPLES as f64;
            // The outward normal at eccentric angle t is (b cos t, a sin t) in
            // the local frame; rotated into the world frame.
            let (lx, ly) = (grown.b * t.cos(), grown.a * t.sin());
            psis.push(normalize_angle((sin * lx + cos * ly).atan2(cos * lx - sin * ly)));
        }
        psis.sort_by(f64::total_cmp);
        psis.dedup();
        Shape { grown, cos, sin, samples: psis.into_iter().map(Sample::new).collect() }
    }

    /// A world unit normal `(cos psi, sin psi)` in the local frame.
    fn local_normal(&self, c: f64, s: f64) -> (f64, f64) {
        (self.cos * c + self.sin * s, -self.sin * c + self.cos * s)
    }

    /// `max (x - centre) . n` over the ellipse, for a local unit normal.
    fn support_offset(&self, (lx, ly): (f64, f64)) -> f64 {
        let (u, v) = (self.grown.a * lx, self.grown.b * ly);
        (u * u + v * v).sqrt()
    }

    /// The eccentric angle of the point where that maximum is attained.
    fn support_phi(&self, (lx, ly): (f64, f64)) -> f64 {
        (self.grown.b * ly).atan2(self.grown.a * lx)
    }
}

fn normalize_angle(psi: f64) -> f64 {
    let r = psi.rem_euclid(TAU);
    // rem_euclid rounds tiny negative angles up to exactly 2 pi.
    if r >= TAU {
        0.0
    } else {
        r
    }
}

/// Which side of a bitangent the two ellipses lie on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BitangentKind {
    /// Both on the same side; exists unless one ellipse contains the other.
    Outer,
    /// On opposite sides; exists only for disjoint ellipses.
    Inner,
}

/// A common tangent line, by the eccentric angles of its tangent points.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bitangent {
    kind: BitangentKind,
    phi_a: f64,
    phi_b: f64,
}

/// Every common tangent of two grown ellipses that the sampling resolves: two
/// outer and two inner for disjoint ellipses, two (or four, when they cross
/// like a plus sign) outer for overlapping ones, none when one contains the
/// other. Identical ellipses have no useful bitangent and get none.
fn bitangents(a: &Shape, b: &Shape) -> Vec<Bitangent> {
    let d = a.grown.center - b.grown.center;
    // The centre difference is formed once, so maps far from the origin do
    // not lose the ellipses' size to cancellation.
    let parts = |c: f64, s: f64| {
        (c * d.x + s * d.y, a.support_offset(a.local_normal(c, s)), b.support_offset(b.local_normal(c, s)))
    };
    let f_outer = |psi: f64| {
        let (s, c) = psi.sin_cos();
        let (nd, sa, sb) = parts(c, s);
        nd + sa - sb
    };
    let f_inner = |psi: f64| {
        let (s, c) = psi.sin_cos();
        let (nd, sa, sb) = parts(c, s);
        nd + sa + sb
    };
    let samples = merge_sorted(&a.samples, &b.samples);
    let psis: Vec<f64> = samples.iter().map(|x| x.psi).collect();
    let (mut outer, mut inner) = (Vec::with_capacity(psis.len()), Vec::with_capacity(psis.len()));
    for x in &samples {
        let (nd, sa, sb) = parts(x.cos, x.sin);
        outer.push(nd + sa - sb);
        inner.push(nd + sa + sb);
    }
    let scale = a.grown.a.max(a.grown.b) + b.grown.a.max(b.grown.b) + d.norm();
    let mut out = Vec::new();
    if outer.iter().any(|v| v.abs() > 1e-12 * scale) {
        for psi in circle_roots(&f_outer, &psis, &outer) {
            let (s, c) = psi.sin_cos();
            out.push(Bitangent {
                kind: BitangentKind::Outer,
                phi_a: a.support_phi(a.local_normal(c, s)),
                phi_b: b.support_phi(b.local_normal(c, s)),
            });
        }
    }
    for psi in support_roots(&f_inner, &psis, &inner) {
        let (s, c) = psi.sin_cos();
        let (lx, ly) = b.local_normal(c, s);
        out.push(Bitangent {
            kind: BitangentKind::Inner,
            phi_a: a.support_phi(a.local_normal(c, s)),
            phi_b: b.support_phi((-lx, -ly)),
        });
    }
    out
}

fn merge_sorted(x: &[Sample], y: &[Sample]) -> Vec<Sample> {
    let mut out: Vec<Sample> = Vec::with_capacity(x.len() + y.len());
    let (mut i, mut j) = (0, 0);
    while i < x.len() || j < y.len() {
        let v = if j == y.len() || (i < x.len() && x[i].psi <= y[j].psi) {
            i += 1;
            x[i - 1]
        } else {
            j += 1;
            y[j - 1]
        };
        if out.last().is_none_or(|last| last.psi != v.psi) {
            out.push(v);
        }
    }
    out
}

/// The sample before and after index `k` on the circle, unwrapped around
/// `psis[k]`.
fn neighbours(psis: &[f64], k: usize) -> (usize, f64, usize, f64) {
    let n = psis.len();
    let (p, j) = ((k + n - 1) % n, (k + 1) % n);
    let prev = if k == 0 { psis[p] - TAU } else { psis[p] };
    let next = if j == 0 { psis[j] + TAU } else { psis[j] };
    (p, prev, j, next)
}

/// The roots of a smooth function of the angle from its samples: every sign
/// change is refined, and every sampled local minimum of `|f|` is searched
/// in case a close pair of roots hides between two samples. Zero counts as
/// positive; a double root (a tangency of the curves) is not reported.
fn circle_roots(f: &impl Fn(f64) -> f64, psis: &[f64], vals: &[f64]) -> Vec<f64> {
    let neg = |v: f64| v < 0.0;
    let mut roots = Vec::new();
    for k in 0..psis.len() {
        let (p, prev, j, next) = neighbours(psis, k);
        if neg(vals[k]) != neg(vals[j]) {
            roots.push(bracketed_root(f, (psis[k], vals[k]), (next, vals[j])));
        } else if neg(vals[p]) == neg(vals[k])
            && vals[k].abs() < vals[p].abs()
            && vals[k].abs() <= vals[j].abs()
        {
            let sign = if neg(vals[k]) { -1.0 } else { 1.0 };
            if let Some((m, gm)) = dip_below_zero(&|x| sign * f(x), prev, next) {
                roots.push(bracketed_root(f, (prev, vals[p]), (m, sign * gm)));
                roots.push(bracketed_root(f, (m, sign * gm), (next, vals[j])));
            }
        }
    }
    roots.into_iter().map(normalize_angle).collect()
}

/// The two roots of a support function of a convex set (negative on one arc
/// of directions shorter than a half turn when the set misses the origin,
/// nowhere otherwise), or none.
fn support_roots(f: &impl Fn(f64) -> f64, psis: &[f64], vals: &[f64]) -> Vec<f64> {
    let lowest = (0..psis.len()).min_by(|&i, &j| vals[i].total_cmp(&vals[j]));
    let mut negative = lowest.filter(|&k| vals[k] < 0.0).map(|k| (psis[k], vals[k]));
    // A negative arc narrower than the sample spacing shows as a sampled
    // local minimum; search each.
    for k in 0..psis.len() {
        if negative.is_some() {
            break;
        }
        let (p, prev, j, next) = neighbours(psis, k);
        if vals[k] < vals[p] && vals[k] <= vals[j] {
            negative = dip_below_zero(f, prev, next);
        }
    }
    let Some((m, fm)) = negative else {
        return Vec::new();
    };
    // f(m - pi) and f(m + pi) exceed -f(m) > 0 (the set's width is positive),
    // so each half turn holds exactly one sign change.
    let (lo, hi) = (m - PI, m + PI);
    vec![
        normalize_angle(bracketed_root(f, (lo, f(lo)), (m, fm))),
        normalize_angle(bracketed_root(f, (m, fm), (hi, f(hi)))),
    ]
}

/// A root of `f` between two points where it has opposite signs (zero
/// counting as positive), by the Illinois variant of regula falsi: it keeps
/// the bracket like bisection and converges superlinearly. Every fourth
/// step is a bisection, so even a pathological function gets its bracket
/// below 1e-13 rad within the fixed step count.
fn bracketed_root(f: &impl Fn(f64) -> f64, (mut a, mut fa): (f64, f64), (mut b, mut fb): (f64, f64)) -> f64 {
    let mut kept = 0i8;
    for step in 0..200 {
        if (b - a).abs() <= 1e-13 {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if step % 4 == 3 || !(c > a.min(b) && c < a.max(b)) {
            c = 0.5 * (a + b);
        }
        let fc = f(c);
        if (fc < 0.0) == (fb < 0.0) {
            (b, fb) = (c, fc);
            // `a` survived twice in a row: halve its weight so that the
            // secant stops crawling from one side.
            if kept == -1 {
                fa *= 0.5;
            }
            kept = -1;
        } else {
            (a, fa) = (c, fc);
            if kept == 1 {
                fb *= 0.5;
            }
            kept = 1;
        }
    }
    0.5 * (a + b)
}

/// Searches the minimum of `f` on `[lo, hi]` by golden section (exact for a
/// unimodal `f`) and returns the first point found where `f` is negative,
/// with its value, or `None`.
fn dip_below_zero(f: &impl Fn(f64) -> f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let mut g = GoldenSection::new(f, lo, hi, INV_PHI_FROM_SQRT5);
    for _ in 0..100 {
        if g.f1 < 0.0 {
            return Some((g.x1, g.f1));
        }
        if g.f2 < 0.0 {
            return Some((g.x2, g.f2));
        }
        // Near the minimum f is quadratic, so locating it to 1e-10 rad gets
        // its value to rounding.
        if g.x2 - g.x1 <= 1e-10 {
            return None;
        }
        if g.f1 < g.f2 {
            g.keep_left(f);
        } else {
            g.keep_right(f);
        }
    }
    None
}

/// The vertices (without the two end points) of the polygon circumscribed
/// about `e` from eccentric angle `phi0` over `sweep` radians, within `tol_m`
/// of the arc. In the unit frame the tangent lines at `m - h` and `m + h`
/// meet at radius `1 / cos h` at angle `m`; the affine map to the world
/// stretches distances by at most `max(a, b)`.
fn circumscribed(e: &Ellipse, phi0: f64, sweep: f64, tol_m: f64) -> Vec<Point> {
    let k = n_pieces(e, sweep, tol_m);
    if k == 0 {
        return Vec::new();
    }
    let delta = sweep / k as f64;
    let r = 1.0 / (0.5 * delta).cos();
    (0..k)
        .map(|i| {
            let m = phi0 + (i as f64 + 0.5) * delta;
            e.local_to_world(&Vector::new(e.a * r * m.cos(), e.b * r * m.sin()))
        })
        .collect()
}

fn n_pieces(e: &Ellipse, sweep: f64, tol_m: f64) -> usize {
    let h_max = (1.0 / (1.0 + tol_m / e.a.max(e.b))).acos().min(MAX_HALF_STEP_RAD);
    (sweep.abs() / (2.0 * h_max)).ceil() as usize
}

/// Whether the true arc stays inside the closed bounds: each world coordinate
/// along the ellipse is `c + R cos(t - tau)`, whose extremes on the arc are
/// at its ends or at `tau`, `tau + pi` when the arc contains them.
fn arc_in_bounds(e: &Ellipse, phi0: f64, sweep: f64, bounds: &Bounds) -> bool {
    let (sin, cos) = e.theta_rad.sin_cos();
    let (lo, len) = if sweep >= 0.0 { (phi0, sweep) } else { (phi0 + sweep, -sweep) };
    let contains = |t: f64| (t - lo).rem_euclid(TAU) <= len;
    let ends = [e.boundary_point(phi0), e.boundary_point(phi0 + sweep)];
    let axes = [
        (e.center.x, e.a * cos, -e.b * sin, ends.map(|p| p.x), bounds.min.x, bounds.max.x),
        (e.center.y, e.a * sin, e.b * cos, ends.map(|p| p.y), bounds.min.y, bounds.max.y),
    ];
    axes.into_iter().all(|(c, p, q, ends, min, max)| {
        // c + p cos t + q sin t = c + R cos(t - tau).
        let (r, tau) = (p.hypot(q), q.atan2(p));
        let hi = if contains(tau) { c + r } else { ends[0].max(ends[1]) };
        let lo = if contains(tau + PI) { c - r } else { ends[0].min(ends[1]) };
        lo >= min && hi <= max
    })
}

/// The length of the arc of `e` from eccentric angle `phi0` over `sweep`:
/// the integral of the speed `sqrt(a^2 sin^2 t + b^2 cos^2 t)`, by adaptive
/// 8-point Gauss-Legendre on panels of at most an eighth of a turn.
fn arc_length(e: &Ellipse, phi0: f64, sweep: f64) -> f64 {
    let speed = |t: f64| (e.a * t.sin()).hypot(e.b * t.cos());
    let n = ((sweep.abs() / (PI / 4.0)).ceil() as usize).max(1);
    let w = sweep.abs() / n as f64;
    let lo = phi0.min(phi0 + sweep);
    (0..n)
        .map(|i| {
            let (x0, x1) = (lo + i as f64 * w, lo + (i + 1) as f64 * w);
            let whole = gauss_legendre_8(&speed, x0, x1);
            adaptive(gauss_legendre_8, &speed, x0, x1, whole, 1e-14 * e.a.max(e.b) * w.max(1e-3), 40)
        })
        .sum()
}

/// How an edge of the graph runs.
#[derive(Debug, Clone, Copy, PartialEq)]
enum EdgeKind {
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
struct Edge {
    to: u32,
    len: f64,
    kind: EdgeKind,
}

const START: u32 = 0;
const GOAL: u32 = 1;

struct Graph<'a> {
    scene: &'a Scene,
    shapes: Vec<Shape>,
    nodes: Vec<Point>,
    adjacency: Vec<Vec<Edge>>,
    /// Per obstacle, the tangent nodes on it with their eccentric angles.
    on_obstacle: Vec<Vec<(f64, u32)>>,
}

impl<'a> Graph<'a> {
    fn build(
        scene: &'a Scene,
        start: Point,
        goal: Point,
        tol_m: f64,
        budget: &Budget,
    ) -> Result<Self, NoPathReason> {
        let n = scene.n_obstacles();
        let mut g = Graph {
            scene,
            shapes: scene.inflated().iter().map(Shape::new).collect(),
            nodes: vec![start, goal],
            adjacency: vec![Vec::new(), Vec::new()],
            on_obstacle: vec![Vec::new(); n],
        };
        if scene.is_clear(&start, &goal) {
            g.add_segment(START, GOAL);
        }
        for (node, p) in [(START, start), (GOAL, goal)] {
            for i in 0..n {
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
            g.add_arcs(i, tol_m);
        }
        Ok(g)
    }

    fn add_node(&mut self, pos: Point) -> u32 {
        self.nodes.push(pos);
        self.adjacency.push(Vec::new());
        (self.nodes.len() - 1) as u32
    }

    fn add_tangent_node(&mut self, obstacle: usize, phi: f64) -> u32 {
        let node = self.add_node(self.shapes[obstacle].grown.boundary_point(phi));
        self.on_obstacle[obstacle].push((phi, node));
        node
    }

    fn add_edge(&mut self, a: u32, b: u32, len: f64, ab: EdgeKind, ba: EdgeKind) {
        self.adjacency[a as usize].push(Edge { to: b, len, kind: ab });
        self.adjacency[b as usize].push(Edge { to: a, len, kind: ba });
    }

    fn add_segment(&mut self, a: u32, b: u32) {
        let len = (self.nodes[b as usize] - self.nodes[a as usize]).norm();
        self.add_edge(a, b, len, EdgeKind::Segment, EdgeKind::Segment);
    }

    /// The tangents from `p` (node `node`) to obstacle `i`. A point on or
    /// just inside the grown ellipse (it is outside the exact one) has no
    /// tangents; it joins the ellipse at its radial projection instead, so
    /// that paths hugging the obstacle from there are in the graph.
    fn add_point_tangents(&mut self, node: u32, p: Point, i: usize) {
        let e = self.shapes[i].grown;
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

    fn add_bitangents(&mut self, i: usize, j: usize) {
        let bounds = self.scene.map().bounds;
        for bt in bitangents(&self.shapes[i], &self.shapes[j]) {
            let pa = self.shapes[i].grown.boundary_point(bt.phi_a);
            let pb = self.shapes[j].grown.boundary_point(bt.phi_b);
            if pa != pb && bounds.contains(&pa) && bounds.contains(&pb) && self.scene.is_clear(&pa, &pb) {
                let na = self.add_tangent_node(i, bt.phi_a);
                let nb = self.add_tangent_node(j, bt.phi_b);
                self.add_segment(na, nb);
            }
        }
    }

    /// The arcs between consecutive tangent nodes on obstacle `i` (both arcs
    /// when there are two nodes), where clear.
    fn add_arcs(&mut self, i: usize, tol_m: f64) {
        let mut on = std::mem::take(&mut self.on_obstacle[i]);
        on.sort_by(|x, y| x.0.total_cmp(&y.0));
        if on.len() >= 2 {
            let e = self.shapes[i].grown;
            for k in 0..on.len() {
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
    }

    /// The tolerance at which the arc's circumscribed polygon from node `a`
    /// to node `b` is clear and inside the bounds, or `None` when the arc is
    /// blocked. A polygon blocked while no sample of the arc itself is inside
    /// an obstacle only grazes something the arc misses, so the tolerance is
    /// tightened before giving up.
    fn clear_arc(&self, e: &Ellipse, a: u32, b: u32, phi0: f64, sweep: f64, tol_m: f64) -> Option<f64> {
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
            let arc_blocked =
                (0..=k).any(|j| self.scene.containing(&e.boundary_point(phi0 + j as f64 * delta)).is_some());
            if arc_blocked || tol <= MIN_ARC_TOLERANCE_M {
                return None;
            }
            tol = (0.1 * tol).max(MIN_ARC_TOLERANCE_M);
        }
    }

    /// A* from the start to the goal, and the expansions it used.
    fn search(&self, budget: &Budget) -> (Result<Route, NoPathReason>, usize) {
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
struct Route {
    /// Each step as the node it reaches and the edge it takes there.
    steps: Vec<(u32, EdgeKind)>,
    length_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::cross;
    use crate::map::MapFile;
    use crate::planner::STig;
    use crate::verify::verify_polyline;
    use proptest::prelude::*;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    type Spec = (f64, f64, f64, f64, f64);

    fn scene_in(obstacles: &[Spec], bounds: [f64; 4], margin: f64) -> Scene {
        crate::scene::test_scene_in(bounds, margin, obstacles)
    }

    fn scene(obstacles: &[Spec]) -> Scene {
        scene_in(obstacles, [0.0, 0.0, 200.0, 200.0], 2.0)
    }

    fn length(path: &[Point]) -> f64 {
        path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    }

    /// Plans with the default parameters and checks what every answer must
    /// satisfy: the exact check, the end points, and the polyline no shorter
    /// than the exact length and longer by no more than the arcs allow.
    fn optimum(s: &Scene, start: Point, goal: Point) -> OptimalPath {
        let opt = TangentGraph::default().optimal_path(s, start, goal, &Budget::default()).unwrap();
        verify_polyline(s, &opt.polyline).unwrap();
        assert_eq!(opt.polyline.first(), Some(&start));
        assert_eq!(opt.polyline.last(), Some(&goal));
        let poly = length(&opt.polyline);
        assert!(poly >= opt.exact_length_m * (1.0 - 1e-12), "{poly} < {}", opt.exact_length_m);
        let slack = 2.0 * PI * DEFAULT_ARC_TOLERANCE_M * opt.n_arcs as f64;
        assert!(poly <= opt.exact_length_m + slack + 1e-9, "{poly} vs {} + {slack}", opt.exact_length_m);
        opt
    }

    fn rel_err(x: f64, want: f64) -> f64 {
        (x - want).abs() / want
    }

    /// Sum of the turning angles at the polyline's vertices.
    fn turning(path: &[Point]) -> f64 {
        path.windows(3)
            .map(|w| {
                let (u, v) = (w[1] - w[0], w[2] - w[1]);
                cross(&u, &v).atan2(u.dot(&v)).abs()
            })
            .sum()
    }

    /// An independent reference: Dijkstra over the full visibility graph of
    /// polygons with `m` sides circumscribed about the inflated ellipses
    /// (segments checked against every ellipse by brute force). Every path
    /// in it is feasible, so it never beats the optimum; it exceeds it by at
    /// most the polygons' distance from the ellipses times the optimum's
    /// turning, when the gaps are wide (the optimum pushed out onto the
    /// polygons). Returns the length and that distance.
    fn visibility_reference(s: &Scene, start: Point, goal: Point, m: usize) -> (f64, f64) {
        let bounds = s.map().bounds;
        // A hair beyond circumscribed, so that the polygon's edges miss the
        // ellipse instead of grazing it.
        let r = (1.0 + 1e-9) / (PI / m as f64).cos();
        let mut pts = vec![start, goal];
        let mut offset: f64 = 0.0;
        for e in s.inflated() {
            offset = offset.max((r - 1.0) * e.a.max(e.b));
            // An end point hugging the ellipse sits between it and its
            // polygon; turning the polygon so that an edge passes through it
            // keeps the polygon's paths from it as short as from outside.
            let phase = [start, goal]
                .iter()
                .find(|p| e.implicit(p) < r * r)
                .map_or(0.0, |p| e.eccentric_angle(p) + PI / m as f64);
            for j in 0..m {
                let phi = phase + TAU * j as f64 / m as f64;
                let p = e.local_to_world(&Vector::new(e.a * r * phi.cos(), e.b * r * phi.sin()));
                if bounds.contains(&p) && s.inflated().iter().all(|f| !f.contains(&p)) {
                    pts.push(p);
                }
            }
        }
        let clear = |p: &Point, q: &Point| s.inflated().iter().all(|e| !e.segment_enters(p, q));
        let n = pts.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[0] = 0.0;
        loop {
            let u = (0..n).filter(|&i| !done[i]).min_by(|&i, &j| dist[i].total_cmp(&dist[j])).unwrap();
            if u == 1 || dist[u].is_infinite() {
                return (dist[1], offset);
            }
            done[u] = true;
            for v in 0..n {
                if !done[v] {
                    let nd = dist[u] + (pts[v] - pts[u]).norm();
                    if nd < dist[v] && clear(&pts[u], &pts[v]) {
                        dist[v] = nd;
                    }
                }
            }
        }
    }

    fn assert_matches_reference(s: &Scene, start: Point, goal: Point) -> OptimalPath {
        let opt = optimum(s, start, goal);
        let (reference, offset) = visibility_reference(s, start, goal, 360);
        let slack = offset * (turning(&opt.polyline) + 0.1);
        assert!(
            opt.exact_length_m <= reference * (1.0 + 1e-9),
            "optimum {} beaten by the visibility graph {reference}",
            opt.exact_length_m
        );
        assert!(
            reference <= opt.exact_length_m + slack,
            "visibility graph {reference} vs optimum {} + {slack}",
            opt.exact_length_m
        );
        opt
    }

    #[test]
    fn one_circle_matches_the_closed_form() {
        // Radius 20 + 2 margin, start and goal 60 m either side of the centre.
        let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
        let opt = optimum(&s, Point::new(40.0, 100.0), Point::new(160.0, 100.0));
        let (r, d) = (22.0f64, 60.0f64);
        let want = 2.0 * (d * d - r * r).sqrt() + r * (PI - 2.0 * (r / d).acos());
        assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
        assert_eq!(opt.n_arcs, 1);
    }

    #[test]
    fn two_equal_circles_in_a_row_match_the_closed_form() {
        // Tangent from the start, a quarter-ish arc, the outer bitangent (as
        // long as the centres are apart), the mirror image to the goal.
        let s = scene(&[(70.0, 100.0, 18.0, 18.0, 0.0), (130.0, 100.0, 18.0, 18.0, 0.0)]);
        let opt = optimum(&s, Point::new(10.0, 100.0), Point::new(190.0, 100.0));
        let (r, d) = (20.0f64, 60.0f64);
        let want = 2.0 * ((d * d - r * r).sqrt() + r * (0.5 * PI - (r / d).acos())) + 60.0;
        assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
    }

    #[test]
    fn two_separated_ellipses_match_the_visibility_graph() {
        let s = scene(&[(70.0, 90.0, 25.0, 12.0, 0.4), (135.0, 115.0, 10.0, 30.0, -0.2)]);
        assert_matches_reference(&s, Point::new(10.0, 100.0), Point::new(190.0, 100.0));
        assert_matches_reference(&s, Point::new(60.0, 20.0), Point::new(150.0, 180.0));
    }

    #[test]
    fn overlapping_ellipses_are_wrapped_as_one() {
        let specs = [(90.0, 100.0, 30.0, 10.0, 0.3), (120.0, 100.0, 10.0, 35.0, 0.0)];
        let s = scene(&specs);
        let shapes: Vec<Shape> = s.inflated().iter().map(Shape::new).collect();
        let bts = bitangents(&shapes[0], &shapes[1]);
        assert!(bts.iter().all(|b| b.kind == BitangentKind::Outer), "{bts:?}");
        assert_eq!(bts.len(), 2);
        assert_matches_reference(&s, Point::new(20.0, 100.0), Point::new(180.0, 100.0));
        assert_matches_reference(&s, Point::new(100.0, 20.0), Point::new(110.0, 180.0));
    }

    #[test]
    fn rotated_ellipses_with_a_below_b_match_the_visibility_graph() {
        let s = scene(&[
            (60.0, 80.0, 6.0, 30.0, 0.7),
            (110.0, 120.0, 8.0, 40.0, -1.1),
            (150.0, 60.0, 5.0, 20.0, 2.0),
        ]);
        assert_matches_reference(&s, Point::new(10.0, 10.0), Point::new(190.0, 190.0));
        assert_matches_reference(&s, Point::new(10.0, 190.0), Point::new(190.0, 20.0));
    }

    #[test]
    fn obstacles_touching_the_bounds_leave_only_the_middle_gap() {
        // Two inflated ellipses exactly touching the left and right bounds,
        // with a gap between them in the middle: no way round their far ends.
        let s = scene(&[(38.0, 100.0, 36.0, 8.0, 0.0), (162.0, 100.0, 36.0, 8.0, 0.0)]);
        let opt = assert_matches_reference(&s, Point::new(20.0, 40.0), Point::new(180.0, 160.0));
        assert!(opt.polyline.iter().all(|p| p.x > 60.0 && p.x < 140.0 || (p.y - 100.0).abs() > 10.0));
    }

    #[test]
    fn start_on_the_inflated_boundary_hugs_it() {
        // The start is exactly on the inflated circle (radius 22), the goal 60
        // m beyond the centre: the path follows the circle to the goal's
        // tangent point.
        let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
        let (r, d) = (22.0f64, 60.0f64);
        let start = Point::new(100.0 - r, 100.0);
        assert_eq!(s.inflated()[0].implicit(&start), 1.0);
        let opt = optimum(&s, start, Point::new(100.0 + d, 100.0));
        let want = r * (PI - (r / d).acos()) + (d * d - r * r).sqrt();
        assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
        // Both ends on the boundary, half a turn apart.
        let opt = optimum(&s, start, Point::new(100.0 + r, 100.0));
        assert!(rel_err(opt.exact_length_m, PI * r) < 1e-6, "{}", opt.exact_length_m);
    }

    #[test]
    fn start_hugging_an_ellipse_next_to_another() {
        let s = scene(&[(80.0, 100.0, 30.0, 12.0, 0.5), (130.0, 110.0, 15.0, 25.0, 0.0)]);
        let e = s.inflated()[0];
        let start = e.boundary_point(2.0);
        assert!(!e.contains(&start));
        assert_matches_reference(&s, start, Point::new(190.0, 120.0));
    }

    #[test]
    fn a_one_millimetre_gap_is_used() {
        // Inflated circles of radius 40 whose boundaries are 1 mm apart; the
        // straight line from start to goal runs through the gap but clips the
        // right circle, so the optimum bends through the gap on the inner
        // bitangent instead of going round (over 100 m longer).
        let g = 1e-3;
        let s = scene(&[(60.0 - g / 2.0, 100.0, 38.0, 38.0, 0.0), (140.0 + g / 2.0, 100.0, 38.0, 38.0, 0.0)]);
        let (start, goal) = (Point::new(95.0, 40.0), Point::new(105.0, 160.0));
        assert!(!s.is_clear(&start, &goal));
        let opt = optimum(&s, start, goal);
        assert!(opt.exact_length_m < (goal - start).norm() + 1.0, "{}", opt.exact_length_m);
        let crosses_in_gap = opt.polyline.windows(2).any(|w| {
            let t = (100.0 - w[0].y) / (w[1].y - w[0].y);
            (0.0..=1.0).contains(&t) && ((w[0].x + t * (w[1].x - w[0].x)) - 100.0).abs() < g
        });
        assert!(crosses_in_gap, "{:?}", opt.polyline);
    }

    #[test]
    fn a_neighbour_a_millimetre_off_the_arc_leaves_the_optimum_alone() {
        // A small circle sits 1 mm above the top of the wrapped one: the
        // optimum passes under it and is the one-circle optimum.
        let (r, d) = (40.0f64, 60.0f64);
        let s = scene(&[(100.0, 100.0, 38.0, 38.0, 0.0), (100.0, 100.0 + r + 1e-3 + 10.0, 8.0, 8.0, 0.0)]);
        let opt = optimum(&s, Point::new(100.0 - d, 100.0), Point::new(100.0 + d, 100.0));
        let want = 2.0 * (d * d - r * r).sqrt() + r * (PI - 2.0 * (r / d).acos());
        assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
    }

    #[test]
    fn arc_polygons_are_refined_near_a_bound_and_dropped_when_blocked() {
        // Inflated circle of radius 40, 1 mm from the right bound, and a small
        // one overlapping its bottom.
        let s = scene(&[(160.0 - 1e-3, 100.0, 38.0, 38.0, 0.0), (160.0, 57.0, 3.0, 3.0, 0.0)]);
        let mut g =
            Graph::build(&s, Point::new(10.0, 10.0), Point::new(10.0, 190.0), 0.05, &Budget::default())
                .unwrap();
        let e = g.shapes[0].grown;
        let mut arc = |phi0: f64, sweep: f64| {
            let (a, b) = (g.add_tangent_node(0, phi0), g.add_tangent_node(0, phi0 + sweep));
            g.clear_arc(&e, a, b, phi0, sweep, 0.05)
        };
        // Past the bound: the default polygon would poke out by up to 5 cm.
        let tol = arc(-0.33, 0.7).expect("the arc itself is inside the bounds");
        assert!(tol < 1e-3, "{tol}");
        // Far from everything: the default tolerance.
        assert_eq!(arc(2.0, 1.0), Some(0.05));
        // Through the small circle.
        assert_eq!(arc(-2.0, 0.8), None);
        let chain = circumscribed(&e, -0.33, 0.7, tol);
        assert!(chain.iter().all(|p| p.x <= 200.0));
    }

    fn check_bitangent(a: &Shape, b: &Shape, bt: &Bitangent) {
        let (pa, pb) = (a.grown.boundary_point(bt.phi_a), b.grown.boundary_point(bt.phi_b));
        let u = (pb - pa).normalize();
        for (s, phi) in [(a, bt.phi_a), (b, bt.phi_b)] {
            // The boundary's direction at phi, rotated without the centre so
            // that maps far from the origin keep its precision.
            let (tx, ty) = (-s.grown.a * phi.sin(), s.grown.b * phi.cos());
            let t = Vector::new(s.cos * tx - s.sin * ty, s.sin * tx + s.cos * ty).normalize();
            assert!(cross(&u, &t).abs() < 1e-11, "not tangent: {bt:?}: {}", cross(&u, &t));
        }
        let side = |c: Point| cross(&u, &(c - pa)).signum();
        let same = side(a.grown.center) == side(b.grown.center);
        assert_eq!(same, bt.kind == BitangentKind::Outer, "{bt:?}");
    }

    fn shapes(specs: &[Spec]) -> Vec<Shape> {
        specs.iter().map(|&(x, y, a, b, th)| Shape::new(&Ellipse::new(Point::new(x, y), a, b, th))).collect()
    }

    #[test]
    fn bitangent_counts_by_configuration() {
        let cases: [(&[Spec], usize, usize); 7] = [
            // Disjoint: two outer, two inner.
            (&[(0.0, 0.0, 10.0, 4.0, 0.3), (30.0, 5.0, 3.0, 8.0, 1.0)], 2, 2),
            // Disjoint by 0.1 mm: the inner tangents cross in the gap.
            (&[(0.0, 0.0, 10.0, 10.0, 0.0), (20.0001, 0.0, 10.0, 10.0, 0.0)], 2, 2),
            // Overlapping: outer only.
            (&[(0.0, 0.0, 10.0, 4.0, 0.3), (8.0, 2.0, 3.0, 8.0, 1.0)], 2, 0),
            // Crossing like a plus sign: four outer.
            (&[(0.0, 0.0, 20.0, 3.0, 0.0), (0.0, 0.0, 3.0, 20.0, 0.0)], 4, 0),
            // One inside the other: none.
            (&[(0.0, 0.0, 20.0, 10.0, 0.2), (2.0, 1.0, 5.0, 3.0, 1.0)], 0, 0),
            // Thin walls (1000:1) far from the origin.
            (&[(1e5, 1e5, 50.0, 0.05, 0.1), (1e5 + 30.0, 1e5 + 60.0, 0.05, 40.0, 0.0)], 2, 2),
            // Identical: nothing useful.
            (&[(5.0, 5.0, 10.0, 4.0, 0.3), (5.0, 5.0, 10.0, 4.0, 0.3)], 0, 0),
        ];
        for (specs, n_outer, n_inner) in cases {
            let sh = shapes(specs);
            let bts = bitangents(&sh[0], &sh[1]);
            let count = |k| bts.iter().filter(|b| b.kind == k).count();
            assert_eq!(
                (count(BitangentKind::Outer), count(BitangentKind::Inner)),
                (n_outer, n_inner),
                "{specs:?}"
            );
            for bt in &bts {
                check_bitangent(&sh[0], &sh[1], bt);
            }
        }
    }

    #[test]
    fn arc_length_of_an_ellipse_matches_a_known_perimeter() {
        // Perimeter of the 2:1 ellipse with a = 2, b = 1: 9.688448220547675...
        let e = Ellipse::new(Point::new(3.0, -1.0), 2.0, 1.0, 0.7);
        assert!((arc_length(&e, 0.3, TAU) - 9.688_448_220_547_676).abs() < 1e-12);
        assert!((arc_length(&e, 1.0, -0.5) - arc_length(&e, 0.5, 0.5)).abs() < 1e-15);
        let thin = Ellipse::new(Point::origin(), 1.0, 1e-3, 0.0);
        // 4 a E(e) for a = 1, b = 1e-3 (mpmath): the flat sides dominate.
        let p = arc_length(&thin, 0.0, TAU);
        assert!((p - 4.000_015_588_104_69).abs() < 1e-9, "{p}");
    }

    #[test]
    fn budget_and_no_path_answers() {
        let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
        let (a, b) = (Point::new(40.0, 100.0), Point::new(160.0, 100.0));
        let tg = TangentGraph::default();
        let err = tg.plan(&s, a, b, &Budget { max_expansions: 0, ..Budget::default() }).unwrap_err();
        assert_eq!(err.reason, NoPathReason::ExpansionLimit { max_expansions: 0 });
        let cancel = Arc::new(AtomicBool::new(true));
        let err = tg.plan(&s, a, b, &Budget { cancel: Some(cancel), ..Budget::default() }).unwrap_err();
        assert_eq!(err.reason, NoPathReason::Cancelled);
        let ring: Vec<Spec> = (0..10)
            .map(|i| {
                let phi = TAU * i as f64 / 10.0;
                (100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 16.0, 10.0, phi + PI / 2.0)
            })
            .collect();
        let s = scene(&ring);
        match tg.plan(&s, Point::new(5.0, 5.0), Point::new(100.0, 100.0), &Budget::default()) {
            Err(NoPath { reason: NoPathReason::Separated { wall }, .. }) => assert_eq!(wall.len(), 10),
            other => panic!("expected a wall, got {other:?}"),
        }
        assert_eq!(tg.name(), "tangent-graph");
    }

    #[test]
    fn open_space_is_the_straight_line() {
        let s = scene(&[(100.0, 180.0, 5.0, 5.0, 0.0)]);
        let opt = optimum(&s, Point::new(10.0, 10.0), Point::new(190.0, 20.0));
        assert_eq!(opt.polyline, vec![Point::new(10.0, 10.0), Point::new(190.0, 20.0)]);
        assert_eq!(opt.n_arcs, 0);
    }

    fn stig_length(s: &Scene, start: Point, goal: Point) -> Option<f64> {
        STig::default().plan(s, start, goal, &Budget::default()).ok().map(|p| length(&p.waypoints))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]
        #[test]
        fn random_maps_optimum_is_valid_and_never_beaten(
            obstacles in prop::collection::vec((0.0..200.0f64, 0.0..200.0f64, 2.0..30.0f64, 2.0..30.0f64, -PI..PI), 5..15),
            (sx, sy, gx, gy) in (0.0..200.0f64, 0.0..200.0f64, 0.0..200.0f64, 0.0..200.0f64),
        ) {
            let s = scene_in(&obstacles, [0.0, 0.0, 200.0, 200.0], 1.0);
            let (start, goal) = (Point::new(sx, sy), Point::new(gx, gy));
            prop_assume!(s.map().validate_endpoint("start", &start).is_ok());
            prop_assume!(s.map().validate_endpoint("goal", &goal).is_ok());
            let stig = stig_length(&s, start, goal);
            match TangentGraph::default().optimal_path(&s, start, goal, &Budget::default()) {
                Ok(opt) => {
                    prop_assert_eq!(verify_polyline(&s, &opt.polyline), Ok(()));
                    let poly = length(&opt.polyline);
                    prop_assert!(opt.exact_length_m <= poly * (1.0 + 1e-12));
                    let slack = 2.0 * PI * DEFAULT_ARC_TOLERANCE_M * opt.n_arcs as f64;
                    prop_assert!(poly <= opt.exact_length_m + slack + 1e-9);
                    if let Some(stig) = stig {
                        prop_assert!(opt.exact_length_m <= stig + 1e-6, "S-TIG {} beats the optimum {}", stig, opt.exact_length_m);
                    }
                }
                Err(no) => prop_assert!(stig.is_none(), "S-TIG found a path of {:?} where the tangent graph says {:?}", stig, no.reason),
            }
        }
    }

    /// The paper-size example maps: the optimum against S-TIG. Run with
    /// `--nocapture` to see the numbers.
    #[test]
    fn paper_maps_optimum_versus_s_tig() {
        let maps = [
            ("short_a", include_str!("../../../../examples/maps/short_a.json")),
            ("dense_a", include_str!("../../../../examples/maps/dense_a.json")),
            ("dense_b", include_str!("../../../../examples/maps/dense_b.json")),
            ("utrap_a", include_str!("../../../../examples/maps/utrap_a.json")),
            ("narrow_a", include_str!("../../../../examples/maps/narrow_a.json")),
        ];
        for (name, text) in maps {
            let file = MapFile::from_json(text).unwrap();
            let s = Scene::new(file.map.clone()).unwrap();
            let opt = optimum(&s, file.start, file.goal);
            let stig = STig::default().plan(&s, file.start, file.goal, &Budget::default()).unwrap();
            let stig_len = length(&stig.waypoints);
            eprintln!(
                "{name}: optimum {:.3} m (polyline {:.3}, {} arcs, {} expansions, {:?}), S-TIG {stig_len:.3} m ({:?}), ratio {:.5}",
                opt.exact_length_m,
                length(&opt.polyline),
                opt.n_arcs,
                opt.stats.expansions,
                opt.stats.plan_time,
                stig.stats.plan_time,
                stig_len / opt.exact_length_m
            );
            assert!(
                opt.exact_length_m <= stig_len + 1e-6,
                "{name}: S-TIG {stig_len} beats {}",
                opt.exact_length_m
            );
        }
    }
}
