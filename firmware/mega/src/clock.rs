//! Timer0: the millisecond clock, and what runs on it at 1 kHz.
//!
//! Timer0 runs in CTC mode at 16 MHz / 64 / 250 = 1 kHz. Its interrupt
//! counts milliseconds and does two jobs that must not wait for the main
//! loop:
//!
//! - the dead-man switch's hardware side: when no valid host frame was fed
//!   to the guard ([`feed_guard`]) for [`GUARD_MS`], it cuts the motors'
//!   PWM and direction pins and the blade ([`crate::motors::cut`]) and
//!   keeps them cut until the next valid frame. The device core's own
//!   switch trips at the same time and disarms; the guard stops the motors
//!   even when the main loop is stuck.
//! - the lidar's stepper: one step a millisecond towards its target
//!   ([`set_stepper_target`]).

use core::cell::Cell;

use avr_device::interrupt::{self, Mutex};

use crate::regs::dp;

/// The motors are cut this long after the last valid host frame, ms: the
/// device core's `DeviceConfig::deadman_ms`.
pub const GUARD_MS: u32 = 500;

/// Milliseconds since boot (wraps after 49 days; [`Millis`] widens it).
static MILLIS: Mutex<Cell<u32>> = Mutex::new(Cell::new(0));
/// When the guard was last fed, ms.
static FED_AT: Mutex<Cell<u32>> = Mutex::new(Cell::new(0));
/// The guard has cut the motors.
static CUT: Mutex<Cell<bool>> = Mutex::new(Cell::new(false));
/// The stepper's position and target, in steps from straight ahead.
static STEPPER: Mutex<Cell<(i16, i16)>> = Mutex::new(Cell::new((0, 0)));

/// Port A bits of the stepper driver (A4988): STEP on PA6 (D28), DIR on
/// PA7 (D29).
const STEP: u8 = 1 << 6;
const DIR: u8 = 1 << 7;

/// Starts Timer0 at 1 kHz with its compare-match interrupt, the stepper's
/// pins as outputs.
pub fn init() {
    let p = dp();
    // SAFETY: plain bit values of the datasheet: CTC (WGM01), clk/64
    // (CS01 | CS00), TOP 249, OCIE0A.
    p.TC0.tccr0a().write(|w| unsafe { w.bits(1 << 1) });
    p.TC0.ocr0a().write(|w| unsafe { w.bits(249) });
    p.TC0.tccr0b().write(|w| unsafe { w.bits(0b011) });
    p.TC0.timsk0().write(|w| unsafe { w.bits(1 << 1) });
    p.PORTA
        .ddra()
        .modify(|r, w| unsafe { w.bits(r.bits() | STEP | DIR) });
}

/// Milliseconds since boot as the interrupt counts them.
pub fn millis32() -> u32 {
    interrupt::free(|cs| MILLIS.borrow(cs).get())
}

/// Tells the guard a valid host frame came: the motors may run again.
pub fn feed_guard() {
    interrupt::free(|cs| {
        FED_AT.borrow(cs).set(MILLIS.borrow(cs).get());
        CUT.borrow(cs).set(false);
    });
}

/// Whether the guard keeps the motors cut. Called inside the critical
/// section that sets the motors' duty, so a cut cannot slip between the
/// check and the write.
pub fn guard_cut(cs: interrupt::CriticalSection) -> bool {
    CUT.borrow(cs).get()
}

/// Sets the stepper's target, in steps from straight ahead.
pub fn set_stepper_target(steps: i16) {
    interrupt::free(|cs| {
        let (pos, _) = STEPPER.borrow(cs).get();
        STEPPER.borrow(cs).set((pos, steps));
    });
}

/// The stepper's position, in steps from straight ahead.
pub fn stepper_position() -> i16 {
    interrupt::free(|cs| STEPPER.borrow(cs).get().0)
}

#[avr_device::interrupt(atmega2560)]
fn TIMER0_COMPA() {
    interrupt::free(|cs| {
        let now = MILLIS.borrow(cs).get().wrapping_add(1);
        MILLIS.borrow(cs).set(now);
        if !CUT.borrow(cs).get() && now.wrapping_sub(FED_AT.borrow(cs).get()) > GUARD_MS {
            CUT.borrow(cs).set(true);
            crate::motors::cut();
        }
        let (pos, target) = STEPPER.borrow(cs).get();
        if pos != target {
            let p = dp();
            let up = target > pos;
            // SAFETY: port A's stepper bits; the other bits are kept.
            p.PORTA.porta().modify(|r, w| unsafe {
                w.bits(if up { r.bits() | DIR } else { r.bits() & !DIR } | STEP)
            });
            // The A4988 wants STEP high for at least 1 us.
            avr_device::asm::delay_cycles(24);
            p.PORTA
                .porta()
                .modify(|r, w| unsafe { w.bits(r.bits() & !STEP) });
            STEPPER
                .borrow(cs)
                .set((if up { pos + 1 } else { pos - 1 }, target));
        }
    });
}

/// The millisecond clock widened to 64 bits, for the cores.
pub struct Millis {
    last: u32,
    high: u64,
}

impl Millis {
    /// A clock reading the interrupt's count from now on.
    pub fn new() -> Self {
        Self { last: 0, high: 0 }
    }

    /// Milliseconds since boot.
    pub fn now(&mut self) -> u64 {
        let now = millis32();
        if now < self.last {
            self.high += 1 << 32;
        }
        self.last = now;
        self.high | u64::from(now)
    }
}
