//! The hard families of the extended suite: shapes the random families
//! seldom produce (a narrow passage, thin walls, a U-trap, many obstacles).

use super::scaling_map;
use crate::geometry::Point;
use crate::map::{Bounds, Clearance, Map, MapFile, Obstacle, ObstacleId};
use crate::numeric::rng::Xoshiro256StarStar as Rng;
use crate::numeric::trig::sin_cos;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;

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
            clearance: Clearance::default(),
            obstacles,
        },
        start,
        goal,
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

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
