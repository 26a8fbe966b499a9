//! The localizer: estimates the robot's pose and publishes it.
//!
//! - [`estimator`]: what every estimator takes and gives, and the choice by
//!   name (`mcl`, the default, or `odometry`).
//! - [`mcl`]: Monte Carlo localization fusing the encoders, the range
//!   sensors against the map and the magnetometer (sans-IO).
//! - [`odometry`]: the thesis' dead reckoning from the wheel encoders, a
//!   sans-IO estimator with a growing covariance.
//! - [`field`]: the map as a signed distance field, with ray casting.
//! - [`lawn`]: the camera's lawn sightings (an edge, lawn beyond, not
//!   lawn) and how the filter weighs them against the zones' outlines.
//! - [`compass`]: online calibration of the magnetometer.
//! - [`sensors`]: where the range sensors sit and how noisy they are
//!   (`tankerino_model::sensors`, re-exported).
//! - [`timing`]: update-time statistics (`tankerino_model::stats`,
//!   re-exported).
//! - [`service`]: the process shell: sensor reports in, poses out, and the
//!   last estimate persisted so that a restart resumes where it was.
//!
//! The rule that keeps motion inside the lawn given the pose's covariance,
//! and says when to stop and re-localize, is `tankerino_map::safety` (the
//! planner already depends on the map crate).

pub mod compass;
pub mod estimator;
pub mod field;
pub mod lawn;
pub mod mcl;
pub mod odometry;
pub mod sensors;
pub mod service;
pub mod timing;
