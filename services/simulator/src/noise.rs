//! Sensor and actuator noise of the simulated robot, calibrated on the
//! thesis' field measurements ("Measures").
//!
//! # Calibration
//!
//! The thesis drove the real robot straight and measured the distance with
//! a tape, next to the encoder counts (ticks are the mean of both wheels):
//!
//! | commanded | commanded ticks | counted ticks | measured |
//! |---|---|---|---|
//! | 10 cm | 6 550 | 6 798 to 6 877 | 9.8 to 10 cm |
//! | 20 cm | 13 100 | 13 403 to 13 452 | 18.7 to 19.5 cm |
//! | 40 cm | 26 200 | 26 481 to 26 588 | 36 to 38 cm |
//! | 50 cm | 32 750 | 32 910 to 33 139 | 45.5 to 47 cm |
//!
//! - 6 800 ticks counted for 10 cm measured is the firmware's 68 000 ticks
//!   per metre ([`tankerino_firmware::hal::RobotParams::THESIS`]); the
//!   encoders are right, [`NoiseModel::encoder_scale`] is 1.
//! - About 250 to 350 ticks more are counted than commanded: the wheels
//!   coast after the motors stop. The simulator's motor lag
//!   ([`crate::robot::Chassis::motor_tau`]) gives the same overshoot, and the
//!   encoders count it.
//! - The longer the move, the further the ground falls short of the wheels:
//!   1.5 % over 10 cm, 3 to 7 % over 20 cm, 3 to 10 % over 40 and 50 cm.
//!   Wheels on grass slip more once they run at speed: the simulator's slip
//!   fraction grows linearly from 0 to a per-run maximum over the first
//!   [`NoiseModel::run_slip_ramp_m`] of a straight run, then stays. With a
//!   maximum of 6.5 % (deviation 2.5 %) and a 20 cm ramp, a run of `L`
//!   metres of wheel travel covers `L - s L^2 / (2 r)` (`L < r`) or
//!   `L - s (L - r / 2)` of ground: 9.84 cm for 10, 19.1 for 19.8, 37.1 for
//!   39 and 46.0 for 48.5, the thesis' means.
//! - Turns on the spot scrub: the body turns less than the wheels say, by
//!   [`NoiseModel::turn_slip_mean`] (2 %) with a per-turn deviation of
//!   1.5 %: a 180 degree turn ends 3.6 degrees short, give or take 2.7.
//!   The thesis found its 180 degree turns "quite accurate", yet needed 29
//!   to 51 "angular corrections" per mission.
//! - Range sensors: the HC-SR04 ultrasonic sensors answer with the nearest
//!   echo inside a cone, with centimetre noise growing with range,
//!   occasional missed echoes and occasional spurious ranges; the ToF lidar
//!   is a narrow beam with similar noise and outliers ("the lidar sensor is
//!   not perfect and introduced some noise").
//! - The magnetometer reads the heading with a constant bias, a
//!   heading-dependent distortion (hard-iron residue), noise and rare
//!   spikes from the motor currents.
//!
//! [`NoiseLevel::Ideal`] turns every one of these off: the thesis' "ideal
//! mower".

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use tankerino_config::NoiseLevel;
use tankerino_model::sensors::ULTRASONIC_HALF_CONE;

