//! A validated map prepared for planning: the shapes the planners avoid and
//! a uniform grid over the bounds that answers "which shape does this
//! segment hit first" while touching only the cells the segment crosses, so
//! a query's cost depends on the shapes near the segment, not on the map's
//! size.
//!
//! **Shapes and obstacles.** Under [`Clearance::Eq1`] each obstacle has one
//! shape, its Eq. 1 ellipse. Under [`Clearance::Offset`] an elongated
//! obstacle has several ([`crate::geometry::offset::cover`]), which overlap.
//! The planners, the smoothing, the tangent graph and the connectivity grid
//! work on shapes (indices into [`Scene::shapes`]; the geometry index and
//! grid below say "obstacle" for "shape"); everything a user reads names
//! obstacles (indices into the map's obstacles, [`Scene::obstacle_id`]):
//! [`Scene::shape_obstacle`] maps one to the other, and the queries that
//! answer in obstacles ([`Scene::containing_obstacle`],
//! [`Scene::obstacles_hit`], [`Hit::obstacle_idx`]) name each at most once.
//! The shapes of one obstacle are consecutive.
//!
//! Memory is linear in the obstacle count. The grid has about two cells per
//! obstacle (at most `2 n + 8,200` cells, 4 bytes each), and an obstacle is
//! registered in at most [`MAX_CELLS_PER_OBSTACLE`] cells (4 bytes each);
//! one whose box spans more cells goes to a short list of large obstacles
//! instead (20 bytes each), which queries check by cell range. So the index
//! of `n` obstacles takes at most about `4 (2 n + 8,200) + 64 n + 20 n` bytes
//! ([`Scene::index_entries`] counts the registrations), whatever their sizes:
//! obstacles that each cover the whole map no longer stamp every cell.
//! Queries see the obstacles in the same order either way (cell by cell
//! along the segment, by index within a cell), so answers do not depend on
//! which obstacles are large.
//!
//! A `Scene` is immutable once built; planners, smoothing and the verifier
//! share it by reference (the service shares it across threads by `Arc`).

use crate::geometry::boxes::Aabb;
use crate::geometry::offset::cover;
use crate::geometry::tolerance::{CLEAR_DEPTH_REL, TANGENT_GROWTH};
use crate::geometry::{Ellipse, Point, SegmentHit, Vector};
use crate::map::{Clearance, Map, MapError, ObstacleId};
use std::borrow::Cow;
use std::collections::HashSet;

/// The first shape a segment enters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index into [`Scene::shapes`].
    pub shape_idx: usize,
    /// The obstacle the shape belongs to (map order).
    pub obstacle_idx: usize,
    /// Segment parameter in `[0, 1]` where the segment enters it.
    pub t: f64,
}

#[derive(Debug, Clone)]
pub struct Scene {
    map: Map,
    /// The distance every path keeps from each real obstacle under
    /// [`Clearance::Offset`]: the margin, or less beside an endpoint that
    /// is itself closer ([`Scene::for_query`]).
    required: Vec<f64>,
    /// What the planners avoid: the Eq. 1 ellipses, or under the offset
    /// model the covers of the offset regions ([`cover`]), each obstacle's
    /// consecutive.
    shapes: Vec<Ellipse>,
    /// The obstacle of each shape.
    owner: Vec<u32>,
    /// Obstacle `i` has shapes `first_shape[i]..first_shape[i + 1]`.
    first_shape: Vec<u32>,
    /// Obstacles whose offset cover did not fit within the overshoot and
    /// have the single cover instead ([`crate::geometry::offset::Cover::fitted`]).
    unfitted: usize,
    /// Bounding boxes of `shapes`, for a cheap reject before the exact test.
    boxes: Vec<Aabb>,
    /// Per obstacle, the box of its shapes in its own frame, for obstacles
    /// of more than one shape (`None` for the others; empty when every
    /// obstacle has one shape, as under [`Clearance::Eq1`]).
    cover_boxes: Vec<Option<CoverBox>>,
    grid: Grid,
}

/// An obstacle's cover seen in the obstacle's own frame (centre and axes of
/// its real ellipse): the box of all its shapes there, and the box of each.
/// A thin rotated wall's world-axis boxes are mostly empty, so a segment
/// passing or crossing a wall meets the world boxes of tens of its shapes;
/// it misses the cover's box unless it comes within about `r + tau` of the
/// wall, and in this frame the shapes along the wall have tight boxes, so a
/// segment crossing the wall reaches the exact test of only the few shapes
/// where it crosses. Every box is grown by 1e-9 of the cover's size and of
/// its distance from the origin, far above the rounding of the extents and
/// of the change of frame, so no shape reaches out of its box.
#[derive(Debug, Clone)]
struct CoverBox {
    frame: Ellipse,
    /// The obstacle's first shape (index into the scene's shapes).
    first: usize,
    all: LocalBox,
    /// The box of shape `first + k`.
    shapes: Vec<LocalBox>,
}

