//! A fast proof that no path exists, and the wall it names: a conservative
//! occupancy grid over the bounds where a cell counts as blocked by an
//! obstacle only when one of its planning shapes (its inflated ellipse, or
//! under the offset model one ellipse of its cover) contains all four of the
//! cell's corners (an ellipse is convex, so then it contains the whole
//! cell). Walls, and their minimality, are over obstacles, not shapes.
//!
//! **What "separates" means.** A set of obstacles separates `start` from
//! `goal` when, on this grid with a cell blocked iff one member of the set
//! swallows it, a 4-connected flood fill of the other cells from the start's
//! cell never reaches the goal's cell ([`separates`] is that test, on a scene
//! and a subset of its obstacles). The proof is sound: a blocked cell lies
//! inside one inflated obstacle, the model every planner plans on, so a set
//! that separates on the grid separates in the plane. It is one-sided: a wall
//! thinner than a cell, or a gap two obstacles close between them within one
//! cell, is not seen, so "not separated" means only "not proven separated".
//!
//! **Which wall.** When all obstacles separate, [`separating_wall`] names an
//! inclusion-minimal separating set: no member can be dropped with the rest
//! still separating, on the same grid test. It starts from the obstacles
//! bordering the smaller of the start's and the goal's regions (they
//! separate: every cell bordering the region is blocked by one of them) and
//! drops them one by one, largest id first, keeping a member only when the
//! cells only it blocks would join the two regions. Each drop is decided on
//! the cells of that one obstacle with a union-find over the grid's free
//! regions, so the whole reduction costs about one flood fill plus the cells
//! of the candidates. One pass is enough: a member kept because dropping it
//! joined the regions is still needed for every smaller set (fewer members
//! block fewer cells). Minimality holds for the grid test: dropping a named
//! member opens a gap the grid sees, which a planner can use only when it is
//! wider than the grid's coarseness (it always is on walls of overlapping
//! ellipses much larger than a cell).
//!
//! The grid has about [`TARGET_CELLS`] cells and never more than
//! [`MAX_CELLS`], whatever the bounds' aspect ratio: on a long thin map the
//! cells stretch along the long side instead of multiplying (which the proof
//! allows: any cell whose four corners one ellipse contains is inside it).

use super::{Budget, Meter, NoPathReason};
use crate::geometry::{Point, Vector};
use crate::map::ObstacleId;
use crate::scene::Scene;
use std::collections::{HashMap, VecDeque};

/// Cells classified between two looks at the budget: each is a
/// [`Scene::near_shapes`] query and a containment test per obstacle near it.
const CELLS_PER_CHECK: u32 = 16;
/// Cells of a flood fill, or of a candidate obstacle in the reduction,
/// between two looks at the budget.
const FILL_PER_CHECK: u32 = 4096;

/// About this many cells; 400 x 400 on a square map.
pub const TARGET_CELLS: f64 = 160_000.0;
/// At most this many cells (at most `MAX_SWALLOWERS` entries of 8 bytes
/// each, plus a few flags and labels), however
/// thin the bounds: square cells on a 1 m x 2e9 m map would be 1.8e7 of them.
pub const MAX_CELLS: usize = 320_000;

/// A cell remembers at most this many of the obstacles swallowing it (the
/// first in map order), so that a map of thousands of stacked copies of one
/// obstacle costs no more memory than a few: the grid holds at most this
/// many entries per cell. A cell whose remembered swallowers are all left
/// out of a subset counts as free for it, which keeps [`separates`] sound
/// (less is blocked) and the reduction minimal for that same test.
const MAX_SWALLOWERS: usize = 4;

/// No component: the cell is blocked.
const BLOCKED: u32 = u32::MAX;

/// A proven separation: the obstacles that wall the start off from the goal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Wall {
    /// Sorted by [`ObstacleId`]'s order: numbers before names, each in
    /// natural order.
    pub obstacles: Vec<ObstacleId>,
    /// Whether the set is inclusion-minimal; `false` when the budget ran out
    /// during the reduction (the set still separates).
    pub minimal: bool,
}

impl From<Wall> for NoPathReason {
    fn from(wall: Wall) -> NoPathReason {
        NoPathReason::Separated { wall: wall.obstacles, minimal: wall.minimal }
    }
}

