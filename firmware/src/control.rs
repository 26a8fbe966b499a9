//! The command executor: drives the motors for one motion at a time, with
//! a short queue of motions waiting behind it.
//!
//! Straight moves run until the mean of the two wheels' progress reaches
//! the target in encoder ticks; a proportional loop on the difference of
//! the two wheels' progress trims their duties so the robot goes straight.
//! Turns spin on the spot with the wheels in opposite directions, balanced
//! the same way. A scan steps the lidar across the front half-plane.
//!
//! Up to [`MOTION_QUEUE`] motions (or scans) wait behind the running one
//! ([`Controller::enqueue`]). The control period the running one reaches
//! its target, the next starts. A straight move followed by one in the
//! same direction (forward after forward, backward after backward) hands
//! over without stopping: it cruises through the slow zone while such a
//! follower waits, the motors are not stopped between the two, and the
//! follower counts from the handover point with the ticks the first went
//! past its target, and the difference of the wheels' progress, carried
//! over, so a lane of many moves ends where one long move would. Any other
//! follower starts as [`Controller::start`] would, the motors stopped
//! first. Whatever stops a motion otherwise (a stop, an obstacle, a stall)
//! drops the waiting ones ([`Dropped`]): they do not run. A forward that
//! would take over into an obstacle ahead does not start: the one before
//! it completed, and it and those behind it are dropped as obstructed.

use crate::hal::{Board, RobotParams};
use crate::link::{Command, NakReason, Outcome};

/// First and last scan angle, millidegrees.
pub const SCAN_HALF_SPAN_MDEG: i32 = 90_000;
/// Angle between scan readings, millidegrees.
pub const SCAN_STEP_MDEG: i32 = 15_000;
/// A move whose wheels advance less than this many ticks ...
pub const STALL_TICKS: i64 = 100;
/// ... within this many milliseconds is stalled, and stopped as obstructed.
pub const STALL_MS: u64 = 500;
/// Time the stepper gets to settle before a reading, milliseconds.
pub const SCAN_SETTLE_MS: u64 = 40;
/// Motions (or scans) that may wait behind the running one, each to start
/// the control period the one before it reaches its target. Small, as the
/// Mega has 8 KB of RAM: each waiting one keeps its ID and its [`Command`].
pub const MOTION_QUEUE: usize = 2;

/// A command that ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Finished {
    /// Command ID.
    pub id: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Signed left ticks travelled since it started (a move that took
    /// over from another without stopping: since the handover).
    pub ticks_left: i32,
    /// Signed right ticks travelled, counted the same way.
    pub ticks_right: i32,
}

/// The waiting motions that a stop dropped, oldest first: they did not
/// run, and each ends with the outcome of the motion they waited behind,
/// with no ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dropped {
    outcome: Outcome,
    ids: [u64; MOTION_QUEUE],
    len: u8,
}

impl Dropped {
    const NONE: Dropped = Dropped {
        outcome: Outcome::Stopped,
        ids: [0; MOTION_QUEUE],
        len: 0,
    };

    /// Whether no motion was dropped.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The ends of the dropped motions, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = Finished> + '_ {
        self.ids[..usize::from(self.len)]
            .iter()
            .map(|&id| Finished {
                id,
                outcome: self.outcome,
                ticks_left: 0,
                ticks_right: 0,
            })
    }
}

impl Default for Dropped {
    fn default() -> Self {
        Self::NONE
    }
}

/// What one control step produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepOutput {
    /// The running command ended in this step (the next waiting one, if
    /// any, started in the same step unless it was dropped).
    pub finished: Option<Finished>,
    /// The waiting motions dropped in this step, after `finished`.
    pub dropped: Dropped,
    /// A scan reading was taken: (angle mdeg, range mm).
    pub scan_reading: Option<(i32, u16)>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Active {
    Idle,
    Drive {
        id: u64,
        sign_left: i8,
        sign_right: i8,
        /// Mean progress at which it ends: its ticks, less the ticks the
        /// move it follows without stopping went past its own target.
        target: i64,
        /// The wheels' ticks its progress counts from.
        start: (i64, i64),
        /// Left progress less right progress carried from the move it
        /// follows without stopping, for the balance loop.
        skew: i64,
        watch_front: bool,
        /// Best mean progress so far, and when it was reached.
        best: i64,
        best_ms: u64,
    },
    Scan {
        id: u64,
        angle: i32,
        read_at_ms: u64,
    },
}

