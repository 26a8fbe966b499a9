//! The serial link's wire format, shared by the firmware and the gateway.
//!
//! A frame on the wire is `COBS(payload ++ CRC-32(payload) as little-endian
//! bytes) ++ 0x00`. The payload is a bincode encoding (standard
//! configuration) of a [`HostFrame`] (host to device) or a [`DeviceFrame`]
//! (device to host). The zero byte only ever appears as the delimiter, so a
//! reader that sees garbage resynchronises at the next zero.

mod cobs;
mod codec;
mod crc;
mod messages;

pub use cobs::{cobs_decode_in_place, cobs_encode, cobs_max_encoded_len};
pub use codec::{decode_frame, encode_frame, FrameDecoder, FrameError};
pub use crc::{crc32, crc32_by_nibbles};
pub use messages::*;

/// Largest payload (before CRC and COBS) of any frame.
pub const MAX_PAYLOAD: usize = 112;
/// Largest frame on the wire, delimiter included.
pub const MAX_FRAME: usize = MAX_PAYLOAD + 4 + (MAX_PAYLOAD + 4) / 254 + 2;