/// If the grid proves `start` and `goal` separated, an inclusion-minimal
/// wall (see the module docs). `Err` when the budget's deadline passes or its
/// cancel flag is set before the proof is done; once proven, a budget that
/// runs out during the reduction cuts it short instead, and the answer is a
/// separating set marked not minimal.
pub fn separating_wall(
    scene: &Scene,
    start: &Point,
    goal: &Point,
    budget: &Budget,
) -> Result<Option<Wall>, NoPathReason> {
    wall_within(scene, start, goal, budget, budget)
}

/// Whether the obstacles `subset` (indices into the scene) separate `start`
/// from `goal` on the grid: the one test "separates" means everywhere in
/// this module. `Err` as in [`separating_wall`].
pub fn separates(
    scene: &Scene,
    subset: &[usize],
    start: &Point,
    goal: &Point,
    budget: &Budget,
) -> Result<bool, NoPathReason> {
    SeparationTest::new(scene, budget)?.separates(subset, start, goal, budget)
}

/// [`separates`] for many subsets of one scene: the grid is classified once.
pub struct SeparationTest {
    grid: Grid,
}

impl SeparationTest {
    pub fn new(scene: &Scene, budget: &Budget) -> Result<SeparationTest, NoPathReason> {
        Ok(SeparationTest { grid: Grid::build(scene, budget)? })
    }

    /// [`separates`] on the scene this test was made for.
    pub fn separates(
        &self,
        subset: &[usize],
        start: &Point,
        goal: &Point,
        budget: &Budget,
    ) -> Result<bool, NoPathReason> {
        let grid = &self.grid;
        let blocked = grid.blocked(subset.iter().copied());
        let reached = grid.flood(&blocked, grid.cell_of(start), &mut budget.meter(FILL_PER_CHECK))?;
        Ok(!reached[grid.cell_of(goal)])
    }
}

/// [`separating_wall`] with the proof under `proof` and the reduction under
/// `reduction`.
fn wall_within(
    scene: &Scene,
    start: &Point,
    goal: &Point,
    proof: &Budget,
    reduction: &Budget,
) -> Result<Option<Wall>, NoPathReason> {
    let grid = Grid::build(scene, proof)?;
    let blocked = grid.blocked(0..scene.n_obstacles());
    let (s, g) = (grid.cell_of(start), grid.cell_of(goal));
    let mut meter = proof.meter(FILL_PER_CHECK);
    let from_start = grid.flood(&blocked, s, &mut meter)?;
    if from_start[g] {
        return Ok(None);
    }
    let from_goal = grid.flood(&blocked, g, &mut meter)?;
    let (b_start, b_goal) = (grid.bordering(&from_start), grid.bordering(&from_goal));
    let mut candidates = if b_goal.len() < b_start.len() { b_goal } else { b_start };
    // Largest id first, so that which wall is named depends on the ids, not
    // on the order the obstacles happen to have in the scene.
    candidates.sort_by(|&i, &j| scene.obstacle_id(j).cmp(scene.obstacle_id(i)));
    let (kept, minimal) = grid.reduce(&candidates, s, g, &mut reduction.meter(FILL_PER_CHECK));
    let mut obstacles: Vec<ObstacleId> = kept.into_iter().map(|i| scene.obstacle_id(i).clone()).collect();
    obstacles.sort();
    Ok(Some(Wall { obstacles, minimal }))
}

/// The grid and, per obstacle, the cells it swallows.
struct Grid {
    nx: usize,
    ny: usize,
    origin: Point,
    cw: f64,
    ch: f64,
    /// Obstacle `i` swallows cells `cells[first[i]..first[i + 1]]`.
    first: Vec<usize>,
    cells: Vec<u32>,
}

