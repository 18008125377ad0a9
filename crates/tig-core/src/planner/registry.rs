//! Every planner the project offers, in one list: the CLI's `--planner`, the
//! service's `PlannerKind`, the benches and the conformance test all select
//! planners through [`PlannerKind`], so a new planner is added here once.

use super::{AStar, Apf, Appatt, Planner, Prm, RrtStar, STig, STigParams, TangentGraph, Variant};
use std::fmt;
use std::str::FromStr;

/// A selectable planner with its default parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlannerKind {
    /// S-TIG ranked by cost so far plus Eq. 3 (the default).
    STig,
    /// S-TIG ranked by Eq. 3 exactly as printed in the paper.
    STigPaper,
    /// A* on an occupancy grid.
    AStar,
    /// Probabilistic roadmap.
    Prm,
    /// Probabilistic roadmap with shortcutting.
    PrmShortcut,
    /// RRT*.
    RrtStar,
    /// RRT* with shortcutting.
    RrtStarShortcut,
    /// The exact shortest path over bitangents and elliptic arcs.
    TangentGraph,
    /// The paper's APPATT baseline.
    Appatt,
    /// Artificial potential field.
    Apf,
}

impl PlannerKind {
    /// Every planner, S-TIG (the default) first: the order tables list them in.
    pub const ALL: [PlannerKind; 10] = [
        PlannerKind::STig,
        PlannerKind::STigPaper,
        PlannerKind::AStar,
        PlannerKind::Prm,
        PlannerKind::PrmShortcut,
        PlannerKind::RrtStar,
        PlannerKind::RrtStarShortcut,
        PlannerKind::TangentGraph,
        PlannerKind::Appatt,
        PlannerKind::Apf,
    ];

    /// The name on the command line and in answers; equal to the planner's
    /// own [`Planner::name`].
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::STig => "s-tig",
            PlannerKind::STigPaper => "s-tig-paper",
            PlannerKind::AStar => "astar",
            PlannerKind::Prm => "prm",
            PlannerKind::PrmShortcut => "prm-shortcut",
            PlannerKind::RrtStar => "rrt-star",
            PlannerKind::RrtStarShortcut => "rrt-star-shortcut",
            PlannerKind::TangentGraph => "tangent-graph",
            PlannerKind::Appatt => "appatt",
            PlannerKind::Apf => "apf",
        }
    }

    /// The S-TIG ranking of the two S-TIG kinds, `None` for a baseline. Front
    /// ends use it to build an S-TIG with their own parameters (alpha, the
    /// virtual margin, neighbour tangents), which only S-TIG takes.
    pub fn stig_variant(self) -> Option<Variant> {
        match self {
            PlannerKind::STig => Some(Variant::CostSoFar),
            PlannerKind::STigPaper => Some(Variant::Paper),
            _ => None,
        }
    }

    /// The planner with its default parameters.
    pub fn planner(self) -> Box<dyn Planner + Send + Sync> {
        match self {
            PlannerKind::STig => Box::new(STig::default()),
            PlannerKind::STigPaper => {
                Box::new(STig { params: STigParams { variant: Variant::Paper, ..STigParams::default() } })
            }
            PlannerKind::AStar => Box::new(AStar::default()),
            PlannerKind::Prm => Box::new(Prm::default()),
            PlannerKind::PrmShortcut => Box::new(Prm::shortcut()),
            PlannerKind::RrtStar => Box::new(RrtStar::default()),
            PlannerKind::RrtStarShortcut => Box::new(RrtStar::shortcut()),
            PlannerKind::TangentGraph => Box::new(TangentGraph::default()),
            PlannerKind::Appatt => Box::new(Appatt),
            PlannerKind::Apf => Box::new(Apf::default()),
        }
    }

    /// Every name, comma-separated, for error messages and help text.
    pub fn names() -> String {
        PlannerKind::ALL.map(PlannerKind::name).join(", ")
    }
}

impl fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A planner name that [`PlannerKind`] does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown planner {name:?} ({})", PlannerKind::names())]
pub struct UnknownPlanner {
    /// The name as given.
    pub name: String,
}

impl FromStr for PlannerKind {
    type Err = UnknownPlanner;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        PlannerKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| UnknownPlanner { name: name.into() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_selects_the_planner_of_that_name() {
        for kind in PlannerKind::ALL {
            assert_eq!(kind.name().parse::<PlannerKind>().unwrap().planner().name(), kind.name());
        }
        assert!("dijkstra".parse::<PlannerKind>().is_err());
    }

    #[test]
    fn an_unknown_name_is_named_with_the_list() {
        let e = "dijkstra".parse::<PlannerKind>().unwrap_err().to_string();
        assert!(e.starts_with("unknown planner \"dijkstra\" (s-tig, s-tig-paper, astar,"), "{e}");
    }
}
