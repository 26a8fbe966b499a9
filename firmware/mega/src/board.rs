//! [`MegaBoard`]: the firmware core's HAL traits over the Mega's
//! peripherals.

use tankerino_firmware::hal::{
    Attitude, Blade, Compass, Encoders, Imu, Lidar, Motors, Power, Rain, Ultrasonic,
};

use crate::{adc, body, clock, encoders, imu, motors, sonar, twi};

/// Millidegrees of one step of the lidar's stepper: a 200-step motor
/// half-stepped by its A4988 driver (MS1 high), 400 steps a turn.
pub const STEP_MDEG: i32 = 900;

/// The robot's body on the Mega.
pub struct MegaBoard {
    encoders: encoders::Encoders,
    heading_mdeg: i32,
    adc: adc::Adc,
    imu: imu::Imu,
}

impl MegaBoard {
    /// The board, its peripherals set up by their modules' `init`; wakes
    /// the IMU.
    pub fn new() -> Self {
        Self {
            encoders: encoders::Encoders::new(),
            heading_mdeg: 0,
            adc: adc::Adc::new(),
            imu: imu::Imu::new(),
        }
    }

    /// The main loop's share of the ADC: takes a finished conversion and
    /// starts the next ([`adc::Adc::poll`]).
    pub fn poll_adc(&mut self, now_ms: u64) {
        self.adc.poll(now_ms);
    }

    /// IMU reads that failed since boot.
    pub fn imu_failures(&self) -> u16 {
        self.imu.failures()
    }
}

impl Motors for MegaBoard {
    fn set_duty(&mut self, left: i16, right: i16) {
        motors::set_duty(left, right);
    }
}

impl Encoders for MegaBoard {
    fn ticks(&mut self) -> (i64, i64) {
        self.encoders.ticks()
    }
}

impl Ultrasonic for MegaBoard {
    fn ranges_mm(&mut self) -> [u16; 5] {
        sonar::ranges_mm()
    }
}

impl Lidar for MegaBoard {
    fn set_angle_mdeg(&mut self, mdeg: i32) {
        // Nearest step, within the front half-plane and a bit.
        let steps = (mdeg + mdeg.signum() * STEP_MDEG / 2) / STEP_MDEG;
        clock::set_stepper_target(steps.clamp(-200, 200) as i16);
    }

    fn angle_mdeg(&mut self) -> i32 {
        i32::from(clock::stepper_position()) * STEP_MDEG
    }

    fn range_mm(&mut self) -> u16 {
        twi::lidar_mm().unwrap_or(0)
    }
}

impl Compass for MegaBoard {
    fn heading_mdeg(&mut self) -> i32 {
        if let Ok((x, y)) = twi::compass_xy() {
            self.heading_mdeg = twi::heading_mdeg(x, y);
        }
        self.heading_mdeg
    }
}

impl Blade for MegaBoard {
    fn set_blade(&mut self, on: bool) {
        motors::set_blade(on);
    }
}

impl Power for MegaBoard {
    fn pack_mv(&mut self) -> u16 {
        self.adc.pack_mv()
    }

    fn charge_ma(&mut self) -> u16 {
        self.adc.charge_ma()
    }

    fn on_contacts(&mut self) -> bool {
        body::on_contacts()
    }
}

impl Rain for MegaBoard {
    fn is_wet(&mut self) -> bool {
        body::is_wet()
    }
}

impl Imu for MegaBoard {
    fn attitude(&mut self) -> Attitude {
        let (pitch_mdeg, roll_mdeg) = self.imu.pitch_roll_mdeg();
        Attitude {
            pitch_mdeg,
            roll_mdeg,
            lifted: body::lifted(),
        }
    }
}
