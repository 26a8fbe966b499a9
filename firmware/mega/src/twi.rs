//! The I2C (TWI) master at 400 kHz on PD1 SDA (D20) and PD0 SCL (D21),
//! and the two sensors on it: the ToF lidar (a Benewake TF-Luna in its
//! I2C mode, address 0x10: registers 0 and 1 hold the distance in cm) and
//! the compass (an HMC5883L, address 0x1E, continuous measurement). The
//! IMU (an MPU-6050, 0x68) shares the bus; [`crate::imu`] reads it.
//!
//! Every wait on the bus is bounded: a missing or hung device ends the
//! transfer with a [`TwiError`], a stop condition, and the bus released.
//! The lidar then reads 0 (no return, as the HAL says), the compass keeps
//! its last heading, the IMU its last attitude.

use crate::regs::dp;

/// The lidar's address.
pub const LIDAR_ADDR: u8 = 0x10;
/// The compass' address.
pub const COMPASS_ADDR: u8 = 0x1E;

/// TWCR bits.
const TWINT: u8 = 1 << 7;
const TWEA: u8 = 1 << 6;
const TWSTA: u8 = 1 << 5;
const TWSTO: u8 = 1 << 4;
const TWEN: u8 = 1 << 2;
/// Status codes (TWSR & 0xF8).
const START: u8 = 0x08;
const REP_START: u8 = 0x10;
const MT_SLA_ACK: u8 = 0x18;
const MT_DATA_ACK: u8 = 0x28;
const MR_SLA_ACK: u8 = 0x40;
const MR_DATA_ACK: u8 = 0x50;
const MR_DATA_NACK: u8 = 0x58;
/// Polls of TWINT before a step counts as timed out (about 1 ms).
const WAIT_POLLS: u16 = 2_000;

/// Why a transfer failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwiError {
    /// The bus did not finish a step in time.
    Timeout,
    /// A step ended with another status than expected (a NACK: no device
    /// at the address, or it refused).
    Status(u8),
}

/// 400 kHz: 16 MHz / (16 + 2 * 12), prescaler 1; the bus enabled.
pub fn init() {
    let t = dp().TWI;
    // SAFETY: plain bit values of the datasheet.
    t.twsr().write(|w| unsafe { w.bits(0) });
    t.twbr().write(|w| unsafe { w.bits(12) });
    t.twcr().write(|w| unsafe { w.bits(TWEN) });
    // The compass measures continuously from now on (8 samples averaged,
    // 15 Hz); without one, its transfers fail and init goes on.
    let _ = write(COMPASS_ADDR, &[0x00, 0x70]);
    let _ = write(COMPASS_ADDR, &[0x01, 0x20]);
    let _ = write(COMPASS_ADDR, &[0x02, 0x00]);
}

fn step(control: u8, expected: u8) -> Result<(), TwiError> {
    let t = dp().TWI;
    // SAFETY: TWCR control bits of the datasheet.
    t.twcr()
        .write(|w| unsafe { w.bits(control | TWINT | TWEN) });
    let mut polls = 0u16;
    while t.twcr().read().bits() & TWINT == 0 {
        polls += 1;
        if polls >= WAIT_POLLS {
            return Err(TwiError::Timeout);
        }
    }
    match t.twsr().read().bits() & 0xF8 {
        s if s == expected => Ok(()),
        s => Err(TwiError::Status(s)),
    }
}

fn send(byte: u8, expected: u8) -> Result<(), TwiError> {
    // SAFETY: any byte may go in the data register.
    dp().TWI.twdr().write(|w| unsafe { w.bits(byte) });
    step(0, expected)
}

