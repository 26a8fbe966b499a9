//! The serial gateway: the only process that owns the serial port.
//!
//! It turns command requests into frames, delivers them reliably (send
//! window, retransmission with backoff, matching every answer to its ID,
//! heartbeats that keep the firmware armed) and publishes the robot's
//! sensor reports and the commands' outcomes.
//!
//! - [`host`]: the host side of the link protocol, a sans-IO state machine.
//! - [`codes`]: the firmware's outcome and refusal codes as the ones
//!   `tankerino-ipc-types` defines for a command's status.
//! - [`service`]: the process shell (serial port and iceoryx2 I/O).

pub mod codes;
pub mod host;
pub mod service;
