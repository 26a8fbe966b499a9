//! A kinematic board for tests of the protocol: wheels that travel
//! `duty / 10` ticks per millisecond, silent range sensors, a blade that
//! is on or off as told. Enabled by the
//! `testing` feature (and in this crate's own tests).

use crate::hal::{Blade, Compass, Encoders, Lidar, Motors, Ultrasonic};

/// Wheels that move as they are told and sensors that see nothing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IdealBoard {
    /// Cumulative ticks.
    pub ticks: (i64, i64),
    /// Last duties set.
    pub duty: (i16, i16),
    /// The cutting motor runs.
    pub blade: bool,
}

impl IdealBoard {
    /// Advances the wheels by `ms` milliseconds at the current duties.
    pub fn advance(&mut self, ms: u64) {
        self.ticks.0 += i64::from(self.duty.0 / 10) * ms as i64;
        self.ticks.1 += i64::from(self.duty.1 / 10) * ms as i64;
    }
}

impl Motors for IdealBoard {
    fn set_duty(&mut self, left: i16, right: i16) {
        self.duty = (left, right);
    }
}

impl Encoders for IdealBoard {
    fn ticks(&mut self) -> (i64, i64) {
        self.ticks
    }
}

impl Ultrasonic for IdealBoard {
    fn ranges_mm(&mut self) -> [u16; 5] {
        [0; 5]
    }
}

impl Lidar for IdealBoard {
    fn set_angle_mdeg(&mut self, _: i32) {}
    fn angle_mdeg(&mut self) -> i32 {
        0
    }
    fn range_mm(&mut self) -> u16 {
        0
    }
}

impl Compass for IdealBoard {
    fn heading_mdeg(&mut self) -> i32 {
        0
    }
}

impl Blade for IdealBoard {
    fn set_blade(&mut self, on: bool) {
        self.blade = on;
    }
}
