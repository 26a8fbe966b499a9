//! A kinematic board for tests of the protocol: wheels that travel
//! `duty / 10` ticks per millisecond, silent range sensors, a blade that
//! is on or off as told, a full pack off the dock, a dry rain sensor and a
//! body on its wheels unless a test says otherwise. Enabled by the
//! `testing` feature (and in this crate's own tests).

use crate::hal::{Attitude, Blade, Compass, Encoders, Imu, Lidar, Motors, Power, Rain, Ultrasonic};

/// Wheels that move as they are told and sensors that see nothing.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IdealBoard {
    /// Cumulative ticks.
    pub ticks: (i64, i64),
    /// Last duties set.
    pub duty: (i16, i16),
    /// The cutting motor runs.
    pub blade: bool,
    /// The charging contacts touch the dock.
    pub contacts: bool,
    /// The rain sensor is wet.
    pub wet: bool,
    /// How the body sits.
    pub attitude: Attitude,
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

/// The pack's voltage the ideal board reports, millivolts.
pub const IDEAL_PACK_MV: u16 = 25_000;

impl Power for IdealBoard {
    fn pack_mv(&mut self) -> u16 {
        IDEAL_PACK_MV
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

impl Rain for IdealBoard {
    fn is_wet(&mut self) -> bool {
        self.wet
    }
}

impl Imu for IdealBoard {
    fn attitude(&mut self) -> Attitude {
        self.attitude
    }
}
