//! The device side of the serial protocol.
//!
//! Delivery from the host is at-least-once; this side makes the effect
//! exactly-once. It keeps the newest executed command IDs with their latest
//! answers: a duplicate gets that answer again and is not run again; an ID
//! at or below the newest executed one that is no longer cached gets a
//! `Stale` NAK, except a stop, which is always safe to run. Refused commands
//! are not remembered, so the host may send them again later. A command
//! names the boot epoch of the board it is meant for: one meant for another
//! boot was sent before this board started and may have run there, so it is
//! refused (`OtherBoard`), a stop included; its memory of what ran was lost
//! with the reset, and the epoch is what tells the copies apart.
//!
//! One motion (or scan) runs at a time, and up to [`MOTION_QUEUE`] more
//! wait behind it, so that a lane of many moves is driven at cruise speed
//! from end to end (the controller hands over between them without
//! stopping; see [`crate::control`]). A command names the motion it is to
//! follow (`after` in [`HostFrame::Command`]), after the same checks as any
//! other (a duplicate is answered from the cache, then the stale, arming and
//! lift rules; a stop and a blade command run at once and ignore it):
//!
//! - none (0): it starts if nothing runs, else it is refused (`Busy`);
//! - the last motion in line (the running one, or the last one waiting):
//!   it waits, and is accepted at once (ACK, cached, logged as executed) if
//!   the queue has room, else refused (`Busy`); naming one with another
//!   already waiting behind it is refused `Busy` too;
//! - one cached as completed: its predecessor reached its target before it
//!   came, so it starts if nothing runs (else `Busy`);
//! - any other (one that ended short of its target, or one not known): it is
//!   refused (`Dropped`) and does not run.
//!
//! Whatever stops the wheels drops the queue: a stop, an obstacle or a
//! stall (`Obstructed`), the dead-man switch, a lift or tilt, the dock's
//! contacts. The running motion's DONE comes first, then one for each
//! waiting motion in order, with the same outcome and no ticks; the cache
//! keeps them, so a copy of a dropped command gets its DONE again. A queued
//! move that follows a move in the same direction reports the ticks from
//! the handover, so the DONEs of a lane add up to the wheels' travel.
//! Reports name the running motion (`active_id`).
//!
//! A dead-man switch stops the motors when no valid host frame came for
//! [`DeviceConfig::deadman_ms`] (a scan alone goes on: it moves no wheel,
//! but one with motions waiting behind it stops); motion is refused
//! (`NotArmed`) until the host sends [`HostFrame::Arm`]. The board boots
//! disarmed.
//!
//! The device keeps the cutting motor's state and reports it
//! ([`report_flags::BLADE`]). [`Command::Blade`] runs at once, beside a
//! running motion; turning the blade on needs the switch armed, turning it
//! off does not. Whatever stops the wheels for safety stops the blade
//! with them: a stop (one meant for another boot too), a dead-man trip.
//! The blade is off at boot: the device turns it off the first time it
//! is given the board, before it runs anything.
//!
//! The body's safety rule is the firmware's own, whatever the host says:
//! the control period in which the lift sensor fires or the IMU's pitch or
//! roll passes [`DeviceConfig::tilt_limit_mdeg`], the wheels and the blade
//! stop (the motion ends [`Outcome::Lifted`]), and until the mower stands
//! on its wheels again every motion and turning the blade on is refused
//! ([`NakReason::Lifted`]). A forward move that closes the dock's charging
//! contacts ends there ([`Outcome::Docked`]). Reports carry the pack's
//! voltage, the charging current, the attitude, and flags for the
//! contacts, charging, rain, lifted and tilted.
//!
//! Shape (sans-IO): feed received bytes to [`Device::handle_bytes`], call
//! [`Device::tick`] every control period, drain frames to send with
//! [`Device::poll_transmit`] and the execution log with
//! [`Device::poll_executed`].

use crate::control::{Controller, Dropped, Finished};
use crate::hal::{Attitude, Board, RobotParams};
use crate::link::{
    encode_frame, report_flags, Command, DeviceFrame, DeviceMsg, FrameDecoder, HostFrame,
    NakReason, Outcome, Report,
};

pub use crate::control::MOTION_QUEUE;

/// Number of executed commands whose answers are kept for duplicates.
pub const ANSWER_CACHE: usize = 16;
/// Messages waiting to be sent; reports are dropped first when full. The
/// Mega (8 KB of RAM) keeps 8: its main loop moves them to the UART's
/// ring after every few received bytes and every control period.
const OUTBOX: usize = if cfg!(target_arch = "avr") { 8 } else { 32 };
/// Executions waiting to be logged.
const EXEC_LOG: usize = 16;

/// Settings of the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceConfig {
    /// Boot epoch, never 0: random or counted at each start.
    pub epoch: u32,
    /// The robot's physical parameters.
    pub params: RobotParams,
    /// Motors stop when no valid host frame came for this long.
    pub deadman_ms: u64,
    /// Period of the sensor reports.
    pub report_period_ms: u64,
    /// Period of the sensor reports while the robot stands idle: no motion
    /// and no command for [`DeviceConfig::idle_after_ms`]. A robot that
    /// stands does not need 20 reports a second, and every report wakes
    /// every service on the Pi.
    pub idle_report_period_ms: u64,
    /// Time without motion or command after which the robot counts as idle.
    pub idle_after_ms: u64,
    /// A pitch or roll past this stops wheels and blade, millidegrees.
    pub tilt_limit_mdeg: i32,
}

impl DeviceConfig {
    /// The defaults for a boot with `epoch`: 500 ms dead-man, 20 Hz reports,
    /// 2 Hz after 2 s standing idle.
    pub fn new(epoch: u32) -> Self {
        Self {
            epoch: epoch.max(1),
            params: RobotParams::THESIS,
            deadman_ms: 500,
            report_period_ms: tankerino_model::robot::REPORT_PERIOD_MS,
            idle_report_period_ms: 500,
            idle_after_ms: 2_000,
            tilt_limit_mdeg: 35_000,
        }
    }
}

/// Counters of the device, for logs and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeviceStats {
    /// Valid frames received.
    pub frames: u32,
    /// Garbled frames received.
    pub garbled: u32,
    /// Duplicates answered from the cache.
    pub duplicates: u32,
    /// Commands executed.
    pub executed: u32,
    /// Times the dead-man switch tripped.
    pub deadman_trips: u32,
    /// Times a lift or a tilt stopped the mower.
    pub lift_stops: u32,
}

struct Ring<T: Copy, const N: usize> {
    items: [Option<T>; N],
    head: usize,
    len: usize,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    const fn new() -> Self {
        Self {
            items: [None; N],
            head: 0,
            len: 0,
        }
    }
    fn push(&mut self, v: T) -> bool {
        if self.len == N {
            return false;
        }
        self.items[(self.head + self.len) % N] = Some(v);
        self.len += 1;
        true
    }
    fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let v = self.items[self.head].take();
        self.head = (self.head + 1) % N;
        self.len -= 1;
        v
    }
}

/// A cached answer to an executed command: its ACK, or its DONE once it
/// finished. Kept apart from [`DeviceMsg`], whose reports would make each
/// entry four times larger.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Answer {
    Ack,
    Done {
        outcome: Outcome,
        ticks_left: i32,
        ticks_right: i32,
    },
}

