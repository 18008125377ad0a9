//! Maps: bounds, safety margin and elliptic obstacles with ids, their
//! validation, and the JSON map file format (parsed from a string; reading
//! the file is the caller's business).
//!
//! The file format is fixed (other tools read it):
//! `{"name", "bounds": [xmin, ymin, xmax, ymax], "safety_margin", "start": [x, y],
//! "goal": [x, y], "obstacles": [{"id": str|int, "x", "y", "a", "b", "theta"}]}`.
//! Unknown fields (`family`, `seed`, `expect`, ...) are ignored.
//!
//! The ranges every map must keep (shared by the CLI, the file format and
//! the service, which all validate here):
//!
//! - every coordinate (bounds, obstacle centres, start, goal) within
//!   `|v| <=` [`MAX_COORD_M`] (1e9 m): squares stay far from overflow and one
//!   unit in the last place stays below 1e-6 m, the verifier's penetration
//!   tolerance, which would be meaningless at 1e15 m;
//! - each side of the bounds at least [`MIN_BOUNDS_SIDE_M`] (1 m), so the
//!   grids sized from the bounds (the scene's index, the no-path proof, A*)
//!   have cells of a sane size;
//! - semi-axes in [[`MIN_SEMI_AXIS_M`], [`MAX_SEMI_AXIS_M`]] (1 mm to 1e9 m),
//!   the safety margin in [0, [`MAX_SAFETY_MARGIN_M`]] (1e9 m);
//! - every id (obstacle names here; map, flight and vehicle ids in the
//!   service) is 1 to [`MAX_ID_BYTES`] (128) bytes of UTF-8 without control
//!   characters ([`validate_id`]). Messages echo at most [`ECHO_CHARS`]
//!   characters of any value a client sent ([`echo`]).

use crate::geometry::{Ellipse, Point};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fmt;

/// Largest absolute value of any coordinate (bounds, obstacle centre,
/// start, goal), metres.
pub const MAX_COORD_M: f64 = 1e9;
/// Shortest side of the bounds, metres.
pub const MIN_BOUNDS_SIDE_M: f64 = 1.0;
/// Smallest semi-axis of an obstacle, metres.
pub const MIN_SEMI_AXIS_M: f64 = 1e-3;
/// Largest semi-axis of an obstacle, metres.
pub const MAX_SEMI_AXIS_M: f64 = 1e9;
/// Largest safety margin, metres.
pub const MAX_SAFETY_MARGIN_M: f64 = 1e9;
/// Longest id (obstacle name, map, flight, vehicle or request id), bytes.
pub const MAX_ID_BYTES: usize = 128;
/// Characters of a client's value an error message echoes at most.
pub const ECHO_CHARS: usize = 64;

