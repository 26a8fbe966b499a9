//! USART0 (PE0 RXD0 / PE1 TXD0, D0 / D1, the USB serial of the Pi) at
//! 115200 baud, 8N1, with interrupt-driven ring buffers.
//!
//! The receive interrupt puts each byte in [`RX_SIZE`] bytes of ring; a
//! byte that finds it full is dropped (and counted), which the link's CRC
//! and retransmissions absorb. The main loop puts whole frames in the
//! [`TX_SIZE`]-byte transmit ring, which the data-register-empty interrupt
//! empties; a frame that does not fit waits in the main loop.
//!
//! 115200 baud from 16 MHz: double speed (U2X0), UBRR 16, 117647 baud
//! (2.1 % fast, as every Arduino runs it).

use core::cell::RefCell;

use avr_device::interrupt::{self, Mutex};

use crate::regs::dp;

/// Bytes of the receive ring: 11 ms of the line at 115200 baud.
pub const RX_SIZE: usize = 128;
/// Bytes of the transmit ring: two of the largest frames.
pub const TX_SIZE: usize = 256;

/// UCSR0A bits.
const U2X0: u8 = 1 << 1;
/// UCSR0B bits.
const RXCIE0: u8 = 1 << 7;
const UDRIE0: u8 = 1 << 5;
const RXEN0: u8 = 1 << 4;
const TXEN0: u8 = 1 << 3;
/// UCSR0C: 8 data bits, no parity, one stop bit.
const UCSZ_8N1: u8 = 0b110;

/// A byte ring of `N` bytes.
pub struct Ring<const N: usize> {
    buf: [u8; N],
    head: u16,
    len: u16,
}

impl<const N: usize> Ring<N> {
    /// An empty ring.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            head: 0,
            len: 0,
        }
    }

    /// Appends `b`; false when full.
    pub fn push(&mut self, b: u8) -> bool {
        if usize::from(self.len) == N {
            return false;
        }
        let at = (usize::from(self.head) + usize::from(self.len)) % N;
        self.buf[at] = b;
        self.len += 1;
        true
    }

    /// Takes the oldest byte.
    pub fn pop(&mut self) -> Option<u8> {
        if self.len == 0 {
            return None;
        }
        let b = self.buf[usize::from(self.head)];
        self.head = ((usize::from(self.head) + 1) % N) as u16;
        self.len -= 1;
        Some(b)
    }

    /// Room left, bytes.
    pub fn free(&self) -> usize {
        N - usize::from(self.len)
    }
}

static RX: Mutex<RefCell<Ring<RX_SIZE>>> = Mutex::new(RefCell::new(Ring::new()));
static TX: Mutex<RefCell<Ring<TX_SIZE>>> = Mutex::new(RefCell::new(Ring::new()));
/// Bytes the receive interrupt dropped on a full ring.
static RX_DROPPED: Mutex<core::cell::Cell<u16>> = Mutex::new(core::cell::Cell::new(0));

/// 115200 baud 8N1, receiver and its interrupt on, transmitter on.
pub fn init() {
    let u = dp().USART0;
    // SAFETY: plain bit values of the datasheet. U2X before UBRR: simavr
    // takes the baud rate when UBRR is written.
    u.ucsr0a().write(|w| unsafe { w.bits(U2X0) });
    u.ubrr0().write(|w| unsafe { w.bits(16) });
    u.ucsr0c().write(|w| unsafe { w.bits(UCSZ_8N1) });
    u.ucsr0b()
        .write(|w| unsafe { w.bits(RXCIE0 | RXEN0 | TXEN0) });
}

/// Moves what was received into `out`; returns how many bytes. A byte at
/// a time in its own critical section: the encoders' and echoes'
/// interrupts never wait for more than one.
pub fn read(out: &mut [u8]) -> usize {
    let mut n = 0;
    while n < out.len() {
        match interrupt::free(|cs| RX.borrow(cs).borrow_mut().pop()) {
            Some(b) => {
                out[n] = b;
                n += 1;
            }
            None => break,
        }
    }
    n
}

/// Queues all of `bytes` for sending, or none of them when they do not
/// fit (false). Only the main loop queues, so the room seen first only
/// grows while the bytes go in, each in its own critical section.
pub fn write_all(bytes: &[u8]) -> bool {
    if interrupt::free(|cs| TX.borrow(cs).borrow().free()) < bytes.len() {
        return false;
    }
    for &b in bytes {
        interrupt::free(|cs| {
            TX.borrow(cs).borrow_mut().push(b);
            // SAFETY: the data-register-empty interrupt's enable bit.
            dp().USART0
                .ucsr0b()
                .modify(|r, w| unsafe { w.bits(r.bits() | UDRIE0) });
        });
    }
    true
}

/// Bytes dropped because the receive ring was full, since boot (wraps).
pub fn rx_dropped() -> u16 {
    interrupt::free(|cs| RX_DROPPED.borrow(cs).get())
}

#[avr_device::interrupt(atmega2560)]
fn USART0_RX() {
    let b = dp().USART0.udr0().read().bits();
    interrupt::free(|cs| {
        if !RX.borrow(cs).borrow_mut().push(b) {
            let d = RX_DROPPED.borrow(cs);
            d.set(d.get().wrapping_add(1));
        }
    });
}

#[avr_device::interrupt(atmega2560)]
fn USART0_UDRE() {
    interrupt::free(|cs| {
        let u = dp().USART0;
        match TX.borrow(cs).borrow_mut().pop() {
            // SAFETY: a byte for the data register; the enable bit.
            Some(b) => u.udr0().write(|w| unsafe { w.bits(b) }),
            None => u
                .ucsr0b()
                .modify(|r, w| unsafe { w.bits(r.bits() & !UDRIE0) }),
        }
    });
}
