//! Seeded random maps of the paper's map families (section 5.1), for tests,
//! benchmarks and pictures: short (500 x 500 m) and large (1000 x 1000 m)
//! maps with moderate clutter, sparse maps with about 10 % of the area under
//! obstacles and dense maps with more than 60 %, plus big maps with a chosen
//! obstacle count for the scaling benchmark ([`scaling_map`]).
//!
//! # What a generated map promises
//! - **Valid.** Start and goal lie inside the bounds and keep a clearance
//!   ring (1 % of the map side, 10 m on scaling maps) from every inflated
//!   obstacle, so [`MapFile::validate`] passes with room to spare for rounding.
//! - **Reachable, certified.** A raster of cells over the map marks the cells
//!   that lie wholly outside every inflated obstacle; a 4-connected way
//!   through such cells from the start's cell to the goal's is a
//!   collision-free polyline (each segment stays in one free cell or two
//!   neighbours). On family maps the generator keeps such a way open while
//!   it adds obstacles: an obstacle that lands on the way is kept only if a
//!   short detour around it exists, otherwise it is drawn elsewhere. The way
//!   starts as a line through two random via points, so the corridor it
//!   keeps open lies somewhere else on every map. Scaling
//!   maps, whose separated obstacles seldom close anything, are searched
//!   once at the end. The raster can only miss gaps narrower than a cell,
//!   never invent one. A layout that misses its coverage target or count, or
//!   (scaling maps) has no way, is thrown away and regenerated from the next
//!   stream of the same seed. The tests check that 50 seeds of every family
//!   come out certified and re-verify every certificate with the exact
//!   [`crate::verify`] check.
//! - **Deterministic, byte for byte, everywhere.** The same family and seed
//!   give the same JSON on every platform and every compiler release. That
//!   is why the generator carries its own PRNG (xoshiro256** seeded by
//!   SplitMix64, pinned to the published reference outputs by tests) instead
//!   of `rand`'s `StdRng`, whose algorithm may change between versions, and
//!   its own sine and cosine (`sin_cos`), because std's `sin`/`cos` call the
//!   platform's libm, whose last bit is unspecified. Everything else it
//!   computes with is correctly rounded IEEE arithmetic (`+ - * / sqrt
//!   floor`) and integers, and no decision depends on hash or heap order. A
//!   golden-hash test pins the bytes: changing any number here changes every
//!   benchmark map, so do it on purpose.
//!
//! # The families
//! Calibrated on the example maps in `examples/maps`, which came from a
//! different generator: the same sizes, margins, semi-axis distribution,
//! coverage and start/goal placement, not the same maps.
//!
//! | family | side | margin | semi-axes | coverage target (cap) | overlaps | obstacles, seeds 0-49 (mean) | examples |
//! |--------|--------|-----|-----------|-----------------|-----|----------------|--------|
//! | short  | 500 m  | 5 m | 10-50 m   | 20-30 % (32 %)  | no  | 17-37 (26)     | 31, 32 |
//! | large  | 1000 m | 5 m | 20-100 m  | 20-30 % (32 %)  | no  | 16-36 (24)     | 20     |
//! | sparse | 500 m  | 5 m | 10-50 m   | 9-10.5 % (11 %) | no  | 6-15 (10)      | 9      |
//! | dense  | 500 m  | 2 m | 10-41.7 m | 61-64 % (66 %)  | yes | 115-145 (128)  | 131    |
//!
//! "Coverage" is the fraction of the bounds under real (uninflated)
//! obstacles, overlaps counted once, as [`coverage`] estimates it; each map
//! draws a target from the range, adds obstacles until it is reached, and
//! never lets one push it past the cap. "No overlaps" means the *inflated*
//! ellipses are pairwise disjoint, as in the examples, so there is free
//! space between any two obstacles. The semi-axes `a` and `b` are
//! independent and uniform in the family's range: the examples' axes fit
//! exactly that distribution sorted so that `a >= b`, but here which one is
//! larger is a coin flip, so nothing downstream may assume `a >= b`.
//! Orientations are uniform in `[0, pi)`, centres uniform in the bounds (an
//! obstacle may stick out of them). Start and goal are drawn in the squares
//! from 4 % to 10 % and from 90 % to 98 % of the side, near opposite corners
//! as in the examples.

use crate::geometry::Point;
use crate::map::{Bounds, Map, MapFile, Obstacle, ObstacleId};
use crate::numeric::rng::Xoshiro256StarStar as Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

/// A map family of the paper's experiments (section 5.1). The module docs
/// list each family's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// 500 x 500 m, moderate clutter (20-30 % coverage), margin 5 m.
    Short,
    /// 1000 x 1000 m, moderate clutter (20-30 % coverage), margin 5 m.
    Large,
    /// 500 x 500 m, about 10 % coverage, margin 5 m.
    Sparse,
    /// 500 x 500 m, more than 60 % coverage with overlapping obstacles, margin 2 m.
    Dense,
    /// 1000 x 1000 m, more than 60 % coverage with overlapping obstacles, margin
    /// 2 m: the paper's dense clutter at the large map's size (like
    /// `examples/maps/dense_b.json`).
    DenseLarge,
}

impl Family {
    pub const ALL: [Family; 5] =
        [Family::Short, Family::Large, Family::Sparse, Family::Dense, Family::DenseLarge];

