//! The reachability certificate: a raster of cells wholly outside every
//! inflated obstacle and a 4-connected way through them from start to goal.

use super::families::Params;
use super::placement::Shape;
use crate::geometry::Point;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A square raster over `[0, size]^2`: cell `(i, j)` is the square with
/// centre `((i + 0.5) cell, (j + 0.5) cell)`, stored at `j * n + i`.
pub(super) struct Raster {
    pub(super) n: usize,
    pub(super) cell_m: f64,
    pub(super) on: Vec<bool>,
}

impl Raster {
    pub(super) fn new(size_m: f64, n: usize) -> Raster {
        Raster { n, cell_m: size_m / n as f64, on: vec![false; n * n] }
    }

    pub(super) fn centre(&self, c: usize) -> Point {
        let (i, j) = (c % self.n, c / self.n);
        Point::new((i as f64 + 0.5) * self.cell_m, (j as f64 + 0.5) * self.cell_m)
    }

    pub(super) fn cell_of(&self, p: &Point) -> usize {
        let last = (self.n - 1) as f64;
        let i = (p.x / self.cell_m).floor().clamp(0.0, last) as usize;
        let j = (p.y / self.cell_m).floor().clamp(0.0, last) as usize;
        j * self.n + i
    }

    /// Calls `f` for every cell whose centre is strictly inside the ellipse
    /// with semi-axes `scale * (a + grow_m)`, `scale * (b + grow_m)`.
    pub(super) fn cells_inside(&self, s: &Shape, grow_m: f64, scale: f64, mut f: impl FnMut(usize)) {
        let (hx, hy) = s.half_extent(grow_m, scale);
        let last = (self.n - 1) as f64;
        let span = |lo: f64, hi: f64| {
            let first = (lo / self.cell_m - 0.5).ceil().max(0.0);
            let end = (hi / self.cell_m - 0.5).floor().min(last);
            (first as isize, end as isize)
        };
        let (i0, i1) = span(s.x - hx, s.x + hx);
        let (j0, j1) = span(s.y - hy, s.y + hy);
        let limit = scale * scale;
        for j in j0..=j1 {
            for i in i0..=i1 {
                let c = j as usize * self.n + i as usize;
                let p = self.centre(c);
                if s.implicit(p.x, p.y, grow_m) < limit {
                    f(c);
                }
            }
        }
    }
}

/// The reachability certificate: the raster cells that lie wholly outside
/// every inflated obstacle, and a 4-connected way through them from the
/// start's cell to the goal's. Each segment of the resulting polyline stays
/// inside one free cell or two neighbouring ones, so it is collision-free;
/// the raster can only miss gaps narrower than a cell, never invent one.
pub(super) struct FreeCells {
    pub(super) raster: Raster,
    /// Half the cell diagonal: a cell is free when its centre keeps this
    /// distance from every inflated obstacle.
    pub(super) half_diagonal_m: f64,
    pub(super) margin_m: f64,
    pub(super) from: usize,
    pub(super) to: usize,
    /// Cells on the current way, so that only obstacles that touch it make
    /// a new search necessary.
    pub(super) on_way: Vec<bool>,
    /// Per cell: the search epoch that reached it (even from the start's
    /// side, odd from the goal's) and its parent there.
    pub(super) seen: Vec<u32>,
    pub(super) parent: Vec<u32>,
    pub(super) epoch: u32,
}

impl FreeCells {
    pub(super) fn new(params: &Params, start: &Point, goal: &Point) -> FreeCells {
        let raster = Raster::new(params.size_m, params.raster_cells);
        let cells = raster.on.len();
        let (from, to) = (raster.cell_of(start), raster.cell_of(goal));
        FreeCells {
            half_diagonal_m: raster.cell_m * std::f64::consts::FRAC_1_SQRT_2,
            margin_m: params.margin_m,
            from,
            to,
            on_way: vec![false; cells],
            seen: vec![0; cells],
            parent: vec![0; cells],
            epoch: 0,
            raster,
        }
    }

