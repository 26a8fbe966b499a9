//! [`MegaBoard`]: the firmware core's HAL traits over the Mega's
//! peripherals.

use tankerino_firmware::hal::{Blade, Compass, Encoders, Lidar, Motors, Ultrasonic};

use crate::{clock, encoders, motors, sonar, twi};

/// Millidegrees of one step of the lidar's stepper: a 200-step motor
/// half-stepped by its A4988 driver (MS1 high), 400 steps a turn.
pub const STEP_MDEG: i32 = 900;

/// The robot's body on the Mega.
pub struct MegaBoard {
    encoders: encoders::Encoders,
    heading_mdeg: i32,
}

impl MegaBoard {
    /// The board, its peripherals set up by their modules' `init`.
    pub fn new() -> Self {
        Self {
            encoders: encoders::Encoders::new(),
            heading_mdeg: 0,
        }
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
