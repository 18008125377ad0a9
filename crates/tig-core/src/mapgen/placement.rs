//! One attempt at a layout: obstacle sizes and positions drawn from the
//! seeded generator, kept apart where the family wants separation and off
//! the certified way, until the coverage target or count is reached; and
//! the retry loop over attempts.

use super::families::{Amount, Params};
use super::raster::{FreeCells, Raster};
use crate::geometry::Point;
use crate::map::{Bounds, Clearance, Map, MapFile, Obstacle, ObstacleId};
use crate::numeric::rng::Xoshiro256StarStar as Rng;
use crate::numeric::trig::sin_cos;
use std::f64::consts::PI;

/// A generated map and how it came about. Only the tests read more than
/// `file`: they check the certificate and report the statistics.
#[derive(Debug, Clone)]
#[cfg_attr(not(test), allow(dead_code))]
pub(super) struct Built {
    pub(super) file: MapFile,
    /// 1-based index of the attempt that was kept.
    pub(super) attempts: u64,
    /// Coverage by the generator's own raster.
    pub(super) raster_coverage: f64,
    /// The certified collision-free polyline, when there is one.
    pub(super) path: Option<Vec<Point>>,
}

pub(super) fn build(params: &Params, name: &str, seed: u64, tag: u64) -> Built {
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
        clearance: Clearance::default(),
        obstacles,
    };
    let file = MapFile { map, start: layout.start, goal: layout.goal };
    Built { file, attempts, raster_coverage: layout.coverage, path: layout.path }
}

/// One attempt's obstacles, start and goal.
pub(super) struct Layout {
    pub(super) shapes: Vec<Shape>,
    pub(super) start: Point,
    pub(super) goal: Point,
    pub(super) coverage: f64,
    /// Whether the coverage target or the count was reached.
    pub(super) on_target: bool,
    /// The reachability certificate (see [`FreeCells`]), if one was found.
    pub(super) path: Option<Vec<Point>>,
}

/// Positions tried for one drawn obstacle size before a new size is drawn.
/// Retrying the position, not the size, keeps big obstacles as common on
/// the map as in the draw; redrawing both would favour small ones, which
/// fit more easily.
pub(super) const POSITION_TRIES: usize = 20;

/// Draws start, goal and obstacles. Each obstacle is kept unless it would
/// crowd the start or goal, touch a kept obstacle (when overlaps are off),
/// push the coverage past its cap or, on family maps, block the certified
/// way from start to goal with no short detour around it.
pub(super) fn place(params: &Params, rng: &mut Rng) -> Layout {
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
pub(super) fn draw_size(params: &Params, rng: &mut Rng) -> (f64, f64, f64) {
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
pub(super) const SEPARATION_SLACK_M: f64 = 0.2;

/// Boundary samples per ellipse in the separation test. The chord between
/// neighbours sags at most `A (1 - cos(pi / 128))`, 3 cm for the largest
/// inflated semi-axis (105 m), so an overlap both sample sets miss is a lens
/// a few centimetres thick, which the slack demanded on top swallows.
pub(super) const SEPARATION_SAMPLES: usize = 128;

/// An obstacle under construction, with its rotation precomputed by the
/// deterministic [`sin_cos`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Shape {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) a: f64,
    pub(super) b: f64,
    pub(super) theta: f64,
    pub(super) cos: f64,
    pub(super) sin: f64,
}

impl Shape {
    pub(super) fn new(x: f64, y: f64, a: f64, b: f64, theta: f64) -> Shape {
        let (sin, cos) = sin_cos(theta);
        Shape { x, y, a, b, theta, cos, sin }
    }

    /// `(u/A)^2 + (v/B)^2` in the local frame, for semi-axes `A = a + grow_m`
    /// and `B = b + grow_m`: below 1 strictly inside.
    pub(super) fn implicit(&self, px: f64, py: f64, grow_m: f64) -> f64 {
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
    pub(super) fn offset_scale(&self, grow_m: f64, clear_m: f64) -> f64 {
        1.0 + clear_m / (self.a + grow_m).min(self.b + grow_m)
    }

    /// Whether every point within `clear_m` of `p` stays out of the open
    /// interior of the ellipse grown by `grow_m`.
    pub(super) fn keeps_clear(&self, p: &Point, grow_m: f64, clear_m: f64) -> bool {
        let s = self.offset_scale(grow_m, clear_m);
        self.implicit(p.x, p.y, grow_m) >= s * s
    }

    /// Half-widths of the axis-aligned box of the ellipse with semi-axes
    /// `scale * (a + grow_m)`, `scale * (b + grow_m)`.
    pub(super) fn half_extent(&self, grow_m: f64, scale: f64) -> (f64, f64) {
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
    pub(super) fn overlaps(&self, other: &Shape, grow_m: f64, circle: &[(f64, f64)]) -> bool {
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
/// Kept obstacles by the square bucket of their centre; buckets are at
/// least two maximal inflated radii wide, so every obstacle that can touch a
/// new one sits in the 3 x 3 buckets around it.
pub(super) struct Buckets {
    pub(super) n: usize,
    pub(super) bucket_m: f64,
    pub(super) items: Vec<Vec<usize>>,
}

impl Buckets {
    pub(super) fn new(size_m: f64, min_bucket_m: f64) -> Buckets {
        let n = ((size_m / min_bucket_m).floor() as usize).clamp(1, 1024);
        Buckets { n, bucket_m: size_m / n as f64, items: vec![Vec::new(); n * n] }
    }

    pub(super) fn index(&self, v: f64) -> usize {
        ((v / self.bucket_m).floor().max(0.0) as usize).min(self.n - 1)
    }

    pub(super) fn insert(&mut self, x: f64, y: f64, item: usize) {
        let c = self.index(y) * self.n + self.index(x);
        self.items[c].push(item);
    }

    pub(super) fn near(&self, x: f64, y: f64) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = (self.index(x), self.index(y));
        let (i0, i1) = (i.saturating_sub(1), (i + 1).min(self.n - 1));
        let (j0, j1) = (j.saturating_sub(1), (j + 1).min(self.n - 1));
        (j0..=j1)
            .flat_map(move |jj| (i0..=i1).map(move |ii| jj * self.n + ii))
            .flat_map(move |c| self.items[c].iter().copied())
    }
}
