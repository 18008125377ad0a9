//! tig-planner: Tangent Intersection Guidance path planning for delivery UAVs.

pub mod geometry;
pub mod map;
pub mod mapgen;
pub mod metrics;
pub mod planner;
pub mod scene;
pub mod smoothing;
pub mod svg;
pub mod verify;
