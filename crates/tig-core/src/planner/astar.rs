//! Grid A* (the paper's A* baseline, section 5.3): 8-connected search over a
//! square grid of cell centres at 1 m resolution (the paper's setting) built
//! from the inflated ellipses.
//!
//! A cell is free when its centre is farther than half the cell diagonal from
//! every inflated ellipse. Then every move between two free neighbours
//! (straight or diagonal) stays outside every obstacle, because each point of
//! the move is within half a diagonal of one of its two ends: the grid is
//! conservative, never optimistic, so every path it returns passes the exact
//! check. The start and the goal join the grid through the nearest free cell
//! they see in a clear straight line.
//!
//! The search cost is the polyline length (moves of 1 and sqrt 2 cells), the
//! heuristic the octile distance (admissible and consistent). Collinear runs
//! of moves are merged into one segment afterwards, which changes neither the
//! length nor the turning: the path is the grid path, not smoothed.
//!
//! Grid building and search are timed apart ([`AStar::plan_timed`]): on the
//! paper's maps most of A*'s time is the grid.

use super::{Budget, Meter, NoPath, NoPathReason, Plan, PlanStats, Planner};
use crate::geometry::Point;
use crate::scene::Scene;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

/// Grid rows of one obstacle marked, or cells tried when joining an end
/// to the grid, between two looks at the deadline and the cancel flag.
const ROWS_PER_CHECK: u32 = 8;

/// Parameters of [`AStar`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AStarParams {
    /// Cell side, metres. Default 1 (the paper's resolution); sane 0.25-10.
    pub resolution_m: f64,
    /// Largest grid built; a bigger map is answered with
    /// [`NoPathReason::GridTooLarge`]. Default 4,000,000 cells (a 2 km square
    /// at 1 m), about 40 MB of search state.
    pub max_cells: usize,
    /// Cell expansions at most, in place of [`Budget::max_expansions`]
    /// (whose default, sized for S-TIG, is far below a grid's cell count).
    /// Default 4,000,000: every cell of the largest grid once.
    pub max_expansions: usize,
}

impl Default for AStarParams {
    fn default() -> Self {
        AStarParams { resolution_m: 1.0, max_cells: 4_000_000, max_expansions: 4_000_000 }
    }
}

#[derive(Debug, Clone, Default)]
pub struct AStar {
    pub params: AStarParams,
}

/// An A* answer with its two times apart.
#[derive(Debug, Clone)]
pub struct GridPlan {
    pub result: Result<Plan, NoPath>,
    pub grid_time: Duration,
    pub search_time: Duration,
}

/// The occupancy grid: cell `(ix, iy)` has its centre at
/// `origin + (ix + 0.5, iy + 0.5) * h`.
struct Grid {
    origin: Point,
    h: f64,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
}

impl Grid {
    fn build(scene: &Scene, h: f64, max_cells: usize, budget: &Budget) -> Result<Grid, NoPathReason> {
        let b = scene.map().bounds;
        let nx = (b.width() / h).floor().max(1.0) as usize;
        let ny = (b.height() / h).floor().max(1.0) as usize;
        let cells = nx.saturating_mul(ny);
        if cells > max_cells {
            return Err(NoPathReason::GridTooLarge { cells, max_cells });
        }
        let mut grid = Grid { origin: b.min, h, nx, ny, blocked: vec![false; cells] };
        // Half the diagonal, plus a hair so a move that only grazes counts as blocked.
        let reach = h * std::f64::consts::FRAC_1_SQRT_2 * (1.0 + 1e-9) + 1e-9;
        let mut meter = budget.meter(ROWS_PER_CHECK);
        for e in scene.shapes() {
            meter.check()?;
            let (lo, hi) = e.bounding_box();
            let min_axis = e.a.min(e.b);
            let ix0 = ((lo.x - reach - b.min.x) / h - 0.5).floor().max(0.0) as usize;
            let iy0 = ((lo.y - reach - b.min.y) / h - 0.5).floor().max(0.0) as usize;
            let ix1 = (((hi.x + reach - b.min.x) / h - 0.5).ceil().max(0.0) as usize).min(nx - 1);
            let iy1 = (((hi.y + reach - b.min.y) / h - 0.5).ceil().max(0.0) as usize).min(ny - 1);
            for iy in iy0..=iy1 {
                meter.check()?;
                for ix in ix0..=ix1 {
                    let k = iy * nx + ix;
                    if grid.blocked[k] {
                        continue;
                    }
                    let c = grid.center(ix, iy);
                    // A world step of length d moves at most d / min(a, b) in
                    // the unit frame, so a centre at unit radius rho is at
                    // least (rho - 1) * min(a, b) from the boundary: most
                    // cells are decided without the exact distance.
                    let rho = e.implicit(&c).sqrt();
                    let near = (rho - 1.0) * min_axis < reach;
                    if rho <= 1.0 || (near && e.signed_distance(&c) < reach) {
                        grid.blocked[k] = true;
                    }
                }
            }
        }
        Ok(grid)
    }