    /// Appends the free cells the obstacle would block.
    pub(super) fn newly_blocked_by(&self, s: &Shape, out: &mut Vec<usize>) {
        let scale = s.offset_scale(self.margin_m, self.half_diagonal_m);
        self.raster.cells_inside(s, self.margin_m, scale, |c| {
            if !self.raster.on[c] {
                out.push(c);
            }
        });
    }

    pub(super) fn set(&mut self, cells: &[usize], blocked: bool) {
        for &c in cells {
            self.raster.on[c] = blocked;
        }
    }

    pub(super) fn mark_way(&mut self, cells: &[usize], on: bool) {
        for &c in cells {
            self.on_way[c] = on;
        }
    }

    /// A 4-connected way of free cells from the start's cell to the goal's.
    ///
    /// Two best-first searches (A* order with the Manhattan distance to the
    /// other end, ties to the deeper cell) grow from both ends in turn, each
    /// claiming the cells it reaches; the way is found where one reaches a
    /// cell of the other. If either runs out of cells first, its component
    /// holds no cell of the other's, so there is no way. On open ground this
    /// walks little more than the way itself, and a cut-off pocket around
    /// one end is exhausted after exploring the pocket only. Whether a way
    /// exists does not depend on which one is found, so the maps do not
    /// depend on the search order either.
    pub(super) fn search(&mut self, from: usize, to: usize, budget: usize) -> Option<Vec<usize>> {
        if self.raster.on[from] || self.raster.on[to] {
            return None;
        }
        if from == to {
            return Some(vec![from]);
        }
        if self.epoch > u32::MAX - 4 {
            self.seen.fill(0);
            self.epoch = 0;
        }
        self.epoch += 2;
        let stamps = [self.epoch, self.epoch + 1];
        let n = self.raster.n;
        let cells = self.raster.on.len();
        let targets = [(to % n, to / n), (from % n, from / n)];
        let h = |c: usize, side: usize| {
            let (ti, tj) = targets[side];
            ((c % n).abs_diff(ti) + (c / n).abs_diff(tj)) as u32
        };
        // Entries are (Reverse(g + h), g, cell): a max-heap on them pops the
        // lowest estimate, and among equals the deepest.
        let mut heaps = [BinaryHeap::new(), BinaryHeap::new()];
        for (side, c) in [(0, from), (1, to)] {
            self.seen[c] = stamps[side];
            heaps[side].push((Reverse(h(c, side)), 0u32, c));
        }
        for _ in 0..budget.div_ceil(2) {
            for side in 0..2 {
                let (own, other) = (stamps[side], stamps[1 - side]);
                let (_, g, c) = heaps[side].pop()?;
                let i = c % n;
                // usize::MAX marks a neighbour off the raster. Plain loops:
                // this is the generator's hot spot, and tests run unoptimised.
                let neighbours = [
                    if i > 0 { c - 1 } else { usize::MAX },
                    if i + 1 < n { c + 1 } else { usize::MAX },
                    if c >= n { c - n } else { usize::MAX },
                    if c + n < cells { c + n } else { usize::MAX },
                ];
                for nb in neighbours {
                    if nb == usize::MAX || self.raster.on[nb] || self.seen[nb] == own {
                        continue;
                    }
                    if self.seen[nb] == other {
                        let (a, b) = if side == 0 { (c, nb) } else { (nb, c) };
                        return Some(self.join(a, from, b, to));
                    }
                    self.seen[nb] = own;
                    self.parent[nb] = c as u32;
                    heaps[side].push((Reverse(g + 1 + h(nb, side)), g + 1, nb));
                }
            }
        }
        None
    }

