//! Scenes, curves and random raw paths shared by the smoother's tests.

use crate::geometry::{cross, Ellipse, Point, QuadBezier, Vector};
use crate::scene::Scene;
use proptest::prelude::*;
use std::f64::consts::PI;

/// A scene from `(x, y, a, b, theta)` obstacles (real, uninflated).
pub(super) fn scene(bounds: [f64; 4], margin: f64, obstacles: &[(f64, f64, f64, f64, f64)]) -> Scene {
    crate::scene::test_scene_in(bounds, margin, obstacles)
}

/// Independent of the triangle test: whether any of `n + 1` evenly spaced
/// points of the curve lies inside an inflated ellipse by more than
/// rounding.
pub(super) fn dense_sampling_collides(scene: &Scene, curve: &QuadBezier, n: usize) -> bool {
    (0..=n).any(|i| {
        let p = curve.eval(i as f64 / n as f64);
        scene.shapes().iter().any(|e| e.implicit(&p) < 1.0 - 1e-9)
    })
}

pub(super) fn symmetric(corner: Point, u: Vector, v: Vector, c: f64) -> QuadBezier {
    QuadBezier { p0: corner - u * c, p1: corner, p2: corner + v * c }
}

/// Candidate legs for random raw paths: to a random point; past the
/// tangent point of a random obstacle; or around an obstacle the way a
/// tangent planner goes, turning where two of its tangents meet. The last
/// is what makes naive smoothing collide.
#[derive(Debug, Clone)]
pub(super) enum Step {
    To(f64, f64),
    Tangent { obstacle: usize, left: bool, beyond: f64 },
    Wrap { obstacle: usize, left: bool, sweep_rad: f64, beyond_m: f64 },
}

pub(super) fn arb_step() -> impl Strategy<Value = Step> {
    prop_oneof![
        1 => (0.0..300.0f64, 0.0..300.0f64).prop_map(|(x, y)| Step::To(x, y)),
        1 => (0usize..100, any::<bool>(), 1.0..1.5f64)
            .prop_map(|(obstacle, left, beyond)| Step::Tangent { obstacle, left, beyond }),
        3 => (0usize..100, any::<bool>(), 0.2..1.8f64, 1.0..60.0f64)
            .prop_map(|(obstacle, left, sweep_rad, beyond_m)| Step::Wrap { obstacle, left, sweep_rad, beyond_m }),
    ]
}

/// The unit tangent of `e`'s boundary at eccentric angle `phi`, in the
/// direction of increasing `phi`.
fn boundary_tangent(e: &Ellipse, phi: f64) -> Vector {
    (e.local_to_world(&Vector::new(-e.a * phi.sin(), e.b * phi.cos())) - e.center).normalize()
}

/// The next waypoints for one step from `p`, before any clearance check.
fn step_targets(s: &Scene, p: Point, step: &Step) -> Vec<Point> {
    match *step {
        Step::To(x, y) => vec![Point::new(x, y)],
        Step::Tangent { obstacle, left, beyond } => {
            let e = s.shapes()[obstacle % s.n_shapes()].grown(1e-6);
            let Some(t) = e.tangent_points(&p) else { return vec![] };
            vec![p + ((if left { t.left } else { t.right }) - p) * beyond]
        }
        Step::Wrap { obstacle, left, sweep_rad, beyond_m } => {
            let e = s.shapes()[obstacle % s.n_shapes()].grown(1e-6);
            let Some(t) = e.tangent_points(&p) else { return vec![] };
            let t1 = if left { t.left } else { t.right };
            let d1 = (t1 - p).normalize();
            // Keep going round the way the first tangent travels.
            let phi1 = e.eccentric_angle(&t1);
            let sense = if boundary_tangent(&e, phi1).dot(&d1) > 0.0 { 1.0 } else { -1.0 };
            let phi2 = phi1 + sense * sweep_rad;
            let t2 = e.boundary_point(phi2);
            let d2 = boundary_tangent(&e, phi2) * sense;
            let denom = cross(&d1, &d2);
            if denom.abs() < 1e-9 {
                return vec![];
            }
            let corner = p + d1 * (cross(&(t2 - p), &d2) / denom);
            vec![corner, t2 + d2 * beyond_m]
        }
    }
}

/// A raw path whose every leg `scene.is_clear` accepts, built by keeping
/// only the candidate legs that are clear and stay in the bounds.
pub(super) fn clear_zigzag(s: &Scene, start: Point, steps: &[Step]) -> Vec<Point> {
    let mut path = vec![start];
    let b = s.map().bounds;
    for step in steps {
        for q in step_targets(s, *path.last().unwrap(), step) {
            let p = *path.last().unwrap();
            if !(b.contains(&q) && q != p && s.is_clear(&p, &q)) {
                break;
            }
            path.push(q);
        }
    }
    path
}

pub(super) fn obstacle_strategy() -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
    (20.0..280.0f64, 20.0..280.0f64, 1.0..30.0f64, 1.0..30.0f64, -PI..PI)
}