impl Grid {
    fn build(scene: &Scene, budget: &Budget) -> Result<Grid, NoPathReason> {
        let mut meter = budget.meter(CELLS_PER_CHECK);
        let b = scene.map().bounds;
        let (nx, ny) = grid_cells(scene);
        let (cw, ch) = (b.width() / nx as f64, b.height() / ny as f64);
        let corner = |ix: usize, iy: usize| Point::new(b.min.x + ix as f64 * cw, b.min.y + iy as f64 * ch);
        let half_diag = 0.5 * cw.hypot(ch);
        // (obstacle, cell) for every cell one of an obstacle's shapes
        // swallows: the grid, its walls and their minimality are over
        // obstacles, whatever their shapes.
        let mut swallowed: Vec<(u32, u32)> = Vec::new();
        let mut here: Vec<u32> = Vec::new();
        for iy in 0..ny {
            for ix in 0..nx {
                meter.check()?;
                let corners =
                    [corner(ix, iy), corner(ix + 1, iy), corner(ix, iy + 1), corner(ix + 1, iy + 1)];
                let center = corners[0] + Vector::new(0.5 * cw, 0.5 * ch);
                let c = (iy * nx + ix) as u32;
                here.clear();
                for s in scene.near_shapes(&center, half_diag) {
                    let o = scene.shape_obstacle(s) as u32;
                    if here.len() < MAX_SWALLOWERS
                        && here.last() != Some(&o)
                        && corners.iter().all(|p| scene.shapes()[s].contains(p))
                    {
                        here.push(o);
                    }
                }
                swallowed.extend(here.iter().map(|&o| (o, c)));
            }
        }
        swallowed.sort_unstable();
        let mut first = vec![0; scene.n_obstacles() + 1];
        for &(i, _) in &swallowed {
            first[i as usize + 1] += 1;
        }
        for i in 0..scene.n_obstacles() {
            first[i + 1] += first[i];
        }
        let cells = swallowed.into_iter().map(|(_, c)| c).collect();
        Ok(Grid { nx, ny, origin: b.min, cw, ch, first, cells })
    }

    fn cell_of(&self, p: &Point) -> usize {
        let ix = (((p.x - self.origin.x) / self.cw) as usize).min(self.nx - 1);
        let iy = (((p.y - self.origin.y) / self.ch) as usize).min(self.ny - 1);
        iy * self.nx + ix
    }

    fn swallowed_by(&self, obstacle: usize) -> &[u32] {
        &self.cells[self.first[obstacle]..self.first[obstacle + 1]]
    }

    /// The 4-neighbours of cell `c`.
    fn neighbours(&self, c: usize) -> impl Iterator<Item = usize> {
        let (nx, ix, iy) = (self.nx, c % self.nx, c / self.nx);
        [
            (ix > 0).then(|| c - 1),
            (ix + 1 < nx).then(|| c + 1),
            (iy > 0).then(|| c - nx),
            (iy + 1 < self.ny).then(|| c + nx),
        ]
        .into_iter()
        .flatten()
    }

    /// The cells some obstacle of `subset` swallows.
    fn blocked(&self, subset: impl IntoIterator<Item = usize>) -> Vec<bool> {
        let mut blocked = vec![false; self.nx * self.ny];
        for i in subset {
            for &c in self.swallowed_by(i) {
                blocked[c as usize] = true;
            }
        }
        blocked
    }

    /// The free cells a 4-connected fill from `from` reaches.
    fn flood(&self, blocked: &[bool], from: usize, meter: &mut Meter) -> Result<Vec<bool>, NoPathReason> {
        let mut reached = vec![false; blocked.len()];
        if blocked[from] {
            return Ok(reached);
        }
        reached[from] = true;
        let mut queue = VecDeque::from([from]);
        while let Some(c) = queue.pop_front() {
            meter.check()?;
            for n in self.neighbours(c) {
                if !reached[n] && !blocked[n] {
                    reached[n] = true;
                    queue.push_back(n);
                }
            }
        }
        Ok(reached)
    }

    /// The obstacles swallowing a cell next to the `region`: with the region
    /// free, they separate it from every cell outside it.
    fn bordering(&self, region: &[bool]) -> Vec<usize> {
        (0..self.first.len() - 1)
            .filter(|&i| self.swallowed_by(i).iter().any(|&c| self.neighbours(c as usize).any(|n| region[n])))
            .collect()
    }

