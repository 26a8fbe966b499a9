//! The simulated receiver: what an RTK receiver on the mower would send.
//!
//! The sky the garden leaves open decides the fix: near an
//! [`Obstruction`] (a house, a tree's canopy) the receiver loses its RTK
//! fix and gets a float one; under it, a single fix or none at all (a
//! dropout, with probability [`SimReceiverConfig::dropout`] per epoch).
//! Back under open sky it needs [`SimReceiverConfig::reconverge_s`] seconds
//! before the ambiguities are fixed again. The error is time-correlated, as
//! a real receiver's is: a first-order Gauss-Markov process per axis
//! (correlation time [`SimReceiverConfig::correlation_s`]) scaled by the
//! fix's one-sigma error (RTK fixed about 2 cm, float 0.3 m, single 2 m).
//! Every epoch comes out as the `GGA` sentence a receiver sends
//! ([`crate::nmea::gga_sentence`]); the simulation owns the clock.

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::datum::Datum;
use crate::nmea::{gga_sentence, Quality};

/// Something that hides part of the sky: a house or a tree, as a disk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstruction {
    /// Centre, metres in the garden's frame.
    pub centre: (f64, f64),
    /// Radius, metres: under it the sky is mostly hidden; within twice it,
    /// partly.
    pub radius_m: f64,
}

/// How the simulated receiver behaves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimReceiverConfig {
    /// One-sigma horizontal error of an RTK fixed fix, metres.
    pub fixed_sigma_m: f64,
    /// Of an RTK float fix, metres.
    pub float_sigma_m: f64,
    /// Of a single fix, metres.
    pub single_sigma_m: f64,
    /// Seconds of open sky before the RTK fix comes back.
    pub reconverge_s: f64,
    /// Correlation time of the error, seconds.
    pub correlation_s: f64,
    /// Probability that an epoch under an obstruction has no fix.
    pub dropout: f64,
    /// Seed of the receiver's random numbers.
    pub seed: u64,
}

impl Default for SimReceiverConfig {
    fn default() -> Self {
        Self {
            fixed_sigma_m: 0.015,
            float_sigma_m: 0.3,
            single_sigma_m: 2.0,
            reconverge_s: 20.0,
            correlation_s: 30.0,
            dropout: 0.5,
            seed: 1,
        }
    }
}

/// The sky over a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sky {
    Open,
    Partial,
    Hidden,
}

/// A simulated GNSS receiver; see the module documentation.
#[derive(Clone, Debug)]
pub struct SimReceiver {
    datum: Datum,
    cfg: SimReceiverConfig,
    obstructions: Vec<Obstruction>,
    rng: SmallRng,
    /// The dropout probability, made a probability.
    dropout: f64,
    /// The error process in units of the fix's sigma, per axis.
    error: (f64, f64),
    /// Seconds of open sky so far.
    open_s: f64,
    last_t: Option<f64>,
}

