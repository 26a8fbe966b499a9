//! Dead reckoning from the wheel encoders, as the thesis robot did it.
//!
//! The sensor reports carry each wheel's cumulative tick count since the
//! board booted, so no motion is lost when a report is: the difference
//! between two reports is the motion between them. Per step the wheels'
//! travel `dl`, `dr` give `ds = (dl + dr) / 2` and `dtheta = (dr - dl) / b`
//! (integrated exactly along the arc). A straight move (`dl = dr`) is a translation; a
//! turn with one wheel still is a rotation about that wheel, and a spin on
//! the spot a rotation about the axle's centre: all are the same formula.
//!
//! The covariance grows with the distance and the turning, an error model
//! in the spirit of Thrun et al., Probabilistic Robotics, 5.4.
//!
//! A board that resets (or loses its power) counts from zero again, and
//! the wheels' travel since its last report is lost: in a turn, up to a
//! report period of turning, some degrees, which dead reckoning would
//! carry along every lane after. So the magnetometer is calibrated against
//! the dead-reckoned heading while the robot drives ([`CompassCalibration`]),
//! and after a reset the heading is taken up again from its readings: the
//! lost turn is a variance of its own, narrowed by each reading as a
//! one-dimensional Kalman update until it is spent. Otherwise the
//! magnetometer changes nothing: the estimate is the encoders'.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use tankerino_model::angle::wrap;
use tankerino_model::robot::{TICKS_PER_M, WHEEL_BASE_M};

use crate::compass::CompassCalibration;

/// Deviation of the heading turned in a report period and lost with a
/// reset, radians (a report period at the fastest turn is about 0.05).
const LOST_TURN_SIGMA: f64 = 0.05;
/// Deviation of a magnetometer reading where its calibration holds, and
/// where it does not yet, radians.
const COMPASS_SIGMA: (f64, f64) = (0.04, 0.09);
/// The heading's fix ends once its variance is under this, rad^2.
const FIX_DONE_VAR: f64 = 1e-6;
/// A reading this far off the calibrated heading teaches nothing, radians.
const LEARN_GATE: f64 = 0.15;

/// Parameters of the odometry model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryParams {
    /// Encoder ticks per metre.
    pub ticks_per_m: f64,
    /// Wheel base, metres.
    pub wheel_base_m: f64,
    /// Standard deviation of translation per metre travelled.
    pub sigma_per_m: f64,
    /// Standard deviation of rotation per radian turned.
    pub sigma_per_rad: f64,
    /// Standard deviation of rotation per metre travelled (drift).
    pub drift_per_m: f64,
}

impl Default for OdometryParams {
    fn default() -> Self {
        Self {
            ticks_per_m: f64::from(TICKS_PER_M),
            wheel_base_m: f64::from(WHEEL_BASE_M),
            sigma_per_m: 0.02,
            sigma_per_rad: 0.03,
            drift_per_m: 0.02,
        }
    }
}

/// An estimate with the encoder state it is based on; what is persisted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Position, metres.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Heading, radians in (-pi, pi].
    pub theta: f64,
    /// Covariance of (x, y, theta), row-major.
    pub covariance: [f64; 9],
    /// The board epoch the ticks belong to, 0 before any report.
    pub epoch: u32,
    /// Left ticks at this estimate.
    pub ticks_left: i64,
    /// Right ticks at this estimate.
    pub ticks_right: i64,
    /// Device time of the last report used, ms.
    pub device_time_ms: u64,
}

impl Estimate {
    /// An estimate at a known pose with no uncertainty and no encoder state yet.
    pub fn at(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta,
            covariance: [0.0; 9],
            epoch: 0,
            ticks_left: 0,
            ticks_right: 0,
            device_time_ms: 0,
        }
    }

    /// The covariance of (x, y, theta) as a matrix.
    pub fn covariance_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.covariance)
    }

    /// Sets the covariance of (x, y, theta) from a matrix.
    pub fn set_covariance(&mut self, p: &Matrix3<f64>) {
        // `as_slice` is column-major; the record is row-major.
        self.covariance.copy_from_slice(p.transpose().as_slice());
    }
}

/// The dead-reckoning estimator.
#[derive(Clone, Debug)]
pub struct Odometry {
    params: OdometryParams,
    est: Estimate,
    compass: CompassCalibration,
    /// The variance of the heading lost with the last reset and not yet
    /// taken up from the magnetometer, rad^2; 0 when none is.
    fix_var: f64,
    /// Whether the last report moved the wheels.
    moved: bool,
}

impl Odometry {
    /// Starts from `est`.
    pub fn new(params: OdometryParams, est: Estimate) -> Self {
        Self {
            params,
            est,
            compass: CompassCalibration::default(),
            fix_var: 0.0,
            moved: false,
        }
    }

