//! The small numeric routines the geometry, the planners, the smoother and
//! the map generator share, each written once (in the manner of parry's
//! `utils/`): a routine copied into two modules drifts.
//!
//! - [`quadrature`]: fixed Gauss-Legendre rules and the adaptive halving
//!   built on them (arc lengths of Bézier curves and ellipse arcs).
//! - [`golden`]: golden-section bracketing (clearance of a segment that
//!   enters an ellipse, the bitangent search's hidden roots).
//! - [`rng`]: the seeded generators (SplitMix64 for the sampling planners,
//!   xoshiro256** for map generation), the same on every platform.

pub mod golden;
pub mod quadrature;
pub mod rng;
pub mod trig;