impl SimReceiver {
    /// A receiver over a garden at `datum` with `obstructions`.
    pub fn new(datum: Datum, obstructions: Vec<Obstruction>, cfg: SimReceiverConfig) -> Self {
        let mut rng = SmallRng::seed_from_u64(cfg.seed);
        let error = (
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        Self {
            datum,
            obstructions,
            dropout: if cfg.dropout.is_finite() {
                cfg.dropout.clamp(0.0, 1.0)
            } else {
                0.0
            },
            cfg,
            rng,
            error,
            // A receiver switched on under open sky starts converged.
            open_s: cfg.reconverge_s,
            last_t: None,
        }
    }

    fn sky(&self, p: (f64, f64)) -> Sky {
        let mut sky = Sky::Open;
        for o in &self.obstructions {
            let d = (p.0 - o.centre.0).hypot(p.1 - o.centre.1);
            if d <= o.radius_m {
                return Sky::Hidden;
            }
            if d <= 2.0 * o.radius_m {
                sky = Sky::Partial;
            }
        }
        sky
    }

    /// The epoch at `t_s` seconds (the simulation's clock, since midnight
    /// UTC) with the antenna at `truth` (metres in the garden's frame): the
    /// fix's quality (`None` for no fix) and the `GGA` sentence the
    /// receiver sends.
    pub fn epoch(&mut self, t_s: f64, truth: (f64, f64)) -> (Option<Quality>, String) {
        let dt = self.last_t.map_or(0.0, |last| (t_s - last).max(0.0));
        self.last_t = Some(t_s);
        // The error's Gauss-Markov step.
        let tau = self.cfg.correlation_s.max(1e-3);
        let keep = (-dt / tau).exp();
        let fresh = (1.0 - keep * keep).max(0.0).sqrt();
        let (nx, ny): (f64, f64) = (
            StandardNormal.sample(&mut self.rng),
            StandardNormal.sample(&mut self.rng),
        );
        self.error = (
            self.error.0 * keep + fresh * nx,
            self.error.1 * keep + fresh * ny,
        );
        let sky = self.sky(truth);
        if sky == Sky::Open {
            self.open_s += dt;
        } else {
            self.open_s = 0.0;
        }
        let quality = match sky {
            Sky::Open if self.open_s >= self.cfg.reconverge_s => Some(Quality::RtkFixed),
            Sky::Open | Sky::Partial => Some(Quality::RtkFloat),
            Sky::Hidden if self.rng.random_bool(self.dropout) => None,
            Sky::Hidden => Some(Quality::Single),
        };
        let (indicator, sigma, satellites, hdop) = match quality {
            Some(Quality::RtkFixed) => (4, self.cfg.fixed_sigma_m, 18, 0.6),
            Some(Quality::RtkFloat) => (5, self.cfg.float_sigma_m, 12, 1.0),
            Some(Quality::Differential) => (2, self.cfg.float_sigma_m, 10, 1.0),
            Some(Quality::Single) => (1, self.cfg.single_sigma_m, 6, 1.0),
            None => (0, 0.0, 3, 0.0),
        };
        let p = (
            truth.0 + sigma * self.error.0,
            truth.1 + sigma * self.error.1,
        );
        let (lat, lon) = self.datum.to_geodetic(p.0, p.1);
        (
            quality,
            gga_sentence(t_s, lat, lon, indicator, satellites, hdop),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::{NmeaReader, Reading};

    fn garden() -> (Datum, Vec<Obstruction>) {
        (
            Datum::new(48.1, 11.5).unwrap(),
            vec![Obstruction {
                centre: (10.0, 10.0),
                radius_m: 2.0,
            }],
        )
    }

    /// Runs the receiver at 5 Hz from `t0` for `n` epochs at `at(k)`,
    /// through the NMEA reader; the readings and the truth of each.
    fn run(
        rx: &mut SimReceiver,
        reader: &mut NmeaReader,
        t0: f64,
        n: usize,
        at: impl Fn(usize) -> (f64, f64),
    ) -> Vec<(Reading, (f64, f64))> {
        let mut out = Vec::new();
        for k in 0..n {
            let truth = at(k);
            let (_, line) = rx.epoch(t0 + k as f64 * 0.2, truth);
            let got = reader.push(line.as_bytes());
            assert_eq!(got.len(), 1, "{line}");
            out.push((got[0], truth));
        }
        out
    }

    #[test]
    fn open_sky_gives_rtk_fixes_of_about_two_centimetres() {
        let (datum, obs) = garden();
        let mut rx = SimReceiver::new(datum, obs, SimReceiverConfig::default());
        let mut reader = NmeaReader::new(datum);
        let got = run(&mut rx, &mut reader, 3600.0, 3000, |k| {
            (0.001 * k as f64, 1.0)
        });
        let mut sq = 0.0;
        for (r, truth) in &got {
            let Reading::Fix(f) = r else { panic!("{r:?}") };
            assert_eq!(f.quality, Quality::RtkFixed);
            sq += (f.east_m - truth.0).powi(2) + (f.north_m - truth.1).powi(2);
        }
        let rms = (sq / got.len() as f64).sqrt();
        // Two axes of 1.5 cm: 2.1 cm expected.
        assert!(rms > 0.01 && rms < 0.035, "{rms}");
        assert_eq!(reader.stats().refused(), 0);
    }

    #[test]
    fn under_a_tree_the_fix_drops_out_and_comes_back_after_reconverging() {
        let (datum, obs) = garden();
        let cfg = SimReceiverConfig::default();
        let mut rx = SimReceiver::new(datum, obs, cfg);
        let mut reader = NmeaReader::new(datum);
        // 100 s under the tree.
        let under = run(&mut rx, &mut reader, 0.0, 500, |_| (10.5, 10.0));
        let none = under.iter().filter(|(r, _)| *r == Reading::NoFix).count();
        let single = under
            .iter()
            .filter(|(r, _)| matches!(r, Reading::Fix(f) if f.quality == Quality::Single))
            .count();
        assert_eq!(none + single, 500, "no RTK under the tree");
        assert!(
            none > 150 && single > 150,
            "{none} dropouts, {single} single"
        );
        // Out in the open: float for the reconvergence time, then fixed.
        let out = run(&mut rx, &mut reader, 100.0, 200, |_| (0.0, 0.0));
        let first_fixed = out
            .iter()
            .position(|(r, _)| matches!(r, Reading::Fix(f) if f.quality == Quality::RtkFixed))
            .expect("fixed again");
        let seconds = first_fixed as f64 * 0.2;
        assert!(
            (seconds - cfg.reconverge_s).abs() <= 0.2 + 1e-9,
            "{seconds}"
        );
        assert!(out[..first_fixed]
            .iter()
            .all(|(r, _)| matches!(r, Reading::Fix(f) if f.quality == Quality::RtkFloat)));
        // Near the tree but not under it: float.
        let near = run(&mut rx, &mut reader, 200.0, 50, |_| (13.0, 10.0));
        assert!(near
            .iter()
            .all(|(r, _)| matches!(r, Reading::Fix(f) if f.quality == Quality::RtkFloat)));
    }

    #[test]
    fn the_same_seed_gives_the_same_sentences() {
        let (datum, obs) = garden();
        let cfg = SimReceiverConfig {
            seed: 7,
            ..SimReceiverConfig::default()
        };
        let mut a = SimReceiver::new(datum, obs.clone(), cfg);
        let mut b = SimReceiver::new(datum, obs, cfg);
        for k in 0..100 {
            let p = (f64::from(k) * 0.1, 10.0);
            assert_eq!(a.epoch(f64::from(k), p), b.epoch(f64::from(k), p));
        }
    }
}