/// Parameters of the noise the simulator adds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// How much stronger the right motor is than the left (1.0 = equal).
    pub right_motor_gain: f64,
    /// Standard deviation of the white wheel slip of one control step (fraction).
    pub slip_sigma: f64,
    /// Encoder ticks counted per true tick (calibration error).
    pub encoder_scale: f64,
    /// Mean of a straight run's maximum slip fraction (ground short of the wheels).
    pub run_slip_max_mean: f64,
    /// Standard deviation of that maximum from run to run.
    pub run_slip_max_sigma: f64,
    /// Wheel travel over which a run's slip grows to its maximum, metres.
    pub run_slip_ramp_m: f64,
    /// Standard deviation of the difference between the two wheels' slip
    /// in one run (fraction): a straight run curves a little.
    pub run_slip_diff_sigma: f64,
    /// Mean fraction by which a spin on the spot turns less than the wheels say.
    pub turn_slip_mean: f64,
    /// Standard deviation of that fraction from turn to turn.
    pub turn_slip_sigma: f64,
    /// Standard deviation of the difference of the wheels' ground travel in
    /// a spin (fraction): the centre wanders a little while turning.
    pub turn_asym_sigma: f64,
    /// Ultrasonic range noise at zero range, metres.
    pub ultrasonic_sigma: f64,
    /// Ultrasonic range noise growth, metres per metre of range.
    pub ultrasonic_sigma_per_m: f64,
    /// Half opening angle of an ultrasonic sensor's cone, radians (0 for a ray).
    pub ultrasonic_half_cone: f64,
    /// Probability that an ultrasonic echo is missed (reads "no echo").
    pub ultrasonic_dropout: f64,
    /// Probability that an ultrasonic reading is a spurious range.
    pub ultrasonic_outlier: f64,
    /// Lidar range noise at zero range, metres.
    pub lidar_sigma: f64,
    /// Lidar range noise growth, metres per metre of range.
    pub lidar_sigma_per_m: f64,
    /// Probability that a lidar return is missed.
    pub lidar_dropout: f64,
    /// Probability that a lidar reading is a spurious range.
    pub lidar_outlier: f64,
    /// Magnetometer bias, radians.
    pub compass_bias: f64,
    /// Amplitude of the magnetometer's heading-dependent distortion, radians.
    pub compass_distortion: f64,
    /// Phase of that distortion, radians.
    pub compass_distortion_phase: f64,
    /// Magnetometer noise, radians.
    pub compass_sigma: f64,
    /// Probability of a magnetometer spike.
    pub compass_spike: f64,
    /// Largest spike, radians (uniform in plus or minus this).
    pub compass_spike_max: f64,
}

impl NoiseModel {
    /// No noise at all.
    pub const IDEAL: NoiseModel = NoiseModel {
        right_motor_gain: 1.0,
        slip_sigma: 0.0,
        encoder_scale: 1.0,
        run_slip_max_mean: 0.0,
        run_slip_max_sigma: 0.0,
        run_slip_ramp_m: 0.20,
        run_slip_diff_sigma: 0.0,
        turn_slip_mean: 0.0,
        turn_slip_sigma: 0.0,
        turn_asym_sigma: 0.0,
        ultrasonic_sigma: 0.0,
        ultrasonic_sigma_per_m: 0.0,
        ultrasonic_half_cone: 0.0,
        ultrasonic_dropout: 0.0,
        ultrasonic_outlier: 0.0,
        lidar_sigma: 0.0,
        lidar_sigma_per_m: 0.0,
        lidar_dropout: 0.0,
        lidar_outlier: 0.0,
        compass_bias: 0.0,
        compass_distortion: 0.0,
        compass_distortion_phase: 0.0,
        compass_sigma: 0.0,
        compass_spike: 0.0,
        compass_spike_max: 0.0,
    };

    /// The thesis robot, calibrated as the module documentation explains.
    pub const REALISTIC: NoiseModel = NoiseModel {
        right_motor_gain: 1.04,
        slip_sigma: 0.01,
        encoder_scale: 1.0,
        run_slip_max_mean: 0.065,
        run_slip_max_sigma: 0.025,
        run_slip_ramp_m: 0.20,
        run_slip_diff_sigma: 0.006,
        turn_slip_mean: 0.02,
        turn_slip_sigma: 0.015,
        turn_asym_sigma: 0.02,
        ultrasonic_sigma: 0.008,
        ultrasonic_sigma_per_m: 0.01,
        ultrasonic_half_cone: ULTRASONIC_HALF_CONE, // 12 degrees: the HC-SR04's main lobe
        ultrasonic_dropout: 0.03,
        ultrasonic_outlier: 0.01,
        lidar_sigma: 0.01,
        lidar_sigma_per_m: 0.01,
        lidar_dropout: 0.02,
        lidar_outlier: 0.01,
        compass_bias: 0.052,       // 3 degrees
        compass_distortion: 0.035, // 2 degrees
        compass_distortion_phase: 0.7,
        compass_sigma: 0.017, // 1 degree
        compass_spike: 0.005,
        compass_spike_max: 0.35, // 20 degrees
    };