impl Answer {
    /// The message that answers command `id`.
    fn msg(self, id: u64) -> DeviceMsg {
        match self {
            Answer::Ack => DeviceMsg::Ack { id },
            Answer::Done {
                outcome,
                ticks_left,
                ticks_right,
            } => DeviceMsg::Done {
                id,
                outcome,
                ticks_left,
                ticks_right,
            },
        }
    }
}

/// The device protocol state machine with its command executor.
pub struct Device {
    config: DeviceConfig,
    controller: Controller,
    decoder: FrameDecoder,
    armed: bool,
    last_host_ms: u64,
    /// When the robot last moved or was given a command.
    last_active_ms: u64,
    newest_id: u64,
    cache: [(u64, Answer); ANSWER_CACHE],
    cache_next: usize,
    outbox: Ring<DeviceMsg, OUTBOX>,
    executed: Ring<u64, EXEC_LOG>,
    report_seq: u32,
    next_report_ms: u64,
    obstacle_stop: bool,
    /// The cutting motor is on.
    blade_on: bool,
    /// The board has been put in its boot state (blade off).
    booted: bool,
    /// Lifted or tilted past the limit at the last control period.
    lifted: bool,
    /// The attitude read at the last control period (the report's).
    attitude: Attitude,
    /// The charging contacts were closed at the last control period.
    on_contacts: bool,
    last_scan: Option<(i32, u16)>,
    now_ms: u64,
    stats: DeviceStats,
}

impl Device {
    /// A freshly booted, disarmed device.
    pub fn new(config: DeviceConfig) -> Self {
        Self {
            config,
            controller: Controller::new(config.params),
            decoder: FrameDecoder::new(),
            armed: false,
            last_host_ms: 0,
            last_active_ms: 0,
            newest_id: 0,
            cache: [(0, Answer::Ack); ANSWER_CACHE],
            cache_next: 0,
            outbox: Ring::new(),
            executed: Ring::new(),
            report_seq: 0,
            next_report_ms: 0,
            obstacle_stop: false,
            blade_on: false,
            booted: false,
            lifted: false,
            attitude: Attitude::default(),
            on_contacts: false,
            last_scan: None,
            now_ms: 0,
            stats: DeviceStats::default(),
        }
    }

    /// The boot epoch.
    pub fn epoch(&self) -> u32 {
        self.config.epoch
    }

    /// Whether motion commands are accepted.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// Whether the cutting motor is on.
    pub fn is_blade_on(&self) -> bool {
        self.blade_on
    }

    /// Whether the mower is lifted or tilted past its limit (as of the
    /// last control period).
    pub fn is_lifted(&self) -> bool {
        self.lifted
    }

    /// Device time of the last valid host frame, ms.
    pub fn last_host_frame_ms(&self) -> u64 {
        self.last_host_ms
    }

    /// Counters.
    pub fn stats(&self) -> DeviceStats {
        self.stats
    }

    /// Feeds bytes received from the host.
    pub fn handle_bytes(&mut self, bytes: &[u8], now_ms: u64, board: &mut impl Board) {
        self.boot(board);
        self.now_ms = now_ms;
        for &b in bytes {
            match self.decoder.push::<HostFrame>(b) {
                None => {}
                Some(Ok(frame)) => self.handle_frame(frame, now_ms, board),
                Some(Err(_)) => {
                    self.stats.garbled += 1;
                    self.send(DeviceMsg::Nak {
                        id: 0,
                        reason: NakReason::Garbled,
                    });
                }
            }
        }
    }

    /// Handles one decoded host frame.
    pub fn handle_frame(&mut self, frame: HostFrame, now_ms: u64, board: &mut impl Board) {
        self.boot(board);
        self.stats.frames += 1;
        self.last_host_ms = now_ms;
        match frame {
            HostFrame::Heartbeat { .. } => {}
            HostFrame::Arm => self.armed = true,
            HostFrame::Command {
                id,
                board: epoch,
                after,
                command,
            } => {
                if epoch != 0 && epoch != self.config.epoch {
                    self.refuse_other_board(id, command, board);
                } else {
                    self.handle_command(id, after, command, now_ms, board);
                }
            }
        }
    }

    /// Puts the board in its boot state the first time the device is
    /// given it: the blade off, whatever the pin was left at.
    fn boot(&mut self, board: &mut impl Board) {
        if !self.booted {
            self.booted = true;
            self.set_blade(false, board);
        }
    }

    fn set_blade(&mut self, on: bool, board: &mut impl Board) {
        board.set_blade(on);
        self.blade_on = on;
    }

    /// Stops the whole mower: the motion in progress (reported ended with
    /// `outcome`), those waiting behind it, and the blade.
    fn stop_all(&mut self, outcome: Outcome, board: &mut impl Board) {
        self.halt(outcome, board);
        self.set_blade(false, board);
    }

    /// Stops the wheels: the motion in progress ends with `outcome`, and
    /// so do those waiting behind it, after it.
    fn halt(&mut self, outcome: Outcome, board: &mut impl Board) {
        let (finished, dropped) = self.controller.halt(outcome, board);
        self.ended(finished, dropped);
    }

    /// Reports the end of the motion that ran, then those of the motions
    /// dropped from the queue behind it.
    fn ended(&mut self, finished: Option<Finished>, dropped: Dropped) {
        if let Some(f) = finished {
            self.finish(f);
        }
        for f in dropped.iter() {
            self.finish(f);
        }
    }

    /// A command meant for the board of another boot: it was sent before
    /// this board started, and may have run there. It is refused and not
    /// run; a stop still stops the motors and the blade, and a blade-off
    /// still turns the blade off, which is always safe, though neither is
    /// counted as that command's execution.
    fn refuse_other_board(&mut self, id: u64, command: Command, board: &mut impl Board) {
        match command {
            Command::Stop => self.stop_all(Outcome::Stopped, board),
            Command::Blade { on: false } => self.set_blade(false, board),
            _ => {}
        }
        self.send(DeviceMsg::Nak {
            id,
            reason: NakReason::OtherBoard,
        });
    }

