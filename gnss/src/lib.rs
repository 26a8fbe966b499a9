//! GNSS positioning where a receiver is fitted (an RTK receiver on a second
//! serial port; the default robot, the thesis hardware, has none).
//!
//! Sans-IO, like the link's cores: bytes or true positions and the time go
//! in, fixes or sentences come out; the service that owns the serial port
//! does the I/O.
//!
//! - [`nmea`]: the receiver's NMEA 0183 stream line by line. `GGA`
//!   sentences (decoded by the `nmea` crate, checksum checked) become
//!   [`Reading`]s in the garden's frame; every malformed line is refused
//!   and counted by kind ([`NmeaStats`]), and the stream goes on at the
//!   next line.
//! - [`datum`]: latitude and longitude to metres east and north of the
//!   garden's datum, on the local tangent plane (millimetres over a
//!   garden), and back.
//! - [`sim`]: the simulated receiver: from the true position, the time and
//!   the sky the garden leaves open (a house, trees), its fix type (RTK
//!   fixed about 2 cm, float 0.2 to 0.5 m, single 2 m, none), its
//!   time-correlated error and its dropouts, written as the `GGA` sentences
//!   a receiver sends.

pub mod datum;
pub mod nmea;
pub mod sim;

pub use datum::Datum;
pub use nmea::{Fix, NmeaReader, NmeaStats, Quality, Reading};
pub use sim::{Obstruction, SimReceiver, SimReceiverConfig};
