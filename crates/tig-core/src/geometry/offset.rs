//! The offset region of an ellipse, every point within `r` of it, and the
//! shapes the planners plan around in its place under
//! [`crate::map::Clearance::Offset`].
//!
//! The paper's Eq. 1 ellipse (semi-axes `a + r`, `b + r`) lies inside the
//! offset region: its point at eccentric angle `t` is the ellipse's point
//! there plus a vector of length `r`. So near the tips of an elongated
//! ellipse it is closer than `r` to it.
//!
//! The rule every shape here obeys: it lies in the offset region at
//! `r + tau` ([`overshoot_m`]), so no shape comes more than `r + tau` from
//! its obstacle and a corridor closes only when it is narrower than
//! `2 (r + tau)`. That region is the Minkowski sum of the obstacle and a
//! disk: convex, with support function `h(u) + r + tau` (`h` the
//! obstacle's). A convex shape lies inside it exactly when its own support
//! function is at most that in every direction, a test in one angle
//! (`Quarter::room`); and a disk inscribed in the obstacle, grown by
//! `r + tau`, always passes it.
//!
//! [`cover`] returns the shapes of one obstacle:
//!
//! * one ellipse, [`offset_cover`], the smallest Eq. 1 ellipse
//!   `(a + r + s, b + r + s)` that contains the offset region, when its
//!   excess `s` ([`cover_excess`]) is at most `tau`: every circle, every
//!   mildly elongated obstacle;
//! * otherwise a chain in the frame of the major axis, each shape an axis
//!   aligned ellipse centred on that axis: a centred flank shape that holds
//!   the obstacle and the offset region along its flanks, then mirrored
//!   links toward both tips. Greedily from the flank, each link holds the
//!   offset point where the previous one's coverage ends and reaches as far
//!   toward the tip as a search over its two semi-axes finds, centred as
//!   far out as the support test allows. The search starts from the
//!   inscribed disk that touches the obstacle there (grown by `r + tau`,
//!   it holds that point with `tau` to spare), so every link reaches at
//!   least a little further; fat elongated obstacles fit as thin walls do.
//!   At most [`MAX_SHAPES`] shapes; a chain that would need more (a fat
//!   obstacle some 100 times longer than `r + tau`; up to 80 times, all
//!   fit) is not fitted and the single cover stands ([`Cover::fitted`]
//!   says so).
//!
//! Why the union holds the offset region: every point within `r` of the
//! obstacle and outside it lies on the normal segment from its nearest
//! boundary point `p(t)` to `p(t) + r n(t)`; a link that holds both ends
//! holds the segment (it is convex), and the flank shape holds the
//! obstacle. The chains are fitted on samples of the quarter curve (dense
//! in both the eccentric and the normal angle) whose segments reach a
//! little past `r`, and the tests check the union on denser samples.

use super::{Ellipse, Point, Vector};
use crate::numeric::golden::{GoldenSection, INV_PHI};
use std::f64::consts::FRAC_PI_2;

/// Samples of the quarter offset curve before refining its local maxima.
const SAMPLES: usize = 32;

