//! The IMU: an MPU-6050 on the I2C bus ([`crate::twi`]) at 0x68 (AD0
//! low), mounted flat with its x axis forward, y to the left, z up. Its
//! accelerometer (±2 g, 16384 counts a g, the chip's 21 Hz low-pass
//! filter against the blade's vibration) gives the pitch and the roll.
//!
//! The chip starts asleep: [`Imu::new`] wakes it (PWR_MGMT_1 = 0) and sets
//! the filter, and so does the first read after a failed one (a chip that
//! was missing, or lost power and reset into sleep, comes back). A read
//! that fails keeps the last good attitude (level until there is one)
//! and is counted ([`Imu::failures`], the diagnostics line's `imufail`).
//! The sensor is read at most once a millisecond: a control period asks
//! twice (the safety rule, the report).

use crate::clock;
use crate::twi::{self, TwiError};

/// The IMU's address.
pub const ADDR: u8 = 0x68;
/// Registers.
const CONFIG: u8 = 0x1A;
const ACCEL_XOUT_H: u8 = 0x3B;
const PWR_MGMT_1: u8 = 0x6B;
/// CONFIG's DLPF_CFG: 21 Hz for the accelerometer (8.5 ms delay).
const DLPF_21HZ: u8 = 4;

/// Pitch and roll from the accelerometer, and the reads that failed.
pub struct Imu {
    /// Pitch and roll, millidegrees.
    attitude: (i32, i32),
    /// The chip was woken and has not failed since.
    awake: bool,
    /// Reads that failed since boot.
    failures: u16,
    /// The millisecond of the last read.
    read_ms: Option<u32>,
}

impl Imu {
    /// Wakes the chip; without one, reads level.
    pub fn new() -> Self {
        let mut imu = Self {
            attitude: (0, 0),
            awake: false,
            failures: 0,
            read_ms: None,
        };
        imu.awake = wake().is_ok();
        imu
    }

    /// Pitch (nose up positive) and roll (left side up positive),
    /// millidegrees: read now, or the last good ones.
    pub fn pitch_roll_mdeg(&mut self) -> (i32, i32) {
        let now = clock::millis32();
        if self.read_ms == Some(now) {
            return self.attitude;
        }
        self.read_ms = Some(now);
        let read = if self.awake { Ok(()) } else { wake() }.and_then(|()| accel());
        match read {
            Ok((x, y, z)) => {
                self.awake = true;
                self.attitude = pitch_roll_mdeg(x, y, z);
            }
            Err(_) => {
                self.awake = false;
                self.failures = self.failures.saturating_add(1);
            }
        }
        self.attitude
    }

    /// Reads that failed since boot.
    pub fn failures(&self) -> u16 {
        self.failures
    }
}

/// Out of sleep, the low-pass filter set.
fn wake() -> Result<(), TwiError> {
    twi::write(ADDR, &[PWR_MGMT_1, 0x00])?;
    twi::write(ADDR, &[CONFIG, DLPF_21HZ])
}

/// The accelerometer's x, y, z, raw counts (big-endian from 0x3B).
fn accel() -> Result<(i16, i16, i16), TwiError> {
    let mut b = [0u8; 6];
    twi::read(ADDR, ACCEL_XOUT_H, &mut b)?;
    Ok((
        i16::from_be_bytes([b[0], b[1]]),
        i16::from_be_bytes([b[2], b[3]]),
        i16::from_be_bytes([b[4], b[5]]),
    ))
}

/// Pitch and roll, millidegrees, from the accelerometer at rest (it
/// reads the reaction to gravity, up): nose up tips x up, so pitch is
/// `atan2(x, sqrt(y² + z²))`; left side up tips y up, so roll is
/// `atan2(y, z)` (past 90 degrees when upside down). Within 0.3 degrees
/// ([`twi::atan2_mdeg`]).
pub fn pitch_roll_mdeg(x: i16, y: i16, z: i16) -> (i32, i32) {
    let (x, y, z) = (i32::from(x), i32::from(y), i32::from(z));
    let yz = isqrt(y.unsigned_abs().pow(2) + z.unsigned_abs().pow(2));
    (twi::atan2_mdeg(x, yz as i32), twi::atan2_mdeg(y, z))
}

/// The integer square root, bit by bit (core's `isqrt` copies a 512-byte
/// table into RAM).
fn isqrt(n: u32) -> u32 {
    let (mut n, mut root, mut bit) = (n, 0u32, 1u32 << 30);
    while bit > n {
        bit >>= 2;
    }
    while bit != 0 {
        if n >= root + bit {
            n -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    root
}