    /// The magnetometer's calibration against the dead-reckoned heading.
    pub fn compass(&self) -> &CompassCalibration {
        &self.compass
    }

    /// Replaces the calibration (a saved one); an invalid one is ignored.
    pub fn set_compass(&mut self, c: CompassCalibration) {
        if c.is_valid() {
            self.compass = c;
        }
    }

    /// Whether the heading lost with a reset is still being taken up.
    pub fn fixing_heading(&self) -> bool {
        self.fix_var > 0.0
    }

    /// A magnetometer reading of the report last given to
    /// [`Odometry::update`], millidegrees CCW from east: after a reset it
    /// narrows the heading lost; while the wheels move it calibrates.
    pub fn compass_reading(&mut self, heading_mdeg: i32) -> &Estimate {
        let z = (f64::from(heading_mdeg) / 1000.0).to_radians();
        let (offset, calibrated) = self.compass.offset_at(self.est.theta);
        let innovation = wrap(z - offset - self.est.theta);
        if self.fix_var > 0.0 {
            let sigma = if calibrated {
                COMPASS_SIGMA.0
            } else {
                COMPASS_SIGMA.1
            };
            let s = self.fix_var + sigma * sigma;
            // A spike of the magnetometer is no heading.
            if innovation.abs() <= 3.0 * s.sqrt() {
                let k = self.fix_var / s;
                self.est.theta = wrap(self.est.theta + k * innovation);
                let spent = k * self.fix_var;
                self.fix_var -= spent;
                self.est.covariance[8] = (self.est.covariance[8] - spent).max(0.0);
            }
            if self.fix_var < FIX_DONE_VAR {
                self.fix_var = 0.0;
            }
        } else if self.moved && innovation.abs() < LEARN_GATE {
            self.compass.learn(self.est.theta, z);
        }
        &self.est
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.est
    }

    /// Applies a report's cumulative ticks. A report from a new epoch (the
    /// board reset and counts from zero again) only sets the new baseline.
    pub fn update(
        &mut self,
        epoch: u32,
        ticks_left: i64,
        ticks_right: i64,
        device_time_ms: u64,
    ) -> &Estimate {
        if epoch != self.est.epoch {
            if self.est.epoch != 0 {
                // A reset: the turn since the old boot's last report is lost.
                let lost = LOST_TURN_SIGMA * LOST_TURN_SIGMA;
                self.fix_var += lost;
                self.est.covariance[8] += lost;
            }
            self.moved = false;
            self.est.epoch = epoch;
            self.est.ticks_left = ticks_left;
            self.est.ticks_right = ticks_right;
            self.est.device_time_ms = device_time_ms;
            return &self.est;
        }
        self.moved = ticks_left != self.est.ticks_left || ticks_right != self.est.ticks_right;
        let dl = (ticks_left - self.est.ticks_left) as f64 / self.params.ticks_per_m;
        let dr = (ticks_right - self.est.ticks_right) as f64 / self.params.ticks_per_m;
        self.est.ticks_left = ticks_left;
        self.est.ticks_right = ticks_right;
        self.est.device_time_ms = device_time_ms;
        let ds = (dl + dr) / 2.0;
        let dtheta = (dr - dl) / self.params.wheel_base_m;
        let mid = self.est.theta + dtheta / 2.0;
        let (c, s) = (mid.cos(), mid.sin());
        if dtheta.abs() > 1e-9 {
            // Exact for motion of constant curvature (an arc of radius r).
            let r = ds / dtheta;
            let (t0, t1) = (self.est.theta, self.est.theta + dtheta);
            self.est.x += r * (t1.sin() - t0.sin());
            self.est.y -= r * (t1.cos() - t0.cos());
        } else {
            self.est.x += ds * c;
            self.est.y += ds * s;
        }
        self.est.theta = wrap(self.est.theta + dtheta);
        // Propagate the covariance: P = G P G^T + V M V^T.
        let g = Matrix3::new(1.0, 0.0, -ds * s, 0.0, 1.0, ds * c, 0.0, 0.0, 1.0);
        let p = self.est.covariance_matrix();
        let q_trans = (self.params.sigma_per_m * ds.abs()).powi(2);
        let q_rot = (self.params.sigma_per_rad * dtheta.abs()).powi(2)
            + (self.params.drift_per_m * ds.abs()).powi(2);
        let dir = Vector3::new(c, s, 0.0);
        let q = dir * dir.transpose() * q_trans
            + Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, q_rot);
        let p = g * p * g.transpose() + q;
        self.est.set_covariance(&p);
        &self.est
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odo() -> Odometry {
        let mut o = Odometry::new(OdometryParams::default(), Estimate::at(1.0, 2.0, 0.0));
        o.update(7, 0, 0, 0);
        o
    }