    /// The lower-case name used on the command line and in map names.
    pub fn name(self) -> &'static str {
        match self {
            Family::Short => "short",
            Family::Large => "large",
            Family::Sparse => "sparse",
            Family::Dense => "dense",
            Family::DenseLarge => "dense-large",
        }
    }

    fn params(self) -> Params {
        let moderate = Amount::Coverage { lo: 0.20, hi: 0.30, cap: 0.32 };
        match self {
            Family::Short => Params::family(500.0, 5.0, (10.0, 50.0), moderate, false),
            Family::Large => Params::family(1000.0, 5.0, (20.0, 100.0), moderate, false),
            Family::Sparse => Params::family(
                500.0,
                5.0,
                (10.0, 50.0),
                Amount::Coverage { lo: 0.09, hi: 0.105, cap: 0.11 },
                false,
            ),
            Family::Dense => {
                let amount = Amount::Coverage { lo: 0.61, hi: 0.64, cap: 0.66 };
                Params::family(500.0, 2.0, (10.0, 500.0 / 12.0), amount, true)
            }
            Family::DenseLarge => {
                let amount = Amount::Coverage { lo: 0.61, hi: 0.64, cap: 0.66 };
                Params::family(1000.0, 2.0, (20.0, 1000.0 / 12.0), amount, true)
            }
        }
    }

    /// Separates the random streams of the families, so that `short` and
    /// `sparse` with the same seed are unrelated maps.
    fn stream_tag(self) -> u64 {
        match self {
            Family::Short => 1,
            Family::Large => 2,
            Family::Sparse => 3,
            Family::Dense => 4,
            Family::DenseLarge => 5,
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A family name that is not one of `short`, `large`, `sparse`, `dense`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown map family {0:?} (expected short, large, sparse or dense)")]
pub struct UnknownFamily(pub String);

impl FromStr for Family {
    type Err = UnknownFamily;

    fn from_str(s: &str) -> Result<Family, UnknownFamily> {
        Family::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| UnknownFamily(s.to_string()))
    }
}

/// How many fresh layouts [`generate`] tries before it gives up on the
/// coverage target or the reachability certificate.
pub const MAX_ATTEMPTS: u64 = 64;

/// A map of `family` from `seed`, named like `"dense-42"`, with obstacle ids
/// `0..n`. Always valid and, in every case the tests have seen, certified
/// reachable (module docs). Should all [`MAX_ATTEMPTS`] layouts fail, the
/// last one is returned: still valid, possibly short of its coverage target
/// or unreachable.
pub fn generate(family: Family, seed: u64) -> MapFile {
    build(&family.params(), &format!("{family}-{seed}"), seed, family.stream_tag()).file
}

/// A square `size_m` x `size_m` map with `n_obstacles` separated obstacles
/// for the scaling benchmark, named like `"scale-1000-7"`.
///
/// Obstacles are drawn exactly like the `short` family's (semi-axes 10-50 m,
/// margin 5 m, inflated ellipses disjoint), whatever the count, so the count
/// alone sets the clutter: on 10 km, 10,000 obstacles cover about 27 % (a
/// short map's clutter), 1,000 about 2.8 % and 100 about 0.3 %. A planner
/// whose cost depends on the obstacles near its path, not on all of them,
/// shows sublinear growth here. Start and goal sit 1 % of the side in from
/// the lower-left and upper-right corners.
///
/// Reachability is certified on a raster of at most 2000 x 2000 cells (5 m
/// on the 10 km benchmark maps) and a failed layout retried like
/// [`generate`], at most 8 times. The count is exact unless the map cannot
/// hold that many separated obstacles within `50 * n_obstacles` position
/// draws; then the last attempt keeps what it placed.
///
/// # Panics
/// If `size_m` is not a positive finite number.
pub fn scaling_map(n_obstacles: usize, size_m: f64, seed: u64) -> MapFile {
    assert!(size_m.is_finite() && size_m > 0.0, "scaling_map: size_m must be positive, got {size_m}");
    let params = Params::scaling(n_obstacles, size_m);
    build(&params, &format!("scale-{n_obstacles}-{seed}"), seed, SCALING_STREAM_TAG).file
}

const SCALING_STREAM_TAG: u64 = 5;

/// The hard families of the extended suite (`tig bench suite`): shapes that
/// the random families seldom produce. They are new generators beside the
/// families above (whose bytes the golden test pins) and share their PRNG
/// and `sin_cos`, so they are just as reproducible. Unlike the families,
/// they do not certify a way from start to goal: whether a map is solvable
/// is decided by the exact tangent-graph planner in the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HardFamily {
    /// 500 m map, margin 5 m: a wall of two thin ellipses across the map
    /// with one gap 1-6 m wide between the inflated tips, at a random
    /// height and tilt, plus 8 random obstacles.
    NarrowPassage,
    /// 500 m map, margin 2 m: 10-16 thin walls (40-120 m by 0.5-2 m) at
    /// random positions and rotations.
    ThinWalls,
    /// 500 m map, margin 3 m: the start inside a U of three thin walls whose
    /// bottom faces the goal, so the way out leads away from it, plus 6
    /// random obstacles.
    UTrap,
    /// 5 km map, 1,200 separated obstacles ([`scaling_map`]).
    Many,
}

impl HardFamily {
    pub const ALL: [HardFamily; 4] =
        [HardFamily::NarrowPassage, HardFamily::ThinWalls, HardFamily::UTrap, HardFamily::Many];

    pub fn name(self) -> &'static str {
        match self {
            HardFamily::NarrowPassage => "narrow-passage",
            HardFamily::ThinWalls => "thin-walls",
            HardFamily::UTrap => "u-trap",
            HardFamily::Many => "1200-on-5km",
        }
    }
}