/// `(lo, hi)` corners of an axis-aligned box in a cover's frame.
type LocalBox = (Vector, Vector);

impl CoverBox {
    fn of(frame: Ellipse, first: usize, shapes: &[Ellipse]) -> CoverBox {
        let mut boxes: Vec<LocalBox> = shapes
            .iter()
            .map(|e| {
                let c = frame.world_to_local(&e.center);
                let (sin, cos) = (e.theta_rad - frame.theta_rad).sin_cos();
                let hx = ((e.a * cos).powi(2) + (e.b * sin).powi(2)).sqrt();
                let hy = ((e.a * sin).powi(2) + (e.b * cos).powi(2)).sqrt();
                (Vector::new(c.x - hx, c.y - hy), Vector::new(c.x + hx, c.y + hy))
            })
            .collect();
        let mut all =
            (Vector::new(f64::INFINITY, f64::INFINITY), Vector::new(f64::NEG_INFINITY, f64::NEG_INFINITY));
        for (lo, hi) in &boxes {
            all = (all.0.inf(lo), all.1.sup(hi));
        }
        let pad = 1e-9 * ((all.1 - all.0).amax() + frame.center.x.abs().max(frame.center.y.abs()));
        let pad = Vector::new(pad, pad);
        for b in boxes.iter_mut().chain(std::iter::once(&mut all)) {
            *b = (b.0 - pad, b.1 + pad);
        }
        CoverBox { frame, first, all, shapes: boxes }
    }

    /// The segment `p`-`q` in the cover's frame, and whether it meets the
    /// box of all the shapes.
    fn local(&self, p: &Point, q: &Point) -> (Vector, Vector, bool) {
        let (p, q) = (self.frame.world_to_local(p), self.frame.world_to_local(q));
        (p, q, segment_meets_box(&p, &q, &self.all))
    }

    /// Whether the segment `p`-`q`, in the cover's frame, meets the box of
    /// shape `shape` (an index into the scene's shapes).
    fn meets_shape(&self, p: &Vector, q: &Vector, shape: usize) -> bool {
        segment_meets_box(p, q, &self.shapes[shape - self.first])
    }
}