/// The smallest `s >= 0` for which `e.inflated(r + s)` contains every point
/// within `r` of `e` (to within the bisection's width, rounded up).
///
/// ```
/// use tig_core::geometry::offset::cover_excess;
/// use tig_core::geometry::{Ellipse, Point};
///
/// let circle = Ellipse::new(Point::origin(), 5.0, 5.0, 0.3);
/// assert_eq!(cover_excess(&circle, 2.0), 0.0);
/// // A long thin ellipse: Eq. 1 alone would be far too close at its tips.
/// let wall = Ellipse::new(Point::origin(), 30.0, 1.0, 0.0);
/// let s = cover_excess(&wall, 3.0);
/// assert!(s > 1.0 && s < 10.0, "{s}");
/// ```
pub fn cover_excess(e: &Ellipse, r: f64) -> f64 {
    let (a, b) = if e.a >= e.b { (e.a, e.b) } else { (e.b, e.a) };
    if r <= 0.0 || a == b {
        return 0.0;
    }
    // With s = a - b the cover's smaller semi-axis is a + r, the radius of a
    // disk that holds the offset region.
    let (mut lo, mut hi) = (0.0, a - b);
    let width = (1e-4 * r).max(1e-12 * (a + r));
    for _ in 0..64 {
        if hi - lo <= width {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if quarter_max(a, b, r, a + r + mid, b + r + mid) <= 1.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    // The sampled maximum may sit a rounding below the true one.
    hi * (1.0 + 1e-9) + 1e-12 * (a + r)
}

/// The largest value of `(x / big)^2 + (y / small)^2` over the quarter of
/// the offset curve of the ellipse `(a, b)` at distance `r` with `x, y >= 0`.
fn quarter_max(a: f64, b: f64, r: f64, big: f64, small: f64) -> f64 {
    let f = |t: f64| {
        let (s, c) = t.sin_cos();
        let n = (b * b * c * c + a * a * s * s).sqrt();
        let x = (a + r * b / n) * c;
        let y = (b + r * a / n) * s;
        (x / big).powi(2) + (y / small).powi(2)
    };
    let step = FRAC_PI_2 / SAMPLES as f64;
    let values: Vec<f64> = (0..=SAMPLES).map(|k| f(k as f64 * step)).collect();
    let mut best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let neg = |t: f64| -f(t);
    for k in 0..=SAMPLES {
        let left = if k == 0 { f64::NEG_INFINITY } else { values[k - 1] };
        let right = values.get(k + 1).copied().unwrap_or(f64::NEG_INFINITY);
        if values[k] < left || values[k] < right {
            continue;
        }
        // A sampled local maximum: the true one is within a step of it.
        let lo = (k as f64 - 1.0).max(0.0) * step;
        let hi = (k as f64 + 1.0).min(SAMPLES as f64) * step;
        let mut g = GoldenSection::new(&neg, lo, hi, INV_PHI);
        while g.x2 - g.x1 > 1e-12 {
            if g.f1 <= g.f2 {
                g.keep_left(&neg);
            } else {
                g.keep_right(&neg);
            }
        }
        best = best.max(-g.f1).max(-g.f2);
    }
    best
}

/// The ellipse the planner avoids for `e` under the offset model at
/// distance `r`: [`cover_excess`] added to Eq. 1.
pub fn offset_cover(e: &Ellipse, r: f64) -> Ellipse {
    e.inflated(r + cover_excess(e, r))
}

/// How far past the offset region at distance `r` a planning shape may
/// reach, metres: `0.4 max(0.1 m, 0.05 r)`. A corridor between two
/// obstacles closes only where both shapes reach into it, so a corridor
/// wider than `2 r + max(0.1 m, 5 % r)` (issue 13's limit) stays open with
/// a fifth of that limit to spare.
pub fn overshoot_m(r: f64) -> f64 {
    0.4 * (0.05 * r).max(0.1)
}

/// The shapes the planners avoid for one obstacle under the offset model.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover {
    /// Their union holds every point within `r` of the obstacle; each lies
    /// within `r + tau` of it, or within `r + s` for an unfitted obstacle.
    pub shapes: Vec<Ellipse>,
    /// `false` when the single cover's excess is above `tau` and no chain
    /// of at most [`MAX_SHAPES`] fitted: the one shape may close corridors.
    pub fitted: bool,
}

/// The planning shapes of `e` at clearance `r`, with overshoot
/// [`overshoot_m`]`(r)` (see the module docs).
///
/// ```
/// use tig_core::geometry::offset::{cover, overshoot_m};
/// use tig_core::geometry::{Ellipse, Point};
///
/// // A circle needs one shape, its Eq. 1 circle.
/// let circle = cover(&Ellipse::new(Point::origin(), 5.0, 5.0, 0.3), 2.0);
/// assert_eq!(circle.shapes.len(), 1);
/// // A 60 m x 1 m wall with a 2 m margin needs a chain, each shape within
/// // 2 m + tau of the wall.
/// let wall = Ellipse::new(Point::origin(), 30.0, 0.5, 0.0);
/// let c = cover(&wall, 2.0);
/// assert!(c.fitted && c.shapes.len() > 1);
/// let tip = Point::new(30.0 + 2.0 + overshoot_m(2.0) + 1e-3, 0.0);
/// assert!(c.shapes.iter().all(|s| !s.contains(&tip)));
/// ```
pub fn cover(e: &Ellipse, r: f64) -> Cover {
    let tau = overshoot_m(r);
    if r <= 0.0 || cover_excess(e, r) <= tau {
        return Cover { shapes: vec![offset_cover(e, r)], fitted: true };
    }
    // The frame of the major axis: the chains run along local x.
    let major = if e.a >= e.b { *e } else { Ellipse::new(e.center, e.b, e.a, e.theta_rad + FRAC_PI_2) };
    match tip_chain(major.a, major.b, r, tau) {
        Some(links) => {
            let shape = |l: &Link, side: f64| {
                let center = major.local_to_world(&Vector::new(side * l.c, 0.0));
                Ellipse::new(center, l.ax, l.ay, major.theta_rad)
            };
            let mut shapes = vec![shape(&links[0], 1.0)];
            for l in &links[1..] {
                shapes.extend([shape(l, 1.0), shape(l, -1.0)]);
            }
            Cover { shapes, fitted: true }
        }
        None => Cover { shapes: vec![offset_cover(e, r)], fitted: false },
    }
}

/// Most shapes [`cover`] uses for one obstacle: the flank ellipse and 31
/// links toward each tip. The suite's walls take far fewer: a 120 m x 1 m
/// wall at a 2 m margin 19, the narrow-passage family's 700 m x 6 m at 5 m
/// 23 and narrow_a's 1,064 m x 12 m 25; a 150 m x 40 m block at 10 m 7.
pub const MAX_SHAPES: usize = 63;

/// Samples of the quarter offset curve the links are fitted on, twice over
/// (see [`Quarter::new`]).
const FIT_SAMPLES: usize = 512;

/// Directions the support check samples, twice over, and the golden steps
/// that refine its lowest value (see [`Quarter::room`]).
const ROOM_SAMPLES: usize = 24;
const ROOM_REFINE: usize = 20;

/// The grid [`Quarter::search`] starts on (lengths by widths) and the
/// steps of its pattern search. Fine, because how far a link reaches is a
/// count of samples, far from smooth in its semi-axes: against a 12 by 6
/// grid this takes half the shapes on the random families' obstacles
/// (semi-axes 10 to 50 m at 2 and 5 m, at most 13) for about twice the
/// time, about 1 ms per chained obstacle in release.
const GRID_U: usize = 48;
const GRID_V: usize = 8;
const PATTERN_STEPS: usize = 16;

/// The share of `tau` a fitted link may use: the support check's maximum
/// is sampled and refined, so a little is kept back for what it misses.
const REACH_SHARE: f64 = 0.98;

/// How far past `r` each sampled normal segment must reach into a link, as
/// a share of `tau`: between two samples the offset curve then stays inside
/// too (the link's boundary bends away from it far less than that over a
/// sample's spacing).
const HOLD_SHARE: f64 = 0.02;

/// How deep inside a link (in its implicit value) a sample must lie.
const INSIDE: f64 = 1.0 - 1e-6;

/// One planning shape in the frame of the obstacle's major axis: the axis
/// aligned ellipse with semi-axes `(ax, ay)` centred at `(c, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Link {
    c: f64,
    ax: f64,
    ay: f64,
}