    // Inlined: its arguments do not fit the AVR's argument registers, and
    // out-of-line calls with stack arguments were miscompiled on the Mega
    // (see `Controller::begin`).
    #[inline(always)]
    fn handle_command(
        &mut self,
        id: u64,
        after: u64,
        command: Command,
        now_ms: u64,
        board: &mut impl Board,
    ) {
        self.last_active_ms = now_ms;
        if id == 0 {
            return self.send(DeviceMsg::Nak {
                id,
                reason: NakReason::UnknownCommand,
            });
        }
        if let Some(answer) = self.cached(id) {
            self.stats.duplicates += 1;
            return self.send(answer);
        }
        // A stop is always safe to run, so it is never stale: any process
        // may stop the robot with an ID of its own.
        if id <= self.newest_id && command != Command::Stop {
            return self.send(DeviceMsg::Nak {
                id,
                reason: NakReason::Stale,
            });
        }
        if command.needs_arming() && !self.armed {
            return self.send(DeviceMsg::Nak {
                id,
                reason: NakReason::NotArmed,
            });
        }
        if command.needs_arming() && self.lifted {
            return self.send(DeviceMsg::Nak {
                id,
                reason: NakReason::Lifted,
            });
        }
        if command == Command::Stop {
            self.stop_all(Outcome::Stopped, board);
            // A stop does not move the newest ID: IDs of other sources
            // stay valid after it.
            let newest = self.newest_id;
            self.accept(id);
            self.newest_id = newest;
            self.finish(Finished {
                id,
                outcome: Outcome::Completed,
                ticks_left: 0,
                ticks_right: 0,
            });
            return;
        }
        if let Command::Blade { on } = command {
            // Not the controller's: it runs beside a motion, which goes on.
            self.set_blade(on, board);
            self.accept(id);
            self.finish(Finished {
                id,
                outcome: Outcome::Completed,
                ticks_left: 0,
                ticks_right: 0,
            });
            return;
        }
        let started = if after == 0 {
            self.controller.start(id, command, now_ms, board)
        } else if self.controller.last_id() == Some(after) {
            // It follows the last motion in line: it waits behind it.
            self.controller.enqueue(id, command)
        } else if self.controller.holds(after) {
            // Another motion already waits behind the one it names.
            Err(NakReason::Busy)
        } else if self.completed(after) {
            // Its predecessor reached its target before it came: it starts
            // now if nothing else runs.
            self.controller.start(id, command, now_ms, board)
        } else {
            // Its predecessor ended short of its target, or is not known.
            Err(NakReason::Dropped)
        };
        match started {
            Ok(()) => {
                self.obstacle_stop = false;
                self.accept(id);
            }
            Err(reason) => self.send(DeviceMsg::Nak { id, reason }),
        }
    }

    fn accept(&mut self, id: u64) {
        self.newest_id = id;
        self.stats.executed += 1;
        self.cache[self.cache_next] = (id, Answer::Ack);
        self.cache_next = (self.cache_next + 1) % ANSWER_CACHE;
        // The log holds at most a few entries between polls; a full log
        // means the shell stopped draining it, and the entry is dropped.
        let _ = self.executed.push(id);
        self.send(DeviceMsg::Ack { id });
    }

    fn finish(&mut self, f: Finished) {
        if f.outcome == Outcome::Obstructed {
            self.obstacle_stop = true;
        }
        let done = Answer::Done {
            outcome: f.outcome,
            ticks_left: f.ticks_left,
            ticks_right: f.ticks_right,
        };
        if let Some(slot) = self.cache.iter_mut().find(|(i, _)| *i == f.id) {
            slot.1 = done;
        }
        self.send(done.msg(f.id));
    }

    /// Whether command `id` is cached as having completed.
    fn completed(&self, id: u64) -> bool {
        matches!(
            self.cached(id),
            Some(DeviceMsg::Done {
                outcome: Outcome::Completed,
                ..
            })
        )
    }

    fn cached(&self, id: u64) -> Option<DeviceMsg> {
        self.cache
            .iter()
            .find(|(i, _)| *i == id && id != 0)
            .map(|(_, a)| a.msg(id))
    }

    fn send(&mut self, msg: DeviceMsg) {
        if !self.outbox.push(msg) {
            // Full: make room by dropping the oldest message if it is a
            // report; answers are never dropped for reports.
            if let Some(DeviceMsg::Report(_)) = self.outbox.items[self.outbox.head] {
                self.outbox.pop();
                self.outbox.push(msg);
            }
        }
    }

    /// One control period: the body's safety rule, the dead-man switch,
    /// the dock's contacts, the executor, reports.
    pub fn tick(&mut self, now_ms: u64, board: &mut impl Board) {
        self.boot(board);
        self.now_ms = now_ms;
        self.guard_body(board);
        if self.armed && now_ms.saturating_sub(self.last_host_ms) > self.config.deadman_ms {
            self.armed = false;
            self.stats.deadman_trips += 1;
            // A scan alone goes on: it moves no wheel. One with motions
            // waiting behind it stops too, and they are dropped.
            if self.controller.is_moving() || self.controller.waiting() > 0 {
                self.halt(Outcome::DeadMan, board);
            }
            // The blade stops with the wheels.
            self.set_blade(false, board);
        }
        let contacts = board.on_contacts();
        if contacts && !self.on_contacts && self.controller.is_driving_forward() {
            self.halt(Outcome::Docked, board);
        }
        self.on_contacts = contacts;
        let out = self.controller.step(now_ms, board);
        if self.controller.is_moving() || out.finished.is_some() {
            self.last_active_ms = now_ms;
        }
        self.ended(out.finished, out.dropped);
        if let Some(reading) = out.scan_reading {
            self.last_scan = Some(reading);
            self.report(now_ms, board);
        } else if now_ms >= self.next_report_ms {
            self.report(now_ms, board);
        }
    }

    /// The safety rule of the body: lifted, or pitched or rolled past the
    /// limit, stops the wheels and the blade in this control period.
    fn guard_body(&mut self, board: &mut impl Board) {
        let a = board.attitude();
        self.attitude = a;
        let unsafe_now = a.lifted || self.tilted();
        if unsafe_now && !self.lifted {
            self.stats.lift_stops += 1;
        }
        if unsafe_now && (self.controller.is_moving() || self.blade_on || !self.lifted) {
            self.stop_all(Outcome::Lifted, board);
        }
        self.lifted = unsafe_now;
    }

    /// Whether the last attitude read pitches or rolls past the limit.
    fn tilted(&self) -> bool {
        let limit = self.config.tilt_limit_mdeg;
        self.attitude.pitch_mdeg.abs() > limit || self.attitude.roll_mdeg.abs() > limit
    }

    fn report(&mut self, now_ms: u64, board: &mut impl Board) {
        let (ticks_left, ticks_right) = board.ticks();
        let (lidar_angle_mdeg, lidar_mm) = match self.last_scan.take() {
            Some(r) => r,
            None => (board.angle_mdeg(), board.range_mm()),
        };
        // The attitude of this control period, read once by the safety rule.
        let attitude = self.attitude;
        let charge_ma = board.charge_ma();
        let tilted = self.tilted();
        let flag = |on: bool, bit: u32| if on { bit } else { 0 };
        let flags = flag(self.armed, report_flags::ARMED)
            | flag(self.controller.is_moving(), report_flags::MOVING)
            | flag(self.obstacle_stop, report_flags::OBSTACLE_STOP)
            | flag(self.blade_on, report_flags::BLADE)
            | flag(board.on_contacts(), report_flags::DOCKED)
            | flag(charge_ma > 0, report_flags::CHARGING)
            | flag(board.is_wet(), report_flags::RAIN)
            | flag(attitude.lifted, report_flags::LIFTED)
            | flag(tilted, report_flags::TILTED);
        let report = Report {
            seq: self.report_seq,
            time_ms: now_ms,
            ticks_left,
            ticks_right,
            ultrasonic_mm: board.ranges_mm(),
            lidar_mm,
            lidar_angle_mdeg,
            heading_mdeg: board.heading_mdeg(),
            active_id: self.controller.active_id().unwrap_or(0),
            flags,
            battery_mv: board.pack_mv(),
            charge_ma,
            pitch_mdeg: attitude.pitch_mdeg,
            roll_mdeg: attitude.roll_mdeg,
        };
        self.report_seq = self.report_seq.wrapping_add(1);
        let idle = now_ms.saturating_sub(self.last_active_ms) >= self.config.idle_after_ms;
        self.next_report_ms = now_ms
            + if idle {
                self.config.idle_report_period_ms
            } else {
                self.config.report_period_ms
            };
        self.send(DeviceMsg::Report(report));
    }