/// A motion waiting behind the running one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Waiting {
    id: u64,
    command: Command,
}

/// Runs one command at a time on a [`Board`], with up to [`MOTION_QUEUE`]
/// waiting behind it.
#[derive(Clone, Debug)]
pub struct Controller {
    params: RobotParams,
    active: Active,
    /// Oldest first, no gaps; empty while idle.
    waiting: [Option<Waiting>; MOTION_QUEUE],
    /// The running drive's mean progress at the last control period, and
    /// its time: the wheels' speed, for where they will coast to.
    pace: (i64, u64),
}

impl Controller {
    /// An idle controller for a robot with `params`.
    pub fn new(params: RobotParams) -> Self {
        Self {
            params,
            active: Active::Idle,
            waiting: [None; MOTION_QUEUE],
            pace: (0, 0),
        }
    }

    /// The robot's parameters.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// ID of the running command, if any.
    pub fn active_id(&self) -> Option<u64> {
        match self.active {
            Active::Idle => None,
            Active::Drive { id, .. } | Active::Scan { id, .. } => Some(id),
        }
    }

    /// Number of motions waiting behind the running one.
    pub fn waiting(&self) -> usize {
        self.waiting.iter().flatten().count()
    }

    /// ID of the motion a new one would wait behind: the last waiting one,
    /// else the running one; `None` when idle.
    pub fn last_id(&self) -> Option<u64> {
        self.waiting
            .iter()
            .flatten()
            .last()
            .map(|w| w.id)
            .or(self.active_id())
    }

    /// Whether `id` runs or waits.
    pub fn holds(&self, id: u64) -> bool {
        self.active_id() == Some(id) || self.waiting.iter().flatten().any(|w| w.id == id)
    }

    /// Whether the wheels are being driven.
    pub fn is_moving(&self) -> bool {
        matches!(self.active, Active::Drive { .. })
    }

    /// Whether a forward move runs.
    pub fn is_driving_forward(&self) -> bool {
        matches!(
            self.active,
            Active::Drive {
                sign_left: 1,
                sign_right: 1,
                ..
            }
        )
    }

    /// Starts `command`. A motion or scan while another runs is refused
    /// with [`NakReason::Busy`]. [`Command::Stop`] is handled by
    /// [`Controller::stop`], and [`Command::Blade`] by the device, not
    /// here: both are refused as [`NakReason::UnknownCommand`].
    #[inline(always)]
    pub fn start(
        &mut self,
        id: u64,
        command: Command,
        now_ms: u64,
        board: &mut impl Board,
    ) -> Result<(), NakReason> {
        self.begin(&Waiting { id, command }, now_ms, board)
    }

    /// [`Controller::start`], with arguments that fit the AVR's 18 bytes
    /// of argument registers. On the Mega (rustc 1.96's LLVM), an
    /// out-of-line call of `start` itself, whose `now_ms` and `board` go
    /// on the stack, started every motion wrong (forwards ended at once
    /// with no ticks, scans never read): keep the functions called from
    /// more than one place free of stack arguments.
    fn begin(
        &mut self,
        &Waiting { id, command }: &Waiting,
        now_ms: u64,
        board: &mut impl Board,
    ) -> Result<(), NakReason> {
        if self.active != Active::Idle {
            return Err(NakReason::Busy);
        }
        let (sign_left, sign_right, target, watch_front) = match command {
            Command::Forward { ticks } => (1, 1, i64::from(ticks), true),
            Command::Backward { ticks } => (-1, -1, i64::from(ticks), false),
            Command::Turn { left: true, mdeg } => {
                (-1, 1, i64::from(self.params.turn_ticks(mdeg)), false)
            }
            Command::Turn { left: false, mdeg } => {
                (1, -1, i64::from(self.params.turn_ticks(mdeg)), false)
            }
            Command::Scan => {
                board.set_angle_mdeg(-SCAN_HALF_SPAN_MDEG);
                self.active = Active::Scan {
                    id,
                    angle: -SCAN_HALF_SPAN_MDEG,
                    read_at_ms: now_ms + SCAN_SETTLE_MS * 3,
                };
                return Ok(());
            }
            Command::Stop | Command::Blade { .. } => return Err(NakReason::UnknownCommand),
        };
        self.pace = (0, now_ms);
        self.active = Active::Drive {
            id,
            sign_left,
            sign_right,
            target,
            start: board.ticks(),
            skew: 0,
            watch_front,
            best: 0,
            best_ms: now_ms,
        };
        Ok(())
    }

