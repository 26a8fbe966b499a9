//! The receiver's NMEA 0183 stream, line by line.
//!
//! [`NmeaReader::push`] takes the bytes as the serial port delivers them
//! (any split) and returns a [`Reading`] for every `GGA` sentence: a
//! [`Fix`] in the garden's frame with its [`Quality`] and a one-sigma
//! horizontal error, or [`Reading::NoFix`] when the receiver says it has
//! none. Sentences are decoded by the `nmea` crate, which checks the
//! checksum. Every line that is not a good sentence is refused and counted
//! by kind ([`NmeaStats`]); a line longer than [`MAX_LINE`] is dropped up to
//! its end. Nothing a receiver sends makes the reader panic or lose its
//! place: the next line is read afresh.

use nmea::sentences::FixType;
use nmea::{Error, ParseResult};

use crate::datum::Datum;

/// The longest line accepted, bytes without the line end: NMEA 0183 allows
/// 82 characters; receivers' proprietary sentences run a little longer.
pub const MAX_LINE: usize = 128;

/// What a receiver's fix is worth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// RTK with the carrier ambiguities fixed: about 2 cm.
    RtkFixed,
    /// RTK float: 0.2 to 0.5 m.
    RtkFloat,
    /// Differential (SBAS, DGPS): under a metre.
    Differential,
    /// A plain single-receiver fix: a couple of metres.
    Single,
}

impl Quality {
    /// The nominal one-sigma horizontal error of this kind of fix, metres,
    /// before the dilution of precision.
    pub fn nominal_sigma_m(self) -> f64 {
        match self {
            Quality::RtkFixed => 0.02,
            Quality::RtkFloat => 0.35,
            Quality::Differential => 0.7,
            Quality::Single => 2.0,
        }
    }
}

/// A position fix in the garden's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fix {
    /// Metres east of the datum.
    pub east_m: f64,
    /// Metres north of the datum.
    pub north_m: f64,
    /// What the fix is worth.
    pub quality: Quality,
    /// One-sigma horizontal error, metres: the quality's nominal error,
    /// times the horizontal dilution of precision where that is above 1
    /// (RTK fixes keep their nominal error).
    pub sigma_m: f64,
    /// Satellites used, when given.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision, when given.
    pub hdop: Option<f64>,
}

/// What one `GGA` sentence says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reading {
    /// A position.
    Fix(Fix),
    /// The receiver has no usable fix (quality 0, dead reckoning, manual,
    /// or no position in the sentence).
    NoFix,
}

/// What the reader has seen, line by line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NmeaStats {
    /// Lines read (empty lines not counted).
    pub lines: u64,
    /// `GGA` sentences with a position.
    pub fixes: u64,
    /// `GGA` sentences without one.
    pub no_fix: u64,
    /// Good sentences of other kinds, which the reader does not use.
    pub ignored: u64,
    /// Refused: the checksum does not match (a corrupted line).
    pub bad_checksum: u64,
    /// Refused: not a sentence (no `$`, no checksum, a field that does not
    /// parse).
    pub malformed: u64,
    /// Refused: a byte that is not ASCII.
    pub not_ascii: u64,
    /// Refused: longer than [`MAX_LINE`].
    pub too_long: u64,
}

impl NmeaStats {
    /// Every line refused, whatever the reason.
    pub fn refused(&self) -> u64 {
        self.bad_checksum + self.malformed + self.not_ascii + self.too_long
    }
}

/// Reads a receiver's NMEA stream into fixes in the frame of `datum`.
#[derive(Clone, Debug)]
pub struct NmeaReader {
    datum: Datum,
    line: Vec<u8>,
    /// Inside a line that was too long: drop bytes up to its end.
    dropping: bool,
    stats: NmeaStats,
}

impl NmeaReader {
    /// A reader of fixes relative to `datum`.
    pub fn new(datum: Datum) -> Self {
        Self {
            datum,
            line: Vec::with_capacity(MAX_LINE),
            dropping: false,
            stats: NmeaStats::default(),
        }
    }

    /// What has been read so far.
    pub fn stats(&self) -> NmeaStats {
        self.stats
    }

