//! The stack's high-water mark: at boot the free RAM between the end of
//! the static data (`__heap_start`, nothing allocates) and the stack is
//! painted with [`PAINT`]; the lowest byte the stack ever wrote is the
//! first one from below that no longer holds it.

/// The paint.
const PAINT: u8 = 0xC5;
/// The last byte of RAM, where the stack starts.
const RAMEND: usize = 0x21FF;
/// Bytes below the painting function's own frame left unpainted.
const MARGIN: usize = 16;

extern "C" {
    /// The end of `.bss` and `.noinit`, from avr-libc's linker script.
    static mut __heap_start: u8;
}

fn heap_start() -> *mut u8 {
    core::ptr::addr_of_mut!(__heap_start)
}

/// Paints the free RAM from the static data's end to just below the
/// caller's stack frame. Called first thing at boot.
#[inline(never)]
pub fn paint() {
    let marker = 0u8;
    let sp = core::ptr::addr_of!(marker) as usize;
    let start = heap_start();
    let end = sp.saturating_sub(MARGIN);
    let mut at = start as usize;
    while at < end {
        // SAFETY: `at` runs over free RAM between the static data and the
        // stack, which nothing owns yet.
        unsafe { core::ptr::write_volatile(at as *mut u8, PAINT) };
        at += 1;
    }
}

/// The deepest the stack has been since boot, bytes.
pub fn high_water() -> u16 {
    let start = heap_start() as usize;
    let mut at = start;
    // SAFETY: reads of free RAM below the stack; a byte the stack writes
    // at the same time only ends the scan there.
    while at <= RAMEND && unsafe { core::ptr::read_volatile(at as *const u8) } == PAINT {
        at += 1;
    }
    (RAMEND + 1 - at) as u16
}