/// Whether the segment `p`-`q` meets the box (slab clipping), widened by
/// 1e-12 of the ends' coordinates, which bounds the rounding of the clip
/// however far the ends are.
fn segment_meets_box(p: &Vector, q: &Vector, (lo, hi): &LocalBox) -> bool {
    let d = q - p;
    let slack = 1e-12 * (p.amax() + q.amax());
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pc, dc, lo, hi) in [(p.x, d.x, lo.x - slack, hi.x + slack), (p.y, d.y, lo.y - slack, hi.y + slack)] {
        if dc == 0.0 {
            if pc < lo || pc > hi {
                return false;
            }
            continue;
        }
        let (a, b) = ((lo - pc) / dc, (hi - pc) / dc);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// Cells an obstacle is registered in at most; an obstacle whose box spans
/// more goes to the grid's list of large obstacles. 16 keeps the index at
/// 64 bytes per obstacle at worst, while on the paper's maps (about two
/// cells per obstacle) only an obstacle some four times wider than the
/// typical spacing is large.
pub const MAX_CELLS_PER_OBSTACLE: usize = 16;

/// Compressed rows: cell `c` holds `items[starts[c]..starts[c + 1]]`, in
/// increasing index; obstacles spanning more than
/// [`MAX_CELLS_PER_OBSTACLE`] cells are in `large` instead, in increasing
/// index, each with its cell range.
#[derive(Debug, Clone)]
struct Grid {
    origin: Point,
    cell_m: f64,
    nx: usize,
    ny: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
    large: Vec<Large>,
}

/// A large obstacle and the cells its box spans, `x0..=x1` by `y0..=y1`.
#[derive(Debug, Clone, Copy)]
struct Large {
    idx: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

impl Large {
    fn covers(&self, ix: usize, iy: usize) -> bool {
        (self.x0 as usize..=self.x1 as usize).contains(&ix)
            && (self.y0 as usize..=self.y1 as usize).contains(&iy)
    }

    /// Whether its range meets the cells `x0..=x1` by `y0..=y1`.
    fn meets(&self, (x0, y0): (usize, usize), (x1, y1): (usize, usize)) -> bool {
        self.x0 as usize <= x1 && x0 <= self.x1 as usize && self.y0 as usize <= y1 && y0 <= self.y1 as usize
    }
}

impl Scene {
    /// Validates the map and builds the index.
    ///
    /// ```
    /// use tig_core::map::{Bounds, Clearance, Map, Obstacle, ObstacleId};
    /// use tig_core::scene::Scene;
    ///
    /// // One 10 x 5 m obstacle in the middle of a 100 m square, 1 m margin.
    /// let obstacle = Obstacle { id: ObstacleId::Int(0), x: 50.0, y: 50.0, a: 10.0, b: 5.0, theta: 0.0 };
    /// let map = Map {
    ///     name: "one".into(),
    ///     bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
    ///     safety_margin: 1.0,
    ///     clearance: Clearance::Eq1,
    ///     obstacles: vec![obstacle],
    /// };
    /// let scene = Scene::new(map).unwrap();
    /// // The planner sees the obstacle grown by the margin.
    /// assert_eq!(scene.shapes()[0].a, 11.0);
    /// assert!(scene.is_clear(&tig_core::geometry::Point::new(10.0, 10.0), &tig_core::geometry::Point::new(90.0, 10.0)));
    ///
    /// // An invalid map is refused with a reason.
    /// let mut bad = scene.map().clone();
    /// bad.safety_margin = -1.0;
    /// assert!(Scene::new(bad).is_err());
    /// ```
    pub fn new(map: Map) -> Result<Scene, MapError> {
        map.validate()?;
        let required = vec![map.safety_margin; map.obstacles.len()];
        Ok(Scene::build(map, required))
    }

    fn build(map: Map, required: Vec<f64>) -> Scene {
        let (mut shapes, mut owner, mut first_shape, mut unfitted) = (Vec::new(), Vec::new(), vec![0u32], 0);
        match map.clearance {
            Clearance::Eq1 => {
                shapes = map.inflated_ellipses();
                owner = (0..shapes.len() as u32).collect();
                first_shape.extend(1..=shapes.len() as u32);
            }
            Clearance::Offset => {
                for (i, (o, &r)) in map.obstacles.iter().zip(&required).enumerate() {
                    let c = cover(&o.ellipse(), r);
                    unfitted += usize::from(!c.fitted);
                    owner.extend(std::iter::repeat_n(i as u32, c.shapes.len()));
                    shapes.extend(c.shapes);
                    first_shape.push(shapes.len() as u32);
                }
            }
        }
        let grid = Grid::build(&map, &shapes, MAX_CELLS_PER_OBSTACLE);
        let boxes = shapes.iter().map(Aabb::of_ellipse).collect();
        let cover_boxes = if shapes.len() > map.obstacles.len() {
            let of = |(o, w): (&crate::map::Obstacle, &[u32])| {
                let own = &shapes[w[0] as usize..w[1] as usize];
                (own.len() > 1).then(|| CoverBox::of(o.ellipse(), w[0] as usize, own))
            };
            map.obstacles.iter().zip(first_shape.windows(2)).map(|(o, w)| of((o, w))).collect()
        } else {
            Vec::new()
        };
        Scene { map, required, shapes, owner, first_shape, unfitted, boxes, cover_boxes, grid }
    }

    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The clearance model the scene plans and verifies under.
    pub fn clearance(&self) -> Clearance {
        self.map.clearance
    }

    /// The distance a path must keep from real obstacle `idx` under
    /// [`Clearance::Offset`]: the safety margin, unless an endpoint of the
    /// query this scene was made for is closer ([`Scene::for_query`]).
    pub fn required_clearance(&self, idx: usize) -> f64 {
        self.required[idx]
    }

    /// The shapes the planners avoid, obstacle by obstacle in map order:
    /// the obstacles inflated by Eq. 1 (one each), or under
    /// [`Clearance::Offset`] the cover of each one's offset region at its
    /// required clearance (one or more each).
    pub fn shapes(&self) -> &[Ellipse] {
        &self.shapes
    }

    pub fn n_shapes(&self) -> usize {
        self.shapes.len()
    }

    /// The obstacle (index in map order) shape `shape` belongs to.
    pub fn shape_obstacle(&self, shape: usize) -> usize {
        self.owner[shape] as usize
    }

    /// The id of the obstacle shape `shape` belongs to.
    pub fn shape_id(&self, shape: usize) -> &ObstacleId {
        self.obstacle_id(self.shape_obstacle(shape))
    }

    /// The shapes of obstacle `obstacle`.
    pub fn obstacle_shapes(&self, obstacle: usize) -> &[Ellipse] {
        &self.shapes[self.obstacle_shape_range(obstacle)]
    }

    /// The indices into [`Scene::shapes`] of obstacle `obstacle`'s shapes
    /// (consecutive).
    pub fn obstacle_shape_range(&self, obstacle: usize) -> std::ops::Range<usize> {
        self.first_shape[obstacle] as usize..self.first_shape[obstacle + 1] as usize
    }

    /// Obstacles whose offset cover did not fit within the overshoot
    /// ([`crate::geometry::offset::overshoot_m`]) and are planned around
    /// the single cover instead, which may close corridors beside them.
    pub fn unfitted_obstacles(&self) -> usize {
        self.unfitted
    }

    /// The scene a query from `start` to `goal` plans on, and a warning per
    /// endpoint and obstacle whose clearance it had to lower. Under
    /// [`Clearance::Offset`] an endpoint closer than the margin to a real
    /// obstacle (legal: it is outside the Eq. 1 ellipse), or inside the
    /// cover the planners avoid for it (the cover is larger than the offset
    /// region beside elongated obstacles), lowers that obstacle's required
    /// clearance to the largest one whose cover leaves the endpoint outside
    /// (at most the endpoint's own distance), so the path leaves outward
    /// instead of failing; every other obstacle keeps the margin. Without
    /// such an endpoint the scene is this one.
    pub fn for_query(&self, start: &Point, goal: &Point) -> (Cow<'_, Scene>, Vec<EndpointWarning>) {
        if self.map.clearance != Clearance::Offset || self.map.safety_margin <= 0.0 {
            return (Cow::Borrowed(self), Vec::new());
        }
        let mut lowered = Vec::new();
        for (which, p) in [("start", start), ("goal", goal)] {
            for idx in self.near_obstacles(p, 0.0) {
                let real = self.map.obstacles[idx].ellipse();
                let distance_m = real.signed_distance(p);
                // This endpoint's own need, whatever the other one lowered.
                let kept_m = clearance_leaving(&real, p, distance_m.max(0.0).min(self.required[idx]));
                if kept_m < self.required[idx] {
                    lowered.push((which, idx, distance_m, kept_m));
                }
            }
        }
        if lowered.is_empty() {
            // The common case: no copy of the per-obstacle clearances.
            return (Cow::Borrowed(self), Vec::new());
        }
        let mut required = self.required.clone();
        for &(_, idx, _, kept_m) in &lowered {
            required[idx] = required[idx].min(kept_m);
        }
        let warnings = lowered
            .into_iter()
            .map(|(which, idx, distance_m, _)| EndpointWarning {
                which,
                obstacle: self.map.obstacles[idx].id.clone(),
                distance_m,
                kept_m: required[idx],
            })
            .collect();
        (Cow::Owned(Scene::build(self.map.clone(), required)), warnings)
    }

    /// [`Scene::for_query`] keeping this scene when nothing is lowered.
    pub fn into_query(self, start: &Point, goal: &Point) -> (Scene, Vec<EndpointWarning>) {
        let (query, warnings) = self.for_query(start, goal);
        let lowered = match query {
            Cow::Owned(scene) => Some(scene),
            Cow::Borrowed(_) => None,
        };
        (lowered.unwrap_or(self), warnings)
    }

    pub fn n_obstacles(&self) -> usize {
        self.map.obstacles.len()
    }

    pub fn obstacle_id(&self, idx: usize) -> &ObstacleId {
        &self.map.obstacles[idx].id
    }

    /// Shape registrations the index holds: cell entries plus large
    /// shapes, at most [`MAX_CELLS_PER_OBSTACLE`] per shape.
    pub fn index_entries(&self) -> usize {
        self.grid.items.len() + self.grid.large.len()
    }

    /// Cells of the index grid: about two per obstacle, at most
    /// `2 n + 8,200`.
    pub fn index_cells(&self) -> usize {
        self.grid.nx * self.grid.ny
    }

    /// The first shape whose open interior the segment enters.
    pub fn first_hit(&self, p: &Point, q: &Point) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.visit(p, q, |idx, t_in, _| {
            if best.is_none_or(|b| t_in < b.t) {
                best = Some(Hit { shape_idx: idx, obstacle_idx: self.shape_obstacle(idx), t: t_in });
            }
            best.map(|b| b.t)
        });
        best
    }

    /// Whether the segment stays outside every shape.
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

    /// Every obstacle one of whose shapes the segment enters, each once,
    /// in map order.
    pub fn obstacles_hit(&self, p: &Point, q: &Point) -> Vec<usize> {
        let mut hits = Vec::new();
        self.visit(p, q, |idx, _, _| {
            hits.push(self.shape_obstacle(idx));
            None
        });
        hits.sort_unstable();
        hits.dedup();
        hits
    }

    /// A shape whose open interior contains `p`, if any.
    pub fn containing_shape(&self, p: &Point) -> Option<usize> {
        if !self.grid.covers(p) {
            return self.shapes.iter().position(|e| e.contains(p));
        }
        let (ix, iy) = self.grid.cell_of(p);
        let mut large: Vec<Large> = self.grid.large_meeting((ix, iy), (ix, iy)).collect();
        self.grid.cell_merged(ix, iy, &mut large).map(|i| i as usize).find(|&i| self.shapes[i].contains(p))
    }

    /// The obstacle one of whose shapes contains `p` in its open interior.
    pub fn containing_obstacle(&self, p: &Point) -> Option<usize> {
        self.containing_shape(p).map(|s| self.shape_obstacle(s))
    }

    /// The obstacles with a shape whose bounding box comes within `radius`
    /// of `p`, each once, in map order.
    pub fn near_obstacles(&self, p: &Point, radius: f64) -> Vec<usize> {
        let mut out: Vec<usize> =
            self.near_shapes(p, radius).into_iter().map(|s| self.shape_obstacle(s)).collect();
        out.dedup();
        out
    }

    /// The indices of shapes whose bounding box comes within `radius` of
    /// `p` (a superset of those whose ellipse does), increasing.
    pub fn near_shapes(&self, p: &Point, radius: f64) -> Vec<usize> {
        let mut out: Vec<usize> = Vec::new();
        let (lo, hi) = (Point::new(p.x - radius, p.y - radius), Point::new(p.x + radius, p.y + radius));
        if !(self.grid.covers(&lo) && self.grid.covers(&hi)) {
            return (0..self.shapes.len()).collect();
        }
        let (x0, y0) = self.grid.cell_of(&lo);
        let (x1, y1) = self.grid.cell_of(&hi);
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                out.extend(self.grid.cell(ix, iy).iter().map(|&i| i as usize));
            }
        }
        out.extend(self.grid.large_meeting((x0, y0), (x1, y1)).map(|l| l.idx as usize));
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
        // The last multi-shape obstacle whose cover box was tested, the
        // segment in its frame and whether it meets the box: one
        // obstacle's shapes are consecutive, so they come one after another
        // within a cell.
        let mut last_cover: Option<(u32, Vector, Vector, bool)> = None;
        let mut test = |idx: u32, f: &mut dyn FnMut(usize, f64, f64) -> Option<f64>| -> Option<f64> {
            if !self.cover_boxes.is_empty() {
                let owner = self.owner[idx as usize];
                if let Some(cover) = &self.cover_boxes[owner as usize] {
                    let (lp, lq, meets) = match last_cover {
                        Some((o, lp, lq, meets)) if o == owner => (lp, lq, meets),
                        _ => cover.local(p, q),
                    };
                    last_cover = Some((owner, lp, lq, meets));
                    if !(meets && cover.meets_shape(&lp, &lq, idx as usize)) {
                        return None;
                    }
                }
            }
            if !tested.insert(idx) {
                return None;
            }
            if !seg_box.may_overlap(&self.boxes[idx as usize]) {
                return None;
            }
            match self.shapes[idx as usize].segment_hit(p, q) {
                SegmentHit::Enters { t_in, t_out } => {
                    let e = &self.shapes[idx as usize];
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
            for idx in 0..self.shapes.len() as u32 {
                if let Some(cut) = test(idx, &mut f) {
                    if cut == f64::NEG_INFINITY {
                        return;
                    }
                }
            }
            return;
        }
        let mut cutoff = f64::INFINITY;
        // The large obstacles whose cells meet the segment's box: no other
        // can pass the box test. Each leaves the list when first tested.
        // Most maps have none, and queries are the planners' inner loop:
        // then neither the box's cells nor the merge are computed (they
        // cost S-TIG about a fifth of its instructions on the paper's maps).
        let mut large: Vec<Large> = if self.grid.large.is_empty() {
            Vec::new()
        } else {
            let (lo, hi) =
                (Point::new(seg_box.min_x, seg_box.min_y), Point::new(seg_box.max_x, seg_box.max_y));
            self.grid.large_meeting(self.grid.cell_of(&lo), self.grid.cell_of(&hi)).collect()
        };
        self.grid.walk(p, q, |ix, iy, t_exit| {
            let mut scan = |idx| {
                if let Some(c) = test(idx, &mut f) {
                    cutoff = cutoff.min(c);
                }
            };
            if large.is_empty() {
                self.grid.cell(ix, iy).iter().copied().for_each(&mut scan);
            } else {
                self.grid.cell_merged(ix, iy, &mut large).for_each(&mut scan);
            }
            cutoff > t_exit
        });
    }
}

/// The obstacles one query has already tested. Queries see a handful, so a
/// fixed array scanned linearly beats hashing and never allocates; a hash
/// set takes over on crowded maps, so a query that meets thousands of
/// obstacles stays linear in them.
#[derive(Default)]
struct SeenSet {
    inline: [u32; 32],
    len: usize,
    /// Made on the first spill: a `HashSet` seeds its hasher when it is
    /// made, which costs every query more than the scan saves.
    spill: Option<HashSet<u32>>,
}

impl SeenSet {
    /// Inserts `idx`; false when it was already there.
    fn insert(&mut self, idx: u32) -> bool {
        if self.inline[..self.len].contains(&idx) {
            return false;
        }
        if self.len < self.inline.len() {
            self.inline[self.len] = idx;
            self.len += 1;
            true
        } else {
            self.spill.get_or_insert_with(HashSet::new).insert(idx)
        }
    }
}

/// A cell's obstacles merged with the large ones covering it, in increasing
/// index: the order the cell would list them in had the large ones been
/// registered there. The large ones it yields leave `large`.
struct CellMerge<'a> {
    small: std::iter::Peekable<std::iter::Copied<std::slice::Iter<'a, u32>>>,
    /// The large obstacles covering the cell, in decreasing index (popped
    /// from the back).
    covering: Vec<u32>,
}