    /// Queues `command` (a motion or a scan) behind the running one and
    /// those already waiting: it starts the control period the last of
    /// them reaches its target. Refused with [`NakReason::Busy`] when
    /// [`MOTION_QUEUE`] already wait, with [`NakReason::Dropped`] when
    /// nothing runs (there is nothing to follow), and as
    /// [`Controller::start`] refuses a stop or a blade command.
    pub fn enqueue(&mut self, id: u64, command: Command) -> Result<(), NakReason> {
        if matches!(command, Command::Stop | Command::Blade { .. }) {
            return Err(NakReason::UnknownCommand);
        }
        if self.active == Active::Idle {
            return Err(NakReason::Dropped);
        }
        let slot = self
            .waiting
            .iter_mut()
            .find(|w| w.is_none())
            .ok_or(NakReason::Busy)?;
        *slot = Some(Waiting { id, command });
        Ok(())
    }

    /// Stops whatever runs, reporting it ended with `outcome`, and drops
    /// the motions waiting behind it without reporting them; see
    /// [`Controller::halt`] for their IDs.
    pub fn stop(&mut self, outcome: Outcome, board: &mut impl Board) -> Option<Finished> {
        self.halt(outcome, board).0
    }

    /// Stops whatever runs, reporting it ended with `outcome`, and drops
    /// the motions waiting behind it, which end with the same outcome.
    pub fn halt(
        &mut self,
        outcome: Outcome,
        board: &mut impl Board,
    ) -> (Option<Finished>, Dropped) {
        let finished = self.end_running(outcome, board);
        (finished, self.drop_waiting(outcome))
    }

    /// Stops the motors and ends the running command, leaving the queue.
    fn end_running(&mut self, outcome: Outcome, board: &mut impl Board) -> Option<Finished> {
        board.set_duty(0, 0);
        let done = match self.active {
            Active::Idle => None,
            Active::Drive { id, start, .. } => {
                let (l, r) = board.ticks();
                Some(Finished {
                    id,
                    outcome,
                    ticks_left: (l - start.0) as i32,
                    ticks_right: (r - start.1) as i32,
                })
            }
            Active::Scan { id, .. } => {
                board.set_angle_mdeg(0);
                Some(Finished {
                    id,
                    outcome,
                    ticks_left: 0,
                    ticks_right: 0,
                })
            }
        };
        self.active = Active::Idle;
        done
    }

    /// Empties the queue: its motions end with `outcome`.
    fn drop_waiting(&mut self, outcome: Outcome) -> Dropped {
        let mut dropped = Dropped {
            outcome,
            ..Dropped::NONE
        };
        for w in self.waiting.iter_mut().filter_map(Option::take) {
            dropped.ids[usize::from(dropped.len)] = w.id;
            dropped.len += 1;
        }
        dropped
    }

    /// Takes the oldest waiting motion out of the queue.
    fn pop_waiting(&mut self) -> Option<Waiting> {
        let first = self.waiting[0].take();
        self.waiting.rotate_left(1);
        first
    }

    /// The next waiting motion, if it is a straight move in the wheel
    /// directions `signs`, which the running move hands over to without
    /// stopping: its ID and ticks.
    fn follower(&self, signs: (i8, i8)) -> Option<(u64, u32)> {
        match self.waiting[0]? {
            Waiting {
                id,
                command: Command::Forward { ticks },
            } if signs == (1, 1) => Some((id, ticks)),
            Waiting {
                id,
                command: Command::Backward { ticks },
            } if signs == (-1, -1) => Some((id, ticks)),
            _ => None,
        }
    }

    /// The running command reached its target: it ends, and the next
    /// waiting one starts, the motors stopped first.
    fn complete(&mut self, now_ms: u64, board: &mut impl Board, out: &mut StepOutput) {
        out.finished = self.end_running(Outcome::Completed, board);
        if let Some(next) = self.pop_waiting() {
            // Validated when queued, and the controller is idle: it starts.
            let _ = self.begin(&next, now_ms, board);
        }
    }

