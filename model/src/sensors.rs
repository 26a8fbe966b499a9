//! The robot's range sensors: where each of the five HC-SR04 ultrasonic
//! sensors and the ToF lidar sits, what a reading means, and how noisy the
//! estimators take it to be. One place, so that the simulator that makes
//! the readings, the localizer and the mapper agree on the geometry.

use std::f64::consts::PI;

/// Angles of the ultrasonic sensors from the heading, in report order:
/// right, front-right, front, front-left, left.
pub const ULTRASONIC_ANGLES: [f64; 5] = [-PI / 2.0, -PI / 4.0, 0.0, PI / 4.0, PI / 2.0];
/// Distance of the ultrasonic sensors from the robot's centre, metres (the body's edge).
pub const ULTRASONIC_RADIUS_M: f64 = 0.125;
/// Range of an ultrasonic sensor, metres: the simulated sensor hears no
/// echo beyond it, and the estimators trust no reading beyond it.
pub const ULTRASONIC_MAX_M: f64 = 2.0;
/// Half opening angle of an ultrasonic sensor's cone, radians (12 degrees,
/// the HC-SR04's narrow main lobe): the echo comes from the nearest
/// surface within it.
pub const ULTRASONIC_HALF_CONE: f64 = 0.21;
/// Range of the lidar, metres, as [`ULTRASONIC_MAX_M`] is the ultrasonic
/// sensors' (the lidar sits at the centre).
pub const LIDAR_MAX_M: f64 = 4.0;

/// Which sensor a reading came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorKind {
    /// One of the five ultrasonic sensors: a cone.
    Ultrasonic,
    /// The ToF lidar on its stepper: a narrow beam.
    Lidar,
}

impl SensorKind {
    /// The sensor's maximum trusted range, metres.
    pub fn max_range(self) -> f64 {
        match self {
            SensorKind::Ultrasonic => ULTRASONIC_MAX_M,
            SensorKind::Lidar => LIDAR_MAX_M,
        }
    }

    /// Half opening angle of the beam, radians.
    pub fn half_cone(self) -> f64 {
        match self {
            SensorKind::Ultrasonic => ULTRASONIC_HALF_CONE,
            SensorKind::Lidar => 0.0,
        }
    }

    /// Standard deviation of a reading at range `d` that the estimators
    /// assume: the sensor's own noise and the map's cell edges.
    pub fn sigma_at(self, d: f64) -> f64 {
        match self {
            SensorKind::Ultrasonic => 0.03 + 0.02 * d,
            SensorKind::Lidar => 0.025 + 0.015 * d,
        }
    }
}

/// One range reading in the robot's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// Which sensor.
    pub kind: SensorKind,
    /// Where the beam starts, metres ahead of the centre (robot frame).
    pub origin_forward: f64,
    /// Where the beam starts, metres left of the centre (robot frame).
    pub origin_left: f64,
    /// Beam direction from the heading, radians, CCW.
    pub angle: f64,
    /// Measured range, metres; `None` for no echo within the maximum.
    pub range: Option<f64>,
}

impl Beam {
    /// The beam in the world frame for a robot at `(x, y, theta)`.
    pub fn to_world(&self, x: f64, y: f64, theta: f64) -> Ray {
        let (s, c) = theta.sin_cos();
        Ray {
            x: x + c * self.origin_forward - s * self.origin_left,
            y: y + s * self.origin_forward + c * self.origin_left,
            angle: theta + self.angle,
            range: self.range,
            max: self.kind.max_range(),
            half_cone: self.kind.half_cone(),
        }
    }
}

/// One range reading in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Where the beam starts.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Beam direction, radians.
    pub angle: f64,
    /// Measured range, metres; `None` for no echo within `max`.
    pub range: Option<f64>,
    /// Sensor's maximum range, metres.
    pub max: f64,
    /// Half opening angle of the beam, radians (0 for a narrow beam).
    pub half_cone: f64,
}

