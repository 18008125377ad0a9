//! Pop-up obstacles: the POPUPS file format (parsed from a string) and seeded
//! pop-up scenarios that drop obstacles across a planned path, as in the
//! paper's partially known experiments (Fig. 19-22, table 4).
//!
//! The file is `{"popups": [{"id", "x", "y", "a", "b", "theta", "appear_at_s": t}
//! or {..., "appear_within_m": d}]}`: a pop-up appears `t` seconds after
//! take-off, or when the vehicle comes within `d` metres of its inflated
//! boundary.

use super::simulate::{Popup, Trigger};
use crate::geometry::{Point, Vector};
use crate::map::{MapFile, Obstacle, ObstacleId};
use crate::planner::{Budget, Planner, STig};
use crate::scene::Scene;
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PopupsFile {
    popups: Vec<PopupEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PopupEntry {
    id: ObstacleId,
    x: f64,
    y: f64,
    a: f64,
    b: f64,
    theta: f64,
    appear_at_s: Option<f64>,
    appear_within_m: Option<f64>,
}

/// Parses a POPUPS file; errors name the pop-up at fault.
pub fn parse_popups_json(text: &str) -> Result<Vec<Popup>, String> {
    let file: PopupsFile = serde_json::from_str(text).map_err(|e| format!("malformed pop-ups file: {e}"))?;
    file.popups
        .into_iter()
        .map(|p| {
            let trigger = match (p.appear_at_s, p.appear_within_m) {
                (Some(t), None) if t.is_finite() && t >= 0.0 => Trigger::AtTime(t),
                (None, Some(d)) if d.is_finite() && d >= 0.0 => Trigger::WithinDistance(d),
                (Some(_), None) => return Err(format!("pop-up {}: appear_at_s must be a number >= 0", p.id)),
                (None, Some(_)) => {
                    return Err(format!("pop-up {}: appear_within_m must be a number >= 0", p.id))
                }
                _ => {
                    return Err(format!(
                        "pop-up {}: give exactly one of appear_at_s and appear_within_m",
                        p.id
                    ))
                }
            };
            Ok(Popup {
                obstacle: Obstacle { id: p.id, x: p.x, y: p.y, a: p.a, b: p.b, theta: p.theta },
                trigger,
            })
        })
        .collect()
}

/// `n` pop-ups spread evenly along the S-TIG path of `file`, each a 12 x 6 m
/// ellipse set across the path, appearing when the vehicle is `range_m` from
/// it. Pop-ups that would cover the start's sensor circle or the goal are left
/// out, so the list may be shorter than `n`; none when there is no path.
pub fn popups_across_path(file: &MapFile, range_m: f64, n: usize) -> Vec<Popup> {
    let Ok(scene) = Scene::new(file.map.clone()) else { return Vec::new() };
    let Ok(plan) = STig::default().plan(&scene, file.start, file.goal, &Budget::default()) else {
        return Vec::new();
    };
    let total = crate::metrics::length(&plan.waypoints);
    let mut out = Vec::new();
    for k in 1..=n {
        let (p, dir) = point_at(&plan.waypoints, total * k as f64 / (n + 1) as f64);
        let o = Obstacle {
            id: ObstacleId::Str(format!("popup-{k}")),
            x: p.x,
            y: p.y,
            a: 12.0,
            b: 6.0,
            theta: dir.y.atan2(dir.x) + 1.2,
        };
        let inflated = o.ellipse().inflated(file.map.safety_margin);
        if inflated.signed_distance(&file.start) > range_m + 5.0 && inflated.signed_distance(&file.goal) > 5.0
        {
            out.push(Popup { obstacle: o, trigger: Trigger::WithinDistance(range_m) });
        }
    }
    out
}

/// The point at arc length `s` along `path` and the unit direction there.
fn point_at(path: &[Point], s: f64) -> (Point, Vector) {
    let mut left = s;
    for w in path.windows(2) {
        let d = w[1] - w[0];
        let len = d.norm();
        if len >= left && len > 0.0 {
            return (w[0] + d * (left / len), d / len);
        }
        left -= len;
    }
    let n = path.len();
    (path[n - 1], (path[n - 1] - path[n - 2]).normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn popups_need_exactly_one_trigger() {
        let ok = r#"{"popups": [{"id": "p1", "x": 1, "y": 2, "a": 3, "b": 4, "theta": 0, "appear_at_s": 5},
                                {"id": 7, "x": 1, "y": 2, "a": 3, "b": 4, "theta": 0, "appear_within_m": 60}]}"#;
        let p = parse_popups_json(ok).unwrap();
        assert_eq!(p[0].trigger, Trigger::AtTime(5.0));
        assert_eq!(p[1].trigger, Trigger::WithinDistance(60.0));
        let both = r#"{"popups": [{"id": 1, "x": 1, "y": 2, "a": 3, "b": 4, "theta": 0, "appear_at_s": 5, "appear_within_m": 1}]}"#;
        assert!(parse_popups_json(both).unwrap_err().contains("exactly one"));
        let neg = r#"{"popups": [{"id": 1, "x": 1, "y": 2, "a": 3, "b": 4, "theta": 0, "appear_at_s": -1}]}"#;
        assert!(parse_popups_json(neg).unwrap_err().contains("appear_at_s"));
        assert!(parse_popups_json(r#"{"popups": [{"id": 1}]}"#).unwrap_err().starts_with("malformed"));
    }
}