/// An obstacle `(a, b)`, `a > b`, in the frame of its major axis, sampled
/// for fitting links: its quarter offset curve with `x, y >= 0` and the
/// directions the support check looks in.
struct Quarter {
    a: f64,
    b: f64,
    /// How far a link may reach from the obstacle: `r + REACH_SHARE tau`.
    reach: f64,
    /// `(px, py, ox, oy)` by increasing normal angle: a boundary point of
    /// the obstacle and the end of its outward normal segment, a little
    /// beyond `r`.
    samples: Vec<[f64; 4]>,
    /// Angles `phi` in `[0, pi/2)`, increasing, as `(phi, cos, sin, h + reach)`
    /// with `h` the obstacle's support function there.
    directions: Vec<[f64; 4]>,
}

impl Quarter {
    fn new(a: f64, b: f64, r: f64, tau: f64) -> Quarter {
        // Uniform in the eccentric angle (dense along the flanks) and in the
        // normal's angle (dense around the tip, where the normal turns fast).
        let merged = |n: usize, last: bool| {
            let step = FRAC_PI_2 / n as f64;
            let mut t: Vec<f64> = (0..n + usize::from(last))
                .flat_map(|j| {
                    let t = j as f64 * step;
                    [t, (a / b * t.tan()).atan()]
                })
                .map(|t| if t.is_nan() { FRAC_PI_2 } else { t.clamp(0.0, FRAC_PI_2) })
                .collect();
            t.sort_by(f64::total_cmp);
            t.dedup();
            t
        };
        let out = r + HOLD_SHARE * tau;
        let samples = merged(FIT_SAMPLES, true)
            .iter()
            .map(|&t| {
                // `t` here is the normal's angle: the boundary point with
                // that normal is (a^2 cos, b^2 sin) / h, h the support.
                let (s, c) = t.sin_cos();
                let h = (a * a * c * c + b * b * s * s).sqrt();
                let (px, py) = (a * a * c / h, b * b * s / h);
                [px, py, px + out * c, py + out * s]
            })
            .collect();
        let reach = r + REACH_SHARE * tau;
        let directions = merged(ROOM_SAMPLES, false)
            .into_iter()
            .filter(|&t| t < FRAC_PI_2)
            .map(|t| {
                let (s, c) = t.sin_cos();
                [t, c, s, (a * a * c * c + b * b * s * s).sqrt() + reach]
            })
            .collect();
        Quarter { a, b, reach, samples, directions }
    }