/// The range readings of one report in the robot's frame: five ultrasonic
/// cones and the lidar beam. A reading of 0 mm means no echo; a reading
/// beyond the sensor's maximum is treated as no echo too.
pub fn beams(ultrasonic_mm: &[u16; 5], lidar_mm: u16, lidar_angle_mdeg: i32) -> [Beam; 6] {
    let range = |mm: u16, max: f64| {
        let r = f64::from(mm) / 1000.0;
        (mm != 0 && r <= max).then_some(r)
    };
    let us = |i: usize| {
        let a = ULTRASONIC_ANGLES[i];
        Beam {
            kind: SensorKind::Ultrasonic,
            origin_forward: ULTRASONIC_RADIUS_M * a.cos(),
            origin_left: ULTRASONIC_RADIUS_M * a.sin(),
            angle: a,
            range: range(ultrasonic_mm[i], ULTRASONIC_MAX_M),
        }
    };
    [
        us(0),
        us(1),
        us(2),
        us(3),
        us(4),
        Beam {
            kind: SensorKind::Lidar,
            origin_forward: 0.0,
            origin_left: 0.0,
            angle: (f64::from(lidar_angle_mdeg) / 1000.0).to_radians(),
            range: range(lidar_mm, LIDAR_MAX_M),
        },
    ]
}

/// The rays of one report, given the robot's pose.
pub fn rays(
    x: f64,
    y: f64,
    theta: f64,
    ultrasonic_mm: &[u16; 5],
    lidar_mm: u16,
    lidar_angle_mdeg: i32,
) -> [Ray; 6] {
    beams(ultrasonic_mm, lidar_mm, lidar_angle_mdeg).map(|b| b.to_world(x, y, theta))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angle::wrap;

    #[test]
    fn beams_sit_on_the_body_and_turn_with_it() {
        let r = rays(
            1.0,
            2.0,
            PI / 2.0,
            &[500, 0, 2500, 1000, 1000],
            1200,
            90_000,
        );
        // Right sensor of a robot facing north looks east from x + 0.125.
        assert!((r[0].x - 1.125).abs() < 1e-9 && (r[0].y - 2.0).abs() < 1e-9);
        assert!(wrap(r[0].angle).abs() < 1e-9);
        assert_eq!(r[0].range, Some(0.5));
        assert_eq!(r[1].range, None, "0 mm is no echo");
        assert_eq!(r[2].range, None, "beyond 2 m is not trusted");
        assert!((r[2].y - 2.125).abs() < 1e-9);
        assert_eq!(r[5].half_cone, 0.0);
        assert!((r[5].x - 1.0).abs() < 1e-12 && (wrap(r[5].angle) - PI).abs() < 1e-9);
        assert!(r[0].half_cone > 0.0 && r[5].max > r[0].max);
    }

    #[test]
    fn ultrasonic_sensors_sit_on_the_rim_and_look_outwards() {
        let b = beams(&[1000; 5], 0, 0);
        for (beam, a) in b[..5].iter().zip(ULTRASONIC_ANGLES) {
            assert_eq!(beam.kind, SensorKind::Ultrasonic);
            assert_eq!(beam.angle, a);
            let r = beam.origin_forward.hypot(beam.origin_left);
            assert!((r - ULTRASONIC_RADIUS_M).abs() < 1e-12);
            assert!((beam.origin_left.atan2(beam.origin_forward) - a).abs() < 1e-12);
            assert_eq!(beam.range, Some(1.0));
        }
        // Right to left, a quarter turn apart at the sides.
        assert_eq!(ULTRASONIC_ANGLES[0], -PI / 2.0);
        assert_eq!(ULTRASONIC_ANGLES[2], 0.0);
        assert_eq!(ULTRASONIC_ANGLES[4], PI / 2.0);
        assert_eq!(b[5].kind, SensorKind::Lidar);
        assert_eq!((b[5].origin_forward, b[5].origin_left), (0.0, 0.0));
        assert_eq!(b[5].range, None, "0 mm is no echo");
    }
}
