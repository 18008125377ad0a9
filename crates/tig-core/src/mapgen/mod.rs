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

//!
//! # Layout
//! - `families`: the four families' parameters and the scaling maps'.
//! - `placement`: one attempt's layout: sizes, positions, separation.
//! - `raster`: the reachability certificate on a raster of free cells.
//! - [`hard`]: the hard families of the extended suite.
//!
//! The generators (xoshiro256** seeded by SplitMix64) are
//! [`crate::numeric::rng`]'s, the deterministic `sin_cos`
//! [`crate::numeric::trig`]'s.

mod families;
pub mod hard;
mod placement;
mod raster;
#[cfg(test)]
mod tests;

pub use families::{Family, UnknownFamily};
pub use hard::{generate_hard, HardFamily};

use crate::geometry::Point;
use crate::map::{Map, MapFile};
use families::Params;
use placement::build;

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