/// `value` as an error message may echo it: at most [`ECHO_CHARS`]
/// characters (then "..."), control characters escaped, so a message stays
/// small and printable whatever the client sent.
///
/// ```
/// use tig_core::map::echo;
/// assert_eq!(echo("yard"), "yard");
/// assert_eq!(echo(&"x".repeat(1000)), format!("{}...", "x".repeat(64)));
/// assert_eq!(echo("a\nb"), "a\\nb");
/// ```
pub fn echo(value: &str) -> String {
    let mut out = String::new();
    for (i, c) in value.chars().enumerate() {
        if i == ECHO_CHARS {
            out.push_str("...");
            break;
        }
        if c.is_control() {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    out
}

/// A number as a message shows it: plainly when it reads well, in
/// scientific notation when it is tiny or huge (`1e300` prints as 301
/// digits otherwise).
pub fn short(v: f64) -> String {
    if v == 0.0 || (1e-4..1e9).contains(&v.abs()) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The one id rule: 1 to [`MAX_ID_BYTES`] bytes of UTF-8 (a `&str` is)
/// without control characters. `field` names the id in the error (for
/// example `map_id`, or `obstacle "x..."` for a name in a map).
pub fn validate_id(field: &str, value: &str) -> Result<(), MapError> {
    let problem = if value.is_empty() {
        "is empty".to_string()
    } else if value.len() > MAX_ID_BYTES {
        format!("is {} bytes, more than {MAX_ID_BYTES}", value.len())
    } else if value.chars().any(char::is_control) {
        "contains a control character".to_string()
    } else {
        return Ok(());
    };
    Err(MapError::InvalidId { field: field.to_string(), shown: echo(value), problem })
}

/// An obstacle id as a map file spells it: an integer or a string. Integer 7
/// and string "7" are different ids. Ordered numbers before names, numbers by
/// value and names by their characters (Rust's `str` order): the order every
/// list of obstacles an answer names is sorted in.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ObstacleId {
    Int(i64),
    Str(String),
}

impl fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObstacleId::Int(i) => write!(f, "{i}"),
            ObstacleId::Str(s) => write!(f, "{:?}", echo(s)),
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

/// What the safety margin promises: how far a path keeps from the real
/// obstacles.
///
/// The default is `offset` (issue 13): an operator reads "safety margin 3 m"
/// as a promise, and only `offset` keeps it. `eq1` stays selectable
/// everywhere and is what `tig bench paper` pins, so the paper's tables stay
/// reproducible. The default is this one attribute; the map file, the CLI,
/// the service and the Python client all follow it. (Maps the service stored
/// before the flip were planned under `eq1` and keep it: the store's schema
/// 2 migration records the model of every stored map.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clearance {
    /// Every point of every returned path is at least `safety_margin` from
    /// every real ellipse (the offset curve of the obstacle at that
    /// distance), checked exactly by the verifier.
    #[default]
    Offset,
    /// The paper's Eq. 1: the path stays out of the ellipse with semi-axes
    /// `a + r`, `b + r`, which near the tips of an elongated ellipse is
    /// closer than `r` to it. The paper's tables are reproduced with it.
    Eq1,
}

impl Clearance {
    fn is_default(&self) -> bool {
        *self == Clearance::default()
    }

    /// The name the map file, the CLI and the answers use.
    pub fn name(self) -> &'static str {
        match self {
            Clearance::Offset => "offset",
            Clearance::Eq1 => "eq1",
        }
    }
}

impl fmt::Display for Clearance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Clearance {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "offset" => Ok(Clearance::Offset),
            "eq1" => Ok(Clearance::Eq1),
            other => Err(format!("unknown clearance model \"{}\": expected offset or eq1", echo(other))),
        }
    }
}