    /// One control period: balance the motors, end a move at its target or
    /// at an obstacle (starting the next waiting one, or dropping them),
    /// advance a scan.
    pub fn step(&mut self, now_ms: u64, board: &mut impl Board) -> StepOutput {
        let mut out = StepOutput::default();
        match self.active {
            Active::Idle => {}
            Active::Drive { .. } => self.step_drive(now_ms, board, &mut out),
            Active::Scan {
                id,
                angle,
                read_at_ms,
            } => {
                if now_ms >= read_at_ms {
                    let range = board.range_mm();
                    out.scan_reading = Some((angle, range));
                    let next = angle + SCAN_STEP_MDEG;
                    if next > SCAN_HALF_SPAN_MDEG {
                        self.complete(now_ms, board, &mut out);
                    } else {
                        board.set_angle_mdeg(next);
                        self.active = Active::Scan {
                            id,
                            angle: next,
                            read_at_ms: now_ms + SCAN_SETTLE_MS,
                        };
                    }
                }
            }
        }
        out
    }

    /// Whether the front sensor sees an obstacle closer than the stop range.
    fn blocked_ahead(&self, board: &mut impl Board) -> bool {
        let front = board.ranges_mm()[2];
        front != 0 && front < self.params.obstacle_stop_mm
    }

    fn step_drive(&mut self, now_ms: u64, board: &mut impl Board, out: &mut StepOutput) {
        let Active::Drive {
            id,
            sign_left,
            sign_right,
            target,
            start,
            skew,
            watch_front,
            best,
            best_ms,
        } = self.active
        else {
            return;
        };
        let signs = (sign_left, sign_right);
        let (l, r) = board.ticks();
        let progress_left = (l - start.0) * i64::from(sign_left);
        let progress_right = (r - start.1) * i64::from(sign_right);
        let mean = (progress_left + progress_right) / 2;
        let slow_zone = i64::from(self.params.slow_zone_ticks);
        // Where the wheels would coast to if the motors stopped now: their
        // speed over the last period times the motors' time constant.
        let (last_mean, last_ms) = self.pace;
        let coast = if now_ms > last_ms {
            (mean - last_mean).max(0) * i64::from(self.params.coast_ms) / (now_ms - last_ms) as i64
        } else {
            0
        };
        self.pace = (mean, now_ms);
        let follower = self.follower(signs);
        // A move that stops ends where its coasting reaches the target; one
        // a straight move follows runs on to the target itself.
        if mean >= target || (follower.is_none() && mean + coast >= target) {
            let Some((next, ticks)) = follower else {
                return self.complete(now_ms, board, out);
            };
            // A straight move in the same direction follows: it takes over
            // from here, the motors running on.
            out.finished = Some(Finished {
                id,
                outcome: Outcome::Completed,
                ticks_left: (l - start.0) as i32,
                ticks_right: (r - start.1) as i32,
            });
            if watch_front && self.blocked_ahead(board) {
                // It would start into an obstacle: it does not.
                board.set_duty(0, 0);
                self.active = Active::Idle;
                out.dropped = self.drop_waiting(Outcome::Obstructed);
                return;
            }
            self.pop_waiting();
            self.pace = (0, now_ms);
            // The ticks this one went past its target count for the next.
            let next_target = i64::from(ticks) - (mean - target);
            self.active = Active::Drive {
                id: next,
                sign_left,
                sign_right,
                target: next_target,
                start: (l, r),
                skew: skew + progress_left - progress_right,
                watch_front,
                best: 0,
                best_ms: now_ms,
            };
            // Its first period: cruise on, or slow down if already near its
            // target.
            return self.set_drive_duty(next_target < slow_zone, 0, board);
        }
        // Wheels that stopped turning under power: the robot is stuck
        // against something the sensors do not see.
        if mean >= best + STALL_TICKS {
            self.active = Active::Drive {
                id,
                sign_left,
                sign_right,
                target,
                start,
                skew,
                watch_front,
                best: mean,
                best_ms: now_ms,
            };
        } else if now_ms.saturating_sub(best_ms) >= STALL_MS {
            return self.halt_into(Outcome::Obstructed, board, out);
        }
        if watch_front && self.blocked_ahead(board) {
            return self.halt_into(Outcome::Obstructed, board, out);
        }
        let near = target - mean < slow_zone;
        self.set_drive_duty(near, progress_left - progress_right, board);
    }

