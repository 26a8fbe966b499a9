//! The mapper: keeps the occupancy grid (free / occupied / unknown), the
//! visited (mowed) layer and the explored layer, updated from range
//! readings with each sensor's inverse model and from the cutting disk
//! swept along the estimated path; records the explored and visited
//! percentages over time; publishes the layers as tiles and persists them
//! (PNG layers and a metadata file) so that a restart loses nothing.
//!
//! - [`grid`]: the layers and their sans-IO update rules.
//! - [`sensors`]: where each range sensor sits on the robot (the shared
//!   sensor model, `tankerino_model::sensors`).
//! - [`persist`]: the layers as PNG images with a JSON metadata file.
//! - [`service`]: the process shell: pairs each report with its own pose,
//!   publishes tiles, saves on a thread of its own.

pub mod grid;
pub mod persist;
pub mod sensors;
pub mod service;
