//! How lines and shapes are painted, and the colours: every preset and
//! palette is colour-blind-safe (Okabe and Ito's eight colours for the
//! presets, Paul Tol's "muted" scheme plus black for the planners, viridis
//! for orders in time), so no two things a reader must tell apart differ
//! only in red against green.

/// How a line or shape is painted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Stroke colour, any SVG colour (`"#d55e00"`, `"red"`).
    pub stroke: &'static str,
    /// Stroke width as a multiple of the picture's base width; 1-2 for paths.
    pub width: f64,
    pub dash: Dash,
    /// Opacity of the stroke, 0 (invisible) to 1.
    pub opacity: f64,
    /// Fill colour for closed shapes (circles, highlighted obstacles);
    /// `None` leaves them hollow. Lines ignore it.
    pub fill: Option<&'static str>,
    /// Opacity of the fill, 0 to 1.
    pub fill_opacity: f64,
}

/// Stroke pattern, scaled with the stroke width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// Each planner's colour, by [`crate::planner::PlannerKind::name`]: Paul
/// Tol's nine "muted" colours and black for the exact optimum. D-TIG is
/// S-TIG flying, so it shares S-TIG's colour; the two never share a picture.
const PLANNER_COLOURS: [(&str, &str); 11] = [
    ("s-tig", "#332288"),
    ("s-tig-paper", "#cc6677"),
    ("astar", "#117733"),
    ("prm", "#88ccee"),
    ("prm-shortcut", "#44aa99"),
    ("rrt-star", "#ddcc77"),
    ("rrt-star-shortcut", "#999933"),
    ("tangent-graph", "#000000"),
    ("appatt", "#882255"),
    ("apf", "#aa4499"),
    ("d-tig", "#332288"),
];

/// Viridis at eight stops, dark (first) to light (last): the colour of an
/// order in time, e.g. when an obstacle was sensed.
const SEQUENCE: [&str; 8] =
    ["#440154", "#46327e", "#365c8d", "#277f8e", "#1fa187", "#4ac16d", "#a0da39", "#fde725"];

impl Style {
    pub(super) const fn line(stroke: &'static str, width: f64) -> Style {
        Style { stroke, width, dash: Dash::Solid, opacity: 1.0, fill: None, fill_opacity: 0.0 }
    }

    /// The planner's raw waypoint path (vermillion).
    pub const RAW_PATH: Style = Style::line("#d55e00", 1.6);
    /// The smoothed path (blue).
    pub const SMOOTHED: Style = Style::line("#0072b2", 2.0);
    /// A flown trajectory: black and bold, the thing to see first.
    pub const TRAJECTORY: Style = Style::line("#000000", 3.0);
    /// The initial path before replanning (grey, dashed, faint).
    pub const INITIAL: Style = Style { dash: Dash::Dashed, opacity: 0.7, ..Style::line("#616161", 1.4) };
    /// A planned path not (yet) flown, e.g. the last plan of a flight that
    /// stopped short of the goal (reddish purple, dashed).
    pub const CORRECTED: Style = Style { dash: Dash::Dashed, ..Style::line("#cc79a7", 2.0) };
    /// A sensor range circle (sky blue, dotted, lightly filled).
    pub const SENSOR: Style = Style {
        dash: Dash::Dotted,
        fill: Some("#56b4e9"),
        fill_opacity: 0.08,
        ..Style::line("#0072b2", 1.2)
    };
    /// Pop-up obstacles that appear during a flight (orange).
    pub const POPUP: Style =
        Style { fill: Some("#e69f00"), fill_opacity: 0.6, ..Style::line("#a66f00", 1.0) };
    /// A ring around a turn: one tighter than the minimum turning radius, or
    /// the tightest turn when there is no minimum (reddish purple).
    pub const TURN_MARK: Style = Style::line("#cc79a7", 2.2);

    /// The planner's own colour (see `PLANNER_COLOURS`), the same in every
    /// picture; an unknown name gets dark grey, dotted.
    pub fn planner(name: &str) -> Style {
        match PLANNER_COLOURS.iter().find(|(n, _)| *n == name) {
            Some((_, colour)) => Style::line(colour, 1.8),
            None => Style::line("#555555", 1.8).with_dash(Dash::Dotted),
        }
    }

    /// The colour of step `k` of `n` in time order (viridis, dark first),
    /// filled: the first and the last of several steps always get the
    /// palette's two ends.
    pub fn sequence(k: usize, n: usize) -> Style {
        let last = SEQUENCE.len() - 1;
        let i = if n <= 1 { 0 } else { (k.min(n - 1) * last + (n - 1) / 2) / (n - 1) };
        Style { fill: Some(SEQUENCE[i]), fill_opacity: 0.85, ..Style::line("#333333", 0.6) }
    }

    pub fn with_width(self, width: f64) -> Style {
        Style { width, ..self }
    }

    pub fn with_dash(self, dash: Dash) -> Style {
        Style { dash, ..self }
    }

    pub fn with_opacity(self, opacity: f64) -> Style {
        Style { opacity, ..self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::PlannerKind;

    #[test]
    fn every_planner_has_its_own_colour() {
        let colours: Vec<&str> = PlannerKind::ALL.iter().map(|k| Style::planner(k.name()).stroke).collect();
        for (i, c) in colours.iter().enumerate() {
            assert!(!colours[..i].contains(c), "{} shares {c}", PlannerKind::ALL[i]);
            assert_eq!(Style::planner(PlannerKind::ALL[i].name()).dash, Dash::Solid);
        }
        assert_eq!(Style::planner("d-tig").stroke, Style::planner("s-tig").stroke);
        assert_eq!(Style::planner("no-such").dash, Dash::Dotted);
    }

    #[test]
    fn a_sequence_spans_the_palette_ends() {
        assert_eq!(Style::sequence(0, 1).fill, Some(SEQUENCE[0]));
        assert_eq!(Style::sequence(0, 13).fill, Some(SEQUENCE[0]));
        assert_eq!(Style::sequence(12, 13).fill, Some(SEQUENCE[7]));
        assert_eq!(Style::sequence(99, 13).fill, Some(SEQUENCE[7]));
        assert_eq!(Style::sequence(1, 2).fill, Some(SEQUENCE[7]));
        let steps: Vec<_> = (0..13).map(|k| Style::sequence(k, 13).fill).collect();
        assert!(steps.windows(2).all(|w| SEQUENCE.iter().position(|c| Some(*c) == w[0])
            <= SEQUENCE.iter().position(|c| Some(*c) == w[1])));
    }
}
