//! The ATmega2560 firmware binary (`firmware/mega`) in the emulated Mega:
//! simavr at 16 MHz through `avr-tester`, its UART0 wired to the host side
//! of the link, its pins driven and watched as the robot's hardware would.
//!
//! - [`Mega`]: the emulated board running the ELF that `build.sh` made
//!   (`TANKERINO_MEGA_ELF`, or the release build's path), on a clock of
//!   emulated cycles; its UART0 (the Pi's line), its diagnostics line
//!   (UART1: the execution log and the stack's high-water mark), the
//!   wheels' encoder pulses and the motor pins, the body's switches (dock
//!   contacts, rain, lift) and the ADC's two inputs (pack, charging
//!   current).
//! - [`Gateway`]: the serial gateway's real host side, `HostLink` of
//!   `tankerino-serial-gateway`, driven on the emulated clock, with a
//!   faulty line of `tankerino_model::line_faults` each way (clean by
//!   default).
//! - [`frames`]: host frames written and device frames read raw, for the
//!   tests that send what a correct host never would.
//!
//! Nothing here waits on the wall clock: time is the emulator's cycles.

use std::cell::{Cell, RefCell};
use std::path::PathBuf;
use std::rc::Rc;

use avr_tester::{AvrTester, TwiPacket, TwiSlave};
use tankerino_firmware::link::{
    encode_frame, Command, DeviceFrame, DeviceMsg, FrameDecoder, HostFrame, Report, MAX_FRAME,
};
use tankerino_model::line_faults::{FaultyLine, LineFaults, LineStats};
use tankerino_serial_gateway::host::{HostConfig, HostEvent, HostLink};

/// The Mega's clock, Hz.
pub const CLOCK_HZ: u64 = 16_000_000;
/// Cycles in a microsecond.
pub const CYCLES_PER_US: u64 = CLOCK_HZ / 1_000_000;
/// The ATmega2560's RAM, bytes.
pub const RAM_BYTES: u32 = 8 * 1024;
/// The budget for static RAM plus the stack's peak, bytes.
pub const RAM_BUDGET: u32 = 6 * 1024;
/// The reference the firmware's ADC takes (AVCC on the Mega), mV.
pub const BOARD_VREF_MV: u32 = 5_000;
/// The reference simavr's ADC converts against, mV: the firmware selects
/// AVCC, and simavr, given no AVCC (avr-tester sets none, nor can a test),
/// takes 3300 mV instead.
pub const EMULATED_VREF_MV: u32 = 3_300;

/// Where the firmware's ELF is: `TANKERINO_MEGA_ELF`, else the release
/// build beside this package.
pub fn elf_path() -> PathBuf {
    match std::env::var_os("TANKERINO_MEGA_ELF") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../target/avr-none/release/tankerino-mega.elf"),
    }
}

/// The static RAM of the ELF (`.data` plus `.bss`), bytes, as avr-size
/// counts it (read from the section headers).
pub fn static_ram_bytes() -> u32 {
    let elf = std::fs::read(elf_path()).expect("the firmware ELF (run build.sh)");
    elf_section_sizes(&elf)
        .into_iter()
        .filter(|(name, _)| name == ".data" || name == ".bss" || name == ".noinit")
        .map(|(_, size)| size)
        .sum()
}