    /// Reads `bytes` (the stream's next bytes, split anywhere) and returns
    /// the readings of the `GGA` sentences they complete, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Reading> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == b'\n' {
                if self.dropping {
                    self.dropping = false;
                } else if let Some(r) = self.end_line() {
                    out.push(r);
                }
                self.line.clear();
            } else if !self.dropping {
                if self.line.len() >= MAX_LINE {
                    self.stats.lines += 1;
                    self.stats.too_long += 1;
                    self.dropping = true;
                    self.line.clear();
                } else {
                    self.line.push(b);
                }
            }
        }
        out
    }

    /// Decodes the line just ended.
    fn end_line(&mut self) -> Option<Reading> {
        let line = self.line.strip_suffix(b"\r").unwrap_or(&self.line);
        if line.is_empty() {
            return None;
        }
        self.stats.lines += 1;
        let parsed = match std::str::from_utf8(line) {
            Ok(text) => ::nmea::parse_str(text),
            Err(_) => Err(Error::ASCII),
        };
        match parsed {
            Ok(ParseResult::GGA(gga)) => {
                let reading = self.reading(&gga);
                match reading {
                    Reading::Fix(_) => self.stats.fixes += 1,
                    Reading::NoFix => self.stats.no_fix += 1,
                }
                Some(reading)
            }
            Ok(_) | Err(Error::DisabledSentence | Error::Unknown(_) | Error::Unsupported(_)) => {
                self.stats.ignored += 1;
                None
            }
            Err(Error::ChecksumMismatch { .. }) => {
                self.stats.bad_checksum += 1;
                None
            }
            Err(Error::ASCII | Error::Utf8Decoding) => {
                self.stats.not_ascii += 1;
                None
            }
            Err(Error::SentenceLength(_)) => {
                self.stats.too_long += 1;
                None
            }
            Err(_) => {
                self.stats.malformed += 1;
                None
            }
        }
    }

    /// The reading of a decoded `GGA` sentence.
    fn reading(&self, gga: &::nmea::sentences::GgaData) -> Reading {
        let quality = match gga.fix_type {
            Some(FixType::Rtk) => Quality::RtkFixed,
            Some(FixType::FloatRtk) => Quality::RtkFloat,
            Some(FixType::DGps | FixType::Pps) => Quality::Differential,
            Some(FixType::Gps) => Quality::Single,
            _ => return Reading::NoFix,
        };
        let (Some(lat), Some(lon)) = (gga.latitude, gga.longitude) else {
            return Reading::NoFix;
        };
        if !(lat.is_finite() && lon.is_finite()) {
            return Reading::NoFix;
        }
        let hdop = gga
            .hdop
            .map(f64::from)
            .filter(|h| h.is_finite() && *h > 0.0);
        let dilution = match quality {
            Quality::RtkFixed => 1.0,
            _ => hdop.unwrap_or(1.0).max(1.0),
        };
        let (east_m, north_m) = self.datum.to_local(lat, lon);
        Reading::Fix(Fix {
            east_m,
            north_m,
            quality,
            sigma_m: quality.nominal_sigma_m() * dilution,
            satellites: gga.fix_satellites,
            hdop,
        })
    }
}

/// The `GGA` sentence of a fix at `lat_deg`, `lon_deg` with GGA quality
/// indicator `quality` (0 none, 1 single, 2 differential, 4 RTK fixed, 5
/// RTK float), `satellites` and `hdop`, at `seconds` since midnight UTC,
/// with its checksum and line end: what a receiver sends.
pub fn gga_sentence(
    seconds: f64,
    lat_deg: f64,
    lon_deg: f64,
    quality: u8,
    satellites: u32,
    hdop: f64,
) -> String {
    // Milliseconds and 1e-7 minutes are what the fields hold: round to
    // them first, so that no field reads 60.
    let ms = ((seconds.rem_euclid(86_400.0) * 1000.0).round() as u64) % 86_400_000;
    let (h, m, sec) = (
        ms / 3_600_000,
        ms / 60_000 % 60,
        (ms % 60_000) as f64 / 1000.0,
    );
    let angle = |v: f64, deg_digits: usize| {
        let units = (v.abs() * 60.0 * 1e7).round() as u64;
        let (d, min) = (units / 600_000_000, (units % 600_000_000) as f64 / 1e7);
        format!("{d:0deg_digits$}{min:010.7}")
    };
    let body = if quality == 0 {
        format!("GPGGA,{h:02}{m:02}{sec:06.3},,,,,0,{satellites:02},,,M,,M,,")
    } else {
        format!(
            "GPGGA,{h:02}{m:02}{sec:06.3},{},{},{},{},{quality},{satellites:02},{hdop:.2},0.0,M,0.0,M,,",
            angle(lat_deg, 2),
            if lat_deg < 0.0 { 'S' } else { 'N' },
            angle(lon_deg, 3),
            if lon_deg < 0.0 { 'W' } else { 'E' },
        )
    };
    sealed(&body)
}

