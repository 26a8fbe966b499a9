//! USART1 (PD3 TXD1, D18): the diagnostics line, transmit only, 115200
//! baud 8N1, lines of text. `exec ID` for every command the device core
//! executed (its execution log, which the simulator writes to
//! `executions.log`), and once a second `stack N`, the stack's
//! high-water mark in bytes, `rxdrop N` when the receive ring has
//! dropped bytes since boot, and `imufail N` when reads of the IMU
//! failed since boot. Nothing on the Pi reads it; a developer's
//! serial adapter or the emulator's tests do. Writes wait for the
//! transmitter (about 90 us a byte): a line is short and rare.

use crate::regs::dp;

/// UCSR1A bits.
const U2X1: u8 = 1 << 1;
const UDRE1: u8 = 1 << 5;
/// UCSR1B: transmitter on.
const TXEN1: u8 = 1 << 3;

/// 115200 baud 8N1, transmitter only.
pub fn init() {
    let u = dp().USART1;
    // SAFETY: plain bit values of the datasheet. U2X before UBRR: simavr
    // takes the baud rate when UBRR is written.
    u.ucsr1a().write(|w| unsafe { w.bits(U2X1) });
    u.ubrr1().write(|w| unsafe { w.bits(16) });
    u.ucsr1c().write(|w| unsafe { w.bits(0b110) });
    u.ucsr1b().write(|w| unsafe { w.bits(TXEN1) });
}

fn put(b: u8) {
    let u = dp().USART1;
    while u.ucsr1a().read().bits() & UDRE1 == 0 {}
    // SAFETY: a byte for the data register.
    u.udr1().write(|w| unsafe { w.bits(b) });
}

/// Writes `label N\n`.
fn line(label: &[u8], value: u64) {
    for &b in label {
        put(b);
    }
    let mut digits = [0u8; 20];
    let mut n = value;
    let mut len = 0;
    loop {
        digits[len] = b'0' + (n % 10) as u8;
        len += 1;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for &d in digits[..len].iter().rev() {
        put(d);
    }
    put(b'\n');
}

/// Writes `stack N`: the stack's high-water mark, bytes.
pub fn report_stack(bytes: u16) {
    line(b"stack ", u64::from(bytes));
}

/// Writes `rxdrop N`: bytes the receive ring dropped since boot.
pub fn report_rx_dropped(bytes: u16) {
    line(b"rxdrop ", u64::from(bytes));
}

/// Writes `imufail N`: IMU reads that failed since boot.
pub fn report_imu_failures(reads: u16) {
    line(b"imufail ", u64::from(reads));
}

/// Writes `exec ID`: the device core executed command `id`.
pub fn report_exec(id: u64) {
    line(b"exec ", id);
}
