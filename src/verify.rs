//! The exact geometric check every returned path goes through: a polyline is
//! valid when it stays inside the bounds and never enters an inflated
//! obstacle by more than [`COLLISION_DEPTH_M`].
//!
//! It deliberately tests every obstacle by brute force instead of using the
//! scene's grid, so that it also catches a bug in the index the planners use.

use crate::geometry::tolerance::COLLISION_DEPTH_M;
use crate::geometry::{Point, SegmentHit};
use crate::scene::Scene;

/// Why a polyline fails verification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("segment {segment} enters inflated obstacle {obstacle_id} (from t = {t_in:.6} to {t_out:.6})")]
    Collision { segment: usize, obstacle_idx: usize, obstacle_id: String, t_in: f64, t_out: f64 },
    #[error("vertex {vertex} ({x}, {y}) is outside the bounds")]
    OutOfBounds { vertex: usize, x: f64, y: f64 },
    #[error("vertex {vertex} is not a finite point")]
    NotFinite { vertex: usize },
}

/// Checks a polyline; `Ok` means collision-free and inside the bounds.
pub fn verify_polyline(scene: &Scene, path: &[Point]) -> Result<(), Violation> {
    let b = scene.map().bounds;
    for (vertex, p) in path.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(Violation::NotFinite { vertex });
        }
        let tol = COLLISION_DEPTH_M;
        if p.x < b.min.x - tol || p.x > b.max.x + tol || p.y < b.min.y - tol || p.y > b.max.y + tol {
            return Err(Violation::OutOfBounds { vertex, x: p.x, y: p.y });
        }
    }
    // Shrinking both semi-axes by the allowed depth is the inflated ellipse
    // minus (about) a band of that depth: entering the shrunk ellipse means
    // entering the inflated one by more than the depth.
    let shrunk: Vec<_> =
        scene.inflated().iter().map(|e| e.inflated(-COLLISION_DEPTH_M.min(0.5 * e.a.min(e.b)))).collect();
    for (segment, w) in path.windows(2).enumerate() {
        for (obstacle_idx, e) in shrunk.iter().enumerate() {
            if let SegmentHit::Enters { t_in, t_out } = e.segment_hit(&w[0], &w[1]) {
                return Err(Violation::Collision {
                    segment,
                    obstacle_idx,
                    obstacle_id: scene.obstacle_id(obstacle_idx).to_string(),
                    t_in,
                    t_out,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Map, Obstacle, ObstacleId};

    fn one_circle() -> Scene {
        let o = Obstacle { id: ObstacleId::Int(7), x: 50.0, y: 50.0, a: 10.0, b: 10.0, theta: 0.0 };
        Scene::new(Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 0.0,
            obstacles: vec![o],
        })
        .unwrap()
    }

    #[test]
    fn grazing_is_fine_but_a_micrometre_cut_is_not() {
        let s = one_circle();
        let graze = [Point::new(0.0, 60.0), Point::new(100.0, 60.0)];
        assert_eq!(verify_polyline(&s, &graze), Ok(()));
        let shallow = [Point::new(0.0, 60.0 - 5e-7), Point::new(100.0, 60.0 - 5e-7)];
        assert_eq!(verify_polyline(&s, &shallow), Ok(()));
        let cut = [Point::new(0.0, 60.0 - 2e-6), Point::new(100.0, 60.0 - 2e-6)];
        assert!(matches!(verify_polyline(&s, &cut), Err(Violation::Collision { obstacle_idx: 0, .. })));
    }

    #[test]
    fn leaving_the_bounds_is_reported() {
        let s = one_circle();
        let out = [Point::new(1.0, 1.0), Point::new(1.0, -1.0)];
        assert!(matches!(verify_polyline(&s, &out), Err(Violation::OutOfBounds { vertex: 1, .. })));
    }
}
