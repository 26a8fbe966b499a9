//! Frame encoding and the streaming decoder.

use bincode::{Decode, Encode};

use super::cobs::{cobs_decode_in_place, cobs_encode};
use super::crc::crc32;
use super::{MAX_FRAME, MAX_PAYLOAD};

/// Why bytes did not make a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// More bytes than any frame has before a delimiter.
    Overflow,
    /// The COBS block was malformed.
    Framing,
    /// Too short to hold a CRC.
    Short,
    /// The CRC did not match.
    Crc,
    /// The payload did not decode as the expected message.
    Payload,
}

const CONFIG: bincode::config::Configuration = bincode::config::standard();

/// Encodes `msg` as a complete frame, delimiter included, into `out`, and
/// returns its length; `None` when the message or `out` is too large.
pub fn encode_frame<T: Encode>(msg: &T, out: &mut [u8]) -> Option<usize> {
    let mut raw = [0u8; MAX_PAYLOAD + 4];
    let n = bincode::encode_into_slice(msg, &mut raw[..MAX_PAYLOAD], CONFIG).ok()?;
    let crc = crc32(&raw[..n]).to_le_bytes();
    raw[n..n + 4].copy_from_slice(&crc);
    let len = cobs_encode(&raw[..n + 4], out)?;
    *out.get_mut(len)? = 0;
    Some(len + 1)
}

/// Decodes one COBS block (without its delimiter), checking the CRC.
pub fn decode_frame<T: Decode<()>>(block: &mut [u8]) -> Result<T, FrameError> {
    let n = cobs_decode_in_place(block).ok_or(FrameError::Framing)?;
    if n < 5 {
        return Err(FrameError::Short);
    }
    let (payload, crc) = block[..n].split_at(n - 4);
    let expected = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if crc32(payload) != expected {
        return Err(FrameError::Crc);
    }
    let (msg, used) =
        bincode::decode_from_slice(payload, CONFIG).map_err(|_| FrameError::Payload)?;
    if used != payload.len() {
        return Err(FrameError::Payload);
    }
    Ok(msg)
}

/// Collects bytes from the line into frames. Its buffer is fixed; a run of
/// bytes longer than any frame is discarded up to the next delimiter.
pub struct FrameDecoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            overflowed: false,
        }
    }

    /// Feeds one byte; at a delimiter returns the decoded frame or why the
    /// bytes before it were not one. Empty blocks (two zeros in a row) are
    /// skipped silently.
    pub fn push<T: Decode<()>>(&mut self, byte: u8) -> Option<Result<T, FrameError>> {
        if byte != 0 {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let len = core::mem::replace(&mut self.len, 0);
        if core::mem::replace(&mut self.overflowed, false) {
            return Some(Err(FrameError::Overflow));
        }
        if len == 0 {
            return None;
        }
        Some(decode_frame(&mut self.buf[..len]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::*;

    #[test]
    fn frames_round_trip() {
        let msgs = [
            HostFrame::Command {
                id: 7,
                board: 3,
                after: 6,
                command: Command::Forward { ticks: 27_200 },
            },
            HostFrame::Heartbeat { seq: 9 },
            HostFrame::Arm,
        ];
        let mut dec = FrameDecoder::new();
        for m in msgs {
            let mut out = [0u8; MAX_FRAME];
            let n = encode_frame(&m, &mut out).unwrap();
            assert_eq!(out[n - 1], 0);
            let mut got = None;
            for &b in &out[..n] {
                if let Some(r) = dec.push::<HostFrame>(b) {
                    got = Some(r);
                }
            }
            assert_eq!(got, Some(Ok(m)));
        }
    }

    #[test]
    fn commands_keep_their_numbers_on_the_wire() {
        // A command added later is appended, so an older board or host
        // reads the older ones as it always did.
        let cases: [(Command, &[u8]); 7] = [
            (Command::Forward { ticks: 1 }, &[0, 1]),
            (Command::Backward { ticks: 1 }, &[1, 1]),
            (
                Command::Turn {
                    left: true,
                    mdeg: 1,
                },
                &[2, 1, 1],
            ),
            (Command::Stop, &[3]),
            (Command::Scan, &[4]),
            (Command::Blade { on: false }, &[5, 0]),
            (Command::Blade { on: true }, &[5, 1]),
        ];
        for (command, expected) in cases {
            let mut buf = [0u8; 8];
            let n =
                bincode::encode_into_slice(command, &mut buf, bincode::config::standard()).unwrap();
            assert_eq!(&buf[..n], expected, "{command:?}");
        }
    }

    #[test]
    fn largest_frame_fits() {
        let f = DeviceFrame {
            epoch: u32::MAX,
            msg: DeviceMsg::Report(Report {
                seq: u32::MAX,
                time_ms: u64::MAX,
                ticks_left: i64::MIN,
                ticks_right: i64::MAX,
                ultrasonic_mm: [u16::MAX; 5],
                lidar_mm: u16::MAX,
                lidar_angle_mdeg: i32::MIN,
                heading_mdeg: i32::MIN,
                active_id: u64::MAX,
                flags: u32::MAX,
                battery_mv: u16::MAX,
                charge_ma: u16::MAX,
                pitch_mdeg: i32::MIN,
                roll_mdeg: i32::MIN,
            }),
        };
        let mut out = [0u8; MAX_FRAME];
        assert!(encode_frame(&f, &mut out).is_some());
    }

    #[test]
    fn bit_flip_is_caught_and_decoder_resyncs() {
        let m = HostFrame::Heartbeat { seq: 1234 };
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(&m, &mut out).unwrap();
        let mut bad = out;
        bad[2] ^= 0x10;
        if bad[2] == 0 {
            bad[2] = 0x55;
        }
        let mut dec = FrameDecoder::new();
        let mut results = std::vec::Vec::new();
        for &b in bad[..n]
            .iter()
            .chain([1u8, 2, 3, 0].iter())
            .chain(out[..n].iter())
        {
            if let Some(r) = dec.push::<HostFrame>(b) {
                results.push(r);
            }
        }
        assert!(results[0].is_err());
        assert!(results[1].is_err());
        assert_eq!(results[2], Ok(m));
    }

    #[test]
    fn overflow_is_reported_and_recovered() {
        let mut dec = FrameDecoder::new();
        for _ in 0..(MAX_FRAME * 3) {
            assert!(dec.push::<HostFrame>(7).is_none());
        }
        assert_eq!(dec.push::<HostFrame>(0), Some(Err(FrameError::Overflow)));
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(&HostFrame::Arm, &mut out).unwrap();
        let mut last = None;
        for &b in &out[..n] {
            last = dec.push::<HostFrame>(b).or(last);
        }
        assert_eq!(last, Some(Ok(HostFrame::Arm)));
    }
}