/// A map without a query: what the service stores per map session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Map {
    #[serde(default)]
    pub name: String,
    pub bounds: Bounds,
    /// `r_safe`, metres: the clearance every path keeps from every obstacle,
    /// in the sense `clearance` gives it.
    pub safety_margin: f64,
    /// How the margin is kept; the default ([`Clearance::default`],
    /// `offset`) for a file without the field, which is also how a map with
    /// the default is written (so the generators' pinned output stays the
    /// same bytes). Files written before the field existed read as `offset`
    /// too: the same obstacles, the margin kept as a promise. Records that
    /// must not change meaning when the default does (the service's store
    /// and its export) write the field always.
    #[serde(default, skip_serializing_if = "Clearance::is_default")]
    pub clearance: Clearance,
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
    /// A side of the bounds is shorter than [`MIN_BOUNDS_SIDE_M`].
    #[error("bounds: the {side} is {} m, less than the minimum of {MIN_BOUNDS_SIDE_M} m", short(*.value))]
    BoundsTooSmall { side: &'static str, value: f64 },
    /// A number lies outside its documented range (see the module docs).
    #[error("{field} is {}, outside the allowed range [{}, {}]", short(*.value), short(*.min), short(*.max))]
    OutOfRange { field: String, value: f64, min: f64, max: f64 },
    /// An id breaks the id rule ([`validate_id`]); `shown` is the id as
    /// [`echo`] shortens it.
    #[error("{field} \"{shown}\" {problem}: an id is 1 to {MAX_ID_BYTES} bytes of UTF-8 without control characters")]
    InvalidId { field: String, shown: String, problem: String },
    #[error("safety_margin must be >= 0, got {}", short(*.0))]
    NegativeMargin(f64),
    /// A semi-axis is zero or negative.
    #[error("obstacle {id}: semi-axis {axis} must be > 0, got {}", short(*.value))]
    NonPositiveAxis { id: ObstacleId, axis: &'static str, value: f64 },
    #[error("obstacle id {0} is used more than once")]
    DuplicateId(ObstacleId),
    /// `start` or `goal` lies outside the bounds.
    #[error("{which} ({}, {}) is outside the bounds", short(*.x), short(*.y))]
    OutsideBounds { which: &'static str, x: f64, y: f64 },
    /// `start` or `goal` lies strictly inside an inflated obstacle.
    #[error("{which} ({}, {}) is inside inflated obstacle {id}", short(*.x), short(*.y))]
    InsideObstacle { which: &'static str, x: f64, y: f64, id: ObstacleId },
}

impl Map {
    /// Checks everything about the map itself (not a query on it).
    pub fn validate(&self) -> Result<(), MapError> {
        let bounds: [f64; 4] = self.bounds.into();
        for (value, name) in bounds.iter().zip(["xmin", "ymin", "xmax", "ymax"]) {
            finite(*value, || format!("bounds.{name}"))?;
        }
        for (value, name) in bounds.iter().zip(["xmin", "ymin", "xmax", "ymax"]) {
            in_range(*value, -MAX_COORD_M, MAX_COORD_M, || format!("bounds.{name}"))?;
        }
        if self.bounds.min.x >= self.bounds.max.x || self.bounds.min.y >= self.bounds.max.y {
            return Err(MapError::EmptyBounds);
        }
        for (value, side) in [(self.bounds.width(), "width"), (self.bounds.height(), "height")] {
            if value < MIN_BOUNDS_SIDE_M {
                return Err(MapError::BoundsTooSmall { side, value });
            }
        }
        finite(self.safety_margin, || "safety_margin".into())?;
        if self.safety_margin < 0.0 {
            return Err(MapError::NegativeMargin(self.safety_margin));
        }
        in_range(self.safety_margin, 0.0, MAX_SAFETY_MARGIN_M, || "safety_margin".into())?;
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

/// Checks one obstacle's id and numbers.
pub fn validate_obstacle(o: &Obstacle) -> Result<(), MapError> {
    if let ObstacleId::Str(name) = &o.id {
        validate_id("obstacle id", name)?;
    }
    for (value, name) in [(o.x, "x"), (o.y, "y"), (o.a, "a"), (o.b, "b"), (o.theta, "theta")] {
        finite(value, || format!("obstacle {}: {name}", o.id))?;
    }
    for (value, name) in [(o.x, "x"), (o.y, "y")] {
        in_range(value, -MAX_COORD_M, MAX_COORD_M, || format!("obstacle {}: {name}", o.id))?;
    }
    for (value, axis) in [(o.a, "a"), (o.b, "b")] {
        if value <= 0.0 {
            return Err(MapError::NonPositiveAxis { id: o.id.clone(), axis, value });
        }
        in_range(value, MIN_SEMI_AXIS_M, MAX_SEMI_AXIS_M, || format!("obstacle {}: {axis}", o.id))?;
    }
    Ok(())
}

fn in_range(value: f64, min: f64, max: f64, field: impl FnOnce() -> String) -> Result<(), MapError> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(MapError::OutOfRange { field: field(), value, min, max })
    }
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
    fn ids_sort_numbers_before_names_each_in_natural_order() {
        let mut ids = vec![
            ObstacleId::Str("b".into()),
            ObstacleId::Int(10),
            ObstacleId::Str("7".into()),
            ObstacleId::Int(-3),
            ObstacleId::Str("a".into()),
            ObstacleId::Int(2),
        ];
        ids.sort();
        let want = [
            ObstacleId::Int(-3),
            ObstacleId::Int(2),
            ObstacleId::Int(10),
            ObstacleId::Str("7".into()),
            ObstacleId::Str("a".into()),
            ObstacleId::Str("b".into()),
        ];
        assert_eq!(ids, want);
    }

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
    fn degenerate_scales_are_refused_naming_the_field() {
        let field = |r: Result<MapFile, MapError>| match r.unwrap_err() {
            MapError::OutOfRange { field, .. } => field,
            MapError::BoundsTooSmall { side, .. } => format!("bounds {side}"),
            e => panic!("unexpected {e}"),
        };
        // A bounds side a fraction of a millimetre wide (the no-path grid once
        // asked for tens of GB for it).
        assert_eq!(field(with(|f| f.map.bounds.max.x = 1e-4)), "bounds width");
        assert_eq!(field(with(|f| f.map.bounds = Bounds::from([0.0, 0.0, 100.0, 0.5]))), "bounds height");
        let e = with(|f| f.map.bounds.max.x = 1e-4).unwrap_err();
        assert_eq!(e.to_string(), "bounds: the width is 0.0001 m, less than the minimum of 1 m");
        // Bounds whose squares overflow.
        assert_eq!(field(with(|f| f.map.bounds.max.x = 1e308)), "bounds.xmax");
        assert_eq!(field(with(|f| f.map.bounds.min.y = -1e308)), "bounds.ymin");
        assert_eq!(field(with(|f| f.map.bounds.min.x = -1e10)), "bounds.xmin");
        // Scales that make the 1e-6 m tolerance meaningless or the grids absurd.
        assert_eq!(field(with(|f| f.map.obstacles[0].a = 1e-300)), "obstacle 1: a");
        assert_eq!(field(with(|f| f.map.obstacles[1].b = 1e308)), "obstacle \"tower\": b");
        assert_eq!(field(with(|f| f.map.obstacles[0].x = 1e300)), "obstacle 1: x");
        assert_eq!(field(with(|f| f.map.obstacles[0].y = -2e9)), "obstacle 1: y");
        assert_eq!(field(with(|f| f.map.safety_margin = 1e300)), "safety_margin");
        let e = with(|f| f.map.safety_margin = 1e300).unwrap_err();
        assert_eq!(e.to_string(), "safety_margin is 1e300, outside the allowed range [0, 1e9]");
        // NaN and infinities are still named as such.
        let e = with(|f| f.map.bounds.max.y = f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "bounds.ymax is not a finite number");
        let e = with(|f| f.map.obstacles[0].a = f64::INFINITY).unwrap_err();
        assert_eq!(e.to_string(), "obstacle 1: a is not a finite number");
        // The edges of the ranges are allowed.
        with(|f| f.map.obstacles[0].a = MIN_SEMI_AXIS_M).unwrap();
        with(|f| f.map.bounds = Bounds::from([-MAX_COORD_M, -MAX_COORD_M, MAX_COORD_M, MAX_COORD_M]))
            .unwrap();
        // A 1 m high map passes; only the goal (95, 95) is then outside it.
        let e = with(|f| f.map.bounds = Bounds::from([0.0, 4.5, 100.0, 5.5])).unwrap_err();
        assert!(matches!(e, MapError::OutsideBounds { which: "goal", .. }), "{e}");
    }

    #[test]
    fn ids_follow_one_rule_and_errors_echo_them_short() {
        assert!(validate_id("map_id", "yard 7 \u{e9}t\u{e9}").is_ok());
        assert!(validate_id("map_id", &"x".repeat(MAX_ID_BYTES)).is_ok());
        let long = "x".repeat(1 << 20);
        let e = validate_id("map_id", &long).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("map_id \"{}...\" is 1048576 bytes, more than 128", "x".repeat(64))),
            "{msg}"
        );
        assert!(msg.len() < 300, "{} bytes", msg.len());
        let e = validate_id("flight_id", "").unwrap_err();
        assert!(e.to_string().starts_with("flight_id \"\" is empty"), "{e}");
        let e = validate_id("vehicle_id", "a\nb").unwrap_err();
        assert!(e.to_string().starts_with("vehicle_id \"a\\nb\" contains a control character"), "{e}");
        // An obstacle name in a map file follows the same rule.
        let e = with(|f| f.map.obstacles[1].id = ObstacleId::Str(long.clone())).unwrap_err();
        assert!(matches!(&e, MapError::InvalidId { field, .. } if field == "obstacle id"), "{e}");
        assert!(e.to_string().len() < 300);
        let e = with(|f| f.map.obstacles[1].id = ObstacleId::Str("bell\u{7}".into())).unwrap_err();
        assert!(matches!(e, MapError::InvalidId { .. }), "{e}");
        let e = with(|f| f.map.obstacles[1].id = ObstacleId::Str(String::new())).unwrap_err();
        assert!(matches!(e, MapError::InvalidId { .. }), "{e}");
        // Multi-byte characters are cut at a character, never inside one.
        assert_eq!(echo(&"\u{e9}".repeat(100)), format!("{}...", "\u{e9}".repeat(64)));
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