    /// Drops what it can of the separating set `candidates`, in their order,
    /// keeping it separating cells `s` and `g`: the kept members, and whether
    /// every member was decided before the meter stopped.
    fn reduce(&self, candidates: &[usize], s: usize, g: usize, meter: &mut Meter) -> (Vec<usize>, bool) {
        let n_cells = self.nx * self.ny;
        // How many kept members swallow each cell.
        let mut cover = vec![0u32; n_cells];
        for &i in candidates {
            for &c in self.swallowed_by(i) {
                cover[c as usize] += 1;
            }
        }
        // The free regions, each cell labelled with a union-find node.
        let mut region = vec![BLOCKED; n_cells];
        let mut regions = UnionFind::default();
        for c0 in 0..n_cells {
            if meter.check().is_err() {
                return (candidates.to_vec(), false);
            }
            if cover[c0] > 0 || region[c0] != BLOCKED {
                continue;
            }
            let r = regions.add();
            region[c0] = r;
            let mut queue = VecDeque::from([c0]);
            while let Some(c) = queue.pop_front() {
                for n in self.neighbours(c) {
                    if cover[n] == 0 && region[n] == BLOCKED {
                        region[n] = r;
                        queue.push_back(n);
                    }
                }
            }
        }
        // mark[c] == 2k + 1: cell c is freed by dropping candidate k; 2k + 2:
        // and already in a piece.
        let mut mark = vec![0u32; n_cells];
        let mut kept = Vec::new();
        for (k, &i) in candidates.iter().enumerate() {
            let cells = self.swallowed_by(i);
            if meter.spend(u32::try_from(cells.len()).unwrap_or(u32::MAX)).is_err() {
                kept.extend_from_slice(&candidates[k..]);
                return (kept, false);
            }
            let (freed, in_piece) = (2 * k as u32 + 1, 2 * k as u32 + 2);
            for &c in cells.iter().filter(|&&c| cover[c as usize] == 1) {
                mark[c as usize] = freed;
            }
            // The freed cells in 4-connected pieces, each with the regions it touches.
            let mut pieces: Vec<(Vec<usize>, Vec<u32>)> = Vec::new();
            for &c0 in cells {
                let c0 = c0 as usize;
                if mark[c0] != freed {
                    continue;
                }
                mark[c0] = in_piece;
                let (mut piece, mut touches) = (vec![c0], Vec::new());
                let mut next = 0;
                while next < piece.len() {
                    let c = piece[next];
                    next += 1;
                    for n in self.neighbours(c) {
                        if region[n] != BLOCKED {
                            touches.push(regions.find(region[n]));
                        } else if mark[n] == freed {
                            mark[n] = in_piece;
                            piece.push(n);
                        }
                    }
                }
                touches.sort_unstable();
                touches.dedup();
                pieces.push((piece, touches));
            }
            if joins(&pieces, regions.find(region[s]), regions.find(region[g])) {
                kept.push(i);
                continue;
            }
            for &c in cells {
                cover[c as usize] -= 1;
            }
            for (piece, touches) in pieces {
                let r = match touches.split_first() {
                    Some((&r, rest)) => {
                        for &o in rest {
                            regions.union(r, o);
                        }
                        r
                    }
                    None => regions.add(),
                };
                for c in piece {
                    region[c] = r;
                }
            }
        }
        (kept, true)
    }
}

/// Whether the pieces, each merging the regions it touches, join regions
/// `a` and `b`.
fn joins(pieces: &[(Vec<usize>, Vec<u32>)], a: u32, b: u32) -> bool {
    let mut local = UnionFind::default();
    let mut node: HashMap<u32, u32> = HashMap::new();
    let mut id = |r: u32, local: &mut UnionFind| *node.entry(r).or_insert_with(|| local.add());
    for (_, touches) in pieces {
        if let Some((&first, rest)) = touches.split_first() {
            let f = id(first, &mut local);
            for &o in rest {
                let o = id(o, &mut local);
                local.union(f, o);
            }
        }
    }
    match (node.get(&a), node.get(&b)) {
        (Some(&x), Some(&y)) => local.find(x) == local.find(y),
        _ => false,
    }
}

/// Disjoint sets of `u32` nodes, with path halving.
#[derive(Default)]
struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    fn add(&mut self) -> u32 {
        self.parent.push(self.parent.len() as u32);
        self.parent.len() as u32 - 1
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let up = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = up;
            x = up;
        }
        x
    }

    fn union(&mut self, a: u32, b: u32) {
        let (a, b) = (self.find(a), self.find(b));
        if a != b {
            self.parent[b as usize] = a;
        }
    }
}

/// The grid's columns and rows: cells about square, at most [`MAX_CELLS`].
fn grid_cells(scene: &Scene) -> (usize, usize) {
    let b = scene.map().bounds;
    let cell = ((b.width() * b.height()) / TARGET_CELLS).sqrt();
    let nx = ((b.width() / cell).ceil() as usize).clamp(1, MAX_CELLS);
    let ny = ((b.height() / cell).ceil() as usize).clamp(1, MAX_CELLS / nx);
    (nx, ny)
}

#[cfg(test)]
mod tests;
