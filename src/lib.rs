//! tig-planner: Tangent Intersection Guidance path planning for delivery UAVs.
//!
//! The crate is a pure planning core (no async runtime, network or file I/O)
//! plus the `tig` command line in `main.rs`.
//!
//! # Layout
//! - [`geometry`]: points, rotated ellipses and their queries, the tolerance policy.
//! - [`map`]: maps, obstacles with ids, validation, the JSON map format.
//! - [`scene`]: a validated map prepared for planning (inflated ellipses, grid index).
//! - [`planner`]: the planner interface, S-TIG (paper section 4.1) and the
//!   connectivity proof of "no path".
//! - [`smoothing`]: collision-checked quadratic Bezier smoothing (section 4.3).
//! - [`metrics`]: length, turning, clearance (section 5.2).
//! - [`verify`]: the exact collision check every returned path passes.
//! - [`pipeline`]: plan, verify, smooth, verify, measure: the one entry point for front ends.
//! - [`dynamic`]: D-TIG (section 4.2): the incremental replanner and the flight simulator.
//! - [`mapgen`]: seeded random maps of the paper's families.
//! - [`svg`]: pictures of maps and paths.
//! - [`service`]: the gRPC service (`tig serve`): versioned map sessions,
//!   planning, flights replanned by D-TIG and their event streams. The only
//!   module that knows of tokio and tonic; it calls the core above.

pub mod dynamic;
pub mod geometry;
pub mod map;
pub mod mapgen;
pub mod metrics;
pub mod pipeline;
pub mod planner;
pub mod scene;
pub mod service;
pub mod smoothing;
pub mod svg;
pub mod verify;
