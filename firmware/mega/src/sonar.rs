//! The five HC-SR04 ultrasonic sensors, fired one at a time.
//!
//! In the report's order (right, front-right, front, front-left, left)
//! their triggers are PC0 to PC4 (D37 to D33) and their echoes PB0 to PB4
//! (D53, D52, D51, D50, D10: PCINT0 to PCINT4; the SPI bus is unused). Each sensor gets a [`SLOT_MS`] slot:
//! a 10 us trigger pulse starts it, the pin-change interrupt times the
//! echo pulse's edges on Timer1 (free-running at 16 MHz / 8, 0.5 us a
//! count), and at the slot's end the pulse's width becomes the range,
//! 0 when no echo ended in the slot (nothing within about 4 m). One slot
//! after the other, every sensor is measured every 125 ms, and a sensor's
//! late echo cannot be taken for the next one's.

use core::cell::Cell;

use avr_device::interrupt::{self, Mutex};

use crate::regs::dp;

/// One sensor's measuring time, ms (an echo of 25 ms is 4.3 m away).
pub const SLOT_MS: u64 = 25;
/// The sensors.
const SENSORS: u8 = 5;
/// The trigger and echo bits (bit `i` for sensor `i`).
const PINS: u8 = 0b1_1111;

#[derive(Clone, Copy)]
struct Echo {
    /// The sensor being measured.
    sensor: u8,
    /// Timer1 at the echo's rising edge.
    rise: Option<u16>,
    /// The echo's width in Timer1 counts.
    width: Option<u16>,
    /// The echo pins at the last change.
    pins: u8,
}

static ECHO: Mutex<Cell<Echo>> = Mutex::new(Cell::new(Echo {
    sensor: 0,
    rise: None,
    width: None,
    pins: 0,
}));
static RANGES: Mutex<Cell<[u16; 5]>> = Mutex::new(Cell::new([0; 5]));
/// The slot in progress: its start (ms) and sensor.
static SLOT: Mutex<Cell<Option<(u64, u8)>>> = Mutex::new(Cell::new(None));

/// Triggers as outputs (low), echoes as inputs, Timer1 free-running,
/// the echoes' pin-change interrupt.
pub fn init() {
    let p = dp();
    // SAFETY: plain bit values of the datasheet: Timer1 normal mode clk/8
    // (CS11), PCIE0 with PCINT0..4.
    p.PORTC
        .portc()
        .modify(|r, w| unsafe { w.bits(r.bits() & !PINS) });
    p.PORTC
        .ddrc()
        .modify(|r, w| unsafe { w.bits(r.bits() | PINS) });
    p.PORTB
        .ddrb()
        .modify(|r, w| unsafe { w.bits(r.bits() & !PINS) });
    p.TC1.tccr1a().write(|w| unsafe { w.bits(0) });
    p.TC1.tccr1b().write(|w| unsafe { w.bits(1 << 1) });
    p.EXINT.pcmsk0().write(|w| unsafe { w.bits(PINS) });
    p.EXINT.pcifr().write(|w| unsafe { w.bits(1 << 0) });
    p.EXINT
        .pcicr()
        .modify(|r, w| unsafe { w.bits(r.bits() | (1 << 0)) });
}

/// An echo of `counts` of Timer1 (0.5 us) as millimetres at 343 m/s,
/// there and back.
pub fn counts_to_mm(counts: u16) -> u16 {
    (u32::from(counts) * 343 / 4000) as u16
}

#[avr_device::interrupt(atmega2560)]
fn PCINT0() {
    let p = dp();
    let t = p.TC1.tcnt1().read().bits();
    let pins = p.PORTB.pinb().read().bits() & PINS;
    interrupt::free(|cs| {
        let mut e = ECHO.borrow(cs).get();
        let bit = 1u8 << e.sensor;
        if (pins ^ e.pins) & bit != 0 {
            if pins & bit != 0 {
                e.rise = Some(t);
            } else if let Some(rise) = e.rise.take() {
                e.width = Some(t.wrapping_sub(rise));
            }
        }
        e.pins = pins;
        ECHO.borrow(cs).set(e);
    });
}

fn trigger(sensor: u8) {
    let p = dp();
    let bit = 1u8 << sensor;
    interrupt::free(|cs| {
        let pins = p.PORTB.pinb().read().bits() & PINS;
        ECHO.borrow(cs).set(Echo {
            sensor,
            rise: None,
            width: None,
            pins,
        });
    });
    // SAFETY: port C's trigger bit; the other bits are kept.
    p.PORTC
        .portc()
        .modify(|r, w| unsafe { w.bits(r.bits() | bit) });
    avr_device::asm::delay_cycles(160);
    p.PORTC
        .portc()
        .modify(|r, w| unsafe { w.bits(r.bits() & !bit) });
}

/// Ends the slot that is due and starts the next; called by the main loop.
pub fn poll(now: u64) {
    let slot = interrupt::free(|cs| SLOT.borrow(cs).get());
    let next = match slot {
        None => 0,
        Some((start, _)) if now < start + SLOT_MS => return,
        Some((_, sensor)) => {
            interrupt::free(|cs| {
                let width = ECHO.borrow(cs).get().width;
                let mut ranges = RANGES.borrow(cs).get();
                ranges[usize::from(sensor)] = width.map_or(0, counts_to_mm);
                RANGES.borrow(cs).set(ranges);
            });
            (sensor + 1) % SENSORS
        }
    };
    interrupt::free(|cs| SLOT.borrow(cs).set(Some((now, next))));
    trigger(next);
}

/// The latest ranges, mm, 0 for no echo, in the report's order.
pub fn ranges_mm() -> [u16; 5] {
    interrupt::free(|cs| RANGES.borrow(cs).get())
}
