//! The tolerance policy, in one place.
//!
//! Three numbers govern every robustness decision in the crate:
//!
//! * [`TANGENT_GROWTH`]: tangents, waypoints and smoothing targets are computed
//!   on ellipses grown by this fraction of their semi-axes. A tangent to the
//!   exact ellipse grazes it, and rounding then makes the strict inside test
//!   report that the segment "hits" its own obstacle; against the slightly
//!   grown ellipse the tangent misses the exact one by a margin that dwarfs
//!   rounding (1e-7 of a 10 km axis is 1 mm, of a 0.1 m axis 10 nm).
//! * The planner's clearance test is the strict interior of the exact inflated
//!   ellipse: touching is clear, entering is not.
//! * [`COLLISION_DEPTH_M`]: the verifier only calls a path colliding when it
//!   enters an inflated ellipse by more than this depth (1e-6 m), so that
//!   honest tangency never counts as a collision while any real cut does.

/// Relative growth of the semi-axes for tangent and waypoint construction.
pub const TANGENT_GROWTH: f64 = 1e-7;

/// Penetration depth beyond which the verifier reports a collision, metres.
pub const COLLISION_DEPTH_M: f64 = 1e-6;

/// Two points closer than this (relative to the scene's scale) are the same
/// point for the planner's duplicate checks.
pub const SAME_POINT_REL: f64 = 1e-9;
