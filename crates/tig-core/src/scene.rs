//! A validated map prepared for planning: the inflated ellipses and a uniform
//! grid over the bounds that answers "which obstacle does this segment hit
//! first" while touching only the cells the segment crosses, so a query's
//! cost depends on the obstacles near the segment, not on the map's size.
//!
//! A `Scene` is immutable once built; planners, smoothing and the verifier
//! share it by reference (the service shares it across threads by `Arc`).

use crate::geometry::boxes::Aabb;
use crate::geometry::tolerance::CLEAR_DEPTH_REL;
use crate::geometry::{Ellipse, Point, SegmentHit};
use crate::map::{Map, MapError, ObstacleId};

/// The first obstacle a segment enters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index into the scene's obstacles (map order).
    pub obstacle_idx: usize,
    /// Segment parameter in `[0, 1]` where the segment enters it.
    pub t: f64,
}

#[derive(Debug, Clone)]
pub struct Scene {
    map: Map,
    inflated: Vec<Ellipse>,
    /// Bounding boxes of `inflated`, for a cheap reject before the exact test.
    boxes: Vec<Aabb>,
    grid: Grid,
}

/// Compressed rows: cell `c` holds `items[starts[c]..starts[c + 1]]`.
#[derive(Debug, Clone)]
struct Grid {
    origin: Point,
    cell_m: f64,
    nx: usize,
    ny: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Scene {
    /// Validates the map and builds the index.
    ///
    /// ```
    /// use tig_core::map::{Bounds, Map, Obstacle, ObstacleId};
    /// use tig_core::scene::Scene;
    ///
    /// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin.
    /// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
    /// let map = Map {
    ///     name: "one".into(),
    ///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
    ///     safety_margin: 1.0,
    ///     obstacles: vec![obstacle],
    /// };
    /// let scene = Scene::new(map).unwrap();
    /// // The planner sees the obstacle grown by the margin.
    /// assert_eq!(scene.inflated()[0].a, 11.0);
    /// assert!(scene.is_clear(&tig_core::geometry::Point::new(10.0, 10.0), &tig_core::geometry::Point::new(90.0, 10.0)));
    ///
    /// // An invalid map is refused with a reason.
    /// let mut bad = scene.map().clone();
    /// bad.safety_margin = -1.0;
    /// assert!(Scene::new(bad).is_err());
    /// ```
    pub fn new(map: Map) -> Result<Scene, MapError> {
        map.validate()?;
        let inflated = map.inflated_ellipses();
        let grid = Grid::build(&map, &inflated);
        let boxes = inflated.iter().map(Aabb::of_ellipse).collect();
        Ok(Scene { map, inflated, boxes, grid })
    }

    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The obstacles inflated by the safety margin, in map order.
    pub fn inflated(&self) -> &[Ellipse] {
        &self.inflated
    }

    pub fn n_obstacles(&self) -> usize {
        self.inflated.len()
    }

    pub fn obstacle_id(&self, idx: usize) -> &ObstacleId {
        &self.map.obstacles[idx].id
    }

    /// The first inflated obstacle whose open interior the segment enters.
    pub fn first_hit(&self, p: &Point, q: &Point) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.visit(p, q, |idx, t_in, _| {
            if best.is_none_or(|b| t_in < b.t) {
                best = Some(Hit { obstacle_idx: idx, t: t_in });
            }
            best.map(|b| b.t)
        });
        best
    }

    /// Whether the segment stays outside every inflated obstacle.
    pub fn is_clear(&self, p: &Point, q: &Point) -> bool {
        let mut clear = true;
        self.visit(p, q, |_, _, _| {
            clear = false;
            Some(f64::NEG_INFINITY)
        });
        clear
    }

    /// Whether every segment of the polyline is clear.
    pub fn is_polyline_clear(&self, path: &[Point]) -> bool {
        path.windows(2).all(|w| self.is_clear(&w[0], &w[1]))
    }

    /// Every inflated obstacle the segment enters, unordered.
    pub fn all_hits(&self, p: &Point, q: &Point) -> Vec<usize> {
        let mut hits = Vec::new();
        self.visit(p, q, |idx, _, _| {
            hits.push(idx);
            None
        });
        hits
    }

