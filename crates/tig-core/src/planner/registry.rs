//! Every planner by its CLI name, in one place: `tig plan --planner NAME`,
//! the bench and the conformance test all select planners here.

use super::{AStar, Apf, Appatt, Planner, Prm, RrtStar, STig, STigParams, TangentGraph, Variant};

/// The selectable names, S-TIG (the default) first.
pub const PLANNER_NAMES: [&str; 10] = [
    "s-tig",
    "s-tig-paper",
    "astar",
    "prm",
    "prm-shortcut",
    "rrt-star",
    "rrt-star-shortcut",
    "tangent-graph",
    "appatt",
    "apf",
];

/// The planner with its default parameters, or `None` for an unknown name.
pub fn planner_by_name(name: &str) -> Option<Box<dyn Planner + Send + Sync>> {
    Some(match name {
        "s-tig" => Box::new(STig::default()),
        "s-tig-paper" => {
            Box::new(STig { params: STigParams { variant: Variant::Paper, ..STigParams::default() } })
        }
        "astar" => Box::new(AStar::default()),
        "prm" => Box::new(Prm::default()),
        "prm-shortcut" => Box::new(Prm::shortcut()),
        "rrt-star" => Box::new(RrtStar::default()),
        "rrt-star-shortcut" => Box::new(RrtStar::shortcut()),
        "tangent-graph" => Box::new(TangentGraph::default()),
        "appatt" => Box::new(Appatt),
        "apf" => Box::new(Apf::default()),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_selects_the_planner_of_that_name() {
        for name in PLANNER_NAMES {
            assert_eq!(planner_by_name(name).unwrap().name(), name);
        }
        assert!(planner_by_name("dijkstra").is_none());
    }
}