fn stop() {
    let t = dp().TWI;
    // SAFETY: TWCR control bits; a stop, and after a failure the bus
    // released and enabled again.
    t.twcr().write(|w| unsafe { w.bits(TWINT | TWEN | TWSTO) });
    let mut polls = 0u16;
    while t.twcr().read().bits() & TWSTO != 0 && polls < WAIT_POLLS {
        polls += 1;
    }
    if polls >= WAIT_POLLS {
        t.twcr().write(|w| unsafe { w.bits(0) });
        t.twcr().write(|w| unsafe { w.bits(TWEN) });
    }
}

fn write_bytes(addr: u8, bytes: &[u8]) -> Result<(), TwiError> {
    step(TWSTA, START)?;
    send(addr << 1, MT_SLA_ACK)?;
    for &b in bytes {
        send(b, MT_DATA_ACK)?;
    }
    Ok(())
}

/// Writes `bytes` to the device at `addr`.
pub fn write(addr: u8, bytes: &[u8]) -> Result<(), TwiError> {
    let r = write_bytes(addr, bytes);
    stop();
    r
}

fn read_bytes(addr: u8, reg: u8, out: &mut [u8]) -> Result<(), TwiError> {
    write_bytes(addr, &[reg])?;
    step(TWSTA, REP_START)?;
    send((addr << 1) | 1, MR_SLA_ACK)?;
    let t = dp().TWI;
    let last = out.len().saturating_sub(1);
    for (i, b) in out.iter_mut().enumerate() {
        if i == last {
            step(0, MR_DATA_NACK)?;
        } else {
            step(TWEA, MR_DATA_ACK)?;
        }
        *b = t.twdr().read().bits();
    }
    Ok(())
}

/// Reads `out.len()` bytes from register `reg` on (and after) of the
/// device at `addr`.
pub fn read(addr: u8, reg: u8, out: &mut [u8]) -> Result<(), TwiError> {
    let r = read_bytes(addr, reg, out);
    stop();
    r
}

/// The lidar's range, mm; an error when it did not answer.
pub fn lidar_mm() -> Result<u16, TwiError> {
    let mut b = [0u8; 2];
    read(LIDAR_ADDR, 0x00, &mut b)?;
    Ok(u16::from_le_bytes(b).saturating_mul(10))
}

/// The compass' field in the robot's frame (x forward, y left, as it is
/// mounted), raw counts; an error when it did not answer.
pub fn compass_xy() -> Result<(i16, i16), TwiError> {
    // X, Z, Y, each big-endian.
    let mut b = [0u8; 6];
    read(COMPASS_ADDR, 0x03, &mut b)?;
    let x = i16::from_be_bytes([b[0], b[1]]);
    let y = i16::from_be_bytes([b[4], b[5]]);
    Ok((x, y))
}

/// The robot's heading, millidegrees counter-clockwise from east, from the
/// field's direction in the robot's frame: the field points north (90
/// degrees), so the heading is 90 degrees minus the field's angle from
/// the robot's x axis.
pub fn heading_mdeg(x: i16, y: i16) -> i32 {
    let field = atan2_mdeg(i32::from(y), i32::from(x));
    let h = 90_000 - field;
    if h > 180_000 {
        h - 360_000
    } else if h <= -180_000 {
        h + 360_000
    } else {
        h
    }
}

/// `atan2(y, x)` in millidegrees, -180000 to 180000, within 0.3 degrees:
/// the octant's ratio through `a * 45 + 15.7 * a * (1 - a)` degrees.
pub fn atan2_mdeg(y: i32, x: i32) -> i32 {
    if x == 0 && y == 0 {
        return 0;
    }
    let (ax, ay) = (x.unsigned_abs() as f32, y.unsigned_abs() as f32);
    let a = if ax >= ay { ay / ax } else { ax / ay };
    let deg = a * 45.0 + 15.7 * a * (1.0 - a);
    let deg = if ax >= ay { deg } else { 90.0 - deg };
    let deg = if x < 0 { 180.0 - deg } else { deg };
    let deg = if y < 0 { -deg } else { deg };
    (deg * 1000.0) as i32
}