    /// Writes the next frame to send into `out` and returns its length.
    /// `out` must hold [`crate::link::MAX_FRAME`] bytes.
    pub fn poll_transmit(&mut self, out: &mut [u8]) -> Option<usize> {
        let msg = self.outbox.pop()?;
        encode_frame(
            &DeviceFrame {
                epoch: self.config.epoch,
                msg,
            },
            out,
        )
    }

    /// The next command ID this device executed (its execution log), oldest first.
    pub fn poll_executed(&mut self) -> Option<u64> {
        self.executed.pop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::tests::MockBoard;
    use crate::link::{decode_frame, MAX_FRAME};
    use std::vec::Vec;

    fn drain(d: &mut Device) -> Vec<DeviceMsg> {
        let mut v = Vec::new();
        let mut buf = [0u8; MAX_FRAME];
        while let Some(n) = d.poll_transmit(&mut buf) {
            let f: DeviceFrame = decode_frame(&mut buf[..n - 1]).unwrap();
            assert_eq!(f.epoch, d.epoch());
            v.push(f.msg);
        }
        v
    }

    fn cmd(id: u64, command: Command) -> HostFrame {
        HostFrame::Command {
            id,
            board: 0,
            after: 0,
            command,
        }
    }

    /// The times of the reports sent while ticking from `from` to `to`.
    fn report_times(d: &mut Device, b: &mut MockBoard, from: u64, to: u64) -> Vec<u64> {
        let mut times = Vec::new();
        let mut t = from;
        while t < to {
            d.tick(t, b);
            b.physics();
            for m in drain(d) {
                if let DeviceMsg::Report(r) = m {
                    times.push(r.time_ms);
                }
            }
            t += 10;
        }
        times
    }

    /// A command to follow motion `after`.
    fn follow(id: u64, after: u64, command: Command) -> HostFrame {
        HostFrame::Command {
            id,
            board: 0,
            after,
            command,
        }
    }

    /// One control period of [`drive`].
    struct Period {
        /// The messages it sent, but the reports.
        msgs: Vec<DeviceMsg>,
        /// The duties it left.
        duty: (i16, i16),
        /// The motion running after it.
        active: Option<u64>,
    }

    /// Control periods every 10 ms from `from`, with heartbeats and the
    /// wheels moving, until nothing runs (at most `n` of them).
    fn drive(d: &mut Device, b: &mut MockBoard, from: u64, n: usize) -> Vec<Period> {
        let mut periods = Vec::new();
        for k in 0..n {
            let t = from + 10 * k as u64;
            d.handle_frame(HostFrame::Heartbeat { seq: k as u32 }, t, b);
            d.tick(t, b);
            let msgs = drain(d)
                .into_iter()
                .filter(|m| !matches!(m, DeviceMsg::Report(_)))
                .collect();
            let active = d.controller.active_id();
            periods.push(Period {
                msgs,
                duty: b.duty,
                active,
            });
            if active.is_none() {
                break;
            }
            b.physics();
        }
        periods
    }

    /// The DONEs among `msgs`: (id, outcome, left ticks, right ticks).
    fn dones<'a>(msgs: impl IntoIterator<Item = &'a DeviceMsg>) -> Vec<(u64, Outcome, i32, i32)> {
        msgs.into_iter()
            .filter_map(|m| match *m {
                DeviceMsg::Done {
                    id,
                    outcome,
                    ticks_left,
                    ticks_right,
                } => Some((id, outcome, ticks_left, ticks_right)),
                _ => None,
            })
            .collect()
    }

    /// The index of the period that sent the DONE of `id`.
    fn done_at(periods: &[Period], id: u64) -> usize {
        periods
            .iter()
            .position(|p| dones(&p.msgs).iter().any(|e| e.0 == id))
            .expect("a DONE")
    }

