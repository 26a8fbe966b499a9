//! The firmware of the robot's body on the Arduino Mega 2560 (ATmega2560,
//! 16 MHz, 8 KB of RAM): the same `link`, `device` and `control` cores the
//! simulator runs, over a HAL on the chip's registers (`avr-device`).
//!
//! The main loop feeds the bytes the UART received to the device core,
//! steps it every 10 ms control period, and hands the frames it wants to
//! send to the UART's transmit ring. Interrupts do the timing: a 1 kHz
//! clock that also guards the motors (the dead-man switch on a hardware
//! timer) and steps the lidar's stepper, the UART's rings, the wheel
//! encoders on external interrupts, the ultrasonic echoes on pin-change
//! interrupts. The pin map is `deploy/README.md`'s.
//!
//! - [`board`]: [`board::MegaBoard`], the `tankerino_firmware::hal` traits
//!   over the modules below.
//! - [`clock`]: Timer0's millisecond clock, the motor guard, the stepper.
//! - [`uart`]: USART0 to the Pi with interrupt-driven ring buffers.
//! - [`motors`]: Timer4's PWM for the two motor drivers, their direction
//!   pins, the blade's relay.
//! - [`encoders`]: the wheel encoders on INT4 and INT5.
//! - [`sonar`]: the five HC-SR04 sensors, triggered in turn, echoes timed
//!   on Timer1.
//! - [`twi`]: the I2C master, the ToF lidar and the compass.
//! - [`imu`]: the MPU-6050 on the same bus: pitch and roll.
//! - [`adc`]: the pack's voltage and the charging current, one conversion
//!   at a time as the main loop passes.
//! - [`body`]: the dock's contacts, the rain and lift sensors.
//! - [`epoch`]: the boot epoch, counted in EEPROM.
//! - [`stack`]: the painted stack and its high-water mark.
//! - [`diag`]: USART1, the diagnostics line (the stack's high-water mark,
//!   IMU reads that failed).
#![no_std]
#![no_main]
#![feature(abi_avr_interrupt)]

mod adc;
mod board;
mod body;
mod clock;
mod diag;
mod encoders;
mod epoch;
mod imu;
mod motors;
mod regs;
mod sonar;
mod stack;
mod twi;
mod uart;

use tankerino_firmware::device::{Device, DeviceConfig};
use tankerino_firmware::link::MAX_FRAME;

/// Length of a control period, ms.
const CONTROL_PERIOD_MS: u64 = 10;
/// How often the diagnostics line says the stack's high-water mark, ms.
const DIAG_PERIOD_MS: u64 = 1_000;

#[avr_device::entry]
fn main() -> ! {
    stack::paint();
    // Start from a known state after a watchdog reset (the panic handler's).
    regs::watchdog_off();
    motors::init();
    encoders::init();
    sonar::init();
    twi::init();
    adc::init();
    body::init();
    uart::init();
    diag::init();
    clock::init();
    let epoch = epoch::next();
    // SAFETY: every shared state is set up; from here the interrupts run.
    unsafe { avr_device::interrupt::enable() };

    let mut board = board::MegaBoard::new();
    let mut device = Device::new(DeviceConfig::new(epoch));
    let mut clock = clock::Millis::new();
    let mut out = Outbox::new();
    let mut rx = [0u8; 16];
    let mut next_tick: u64 = 0;
    let mut next_diag: u64 = DIAG_PERIOD_MS;
    let mut fed: u32 = 0;
    loop {
        let now = clock.now();
        let n = uart::read(&mut rx);
        if n > 0 {
            device.handle_bytes(&rx[..n], now, &mut board);
            // A valid frame among them feeds the motors' guard.
            let frames = device.stats().frames;
            if frames != fed {
                fed = frames;
                clock::feed_guard();
            }
            out.flush(&mut device);
        }
        if now >= next_tick {
            device.tick(now, &mut board);
            next_tick = now + CONTROL_PERIOD_MS;
            out.flush(&mut device);
        }
        // The answers are on their way before the diagnostics line waits.
        while let Some(id) = device.poll_executed() {
            diag::report_exec(id);
        }
        sonar::poll(now);
        board.poll_adc(now);
        if now >= next_diag {
            next_diag = now + DIAG_PERIOD_MS;
            diag::report_stack(stack::high_water());
            let dropped = uart::rx_dropped();
            if dropped != 0 {
                diag::report_rx_dropped(dropped);
            }
            let imu_failures = board.imu_failures();
            if imu_failures != 0 {
                diag::report_imu_failures(imu_failures);
            }
        }
    }
}

/// The frame the device core gave that waits for room in the UART's ring.
struct Outbox {
    frame: [u8; MAX_FRAME],
    len: usize,
}

impl Outbox {
    fn new() -> Self {
        Self {
            frame: [0; MAX_FRAME],
            len: 0,
        }
    }

    /// Moves the device's frames to the UART's ring while they fit.
    fn flush(&mut self, device: &mut Device) {
        loop {
            if self.len == 0 {
                self.len = device.poll_transmit(&mut self.frame).unwrap_or(0);
                if self.len == 0 {
                    return;
                }
            }
            if !uart::write_all(&self.frame[..self.len]) {
                return;
            }
            self.len = 0;
        }
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Nothing from outside panics the cores; should anything else, the
    // outputs go safe and the watchdog resets the board, which boots with
    // a new epoch.
    avr_device::interrupt::disable();
    motors::emergency_off();
    regs::watchdog_reset();
}
