//! The body's switches on port G: the dock's charging contacts, the rain
//! sensor and the lift sensor, read as they are whenever the cores ask.
//!
//! - Dock contacts: PG0 (D41), through a 47 k / 10 k divider from the
//!   contacts' side of the charging diode (the dock's 25.2 V is 4.4 V on
//!   the pin, a 5.1 V zener across the 10 k), no pull-up (the 10 k pulls
//!   it down off the dock): high = the contacts carry the dock's voltage.
//! - Rain: PG1 (D40), the usual rain module's DO output (its comparator
//!   pulls low when the plate is wet), the internal pull-up on: low = wet.
//! - Lift: PG2 (D39), a hall switch (open drain, pulls low at the magnet
//!   when the shell rises off the chassis), the internal pull-up on:
//!   low = lifted.
//!
//! Only this module writes port G's low three bits, once, at [`init`]
//! (the encoders read PG5).

use crate::regs::dp;

/// Port G bits.
const CONTACTS: u8 = 1 << 0;
const RAIN: u8 = 1 << 1;
const LIFT: u8 = 1 << 2;

/// The three pins as inputs, pull-ups on the rain and lift pins.
pub fn init() {
    let p = dp();
    // SAFETY: port G's three bits; the other bits are kept.
    p.PORTG
        .ddrg()
        .modify(|r, w| unsafe { w.bits(r.bits() & !(CONTACTS | RAIN | LIFT)) });
    p.PORTG
        .portg()
        .modify(|r, w| unsafe { w.bits((r.bits() & !CONTACTS) | RAIN | LIFT) });
}

fn pins() -> u8 {
    dp().PORTG.ping().read().bits()
}

/// The charging contacts carry the dock's voltage.
pub fn on_contacts() -> bool {
    pins() & CONTACTS != 0
}

/// The rain sensor is wet.
pub fn is_wet() -> bool {
    pins() & RAIN == 0
}

/// The lift sensor says the shell is off the chassis.
pub fn lifted() -> bool {
    pins() & LIFT == 0
}