impl fmt::Display for HardFamily {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The map of a hard family for `seed`; same seed, same bytes.
pub fn generate_hard(family: HardFamily, seed: u64) -> MapFile {
    let mut rng = Rng::new(seed, 100 + family as u64);
    let size = 500.0;
    let mut obstacles: Vec<(f64, f64, f64, f64, f64)> = Vec::new();
    let (margin, start, goal) = match family {
        HardFamily::Many => return scaling_map(1_200, 5_000.0, seed),
        HardFamily::NarrowPassage => {
            let margin = 5.0;
            let gap_free = rng.range(1.0, 6.0);
            let gap_y = rng.range(100.0, 400.0);
            let tilt = rng.range(-0.3, 0.3);
            let (s, c) = sin_cos(FRAC_PI_2 + tilt);
            let half_gap = 0.5 * gap_free + margin;
            // Two walls along the direction (c, s) from the gap centre out past the map edges.
            for sign in [-1.0, 1.0] {
                let len = 700.0;
                let d = sign * (half_gap + 0.5 * len);
                obstacles.push((250.0 + d * c, gap_y + d * s, 0.5 * len, 3.0, FRAC_PI_2 + tilt));
            }
            for _ in 0..8 {
                let (x, y, a, b) =
                    (rng.range(0.0, size), rng.range(0.0, size), rng.range(8.0, 30.0), rng.range(8.0, 30.0));
                obstacles.push((x, y, a, b, rng.range(0.0, PI)));
            }
            (
                margin,
                Point::new(rng.range(15.0, 60.0), rng.range(50.0, 450.0)),
                Point::new(rng.range(440.0, 485.0), rng.range(50.0, 450.0)),
            )
        }
        HardFamily::ThinWalls => {
            let n = 10 + (rng.next_u64() % 7) as usize;
            for _ in 0..n {
                let (x, y) = (rng.range(40.0, 460.0), rng.range(40.0, 460.0));
                obstacles.push((x, y, rng.range(20.0, 60.0), rng.range(0.5, 2.0), rng.range(0.0, PI)));
            }
            (
                2.0,
                Point::new(rng.range(10.0, 40.0), rng.range(10.0, 40.0)),
                Point::new(rng.range(460.0, 490.0), rng.range(460.0, 490.0)),
            )
        }
        HardFamily::UTrap => {
            // The cup's axis points from the start to the goal (drawn as an
            // angle, so no libm call decides the layout); its bottom lies between them.
            let start = Point::new(rng.range(100.0, 200.0), rng.range(200.0, 300.0));
            let ang: f64 = rng.range(-0.4, 0.4);
            let (s, c) = sin_cos(ang.rem_euclid(2.0 * PI));
            let dist = rng.range(200.0, 280.0);
            let goal = Point::new(start.x + dist * c, start.y + dist * s);
            let (depth, width) = (rng.range(40.0, 80.0), rng.range(40.0, 80.0));
            let back = rng.range(10.0, 25.0);
            // Bottom: across the axis, `depth - back` ahead of the start.
            let fwd = depth - back;
            obstacles.push((
                start.x + fwd * c,
                start.y + fwd * s,
                0.5 * width + 3.0,
                2.0,
                (ang + FRAC_PI_2).rem_euclid(PI),
            ));
            // Arms: along the axis, from the bottom back past the start.
            for side in [-1.0, 1.0] {
                let mid = fwd - 0.5 * depth;
                let (ox, oy) = (-s * side * 0.5 * width, c * side * 0.5 * width);
                obstacles.push((
                    start.x + mid * c + ox,
                    start.y + mid * s + oy,
                    0.5 * depth,
                    2.0,
                    ang.rem_euclid(PI),
                ));
            }
            for _ in 0..6 {
                let (x, y, a, b) =
                    (rng.range(0.0, size), rng.range(0.0, size), rng.range(8.0, 30.0), rng.range(8.0, 30.0));
                obstacles.push((x, y, a, b, rng.range(0.0, PI)));
            }
            (3.0, start, goal)
        }
    };
    // Drop obstacles that would cover the start or the goal (with a 2 m ring).
    let keep = |&(x, y, a, b, t): &(f64, f64, f64, f64, f64)| {
        let e = crate::geometry::Ellipse::new(Point::new(x, y), a + margin + 2.0, b + margin + 2.0, t);
        !e.contains(&start) && !e.contains(&goal)
    };
    let obstacles = obstacles
        .into_iter()
        .filter(keep)
        .enumerate()
        .map(|(i, (x, y, a, b, theta))| Obstacle { id: ObstacleId::Int(i as i64), x, y, a, b, theta })
        .collect();
    MapFile {
        map: Map {
            name: format!("{family}-{seed}"),
            bounds: Bounds::from([0.0, 0.0, size, size]),
            safety_margin: margin,
            obstacles,
        },
        start,
        goal,
    }
}

/// Fraction of the bounds covered by real (uninflated) obstacles, overlaps
/// counted once, estimated at the centres of a `samples_per_side` squared
/// grid of cells (so the estimate's resolution is the cell; the tests use
/// 250 per side, 2 m cells on a 500 m map).
pub fn coverage(map: &Map, samples_per_side: usize) -> f64 {
    let n = samples_per_side.max(1);
    let b = map.bounds;
    let (cw, ch) = (b.width() / n as f64, b.height() / n as f64);
    let mut covered = vec![false; n * n];
    for o in &map.obstacles {
        let e = o.ellipse();
        let (lo, hi) = e.bounding_box();
        // The cells whose centres can lie in the box: centre i is at
        // min + (i + 0.5) * cell.
        let range = |lo: f64, hi: f64, min: f64, cell: f64| {
            let first = ((lo - min) / cell - 0.5).ceil().max(0.0);
            let last = ((hi - min) / cell - 0.5).floor().min((n - 1) as f64);
            (first as isize, last as isize)
        };
        let (i0, i1) = range(lo.x, hi.x, b.min.x, cw);
        let (j0, j1) = range(lo.y, hi.y, b.min.y, ch);
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = Point::new(b.min.x + (i as f64 + 0.5) * cw, b.min.y + (j as f64 + 0.5) * ch);
                if e.contains(&p) {
                    covered[j as usize * n + i as usize] = true;
                }
            }
        }
    }
    covered.iter().filter(|&&c| c).count() as f64 / (n * n) as f64
}

/// Everything that decides a layout.
#[derive(Debug, Clone)]
struct Params {
    /// Side of the square bounds, metres; the bounds start at the origin.
    size_m: f64,
    /// The map's safety margin `r_safe`, metres.
    margin_m: f64,
    /// Range of both semi-axes, metres.
    semi_axis_m: (f64, f64),
    /// Either a coverage range to land in or an exact obstacle count.
    amount: Amount,
    /// Whether obstacles may overlap (else their inflated ellipses are disjoint).
    overlap: bool,
    /// Free ring around start and goal beyond the inflated obstacles, metres.
    clearance_m: f64,
    /// Where start and goal are drawn, as fractions of the side.
    start_frac: (f64, f64),
    goal_frac: (f64, f64),
    /// Cells per side of the coverage and certificate rasters.
    raster_cells: usize,
    /// Whether every obstacle must keep a way from start to goal open (else
    /// the certificate is only searched for at the end).
    keep_connected: bool,
    max_attempts: u64,
}

#[derive(Debug, Clone, Copy)]
enum Amount {
    /// Stop at a target drawn from `[lo, hi]`; never exceed `cap`. The gap
    /// between `hi` and `cap` leaves the last obstacle room to fit.
    Coverage {
        lo: f64,
        hi: f64,
        cap: f64,
    },
    Count(usize),
}