    /// The largest `c` for which the link `(ax, ay)` centred at `(c, 0)`
    /// lies within `reach` of the obstacle (`-c` is the smallest; negative
    /// when no centre does).
    ///
    /// Both are convex, so that is `h_link(u) <= h_obstacle(u) + reach` for
    /// every unit `u` (support functions): `c cos phi <= g(phi)` with
    /// `g = h_obstacle + reach - h_centred_link`, a bound `g / cos phi` on
    /// `c` for `|phi| < pi/2` and by symmetry one on `-c` beyond. The bound
    /// is minimised on the sampled directions and refined around its two
    /// lowest dips (what that misses is below what [`REACH_SHARE`] keeps
    /// back).
    fn room(&self, ax: f64, ay: f64) -> f64 {
        let (a, b, reach) = (self.a, self.b, self.reach);
        if ay > b + reach || ax > a + reach {
            return f64::NEG_INFINITY;
        }
        let (ax2, ay2) = (ax * ax, ay * ay);
        let sampled = |&[_, c, s, free]: &[f64; 4]| (free - (ax2 * c * c + ay2 * s * s).sqrt()) / c;
        let values: Vec<f64> = self.directions.iter().map(sampled).collect();
        let bound = |phi: f64| {
            let (s, c) = phi.sin_cos();
            ((a * a * c * c + b * b * s * s).sqrt() + reach - (ax2 * c * c + ay2 * s * s).sqrt()) / c
        };
        // The two lowest sampled dips, each refined between its neighbours.
        let (mut first, mut second) = ((f64::INFINITY, 0), (f64::INFINITY, 0));
        for k in 0..values.len() {
            let v = values[k];
            if (k > 0 && values[k - 1] < v) || values.get(k + 1).is_some_and(|&w| w < v) {
                continue;
            }
            if v < first.0 {
                (first, second) = ((v, k), first);
            } else if v < second.0 {
                second = (v, k);
            }
        }
        let d = &self.directions;
        let mut best = first.0;
        for (v, k) in [first, second] {
            if !v.is_finite() {
                continue;
            }
            let lo = if k == 0 { 0.0 } else { d[k - 1][0] };
            let hi = d.get(k + 1).map_or(0.5 * (d[k][0] + FRAC_PI_2), |x| x[0]);
            let mut g = GoldenSection::new(&bound, lo, hi, INV_PHI);
            for _ in 0..ROOM_REFINE {
                if g.f1 <= g.f2 {
                    g.keep_left(&bound);
                } else {
                    g.keep_right(&bound);
                }
            }
            best = best.min(g.f1).min(g.f2);
        }
        best
    }

