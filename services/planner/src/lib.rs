//! The planner service for Tankerino: the mission executor and its
//! process shell.
//!
//! The coverage algorithms (planners, A*, clearance, moves, metrics, the
//! plan report) live in `tankerino-coverage`; this crate drives them on a
//! mission.
//!
//! - [`day`]: the mower's day: when it mows, goes home, leaves the dock,
//!   and what it is doing (sans-IO).
//! - [`guard`]: the safety rule on the mission's straight moves (sans-IO).
//! - [`mission`]: the mission executor: manual and automatic mode, the
//!   plan driven move by move (a lane's straight steps following each
//!   other on the board), the errands to and from the dock (sans-IO).
//! - [`service`]: the planner service's process shell.

pub mod day;
pub mod guard;
pub mod mission;
pub mod service;

/// The planners by name, for callers that choose one (`tankerino sim`).
pub use tankerino_coverage::{
    planner_by_name, CoveragePlanner, PlanError, DEFAULT_PLANNER, PLANNER_NAMES,
};
