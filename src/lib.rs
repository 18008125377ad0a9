//! tig-planner: Tangent Intersection Guidance path planning for delivery UAVs.
//!
//! The crate is a pure planning core (no async runtime, network or file I/O)
//! plus the `tig` command line in `main.rs`.
//!
//! # Layout
//! - [`geometry`]: points, rotated ellipses and their queries, the tolerance policy.
//! - [`map`]: maps, obstacles with ids, validation, the JSON map format.
//! - [`scene`]: a validated map prepared for planning (inflated ellipses, grid index).
//! - [`planner`]: the planner interface and S-TIG (paper section 4.1).
//! - [`smoothing`]: collision-checked quadratic Bezier smoothing (section 4.3).
//! - [`metrics`]: length, turning, clearance (section 5.2).
//! - [`verify`]: the exact collision check every returned path passes.
//! - [`mapgen`]: seeded random maps of the paper's families.
//! - [`svg`]: pictures of maps and paths.

pub mod geometry;
pub mod map;
pub mod mapgen;
pub mod scene;
pub mod svg;
pub mod verify;