    /// The model for a noise level.
    pub fn for_level(level: NoiseLevel) -> Self {
        match level {
            NoiseLevel::Ideal => Self::IDEAL,
            NoiseLevel::Realistic => Self::REALISTIC,
        }
    }

    /// Ground travel over a straight run of `wheel_m` metres of wheel
    /// travel whose slip grows to `slip_max`: the integral of the slip
    /// profile described in the module documentation.
    pub fn run_ground_m(&self, wheel_m: f64, slip_max: f64) -> f64 {
        let r = self.run_slip_ramp_m.max(1e-9);
        let lost = if wheel_m < r {
            slip_max * wheel_m * wheel_m / (2.0 * r)
        } else {
            slip_max * (wheel_m - r / 2.0)
        };
        wheel_m - lost
    }

    /// The slip fraction after `run_m` metres of a run whose slip grows to `slip_max`.
    pub fn run_slip_at(&self, run_m: f64, slip_max: f64) -> f64 {
        slip_max * (run_m / self.run_slip_ramp_m.max(1e-9)).min(1.0)
    }

    /// Standard deviation of an ultrasonic reading at range `d`.
    pub fn ultrasonic_sigma_at(&self, d: f64) -> f64 {
        self.ultrasonic_sigma + self.ultrasonic_sigma_per_m * d
    }

    /// Standard deviation of a lidar reading at range `d`.
    pub fn lidar_sigma_at(&self, d: f64) -> f64 {
        self.lidar_sigma + self.lidar_sigma_per_m * d
    }

    /// The magnetometer's systematic error at true heading `theta`.
    pub fn compass_error(&self, theta: f64) -> f64 {
        self.compass_bias + self.compass_distortion * (theta + self.compass_distortion_phase).sin()
    }
}

/// A seeded source of noise samples.
pub struct NoiseSource {
    rng: SmallRng,
}

impl NoiseSource {
    /// A source seeded with `seed`: the same seed gives the same run.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: SmallRng::seed_from_u64(seed),
        }
    }

    /// A normal sample with mean 0 and deviation `sigma` (0 when sigma is 0).
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma <= 0.0 {
            return 0.0;
        }
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(&mut self.rng))
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.random_bool(p.min(1.0))
    }

    /// A uniform sample in `[lo, hi)` (`lo` when the range is empty).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        if hi > lo {
            self.rng.random_range(lo..hi)
        } else {
            lo
        }
    }

    /// A random u32.
    pub fn next_u32(&mut self) -> u32 {
        self.rng.random()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slip_profile_reproduces_the_thesis_means() {
        let n = NoiseModel::REALISTIC;
        let s = n.run_slip_max_mean;
        // (wheel travel counted, thesis mean measured), metres.
        for (wheel, measured, tol) in [
            (0.1000, 0.099, 0.003),
            (0.1978, 0.191, 0.005),
            (0.3904, 0.370, 0.008),
            (0.4852, 0.462, 0.008),
        ] {
            let g = n.run_ground_m(wheel, s);
            assert!((g - measured).abs() < tol, "{wheel}: {g} vs {measured}");
        }
        assert_eq!(NoiseModel::IDEAL.run_ground_m(0.4, 0.0), 0.4);
        assert!((n.run_slip_at(0.1, s) - s / 2.0).abs() < 1e-12);
        assert_eq!(n.run_slip_at(1.0, s), s);
    }

    #[test]
    fn ideal_has_no_noise_and_sources_repeat_with_their_seed() {
        let i = NoiseModel::for_level(NoiseLevel::Ideal);
        assert_eq!(i.compass_error(1.0), 0.0);
        assert_eq!(i.ultrasonic_sigma_at(2.0), 0.0);
        let mut a = NoiseSource::new(4);
        let mut b = NoiseSource::new(4);
        assert_eq!(a.gauss(1.0), b.gauss(1.0));
        assert_eq!(a.gauss(0.0), 0.0);
        assert!(!a.chance(0.0));
        let u = a.uniform(0.5, 0.6);
        assert!((0.5..0.6).contains(&u));
        assert_eq!(a.uniform(1.0, 1.0), 1.0);
        let r = NoiseModel::for_level(NoiseLevel::Realistic);
        assert!(r.compass_error(0.0) > 0.0 && r.lidar_sigma_at(4.0) > r.lidar_sigma_at(0.0));
    }
}
