//! The boot epoch: a counter in EEPROM, incremented at every boot, so a
//! board that reset never speaks with the epoch it had before.
//!
//! The counter is the four bytes at EEPROM address 0 (little-endian); an
//! erased EEPROM (all 0xFF) counts as 0. An epoch is never 0, which the
//! link keeps for "no board heard yet". EEPROM cells last about 100,000
//! writes: one per boot.

use crate::regs::dp;

/// EECR bits.
const EERE: u8 = 1 << 0;
const EEPE: u8 = 1 << 1;
const EEMPE: u8 = 1 << 2;

fn read_byte(addr: u16) -> u8 {
    let p = dp();
    while p.EEPROM.eecr().read().bits() & EEPE != 0 {}
    // SAFETY: an address within the 4 KB EEPROM and the read strobe.
    p.EEPROM.eear().write(|w| unsafe { w.bits(addr) });
    p.EEPROM.eecr().write(|w| unsafe { w.bits(EERE) });
    p.EEPROM.eedr().read().bits()
}

fn write_byte(addr: u16, value: u8) {
    let p = dp();
    while p.EEPROM.eecr().read().bits() & EEPE != 0 {}
    avr_device::interrupt::free(|_| {
        // SAFETY: the datasheet's write sequence: EEMPE, then EEPE within
        // four cycles, with interrupts off.
        p.EEPROM.eear().write(|w| unsafe { w.bits(addr) });
        p.EEPROM.eedr().write(|w| unsafe { w.bits(value) });
        p.EEPROM.eecr().write(|w| unsafe { w.bits(EEMPE) });
        p.EEPROM.eecr().write(|w| unsafe { w.bits(EEMPE | EEPE) });
    });
}

/// Counts this boot and returns its epoch (1 on a fresh board).
pub fn next() -> u32 {
    let mut bytes = [0u8; 4];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = read_byte(i as u16);
    }
    let stored = match u32::from_le_bytes(bytes) {
        u32::MAX => 0,
        n => n,
    };
    let epoch = match stored.wrapping_add(1) {
        0 | u32::MAX => 1,
        n => n,
    };
    for (i, b) in epoch.to_le_bytes().iter().enumerate() {
        write_byte(i as u16, *b);
    }
    epoch
}
