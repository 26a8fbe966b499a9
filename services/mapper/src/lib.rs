//! The mapper: keeps the occupancy grid (free / occupied / unknown), the
//! visited (mowed) layer and the explored layer, updated from range
//! readings with each sensor's inverse model and from the cutting disk
//! swept along the estimated path; records the explored and visited
//! percentages over time; publishes the layers as tiles and persists them
//! (PNG layers and a metadata file) so that a restart loses nothing.
//!
//! The layers and their saved form are the `tankerino-map-layers` crate,
//! which the reports read too; they are re-exported here.
//!
//! - [`grid`]: the layers and their sans-IO update rules.
//! - [`persist`]: the layers as PNG images with a JSON metadata file.
//! - [`service`]: the process shell: pairs each report with its own pose,
//!   publishes tiles, saves on a thread of its own.

pub use tankerino_map_layers::{grid, persist};
pub mod service;