impl Params {
    fn family(size_m: f64, margin_m: f64, semi_axis_m: (f64, f64), amount: Amount, overlap: bool) -> Params {
        Params {
            size_m,
            margin_m,
            semi_axis_m,
            amount,
            overlap,
            clearance_m: 0.01 * size_m,
            start_frac: (0.04, 0.10),
            goal_frac: (0.90, 0.98),
            // 1.25 m cells on 500 m: fine enough that the certificate passes
            // the narrow gaps of dense maps with a 2 m margin.
            raster_cells: 400,
            keep_connected: true,
            max_attempts: MAX_ATTEMPTS,
        }
    }

    fn scaling(n_obstacles: usize, size_m: f64) -> Params {
        Params {
            size_m,
            margin_m: 5.0,
            semi_axis_m: (10.0, 50.0),
            amount: Amount::Count(n_obstacles),
            overlap: false,
            clearance_m: 10.0,
            start_frac: (0.01, 0.01),
            goal_frac: (0.99, 0.99),
            raster_cells: ((size_m / 2.5).ceil() as usize).clamp(400, 2000),
            // Separated obstacles seldom close a way, and one search per
            // cut on a 2000 x 2000 raster would cost more than the map.
            keep_connected: false,
            max_attempts: 8,
        }
    }
}

/// A generated map and how it came about. Only the tests read more than
/// `file`: they check the certificate and report the statistics.
#[derive(Debug, Clone)]
#[cfg_attr(not(test), allow(dead_code))]
struct Built {
    file: MapFile,
    /// 1-based index of the attempt that was kept.
    attempts: u64,
    /// Coverage by the generator's own raster.
    raster_coverage: f64,
    /// The certified collision-free polyline, when there is one.
    path: Option<Vec<Point>>,
}

fn build(params: &Params, name: &str, seed: u64, tag: u64) -> Built {
    let mut last = None;
    for attempt in 0..params.max_attempts {
        let mut rng = Rng::new(seed, (tag << 32) | attempt);
        let layout = place(params, &mut rng);
        let done = layout.on_target && layout.path.is_some();
        last = Some((layout, attempt + 1));
        if done {
            break;
        }
    }
    let (layout, attempts) = last.expect("max_attempts > 0");
    let obstacles = layout
        .shapes
        .iter()
        .enumerate()
        .map(|(i, s)| Obstacle {
            id: ObstacleId::Int(i as i64),
            x: s.x,
            y: s.y,
            a: s.a,
            b: s.b,
            theta: s.theta,
        })
        .collect();
    let map = Map {
        name: name.to_string(),
        bounds: Bounds::from([0.0, 0.0, params.size_m, params.size_m]),
        safety_margin: params.margin_m,
        obstacles,
    };
    let file = MapFile { map, start: layout.start, goal: layout.goal };
    Built { file, attempts, raster_coverage: layout.coverage, path: layout.path }
}

/// One attempt's obstacles, start and goal.
struct Layout {
    shapes: Vec<Shape>,
    start: Point,
    goal: Point,
    coverage: f64,
    /// Whether the coverage target or the count was reached.
    on_target: bool,
    /// The reachability certificate (see [`FreeCells`]), if one was found.
    path: Option<Vec<Point>>,
}

/// Positions tried for one drawn obstacle size before a new size is drawn.
/// Retrying the position, not the size, keeps big obstacles as common on
/// the map as in the draw; redrawing both would favour small ones, which
/// fit more easily.
const POSITION_TRIES: usize = 20;

/// Draws start, goal and obstacles. Each obstacle is kept unless it would
/// crowd the start or goal, touch a kept obstacle (when overlaps are off),
/// push the coverage past its cap or, on family maps, block the certified
/// way from start to goal with no short detour around it.
fn place(params: &Params, rng: &mut Rng) -> Layout {
    let size = params.size_m;
    let mut corner = |(lo, hi): (f64, f64)| Point::new(rng.range(lo, hi) * size, rng.range(lo, hi) * size);
    let start = corner(params.start_frac);
    let goal = corner(params.goal_frac);
    let (target, cap, wanted, budget) = match params.amount {
        Amount::Coverage { lo, hi, cap } => (rng.range(lo, hi), cap, usize::MAX, 20_000),
        Amount::Count(n) => (f64::INFINITY, f64::INFINITY, n, 50 * n.max(1)),
    };
    let mut cover = Raster::new(size, params.raster_cells);
    let total_cells = (params.raster_cells * params.raster_cells) as f64;
    let mut covered = 0usize;
    let mut free = FreeCells::new(params, &start, &goal);
    // The way starts through two random via points, so that the corridor
    // it keeps open (it bends around obstacles but stays near its start)
    // lies somewhere else on every map instead of always along the same
    // line a planner could count on.
    let mut way = params.keep_connected.then(|| {
        let mut via = || Point::new(rng.range(0.1, 0.9) * size, rng.range(0.1, 0.9) * size);
        let via = [via(), via()];
        free.initial_way(&via)
    });
    if let Some(cells) = &way {
        free.mark_way(cells, true);
    }
    let reach = params.semi_axis_m.1 + params.margin_m;
    let mut buckets = Buckets::new(size, 2.0 * reach + SEPARATION_SLACK_M);
    let circle: Vec<(f64, f64)> =
        (0..SEPARATION_SAMPLES).map(|k| sin_cos(2.0 * PI * k as f64 / SEPARATION_SAMPLES as f64)).collect();
    let mut shapes: Vec<Shape> = Vec::new();
    let (mut fresh, mut newly_blocked) = (Vec::new(), Vec::new());
    let mut tries = 0;
    'sizes: while tries < budget && shapes.len() < wanted && (covered as f64) < target * total_cells {
        let (a, b, theta) = draw_size(params, rng);
        for _ in 0..POSITION_TRIES {
            tries += 1;
            let s = Shape::new(rng.range(0.0, size), rng.range(0.0, size), a, b, theta);
            let crowds = |p: &Point| !s.keeps_clear(p, params.margin_m, params.clearance_m);
            if crowds(&start) || crowds(&goal) {
                continue;
            }
            if !params.overlap
                && buckets.near(s.x, s.y).any(|i| shapes[i].overlaps(&s, params.margin_m, &circle))
            {
                continue;
            }
            fresh.clear();
            cover.cells_inside(&s, 0.0, 1.0, |c| {
                if !cover.on[c] {
                    fresh.push(c);
                }
            });
            if (covered + fresh.len()) as f64 > cap * total_cells {
                continue;
            }
            newly_blocked.clear();
            free.newly_blocked_by(&s, &mut newly_blocked);
            free.set(&newly_blocked, true);
            if let Some(cells) = &way {
                if newly_blocked.iter().any(|&c| free.on_way[c]) {
                    let Some(rerouted) = free.reroute(cells) else {
                        free.set(&newly_blocked, false);
                        continue;
                    };
                    free.mark_way(cells, false);
                    free.mark_way(&rerouted, true);
                    way = Some(rerouted);
                }
            }
            for &c in &fresh {
                cover.on[c] = true;
            }
            covered += fresh.len();
            buckets.insert(s.x, s.y, shapes.len());
            shapes.push(s);
            continue 'sizes;
        }
    }
    if !params.keep_connected {
        way = free.search(free.from, free.to, usize::MAX);
    }
    let coverage = covered as f64 / total_cells;
    let on_target = match params.amount {
        Amount::Coverage { .. } => coverage >= target,
        Amount::Count(n) => shapes.len() == n,
    };
    let path = way.map(|cells| free.polyline(&cells, &start, &goal));
    Layout { shapes, start, goal, coverage, on_target, path }
}

