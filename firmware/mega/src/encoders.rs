//! The wheel encoders on external interrupts.
//!
//! Channel A of the left encoder is INT4 (PE4, D2), of the right INT5
//! (PE5, D3); each rising edge of A counts one tick, forward when channel
//! B is low at that edge, backward when high: B is PG5 (D4) on the left,
//! PE3 (D5) on the right. The interrupts keep 32-bit counts;
//! [`Encoders::ticks`] widens them to the 64-bit cumulative counts the
//! cores take.

use core::cell::Cell;

use avr_device::interrupt::{self, Mutex};

use crate::regs::dp;

static COUNTS: Mutex<Cell<(i32, i32)>> = Mutex::new(Cell::new((0, 0)));

/// PE bits: INT4, INT5 (channel A), PE3 (right B). PG5: left B.
const LEFT_A: u8 = 1 << 4;
const RIGHT_A: u8 = 1 << 5;
const RIGHT_B: u8 = 1 << 3;
const LEFT_B: u8 = 1 << 5;

/// Inputs without pull-ups (the encoders drive their lines), INT4 and INT5
/// on rising edges.
pub fn init() {
    let p = dp();
    // SAFETY: plain bit values of the datasheet: ISC41:40 = ISC51:50 = 11
    // (rising edge), INT4 and INT5 enabled, their flags cleared.
    p.PORTE
        .ddre()
        .modify(|r, w| unsafe { w.bits(r.bits() & !(LEFT_A | RIGHT_A | RIGHT_B)) });
    p.PORTG
        .ddrg()
        .modify(|r, w| unsafe { w.bits(r.bits() & !LEFT_B) });
    p.EXINT.eicrb().write(|w| unsafe { w.bits(0b1111) });
    p.EXINT.eifr().write(|w| unsafe { w.bits(0b11_0000) });
    p.EXINT.eimsk().write(|w| unsafe { w.bits(0b11_0000) });
}

#[avr_device::interrupt(atmega2560)]
fn INT4() {
    let backward = dp().PORTG.ping().read().bits() & LEFT_B != 0;
    interrupt::free(|cs| {
        let (l, r) = COUNTS.borrow(cs).get();
        let l = if backward {
            l.wrapping_sub(1)
        } else {
            l.wrapping_add(1)
        };
        COUNTS.borrow(cs).set((l, r));
    });
}

#[avr_device::interrupt(atmega2560)]
fn INT5() {
    let backward = dp().PORTE.pine().read().bits() & RIGHT_B != 0;
    interrupt::free(|cs| {
        let (l, r) = COUNTS.borrow(cs).get();
        let r = if backward {
            r.wrapping_sub(1)
        } else {
            r.wrapping_add(1)
        };
        COUNTS.borrow(cs).set((l, r));
    });
}

/// The cumulative counts, widened from the interrupts' 32-bit ones.
pub struct Encoders {
    last: (i32, i32),
    total: (i64, i64),
}

impl Encoders {
    /// Counting from boot.
    pub fn new() -> Self {
        Self {
            last: (0, 0),
            total: (0, 0),
        }
    }

    /// Cumulative left and right ticks since boot, forward counting up.
    pub fn ticks(&mut self) -> (i64, i64) {
        let (l, r) = interrupt::free(|cs| COUNTS.borrow(cs).get());
        self.total.0 += i64::from(l.wrapping_sub(self.last.0));
        self.total.1 += i64::from(r.wrapping_sub(self.last.1));
        self.last = (l, r);
        self.total
    }
}
