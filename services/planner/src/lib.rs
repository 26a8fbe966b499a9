//! Coverage planning for Tankerino: the planner cores.
//!
//! Everything in this library is sans-IO: planners take a map, a start and
//! a cut width as values and return a path; they never read a clock, sleep,
//! spawn threads or touch files (the one exception, timing a plan for the
//! offline report, is [`report::plan_report`]). The planner service's shell
//! drives these cores.
//!
//! - [`clearance`]: where the mower's centre may be (the one clearance test).
//! - [`astar`]: shortest paths on the clearance grid, for transits.
//! - `scratch`: the searches' reusable costs, parents and open list.
//! - [`coverage`]: the [`CoveragePlanner`] trait, its errors and the
//!   planners by name ([`coverage::grid`], the thesis planner).
//! - [`moves`]: from path points to robot moves (turn, forward).
//! - [`metrics`]: scores of a path, as CONTRACT.md defines them.
//! - [`mission`]: the mission executor: manual and automatic mode, the
//!   plan driven one move at a time.
//! - [`service`]: the planner service's process shell.
//! - [`report`]: the `tankerino plan --json` report and the path CSV.

pub mod astar;
pub mod clearance;
pub mod coverage;
mod geom;
pub mod metrics;
pub mod mission;
pub mod moves;
pub mod report;
mod scratch;
pub mod service;

pub use coverage::{planner_by_name, CoveragePlanner, PlanError, DEFAULT_PLANNER, PLANNER_NAMES};