    /// Whether both ends of the normal segment at sample `j` lie in `l`.
    fn holds(&self, l: Link, j: usize) -> bool {
        let [px, py, ox, oy] = self.samples[j];
        let inside = |x: f64, y: f64| ((x - l.c) / l.ax).powi(2) + (y / l.ay).powi(2) <= INSIDE;
        inside(px, py) && inside(ox, oy)
    }

    /// The lowest sample down to which `l` holds every sample from `from`.
    fn reach_down(&self, l: Link, from: usize) -> usize {
        let mut j = from;
        while j > 0 && self.holds(l, j - 1) {
            j -= 1;
        }
        j
    }

    /// The link `(ax, ay)` centred as far toward the tip as its room allows
    /// while it holds sample `target`.
    fn place(&self, ax: f64, ay: f64, target: usize) -> Option<Link> {
        let [px, py, ox, oy] = self.samples[target];
        let half = |y: f64| {
            let w = INSIDE - (y / ay).powi(2);
            (w > 0.0).then(|| ax * w.sqrt() * (1.0 - 1e-9))
        };
        let (wp, wo) = (half(py)?, half(oy)?);
        let (hold_lo, hold_hi) = ((px - wp).max(ox - wo), (px + wp).min(ox + wo));
        // The room is at most its bound toward the tip: a cheap test first.
        if hold_lo > hold_hi || self.a + self.reach - ax < hold_lo {
            return None;
        }
        let room = self.room(ax, ay);
        let (lo, hi) = (hold_lo.max(-room), hold_hi.min(room));
        (hi >= lo).then_some(Link { c: hi, ax, ay })
    }

    /// The best link by `link_for(u, v)` over the unit square (`u` picks
    /// the length, `v` the width): a grid and `seed`, then a pattern search
    /// around the best point.
    fn search(
        &self,
        seed: (f64, f64),
        link_for: impl Fn(f64, f64) -> Option<(Link, usize)>,
    ) -> Option<(Link, usize)> {
        let size = |l: Link| l.ax * l.ay / ((self.a + self.reach) * (self.b + self.reach));
        // Fewer samples left is better; of two that reach as far, the
        // smaller shape, which leaves more room to the next obstacle.
        let score = |x: &Option<(Link, usize)>| x.map_or(f64::INFINITY, |(l, j)| j as f64 + 1e-3 * size(l));
        let (nu, nv) = (GRID_U, GRID_V);
        let x = link_for(seed.0, seed.1);
        let mut best = (score(&x), seed.0, seed.1, x);
        for i in 0..=nu {
            for k in 1..=nv {
                let (u, v) = (i as f64 / nu as f64, k as f64 / nv as f64);
                let x = link_for(u, v);
                let s = score(&x);
                if s < best.0 {
                    best = (s, u, v, x);
                }
            }
        }
        best.3?;
        let (mut du, mut dv) = (0.5 / nu as f64, 0.5 / nv as f64);
        for _ in 0..PATTERN_STEPS {
            let (_, u, v, _) = best;
            let mut moved = false;
            for (u2, v2) in [(u + du, v), (u - du, v), (u, v + dv), (u, v - dv)] {
                let (u2, v2) = (u2.clamp(0.0, 1.0), v2.clamp(1e-3, 1.0));
                let x = link_for(u2, v2);
                let s = score(&x);
                if s < best.0 {
                    best = (s, u2, v2, x);
                    moved = true;
                }
            }
            if !moved {
                du *= 0.5;
                dv *= 0.5;
            }
        }
        best.3
    }

