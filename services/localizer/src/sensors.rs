//! The robot's range sensors as the estimators model them: where each sits,
//! what a reading means, how noisy it is. The model is
//! [`tankerino_model::sensors`], shared with the simulator and the mapper;
//! it is re-exported here, with [`wrap`], for code that names it through
//! the localizer.

pub use tankerino_model::angle::wrap;
pub use tankerino_model::sensors::*;
