//! The simulator: the virtual Arduino of sim mode.
//!
//! It runs the real firmware core ([`tankerino_firmware::device::Device`])
//! against a simulated differential-drive robot in a garden loaded from a
//! map, and exposes the firmware's serial side on a pseudo-terminal that the
//! serial gateway opens exactly as it would open `/dev/ttyACM0`. It keeps
//! the ground truth (true pose, mowed cells, collisions, the firmware's
//! execution log) and publishes it, so a mission's report says how well the
//! robot really did, not what it believed.
//!
//! - [`world`]: the true garden: obstacles, clearance, ray casting.
//! - [`robot`]: wheel and body physics.
//! - [`noise`]: the sensor and actuator noise models.
//! - [`faults`]: the `--faults` spec: what the serial line injects, each
//!   direction a `tankerino_model::line_faults::FaultyLine`, board resets
//!   and lifts.
//! - [`board`]: the HAL traits implemented on the simulated robot.
//! - [`body`]: the pack, the dock's contacts, the rain and lift sensors.
//! - [`camera`]: the forward-and-down camera, rendering what it sees of an
//!   owner's garden from the true pose.
//! - [`truth`]: ground-truth accounting; [`garden_truth`]: its part on an
//!   owner's garden (no-go areas, off limits, the blade, each zone cut).
//! - [`gnss`]: the RTK receiver, where one is fitted, its NMEA on a
//!   pseudo-terminal of its own.
//! - [`pty`]: the pseudo-terminal.
//! - [`service`]: the process shell (clock, pty and iceoryx2 I/O).

pub mod board;
pub mod body;
pub mod camera;
pub mod faults;
pub mod garden_truth;
pub mod gnss;
pub mod noise;
pub mod pty;
pub mod robot;
pub mod service;
pub mod truth;
pub mod world;
