//! Maps: bounds, safety margin and elliptic obstacles with ids, their
//! validation, and the JSON map file format (parsed from a string; reading
//! the file is the caller's business).
//!
//! The file format is fixed (other tools read it):
//! `{"name", "bounds": [xmin, ymin, xmax, ymax], "safety_margin", "start": [x, y],
//! "goal": [x, y], "obstacles": [{"id": str|int, "x", "y", "a", "b", "theta"}]}`.
//! Unknown fields (`family`, `seed`, `expect`, ...) are ignored.

use crate::geometry::{Ellipse, Point};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fmt;

/// An obstacle id as a map file spells it: an integer or a string. Integer 7
/// and string "7" are different ids.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ObstacleId {
    Int(i64),
    Str(String),
}

impl fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObstacleId::Int(i) => write!(f, "{i}"),
            ObstacleId::Str(s) => write!(f, "{s:?}"),
        }
    }
}

/// A real (uninflated) elliptic obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub id: ObstacleId,
    /// Centre, metres.
    pub x: f64,
    pub y: f64,
    /// Semi-axis along the obstacle's own x axis, metres.
    pub a: f64,
    /// Semi-axis along the obstacle's own y axis, metres.
    pub b: f64,
    /// Rotation, radians counter-clockwise from the world x axis.
    pub theta: f64,
}

impl Obstacle {
    pub fn ellipse(&self) -> Ellipse {
        Ellipse::new(Point::new(self.x, self.y), self.a, self.b, self.theta)
    }
}

/// The rectangle the vehicle must stay in, `[xmin, ymin, xmax, ymax]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 4]", into = "[f64; 4]")]
pub struct Bounds {
    pub min: Point,
    pub max: Point,
}

impl From<[f64; 4]> for Bounds {
    fn from(v: [f64; 4]) -> Self {
        Bounds { min: Point::new(v[0], v[1]), max: Point::new(v[2], v[3]) }
    }
}

impl From<Bounds> for [f64; 4] {
    fn from(b: Bounds) -> Self {
        [b.min.x, b.min.y, b.max.x, b.max.y]
    }
}

impl Bounds {
    /// Closed containment: the boundary itself is inside.
    pub fn contains(&self, p: &Point) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    pub fn width(&self) -> f64 {
        self.max.x - self.min.x
    }

    pub fn height(&self) -> f64 {
        self.max.y - self.min.y
    }

    /// The diagonal, the natural length scale of a map.
    pub fn diagonal(&self) -> f64 {
        self.width().hypot(self.height())
    }
}

/// A map without a query: what the service stores per map session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Map {
    #[serde(default)]
    pub name: String,
    pub bounds: Bounds,
    /// `r_safe` of Eq. 1, metres, added to both semi-axes of every obstacle.
    pub safety_margin: f64,
    pub obstacles: Vec<Obstacle>,
}

/// A map file: a map plus the start and goal of one query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFile {
    #[serde(flatten)]
    pub map: Map,
    #[serde(with = "point_array")]
    pub start: Point,
    #[serde(with = "point_array")]
    pub goal: Point,
}

/// Why a map or a query on it is not acceptable. Every variant names the
/// field or obstacle at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// The file is not JSON of the map format.
    #[error("malformed map file: {0}")]
    Malformed(String),
    /// A number is NaN or infinite.
    #[error("{field} is not a finite number")]
    NotFinite { field: String },
    /// `xmin >= xmax` or `ymin >= ymax`.
    #[error("bounds must have xmin < xmax and ymin < ymax")]
    EmptyBounds,
    #[error("safety_margin must be >= 0, got {0}")]
    NegativeMargin(f64),
    /// A semi-axis is zero or negative.
    #[error("obstacle {id}: semi-axis {axis} must be > 0, got {value}")]
    NonPositiveAxis { id: ObstacleId, axis: &'static str, value: f64 },
    #[error("obstacle id {0} is used more than once")]
    DuplicateId(ObstacleId),
    /// `start` or `goal` lies outside the bounds.
    #[error("{which} ({x}, {y}) is outside the bounds")]
    OutsideBounds { which: &'static str, x: f64, y: f64 },
    /// `start` or `goal` lies strictly inside an inflated obstacle.
    #[error("{which} ({x}, {y}) is inside inflated obstacle {id}")]
    InsideObstacle { which: &'static str, x: f64, y: f64, id: ObstacleId },
}

impl Map {
    /// Checks everything about the map itself (not a query on it).
    pub fn validate(&self) -> Result<(), MapError> {
        let bounds: [f64; 4] = self.bounds.into();
        for (value, name) in bounds.iter().zip(["xmin", "ymin", "xmax", "ymax"]) {
            finite(*value, || format!("bounds.{name}"))?;
        }
        if self.bounds.min.x >= self.bounds.max.x || self.bounds.min.y >= self.bounds.max.y {
            return Err(MapError::EmptyBounds);
        }
        finite(self.safety_margin, || "safety_margin".into())?;
        if self.safety_margin < 0.0 {
            return Err(MapError::NegativeMargin(self.safety_margin));
        }
        let mut seen = HashSet::with_capacity(self.obstacles.len());
        for o in &self.obstacles {
            validate_obstacle(o)?;
            if !seen.insert(&o.id) {
                return Err(MapError::DuplicateId(o.id.clone()));
            }
        }
        Ok(())
    }

    /// The obstacles inflated by the safety margin (Eq. 1), in map order.
    pub fn inflated_ellipses(&self) -> Vec<Ellipse> {
        self.obstacles.iter().map(|o| o.ellipse().inflated(self.safety_margin)).collect()
    }

    /// Checks a start or goal against the bounds and the inflated obstacles.
    /// A point on an inflated boundary is allowed: hugging is not entering.
    pub fn validate_endpoint(&self, which: &'static str, p: &Point) -> Result<(), MapError> {
        finite(p.x, || format!("{which}.x"))?;
        finite(p.y, || format!("{which}.y"))?;
        if !self.bounds.contains(p) {
            return Err(MapError::OutsideBounds { which, x: p.x, y: p.y });
        }
        for o in &self.obstacles {
            if o.ellipse().inflated(self.safety_margin).contains(p) {
                return Err(MapError::InsideObstacle { which, x: p.x, y: p.y, id: o.id.clone() });
            }
        }
        Ok(())
    }
}

/// Checks one obstacle's numbers.
pub fn validate_obstacle(o: &Obstacle) -> Result<(), MapError> {
    for (value, name) in [(o.x, "x"), (o.y, "y"), (o.a, "a"), (o.b, "b"), (o.theta, "theta")] {
        finite(value, || format!("obstacle {}: {name}", o.id))?;
    }
    for (value, axis) in [(o.a, "a"), (o.b, "b")] {
        if value <= 0.0 {
            return Err(MapError::NonPositiveAxis { id: o.id.clone(), axis, value });
        }
    }
    Ok(())
}

fn finite(value: f64, field: impl FnOnce() -> String) -> Result<(), MapError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(MapError::NotFinite { field: field() })
    }
}