/// `body` (the sentence between `$` and `*`) as a whole sentence: with its
/// checksum, the XOR of its bytes, and the line end.
fn sealed(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |c, b| c ^ b);
    format!("${body}*{sum:02X}\r\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn datum() -> Datum {
        Datum::new(53.36, -6.505).unwrap()
    }

    #[test]
    fn a_receivers_sentence_is_a_fix_in_the_gardens_frame() {
        let mut r = NmeaReader::new(datum());
        // A GPS fix from a u-blox receiver, 8 satellites, HDOP 1.03.
        let line = sealed("GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,");
        let got = r.push(line.as_bytes());
        let [Reading::Fix(f)] = got[..] else {
            panic!("{got:?}");
        };
        assert_eq!(f.quality, Quality::Single);
        assert_eq!(f.satellites, Some(8));
        assert!((f.sigma_m - 2.06).abs() < 1e-6, "{f:?}");
        // 53 deg 21.6802' N, 6 deg 30.3372' W from 53.36 N, 6.505 W.
        let (e, n) = datum().to_local(53.0 + 21.6802 / 60.0, -(6.0 + 30.3372 / 60.0));
        assert!((f.east_m - e).abs() < 1e-6 && (f.north_m - n).abs() < 1e-6);
        assert_eq!(r.stats().fixes, 1);
    }

    #[test]
    fn rtk_fixes_round_trip_to_the_millimetre() {
        let d = datum();
        let mut r = NmeaReader::new(d);
        for (q, quality) in [
            (4, Quality::RtkFixed),
            (5, Quality::RtkFloat),
            (2, Quality::Differential),
        ] {
            let (lat, lon) = d.to_geodetic(7.123, -3.456);
            let line = gga_sentence(3600.5, lat, lon, q, 14, 0.8);
            let got = r.push(line.as_bytes());
            let [Reading::Fix(f)] = got[..] else {
                panic!("{line}: {got:?}");
            };
            assert_eq!(f.quality, quality);
            assert!(
                (f.east_m - 7.123).abs() < 1e-3 && (f.north_m + 3.456).abs() < 1e-3,
                "{f:?}"
            );
            assert_eq!(f.sigma_m, quality.nominal_sigma_m());
        }
        // Fields that would round up to 60 carry instead.
        let (lat, lon) = (53.0 + 59.999_999_99 / 60.0, -(6.0 + 59.999_999_99 / 60.0));
        let edge = gga_sentence(86_399.999_9, lat, lon, 4, 14, 0.8);
        assert!(
            edge.starts_with("$GPGGA,000000.000,5400.0000000,N,00700.0000000,W,"),
            "{edge}"
        );
        assert_eq!(r.push(edge.as_bytes()).len(), 1);
        let none = gga_sentence(10.0, 0.0, 0.0, 0, 3, 0.0);
        assert_eq!(r.push(none.as_bytes()), vec![Reading::NoFix]);
        assert_eq!(
            (r.stats().fixes, r.stats().no_fix, r.stats().refused()),
            (4, 1, 0)
        );
    }

    #[test]
    fn malformed_lines_are_refused_counted_and_skipped() {
        let d = datum();
        let (lat, lon) = d.to_geodetic(1.0, 2.0);
        let good = gga_sentence(100.0, lat, lon, 4, 12, 0.7);
        let mut corrupted = good.clone().into_bytes();
        corrupted[20] ^= 0x01; // one bit flipped on the line
        let mut stream = Vec::new();
        stream.extend_from_slice(&corrupted);
        stream.extend_from_slice(b"$GPGGA,092750.000,5321.6802,N\r\n"); // no checksum
        stream.extend_from_slice(b"GPGGA,garbage*00\r\n"); // no $
                                                           // A field that does not parse, under a good checksum.
        stream.extend_from_slice(
            sealed("GPGGA,09x750,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,").as_bytes(),
        );
        stream.extend_from_slice(&[b'$', 0xC3, 0x28, 0xFF, b'\r', b'\n']); // not ASCII
        stream.extend_from_slice(&[b'A'; 300]); // a line that never ends in time
        stream.extend_from_slice(b"\r\n");
        // A good sentence of a kind the reader does not use.
        stream.extend_from_slice(
            sealed("GPRMC,092750.000,A,5321.6802,N,00630.3372,W,0.02,31.66,280511,,,A").as_bytes(),
        );
        stream.extend_from_slice(b"\r\n\n");
        stream.extend_from_slice(good.as_bytes());
        // Fed a few bytes at a time, as a serial port delivers them.
        let mut r = NmeaReader::new(d);
        let mut got = Vec::new();
        for chunk in stream.chunks(7) {
            got.extend(r.push(chunk));
        }
        assert_eq!(got.len(), 1, "only the last, good sentence: {got:?}");
        let Reading::Fix(f) = got[0] else { panic!() };
        assert!((f.east_m - 1.0).abs() < 1e-3 && (f.north_m - 2.0).abs() < 1e-3);
        let s = r.stats();
        assert_eq!(s.bad_checksum, 1, "{s:?}");
        assert_eq!(s.malformed, 3, "{s:?}");
        assert_eq!(s.not_ascii, 1, "{s:?}");
        assert_eq!(s.too_long, 1, "{s:?}");
        assert_eq!(s.ignored, 1, "{s:?}");
        assert_eq!((s.lines, s.fixes, s.refused()), (8, 1, 6), "{s:?}");
    }
}