    #[test]
    fn straight_move_translates_along_heading() {
        let mut o = odo();
        let e = *o.update(7, 27_200, 27_200, 50);
        assert!((e.x - 1.4).abs() < 1e-9 && (e.y - 2.0).abs() < 1e-12 && e.theta == 0.0);
    }

    #[test]
    fn covariance_grows_with_the_distance_driven() {
        let mut o = odo();
        // 0.4 m east from a certain pose: variance along the heading from
        // the translation noise, heading variance from the drift, and no
        // lateral variance yet (the heading was certain during the move).
        let e1 = *o.update(7, 27_200, 27_200, 50);
        let q = (0.02_f64 * 0.4).powi(2);
        let c = e1.covariance;
        assert!(
            (c[0] - q).abs() < 1e-15 && (c[8] - q).abs() < 1e-15,
            "{c:?}"
        );
        assert_eq!((c[4], c[1], c[3]), (0.0, 0.0, 0.0), "{c:?}");
        // 0.4 m more: every variance grows; the heading's uncertainty now
        // shows across the track, 0.4^2 * var(theta), plus the correlation.
        let e2 = *o.update(7, 54_400, 54_400, 100);
        let d = e2.covariance;
        assert!(d[0] > c[0] && d[8] > c[8], "{d:?}");
        assert!((d[4] - 0.16 * c[8]).abs() < 1e-15, "{d:?}");
        assert!((d[5] - 0.4 * c[8]).abs() < 1e-15 && d[5] == d[7], "{d:?}");
    }

    #[test]
    fn spin_turns_on_the_spot_and_one_wheel_turn_pivots_on_it() {
        let mut o = odo();
        // A quarter turn left on the spot: each wheel travels b/2 * pi/2.
        let t = (0.15 * std::f64::consts::FRAC_PI_2 * 68_000.0) as i64;
        let e = *o.update(7, -t, t, 10);
        assert!((e.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-4);
        assert!((e.x - 1.0).abs() < 1e-9 && (e.y - 2.0).abs() < 1e-9);
        // Right wheel still, left wheel forward: rotate about the right wheel.
        let mut o = odo();
        let t = (0.30 * std::f64::consts::FRAC_PI_2 * 68_000.0) as i64;
        let e = *o.update(7, t, 0, 10);
        // The right wheel sits at (1.0, 1.85); the centre ends 0.15 m east of it.
        assert!((e.theta + std::f64::consts::FRAC_PI_2).abs() < 1e-4);
        assert!(
            (e.x - 1.15).abs() < 0.01 && (e.y - 1.85).abs() < 0.01,
            "{e:?}"
        );
    }

    /// Calibrated on a drive, a board reset mid-turn loses some turning;
    /// the magnetometer's readings at rest take the heading up again,
    /// through its bias, and a spike among them changes nothing.
    #[test]
    fn after_a_reset_the_heading_is_taken_up_from_the_magnetometer() {
        let bias = 0.05;
        let mdeg = |theta: f64| ((theta + bias).to_degrees() * 1000.0).round() as i32;
        let mut o = odo();
        // Straight east: the calibration learns the bias at heading 0.
        for k in 1..=40 {
            o.update(7, 2_000 * k, 2_000 * k, 50 * k as u64);
            o.compass_reading(mdeg(0.0));
        }
        assert!(!o.fixing_heading());
        let before = o.estimate().theta;
        // At rest the readings change nothing.
        o.update(7, 80_000, 80_000, 2_050);
        o.compass_reading(mdeg(0.3));
        assert_eq!(o.estimate().theta, before);
        // The board resets after turning 0.04 rad that no report told.
        let truth = 0.04;
        o.update(9, 0, 0, 0);
        assert!(o.fixing_heading());
        o.compass_reading(mdeg(truth) + 40_000); // a 40 degree spike
        assert_eq!(o.estimate().theta, before);
        for k in 1..=20 {
            o.update(9, 0, 0, 500 * k);
            o.compass_reading(mdeg(truth));
        }
        let e = o.estimate();
        assert!((e.theta - truth).abs() < 0.004, "{e:?}");
        assert!(o.fixing_heading(), "still narrowing");
        // Once spent, the readings leave the heading to the encoders.
        for k in 21..=2_000 {
            o.update(9, 0, 0, 500 * k);
            o.compass_reading(mdeg(truth));
        }
        assert!(!o.fixing_heading());
        let spent = o.estimate().theta;
        o.compass_reading(mdeg(truth + 0.02));
        assert_eq!(o.estimate().theta, spent);
    }

    #[test]
    fn new_epoch_resets_the_baseline_without_moving() {
        let mut o = odo();
        o.update(7, 68_000, 68_000, 10);
        let e = *o.update(9, 5, 5, 0);
        assert!((e.x - 2.0).abs() < 1e-9);
        let e = *o.update(9, 68_005, 68_005, 10);
        assert!((e.x - 3.0).abs() < 1e-9);
    }
}
