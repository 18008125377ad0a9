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
//! - [`geometry`]: points, rotated ellipses and their queries (segments,
//!   tangents, distance), the quadratic Bézier curve, triangle and
//!   bitangent queries, bounding boxes, the tolerance policy.
//! - [`numeric`]: the shared numeric routines, each written once:
//!   Gauss-Legendre quadrature, golden-section search, the seeded generators
//!   (SplitMix64, xoshiro256**), platform-independent `sin_cos`.
//! - [`map`]: maps, obstacles with ids, validation, the JSON map format.
//! - [`scene`]: a validated map prepared for planning (inflated ellipses, grid index).
//! - [`planner`]: the planner interface, S-TIG (paper section 4.1), the
//!   baselines, the exact tangent graph and the connectivity proof of "no path".
//! - [`smoothing`]: collision-checked quadratic Bézier smoothing (section 4.3),
//!   one concern per file (parameters, turns, cut search, clearance, polyline).
//! - [`metrics`]: length, turning, clearance (section 5.2).
//! - [`verify`]: the exact collision check every returned path passes.
//! - [`pipeline`]: plan, verify, smooth, verify, measure: the one entry point for front ends.
//! - [`dynamic`]: D-TIG (section 4.2): the incremental replanner and the flight simulator.
//! - [`mapgen`]: seeded random maps of the paper's families (families,
//!   placement, the reachability raster, the hard families).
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