    /// The flank shape, centred: it holds the obstacle and the samples down
    /// from the top, its semi-axes searched between the obstacle's and its
    /// room. The Eq. 1 ellipse at `r + tau` is one such shape (within
    /// `r + tau` of the obstacle: Eq. 1 of the obstacle itself) and the
    /// fallback.
    fn flank(&self, eq1: Link) -> (Link, usize) {
        let last = self.samples.len() - 1;
        let b_lo = self.samples[last][3] / INSIDE.sqrt() * (1.0 + 1e-9);
        let (a_lo, a_hi, b_hi) = (self.a, self.a + self.reach, self.b + self.reach);
        let found = self.search((1.0, 1.0), |u, v| {
            let l = Link { c: 0.0, ax: a_lo + (a_hi - a_lo) * u, ay: b_lo + (b_hi - b_lo) * v };
            (self.room(l.ax, l.ay) >= 0.0 && self.holds(l, last)).then(|| (l, self.reach_down(l, last)))
        });
        let fallback = (eq1, self.reach_down(eq1, last));
        match found {
            Some(f) if f.1 < fallback.1 => f,
            _ => fallback,
        }
    }

    /// The link that holds sample `target` and every sample down from it
    /// as far toward the tip as the search finds, centred as far toward
    /// the tip as it can ([`Quarter::place`]).
    fn link(&self, target: usize) -> Option<(Link, usize)> {
        let [px, py, ox, oy] = self.samples[target];
        let (b_lo, b_hi) = (py.max(oy), self.b + self.reach);
        let a_hi = self.a + self.reach;
        // The shortest link searched, as a share of the longest.
        let length = 1e-3f64;
        // The seed: the obstacle's inscribed disk that touches it at the
        // target, centred where the target's normal meets the axis, grown
        // by the reach. It holds the target and lies within the reach of
        // the obstacle, so a link always exists.
        let (dx, dy) = (ox - px, oy - py);
        let radius = if dy > 0.0 { py * dx.hypot(dy) / dy } else { self.b * self.b / self.a } + self.reach;
        let seed = ((radius / a_hi).ln() / length.ln(), ((radius - b_lo) / (b_hi - b_lo)).max(0.0).sqrt());
        self.search((seed.0.clamp(0.0, 1.0), seed.1.clamp(1e-3, 1.0)), |u, v| {
            // Widths dense near the narrowest: along a thin wall only a
            // sliver of widths has room and holds the target.
            let l = self.place(a_hi * length.powf(u), b_lo + (b_hi - b_lo) * v * v, target)?;
            Some((l, self.reach_down(l, target)))
        })
    }
}

/// The links of the axis-aligned ellipse `(a, b)`, `a > b`, at clearance
/// `r`: the flank shape, then the links toward the tip `(a, 0)` (mirrored
/// for the other); `None` past [`MAX_SHAPES`].
///
/// Greedily from the flank toward the tip, each link holds the last sample
/// two before where the previous one stops and reaches as far toward the
/// tip as a search over its semi-axes finds, centred as far out as its room
/// (the support check) allows.
fn tip_chain(a: f64, b: f64, r: f64, tau: f64) -> Option<Vec<Link>> {
    let q = Quarter::new(a, b, r, tau);
    let last = q.samples.len() - 1;
    let (flank, mut low) = q.flank(Link { c: 0.0, ax: a + r + tau, ay: b + r + tau });
    let mut links = vec![flank];
    while low > 0 {
        if 1 + 2 * links.len() > MAX_SHAPES {
            return None;
        }
        let (l, next) = q.link((low + 2).min(last))?;
        if next >= low {
            return None;
        }
        low = next;
        links.push(l);
    }
    Some(links)
}

