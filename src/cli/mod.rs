//! Subcommands of the `tig` binary.

pub mod bench;
pub mod gen;
pub mod plan;
pub mod simulate;

use tig_planner::geometry::Point;

/// Points as JSON arrays `[[x, y], ...]`.
pub fn points_json(points: &[Point]) -> serde_json::Value {
    serde_json::Value::Array(points.iter().map(|p| serde_json::json!([p.x, p.y])).collect())
}