    fn halt_into(&mut self, outcome: Outcome, board: &mut impl Board, out: &mut StepOutput) {
        (out.finished, out.dropped) = self.halt(outcome, board);
    }

    /// Sets the duties of the running move, `near_target` (in the slow
    /// zone), with the wheels' progress differing by `diff` (left less
    /// right, the carried skew not included): cruise, or slow near the
    /// target unless a straight move in the same direction waits. (Its
    /// arguments fit the AVR's argument registers: see
    /// [`Controller::begin`].)
    fn set_drive_duty(&mut self, near_target: bool, diff: i64, board: &mut impl Board) {
        let Active::Drive {
            sign_left,
            sign_right,
            skew,
            ..
        } = self.active
        else {
            return;
        };
        let slow = near_target && self.follower((sign_left, sign_right)).is_none();
        let base = f32::from(if slow {
            self.params.slow_duty
        } else {
            self.params.cruise_duty
        });
        let trim = self.params.balance_gain * (diff + skew) as f32;
        let duty_left = (base - trim).clamp(0.0, 255.0) as i16;
        let duty_right = (base + trim).clamp(0.0, 255.0) as i16;
        board.set_duty(
            duty_left * i16::from(sign_left),
            duty_right * i16::from(sign_right),
        );
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::hal::*;
    use std::vec::Vec;

    /// A board whose wheels move by duty / 10 ticks per step, the right one
    /// `right_gain` times as far: a mock to test the control law.
    pub struct MockBoard {
        pub ticks: (i64, i64),
        pub duty: (i16, i16),
        pub right_gain: f32,
        pub front_mm: u16,
        pub angle: i32,
        pub blade: bool,
        pub pack_mv: u16,
        pub contacts: bool,
        pub wet: bool,
        pub attitude: Attitude,
    }

    impl MockBoard {
        pub fn new() -> Self {
            Self {
                ticks: (0, 0),
                duty: (0, 0),
                right_gain: 1.0,
                front_mm: 0,
                angle: 0,
                blade: false,
                pack_mv: 25_000,
                contacts: false,
                wet: false,
                attitude: Attitude::default(),
            }
        }
        pub fn physics(&mut self) {
            self.ticks.0 += i64::from(self.duty.0 / 10);
            self.ticks.1 += (f32::from(self.duty.1 / 10) * self.right_gain) as i64;
        }
    }

    impl Motors for MockBoard {
        fn set_duty(&mut self, l: i16, r: i16) {
            self.duty = (l, r);
        }
    }
    impl Encoders for MockBoard {
        fn ticks(&mut self) -> (i64, i64) {
            self.ticks
        }
    }
    impl Ultrasonic for MockBoard {
        fn ranges_mm(&mut self) -> [u16; 5] {
            [0, 0, self.front_mm, 0, 0]
        }
    }
    impl Lidar for MockBoard {
        fn set_angle_mdeg(&mut self, a: i32) {
            self.angle = a;
        }
        fn angle_mdeg(&mut self) -> i32 {
            self.angle
        }
        fn range_mm(&mut self) -> u16 {
            1000
        }
    }
    impl Blade for MockBoard {
        fn set_blade(&mut self, on: bool) {
            self.blade = on;
        }
    }
    impl Compass for MockBoard {
        fn heading_mdeg(&mut self) -> i32 {
            0
        }
    }
    impl Power for MockBoard {
        fn pack_mv(&mut self) -> u16 {
            self.pack_mv
        }
        fn charge_ma(&mut self) -> u16 {
            if self.contacts {
                1_000
            } else {
                0
            }
        }
        fn on_contacts(&mut self) -> bool {
            self.contacts
        }
    }
    impl Rain for MockBoard {
        fn is_wet(&mut self) -> bool {
            self.wet
        }
    }
    impl Imu for MockBoard {
        fn attitude(&mut self) -> Attitude {
            self.attitude
        }
    }

    fn params() -> RobotParams {
        RobotParams {
            balance_gain: 0.5,
            slow_zone_ticks: 40,
            coast_ms: 0,
            ..RobotParams::THESIS
        }
    }

    /// Steps `c` on `b` in 10 ms periods until its motion ends (at most
    /// 10 s), and returns how.
    fn step_to_end(c: &mut Controller, b: &mut MockBoard) -> Finished {
        for t in 0..1000 {
            if let Some(f) = c.step(t * 10, b).finished {
                return f;
            }
            b.physics();
        }
        panic!("the move does not end");
    }

    #[test]
    fn forward_reaches_target_and_balances_an_uneven_motor() {
        let mut b = MockBoard::new();
        b.right_gain = 1.3;
        let mut c = Controller::new(params());
        c.start(1, Command::Forward { ticks: 2000 }, 0, &mut b)
            .unwrap();
        let f = step_to_end(&mut c, &mut b);
        assert_eq!(f.outcome, Outcome::Completed);
        let mean = (f.ticks_left + f.ticks_right) / 2;
        assert!((2000..2100).contains(&mean), "{f:?}");
        assert!(
            (f.ticks_left - f.ticks_right).abs() < 60,
            "unbalanced {f:?}"
        );
        assert_eq!(b.duty, (0, 0));
    }

    /// The motors run on after they are cut: a move that stops ends where
    /// its wheels' speed times the motors' time constant reaches the
    /// target, not at the target.
    #[test]
    fn a_stopping_move_ends_its_coasting_before_the_target() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(RobotParams {
            coast_ms: 50,
            ..params()
        });
        c.start(1, Command::Forward { ticks: 10_000 }, 0, &mut b)
            .unwrap();
        let f = step_to_end(&mut c, &mut b);
        assert_eq!(f.outcome, Outcome::Completed);
        // The mock's wheels make duty / 10 ticks a 10 ms period: at
        // cruise (200: the slow zone of 40 ticks comes after the coasting
        // starts) 2 a millisecond, 100 ticks of coasting in 50 ms.
        let mean = (f.ticks_left + f.ticks_right) / 2;
        let step = i32::from(params().cruise_duty) / 10;
        assert!(
            (10_000 - 100 - step..=10_000 - 100 + step).contains(&mean),
            "{f:?}"
        );
    }

