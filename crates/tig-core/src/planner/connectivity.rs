//! A fast proof that no path exists: a conservative occupancy grid over the
//! bounds where a cell counts as blocked only when one inflated ellipse
//! contains all four of its corners (an ellipse is convex, so then it contains
//! the whole cell). A flood fill over the other cells from the start's cell
//! that never reaches the goal's cell proves the two are separated; the
//! blocked cells bordering the filled region name the wall.
//!
//! The proof is one-sided: a wall thinner than a cell is never seen as
//! blocked, so "not separated" means only "not proven separated".
//!
//! The grid has about [`TARGET_CELLS`] cells and never more than
//! [`MAX_CELLS`], whatever the bounds' aspect ratio: on a long thin map the
//! cells stretch along the long side instead of multiplying (which the proof
//! allows: any cell whose four corners one ellipse contains is inside it).

use super::{Budget, NoPathReason};
use crate::geometry::{Point, Vector};
use crate::map::ObstacleId;
use crate::scene::Scene;
use std::collections::VecDeque;

/// Cells classified between two looks at the budget: each is a
/// [`Scene::near`] query and a containment test per obstacle near it.
const CELLS_PER_CHECK: u32 = 16;
/// Cells of the flood fill between two looks at the budget.
const FILL_PER_CHECK: u32 = 4096;

/// About this many cells; 400 x 400 on a square map.
pub const TARGET_CELLS: f64 = 160_000.0;
/// At most this many cells (2.5 MB of blockers, 0.3 MB of flags), however
/// thin the bounds: square cells on a 1 m x 2e9 m map would be 1.8e7 of them.
pub const MAX_CELLS: usize = 320_000;

/// If the grid proves `start` and `goal` separated, the ids of the obstacles
/// forming the wall around the start's region (sorted by map order). `Err`
/// when the budget's deadline passes or its cancel flag is set first.
pub fn separating_wall(
    scene: &Scene,
    start: &Point,
    goal: &Point,
    budget: &Budget,
) -> Result<Option<Vec<ObstacleId>>, NoPathReason> {
    let mut meter = budget.meter(CELLS_PER_CHECK);
    let b = scene.map().bounds;
    let (nx, ny) = grid_cells(scene);
    let (cw, ch) = (b.width() / nx as f64, b.height() / ny as f64);
    let corner = |ix: usize, iy: usize| Point::new(b.min.x + ix as f64 * cw, b.min.y + iy as f64 * ch);
    let half_diag = 0.5 * cw.hypot(ch);
    // blocker[c] = the obstacle that swallows cell c, if any.
    let mut blocker: Vec<Option<u32>> = vec![None; nx * ny];
    for iy in 0..ny {
        for ix in 0..nx {
            meter.check()?;
            let corners = [corner(ix, iy), corner(ix + 1, iy), corner(ix, iy + 1), corner(ix + 1, iy + 1)];
            let center = corners[0] + Vector::new(0.5 * cw, 0.5 * ch);
            blocker[iy * nx + ix] = scene
                .near(&center, half_diag)
                .into_iter()
                .find(|&i| corners.iter().all(|c| scene.inflated()[i].contains(c)))
                .map(|i| i as u32);
        }
    }
    let cell_of = |p: &Point| {
        let ix = (((p.x - b.min.x) / cw) as usize).min(nx - 1);
        let iy = (((p.y - b.min.y) / ch) as usize).min(ny - 1);
        iy * nx + ix
    };
    let (s, g) = (cell_of(start), cell_of(goal));
    let mut reached = vec![false; nx * ny];
    let mut wall: Vec<u32> = Vec::new();
    let mut queue = VecDeque::from([s]);
    reached[s] = true;
    let mut meter = budget.meter(FILL_PER_CHECK);
    while let Some(c) = queue.pop_front() {
        meter.check()?;
        if c == g {
            return Ok(None);
        }
        let (ix, iy) = (c % nx, c / nx);
        let neighbours = [
            (ix > 0).then(|| c - 1),
            (ix + 1 < nx).then(|| c + 1),
            (iy > 0).then(|| c - nx),
            (iy + 1 < ny).then(|| c + nx),
        ];
        for n in neighbours.into_iter().flatten() {
            if reached[n] {
                continue;
            }
            match blocker[n] {
                Some(o) => wall.push(o),
                None => {
                    reached[n] = true;
                    queue.push_back(n);
                }
            }
        }
    }
    wall.sort_unstable();
    wall.dedup();
    Ok(Some(wall.into_iter().map(|i| scene.obstacle_id(i as usize).clone()).collect()))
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
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance, Map, Obstacle};
    use std::f64::consts::PI;

    fn ring_scene(gap: bool) -> Scene {
        // Twelve overlapping circles of radius 12 on a ring of radius 40.
        let obstacles = (0..12)
            .filter(|i| !(gap && *i == 0))
            .map(|i| {
                let phi = 2.0 * PI * i as f64 / 12.0;
                Obstacle {
                    id: ObstacleId::Int(i),
                    x: 100.0 + 40.0 * phi.cos(),
                    y: 100.0 + 40.0 * phi.sin(),
                    a: 12.0,
                    b: 12.0,
                    theta: 0.0,
                }
            })
            .collect();
        Scene::new(Map {
            name: "ring".into(),
            bounds: Bounds::from([0.0, 0.0, 200.0, 200.0]),
            safety_margin: 1.0,
            clearance: Clearance::Eq1,
            obstacles,
        })
        .unwrap()
    }

    #[test]
    fn a_closed_ring_separates_and_names_its_obstacles() {
        let s = ring_scene(false);
        let wall = separating_wall(&s, &Point::new(100.0, 100.0), &Point::new(5.0, 5.0), &Budget::default());
        let wall = wall.unwrap().unwrap();
        assert_eq!(wall, (0..12).map(ObstacleId::Int).collect::<Vec<_>>());
    }

    #[test]
    fn a_needle_thin_map_stays_within_the_cell_cap() {
        // 1 m wide and 2e9 m long: square cells would number 1.8e7.
        let wall = Obstacle { id: ObstacleId::Int(0), x: 0.5, y: 0.0, a: 3.0, b: 3.0, theta: 0.0 };
        let s = Scene::new(Map {
            name: "needle".into(),
            bounds: Bounds::from([0.0, -1e9, 1.0, 1e9]),
            safety_margin: 0.0,
            clearance: Clearance::Eq1,
            obstacles: vec![wall],
        })
        .unwrap();
        let (below, above) = (Point::new(0.5, -1e9 + 1.0), Point::new(0.5, 1e9 - 1.0));
        assert_eq!(grid_cells(&s), (1, MAX_CELLS));
        // The wall is 6 m tall, thinner than a stretched cell: not proven, but answered.
        assert_eq!(separating_wall(&s, &below, &above, &Budget::default()), Ok(None));
        let empty = Scene::new(Map { obstacles: Vec::new(), ..s.map().clone() }).unwrap();
        assert_eq!(separating_wall(&empty, &below, &above, &Budget::default()), Ok(None));
    }

    #[test]
    fn an_open_ring_is_not_separated() {
        let s = ring_scene(true);
        let budget = Budget::default();
        assert_eq!(separating_wall(&s, &Point::new(100.0, 100.0), &Point::new(5.0, 5.0), &budget), Ok(None));
    }
}