/// The real ellipse's offset curve at distance `r`: the point at eccentric
/// angle `t` moved `r` along the outward normal.
pub fn offset_point(e: &Ellipse, r: f64, t: f64) -> Point {
    let (s, c) = t.sin_cos();
    let normal = Vector::new(e.b * c, e.a * s).normalize();
    e.local_to_world(&(Vector::new(e.a * c, e.b * s) + normal * r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;

    /// Points of the offset curve at distance `r`, densely.
    fn offset_points(e: &Ellipse, r: f64, n: usize) -> Vec<Point> {
        (0..n).map(|k| offset_point(e, r, k as f64 / n as f64 * std::f64::consts::TAU)).collect()
    }

    /// Checks a cover numerically: every normal segment from the obstacle
    /// to its offset curve (both ends and its middle) lies in one shape's
    /// closed interior, and every shape's boundary is within `reach` of the
    /// obstacle.
    fn check_cover(e: &Ellipse, r: f64, c: &Cover, reach: f64) -> Result<(), String> {
        let n = 6000;
        for k in 0..n {
            let t = k as f64 / n as f64 * std::f64::consts::TAU;
            let (p, o) = (offset_point(e, 0.0, t), offset_point(e, r, t));
            let mid = Point::from(0.5 * (p.coords + o.coords));
            let held = c.shapes.iter().any(|s| [p, mid, o].iter().all(|q| s.implicit(q) <= 1.0 + 1e-12));
            if !held {
                return Err(format!("the normal segment at t = {t} ({p} to {o}) is in no shape"));
            }
        }
        for (i, s) in c.shapes.iter().enumerate() {
            for k in 0..720 {
                let q = s.boundary_point(k as f64 / 720.0 * std::f64::consts::TAU);
                let d = e.signed_distance(&q);
                if d > reach * (1.0 + 1e-9) + 1e-9 {
                    return Err(format!("shape {i} reaches {d} m from the obstacle, more than {reach}"));
                }
            }
        }
        Ok(())
    }

    proptest::proptest! {
        #[test]
        fn the_cover_holds_the_offset_curve_and_is_tight(
            a in 0.01..200.0f64, b in 0.01..200.0f64, theta in -3.2..3.2f64, r in 0.0..20.0f64,
        ) {
            let e = Ellipse::new(Point::new(3.0, -7.0), a, b, theta);
            let cover = offset_cover(&e, r);
            for p in offset_points(&e, r, 2000) {
                proptest::prop_assert!(cover.implicit(&p) <= 1.0 + 1e-12, "{p} outside the cover");
            }
            // Tight: the Eq. 1 ellipse a little smaller no longer holds it.
            let s = cover_excess(&e, r);
            if s > 1e-3 * r {
                let smaller = e.inflated(r + s - 2e-3 * r);
                let out = offset_points(&e, r, 20000).iter().any(|p| smaller.implicit(p) > 1.0);
                proptest::prop_assert!(out, "s = {s} is not the smallest");
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config::with_cases(64))]
        /// Thin, rotated, short and long obstacles: the union holds the
        /// offset region and overshoots it by at most `tau`, with one shape
        /// whenever the single cover's excess is within `tau`.
        #[test]
        fn the_cover_holds_the_offset_region_within_tau(
            a in 0.05..400.0f64, ratio in 0.002..1.0f64, theta in -3.2..3.2f64, r in 0.0..20.0f64,
            swap in proptest::bool::ANY,
        ) {
            let b = (a * ratio).max(0.01);
            let (a, b) = if swap { (b, a) } else { (a, b) };
            let e = Ellipse::new(Point::new(-40.0, 12.0), a, b, theta);
            let c = cover(&e, r);
            proptest::prop_assert!(c.shapes.len() <= MAX_SHAPES);
            let tau = overshoot_m(r);
            let single = cover_excess(&e, r);
            if single <= tau {
                proptest::prop_assert_eq!(c.shapes.len(), 1);
            }
            let reach = if c.fitted { r + tau.max(single.min(tau)) } else { r + single };
            if let Err(why) = check_cover(&e, r, &c, reach) {
                proptest::prop_assert!(false, "{why} ({} shapes, fitted {})", c.shapes.len(), c.fitted);
            }
            // Thin and fat obstacles up to 80 times longer than r + tau
            // fit (from about 100, 31 links a side may not reach the tip).
            if a.max(b) <= 80.0 * (r + tau) {
                proptest::prop_assert!(c.fitted, "{} x {} at r = {r} did not fit", a, b);
            }
        }
    }

    #[test]
    fn the_suites_thin_walls_fit_with_a_chain() {
        // (a, b, r): thin-walls, u-trap and narrow-passage extremes.
        for (a, b, r) in [
            (60.0, 0.5, 2.0),
            (20.0, 2.0, 2.0),
            (43.0, 2.0, 3.0),
            (350.0, 3.0, 5.0),
            (532.0, 6.0, 5.0),
            (357.0, 6.0, 5.0),
        ] {
            let e = Ellipse::new(Point::new(1.0, 2.0), a, b, 0.7);
            let c = cover(&e, r);
            assert!(c.fitted, "{a} x {b} at {r}");
            // The chain of Eq. 1 sub-ellipses this replaced took 27 to 59.
            assert!(
                c.shapes.len() > 1 && c.shapes.len() <= 27,
                "{a} x {b} at {r}: {} shapes",
                c.shapes.len()
            );
            check_cover(&e, r, &c, r + overshoot_m(r)).unwrap();
            eprintln!("{a} x {b} at r = {r}: {} shapes", c.shapes.len());
        }
    }

    #[test]
    fn fat_elongated_obstacles_fit_within_tau() {
        // (a, b, r): issue 13's 150 m x 40 m block at 10 m, and the random
        // families' largest semi-axes (10 to 50 m) at their margins, 2 m
        // and 5 m, where the single cover is far more than tau too big.
        for (a, b, r) in [(75.0, 20.0, 10.0), (50.0, 10.0, 2.0), (50.0, 25.0, 2.0), (50.0, 10.0, 5.0)] {
            let e = Ellipse::new(Point::new(-3.0, 8.0), b, a, -1.2);
            let tau = overshoot_m(r);
            assert!(cover_excess(&e, r) > tau, "{a} x {b} at {r} needs no chain");
            let c = cover(&e, r);
            assert!(c.fitted, "{a} x {b} at {r}");
            assert!(c.shapes.len() <= 15, "{a} x {b} at {r}: {} shapes", c.shapes.len());
            eprintln!("{a} x {b} at r = {r}: {} shapes", c.shapes.len());
            check_cover(&e, r, &c, r + tau).unwrap();
        }
    }

    #[test]
    fn the_support_test_is_exact_on_inscribed_disks_and_refuses_a_little_more() {
        // A disk inscribed at the tip, grown by the reach, fits exactly
        // there; a hair longer toward the tip does not.
        let (a, b, r) = (40.0, 8.0, 3.0);
        let q = Quarter::new(a, b, r, overshoot_m(r));
        let rho = b * b / a;
        let grown = rho + q.reach;
        let room = q.room(grown, grown);
        assert!((room - (a - rho)).abs() < 1e-6 * a, "{room} vs {}", a - rho);
        assert!(q.room(grown + 1e-3, grown) < a - rho);
        // Taller than the obstacle plus the reach fits nowhere.
        assert_eq!(q.room(1.0, b + q.reach + 1e-9), f64::NEG_INFINITY);
    }

    #[test]
    fn the_excess_grows_with_elongation() {
        let r = 2.0;
        let round = cover_excess(&Ellipse::new(Point::origin(), 10.0, 9.0, 0.0), r);
        let long = cover_excess(&Ellipse::new(Point::origin(), 10.0, 2.0, 0.0), r);
        assert!(round < 0.01 && long > round, "{round} {long}");
    }
}
