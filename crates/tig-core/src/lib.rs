//! tig-core: the pure Tangent Intersection Guidance planning core.
//!
//! Plain synchronous functions over immutable values: no async runtime, RPC
//! framework, file, network or thread. Its `Cargo.toml` has none of those
//! dependencies and its `clippy.toml` forbids the standard library's file,
//! network, process and thread calls, so "the core is pure" is checked by the
//! compiler and the linter, not kept by convention. The `tig` binary and the
//! gRPC service (the root package, `tig-planner`) depend on this crate.
//!
//! # Layout
//! - [`geometry`]: points, rotated ellipses and their queries, the tolerance policy.
//! - [`map`]: maps, obstacles with ids, validation, the JSON map format.
//! - [`scene`]: a validated map prepared for planning (inflated ellipses, grid index).
//! - [`planner`]: the planner interface, S-TIG (paper section 4.1), the
//!   baselines and the connectivity proof of "no path".
//! - [`smoothing`]: collision-checked quadratic Bezier smoothing (section 4.3).
//! - [`metrics`]: length, turning, clearance (section 5.2).
//! - [`verify`]: the exact collision check every returned path passes.
//! - [`pipeline`]: plan, verify, smooth, verify, measure: the one entry point for front ends.
//! - [`dynamic`]: D-TIG (section 4.2): the incremental replanner and the flight simulator.
//! - [`mapgen`]: seeded random maps of the paper's families.
//! - [`svg`]: pictures of maps and paths.

pub mod dynamic;
pub mod geometry;
pub mod map;
pub mod mapgen;
pub mod metrics;
pub mod numeric;
pub mod pipeline;
pub mod planner;
pub mod scene;
pub mod smoothing;
pub mod svg;
pub mod verify;