    /// An end seen by [`run_out`]: the index of the step, the end, and
    /// the ID running after the step.
    type End = (usize, Finished, Option<u64>);

    /// Steps `c` on `b` until nothing runs: the ends, and the duties set
    /// at every step.
    fn run_out(c: &mut Controller, b: &mut MockBoard) -> (Vec<End>, Vec<(i16, i16)>) {
        let (mut ends, mut duties) = (Vec::new(), Vec::new());
        for k in 0..10_000 {
            let o = c.step(k as u64 * 10, b);
            duties.push(b.duty);
            ends.extend(o.finished.map(|f| (k, f, c.active_id())));
            ends.extend(o.dropped.iter().map(|f| (k, f, c.active_id())));
            if c.active_id().is_none() {
                return (ends, duties);
            }
            b.physics();
        }
        panic!("never ends");
    }

    #[test]
    fn a_forward_waiting_behind_a_forward_takes_over_at_cruise_without_stopping() {
        let mut b = MockBoard::new();
        let p = params();
        let mut c = Controller::new(p);
        c.start(1, Command::Forward { ticks: 1010 }, 0, &mut b)
            .unwrap();
        c.enqueue(2, Command::Forward { ticks: 500 }).unwrap();
        assert_eq!((c.waiting(), c.last_id()), (1, Some(2)));
        let (ends, duties) = run_out(&mut c, &mut b);
        let [(k1, f1, next), (k2, f2, None)] = ends[..] else {
            panic!("{ends:?}");
        };
        // The second starts in the control period the first ends.
        assert_eq!((f1.id, f1.outcome, next), (1, Outcome::Completed, Some(2)));
        assert_eq!((f2.id, f2.outcome), (2, Outcome::Completed));
        // The motors ran on between them, at cruise through the first's
        // slow zone (20 ticks a step: 1020 at its end).
        let cruise = p.cruise_duty;
        assert!(
            duties[..=k1].iter().all(|&d| d == (cruise, cruise)),
            "{:?}",
            &duties[k1 - 5..=k1]
        );
        assert!(duties[..k2].iter().all(|&d| d.0 > 0 && d.1 > 0));
        assert_eq!(b.duty, (0, 0));
        // Each DONE counts its own ticks; together they are the wheels'.
        assert_eq!((f1.ticks_left, f1.ticks_right), (1020, 1020));
        assert_eq!(f1.ticks_left + f2.ticks_left, b.ticks.0 as i32);
        assert_eq!(f1.ticks_right + f2.ticks_right, b.ticks.1 as i32);
        // The first's overshoot counted for the second: the two end within
        // a slow step (9 ticks) of where one move of 1510 would.
        assert!((1510..1519).contains(&b.ticks.0), "{:?}", b.ticks);
    }

