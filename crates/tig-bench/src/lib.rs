//! tig-bench: the benchmark harnesses behind `tig bench`, as a library so
//! they have unit tests and the command line only parses flags, prints and
//! writes files.
//!
//! Every timed path is checked in the same run (the exact verifier, or the
//! simulator's step check), so a bench cannot report a fast planner that
//! returns wrong paths.
//!
//! # Layout
//! - [`stats`]: the quantile and median every harness (and `tig loadgen`)
//!   uses.
//! - [`timing`]: `tig bench` (static): S-TIG plan and verify time per map
//!   family and over the scaling series.
//! - [`dynamic`]: `tig bench dynamic`: D-TIG replan time per event and the
//!   unknown-map flown length over the known-map S-TIG length.
//! - [`paper`]: `tig bench paper`: the paper's cases C1-C32 (section 5.3,
//!   tables 2-4) with every planner, and their text, CSV, JSON and SVG.
//! - [`suite`]: `tig bench suite`: every planner on N seeded maps per family
//!   and hard family, against the exact optimum, with the targets S-TIG is
//!   held to.
//! - [`clearance`]: `tig bench clearance`: the offset clearance model
//!   against Eq. 1 on the suite's maps.
//!
//! The long harnesses report how far they are through a [`Progress`] the
//! caller supplies (the command line's progress bar); the crate itself
//! draws nothing.

pub mod clearance;
pub mod dynamic;
pub mod paper;
pub mod stats;
pub mod suite;
pub mod timing;

use tig_core::geometry::Point;

/// Points as JSON arrays `[[x, y], ...]`.
pub fn points_json(points: &[Point]) -> serde_json::Value {
    serde_json::Value::Array(points.iter().map(|p| serde_json::json!([p.x, p.y])).collect())
}

/// How far a long harness is, told to whoever shows it (`tig bench` draws a
/// progress bar on a terminal). The harnesses call it from their worker
/// threads, hence `Sync`; `()` shows nothing.
pub trait Progress: Sync {
    /// `units` more units of work (maps, cases) are ahead.
    fn add_total(&self, units: u64);
    /// One unit is done; `what` names it (its family, case or map).
    fn done(&self, what: &str);
}

impl Progress for () {
    fn add_total(&self, _units: u64) {}
    fn done(&self, _what: &str) {}
}
