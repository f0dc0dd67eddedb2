//! Path planner of the SRS base station (paper §5, docs/algorithms.md#eq-6-primitives): motion
//! primitives of Eq. 6, the adaptive bounding box with exact collision tests, and two planners
//! behind [`Planner`]: [`PaperPlanner`] (`paper`, the greedy alternation of Fig. 6) and
//! [`AStarPlanner`] (`astar`, a bidirectional A* over a discretised (x, y, theta) lattice).
//! [`study`] runs the Fig. 7-8 study; [`svg`] draws a plan or a study.
//!
//! Pure and deterministic: no IPC, no clocks except the optional wall-clock limit of a request.
//! [`msgs`] converts the message contracts (plan request in, path out) for the `srs-planner`
//! service binary (package srs-planner-shell, `services/planner/shell`), which alone does IPC.
//!
//! ```
//! use srs_planner::{Planner, Problem, planner_by_name};
//! use srs_scenario::Scenario;
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/scenarios/fig9.toml");
//! let scenario = Scenario::load(path).unwrap();
//! let problem = Problem::from_scenario(&scenario).unwrap();
//! let plan = planner_by_name("astar").unwrap().plan(&problem).unwrap();
//! plan.verify(&problem).unwrap(); // every box collision-free, end within the goal tolerances
//! assert!(plan.poses.len() <= srs_planner::MAX_PATH_NODES);
//! let _svg = srs_planner::svg::plan_svg(&problem, Some(&plan), 800).unwrap();
//! ```

pub mod astar;
pub mod dubins;
pub mod geometry;
pub mod msgs;
pub mod paper;
mod plan;
pub mod registry;
pub mod study;
pub mod svg;

pub use astar::{AStarConfig, AStarPlanner};
pub use dubins::dubins_length;
pub use geometry::{Footprint, Pose, World, step_pose, wrap_angle};
pub use paper::{PaperConfig, PaperPlanner};
pub use plan::{Plan, PlanError, PlanSegment, Planner, Problem, VerifyError};
pub use registry::{PLANNER_KINDS, PLANNER_NAMES, kind_by_name, planner, planner_by_name};
pub use srs_msgs::{MAX_OBSTACLES, MAX_PATH_NODES, PlannerKind};

#[cfg(test)]
mod tests;