    #[test]
    fn a_forward_sent_after_a_forward_is_acked_at_once_and_takes_over_at_cruise() {
        let mut b = MockBoard::new();
        // The mock's wheels stop with their duty: nothing coasts.
        let mut d = Device::new(DeviceConfig {
            params: RobotParams {
                coast_ms: 0,
                ..RobotParams::THESIS
            },
            ..DeviceConfig::new(7)
        });
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 5_010 }), 0, &mut b);
        d.handle_frame(follow(2, 1, Command::Forward { ticks: 5_000 }), 0, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 1 }, DeviceMsg::Ack { id: 2 }]
        );
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), Some(2));
        assert_eq!(d.poll_executed(), None);
        let periods = drive(&mut d, &mut b, 0, 1_000);
        let (k1, k2) = (done_at(&periods, 1), done_at(&periods, 2));
        // The second runs from the control period the first ended in.
        assert_eq!(periods[k1].active, Some(2));
        assert_eq!(periods[k1 - 1].active, Some(1));
        // The first ran at cruise to its very end (no slow zone), and the
        // motors never stopped between the two.
        let cruise = d.config.params.cruise_duty;
        assert!(periods[..=k1].iter().all(|p| p.duty == (cruise, cruise)));
        assert!(periods[..k2].iter().all(|p| p.duty.0 > 0 && p.duty.1 > 0));
        assert_eq!(b.duty, (0, 0));
        let ends = dones(periods.iter().flat_map(|p| &p.msgs));
        let [(1, Outcome::Completed, l1, r1), (2, Outcome::Completed, l2, r2)] = ends[..] else {
            panic!("{ends:?}");
        };
        // Each DONE counts its own ticks (20 a period: the first went 10
        // past its target); together they are the wheels' travel.
        assert_eq!((l1, r1), (5_020, 5_020));
        assert_eq!((l1 + l2, r1 + r2), (b.ticks.0 as i32, b.ticks.1 as i32));
        assert!((10_010..10_020).contains(&b.ticks.0), "{:?}", b.ticks);
    }

    #[test]
    fn a_turn_sent_after_a_forward_starts_the_period_the_forward_ends() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 4_000 }), 0, &mut b);
        let turn = Command::Turn {
            left: false,
            mdeg: 30_000,
        };
        d.handle_frame(follow(2, 1, turn), 0, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 1 }, DeviceMsg::Ack { id: 2 }]
        );
        let periods = drive(&mut d, &mut b, 0, 1_000);
        let k1 = done_at(&periods, 1);
        assert_eq!(periods[k1].active, Some(2));
        // The forward slowed down to its end and the motors stopped before
        // the turn.
        let slow = d.config.params.slow_duty;
        assert_eq!(periods[k1 - 1].duty, (slow, slow));
        assert_eq!(periods[k1].duty, (0, 0));
        let spin = periods[k1 + 1].duty;
        assert!(spin.0 > 0 && spin.1 < 0, "{spin:?}");
        let ends = dones(periods.iter().flat_map(|p| &p.msgs));
        assert_eq!(
            ends.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>(),
            [(1, Outcome::Completed), (2, Outcome::Completed)]
        );
    }

    #[test]
    fn whatever_stops_the_robot_drops_the_waiting_motions_after_the_running_one() {
        use crate::hal::Attitude;
        let stoppers = [
            ("stop", Outcome::Stopped),
            ("obstacle", Outcome::Obstructed),
            ("dead-man", Outcome::DeadMan),
            ("lift", Outcome::Lifted),
            ("dock", Outcome::Docked),
        ];
        for (what, outcome) in stoppers {
            let mut b = MockBoard::new();
            let mut d = Device::new(DeviceConfig::new(7));
            d.handle_frame(HostFrame::Arm, 0, &mut b);
            d.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut b);
            d.handle_frame(cmd(2, Command::Forward { ticks: 50_000 }), 0, &mut b);
            d.handle_frame(follow(3, 2, Command::Forward { ticks: 500 }), 0, &mut b);
            let turn = Command::Turn {
                left: true,
                mdeg: 90_000,
            };
            d.handle_frame(follow(4, 3, turn), 0, &mut b);
            drive(&mut d, &mut b, 0, 10);
            drain(&mut d);
            let mut t = 100;
            match what {
                "stop" => d.handle_frame(cmd(5, Command::Stop), t, &mut b),
                "obstacle" => b.front_mm = 20,
                "lift" => {
                    b.attitude = Attitude {
                        lifted: true,
                        ..Attitude::default()
                    }
                }
                "dock" => b.contacts = true,
                _ => {}
            }
            let mut msgs = drain(&mut d);
            while d.controller.active_id().is_some() {
                d.tick(t, &mut b);
                msgs.extend(drain(&mut d));
                b.physics();
                t += 10;
                assert!(t < 2_000, "{what}: never stops");
            }
            let ends = dones(&msgs);
            assert_eq!(
                ends.len(),
                3 + usize::from(what == "stop"),
                "{what}: {ends:?}"
            );
            // The running one first, with its ticks, then the waiting ones
            // in order, with the same outcome and none.
            assert_eq!((ends[0].0, ends[0].1), (2, outcome), "{what}");
            assert!(ends[0].2 > 0, "{what}: {ends:?}");
            assert_eq!(
                ends[1..3],
                [(3, outcome, 0, 0), (4, outcome, 0, 0)],
                "{what}"
            );
            if what == "stop" {
                assert_eq!(ends[3], (5, Outcome::Completed, 0, 0));
            }
            assert_eq!(b.duty, (0, 0), "{what}");
            assert_eq!(d.controller.waiting(), 0, "{what}");
            // A copy of a dropped one gets its DONE again, and does not run.
            d.handle_frame(follow(3, 2, Command::Forward { ticks: 500 }), t, &mut b);
            assert_eq!(drain(&mut d), [done(3, outcome)], "{what}");
            d.tick(t + 10, &mut b);
            assert_eq!((b.duty, d.controller.active_id()), ((0, 0), None), "{what}");
            // Nor does one sent after a dropped one.
            d.handle_frame(HostFrame::Arm, t + 20, &mut b);
            b.attitude = Attitude::default();
            d.tick(t + 20, &mut b);
            drain(&mut d);
            d.handle_frame(follow(6, 4, Command::Scan), t + 20, &mut b);
            assert_eq!(
                drain(&mut d),
                [DeviceMsg::Nak {
                    id: 6,
                    reason: NakReason::Dropped
                }],
                "{what}"
            );
        }
    }

    #[test]
    fn a_deadman_trip_during_a_scan_with_a_move_waiting_ends_both() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(9));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Scan), 0, &mut b);
        d.handle_frame(follow(2, 1, Command::Forward { ticks: 1_000 }), 0, &mut b);
        drain(&mut d);
        // The host falls silent before the scan (about 600 ms) ends: the
        // forward must not start on a disarmed board.
        let mut msgs = Vec::new();
        for t in (0..2_000).step_by(10) {
            d.tick(t, &mut b);
            msgs.extend(drain(&mut d));
            assert_eq!(b.duty, (0, 0), "at {t}");
            b.physics();
        }
        assert!(!d.is_armed());
        assert_eq!(
            dones(&msgs),
            [(1, Outcome::DeadMan, 0, 0), (2, Outcome::DeadMan, 0, 0)]
        );
    }

    #[test]
    fn a_motion_after_one_that_ended_short_of_its_target_is_refused_and_does_not_run() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        // 1 is stopped, 3 runs into an obstacle.
        d.handle_frame(cmd(1, Command::Forward { ticks: 50_000 }), 0, &mut b);
        drive(&mut d, &mut b, 0, 5);
        d.handle_frame(cmd(2, Command::Stop), 50, &mut b);
        d.handle_frame(cmd(3, Command::Forward { ticks: 50_000 }), 50, &mut b);
        b.front_mm = 20;
        drive(&mut d, &mut b, 60, 5);
        b.front_mm = 0;
        let msgs = drain(&mut d);
        assert!(msgs.is_empty(), "{msgs:?}");
        while d.poll_executed().is_some() {}
        // After the stopped one, the obstructed one, or one never heard of.
        for (id, after) in [(10, 1), (11, 3), (12, 99)] {
            d.handle_frame(
                follow(id, after, Command::Forward { ticks: 100 }),
                100,
                &mut b,
            );
            assert_eq!(
                drain(&mut d),
                [DeviceMsg::Nak {
                    id,
                    reason: NakReason::Dropped
                }],
                "after {after}"
            );
            d.tick(110, &mut b);
            drain(&mut d);
            assert_eq!((b.duty, d.controller.active_id()), ((0, 0), None));
        }
        assert_eq!(d.poll_executed(), None);
        // Refused, not remembered: it may come again without `after`.
        d.handle_frame(cmd(10, Command::Forward { ticks: 100 }), 120, &mut b);
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 10 }]);
    }

    #[test]
    fn a_motion_after_one_that_completed_before_it_came_runs_at_once() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 200 }), 0, &mut b);
        let periods = drive(&mut d, &mut b, 0, 100);
        assert_eq!(
            dones(periods.iter().flat_map(|p| &p.msgs))
                .iter()
                .map(|e| (e.0, e.1))
                .collect::<Vec<_>>(),
            [(1, Outcome::Completed)]
        );
        d.handle_frame(
            follow(2, 1, Command::Backward { ticks: 200 }),
            1_000,
            &mut b,
        );
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 2 }]);
        assert_eq!(d.controller.active_id(), Some(2));
        d.tick(1_000, &mut b);
        drain(&mut d);
        assert!(b.duty.0 < 0 && b.duty.1 < 0, "{:?}", b.duty);
        // While another motion runs, a completed predecessor does not make
        // room: busy, as without `after`.
        d.handle_frame(follow(3, 1, Command::Scan), 1_010, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 3,
                reason: NakReason::Busy
            }]
        );
    }

    #[test]
    fn a_full_queue_is_busy() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 50_000 }), 0, &mut b);
        for id in 2..2 + MOTION_QUEUE as u64 {
            d.handle_frame(follow(id, id - 1, Command::Scan), 0, &mut b);
        }
        let last = 1 + MOTION_QUEUE as u64;
        assert_eq!(drain(&mut d).len(), 1 + MOTION_QUEUE);
        let busy = |id| DeviceMsg::Nak {
            id,
            reason: NakReason::Busy,
        };
        d.handle_frame(follow(10, last, Command::Scan), 1, &mut b);
        assert_eq!(drain(&mut d), [busy(10)]);
        // Naming the running one while another waits behind it: that
        // place is taken.
        d.handle_frame(follow(11, 1, Command::Scan), 1, &mut b);
        assert_eq!(drain(&mut d), [busy(11)]);
        assert_eq!(d.controller.waiting(), MOTION_QUEUE);
        assert_eq!(d.stats().executed, 1 + MOTION_QUEUE as u32);
    }

    #[test]
    fn a_copy_of_a_waiting_command_is_answered_from_the_cache_and_not_queued_again() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 1_000 }), 0, &mut b);
        d.handle_frame(follow(2, 1, Command::Forward { ticks: 1_000 }), 0, &mut b);
        d.handle_frame(follow(2, 1, Command::Forward { ticks: 1_000 }), 1, &mut b);
        assert_eq!(
            drain(&mut d),
            [
                DeviceMsg::Ack { id: 1 },
                DeviceMsg::Ack { id: 2 },
                DeviceMsg::Ack { id: 2 }
            ]
        );
        assert_eq!(d.stats().duplicates, 1);
        assert_eq!(d.controller.waiting(), 1);
        // A stale one naming the running motion stays stale.
        d.handle_frame(follow(1, 1, Command::Scan), 2, &mut b);
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 1 }]);
        d.handle_frame(follow(3, 2, Command::Scan), 2, &mut b);
        d.handle_frame(cmd(0, Command::Scan), 2, &mut b);
        drain(&mut d);
        let periods = drive(&mut d, &mut b, 10, 1_000);
        let ends = dones(periods.iter().flat_map(|p| &p.msgs));
        assert_eq!(
            ends.iter().map(|e| e.0).collect::<Vec<_>>(),
            [1, 2, 3],
            "{ends:?}"
        );
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), Some(2));
        assert_eq!(d.poll_executed(), Some(3));
        assert_eq!(d.poll_executed(), None);
    }

    #[test]
    fn a_robot_standing_idle_reports_slower_and_a_command_brings_the_rate_back() {
        let mut b = MockBoard::new();
        let cfg = DeviceConfig::new(3);
        let mut d = Device::new(cfg);
        // Idle from boot: 20 Hz for the first two seconds, then 2 Hz.
        let early = report_times(&mut d, &mut b, 0, cfg.idle_after_ms);
        assert_eq!(early.len() as u64, cfg.idle_after_ms / cfg.report_period_ms);
        let late = report_times(&mut d, &mut b, cfg.idle_after_ms, 6_000);
        assert!(
            late.windows(2)
                .all(|w| w[1] - w[0] == cfg.idle_report_period_ms),
            "{late:?}"
        );
        // A command is activity: the next reports come at the full rate.
        d.handle_frame(HostFrame::Arm, 6_000, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 2_000 }), 6_000, &mut b);
        let busy = report_times(&mut d, &mut b, 6_000, 7_000);
        assert!(busy.len() >= 15, "{busy:?}");
        assert!(
            busy.windows(2)
                .skip(1)
                .all(|w| w[1] - w[0] == cfg.report_period_ms),
            "{busy:?}"
        );
    }

    /// The outcome of command `id` among `msgs`.
    fn outcome_of(msgs: &[DeviceMsg], id: u64) -> Option<Outcome> {
        msgs.iter().find_map(|m| match *m {
            DeviceMsg::Done { id: i, outcome, .. } if i == id => Some(outcome),
            _ => None,
        })
    }

    #[test]
    fn a_lift_or_a_tilt_stops_wheels_and_blade_in_the_same_control_period() {
        use crate::hal::Attitude;
        let lifted = Attitude {
            lifted: true,
            ..Attitude::default()
        };
        let tilted = Attitude {
            roll_mdeg: -40_000,
            ..Attitude::default()
        };
        for (what, attitude) in [("lifted", lifted), ("tilted", tilted)] {
            let mut b = MockBoard::new();
            let mut d = Device::new(DeviceConfig::new(9));
            d.handle_frame(HostFrame::Arm, 0, &mut b);
            d.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut b);
            d.handle_frame(cmd(2, Command::Forward { ticks: 50_000 }), 0, &mut b);
            for t in (0..100).step_by(10) {
                d.handle_frame(HostFrame::Heartbeat { seq: 0 }, t, &mut b);
                d.tick(t, &mut b);
                b.physics();
            }
            assert!(b.blade && b.duty != (0, 0), "{what}: mowing");
            drain(&mut d);
            b.attitude = attitude;
            d.tick(100, &mut b);
            assert_eq!(b.duty, (0, 0), "{what}: wheels stopped at once");
            assert!(!b.blade, "{what}: blade stopped at once");
            assert!(d.is_lifted());
            assert_eq!(d.stats().lift_stops, 1);
            let msgs = drain(&mut d);
            assert_eq!(outcome_of(&msgs, 2), Some(Outcome::Lifted), "{what}");
            // Whatever the host asks meanwhile: no wheels, no blade.
            for (id, c) in [
                (3, Command::Forward { ticks: 100 }),
                (4, Command::Blade { on: true }),
                (
                    5,
                    Command::Turn {
                        left: true,
                        mdeg: 9_000,
                    },
                ),
            ] {
                d.handle_frame(cmd(id, c), 110, &mut b);
                assert_eq!(
                    drain(&mut d),
                    [DeviceMsg::Nak {
                        id,
                        reason: NakReason::Lifted
                    }],
                    "{what}: {c:?}"
                );
            }
            let report = |d: &mut Device, b: &mut MockBoard, t: u64| {
                d.tick(t, b);
                drain(d).into_iter().find_map(|m| match m {
                    DeviceMsg::Report(r) => Some(r),
                    _ => None,
                })
            };
            let r = report(&mut d, &mut b, 200).expect("a report");
            let bit = if attitude.lifted {
                report_flags::LIFTED
            } else {
                report_flags::TILTED
            };
            assert_ne!(r.flags & bit, 0, "{what}: reported");
            assert_eq!(r.flags & (report_flags::BLADE | report_flags::MOVING), 0);
            // Set down again: the host may drive once more.
            b.attitude = Attitude::default();
            d.tick(300, &mut b);
            assert!(!d.is_lifted());
            d.handle_frame(cmd(6, Command::Blade { on: true }), 300, &mut b);
            assert!(b.blade, "{what}: the blade runs again when asked");
            assert_eq!(d.stats().lift_stops, 1);
        }
    }

    #[test]
    fn a_pitch_within_the_limit_does_not_stop_the_mower() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(9));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 50_000 }), 0, &mut b);
        b.attitude.pitch_mdeg = 20_000; // a slope
        d.tick(10, &mut b);
        assert_ne!(b.duty, (0, 0));
        assert_eq!(d.stats().lift_stops, 0);
    }

    #[test]
    fn a_forward_move_ends_where_the_dock_contacts_close_and_the_report_says_so() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(4));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 50_000 }), 0, &mut b);
        d.tick(10, &mut b);
        b.physics();
        drain(&mut d);
        b.contacts = true;
        d.tick(20, &mut b);
        assert_eq!(b.duty, (0, 0));
        let msgs = drain(&mut d);
        assert_eq!(outcome_of(&msgs, 1), Some(Outcome::Docked));
        d.handle_frame(HostFrame::Heartbeat { seq: 1 }, 100, &mut b);
        // Leaving the dock backwards is not stopped by the contacts.
        d.handle_frame(cmd(2, Command::Backward { ticks: 500 }), 100, &mut b);
        d.tick(110, &mut b);
        assert_ne!(b.duty, (0, 0));
        let r = drain(&mut d)
            .into_iter()
            .find_map(|m| match m {
                DeviceMsg::Report(r) => Some(r),
                _ => None,
            })
            .expect("a report");
        assert_ne!(r.flags & report_flags::DOCKED, 0);
        assert_ne!(r.flags & report_flags::CHARGING, 0);
        assert_eq!(r.charge_ma, 1_000);
        assert_eq!(r.battery_mv, 25_000);
    }

    #[test]
    fn motion_needs_arming() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(cmd(1, Command::Forward { ticks: 100 }), 0, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 1,
                reason: NakReason::NotArmed
            }]
        );
        d.handle_frame(HostFrame::Arm, 1, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 100 }), 2, &mut b);
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 1 }]);
    }

    #[test]
    fn a_command_meant_for_another_boot_is_refused_and_not_run() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        let for_board = |id, board, command| HostFrame::Command {
            id,
            board,
            after: 0,
            command,
        };
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(for_board(1, 7, Command::Forward { ticks: 500 }), 0, &mut b);
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 1 }]);
        // Sent to the board before a reset: refused, whatever it is.
        d.handle_frame(for_board(2, 6, Command::Forward { ticks: 500 }), 1, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 2,
                reason: NakReason::OtherBoard
            }]
        );
        // A stop for another boot is not run as that command, but the
        // motors stop: the motion in progress ends.
        d.handle_frame(for_board(3, 6, Command::Stop), 2, &mut b);
        let msgs = drain(&mut d);
        assert!(
            msgs.contains(&DeviceMsg::Nak {
                id: 3,
                reason: NakReason::OtherBoard
            }),
            "{msgs:?}"
        );
        assert!(
            msgs.iter().any(|m| matches!(
                m,
                DeviceMsg::Done {
                    id: 1,
                    outcome: Outcome::Stopped,
                    ..
                }
            )),
            "{msgs:?}"
        );
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), None);
        // The board's own epoch, or none named, runs.
        d.handle_frame(for_board(4, 0, Command::Scan), 3, &mut b);
        assert_eq!(drain(&mut d), [DeviceMsg::Ack { id: 4 }]);
    }

    #[test]
    fn duplicate_is_answered_from_cache_not_run_again() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(5, Command::Forward { ticks: 100 }), 0, &mut b);
        d.handle_frame(cmd(5, Command::Forward { ticks: 100 }), 1, &mut b);
        let msgs = drain(&mut d);
        assert_eq!(msgs, [DeviceMsg::Ack { id: 5 }, DeviceMsg::Ack { id: 5 }]);
        assert_eq!(d.poll_executed(), Some(5));
        assert_eq!(d.poll_executed(), None);
        assert_eq!(d.stats().duplicates, 1);
        // Run it to the end; a duplicate now gets the cached DONE.
        for t in 0..200 {
            d.tick(t * 10, &mut b);
            d.handle_frame(HostFrame::Heartbeat { seq: t as u32 }, t * 10, &mut b);
            b.physics();
        }
        let done = drain(&mut d)
            .into_iter()
            .find(|m| matches!(m, DeviceMsg::Done { .. }))
            .unwrap();
        d.handle_frame(cmd(5, Command::Forward { ticks: 100 }), 2000, &mut b);
        assert_eq!(drain(&mut d), [done]);
        assert_eq!(d.poll_executed(), None);
        // An older, uncached ID is stale, but a stop always runs.
        d.handle_frame(cmd(4, Command::Scan), 2001, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 4,
                reason: NakReason::Stale
            }]
        );
        d.handle_frame(cmd(3, Command::Stop), 2002, &mut b);
        assert!(drain(&mut d).contains(&DeviceMsg::Ack { id: 3 }));
        d.handle_frame(cmd(4, Command::Scan), 2003, &mut b);
        assert!(matches!(
            drain(&mut d)[..],
            [DeviceMsg::Nak {
                id: 4,
                reason: NakReason::Stale
            }]
        ));
    }

    #[test]
    fn deadman_stops_motion_and_disarms() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(9));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 1_000_000 }), 0, &mut b);
        let mut t = 0;
        while d.is_armed() {
            d.tick(t, &mut b);
            b.physics();
            t += 10;
            assert!(t < 2000);
        }
        assert!((500..=520).contains(&t), "tripped at {t}");
        assert_eq!(b.duty, (0, 0));
        let msgs = drain(&mut d);
        assert!(msgs.iter().any(|m| matches!(
            m,
            DeviceMsg::Done {
                id: 1,
                outcome: Outcome::DeadMan,
                ..
            }
        )));
        d.handle_frame(cmd(2, Command::Forward { ticks: 10 }), t, &mut b);
        assert!(drain(&mut d).contains(&DeviceMsg::Nak {
            id: 2,
            reason: NakReason::NotArmed
        }));
    }

    #[test]
    fn stop_preempts_and_garbage_is_nakked() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(9));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(
            cmd(
                1,
                Command::Turn {
                    left: false,
                    mdeg: 90_000,
                },
            ),
            0,
            &mut b,
        );
        d.handle_frame(cmd(2, Command::Forward { ticks: 10 }), 0, &mut b);
        d.handle_frame(cmd(3, Command::Stop), 0, &mut b);
        let msgs = drain(&mut d);
        assert!(msgs.contains(&DeviceMsg::Nak {
            id: 2,
            reason: NakReason::Busy
        }));
        assert!(msgs.iter().any(|m| matches!(
            m,
            DeviceMsg::Done {
                id: 1,
                outcome: Outcome::Stopped,
                ..
            }
        )));
        d.handle_bytes(&[1, 2, 3, 0], 1, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 0,
                reason: NakReason::Garbled
            }]
        );
    }

    fn done(id: u64, outcome: Outcome) -> DeviceMsg {
        DeviceMsg::Done {
            id,
            outcome,
            ticks_left: 0,
            ticks_right: 0,
        }
    }

    /// The flags of the report the next tick at `t` sends (the report is
    /// due: `t` is past the next report time).
    fn report_flags_at(d: &mut Device, b: &mut MockBoard, t: u64) -> u32 {
        d.next_report_ms = 0;
        d.tick(t, b);
        drain(d)
            .into_iter()
            .find_map(|m| match m {
                DeviceMsg::Report(r) => Some(r.flags),
                _ => None,
            })
            .expect("a report")
    }

    #[test]
    fn the_blade_turns_on_and_off_at_once_and_the_reports_say_so() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        assert_eq!(report_flags_at(&mut d, &mut b, 0) & report_flags::BLADE, 0);
        d.handle_frame(cmd(1, Command::Blade { on: true }), 1, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 1 }, done(1, Outcome::Completed)]
        );
        assert!(b.blade && d.is_blade_on());
        let flags = report_flags_at(&mut d, &mut b, 2);
        assert_eq!(flags, report_flags::ARMED | report_flags::BLADE);
        d.handle_frame(cmd(2, Command::Blade { on: false }), 3, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 2 }, done(2, Outcome::Completed)]
        );
        assert!(!b.blade && !d.is_blade_on());
        assert_eq!(report_flags_at(&mut d, &mut b, 4), report_flags::ARMED);
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), Some(2));
        assert_eq!(d.poll_executed(), None);
        assert_eq!(d.stats().executed, 2);
    }

    #[test]
    fn a_repeated_blade_command_is_answered_from_the_cache_and_not_run_again() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut b);
        d.handle_frame(cmd(2, Command::Blade { on: false }), 1, &mut b);
        drain(&mut d);
        // A late copy of the first: its cached DONE, and the blade stays off.
        d.handle_frame(cmd(1, Command::Blade { on: true }), 2, &mut b);
        assert_eq!(drain(&mut d), [done(1, Outcome::Completed)]);
        assert!(!b.blade && !d.is_blade_on());
        assert_eq!(d.stats().duplicates, 1);
        assert_eq!(d.stats().executed, 2);
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), Some(2));
        assert_eq!(d.poll_executed(), None);
        // An older ID no longer cached is stale, on or off.
        for id in 3..3 + ANSWER_CACHE as u64 {
            d.handle_frame(cmd(id, Command::Blade { on: false }), 3, &mut b);
        }
        drain(&mut d);
        for on in [true, false] {
            d.handle_frame(cmd(2, Command::Blade { on }), 4, &mut b);
            assert_eq!(
                drain(&mut d),
                [DeviceMsg::Nak {
                    id: 2,
                    reason: NakReason::Stale
                }]
            );
        }
        assert!(!b.blade);
    }

    #[test]
    fn turning_the_blade_on_needs_arming_and_turning_it_off_does_not() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Nak {
                id: 1,
                reason: NakReason::NotArmed
            }]
        );
        assert!(!b.blade && !d.is_blade_on());
        d.handle_frame(cmd(2, Command::Blade { on: false }), 1, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 2 }, done(2, Outcome::Completed)]
        );
        assert_eq!(d.poll_executed(), Some(2));
        assert_eq!(d.poll_executed(), None);
        d.handle_frame(HostFrame::Arm, 2, &mut b);
        d.handle_frame(cmd(3, Command::Blade { on: true }), 2, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 3 }, done(3, Outcome::Completed)]
        );
        assert!(b.blade);
    }

    #[test]
    fn the_blade_runs_beside_a_motion_which_is_neither_busy_nor_ended() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Forward { ticks: 2_000 }), 0, &mut b);
        for t in 0..5 {
            d.tick(t * 10, &mut b);
            b.physics();
        }
        drain(&mut d);
        d.handle_frame(cmd(2, Command::Blade { on: true }), 50, &mut b);
        assert_eq!(
            drain(&mut d),
            [DeviceMsg::Ack { id: 2 }, done(2, Outcome::Completed)]
        );
        assert!(b.blade);
        let flags = report_flags_at(&mut d, &mut b, 60);
        assert_eq!(
            flags,
            report_flags::ARMED | report_flags::MOVING | report_flags::BLADE
        );
        // The motion runs to its end, the blade on all the way.
        let mut msgs = Vec::new();
        for t in 7..300 {
            d.handle_frame(HostFrame::Heartbeat { seq: t as u32 }, t * 10, &mut b);
            d.tick(t * 10, &mut b);
            b.physics();
            msgs.extend(drain(&mut d));
        }
        let ends: Vec<_> = msgs
            .iter()
            .filter_map(|m| match m {
                DeviceMsg::Done { id, outcome, .. } => Some((*id, *outcome)),
                _ => None,
            })
            .collect();
        assert_eq!(ends, [(1, Outcome::Completed)]);
        assert!(b.blade && d.is_blade_on());
    }

    #[test]
    fn a_stop_and_a_deadman_trip_turn_the_blade_off_with_the_wheels() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(9));
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut b);
        d.handle_frame(cmd(2, Command::Forward { ticks: 1_000_000 }), 0, &mut b);
        d.tick(0, &mut b);
        b.physics();
        drain(&mut d);
        d.handle_frame(cmd(3, Command::Stop), 10, &mut b);
        let msgs = drain(&mut d);
        assert!(
            msgs.iter().any(|m| matches!(
                m,
                DeviceMsg::Done {
                    id: 2,
                    outcome: Outcome::Stopped,
                    ..
                }
            )),
            "{msgs:?}"
        );
        assert!(msgs.contains(&DeviceMsg::Ack { id: 3 }), "{msgs:?}");
        assert_eq!((b.duty, b.blade, d.is_blade_on()), ((0, 0), false, false));
        assert_eq!(report_flags_at(&mut d, &mut b, 20), report_flags::ARMED);
        // On again, then the host falls silent: the switch trips.
        d.handle_frame(cmd(4, Command::Blade { on: true }), 30, &mut b);
        d.handle_frame(cmd(5, Command::Forward { ticks: 1_000_000 }), 30, &mut b);
        assert!(b.blade);
        let mut t = 30;
        while d.is_armed() {
            d.tick(t, &mut b);
            b.physics();
            t += 10;
            assert!(t < 2_000);
        }
        assert_eq!((b.duty, b.blade, d.is_blade_on()), ((0, 0), false, false));
        assert!(drain(&mut d).iter().any(|m| matches!(
            m,
            DeviceMsg::Done {
                id: 5,
                outcome: Outcome::DeadMan,
                ..
            }
        )));
        assert_eq!(report_flags_at(&mut d, &mut b, t), 0);
    }

    #[test]
    fn a_blade_off_or_a_stop_meant_for_another_board_still_turns_the_blade_off() {
        let mut b = MockBoard::new();
        let mut d = Device::new(DeviceConfig::new(7));
        let for_board = |id, board, command| HostFrame::Command {
            id,
            board,
            after: 0,
            command,
        };
        let other_board = |id| DeviceMsg::Nak {
            id,
            reason: NakReason::OtherBoard,
        };
        d.handle_frame(HostFrame::Arm, 0, &mut b);
        d.handle_frame(for_board(1, 7, Command::Blade { on: true }), 0, &mut b);
        drain(&mut d);
        d.handle_frame(for_board(2, 6, Command::Blade { on: false }), 1, &mut b);
        assert_eq!(drain(&mut d), [other_board(2)]);
        assert!(!b.blade && !d.is_blade_on());
        // Turning it on for another board does not.
        d.handle_frame(for_board(3, 6, Command::Blade { on: true }), 2, &mut b);
        assert_eq!(drain(&mut d), [other_board(3)]);
        assert!(!b.blade);
        // A stop for another board stops the blade too.
        d.handle_frame(for_board(4, 7, Command::Blade { on: true }), 3, &mut b);
        drain(&mut d);
        assert!(b.blade);
        d.handle_frame(for_board(5, 6, Command::Stop), 4, &mut b);
        assert_eq!(drain(&mut d), [other_board(5)]);
        assert!(!b.blade && !d.is_blade_on());
        // Only the board's own commands ran.
        assert_eq!(d.poll_executed(), Some(1));
        assert_eq!(d.poll_executed(), Some(4));
        assert_eq!(d.poll_executed(), None);
    }

    #[test]
    fn the_blade_is_off_at_boot_whatever_the_board_was_left_at() {
        // Given the board first by a tick, or first by a frame.
        for by_frame in [false, true] {
            let mut b = MockBoard::new();
            b.blade = true;
            let mut d = Device::new(DeviceConfig::new(3));
            if by_frame {
                d.handle_frame(HostFrame::Heartbeat { seq: 0 }, 0, &mut b);
            } else {
                d.tick(0, &mut b);
            }
            assert!(!b.blade && !d.is_blade_on(), "by frame: {by_frame}");
            // Booted once: a blade turned on stays on through later calls.
            d.handle_frame(HostFrame::Arm, 1, &mut b);
            d.handle_frame(cmd(1, Command::Blade { on: true }), 1, &mut b);
            d.tick(10, &mut b);
            assert!(b.blade);
        }
    }
}