    fn center(&self, ix: usize, iy: usize) -> Point {
        Point::new(self.origin.x + (ix as f64 + 0.5) * self.h, self.origin.y + (iy as f64 + 0.5) * self.h)
    }

    fn center_of(&self, k: usize) -> Point {
        self.center(k % self.nx, k / self.nx)
    }

    /// The free cell nearest `p` that `p` sees in a clear line, searched in
    /// growing square rings up to `max_ring` cells out.
    fn attach(
        &self,
        scene: &Scene,
        p: &Point,
        max_ring: usize,
        meter: &mut Meter,
    ) -> Result<Option<usize>, NoPathReason> {
        let cx = (((p.x - self.origin.x) / self.h - 0.5).round().max(0.0) as usize).min(self.nx - 1);
        let cy = (((p.y - self.origin.y) / self.h - 0.5).round().max(0.0) as usize).min(self.ny - 1);
        // Past the grid's larger side a ring holds no new cell, so a huge
        // safety margin cannot make the search loop over the whole grid again
        // and again; each ring visits only its own cells.
        let max_ring = max_ring.min(self.nx.max(self.ny));
        for ring in 0..=max_ring {
            let mut best: Option<(f64, usize)> = None;
            let (x0, x1) = (cx.saturating_sub(ring), (cx + ring).min(self.nx - 1));
            let (y0, y1) = (cy.saturating_sub(ring), (cy + ring).min(self.ny - 1));
            for iy in y0..=y1 {
                let edge_row = iy == y0 || iy == y1;
                let step = if edge_row { 1 } else { (x1 - x0).max(1) };
                for ix in (x0..=x1).step_by(step) {
                    let on_ring = edge_row || ix == x0 || ix == x1;
                    let k = iy * self.nx + ix;
                    if !on_ring || self.blocked[k] {
                        continue;
                    }
                    meter.check()?;
                    let d = (self.center(ix, iy) - p).norm();
                    if best.is_none_or(|(bd, _)| d < bd) && scene.is_clear(p, &self.center(ix, iy)) {
                        best = Some((d, k));
                    }
                }
            }
            if let Some((_, k)) = best {
                return Ok(Some(k));
            }
        }
        Ok(None)
    }
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    k: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(other.k.cmp(&self.k))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl AStar {
    /// Plans and reports the grid build time apart from the search time.
    /// `plan.stats.plan_time` of a success is their sum.
    pub fn plan_timed(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> GridPlan {
        let t0 = Instant::now();
        let grid = Grid::build(scene, self.params.resolution_m, self.params.max_cells, budget);
        let grid_time = t0.elapsed();
        let t1 = Instant::now();
        let result = match grid {
            Err(reason) => Err(NoPath { reason, stats: PlanStats { expansions: 0, plan_time: grid_time } }),
            Ok(grid) => self.search(scene, &grid, start, goal, budget),
        };
        let search_time = t1.elapsed();
        let total = grid_time + search_time;
        let result = match result {
            Ok(mut p) => {
                p.stats.plan_time = total;
                Ok(p)
            }
            Err(mut no) => {
                no.stats.plan_time = total;
                Err(no)
            }
        };
        GridPlan { result, grid_time, search_time }
    }

    fn search(
        &self,
        scene: &Scene,
        grid: &Grid,
        start: Point,
        goal: Point,
        budget: &Budget,
    ) -> Result<Plan, NoPath> {
        let fail = |reason, expansions| {
            Err(NoPath { reason, stats: PlanStats { expansions, plan_time: Duration::ZERO } })
        };
        if scene.is_clear(&start, &goal) {
            return Ok(Plan { waypoints: vec![start, goal], stats: PlanStats::default() });
        }
        let max_ring = 4 + (2.0 * scene.map().safety_margin / grid.h).ceil() as usize;
        let mut meter = budget.meter(ROWS_PER_CHECK);
        let mut attach = |p: &Point| grid.attach(scene, p, max_ring, &mut meter);
        let (ks, kg) = match (attach(&start), attach(&goal)) {
            (Err(reason), _) | (_, Err(reason)) => return fail(reason, 0),
            (Ok(ks), Ok(kg)) => (ks, kg),
        };
        let (Some(ks), Some(kg)) = (ks, kg) else {
            return fail(NoPathReason::Infeasible("the start or the goal sees no free grid cell".into()), 0);
        };
        let (nx, ny) = (grid.nx as isize, grid.ny as isize);
        let h = grid.h;
        let goal_c = grid.center_of(kg);
        let heuristic = |k: usize| {
            let c = grid.center_of(k);
            let (dx, dy) = ((c.x - goal_c.x).abs(), (c.y - goal_c.y).abs());
            dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
        };
        let n = grid.blocked.len();
        let mut g = vec![f64::INFINITY; n];
        let mut parent = vec![u32::MAX; n];
        let mut closed = vec![false; n];
        let mut open = BinaryHeap::new();
        g[ks] = 0.0;
        open.push(Open { f: heuristic(ks), k: ks });
        let mut expansions = 0usize;
        let cap = Budget { max_expansions: self.params.max_expansions, ..budget.clone() };
        const MOVES: [(isize, isize, f64); 8] = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, std::f64::consts::SQRT_2),
            (1, -1, std::f64::consts::SQRT_2),
            (-1, 1, std::f64::consts::SQRT_2),
            (-1, -1, std::f64::consts::SQRT_2),
        ];
        while let Some(Open { k, .. }) = open.pop() {
            if closed[k] {
                continue;
            }
            if k == kg {
                let mut cells = vec![kg];
                while *cells.last().unwrap() != ks {
                    cells.push(parent[*cells.last().unwrap()] as usize);
                }
                cells.reverse();
                let mut waypoints = vec![start];
                waypoints.extend(merge_collinear(grid, &cells));
                waypoints.push(goal);
                waypoints.dedup();
                return Ok(Plan { waypoints, stats: PlanStats { expansions, plan_time: Duration::ZERO } });
            }
            closed[k] = true;
            expansions += 1;
            if expansions.is_multiple_of(1024) {
                if let Some(reason) = cap.exhausted(expansions) {
                    return fail(reason, expansions);
                }
            }
            let (ix, iy) = ((k % grid.nx) as isize, (k / grid.nx) as isize);
            for (dx, dy, w) in MOVES {
                let (jx, jy) = (ix + dx, iy + dy);
                if jx < 0 || jy < 0 || jx >= nx || jy >= ny {
                    continue;
                }
                let j = (jy * nx + jx) as usize;
                if grid.blocked[j] || closed[j] {
                    continue;
                }
                let cand = g[k] + w * h;
                if cand < g[j] {
                    g[j] = cand;
                    parent[j] = k as u32;
                    open.push(Open { f: cand + heuristic(j), k: j });
                }
            }
        }
        fail(NoPathReason::SearchExhausted, expansions)
    }
}

