//! The ADC: the battery pack's voltage on ADC0 (PF0, A0) and the charging
//! current on ADC1 (PF1, A1), against AVCC (5 V), 10 bits at 125 kHz
//! (16 MHz / 128: 104 us a conversion).
//!
//! Nothing waits for a conversion: the main loop calls [`Adc::poll`],
//! which, at most once a millisecond and only when the last conversion
//! has ended, takes its result and starts the next one, on the other
//! channel. Each channel's value is the sum of [`SAMPLES`] conversions
//! (a 14-bit oversampled reading, the noise averaged out), renewed every
//! `2 * SAMPLES` ms.
//!
//! - Pack: a 100 k / 10 k divider (A0 sees 1/11 of the pack: 25.2 V, a
//!   full 6S pack, is 2.29 V, under half the reference; up to 55 V
//!   reads), 100 nF from A0 to GND.
//! - Charging current: an ACS712-05B (185 mV/A, 2.5 V at 0 A, ratiometric
//!   to its 5 V supply, the Mega's) in the dock's line to the pack;
//!   below [`CHARGE_THRESHOLD_MA`] (the sensor's offset and noise) and
//!   in the other direction it reads 0.

use crate::regs::dp;

/// Conversions summed into one channel's reading.
pub const SAMPLES: u16 = 16;
/// Charging currents below this read 0, mA.
pub const CHARGE_THRESHOLD_MA: u16 = 100;
/// The reference (AVCC), mV.
const VREF_MV: u32 = 5_000;
/// Full scale of one conversion.
const FULL_SCALE: u32 = 1_023;
/// The pack's divider: the pack is this many times A0's voltage.
const PACK_DIVIDER: u32 = 11;
/// The current sensor's zero, as a sum of [`SAMPLES`] conversions (half
/// the supply: 511.5 counts each).
const CURRENT_ZERO: i32 = 1_023 * SAMPLES as i32 / 2;

/// ADMUX: the AVCC reference (REFS0), the channel in MUX4:0.
const REFS0: u8 = 1 << 6;
/// ADCSRA bits: enable, start, prescaler 128.
const ADEN: u8 = 1 << 7;
const ADSC: u8 = 1 << 6;
const ADPS_128: u8 = 0b111;
/// The two channels' pins (DIDR0: digital inputs off).
const PINS: u8 = 0b11;

/// The channels, in the order they are converted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    Pack = 0,
    Charge = 1,
}

/// The two channels' readings and the conversion in progress.
pub struct Adc {
    /// The channel being converted.
    channel: Channel,
    /// The sums of each channel's conversions so far: pack, charge.
    sums: [u16; 2],
    /// How many conversions each sum holds (the channels alternate).
    count: u16,
    /// The latest whole readings (sums of [`SAMPLES`]): pack, charge.
    readings: [u16; 2],
    /// The millisecond of the last conversion taken.
    taken_ms: Option<u64>,
}

/// Sets up the ADC (AVCC reference, 125 kHz), the two pins' digital
/// inputs off, and starts the first conversion.
pub fn init() {
    let a = dp().ADC;
    // SAFETY: plain bit values of the datasheet: MUX5 0 (ADCSRB), channel
    // 0, the AVCC reference, single conversions.
    a.didr0().modify(|r, w| unsafe { w.bits(r.bits() | PINS) });
    a.adcsrb().write(|w| unsafe { w.bits(0) });
    a.admux()
        .write(|w| unsafe { w.bits(REFS0 | Channel::Pack as u8) });
    a.adcsra()
        .write(|w| unsafe { w.bits(ADEN | ADSC | ADPS_128) });
}

impl Adc {
    /// The readings, none yet (both 0 until their first [`SAMPLES`]).
    pub fn new() -> Self {
        Self {
            channel: Channel::Pack,
            sums: [0; 2],
            count: 0,
            readings: [0; 2],
            taken_ms: None,
        }
    }

    /// Takes the conversion that ended and starts the next, at most once a
    /// millisecond; returns at once while one runs.
    pub fn poll(&mut self, now_ms: u64) {
        if self.taken_ms == Some(now_ms) {
            return;
        }
        let a = dp().ADC;
        if a.adcsra().read().bits() & ADSC != 0 {
            return;
        }
        self.taken_ms = Some(now_ms);
        // ADCL then ADCH, as the 16-bit read does.
        let value = a.adc().read().bits() & 0x3FF;
        self.sums[self.channel as usize] += value;
        self.channel = match self.channel {
            Channel::Pack => Channel::Charge,
            Channel::Charge => {
                self.count += 1;
                if self.count == SAMPLES {
                    self.readings = self.sums;
                    self.sums = [0; 2];
                    self.count = 0;
                }
                Channel::Pack
            }
        };
        // SAFETY: the datasheet's bits; the multiplexer is changed while
        // no conversion runs.
        a.admux()
            .write(|w| unsafe { w.bits(REFS0 | self.channel as u8) });
        a.adcsra()
            .write(|w| unsafe { w.bits(ADEN | ADSC | ADPS_128) });
    }

    /// The pack's voltage, mV.
    pub fn pack_mv(&self) -> u16 {
        pack_mv(self.readings[Channel::Pack as usize])
    }

    /// The charging current, mA.
    pub fn charge_ma(&self) -> u16 {
        charge_ma(self.readings[Channel::Charge as usize])
    }
}

/// The pack's voltage, mV, from a sum of [`SAMPLES`] conversions of A0.
pub fn pack_mv(sum: u16) -> u16 {
    let mv = u32::from(sum) * VREF_MV * PACK_DIVIDER / (FULL_SCALE * u32::from(SAMPLES));
    mv.min(u32::from(u16::MAX)) as u16
}

/// The charging current, mA, from a sum of [`SAMPLES`] conversions of A1:
/// 5000 / 1023 / 16 mV a count at 185 mV/A is 1.6512 mA a count.
pub fn charge_ma(sum: u16) -> u16 {
    let ma = (i32::from(sum) - CURRENT_ZERO) * 50_000 / 30_281;
    if ma < i32::from(CHARGE_THRESHOLD_MA) {
        0
    } else {
        ma.min(i32::from(u16::MAX)) as u16
    }
}