    /// A way around the cells of `way` that have just been blocked: the
    /// blocked stretch is replaced by a detour between the free cells on
    /// either side of it, found within [`DETOUR_BUDGET`] cells. `None` when
    /// there is none that close, which includes every cut; such an obstacle
    /// is then drawn elsewhere, so the bound trades a few long detours for a
    /// generator whose cost does not grow with the map.
    pub(super) fn reroute(&mut self, way: &[usize]) -> Option<Vec<usize>> {
        let first = way.iter().position(|&c| self.raster.on[c])?;
        let last = way.iter().rposition(|&c| self.raster.on[c])?;
        // The ends stay free: start and goal keep a clearance ring wider
        // than a cell's half diagonal.
        let (before, after) = (*way.get(first.checked_sub(1)?)?, *way.get(last + 1)?);
        let detour = self.search(before, after, DETOUR_BUDGET)?;
        let spliced = way[..first - 1].iter().chain(&detour).chain(&way[last + 2..]).copied();
        Some(without_loops(spliced))
    }

    /// A way on the empty raster from the start's cell through the cells of
    /// `via` to the goal's: 4-connected digital lines, no search needed.
    pub(super) fn initial_way(&self, via: &[Point]) -> Vec<usize> {
        let n = self.raster.n as i64;
        let cell = |c: usize| (c as i64 % n, c as i64 / n);
        let mut corners = vec![cell(self.from)];
        corners.extend(via.iter().map(|p| cell(self.raster.cell_of(p))));
        corners.push(cell(self.to));
        let mut walk = vec![self.from];
        for leg in corners.windows(2) {
            let ((i0, j0), (i1, j1)) = (leg[0], leg[1]);
            let (di, dj) = (i1 - i0, j1 - j0);
            let (si, sj) = (di.signum(), dj.signum());
            let (mut i, mut j) = (i0, j0);
            // Step along whichever axis keeps the cell nearer the straight
            // line, measured by the cross product with the leg.
            let off = |i: i64, j: i64| ((i - i0) * dj - (j - j0) * di).abs();
            while (i, j) != (i1, j1) {
                if j == j1 || (i != i1 && off(i + si, j) <= off(i, j + sj)) {
                    i += si;
                } else {
                    j += sj;
                }
                walk.push((j * n + i) as usize);
            }
        }
        without_loops(walk.into_iter())
    }

    /// The way through the meeting cells `a` (start side) and `b` (goal side).
    pub(super) fn join(&self, a: usize, from: usize, b: usize, to: usize) -> Vec<usize> {
        let chain = |mut c: usize, end: usize| {
            let mut v = vec![c];
            while c != end {
                c = self.parent[c] as usize;
                v.push(c);
            }
            v
        };
        let mut way = chain(a, from);
        way.reverse();
        way.extend(chain(b, to));
        way
    }

    /// Start, the centres where the way turns, goal. A straight run of free
    /// cells is a free rectangle, so its inner centres can go.
    pub(super) fn polyline(&self, cells: &[usize], start: &Point, goal: &Point) -> Vec<Point> {
        let mut path = vec![*start];
        for (k, &c) in cells.iter().enumerate() {
            let turns = match (k.checked_sub(1).map(|p| cells[p]), cells.get(k + 1)) {
                (Some(prev), Some(&next)) => c as isize - prev as isize != next as isize - c as isize,
                _ => true,
            };
            if turns {
                path.push(self.raster.centre(c));
            }
        }
        path.push(*goal);
        path
    }
}

/// Cells a detour search may claim before the obstacle that forced it is
/// given up (about an eighth of a family raster).
pub(super) const DETOUR_BUDGET: usize = 4_000;

/// The walk with every loop cut out: where a cell comes back, the cells
/// visited since its first visit are dropped. Splicing a detour into a way
/// can create such loops; without them the way does not grow with every
/// reroute.
pub(super) fn without_loops(walk: impl Iterator<Item = usize>) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    let mut at: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
    for c in walk {
        if let Some(&k) = at.get(&c) {
            for dropped in out.drain(k + 1..) {
                at.remove(&dropped);
            }
        } else {
            at.insert(c, out.len());
            out.push(c);
        }
    }
    out
}