/// Cell centres of the run, keeping only the cells where the move direction changes.
fn merge_collinear(grid: &Grid, cells: &[usize]) -> Vec<Point> {
    let step = |a: usize, b: usize| b as isize - a as isize;
    let mut out = vec![grid.center_of(cells[0])];
    for i in 1..cells.len() {
        let last = i + 1 == cells.len();
        if last || step(cells[i - 1], cells[i]) != step(cells[i], cells[i + 1]) {
            out.push(grid.center_of(cells[i]));
        }
    }
    out
}

impl Planner for AStar {
    fn name(&self) -> &'static str {
        "astar"
    }

    fn plan(&self, scene: &Scene, start: Point, goal: Point, budget: &Budget) -> Result<Plan, NoPath> {
        self.plan_timed(scene, start, goal, budget).result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::verify::verify_polyline;

    fn scene(obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
        crate::scene::test_scene(100.0, 2.0, obstacles)
    }

    #[test]
    fn a_circle_is_passed_a_little_longer_than_the_optimum() {
        // Around a circle of radius 22 (20 + 2 margin) from (10, 50) to (90, 50):
        // optimum 2 * sqrt(40^2 - 22^2) + 22 * (pi - 2 acos(22/40)) = 100.28.
        let s = scene(&[(50.0, 50.0, 20.0, 20.0, 0.0)]);
        let plan = AStar::default()
            .plan(&s, Point::new(10.0, 50.0), Point::new(90.0, 50.0), &Budget::default())
            .unwrap();
        verify_polyline(&s, &plan.waypoints).unwrap();
        let len = crate::metrics::length(&plan.waypoints);
        assert!(len > 100.28 && len < 100.28 * 1.09, "{len}");
    }

    #[test]
    fn grid_time_and_search_time_are_reported_apart() {
        let s = scene(&[(50.0, 50.0, 20.0, 8.0, 0.7)]);
        let r =
            AStar::default().plan_timed(&s, Point::new(5.0, 5.0), Point::new(95.0, 95.0), &Budget::default());
        let plan = r.result.unwrap();
        assert_eq!(plan.stats.plan_time, r.grid_time + r.search_time);
        assert!(plan.stats.expansions > 0);
    }

    #[test]
    fn a_closed_wall_is_no_path() {
        let s = scene(&[(50.0, 50.0, 80.0, 5.0, std::f64::consts::FRAC_PI_2)]);
        let r = AStar::default().plan(&s, Point::new(10.0, 50.0), Point::new(90.0, 50.0), &Budget::default());
        assert_eq!(r.unwrap_err().reason, NoPathReason::SearchExhausted);
    }

    #[test]
    fn a_grid_over_budget_is_refused() {
        let s = scene(&[(50.0, 50.0, 20.0, 20.0, 0.0)]);
        let a = AStar { params: AStarParams { max_cells: 100, ..AStarParams::default() } };
        let r = a.plan(&s, Point::new(10.0, 50.0), Point::new(90.0, 50.0), &Budget::default());
        assert_eq!(r.unwrap_err().reason, NoPathReason::GridTooLarge { cells: 10_000, max_cells: 100 });
    }
}
