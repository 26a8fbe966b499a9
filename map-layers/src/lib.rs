//! The mapper's layers: the log-odds occupancy (free / occupied / unknown),
//! the visited (mowed) layer, the explored layer and the explored and
//! visited percentages over time, with their sans-IO update rules and their
//! saved form. The mapper service builds, publishes and saves them; the
//! offline report and the mission report read what it saved; the web
//! gateway and the report put the published tiles together again. No
//! service depends on another, so what they share lives here.
//!
//! - [`grid`]: the layers and their update rules (inverse sensor models
//!   over [`tankerino_model::sensors`]), the tiles they publish as.
//! - [`persist`]: the layers as PNG images with a JSON metadata file, and
//!   the metadata file's name in the mission state ([`persist::STATE_FILE`]).
//! - [`assembled`]: the map as a receiver of the tiles puts it together
//!   (every cell bit), its counts and its layer images, and the lossless
//!   cells image the report's map snapshots are kept in.

pub mod assembled;
pub mod grid;
pub mod persist;