impl Iterator for CellMerge<'_> {
    type Item = u32;

    fn next(&mut self) -> Option<u32> {
        match (self.small.peek(), self.covering.last()) {
            (Some(&s), Some(&l)) if l < s => self.covering.pop(),
            (Some(_), _) => self.small.next(),
            (None, _) => self.covering.pop(),
        }
    }
}

/// A start or goal too close to a real obstacle for the path to keep the
/// safety margin from it (closer than the margin, or inside the planners'
/// cover of the obstacle): the path leaves it outward, keeping `kept_m`
/// from that obstacle instead of the margin.
#[derive(Debug, Clone, PartialEq)]
pub struct EndpointWarning {
    /// `"start"` or `"goal"`.
    pub which: &'static str,
    pub obstacle: ObstacleId,
    /// The endpoint's distance to the real obstacle, metres.
    pub distance_m: f64,
    /// The clearance the path keeps from that obstacle, metres (at most
    /// `distance_m`).
    pub kept_m: f64,
}

impl std::fmt::Display for EndpointWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} is {:.3} m from obstacle {}, too close to keep the safety margin: the path keeps at least {:.3} m from it",
            self.which, self.distance_m, self.obstacle, self.kept_m
        )
    }
}

/// The largest clearance at most `upper` whose offset cover leaves `p`
/// outside, beyond the band the planners grow tangents by (a point in the
/// band has no usable tangents): the path can then start at `p`. Covers
/// grow with the clearance (about: each shape lies between the offset
/// regions at `c` and `c + tau`), so bisection finds one such clearance,
/// which is all the path needs; at 0 the cover is the obstacle itself,
/// which `p` is outside.
fn clearance_leaving(real: &Ellipse, p: &Point, upper: f64) -> f64 {
    let holds = |c: f64| cover(real, c).shapes.iter().any(|s| s.grown(4.0 * TANGENT_GROWTH).contains(p));
    if !holds(upper) {
        return upper;
    }
    let (mut lo, mut hi) = (0.0, upper);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if holds(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
        // A thousandth of the clearance: each step builds a cover, which
        // for a long wall is dozens of fitted shapes.
        if hi - lo <= 1e-3 * upper {
            break;
        }
    }
    lo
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
    use crate::map::{Bounds, Clearance, Obstacle};
    let obstacles = obstacles
        .iter()
        .enumerate()
        .map(|(i, &(x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
        .collect();
    Scene::new(Map {
        name: "test".into(),
        bounds: Bounds::from(bounds),
        safety_margin: margin,
        clearance: Clearance::Eq1,
        obstacles,
    })
    .expect("a valid test scene")
}

impl Grid {
    /// The grid, with obstacles spanning more than `max_cells` cells large.
    fn build(map: &Map, inflated: &[Ellipse], max_cells: usize) -> Grid {
        let b = map.bounds;
        let n = inflated.len().max(1);
        // About two cells per obstacle keeps cells near obstacle size on the
        // paper's maps and bounds memory on huge ones.
        let target_cells = (2 * n).clamp(1, 1 << 20) as f64;
        let cell_m = ((b.width() * b.height()) / target_cells).sqrt().max(f64::MIN_POSITIVE);
        let nx = ((b.width() / cell_m).ceil() as usize).clamp(1, 4096);
        let ny = ((b.height() / cell_m).ceil() as usize).clamp(1, 4096);
        let cell_m = (b.width() / nx as f64).max(b.height() / ny as f64);
        let mut grid = Grid {
            origin: b.min,
            cell_m,
            nx,
            ny,
            starts: vec![0; nx * ny + 1],
            items: Vec::new(),
            large: Vec::new(),
        };
        let mut small = Vec::with_capacity(inflated.len());
        for (idx, e) in inflated.iter().enumerate() {
            let (lo, hi) = e.bounding_box();
            let ((x0, y0), (x1, y1)) = (grid.cell_of(&lo), grid.cell_of(&hi));
            if (x1 - x0 + 1).saturating_mul(y1 - y0 + 1) > max_cells {
                let c = |v: usize| v as u32;
                grid.large.push(Large { idx: idx as u32, x0: c(x0), y0: c(y0), x1: c(x1), y1: c(y1) });
            } else {
                small.push((idx as u32, (x0, y0), (x1, y1)));
            }
        }
        for (_, (x0, y0), (x1, y1)) in &small {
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
        for (idx, (x0, y0), (x1, y1)) in &small {
            for iy in *y0..=*y1 {
                for ix in *x0..=*x1 {
                    let c = iy * nx + ix;
                    grid.items[fill[c] as usize] = *idx;
                    fill[c] += 1;
                }
            }
        }
        grid
    }

    /// The large obstacles whose cell ranges meet the cells `lo..=hi`, in
    /// increasing index.
    fn large_meeting(&self, lo: (usize, usize), hi: (usize, usize)) -> impl Iterator<Item = Large> + '_ {
        self.large.iter().copied().filter(move |l| l.meets(lo, hi))
    }

    /// The obstacles of cell `(ix, iy)`, with those of `large` covering it
    /// merged in by index; the yielded large ones are removed from `large`.
    fn cell_merged(&self, ix: usize, iy: usize, large: &mut Vec<Large>) -> CellMerge<'_> {
        let mut covering = Vec::new();
        if !large.is_empty() {
            large.retain(|l| {
                let here = l.covers(ix, iy);
                if here {
                    covering.push(l.idx);
                }
                !here
            });
            covering.reverse();
        }
        CellMerge { small: self.cell(ix, iy).iter().copied().peekable(), covering }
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
    use crate::map::{Bounds, Clearance, Obstacle};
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
            clearance: Clearance::Eq1,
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
        assert_eq!(s.containing_shape(&Point::new(600.0, 510.0)), Some(0));
    }

    fn brute_first_hit(s: &Scene, p: &Point, q: &Point) -> Option<(usize, f64)> {
        s.shapes()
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

    /// `s` with every obstacle registered in every cell its box spans, as
    /// the index was before large obstacles had a list of their own.
    fn stamped(s: &Scene) -> Scene {
        let mut all = s.clone();
        all.grid = Grid::build(&s.map, &s.shapes, usize::MAX);
        assert!(all.grid.large.is_empty());
        all
    }

    #[test]
    fn obstacles_spanning_the_map_take_index_memory_linear_in_their_count() {
        // Thin diagonal ellipses whose boxes each cover most of the map:
        // stamped into every cell they span they would take about 2 n^2
        // entries.
        for n in [400usize, 1600] {
            let obstacles: Vec<_> = (0..n)
                .map(|i| {
                    let d = -200.0 + 400.0 * i as f64 / n as f64;
                    (500.0 + d, 500.0 - d, 700.0, 0.05, std::f64::consts::FRAC_PI_4)
                })
                .collect();
            let s = scene(obstacles);
            assert!(s.index_entries() <= (MAX_CELLS_PER_OBSTACLE + 1) * n, "n = {n}: {}", s.index_entries());
            assert!(s.index_cells() <= 2 * n + 8200, "n = {n}: {} cells", s.index_cells());
            let all = stamped(&s);
            assert!(all.index_entries() > 100 * n, "the old index took {} entries", all.index_entries());
            // Queries still see them: across the lines, the first one is met
            // first, and a point on it is inside it.
            let (p, q) = (Point::new(250.0, 750.0), Point::new(750.0, 250.0));
            assert_eq!(s.first_hit(&p, &q).map(|h| h.obstacle_idx), Some(0));
            assert_eq!(s.first_hit(&p, &q), all.first_hit(&p, &q));
            assert_eq!(s.obstacles_hit(&p, &q), all.obstacles_hit(&p, &q));
            assert_eq!(s.containing_shape(&Point::new(300.0, 700.0)), Some(0));
        }
    }

    proptest! {
        /// With a mix of small and map-wide obstacles, every query answers
        /// exactly what the fully stamped index answers, in the same order
        /// (which decides ties and the first obstacle named).
        #[test]
        fn large_obstacles_change_no_answer_or_order(
            obstacles in prop::collection::vec((0.0..1000.0f64, 0.0..1000.0f64, 0.5..600.0f64, 0.5..60.0f64, -3.2..3.2f64), 1..40),
            segs in prop::collection::vec((0.0..1000.0f64, 0.0..1000.0f64, 0.0..1000.0f64, 0.0..1000.0f64), 20),
            radius in 0.0..200.0f64,
        ) {
            let s = scene(obstacles);
            let all = stamped(&s);
            for (x0, y0, x1, y1) in segs {
                let (p, q) = (Point::new(x0, y0), Point::new(x1, y1));
                prop_assert_eq!(s.first_hit(&p, &q), all.first_hit(&p, &q));
                prop_assert_eq!(s.is_clear(&p, &q), all.is_clear(&p, &q));
                prop_assert_eq!(s.obstacles_hit(&p, &q), all.obstacles_hit(&p, &q));
                prop_assert_eq!(s.containing_shape(&p), all.containing_shape(&p));
                prop_assert_eq!(s.near_shapes(&p, radius), all.near_shapes(&p, radius));
            }
        }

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
                let mut all = s.obstacles_hit(&p, &q);
                all.sort_unstable();
                let mut want: Vec<usize> = s.shapes().iter().enumerate().filter(|(_, e)| e.segment_enters(&p, &q) && e.segment_min_implicit(&p, &q) < 1.0 - CLEAR_DEPTH_REL).map(|(i, _)| i).collect();
                want.sort_unstable();
                prop_assert_eq!(all, want);
            }
        }
    }

    proptest! {
        // Building offset covers is most of each case's time.
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

        /// Under the offset model the cover boxes only skip shapes a
        /// segment misses: thin rotated walls (tens of shapes each), and
        /// segments from and to points a hair off their shapes'
        /// boundaries, get the same answers, in the same order, as the same
        /// scene without the boxes.
        #[test]
        fn cover_boxes_change_no_answer_or_order(
            walls in prop::collection::vec((100.0..900.0f64, 100.0..900.0f64, 10.0..300.0f64, 0.05..4.0f64, -3.2..3.2f64), 1..8),
            margin in 0.1..8.0f64,
            ends in prop::collection::vec(((0usize..10_000, -3.2..3.2f64, -1e-6..1e-6f64), (0usize..10_000, -3.2..3.2f64, -1e-6..1e-6f64)), 40),
        ) {
            let mut map = scene(walls).map().clone();
            map.safety_margin = margin;
            map.clearance = Clearance::Offset;
            let s = Scene::new(map).unwrap();
            prop_assert!(s.cover_boxes.iter().any(Option::is_some), "some wall has a multi-shape cover");
            let mut plain = s.clone();
            plain.cover_boxes.clear();
            let near = |(k, phi, rel): (usize, f64, f64)| {
                let e = s.shapes()[k % s.n_shapes()];
                e.center + (e.boundary_point(phi) - e.center) * (1.0 + rel)
            };
            for (a, b) in ends {
                let (p, q) = (near(a), near(b));
                prop_assert_eq!(s.first_hit(&p, &q), plain.first_hit(&p, &q));
                prop_assert_eq!(s.is_clear(&p, &q), plain.is_clear(&p, &q));
                prop_assert_eq!(s.obstacles_hit(&p, &q), plain.obstacles_hit(&p, &q));
            }
        }
    }
}
