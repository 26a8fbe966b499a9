//! Facts about the robot that the firmware and the host side both rely
//! on: its wheels and the device's timing. This module needs no standard
//! library: the firmware core uses it.

/// Encoder ticks per metre of wheel travel of the thesis robot (about 680
/// per centimetre): what the firmware converts distances with and the
/// estimators convert ticks back with.
pub const TICKS_PER_M: f32 = 68_000.0;
/// Distance between the wheels' contact points of the thesis robot, metres.
pub const WHEEL_BASE_M: f32 = 0.30;
/// The motors' duty on a straight, of 255: the firmware's cruise.
pub const CRUISE_DUTY: i16 = 200;
/// The wheels' ground speed at full duty, metres per second (the
/// simulator's chassis).
pub const MAX_WHEEL_SPEED_MPS: f32 = 0.30;

/// The motors' time constant, milliseconds: cut to no duty, a wheel runs
/// on for about its speed times this (the simulator's chassis; the
/// firmware ends a move that far before its target).
pub const MOTOR_TAU_MS: u16 = 50;

/// The ground speed at [`CRUISE_DUTY`], metres per second.
pub fn cruise_mps() -> f32 {
    f32::from(CRUISE_DUTY) / 255.0 * MAX_WHEEL_SPEED_MPS
}

/// Period of the device's sensor reports, milliseconds (20 Hz): the
/// firmware's default, and what the mapper expects when it counts the
/// reports that never arrived.
pub const REPORT_PERIOD_MS: u64 = 50;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_come_at_20_hz() {
        assert_eq!(1000 / REPORT_PERIOD_MS, 20);
    }

    #[test]
    fn the_thesis_robot_has_680_ticks_per_centimetre_on_a_30_cm_base() {
        assert_eq!(TICKS_PER_M / 100.0, 680.0);
        assert_eq!(WHEEL_BASE_M, 0.30);
    }
}
