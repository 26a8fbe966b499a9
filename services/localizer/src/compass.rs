//! Online calibration of the magnetometer.
//!
//! A magnetometer on a robot with motors reads the heading with a bias
//! that depends on the heading itself (hard- and soft-iron distortion).
//! While the range sensors hold the heading well, the offset between the
//! magnetometer and the estimate is learned per heading sector; the
//! estimator then corrects readings with it and trusts them more. Sectors
//! not learned yet fall back to the mean offset of those that are, and to
//! no correction before anything is learned.

use serde::{Deserialize, Serialize};
use tankerino_model::angle::wrap;

/// Heading sectors learned separately.
pub const SECTORS: usize = 12;
/// Samples after which a sector counts as calibrated.
pub const MIN_SAMPLES: u32 = 20;
/// The learning gain never falls below this, so the table follows slow drift.
const MIN_GAIN: f64 = 0.01;

/// The learned offsets, magnetometer minus true heading, per sector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompassCalibration {
    offset: Vec<f64>,
    samples: Vec<u32>,
}

impl Default for CompassCalibration {
    fn default() -> Self {
        Self {
            offset: vec![0.0; SECTORS],
            samples: vec![0; SECTORS],
        }
    }
}

fn sector_of(theta: f64) -> (usize, usize, f64) {
    let width = std::f64::consts::TAU / SECTORS as f64;
    // Position in sectors, measured from the centre of sector 0 at heading -pi + width / 2.
    let pos = (wrap(theta) + std::f64::consts::PI) / width - 0.5;
    let pos = pos.rem_euclid(SECTORS as f64);
    let lo = (pos.floor() as usize) % SECTORS;
    (lo, (lo + 1) % SECTORS, pos - pos.floor())
}

impl CompassCalibration {
    /// Whether the table has the right shape (a loaded one may not).
    pub fn is_valid(&self) -> bool {
        self.offset.len() == SECTORS
            && self.samples.len() == SECTORS
            && self.offset.iter().all(|o| o.is_finite())
    }

    /// Learns from a reading `measured` taken at estimated heading `theta`.
    pub fn learn(&mut self, theta: f64, measured: f64) {
        let (lo, hi, t) = sector_of(theta);
        let nearest = if t < 0.5 { lo } else { hi };
        let base = if self.samples[nearest] == 0 {
            self.mean_offset().unwrap_or(0.0)
        } else {
            self.offset[nearest]
        };
        let residual = wrap(measured - theta - base);
        let n = self.samples[nearest].saturating_add(1);
        self.samples[nearest] = n;
        let gain = (1.0 / f64::from(n)).max(MIN_GAIN);
        self.offset[nearest] = wrap(base + gain * residual);
    }

    fn mean_offset(&self) -> Option<f64> {
        let (mut s, mut c, mut n) = (0.0, 0.0, 0u32);
        for (o, &k) in self.offset.iter().zip(&self.samples) {
            if k >= MIN_SAMPLES {
                s += o.sin();
                c += o.cos();
                n += 1;
            }
        }
        (n > 0).then(|| s.atan2(c))
    }

    /// The offset to subtract from a reading at heading `theta`, and
    /// whether the sectors around `theta` are calibrated.
    pub fn offset_at(&self, theta: f64) -> (f64, bool) {
        let (lo, hi, t) = sector_of(theta);
        let fallback = self.mean_offset();
        let get = |i: usize| (self.samples[i] >= MIN_SAMPLES).then_some(self.offset[i]);
        match (get(lo), get(hi)) {
            (Some(a), Some(b)) => (wrap(a + t * wrap(b - a)), true),
            (Some(a), None) | (None, Some(a)) => (a, true),
            (None, None) => (fallback.unwrap_or(0.0), false),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_a_heading_dependent_bias() {
        let mut c = CompassCalibration::default();
        assert_eq!(c.offset_at(1.0), (0.0, false));
        let bias = |th: f64| 0.05 + 0.03 * (th + 0.7).sin();
        for i in 0..4000 {
            let th = wrap(f64::from(i) * 0.37);
            c.learn(th, th + bias(th));
        }
        for k in 0..50 {
            let th = wrap(f64::from(k) * 0.13);
            let (o, ok) = c.offset_at(th);
            assert!(ok);
            assert!((o - bias(th)).abs() < 0.006, "{th}: {o} vs {}", bias(th));
        }
        assert!(c.is_valid());
    }

    #[test]
    fn an_unlearned_sector_uses_the_mean_of_the_learned() {
        let mut c = CompassCalibration::default();
        for _ in 0..50 {
            c.learn(0.0, 0.1);
        }
        let (o, _) = c.offset_at(0.0);
        assert!((o - 0.1).abs() < 1e-9);
        let (o, ok) = c.offset_at(3.0);
        assert!(!ok && (o - 0.1).abs() < 1e-9);
        // Readings across the wrap-around are no problem.
        for _ in 0..50 {
            c.learn(3.1, -3.1);
        }
        let (o, _) = c.offset_at(3.1);
        assert!(
            (wrap(o - (std::f64::consts::TAU - 6.2))).abs() < 1e-9,
            "{o}"
        );
    }
}
