//! The firmware core of the robot's body (the Arduino Mega): what runs
//! below the serial line.
//!
//! `#![no_std]` and allocation-free, generic over the HAL traits in [`hal`],
//! so the same code runs on the board, in the simulator and in tests.
//!
//! - [`link`]: the serial wire format (COBS frames, CRC-32, bincode
//!   payloads) and the messages both sides speak. It is the only definition
//!   of what crosses the serial line; the gateway uses it too.
//! - [`device`]: the device side of the protocol: idempotent receiver with
//!   cached answers, boot epoch, dead-man switch, the rules of the motion
//!   queue, periodic reports.
//! - [`control`]: the command executor: straight moves by encoder ticks with
//!   a loop that balances the two motors, turns on the spot, lidar scans,
//!   and a short queue of motions that follow one another without stopping.
//! - [`hal`]: the hardware traits and the robot's physical parameters.
//!
//! Nothing here reads a clock: the current time comes in as a value.
#![no_std]
#![forbid(unsafe_code)]

pub mod control;
pub mod device;
pub mod hal;
pub mod link;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

#[cfg(test)]
extern crate std;
