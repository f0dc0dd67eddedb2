//! The planner registry: every built-in planner by its [`PlannerKind`], in one table.
//!
//! The wire enum names the kinds (`PlannerKind::as_str`: `astar`, `paper`; its `u8` travels in a
//! `PlanRequest`); [`planner`] maps a kind to its implementation with default settings. The
//! planner service, the CLI, the studies and the benches look planners up here and nowhere else.

use srs_msgs::PlannerKind;

use crate::astar::AStarPlanner;
use crate::paper::PaperPlanner;
use crate::plan::Planner;

/// Every built-in planner kind.
pub const PLANNER_KINDS: [PlannerKind; 2] = [PlannerKind::Paper, PlannerKind::Astar];

/// Names accepted by [`planner_by_name`], one per kind of [`PLANNER_KINDS`].
pub const PLANNER_NAMES: [&str; 2] = [PLANNER_KINDS[0].as_str(), PLANNER_KINDS[1].as_str()];

/// The planner of `kind`, with default settings.
pub fn planner(kind: PlannerKind) -> Box<dyn Planner> {
    match kind {
        PlannerKind::Paper => Box::new(PaperPlanner::default()),
        PlannerKind::Astar => Box::new(AStarPlanner::default()),
    }
}

/// The kind named `name` (`paper`, `astar`).
pub fn kind_by_name(name: &str) -> Option<PlannerKind> {
    PLANNER_KINDS.into_iter().find(|k| k.as_str() == name)
}

/// The planner named `name` (`paper`, `astar`) with default settings.
pub fn planner_by_name(name: &str) -> Option<Box<dyn Planner>> {
    kind_by_name(name).map(planner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_registered_under_its_name() {
        for kind in PLANNER_KINDS {
            assert_eq!(planner(kind).name(), kind.as_str());
            assert_eq!(kind_by_name(kind.as_str()), Some(kind));
            assert_eq!(PlannerKind::from_u8(kind as u8), Some(kind));
        }
        assert_eq!(PLANNER_NAMES, ["paper", "astar"]);
        assert!(kind_by_name("rrt").is_none());
    }
}
