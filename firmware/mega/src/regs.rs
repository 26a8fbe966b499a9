//! Access to the chip's registers, and the watchdog.
//!
//! Every module owns the registers of its peripheral and touches them
//! only from its own functions and interrupt handlers (or inside a
//! critical section where a handler shares them), so handing out the
//! register blocks by [`dp`] does not let two owners race.

use avr_device::atmega2560::Peripherals;

/// The register blocks.
pub fn dp() -> Peripherals {
    // SAFETY: the ATmega2560 has one core; `Peripherals` is a set of
    // zero-sized handles to fixed addresses, and each register has one
    // owning module (see the module's doc), so no two owners race.
    unsafe { Peripherals::steal() }
}

/// WDTCSR bits.
const WDCE: u8 = 1 << 4;
const WDE: u8 = 1 << 3;
/// MCUSR's watchdog reset flag.
const WDRF: u8 = 1 << 3;

/// Turns the watchdog off, as a boot after a watchdog reset must (the
/// watchdog stays on after one).
pub fn watchdog_off() {
    let p = dp();
    avr_device::interrupt::free(|_| {
        avr_device::asm::wdr();
        // SAFETY: plain bit values of the datasheet's timed sequence.
        p.CPU
            .mcusr()
            .modify(|r, w| unsafe { w.bits(r.bits() & !WDRF) });
        p.WDT.wdtcsr().write(|w| unsafe { w.bits(WDCE | WDE) });
        p.WDT.wdtcsr().write(|w| unsafe { w.bits(0) });
    });
}

/// Starts the watchdog at its shortest timeout (16 ms) with a system
/// reset, and waits for it.
pub fn watchdog_reset() -> ! {
    let p = dp();
    avr_device::interrupt::disable();
    // SAFETY: the datasheet's timed sequence; WDP bits 0 = 16 ms.
    p.WDT.wdtcsr().write(|w| unsafe { w.bits(WDCE | WDE) });
    p.WDT.wdtcsr().write(|w| unsafe { w.bits(WDE) });
    loop {}
}