    #[test]
    fn a_lane_of_short_moves_stays_as_straight_as_one_long_move() {
        let lane = |steps: u32| {
            let mut b = MockBoard::new();
            b.right_gain = 1.3;
            let mut c = Controller::new(params());
            let ticks = 4000 / steps;
            c.start(1, Command::Forward { ticks }, 0, &mut b).unwrap();
            let mut queued = 1;
            for k in 0..10_000u64 {
                while queued < u64::from(steps) && c.waiting() < MOTION_QUEUE {
                    queued += 1;
                    c.enqueue(queued, Command::Forward { ticks }).unwrap();
                }
                c.step(k * 10, &mut b);
                if c.active_id().is_none() {
                    return b.ticks;
                }
                b.physics();
            }
            panic!("never ends");
        };
        let (l1, r1) = lane(1);
        let (l10, r10) = lane(10);
        assert!(
            ((l10 - r10) - (l1 - r1)).abs() <= 10,
            "one move {:?}, ten {:?}",
            (l1, r1),
            (l10, r10)
        );
        assert!(
            ((l10 + r10) - (l1 + r1)).abs() <= 40,
            "{l10} {r10} {l1} {r1}"
        );
    }

    #[test]
    fn a_turn_waiting_behind_a_forward_starts_the_period_the_forward_ends() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(params());
        c.start(1, Command::Forward { ticks: 1000 }, 0, &mut b)
            .unwrap();
        let turn = Command::Turn {
            left: true,
            mdeg: 90_000,
        };
        c.enqueue(2, turn).unwrap();
        let (ends, duties) = run_out(&mut c, &mut b);
        let [(k1, f1, Some(2)), (_, f2, None)] = ends[..] else {
            panic!("{ends:?}");
        };
        assert_eq!(
            (f1.id, f1.outcome, f2.id, f2.outcome),
            (1, Outcome::Completed, 2, Outcome::Completed)
        );
        // The forward slowed to its end, the motors stopped, then spun.
        assert_eq!(duties[k1 - 1], (params().slow_duty, params().slow_duty));
        assert_eq!(duties[k1], (0, 0));
        assert!(duties[k1 + 1].0 < 0 && duties[k1 + 1].1 > 0);
        assert!(f2.ticks_left < 0 && f2.ticks_right > 0, "{f2:?}");
        assert_eq!(f1.ticks_left + f2.ticks_left, b.ticks.0 as i32);
    }

    #[test]
    fn the_queue_takes_motions_behind_a_running_one_while_it_has_room() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(params());
        let fwd = Command::Forward { ticks: 100 };
        assert_eq!(c.enqueue(1, fwd), Err(NakReason::Dropped));
        c.start(1, fwd, 0, &mut b).unwrap();
        assert_eq!(c.enqueue(2, Command::Stop), Err(NakReason::UnknownCommand));
        assert_eq!(
            c.enqueue(2, Command::Blade { on: true }),
            Err(NakReason::UnknownCommand)
        );
        for id in 2..2 + MOTION_QUEUE as u64 {
            c.enqueue(id, Command::Scan).unwrap();
        }
        assert_eq!(c.enqueue(9, fwd), Err(NakReason::Busy));
        assert_eq!(c.start(9, fwd, 0, &mut b), Err(NakReason::Busy));
        assert!(c.holds(1) && c.holds(2) && !c.holds(9));
        assert_eq!(c.last_id(), Some(1 + MOTION_QUEUE as u64));
        // A halt ends the running one and drops the rest, in order.
        let (f, dropped) = c.halt(Outcome::Stopped, &mut b);
        assert_eq!(f.map(|f| (f.id, f.outcome)), Some((1, Outcome::Stopped)));
        let ids: Vec<_> = dropped
            .iter()
            .map(|f| (f.id, f.outcome, f.ticks_left))
            .collect();
        assert_eq!(ids, [(2, Outcome::Stopped, 0), (3, Outcome::Stopped, 0)]);
        assert_eq!((c.active_id(), c.waiting(), c.last_id()), (None, 0, None));
        // Nothing of the old queue starts after the next motion.
        c.start(4, fwd, 0, &mut b).unwrap();
        let (ends, _) = run_out(&mut c, &mut b);
        assert_eq!(ends.len(), 1, "{ends:?}");
    }

    #[test]
    fn a_stall_or_an_obstacle_drops_the_waiting_motions() {
        // Stalled wheels end the running forward; an obstacle ahead at the
        // handover keeps the waiting forward from starting into it.
        for at_handover in [false, true] {
            let mut b = MockBoard::new();
            let mut c = Controller::new(params());
            c.start(1, Command::Forward { ticks: 400 }, 0, &mut b)
                .unwrap();
            c.enqueue(2, Command::Forward { ticks: 400 }).unwrap();
            c.enqueue(3, Command::Scan).unwrap();
            let mut ends = Vec::new();
            for k in 0..1000u64 {
                if at_handover && b.ticks.0 >= 400 {
                    b.front_mm = 20;
                }
                let o = c.step(k * 10, &mut b);
                ends.extend(o.finished.map(|f| (f.id, f.outcome, f.ticks_left > 0)));
                ends.extend(
                    o.dropped
                        .iter()
                        .map(|f| (f.id, f.outcome, f.ticks_left > 0)),
                );
                if c.active_id().is_none() {
                    break;
                }
                if at_handover || k < 10 {
                    b.physics();
                }
            }
            let first = if at_handover {
                Outcome::Completed
            } else {
                Outcome::Obstructed
            };
            assert_eq!(
                ends,
                [
                    (1, first, true),
                    (2, Outcome::Obstructed, false),
                    (3, Outcome::Obstructed, false)
                ],
                "at handover: {at_handover}"
            );
            assert_eq!(b.duty, (0, 0));
        }
    }

    #[test]
    fn stalled_wheels_end_the_move_as_obstructed() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(params());
        c.start(1, Command::Forward { ticks: 100_000 }, 0, &mut b)
            .unwrap();
        let mut t = 0;
        let finished = loop {
            let o = c.step(t, &mut b);
            if let Some(f) = o.finished {
                break f;
            }
            // The wheels turn for 300 ms, then something holds the robot.
            if t < 300 {
                b.physics();
            }
            t += 10;
            assert!(t < 5_000, "never ends");
        };
        assert_eq!(finished.outcome, Outcome::Obstructed);
        assert!((800..=820).contains(&t), "stopped at {t} ms");
        assert_eq!(b.duty, (0, 0));
    }

    #[test]
    fn left_turn_spins_wheels_opposite() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(params());
        c.start(
            2,
            Command::Turn {
                left: true,
                mdeg: 90_000,
            },
            0,
            &mut b,
        )
        .unwrap();
        c.step(0, &mut b);
        assert!(b.duty.0 < 0 && b.duty.1 > 0);
        assert_eq!(c.start(3, Command::Scan, 0, &mut b), Err(NakReason::Busy));
    }

    #[test]
    fn obstacle_ahead_stops_forward_only() {
        let mut b = MockBoard::new();
        b.front_mm = 20;
        let mut c = Controller::new(params());
        c.start(1, Command::Forward { ticks: 5000 }, 0, &mut b)
            .unwrap();
        assert_eq!(
            c.step(0, &mut b).finished.map(|f| f.outcome),
            Some(Outcome::Obstructed)
        );
        c.start(2, Command::Backward { ticks: 5000 }, 0, &mut b)
            .unwrap();
        assert!(c.step(0, &mut b).finished.is_none());
    }

    #[test]
    fn scan_reads_every_step_then_centres() {
        let mut b = MockBoard::new();
        let mut c = Controller::new(params());
        c.start(5, Command::Scan, 0, &mut b).unwrap();
        let mut readings = 0;
        let mut t = 0;
        loop {
            let o = c.step(t, &mut b);
            readings += u32::from(o.scan_reading.is_some());
            if o.finished.is_some() {
                break;
            }
            t += 10;
            assert!(t < 10_000);
        }
        assert_eq!(readings, 13);
        assert_eq!(b.angle, 0);
    }
}