/// The sections of a 32-bit little-endian ELF: names and sizes.
fn elf_section_sizes(elf: &[u8]) -> Vec<(String, u32)> {
    let u16_at = |o: usize| u16::from_le_bytes([elf[o], elf[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([elf[o], elf[o + 1], elf[o + 2], elf[o + 3]]);
    let shoff = u32_at(0x20) as usize;
    let shentsize = u16_at(0x2E);
    let shnum = u16_at(0x30);
    let shstrndx = u16_at(0x32);
    let strtab = u32_at(shoff + shstrndx * shentsize + 0x10) as usize;
    (0..shnum)
        .map(|i| {
            let h = shoff + i * shentsize;
            let name_at = strtab + u32_at(h) as usize;
            let end = elf[name_at..].iter().position(|&b| b == 0).unwrap_or(0);
            let name = String::from_utf8_lossy(&elf[name_at..name_at + end]).into_owned();
            (name, u32_at(h + 0x14))
        })
        .collect()
}

/// How the emulated wheels turn: encoder pulses while a motor's direction
/// pin is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wheels {
    /// No pulses: the wheels do not turn (a motion stalls).
    Still,
    /// This many pulses a millisecond on each wheel whose motor is driven,
    /// channel B set for its direction.
    Turning(u32),
}

/// The motor pins at one moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MotorPins {
    /// Left forward, left reverse, right forward, right reverse (PA0..PA3).
    pub dir: [bool; 4],
    /// The PWM outputs OC4A (PH3) and OC4B (PH4).
    pub pwm: [bool; 2],
    /// The blade's relay (PA4).
    pub blade: bool,
}

impl MotorPins {
    /// Whether any motor is driven.
    pub fn driving(&self) -> bool {
        self.dir.iter().any(|&d| d)
    }
}

/// The emulated Mega running the firmware.
pub struct Mega {
    avr: AvrTester,
    cycles: u64,
    diag: String,
    /// Encoder pulses sent, left and right (signed by direction).
    pub pulses: (i64, i64),
    /// How the wheels turn.
    pub wheels: Wheels,
    /// Whether a PWM output was seen high since this was last cleared.
    pub pwm_seen_high: bool,
}

impl Mega {
    /// Powers the board on with the firmware loaded.
    pub fn boot() -> Self {
        let avr = AvrTester::atmega2560()
            .with_clock_of_16_mhz()
            .load(elf_path());
        Self {
            avr,
            cycles: 0,
            diag: String::new(),
            pulses: (0, 0),
            wheels: Wheels::Still,
            pwm_seen_high: false,
        }
    }

    /// Emulated time since power-on, cycles.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Emulated time since power-on, microseconds.
    pub fn now_us(&self) -> u64 {
        self.cycles / CYCLES_PER_US
    }

    /// Emulated time since power-on, milliseconds.
    pub fn now_ms(&self) -> u64 {
        self.cycles / (CYCLES_PER_US * 1000)
    }

    /// Runs the firmware for at least `cycles` cycles (to the end of the
    /// instruction that crosses it).
    pub fn run_cycles(&mut self, cycles: u64) {
        let until = self.cycles + cycles;
        while self.cycles < until {
            self.cycles += self.avr.run().as_cycles();
        }
    }

    /// Runs for `us` microseconds, the wheels turning as [`Mega::wheels`]
    /// says.
    pub fn run_us(&mut self, us: u64) {
        match self.wheels {
            Wheels::Still => self.run_cycles(us * CYCLES_PER_US),
            Wheels::Turning(per_ms) => {
                // One pulse every 1000 / per_ms us, in whole microseconds:
                // high for half of it, low for the other half.
                let period = (1000 / u64::from(per_ms.max(1))).max(2);
                let mut left = us;
                while left > 0 {
                    let step = period.min(left);
                    let pins = self.motor_pins();
                    self.note_pwm(pins);
                    let l = wheel(pins.dir[0], pins.dir[1]);
                    let r = wheel(pins.dir[2], pins.dir[3]);
                    if step == period && (l != 0 || r != 0) {
                        self.pulse(l, r, period);
                    } else {
                        self.run_cycles(step * CYCLES_PER_US);
                    }
                    left -= step;
                }
            }
        }
    }

    /// Runs for `ms` milliseconds.
    pub fn run_ms(&mut self, ms: u64) {
        self.run_us(ms * 1000);
    }

    /// One encoder pulse on the wheels with a non-zero direction (+1
    /// forward, -1 backward), over `period_us`.
    pub fn pulse(&mut self, left: i8, right: i8, period_us: u64) {
        let half = period_us / 2;
        {
            let mut pins = self.avr.pins();
            // Channel B first: low forward, high backward.
            pins.pg5().set(left < 0);
            pins.pe3().set(right < 0);
        }
        self.run_cycles(CYCLES_PER_US);
        {
            let mut pins = self.avr.pins();
            if left != 0 {
                pins.pe4().set_high();
            }
            if right != 0 {
                pins.pe5().set_high();
            }
        }
        self.run_cycles(half * CYCLES_PER_US);
        let p = self.motor_pins();
        self.note_pwm(p);
        {
            let mut pins = self.avr.pins();
            pins.pe4().set_low();
            pins.pe5().set_low();
        }
        self.run_cycles((period_us - half).saturating_sub(1) * CYCLES_PER_US);
        self.pulses.0 += i64::from(left);
        self.pulses.1 += i64::from(right);
    }

    fn note_pwm(&mut self, pins: MotorPins) {
        if pins.pwm[0] || pins.pwm[1] {
            self.pwm_seen_high = true;
        }
    }

    /// The motor and blade pins now.
    pub fn motor_pins(&mut self) -> MotorPins {
        let mut pins = self.avr.pins();
        MotorPins {
            dir: [
                pins.pa0().is_high(),
                pins.pa1().is_high(),
                pins.pa2().is_high(),
                pins.pa3().is_high(),
            ],
            pwm: [pins.ph3().is_high(), pins.ph4().is_high()],
            blade: pins.pa4().is_high(),
        }
    }

    /// Whether the trigger of ultrasonic sensor `i` (0 right .. 4 left,
    /// PC0..PC4) is high.
    pub fn sonar_trigger(&mut self, i: u8) -> bool {
        let mut pins = self.avr.pins();
        match i {
            0 => pins.pc0().is_high(),
            1 => pins.pc1().is_high(),
            2 => pins.pc2().is_high(),
            3 => pins.pc3().is_high(),
            _ => pins.pc4().is_high(),
        }
    }

    /// Sets the echo pin of ultrasonic sensor `i` (PB0..PB4).
    pub fn set_sonar_echo(&mut self, i: u8, high: bool) {
        let mut pins = self.avr.pins();
        match i {
            0 => pins.pb0().set(high),
            1 => pins.pb1().set(high),
            2 => pins.pb2().set(high),
            3 => pins.pb3().set(high),
            _ => pins.pb4().set(high),
        }
    }

    /// Lifts the body off its wheels or sets it down: the lift sensor's
    /// hall switch (PG2, D39) pulls low when lifted.
    pub fn set_lifted(&mut self, lifted: bool) {
        self.avr.pins().pg2().set(!lifted);
    }

    /// Wets or dries the rain sensor: its DO (PG1, D40) is low when wet.
    pub fn set_wet(&mut self, wet: bool) {
        self.avr.pins().pg1().set(!wet);
    }

    /// Puts the charging contacts on the dock's voltage or off it (PG0,
    /// D41, high on the dock).
    pub fn set_on_contacts(&mut self, on: bool) {
        self.avr.pins().pg0().set(on);
    }

    /// Puts `mv` on ADC channel `channel` (0: A0, the pack's divider; 1:
    /// A1, the current sensor) as the Mega's 5 V reference would convert
    /// it: scaled to the emulator's [`EMULATED_VREF_MV`] so that the
    /// firmware reads the same counts. The emulator takes it at its next
    /// conversion.
    pub fn set_adc_mv(&mut self, channel: u8, mv: u32) {
        let emulated = mv * EMULATED_VREF_MV / BOARD_VREF_MV;
        let mut pins = self.avr.pins();
        match channel {
            0 => pins.adc0().set_mv(emulated),
            _ => pins.adc1().set_mv(emulated),
        }
    }

    /// Whether the lidar stepper's STEP (PA6) and DIR (PA7) pins are high.
    pub fn stepper_pins(&mut self) -> (bool, bool) {
        let mut pins = self.avr.pins();
        (pins.pa6().is_high(), pins.pa7().is_high())
    }

    /// Puts a device on the I2C bus.
    pub fn attach_i2c(&mut self, device: impl TwiSlave + 'static) {
        self.avr.twi0().attach_slave(device);
    }

    /// Queues bytes on the Pi's line to the board (UART0); the emulated
    /// UART takes them at its baud rate.
    pub fn write(&mut self, bytes: &[u8]) {
        self.avr.uart0().write(bytes);
    }

    /// The bytes the board sent on UART0 since the last call.
    pub fn read(&mut self) -> Vec<u8> {
        self.avr.uart0().read::<Vec<u8>>()
    }

    /// Collects what the diagnostics line (UART1) said.
    fn collect_diag(&mut self) {
        let s = self.avr.uart1().read::<String>();
        self.diag.push_str(&s);
    }

    /// The IDs of the commands the board executed, in order (the `exec ID`
    /// lines of the diagnostics line).
    pub fn executed(&mut self) -> Vec<u64> {
        self.collect_diag();
        self.diag
            .lines()
            .filter_map(|l| l.strip_prefix("exec "))
            .filter_map(|n| n.trim().parse().ok())
            .collect()
    }

    /// The stack's latest high-water mark the board reported (`stack N`),
    /// bytes.
    pub fn stack_peak(&mut self) -> Option<u32> {
        self.collect_diag();
        self.diag
            .lines()
            .rev()
            .filter_map(|l| l.strip_prefix("stack "))
            .find_map(|n| n.trim().parse().ok())
    }

    /// Bytes the board's receive ring dropped since boot (its last
    /// `rxdrop N`, 0 when it said none).
    pub fn rx_dropped(&mut self) -> u32 {
        self.collect_diag();
        self.diag
            .lines()
            .rev()
            .filter_map(|l| l.strip_prefix("rxdrop "))
            .find_map(|n| n.trim().parse().ok())
            .unwrap_or(0)
    }

    /// IMU reads that failed since boot (the board's last `imufail N`, 0
    /// when it said none).
    pub fn imu_failures(&mut self) -> u32 {
        self.collect_diag();
        self.diag
            .lines()
            .rev()
            .filter_map(|l| l.strip_prefix("imufail "))
            .find_map(|n| n.trim().parse().ok())
            .unwrap_or(0)
    }

    /// Runs a second more for a fresh high-water mark, checks static RAM
    /// plus the stack's peak against [`RAM_BUDGET`] and that the receive
    /// ring dropped nothing, prints the figures and returns the peak.
    pub fn check_ram(&mut self, test: &str) -> u32 {
        self.run_ms(1_100);
        let peak = self.stack_peak().expect("the board reports its stack");
        let statics = static_ram_bytes();
        println!(
            "ram {test}: static {statics} B + stack peak {peak} B = {} B of {RAM_BYTES} B",
            statics + peak
        );
        assert!(
            statics + peak < RAM_BUDGET,
            "static RAM {statics} B + stack peak {peak} B is not under {RAM_BUDGET} B"
        );
        // The main loop kept up with the line: no byte was lost on the way in.
        assert_eq!(self.rx_dropped(), 0, "the receive ring overflowed");
        peak
    }
}

/// The registers of an [`I2cRegisters`].
pub const REGISTERS: usize = 128;

/// An I2C device of 7-bit address `addr` that is a file of 128 byte
/// registers (as the TF-Luna lidar, the HMC5883L compass and the MPU-6050
/// IMU are): a write sets the register pointer with its first byte and
/// stores the others from there, a read returns the registers from the
/// pointer on. The registers are shared with the test
/// ([`I2cRegisters::registers`]), and so is whether it answers at all
/// ([`I2cRegisters::answering`]: a device that does not, NACKs its
/// address as a missing one).
pub struct I2cRegisters {
    addr: u8,
    regs: Rc<RefCell<[u8; REGISTERS]>>,
    answering: Rc<Cell<bool>>,
    pointer: usize,
    pointer_set: bool,
}

impl I2cRegisters {
    /// A device at `addr` with its registers zero.
    pub fn new(addr: u8) -> Self {
        Self {
            addr,
            regs: Rc::new(RefCell::new([0; REGISTERS])),
            answering: Rc::new(Cell::new(true)),
            pointer: 0,
            pointer_set: false,
        }
    }

    /// The device's registers, for the test to set and read.
    pub fn registers(&self) -> Rc<RefCell<[u8; REGISTERS]>> {
        Rc::clone(&self.regs)
    }

    /// Whether the device answers (true at first), for the test to set.
    pub fn answering(&self) -> Rc<Cell<bool>> {
        Rc::clone(&self.answering)
    }
}

impl TwiSlave for I2cRegisters {
    fn recv(&mut self, packet: TwiPacket) -> Option<TwiPacket> {
        if packet.addr >> 1 != self.addr || !self.answering.get() {
            return None;
        }
        if packet.is_start() || packet.is_stop() {
            if packet.is_start() && packet.addr & 1 == 0 {
                self.pointer_set = false;
            }
            return Some(packet.respond_ack());
        }
        if packet.is_write() {
            if self.pointer_set {
                self.regs.borrow_mut()[self.pointer % REGISTERS] = packet.data;
                self.pointer += 1;
            } else {
                self.pointer = usize::from(packet.data);
                self.pointer_set = true;
            }
            return Some(packet.respond_ack());
        }
        if packet.is_read() {
            let data = self.regs.borrow()[self.pointer % REGISTERS];
            self.pointer += 1;
            return Some(packet.respond_data(data));
        }
        None
    }
}

/// A wheel's direction from its driver's two inputs.
fn wheel(fwd: bool, rev: bool) -> i8 {
    match (fwd, rev) {
        (true, false) => 1,
        (false, true) => -1,
        _ => 0,
    }
}

/// Raw frames, for tests that send what a correct host never would.
pub mod frames {
    use super::*;

    /// A host frame as bytes on the wire.
    pub fn host(frame: &HostFrame) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_frame(frame, &mut buf).expect("a host frame fits");
        buf[..n].to_vec()
    }

    /// A command frame.
    pub fn command(id: u64, board: u32, command: Command) -> Vec<u8> {
        host(&HostFrame::Command {
            id,
            board,
            after: 0,
            command,
        })
    }

    /// Device frames out of the bytes the board sent, `Err` for a block
    /// that was not one.
    pub struct Reader {
        decoder: FrameDecoder,
    }

    impl Default for Reader {
        fn default() -> Self {
            Self::new()
        }
    }

    impl Reader {
        /// A reader at a frame boundary.
        pub fn new() -> Self {
            Self {
                decoder: FrameDecoder::new(),
            }
        }

        /// The frames in `bytes` (with those begun earlier).
        pub fn frames(
            &mut self,
            bytes: &[u8],
        ) -> Vec<Result<DeviceFrame, tankerino_firmware::link::FrameError>> {
            bytes
                .iter()
                .filter_map(|&b| self.decoder.push::<DeviceFrame>(b))
                .collect()
        }
    }

    /// Runs the board `ms` milliseconds and returns the device frames it
    /// sent meanwhile; every block must be a whole frame.
    pub fn collect(mega: &mut Mega, reader: &mut Reader, ms: u64) -> Vec<DeviceFrame> {
        let mut out = Vec::new();
        for _ in 0..ms {
            mega.run_ms(1);
            let bytes = mega.read();
            for f in reader.frames(&bytes) {
                out.push(f.expect("the board sends only whole frames"));
            }
        }
        out
    }

    /// The answers (not reports) among `frames`.
    pub fn answers(frames: &[DeviceFrame]) -> Vec<DeviceMsg> {
        frames
            .iter()
            .map(|f| f.msg)
            .filter(|m| !matches!(m, DeviceMsg::Report(_)))
            .collect()
    }

    /// The reports among `frames`.
    pub fn reports(frames: &[DeviceFrame]) -> Vec<Report> {
        frames
            .iter()
            .filter_map(|f| match f.msg {
                DeviceMsg::Report(r) => Some(r),
                _ => None,
            })
            .collect()
    }

    /// Boots `mega` 100 ms, learns its epoch from its reports, arms it;
    /// returns the reader at a frame boundary and the epoch.
    pub fn arm(mega: &mut Mega) -> (Reader, u32) {
        let mut reader = Reader::new();
        let frames = collect(mega, &mut reader, 100);
        let epoch = frames.first().expect("reports from boot").epoch;
        mega.write(&host(&HostFrame::Arm));
        collect(mega, &mut reader, 10);
        (reader, epoch)
    }
}

