//! The model the Tankerino processes share and do not send to each other:
//! facts about the robot and helpers that several services would
//! otherwise each write for themselves. What crosses a process boundary
//! is `tankerino-ipc-types`' job, what crosses the serial line the
//! firmware's `link`; this crate holds what every side computes alike.
//!
//! - [`robot`]: the wheels' geometry and the device's timing that the
//!   firmware and the host agree on (available without the standard
//!   library, for the firmware).
//! - [`angle`]: headings wrapped into one turn.
//! - [`battery`]: the pack's voltage against its charge, what the wheels,
//!   the blade and the electronics draw, how the dock charges.
//! - [`sensors`]: where the five ultrasonic sensors and the lidar sit, what
//!   a reading means and how noisy the estimators take it to be.
//! - [`stats`]: a histogram of durations with percentiles, and the nearest
//!   rank percentile of a sorted sample.
//! - [`link`]: the serial link's counters, one definition for the gateway
//!   that counts them and the services that show them.
//! - [`line_faults`]: one direction of the serial line with injected
//!   faults (drops, bit flips, duplicates, reordering, delays, split
//!   frames, stray bytes), paced at the baud rate, seeded: one model for
//!   the simulator and for the link's tests and benchmark.
//!
//! Without the default `std` feature only [`robot`] is built, and the crate
//! is `no_std`.

#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

#[cfg(feature = "std")]
pub mod angle;
#[cfg(feature = "std")]
pub mod battery;
#[cfg(feature = "std")]
pub mod line_faults;
#[cfg(feature = "std")]
pub mod link;
pub mod robot;
#[cfg(feature = "std")]
pub mod sensors;
#[cfg(feature = "std")]
pub mod stats;
