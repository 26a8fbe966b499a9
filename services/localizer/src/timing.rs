//! Update-time statistics: the service times each estimator update and
//! keeps the durations in a [`Histogram`] with percentiles. The histogram
//! is [`tankerino_model::stats`]', shared with the mapper; it is
//! re-exported here for code that names it through the localizer.

pub use tankerino_model::stats::{Histogram, TimingSummary, BINS, BIN_US};