/// The gateway's host side of the link wired to the emulated board.
pub struct Gateway {
    /// The host core.
    pub host: HostLink,
    /// The board.
    pub mega: Mega,
    to_board: FaultyLine,
    to_host: FaultyLine,
    decoder: FrameDecoder,
    /// Every event the host core gave, with its time (ms).
    pub events: Vec<(u64, HostEvent)>,
}

impl Gateway {
    /// A freshly booted board and a new host core on a clean line.
    pub fn new() -> Self {
        Self::with_faults(LineFaults::default(), LineFaults::default(), 0)
    }

    /// The same on a line with faults each way, seeded with `seed`.
    pub fn with_faults(to_board: LineFaults, to_host: LineFaults, seed: u64) -> Self {
        Self {
            host: HostLink::new(HostConfig::default()),
            mega: Mega::boot(),
            to_board: FaultyLine::new(to_board, seed),
            to_host: FaultyLine::new(to_host, seed.wrapping_add(1)),
            decoder: FrameDecoder::new(),
            events: Vec::new(),
        }
    }

    /// One millisecond of emulated time: the host core's timers and
    /// frames, the line each way, the board. Returns the events of it.
    pub fn step_ms(&mut self) -> Vec<HostEvent> {
        let now = self.mega.now_ms();
        self.host.poll(now);
        let mut buf = [0u8; MAX_FRAME];
        while let Some(f) = self.host.poll_transmit() {
            let n = encode_frame(&f, &mut buf).expect("a host frame fits");
            self.to_board.push(&buf[..n], now);
        }
        let bytes = self.to_board.pull(now);
        if !bytes.is_empty() {
            self.mega.write(&bytes);
        }
        self.mega.run_ms(1);
        let now = self.mega.now_ms();
        let got = self.mega.read();
        self.to_host.push(&got, now);
        for b in self.to_host.pull(now) {
            match self.decoder.push::<DeviceFrame>(b) {
                Some(Ok(f)) => self.host.handle_frame(f, now),
                Some(Err(_)) => self.host.handle_garbled(),
                None => {}
            }
        }
        let mut out = Vec::new();
        while let Some(ev) = self.host.poll_event() {
            self.events.push((now, ev));
            out.push(ev);
        }
        out
    }

    /// What the faulty line did each way: to the board, to the host.
    pub fn line_stats(&self) -> (LineStats, LineStats) {
        (self.to_board.stats(), self.to_host.stats())
    }

    /// Steps until `done` says so for an event, at most `max_ms`; the time
    /// it took, ms, or `None`.
    pub fn run_until(
        &mut self,
        max_ms: u64,
        mut done: impl FnMut(&HostEvent) -> bool,
    ) -> Option<u64> {
        let start = self.mega.now_ms();
        while self.mega.now_ms() < start + max_ms {
            if self.step_ms().iter().any(&mut done) {
                return Some(self.mega.now_ms() - start);
            }
        }
        None
    }
}

impl Default for Gateway {
    fn default() -> Self {
        Self::new()
    }
}