/// Semi-axes and orientation of one obstacle: `a` and `b` independent and
/// uniform in the family's range (so either may be the larger), `theta`
/// uniform in `[0, pi)`.
fn draw_size(params: &Params, rng: &mut Rng) -> (f64, f64, f64) {
    let (lo, hi) = params.semi_axis_m;
    let a = rng.range(lo, hi);
    let mut b = rng.range(lo, hi);
    // A circle would hide axis-order bugs downstream; the odds are 2^-53.
    while b == a {
        b = rng.range(lo, hi);
    }
    (a, b, rng.range(0.0, PI))
}

/// Extra gap, metres, demanded between inflated ellipses of families without
/// overlaps, so that the sampled separation test errs on the side of apart.
const SEPARATION_SLACK_M: f64 = 0.2;

/// Boundary samples per ellipse in the separation test. The chord between
/// neighbours sags at most `A (1 - cos(pi / 128))`, 3 cm for the largest
/// inflated semi-axis (105 m), so an overlap both sample sets miss is a lens
/// a few centimetres thick, which the slack demanded on top swallows.
const SEPARATION_SAMPLES: usize = 128;

/// An obstacle under construction, with its rotation precomputed by the
/// deterministic [`sin_cos`].
#[derive(Debug, Clone, Copy)]
struct Shape {
    x: f64,
    y: f64,
    a: f64,
    b: f64,
    theta: f64,
    cos: f64,
    sin: f64,
}

impl Shape {
    fn new(x: f64, y: f64, a: f64, b: f64, theta: f64) -> Shape {
        let (sin, cos) = sin_cos(theta);
        Shape { x, y, a, b, theta, cos, sin }
    }

    /// `(u/A)^2 + (v/B)^2` in the local frame, for semi-axes `A = a + grow_m`
    /// and `B = b + grow_m`: below 1 strictly inside.
    fn implicit(&self, px: f64, py: f64, grow_m: f64) -> f64 {
        let (dx, dy) = (px - self.x, py - self.y);
        let u = (self.cos * dx + self.sin * dy) / (self.a + grow_m);
        let v = (-self.sin * dx + self.cos * dy) / (self.b + grow_m);
        u * u + v * v
    }

    /// The factor `s` such that the ellipse `(s A, s B)` contains every point
    /// within `clear_m` of the ellipse `(A, B)` (`A, B` grown by `grow_m`).
    ///
    /// Adding `clear_m` to both semi-axes (Eq. 1 style) is *not* enough: that
    /// ellipse lies inside the true offset near the ends of the major axis.
    /// Scaling is: the support function of `(s A, s B)` is `s h(phi)`, and
    /// `s h >= h + clear_m` because `h(phi) >= min(A, B)` for every direction.
    fn offset_scale(&self, grow_m: f64, clear_m: f64) -> f64 {
        1.0 + clear_m / (self.a + grow_m).min(self.b + grow_m)
    }

    /// Whether every point within `clear_m` of `p` stays out of the open
    /// interior of the ellipse grown by `grow_m`.
    fn keeps_clear(&self, p: &Point, grow_m: f64, clear_m: f64) -> bool {
        let s = self.offset_scale(grow_m, clear_m);
        self.implicit(p.x, p.y, grow_m) >= s * s
    }

    /// Half-widths of the axis-aligned box of the ellipse with semi-axes
    /// `scale * (a + grow_m)`, `scale * (b + grow_m)`.
    fn half_extent(&self, grow_m: f64, scale: f64) -> (f64, f64) {
        let (ea, eb) = (scale * (self.a + grow_m), scale * (self.b + grow_m));
        let hx = ((ea * self.cos) * (ea * self.cos) + (eb * self.sin) * (eb * self.sin)).sqrt();
        let hy = ((ea * self.sin) * (ea * self.sin) + (eb * self.cos) * (eb * self.cos)).sqrt();
        (hx, hy)
    }

    /// Whether the two ellipses grown by `grow_m` overlap or nearly do: the
    /// bounding and inscribed circles decide most pairs, and otherwise the
    /// boundary samples of each are tested against the other grown by a
    /// further [`SEPARATION_SLACK_M`]. `circle` holds the `(sin, cos)` of the
    /// sample angles.
    fn overlaps(&self, other: &Shape, grow_m: f64, circle: &[(f64, f64)]) -> bool {
        let (dx, dy) = (other.x - self.x, other.y - self.y);
        let d2 = dx * dx + dy * dy;
        let outer = self.a.max(self.b) + other.a.max(other.b) + 2.0 * grow_m + SEPARATION_SLACK_M;
        if d2 >= outer * outer {
            return false;
        }
        let inner = self.a.min(self.b) + other.a.min(other.b) + 2.0 * grow_m;
        if d2 < inner * inner {
            return true;
        }
        let samples_inside = |from: &Shape, into: &Shape| {
            circle.iter().any(|&(sin, cos)| {
                let (u, v) = ((from.a + grow_m) * cos, (from.b + grow_m) * sin);
                let px = from.x + from.cos * u - from.sin * v;
                let py = from.y + from.sin * u + from.cos * v;
                into.implicit(px, py, grow_m + SEPARATION_SLACK_M) < 1.0
            })
        };
        samples_inside(self, other) || samples_inside(other, self)
    }
}