    /// An inflated obstacle whose open interior contains `p`, if any.
    pub fn containing(&self, p: &Point) -> Option<usize> {
        if !self.grid.covers(p) {
            return self.inflated.iter().position(|e| e.contains(p));
        }
        let (ix, iy) = self.grid.cell_of(p);
        self.grid.cell(ix, iy).iter().map(|&i| i as usize).find(|&i| self.inflated[i].contains(p))
    }

    /// The indices of obstacles whose inflated bounding box comes within
    /// `radius` of `p` (a superset of those whose ellipse does).
    pub fn near(&self, p: &Point, radius: f64) -> Vec<usize> {
        let mut out: Vec<usize> = Vec::new();
        let (lo, hi) = (Point::new(p.x - radius, p.y - radius), Point::new(p.x + radius, p.y + radius));
        if !(self.grid.covers(&lo) && self.grid.covers(&hi)) {
            return (0..self.inflated.len()).collect();
        }
        let (x0, y0) = self.grid.cell_of(&lo);
        let (x1, y1) = self.grid.cell_of(&hi);
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                out.extend(self.grid.cell(ix, iy).iter().map(|&i| i as usize));
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Calls `f(idx, t_in, t_out)` for each obstacle the segment enters, in
    /// roughly increasing `t_in`. `f` returns a cut-off: once every cell up to
    /// that parameter has been searched the walk stops (`None` searches all).
    fn visit(&self, p: &Point, q: &Point, mut f: impl FnMut(usize, f64, f64) -> Option<f64>) {
        let mut tested = SeenSet::default();
        let seg_box = Aabb::of_segment(p.x, p.y, q.x, q.y);
        let mut test = |idx: u32, f: &mut dyn FnMut(usize, f64, f64) -> Option<f64>| -> Option<f64> {
            if !tested.insert(idx) {
                return None;
            }
            if !seg_box.may_overlap(&self.boxes[idx as usize]) {
                return None;
            }
            match self.inflated[idx as usize].segment_hit(p, q) {
                SegmentHit::Enters { t_in, t_out } => {
                    let e = &self.inflated[idx as usize];
                    if e.segment_min_implicit(p, q) < 1.0 - CLEAR_DEPTH_REL {
                        f(idx as usize, t_in, t_out)
                    } else {
                        None
                    }
                }
                SegmentHit::Miss => None,
            }
        };
        if !(self.grid.covers(p) && self.grid.covers(q)) {
            // Segments leaving the bounds are rare (planners reject such
            // waypoints); test them against everything rather than clip.
            for idx in 0..self.inflated.len() as u32 {
                if let Some(cut) = test(idx, &mut f) {
                    if cut == f64::NEG_INFINITY {
                        return;
                    }
                }
            }
            return;
        }
        let mut cutoff = f64::INFINITY;
        self.grid.walk(p, q, |ix, iy, t_exit| {
            for &idx in self.grid.cell(ix, iy) {
                if let Some(c) = test(idx, &mut f) {
                    cutoff = cutoff.min(c);
                }
            }
            cutoff > t_exit
        });
    }
}

/// The obstacles one query has already tested. Queries see a handful, so a
/// fixed array scanned linearly beats hashing and never allocates; a spill
/// vector takes over on crowded maps.
#[derive(Default)]
struct SeenSet {
    inline: [u32; 32],
    len: usize,
    spill: Vec<u32>,
}

impl SeenSet {
    /// Inserts `idx`; false when it was already there.
    fn insert(&mut self, idx: u32) -> bool {
        if self.inline[..self.len].contains(&idx) || self.spill.contains(&idx) {
            return false;
        }
        if self.len < self.inline.len() {
            self.inline[self.len] = idx;
            self.len += 1;
        } else {
            self.spill.push(idx);
        }
        true
    }
}

/// A square `size` x `size` scene with `margin` and obstacles given as
/// `(x, y, a, b, theta)` with ids 0..n: the fixture the unit tests share.
#[cfg(test)]
pub(crate) fn test_scene(size: f64, margin: f64, obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
    test_scene_in([0.0, 0.0, size, size], margin, obstacles)
}

/// [`test_scene`] with any bounds `[xmin, ymin, xmax, ymax]`.
#[cfg(test)]
pub(crate) fn test_scene_in(bounds: [f64; 4], margin: f64, obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
    use crate::map::{Bounds, Obstacle};
    let obstacles = obstacles
        .iter()
        .enumerate()
        .map(|(i, &(x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
        .collect();
    Scene::new(Map { name: "test".into(), bounds: Bounds::from(bounds), safety_margin: margin, obstacles })
        .expect("a valid test scene")
}

impl Grid {
    fn build(map: &Map, inflated: &[Ellipse]) -> Grid {
        let b = map.bounds;
        let n = inflated.len().max(1);
        // About two cells per obstacle keeps cells near obstacle size on the
        // paper's maps and bounds memory on huge ones.
        let target_cells = (2 * n).clamp(1, 1 << 20) as f64;
        let cell_m = ((b.width() * b.height()) / target_cells).sqrt().max(f64::MIN_POSITIVE);
        let nx = ((b.width() / cell_m).ceil() as usize).clamp(1, 4096);
        let ny = ((b.height() / cell_m).ceil() as usize).clamp(1, 4096);
        let cell_m = (b.width() / nx as f64).max(b.height() / ny as f64);
        let mut grid =
            Grid { origin: b.min, cell_m, nx, ny, starts: vec![0; nx * ny + 1], items: Vec::new() };
        let ranges: Vec<_> = inflated
            .iter()
            .map(|e| {
                let (lo, hi) = e.bounding_box();
                (grid.cell_of(&lo), grid.cell_of(&hi))
            })
            .collect();
        for ((x0, y0), (x1, y1)) in &ranges {
            for iy in *y0..=*y1 {
                for ix in *x0..=*x1 {
                    grid.starts[iy * nx + ix + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        grid.items = vec![0; grid.starts[nx * ny] as usize];
        for (idx, ((x0, y0), (x1, y1))) in ranges.iter().enumerate() {
            for iy in *y0..=*y1 {
                for ix in *x0..=*x1 {
                    let c = iy * nx + ix;
                    grid.items[fill[c] as usize] = idx as u32;
                    fill[c] += 1;
                }
            }
        }
        grid
    }

    fn covers(&self, p: &Point) -> bool {
        let max_x = self.origin.x + self.cell_m * self.nx as f64;
        let max_y = self.origin.y + self.cell_m * self.ny as f64;
        p.x >= self.origin.x && p.y >= self.origin.y && p.x <= max_x && p.y <= max_y
    }

    /// The cell of `p`, clamped into the grid.
    fn cell_of(&self, p: &Point) -> (usize, usize) {
        let fx = ((p.x - self.origin.x) / self.cell_m).floor();
        let fy = ((p.y - self.origin.y) / self.cell_m).floor();
        let ix = if fx.is_nan() { 0.0 } else { fx.clamp(0.0, (self.nx - 1) as f64) };
        let iy = if fy.is_nan() { 0.0 } else { fy.clamp(0.0, (self.ny - 1) as f64) };
        (ix as usize, iy as usize)
    }

    fn cell(&self, ix: usize, iy: usize) -> &[u32] {
        let c = iy * self.nx + ix;
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }

    /// Visits the cells the segment crosses in order (Amanatides-Woo), with
    /// the segment parameter where it leaves each; stops when `f` says so.
    fn walk(&self, p: &Point, q: &Point, mut f: impl FnMut(usize, usize, f64) -> bool) {
        let (mut ix, mut iy) = self.cell_of(p);
        let (qx, qy) = self.cell_of(q);
        let d = q - p;
        let step_x: isize = if d.x > 0.0 { 1 } else { -1 };
        let step_y: isize = if d.y > 0.0 { 1 } else { -1 };
        let next_boundary = |i: usize, step: isize, o: f64| -> f64 {
            let k = if step > 0 { i + 1 } else { i };
            o + k as f64 * self.cell_m
        };
        let mut t_max_x =
            if d.x != 0.0 { (next_boundary(ix, step_x, self.origin.x) - p.x) / d.x } else { f64::INFINITY };
        let mut t_max_y =
            if d.y != 0.0 { (next_boundary(iy, step_y, self.origin.y) - p.y) / d.y } else { f64::INFINITY };
        let t_delta_x = if d.x != 0.0 { self.cell_m / d.x.abs() } else { f64::INFINITY };
        let t_delta_y = if d.y != 0.0 { self.cell_m / d.y.abs() } else { f64::INFINITY };
        // Rounding can make the walk miss the final cell by one step; the
        // bound on steps and the explicit end check keep it finite and whole.
        let max_steps = self.nx + self.ny + 2;
        for _ in 0..max_steps {
            let at_end = ix == qx && iy == qy;
            let t_exit = if at_end { 1.0 } else { t_max_x.min(t_max_y).min(1.0) };
            if !f(ix, iy, t_exit) || at_end {
                return;
            }
            if t_max_x < t_max_y {
                let next = ix as isize + step_x;
                if next < 0 || next >= self.nx as isize {
                    break;
                }
                ix = next as usize;
                t_max_x += t_delta_x;
            } else {
                let next = iy as isize + step_y;
                if next < 0 || next >= self.ny as isize {
                    break;
                }
                iy = next as usize;
                t_max_y += t_delta_y;
            }
        }
        // The walk drifted off the segment's cells: finish the end cell so
        // that no obstacle near `q` is skipped.
        f(qx, qy, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Obstacle};
    use proptest::prelude::*;

    fn scene(obstacles: Vec<(f64, f64, f64, f64, f64)>) -> Scene {
        let obstacles = obstacles
            .into_iter()
            .enumerate()
            .map(|(i, (x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
            .collect();
        let map = Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 1000.0, 1000.0]),
            safety_margin: 1.0,
            obstacles,
        };
        Scene::new(map).unwrap()
    }

    #[test]
    fn first_hit_picks_the_nearer_obstacle() {
        let s = scene(vec![(600.0, 500.0, 20.0, 20.0, 0.0), (300.0, 500.0, 20.0, 20.0, 0.0)]);
        let hit = s.first_hit(&Point::new(10.0, 500.0), &Point::new(990.0, 500.0)).unwrap();
        assert_eq!(hit.obstacle_idx, 1);
        assert!((hit.t - (300.0 - 21.0 - 10.0) / 980.0).abs() < 1e-12);
        assert!(s.is_clear(&Point::new(10.0, 10.0), &Point::new(990.0, 10.0)));
        assert_eq!(s.containing(&Point::new(600.0, 510.0)), Some(0));
    }

    fn brute_first_hit(s: &Scene, p: &Point, q: &Point) -> Option<(usize, f64)> {
        s.inflated()
            .iter()
            .enumerate()
            .filter_map(|(i, e)| match e.segment_hit(p, q) {
                SegmentHit::Enters { t_in, .. } if e.segment_min_implicit(p, q) < 1.0 - CLEAR_DEPTH_REL => {
                    Some((i, t_in))
                }
                SegmentHit::Enters { .. } => None,
                SegmentHit::Miss => None,
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    proptest! {
        #[test]
        fn grid_agrees_with_brute_force(
            obstacles in prop::collection::vec((0.0..1000.0f64, 0.0..1000.0f64, 0.5..80.0f64, 0.5..80.0f64, -3.2..3.2f64), 1..60),
            segs in prop::collection::vec((0.0..1000.0f64, 0.0..1000.0f64, 0.0..1000.0f64, 0.0..1000.0f64), 20),
        ) {
            let s = scene(obstacles);
            for (x0, y0, x1, y1) in segs {
                let (p, q) = (Point::new(x0, y0), Point::new(x1, y1));
                let grid = s.first_hit(&p, &q).map(|h| (h.obstacle_idx, h.t));
                let brute = brute_first_hit(&s, &p, &q);
                prop_assert_eq!(grid.map(|g| g.1), brute.map(|b| b.1));
                prop_assert_eq!(s.is_clear(&p, &q), brute.is_none());
                let mut all = s.all_hits(&p, &q);
                all.sort_unstable();
                let mut want: Vec<usize> = s.inflated().iter().enumerate().filter(|(_, e)| e.segment_enters(&p, &q) && e.segment_min_implicit(&p, &q) < 1.0 - CLEAR_DEPTH_REL).map(|(i, _)| i).collect();
                want.sort_unstable();
                prop_assert_eq!(all, want);
            }
        }
    }
}