impl MapFile {
    /// Parses and fully validates a map file (map, start and goal).
    pub fn from_json(text: &str) -> Result<MapFile, MapError> {
        let file: MapFile = serde_json::from_str(text).map_err(|e| MapError::Malformed(e.to_string()))?;
        file.validate()?;
        Ok(file)
    }

    pub fn validate(&self) -> Result<(), MapError> {
        self.map.validate()?;
        self.map.validate_endpoint("start", &self.start)?;
        self.map.validate_endpoint("goal", &self.goal)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a map serialises")
    }
}

mod point_array {
    use crate::geometry::Point;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(p: &Point, s: S) -> Result<S::Ok, S::Error> {
        [p.x, p.y].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Point, D::Error> {
        let [x, y] = <[f64; 2]>::deserialize(d)?;
        Ok(Point::new(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"{"name": "t", "bounds": [0, 0, 100, 100], "safety_margin": 2,
        "start": [5, 5], "goal": [95, 95], "family": "x",
        "obstacles": [{"id": 1, "x": 50, "y": 50, "a": 10, "b": 5, "theta": 0.3},
                      {"id": "tower", "x": 20, "y": 70, "a": 3, "b": 8, "theta": 0}]}"#;

    #[test]
    fn parses_int_and_string_ids_and_ignores_extra_fields() {
        let f = MapFile::from_json(SMALL).unwrap();
        assert_eq!(f.map.obstacles[0].id, ObstacleId::Int(1));
        assert_eq!(f.map.obstacles[1].id, ObstacleId::Str("tower".into()));
        assert_eq!(f.start, Point::new(5.0, 5.0));
        let again = MapFile::from_json(&f.to_json()).unwrap();
        assert_eq!(again, f);
    }

    fn with(edit: impl FnOnce(&mut MapFile)) -> Result<MapFile, MapError> {
        let mut f: MapFile = serde_json::from_str(SMALL).unwrap();
        edit(&mut f);
        f.validate().map(|_| f)
    }

    #[test]
    fn every_invalid_field_is_named() {
        let e = with(|f| f.map.obstacles[1].b = 0.0).unwrap_err();
        assert_eq!(e.to_string(), "obstacle \"tower\": semi-axis b must be > 0, got 0");
        let e = with(|f| f.map.obstacles[0].x = f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "obstacle 1: x is not a finite number");
        let e = with(|f| f.map.safety_margin = -1.0).unwrap_err();
        assert!(matches!(e, MapError::NegativeMargin(_)));
        let e = with(|f| f.map.obstacles[1].id = ObstacleId::Int(1)).unwrap_err();
        assert_eq!(e, MapError::DuplicateId(ObstacleId::Int(1)));
        let e = with(|f| f.goal = Point::new(101.0, 5.0)).unwrap_err();
        assert!(matches!(e, MapError::OutsideBounds { which: "goal", .. }));
        let e = with(|f| f.start = Point::new(50.0, 52.0)).unwrap_err();
        assert_eq!(e.to_string(), "start (50, 52) is inside inflated obstacle 1");
        let e = with(|f| f.map.bounds.max.x = 0.0).unwrap_err();
        assert_eq!(e, MapError::EmptyBounds);
        let e = with(|f| f.start.y = f64::INFINITY).unwrap_err();
        assert_eq!(e.to_string(), "start.y is not a finite number");
    }

    #[test]
    fn start_on_the_inflated_boundary_is_allowed() {
        // Obstacle 1 inflated: a = 12 along theta = 0.3.
        let (s, c) = 0.3f64.sin_cos();
        let r = 12.0 * (1.0 + 1e-12);
        with(|f| f.start = Point::new(50.0 + r * c, 50.0 + r * s)).unwrap();
    }

    #[test]
    fn malformed_json_is_an_error_not_a_panic() {
        assert!(matches!(MapFile::from_json("{"), Err(MapError::Malformed(_))));
        assert!(matches!(MapFile::from_json(r#"{"bounds": [0, 0, 1]}"#), Err(MapError::Malformed(_))));
    }
}