/// A square raster over `[0, size]^2`: cell `(i, j)` is the square with
/// centre `((i + 0.5) cell, (j + 0.5) cell)`, stored at `j * n + i`.
struct Raster {
    n: usize,
    cell_m: f64,
    on: Vec<bool>,
}

impl Raster {
    fn new(size_m: f64, n: usize) -> Raster {
        Raster { n, cell_m: size_m / n as f64, on: vec![false; n * n] }
    }

    fn centre(&self, c: usize) -> Point {
        let (i, j) = (c % self.n, c / self.n);
        Point::new((i as f64 + 0.5) * self.cell_m, (j as f64 + 0.5) * self.cell_m)
    }

    fn cell_of(&self, p: &Point) -> usize {
        let last = (self.n - 1) as f64;
        let i = (p.x / self.cell_m).floor().clamp(0.0, last) as usize;
        let j = (p.y / self.cell_m).floor().clamp(0.0, last) as usize;
        j * self.n + i
    }

    /// Calls `f` for every cell whose centre is strictly inside the ellipse
    /// with semi-axes `scale * (a + grow_m)`, `scale * (b + grow_m)`.
    fn cells_inside(&self, s: &Shape, grow_m: f64, scale: f64, mut f: impl FnMut(usize)) {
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
struct FreeCells {
    raster: Raster,
    /// Half the cell diagonal: a cell is free when its centre keeps this
    /// distance from every inflated obstacle.
    half_diagonal_m: f64,
    margin_m: f64,
    from: usize,
    to: usize,
    /// Cells on the current way, so that only obstacles that touch it make
    /// a new search necessary.
    on_way: Vec<bool>,
    /// Per cell: the search epoch that reached it (even from the start's
    /// side, odd from the goal's) and its parent there.
    seen: Vec<u32>,
    parent: Vec<u32>,
    epoch: u32,
}

impl FreeCells {
    fn new(params: &Params, start: &Point, goal: &Point) -> FreeCells {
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
    fn newly_blocked_by(&self, s: &Shape, out: &mut Vec<usize>) {
        let scale = s.offset_scale(self.margin_m, self.half_diagonal_m);
        self.raster.cells_inside(s, self.margin_m, scale, |c| {
            if !self.raster.on[c] {
                out.push(c);
            }
        });
    }

    fn set(&mut self, cells: &[usize], blocked: bool) {
        for &c in cells {
            self.raster.on[c] = blocked;
        }
    }

    fn mark_way(&mut self, cells: &[usize], on: bool) {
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
    fn search(&mut self, from: usize, to: usize, budget: usize) -> Option<Vec<usize>> {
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
    fn reroute(&mut self, way: &[usize]) -> Option<Vec<usize>> {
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
    fn initial_way(&self, via: &[Point]) -> Vec<usize> {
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
    fn join(&self, a: usize, from: usize, b: usize, to: usize) -> Vec<usize> {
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
    fn polyline(&self, cells: &[usize], start: &Point, goal: &Point) -> Vec<Point> {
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
const DETOUR_BUDGET: usize = 4_000;

/// The walk with every loop cut out: where a cell comes back, the cells
/// visited since its first visit are dropped. Splicing a detour into a way
/// can create such loops; without them the way does not grow with every
/// reroute.
fn without_loops(walk: impl Iterator<Item = usize>) -> Vec<usize> {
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

/// Kept obstacles by the square bucket of their centre; buckets are at
/// least two maximal inflated radii wide, so every obstacle that can touch a
/// new one sits in the 3 x 3 buckets around it.
struct Buckets {
    n: usize,
    bucket_m: f64,
    items: Vec<Vec<usize>>,
}

impl Buckets {
    fn new(size_m: f64, min_bucket_m: f64) -> Buckets {
        let n = ((size_m / min_bucket_m).floor() as usize).clamp(1, 1024);
        Buckets { n, bucket_m: size_m / n as f64, items: vec![Vec::new(); n * n] }
    }

    fn index(&self, v: f64) -> usize {
        ((v / self.bucket_m).floor().max(0.0) as usize).min(self.n - 1)
    }

    fn insert(&mut self, x: f64, y: f64, item: usize) {
        let c = self.index(y) * self.n + self.index(x);
        self.items[c].push(item);
    }

    fn near(&self, x: f64, y: f64) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = (self.index(x), self.index(y));
        let (i0, i1) = (i.saturating_sub(1), (i + 1).min(self.n - 1));
        let (j0, j1) = (j.saturating_sub(1), (j + 1).min(self.n - 1));
        (j0..=j1)
            .flat_map(move |jj| (i0..=i1).map(move |ii| jj * self.n + ii))
            .flat_map(move |c| self.items[c].iter().copied())
    }
}

/// `(sin x, cos x)` for `x` in `[0, 2 pi]`, from polynomials in plain IEEE
/// arithmetic so that it rounds the same everywhere (std's `sin_cos` is the
/// platform's libm). Accurate to a few ulps: the argument is reduced to
/// `|r| <= pi/4` by the nearest multiple of `pi/2`, where the Taylor series
/// cut after `r^17` (sine) and `r^16` (cosine) is off by under `1e-17`.
fn sin_cos(x: f64) -> (f64, f64) {
    let q = (x / FRAC_PI_2 + 0.5).floor();
    let r = x - q * FRAC_PI_2;
    let r2 = r * r;
    // Horner forms of sum (-1)^k r^(2k+1) / (2k+1)! and sum (-1)^k r^(2k) / (2k)!.
    let mut s = 1.0;
    let mut c = 1.0;
    for k in (1..=8).rev() {
        let (two_k, two_k1) = ((2 * k) as f64, (2 * k + 1) as f64);
        s = 1.0 - r2 / (two_k * two_k1) * s;
        c = 1.0 - r2 / ((two_k - 1.0) * two_k) * c;
    }
    let (s, c) = (r * s, c);
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::verify::verify_polyline;

    const SEEDS: u64 = 50;

    fn built(family: Family, seed: u64) -> Built {
        build(&family.params(), &format!("{family}-{seed}"), seed, family.stream_tag())
    }

    #[test]
    fn deterministic_sin_cos_agrees_with_std() {
        for k in 0..=10_000 {
            let x = 2.0 * PI * k as f64 / 10_000.0;
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            assert!((s - ws).abs() < 4e-16 && (c - wc).abs() < 4e-16, "x = {x}: ({s}, {c}) vs ({ws}, {wc})");
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }

    /// FNV-1a, to pin the generated bytes without storing whole maps.
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf29ce484222325, |h, &b| (h ^ b as u64).wrapping_mul(0x100000001b3))
    }

    #[test]
    fn same_family_and_seed_give_the_same_bytes() {
        for family in Family::ALL {
            let (a, b) = (generate(family, 42).to_json(), generate(family, 42).to_json());
            assert_eq!(a, b);
            assert_ne!(a, generate(family, 43).to_json(), "{family}: seeds 42 and 43 differ");
        }
        assert_eq!(scaling_map(200, 2000.0, 3).to_json(), scaling_map(200, 2000.0, 3).to_json());
    }

    /// The maps benchmarks and stored results refer to by (family, seed). If
    /// this fails after a deliberate change to the generator, every stored
    /// benchmark map changes with it: update the hashes and say so.
    #[test]
    fn generated_bytes_are_pinned() {
        let got: Vec<(Family, u64)> =
            Family::ALL.into_iter().map(|f| (f, fnv1a(generate(f, 1).to_json().as_bytes()))).collect();
        assert_eq!(
            fnv1a(scaling_map(300, 3000.0, 1).to_json().as_bytes()),
            17756379624734247735,
            "scale-300-1"
        );
        let want = [
            (Family::Short, 957370036238323233),
            (Family::Large, 9173713004646916883),
            (Family::Sparse, 15348309275596092782),
            (Family::Dense, 16295014947821732877),
            (Family::DenseLarge, 14336084723099081029),
        ];
        assert_eq!(got, want);
    }

    #[test]
    fn family_names_round_trip() {
        for family in Family::ALL {
            assert_eq!(family.to_string().parse::<Family>(), Ok(family));
        }
        assert_eq!("Dense".parse::<Family>(), Err(UnknownFamily("Dense".into())));
        assert_eq!(generate(Family::Dense, 42).map.name, "dense-42");
    }

    /// Validity, the certificate (checked again by the exact verifier), the
    /// coverage range, ids, shapes and endpoints for 50 seeds of a family;
    /// prints the family's statistics (`cargo test -- --nocapture`).
    fn check_family(family: Family) {
        let p = family.params();
        let Amount::Coverage { lo, cap, .. } = p.amount else { panic!("{family} has a coverage target") };
        let mut stats = Stats::default();
        for seed in 0..SEEDS {
            let b = built(family, seed);
            let f = &b.file;
            let name = &f.map.name;
            f.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            let path = b.path.as_ref().unwrap_or_else(|| panic!("{name}: not certified"));
            let scene = Scene::new(f.map.clone()).unwrap();
            verify_polyline(&scene, path).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!((path[0], *path.last().unwrap()), (f.start, f.goal));
            assert!(b.raster_coverage >= lo && b.raster_coverage <= cap, "{name}");
            // An independent estimate (std trig, another grid) agrees.
            let cov = coverage(&f.map, 250);
            assert!(cov > lo - 0.01 && cov < cap + 0.01, "{name}: coverage {cov}");
            match family {
                Family::Sparse => assert!((0.08..0.12).contains(&cov), "{name}: {cov}"),
                Family::Dense | Family::DenseLarge => assert!(cov > 0.60, "{name}: {cov}"),
                Family::Short | Family::Large => assert!((0.19..0.33).contains(&cov), "{name}: {cov}"),
            }
            let in_square = |q: &Point, (lo, hi): (f64, f64)| {
                [q.x, q.y].iter().all(|&v| v >= lo * p.size_m && v <= hi * p.size_m)
            };
            assert!(in_square(&f.start, p.start_frac) && in_square(&f.goal, p.goal_frac), "{name}");
            for (i, o) in f.map.obstacles.iter().enumerate() {
                assert_eq!(o.id, ObstacleId::Int(i as i64));
                let (lo, hi) = p.semi_axis_m;
                assert!(o.a >= lo && o.a <= hi && o.b >= lo && o.b <= hi && o.a != o.b);
                assert!((0.0..PI).contains(&o.theta));
                assert!(o.x >= 0.0 && o.x <= p.size_m && o.y >= 0.0 && o.y <= p.size_m);
            }
            stats.add(&b, cov);
        }
        eprintln!("{family}: {stats}");
        assert!(stats.a_smaller > 0 && stats.b_smaller > 0, "{family}: both axis orders occur");
    }

    #[test]
    fn short_maps_are_valid_reachable_and_on_target() {
        check_family(Family::Short);
    }

    #[test]
    fn large_maps_are_valid_reachable_and_on_target() {
        check_family(Family::Large);
    }

    #[test]
    fn sparse_maps_are_valid_reachable_and_on_target() {
        check_family(Family::Sparse);
    }

    #[test]
    fn dense_maps_are_valid_reachable_and_on_target() {
        check_family(Family::Dense);
    }

    #[derive(Default)]
    struct Stats {
        maps: usize,
        obstacles: Vec<usize>,
        coverage: Vec<f64>,
        max_attempts: u64,
        a_smaller: usize,
        b_smaller: usize,
    }

    impl Stats {
        fn add(&mut self, b: &Built, cov: f64) {
            self.maps += 1;
            self.obstacles.push(b.file.map.obstacles.len());
            self.coverage.push(cov);
            self.max_attempts = self.max_attempts.max(b.attempts);
            self.a_smaller += b.file.map.obstacles.iter().filter(|o| o.a < o.b).count();
            self.b_smaller += b.file.map.obstacles.iter().filter(|o| o.b < o.a).count();
        }
    }

    impl fmt::Display for Stats {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            let n = &self.obstacles;
            let c = &self.coverage;
            let fmin = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            let fmax = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            write!(
                f,
                "{} maps, obstacles {}..{} (mean {:.1}), coverage {:.3}..{:.3} (mean {:.3}), \
                 attempts <= {}, a<b {} / b<a {}",
                self.maps,
                n.iter().min().unwrap(),
                n.iter().max().unwrap(),
                n.iter().sum::<usize>() as f64 / n.len() as f64,
                fmin(c),
                fmax(c),
                c.iter().sum::<f64>() / c.len() as f64,
                self.max_attempts,
                self.a_smaller,
                self.b_smaller
            )
        }
    }

    #[test]
    fn families_without_overlaps_keep_inflated_obstacles_apart() {
        for family in [Family::Short, Family::Large, Family::Sparse] {
            for seed in 0..5 {
                let f = generate(family, seed);
                let m = f.map.safety_margin;
                let inflated = f.map.inflated_ellipses();
                for (i, e) in inflated.iter().enumerate() {
                    for (j, other) in inflated.iter().enumerate().filter(|(j, _)| *j != i) {
                        for k in 0..360 {
                            let p = e.boundary_point(2.0 * PI * k as f64 / 360.0);
                            assert!(!other.contains(&p), "{}: {i} and {j} overlap (margin {m})", f.map.name);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_clearance_ring_is_a_true_distance() {
        // A long thin ellipse, the case where adding the clearance to both
        // semi-axes would fall short at the tip.
        let s = Shape::new(0.0, 0.0, 50.0, 2.0, 0.3);
        let e = crate::geometry::Ellipse::new(Point::new(0.0, 0.0), 50.0 + 1.0, 2.0 + 1.0, 0.3);
        let mut rng = Rng::new(1, 1);
        for _ in 0..20_000 {
            let p = Point::new(rng.range(-70.0, 70.0), rng.range(-30.0, 30.0));
            if s.keeps_clear(&p, 1.0, 4.0) {
                assert!(e.signed_distance(&p) >= 4.0 - 1e-9, "{p}");
            }
        }
        // ... while the naive ring, 4 m added to both semi-axes, lets a point
        // beside the tip come closer than 4 m.
        let near_tip = e.local_to_world(&crate::geometry::Vector::new(53.0, 3.5));
        assert!(s.implicit(near_tip.x, near_tip.y, 1.0 + 4.0) >= 1.0);
        assert!(e.signed_distance(&near_tip) < 4.0, "{}", e.signed_distance(&near_tip));
        assert!(!s.keeps_clear(&near_tip, 1.0, 4.0));
    }

    #[test]
    fn scaling_maps_have_the_requested_count_and_are_reachable() {
        for (n, size) in [(100, 10_000.0), (1000, 10_000.0)] {
            let params = Params::scaling(n, size);
            let b = build(&params, "t", 9, SCALING_STREAM_TAG);
            let f = &b.file;
            f.validate().unwrap();
            assert_eq!(f.map.obstacles.len(), n);
            assert_eq!((f.start, f.goal), (Point::new(100.0, 100.0), Point::new(9900.0, 9900.0)));
            let path = b.path.as_ref().expect("certified");
            verify_polyline(&Scene::new(f.map.clone()).unwrap(), path).unwrap();
        }
        assert_eq!(scaling_map(100, 10_000.0, 4).map.name, "scale-100-4");
    }

    #[test]
    fn a_ten_thousand_obstacle_scaling_map_has_short_map_clutter_and_a_way() {
        let b = build(&Params::scaling(10_000, 10_000.0), "t", 1, SCALING_STREAM_TAG);
        let f = &b.file;
        f.validate().unwrap();
        assert_eq!(f.map.obstacles.len(), 10_000);
        let cov = coverage(&f.map, 2000);
        assert!((0.22..0.32).contains(&cov), "coverage {cov}");
        // The scene's grid index (checked against brute force in its own
        // tests) instead of the brute-force verifier, which would take
        // 10,000 ellipses per segment.
        let scene = Scene::new(f.map.clone()).unwrap();
        let path = b.path.as_ref().expect("certified");
        assert!(path.windows(2).all(|w| scene.is_clear(&w[0], &w[1])));
    }

    #[test]
    fn coverage_counts_overlaps_once() {
        let disc = |id, x| Obstacle { id: ObstacleId::Int(id), x, y: 50.0, a: 20.0, b: 20.0, theta: 0.0 };
        let map = |obstacles| Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 0.0,
            obstacles,
        };
        let one = coverage(&map(vec![disc(0, 50.0)]), 400);
        assert!((one - PI * 400.0 / 10_000.0).abs() < 0.002, "{one}");
        assert_eq!(coverage(&map(vec![disc(0, 50.0), disc(1, 50.0)]), 400), one);
        // Half of a disc centred on the edge lies outside the bounds.
        let half = coverage(&map(vec![disc(0, 0.0)]), 400);
        assert!((half - one / 2.0).abs() < 0.002, "{half}");
    }

    #[test]
    fn hard_family_maps_are_valid_and_reproducible() {
        for family in [HardFamily::NarrowPassage, HardFamily::ThinWalls, HardFamily::UTrap] {
            for seed in 1..=10 {
                let f = generate_hard(family, seed);
                f.validate().unwrap_or_else(|e| panic!("{family} {seed}: {e}"));
                assert!(!f.map.obstacles.is_empty(), "{family} {seed}");
                assert_eq!(f.to_json(), generate_hard(family, seed).to_json());
            }
        }
    }

    #[test]
    fn a_u_trap_blocks_the_straight_line_to_the_goal() {
        for seed in 1..=10 {
            let f = generate_hard(HardFamily::UTrap, seed);
            let scene = Scene::new(f.map.clone()).unwrap();
            assert!(!scene.is_clear(&f.start, &f.goal), "seed {seed}");
        }
    }
}
