//! Hardware abstraction: the traits the firmware drives, and the robot's
//! physical parameters.

/// The two drive motors.
pub trait Motors {
    /// Sets the duty of the left and right motor, -255 (full reverse) to
    /// 255 (full forward).
    fn set_duty(&mut self, left: i16, right: i16);
}

/// The wheel encoders.
pub trait Encoders {
    /// Cumulative ticks of the left and right wheel since power-on;
    /// forward motion counts up.
    fn ticks(&mut self) -> (i64, i64);
}

/// The five ultrasonic distance sensors.
pub trait Ultrasonic {
    /// Ranges in millimetres, 0 for no echo, in the order right,
    /// front-right, front, front-left, left.
    fn ranges_mm(&mut self) -> [u16; 5];
}

/// The ToF lidar on its stepper motor.
pub trait Lidar {
    /// Moves the stepper to `mdeg` millidegrees from straight ahead (CCW positive).
    fn set_angle_mdeg(&mut self, mdeg: i32);
    /// The stepper's current angle in millidegrees.
    fn angle_mdeg(&mut self) -> i32;
    /// One range reading in millimetres, 0 for no return.
    fn range_mm(&mut self) -> u16;
}

/// The magnetometer.
pub trait Compass {
    /// Heading in millidegrees, counter-clockwise from east.
    fn heading_mdeg(&mut self) -> i32;
}

/// The cutting motor (the blade).
pub trait Blade {
    /// Turns the cutting motor on or off.
    fn set_blade(&mut self, on: bool);
}

/// The battery pack and the dock's charging contacts.
pub trait Power {
    /// The pack's voltage, millivolts.
    fn pack_mv(&mut self) -> u16;
    /// The current the dock pushes into the pack, milliamperes; 0 off the
    /// dock or with the pack full.
    fn charge_ma(&mut self) -> u16;
    /// The charging contacts touch the dock's and carry its voltage.
    fn on_contacts(&mut self) -> bool;
}

/// The rain sensor.
pub trait Rain {
    /// The sensor is wet.
    fn is_wet(&mut self) -> bool;
}

/// How the body sits: the IMU's pitch and roll, and the lift sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Attitude {
    /// Nose up positive, millidegrees.
    pub pitch_mdeg: i32,
    /// Left side up positive, millidegrees.
    pub roll_mdeg: i32,
    /// The body is lifted off its wheels (the lift sensor between shell
    /// and chassis).
    pub lifted: bool,
}

/// The IMU and the lift sensor.
pub trait Imu {
    /// The body's attitude now.
    fn attitude(&mut self) -> Attitude;
}

/// Everything the firmware drives, as one bundle.
pub trait Board:
    Motors + Encoders + Ultrasonic + Lidar + Compass + Blade + Power + Rain + Imu
{
}

impl<T: Motors + Encoders + Ultrasonic + Lidar + Compass + Blade + Power + Rain + Imu> Board for T {}

/// Physical parameters of the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotParams {
    /// Encoder ticks per metre of wheel travel.
    pub ticks_per_m: f32,
    /// Distance between the wheels' contact points, metres.
    pub wheel_base_m: f32,
    /// Cruise duty of the motors.
    pub cruise_duty: i16,
    /// Duty near the end of a move.
    pub slow_duty: i16,
    /// Ticks before the target at which the motors slow down.
    pub slow_zone_ticks: i32,
    /// The motors' time constant, ms: with no duty the wheels run on
    /// about their speed times this, so a move that stops ends that far
    /// before its target.
    pub coast_ms: u16,
    /// Proportional gain of the balance loop, duty per tick of difference.
    pub balance_gain: f32,
    /// A front ultrasonic range under this stops a forward move.
    pub obstacle_stop_mm: u16,
}

impl RobotParams {
    /// The thesis robot: about 680 ticks per centimetre, a 30 cm wheel base.
    pub const THESIS: RobotParams = RobotParams {
        ticks_per_m: tankerino_model::robot::TICKS_PER_M,
        wheel_base_m: tankerino_model::robot::WHEEL_BASE_M,
        cruise_duty: tankerino_model::robot::CRUISE_DUTY,
        slow_duty: 90,
        slow_zone_ticks: 1_400,
        coast_ms: tankerino_model::robot::MOTOR_TAU_MS,
        balance_gain: 0.05,
        obstacle_stop_mm: 30,
    };

    /// Ticks each wheel travels for a spin of `mdeg` millidegrees on the spot.
    pub fn turn_ticks(&self, mdeg: u32) -> u32 {
        let rad = mdeg as f32 / 1000.0 * (core::f32::consts::PI / 180.0);
        (rad * self.wheel_base_m / 2.0 * self.ticks_per_m + 0.5) as u32
    }

    /// Ticks for a straight move of `mm` millimetres.
    pub fn distance_ticks(&self, mm: u32) -> u32 {
        (mm as f32 / 1000.0 * self.ticks_per_m + 0.5) as u32
    }
}
