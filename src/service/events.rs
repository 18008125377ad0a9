//! What the domain tells about flights: the published [`FlightEvent`]s, the
//! reason a flight is blocked, and the [`FlightView`] of a flight as it is
//! now. Plain values: the stream adapters and the conversion module turn
//! them into proto at the edge.

use super::planning::named_obstacles;
use std::fmt;
use std::sync::Arc;
use tig_core::dynamic::Replan;
use tig_core::geometry::Point;
use tig_core::map::ObstacleId;
use tig_core::planner::NoPathReason;

/// What a flight knows of its map: the core's rule ([`tig_core::dynamic::knowledge`]).
pub use tig_core::dynamic::Mode;

/// Why a flight cannot go on.
#[derive(Debug, Clone)]
pub enum Blocked {
    /// The goal cannot be reached on what the flight knows.
    NoPath(NoPathReason),
    /// The vehicle is inside an inflated obstacle.
    VehicleInside(ObstacleId),
}

impl Blocked {
    /// The obstacles the reason names.
    pub fn obstacles(&self) -> &[ObstacleId] {
        match self {
            Blocked::NoPath(reason) => named_obstacles(reason),
            Blocked::VehicleInside(obstacle) => std::slice::from_ref(obstacle),
        }
    }
}

impl fmt::Display for Blocked {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Blocked::NoPath(reason) => write!(f, "{reason}"),
            Blocked::VehicleInside(obstacle) => {
                write!(f, "the vehicle is inside inflated obstacle {obstacle}")
            }
        }
    }
}

/// Two reasons are the same when a client cannot tell them apart: the same
/// kind, message and obstacles (a BLOCKED event goes out only for a new one).
impl PartialEq for Blocked {
    fn eq(&self, other: &Blocked) -> bool {
        let kind = |b: &Blocked| match b {
            Blocked::NoPath(reason) => Some(std::mem::discriminant(reason)),
            Blocked::VehicleInside(_) => None,
        };
        kind(self) == kind(other)
            && self.obstacles() == other.obstacles()
            && self.to_string() == other.to_string()
    }
}

/// Where a flight is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Active,
    Blocked,
    Ended,
}

/// What happened to a flight.
#[derive(Debug, Clone)]
pub enum EventKind {
    Started,
    Replanned(Replan),
    Blocked {
        reason: Blocked,
        blocked_by: Vec<ObstacleId>,
    },
    /// A blocked flight's path is clear again.
    Cleared,
    Ended,
}

/// The remaining raw and flyable paths, from the position to the goal.
#[derive(Debug, Clone)]
pub struct Paths {
    pub raw: Vec<Point>,
    pub flyable: Vec<Point>,
}

/// One published event of a flight.
#[derive(Debug, Clone)]
pub struct FlightEvent {
    pub kind: EventKind,
    pub flight_id: String,
    pub map_id: String,
    /// The map stream's number of the event (one sequence per map, shared
    /// by map changes and every flight on it; see [`super::feed`]).
    pub seq: u64,
    /// The map version the event was computed on.
    pub map_version: u64,
    pub phase: Phase,
    pub position: Point,
    /// STARTED, REPLANNED and CLEARED carry the new remaining paths.
    pub paths: Option<Paths>,
}

/// One event of a map's stream, numbered in the map's sequence.
#[derive(Debug, Clone)]
pub enum MapEvent {
    /// An event of one of the map's flights.
    Flight(Arc<FlightEvent>),
    /// The map reached `version` (an obstacle update or sensed obstacles).
    Updated { seq: u64, version: u64 },
    /// The map was deleted at `version`: the last event of its stream.
    Deleted { seq: u64, version: u64 },
}

impl MapEvent {
    /// The event's number in the map's sequence.
    pub fn seq(&self) -> u64 {
        match self {
            MapEvent::Flight(ev) => ev.seq,
            MapEvent::Updated { seq, .. } | MapEvent::Deleted { seq, .. } => *seq,
        }
    }
}

/// A flight as it is now, borrowed under its lock (see
/// `FlightSession::view`).
pub struct FlightView<'a> {
    pub flight_id: &'a str,
    pub map_id: &'a str,
    pub vehicle_id: &'a str,
    pub mode: Mode,
    pub phase: Phase,
    /// Set when the phase is BLOCKED.
    pub blocked: Option<&'a Blocked>,
    pub position: Point,
    pub goal: Point,
    pub raw_path: &'a [Point],
    pub flyable_path: &'a [Point],
    pub map_version: u64,
    /// The map-sequence number of the flight's last event.
    pub seq: u64,
    pub n_known_obstacles: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_reasons_are_the_same_when_a_client_cannot_tell_them_apart() {
        let covered = |id| Blocked::NoPath(NoPathReason::GoalCovered { obstacle: ObstacleId::Int(id) });
        assert_eq!(covered(1), covered(1));
        assert_ne!(covered(1), covered(2));
        assert_ne!(Blocked::VehicleInside(ObstacleId::Int(1)), covered(1));
        // The message shows a tenth of a metre: closer minima read the same.
        let minimum = |x| Blocked::NoPath(NoPathReason::LocalMinimum { x, y: 0.0 });
        assert_eq!(minimum(1.0), minimum(1.01));
        assert_ne!(minimum(1.0), minimum(1.2));
        // Same message, other obstacle: an id 7 is not the name "7".
        let named = Blocked::NoPath(NoPathReason::GoalCovered { obstacle: ObstacleId::Str("7".into()) });
        assert_ne!(named, covered(7));
        assert_eq!(
            Blocked::VehicleInside(ObstacleId::Int(3)).to_string(),
            "the vehicle is inside inflated obstacle 3"
        );
    }
}
