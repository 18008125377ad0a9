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
//! * The planner's clearance test ([`CLEAR_DEPTH_REL`]) is the interior of the
//!   exact inflated ellipse less a band of 1e-10 of its size: touching is
//!   clear, and so is leaving a boundary point outward, which rounding would
//!   otherwise turn into an "entry" of 1e-16.
//! * [`COLLISION_DEPTH_M`]: the verifier only calls a path colliding when it
//!   enters an inflated ellipse by more than this depth (1e-6 m), so that
//!   honest tangency never counts as a collision while any real cut does.

/// Relative growth of the semi-axes for tangent and waypoint construction.
pub const TANGENT_GROWTH: f64 = 1e-7;

/// A segment is blocked by an inflated ellipse only when it reaches below
/// `1 - CLEAR_DEPTH_REL` of the ellipse's implicit function (about 5e-11 of
/// the semi-axis deep): far below [`TANGENT_GROWTH`], far above rounding.
pub const CLEAR_DEPTH_REL: f64 = 1e-10;

/// Penetration depth beyond which the verifier reports a collision, metres.
pub const COLLISION_DEPTH_M: f64 = 1e-6;

/// Two points closer than this (relative to the scene's scale) are the same
/// point for the planner's duplicate checks.
pub const SAME_POINT_REL: f64 = 1e-9;
