//! D-TIG, the dynamic planner (paper section 4.2): the incremental replanner
//! of one flight ([`flight`]) and the flight simulator that drives it through
//! pop-up obstacles on a partially known map (Algorithm 2) or sensor-range
//! planning on an unknown map (Algorithm 3) ([`simulate()`]), and the same
//! flight with a static baseline planner replanning from scratch, for the
//! paper's APF and APPATT comparisons ([`baseline`]). What a vehicle knows,
//! by mode and sensor range, is one rule for all of them and for the
//! service's flights ([`knowledge`]).

pub mod baseline;
pub mod flight;
pub mod knowledge;
pub mod popups;
pub mod simulate;

pub use baseline::{fly_with_planner, BaselineFlight};
pub use flight::{Flight, FlightError, FlightParams, ObstacleChange, Replaced, Replan, ReplanKind, Update};
pub use knowledge::{Mode, Sensor};
pub use popups::{parse_popups_json, popups_across_path};
pub use simulate::{simulate, Outcome, Popup, ReplanEvent, Sensing, SimError, SimParams, SimResult, Trigger};
