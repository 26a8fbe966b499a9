//! The two drive motors and the blade.
//!
//! Each motor's driver (an L298N-style H bridge) takes a PWM enable and
//! two direction inputs: forward IN1 high, reverse IN2 high, both low
//! coasts. Timer4 makes the PWM, fast 8-bit at 16 MHz / 8 / 256 = 7.8 kHz:
//! OC4A (PH3, D6) the left motor, OC4B (PH4, D7) the right. A channel at
//! duty 0 is disconnected from its pin, which the port holds low (fast PWM
//! at 0 still makes a one-count spike). Directions: PA0, PA1 (D22, D23)
//! left, PA2, PA3 (D24, D25) right. The blade's relay is PA4 (D26).
//!
//! Duties are set inside a critical section that first asks the clock's
//! guard: while it has cut the motors ([`cut`]), they stay off.

use avr_device::interrupt;

use crate::regs::dp;

/// Port A bits: the four direction inputs and the blade's relay.
const LEFT_FWD: u8 = 1 << 0;
const LEFT_REV: u8 = 1 << 1;
const RIGHT_FWD: u8 = 1 << 2;
const RIGHT_REV: u8 = 1 << 3;
const BLADE: u8 = 1 << 4;
const DRIVE: u8 = LEFT_FWD | LEFT_REV | RIGHT_FWD | RIGHT_REV;
/// Port H bits of the PWM outputs.
const PWM_PINS: u8 = (1 << 3) | (1 << 4);
/// TCCR4A: fast PWM 8-bit (WGM40), the channels' non-inverting outputs.
const WGM40: u8 = 1 << 0;
const COM4A1: u8 = 1 << 7;
const COM4B1: u8 = 1 << 5;

/// Sets up Timer4 and the pins, everything off.
pub fn init() {
    let p = dp();
    // SAFETY: plain bit values of the datasheet: fast PWM 8-bit
    // (WGM42 | WGM40), clk/8 (CS41), both duties 0, outputs low.
    p.PORTA
        .porta()
        .modify(|r, w| unsafe { w.bits(r.bits() & !(DRIVE | BLADE)) });
    p.PORTA
        .ddra()
        .modify(|r, w| unsafe { w.bits(r.bits() | DRIVE | BLADE) });
    p.PORTH
        .porth()
        .modify(|r, w| unsafe { w.bits(r.bits() & !PWM_PINS) });
    p.PORTH
        .ddrh()
        .modify(|r, w| unsafe { w.bits(r.bits() | PWM_PINS) });
    p.TC4.ocr4a().write(|w| unsafe { w.bits(0) });
    p.TC4.ocr4b().write(|w| unsafe { w.bits(0) });
    p.TC4.tccr4a().write(|w| unsafe { w.bits(WGM40) });
    p.TC4
        .tccr4b()
        .write(|w| unsafe { w.bits((1 << 3) | (1 << 1)) });
}

/// Direction bits and PWM of one motor at `duty` (-255 to 255).
fn channel(duty: i16, fwd: u8, rev: u8) -> (u8, u8) {
    let magnitude = duty.unsigned_abs().min(255) as u8;
    let dir = match duty {
        0 => 0,
        d if d > 0 => fwd,
        _ => rev,
    };
    (dir, magnitude)
}

/// Drives the motors at `left` and `right` (-255 full reverse to 255 full
/// forward), unless the guard has cut them, when both stay off.
pub fn set_duty(left: i16, right: i16) {
    interrupt::free(|cs| {
        let (left, right) = if crate::clock::guard_cut(cs) {
            (0, 0)
        } else {
            (left, right)
        };
        let (dir_left, pwm_left) = channel(left, LEFT_FWD, LEFT_REV);
        let (dir_right, pwm_right) = channel(right, RIGHT_FWD, RIGHT_REV);
        let p = dp();
        let mut com = WGM40;
        if pwm_left != 0 {
            com |= COM4A1;
        }
        if pwm_right != 0 {
            com |= COM4B1;
        }
        // Registers are written only when they change: the control loop
        // sets the same duties every period.
        // SAFETY: duties of 0..=255 and the datasheet's bits; port A's
        // other bits are kept.
        if p.TC4.ocr4a().read().bits() != u16::from(pwm_left) {
            p.TC4
                .ocr4a()
                .write(|w| unsafe { w.bits(u16::from(pwm_left)) });
        }
        if p.TC4.ocr4b().read().bits() != u16::from(pwm_right) {
            p.TC4
                .ocr4b()
                .write(|w| unsafe { w.bits(u16::from(pwm_right)) });
        }
        if p.TC4.tccr4a().read().bits() != com {
            p.TC4.tccr4a().write(|w| unsafe { w.bits(com) });
            hold_pwm_pins_low();
        }
        let dir = dir_left | dir_right;
        if p.PORTA.porta().read().bits() & DRIVE != dir {
            p.PORTA
                .porta()
                .modify(|r, w| unsafe { w.bits((r.bits() & !DRIVE) | dir) });
        }
    });
}

/// Turns the blade's relay on or off.
pub fn set_blade(on: bool) {
    interrupt::free(|cs| {
        let on = on && !crate::clock::guard_cut(cs);
        // SAFETY: port A's blade bit; the other bits are kept.
        dp().PORTA.porta().modify(|r, w| unsafe {
            w.bits(if on {
                r.bits() | BLADE
            } else {
                r.bits() & !BLADE
            })
        });
    });
}

/// Cuts the motors and the blade: PWM disconnected and 0, direction and
/// relay pins low. Called by the guard with interrupts off.
pub fn cut() {
    let p = dp();
    // SAFETY: as in `set_duty`.
    p.TC4.tccr4a().write(|w| unsafe { w.bits(WGM40) });
    p.TC4.ocr4a().write(|w| unsafe { w.bits(0) });
    p.TC4.ocr4b().write(|w| unsafe { w.bits(0) });
    hold_pwm_pins_low();
    p.PORTA
        .porta()
        .modify(|r, w| unsafe { w.bits(r.bits() & !(DRIVE | BLADE)) });
}

/// Writes the PWM pins' port bits low: a disconnected channel's pin shows
/// the port bit (always 0 here; written again so that an emulator that
/// keeps the timer's last output level shows it too).
fn hold_pwm_pins_low() {
    // SAFETY: port H's PWM bits; the other bits are kept.
    dp().PORTH
        .porth()
        .modify(|r, w| unsafe { w.bits(r.bits() & !PWM_PINS) });
}

/// The panic handler's stop: as [`cut`], with interrupts already off.
pub fn emergency_off() {
    cut();
}
