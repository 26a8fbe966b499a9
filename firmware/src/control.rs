//! The command executor: drives the motors for one motion at a time.
//!
//! Straight moves run until the mean of the two wheels' progress reaches
//! the target in encoder ticks; a proportional loop on the difference of
//! the two wheels' progress trims their duties so the robot goes straight.
//! Turns spin on the spot with the wheels in opposite directions, balanced
//! the same way. A scan steps the lidar across the front half-plane.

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

/// A command that ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Finished {
    /// Command ID.
    pub id: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Signed left ticks travelled.
    pub ticks_left: i32,
    /// Signed right ticks travelled.
    pub ticks_right: i32,
}

/// What one control step produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepOutput {
    /// The running command ended in this step.
    pub finished: Option<Finished>,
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
        target: i64,
        start: (i64, i64),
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

/// Runs one command at a time on a [`Board`].
#[derive(Clone, Debug)]
pub struct Controller {
    params: RobotParams,
    active: Active,
}

impl Controller {
    /// An idle controller for a robot with `params`.
    pub fn new(params: RobotParams) -> Self {
        Self {
            params,
            active: Active::Idle,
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
    pub fn start(
        &mut self,
        id: u64,
        command: Command,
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
        self.active = Active::Drive {
            id,
            sign_left,
            sign_right,
            target,
            start: board.ticks(),
            watch_front,
            best: 0,
            best_ms: now_ms,
        };
        Ok(())
    }

    /// Stops whatever runs, reporting it ended with `outcome`.
    pub fn stop(&mut self, outcome: Outcome, board: &mut impl Board) -> Option<Finished> {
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

    /// One control period: balance the motors, end a move at its target or
    /// at an obstacle, advance a scan.
    pub fn step(&mut self, now_ms: u64, board: &mut impl Board) -> StepOutput {
        let mut out = StepOutput::default();
        match self.active {
            Active::Idle => {}
            Active::Drive {
                id,
                sign_left,
                sign_right,
                target,
                start,
                watch_front,
                best,
                best_ms,
            } => {
                let (l, r) = board.ticks();
                let progress_left = (l - start.0) * i64::from(sign_left);
                let progress_right = (r - start.1) * i64::from(sign_right);
                let mean = (progress_left + progress_right) / 2;
                if mean >= target {
                    out.finished = self.stop(Outcome::Completed, board);
                    return out;
                }
                // Wheels that stopped turning under power: the robot is
                // stuck against something the sensors do not see.
                if mean >= best + STALL_TICKS {
                    self.active = Active::Drive {
                        id,
                        sign_left,
                        sign_right,
                        target,
                        start,
                        watch_front,
                        best: mean,
                        best_ms: now_ms,
                    };
                } else if now_ms.saturating_sub(best_ms) >= STALL_MS {
                    out.finished = self.stop(Outcome::Obstructed, board);
                    return out;
                }
                if watch_front {
                    let front = board.ranges_mm()[2];
                    if front != 0 && front < self.params.obstacle_stop_mm {
                        out.finished = self.stop(Outcome::Obstructed, board);
                        return out;
                    }
                }
                let base = f32::from(if target - mean < i64::from(self.params.slow_zone_ticks) {
                    self.params.slow_duty
                } else {
                    self.params.cruise_duty
                });
                let trim = self.params.balance_gain * (progress_left - progress_right) as f32;
                let duty_left = (base - trim).clamp(0.0, 255.0) as i16;
                let duty_right = (base + trim).clamp(0.0, 255.0) as i16;
                board.set_duty(
                    duty_left * i16::from(sign_left),
                    duty_right * i16::from(sign_right),
                );
            }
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
                        out.finished = self.stop(Outcome::Completed, board);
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
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::hal::*;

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
            ..RobotParams::THESIS
        }
    }

    #[test]
    fn forward_reaches_target_and_balances_an_uneven_motor() {
        let mut b = MockBoard::new();
        b.right_gain = 1.3;
        let mut c = Controller::new(params());
        c.start(1, Command::Forward { ticks: 2000 }, 0, &mut b)
            .unwrap();
        let mut finished = None;
        for t in 0..1000 {
            let o = c.step(t * 10, &mut b);
            if o.finished.is_some() {
                finished = o.finished;
                break;
            }
            b.physics();
        }
        let f = finished.expect("move ends");
        assert_eq!(f.outcome, Outcome::Completed);
        let mean = (f.ticks_left + f.ticks_right) / 2;
        assert!((2000..2100).contains(&mean), "{f:?}");
        assert!(
            (f.ticks_left - f.ticks_right).abs() < 60,
            "unbalanced {f:?}"
        );
        assert_eq!(b.duty, (0, 0));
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
