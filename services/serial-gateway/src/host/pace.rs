//! The link's pace from what it measures (sans-IO): the retransmission
//! timeout from the round trips of ACKed commands, as TCP computes it
//! (RFC 6298, with Karn's rule: no sample from a retransmitted command),
//! and the heartbeat period from the share of the board's reports that
//! never arrive, so that the firmware's dead-man switch does not trip on a
//! lossy line while it still stops the robot soon after real silence.

/// The estimator's gains and the deviation's weight (RFC 6298, 2.3).
const ALPHA: f64 = 1.0 / 8.0;
/// See [`ALPHA`].
const BETA: f64 = 1.0 / 4.0;
/// See [`ALPHA`].
const K: f64 = 4.0;

/// The smoothed round trip and its variation; the retransmission timeout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RttEstimator {
    srtt: Option<f64>,
    rttvar: f64,
    initial_ms: u64,
    min_ms: u64,
    max_ms: u64,
}

impl RttEstimator {
    /// Before the first sample the timeout is `initial_ms`; after, it is
    /// kept within `min_ms..=max_ms`.
    pub fn new(initial_ms: u64, min_ms: u64, max_ms: u64) -> Self {
        Self {
            srtt: None,
            rttvar: 0.0,
            initial_ms,
            min_ms,
            max_ms: max_ms.max(min_ms),
        }
    }

    /// A round trip measured on a command sent once, ms.
    pub fn sample(&mut self, rtt_ms: u64) {
        let r = rtt_ms as f64;
        match self.srtt {
            None => {
                self.srtt = Some(r);
                self.rttvar = r / 2.0;
            }
            Some(srtt) => {
                self.rttvar = (1.0 - BETA) * self.rttvar + BETA * (srtt - r).abs();
                self.srtt = Some((1.0 - ALPHA) * srtt + ALPHA * r);
            }
        }
    }

    /// The smoothed round trip, ms, once measured.
    pub fn srtt_ms(&self) -> Option<f64> {
        self.srtt
    }

    /// The retransmission timeout, ms: SRTT + max(1 ms, 4 RTTVAR), within
    /// the bounds; the initial timeout before any sample.
    pub fn rto_ms(&self) -> u64 {
        match self.srtt {
            None => self.initial_ms,
            Some(srtt) => {
                let rto = (srtt + (K * self.rttvar).max(1.0)).ceil() as u64;
                rto.clamp(self.min_ms, self.max_ms)
            }
        }
    }
}

/// The share of the board's reports that never arrive, smoothed over the
/// last reports (an exponential average, one step per report expected).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossEstimator {
    last_seq: Option<u32>,
    loss: f64,
}

/// Weight of one expected report in [`LossEstimator`]'s average: about
/// the last 200 reports (10 s at 20 Hz) count.
const LOSS_WEIGHT: f64 = 1.0 / 200.0;

impl LossEstimator {
    /// Report number `seq` arrived (numbers count up by one per report; a
    /// new board starts again, a repeat or an older one is ignored).
    pub fn report(&mut self, seq: u32) {
        let missed = match self.last_seq {
            Some(last) if seq > last => (seq - last - 1).min(1000),
            Some(_) => return,
            None => 0,
        };
        self.last_seq = Some(seq);
        for _ in 0..missed {
            self.loss += LOSS_WEIGHT * (1.0 - self.loss);
        }
        self.loss += LOSS_WEIGHT * (0.0 - self.loss);
    }

    /// A new board: its numbers start again.
    pub fn new_board(&mut self) {
        self.last_seq = None;
    }

    /// The estimated share of frames lost, 0 to 1.
    pub fn loss(&self) -> f64 {
        self.loss
    }
}

/// The chance of a spurious dead-man trip the heartbeats are paced for:
/// that every keep-alive frame of one window is lost.
pub const TRIP_CHANCE: f64 = 1e-6;

/// The heartbeat period for a line that loses the share `loss` of its
/// frames: enough keep-alives within `window_ms` (the dead-man timeout
/// less a margin for scheduling) that all of them are lost with a chance
/// of at most [`TRIP_CHANCE`], and never more often than every `min_ms`
/// nor less often than every `max_ms`.
pub fn heartbeat_period_ms(loss: f64, window_ms: u64, min_ms: u64, max_ms: u64) -> u64 {
    let loss = loss.clamp(0.0, 0.95);
    // The frames needed in the window: loss^n <= TRIP_CHANCE.
    let n = if loss <= 1e-9 {
        1.0
    } else {
        (TRIP_CHANCE.ln() / loss.ln()).ceil().max(1.0)
    };
    ((window_ms as f64 / n) as u64).clamp(min_ms, max_ms.max(min_ms))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rto_follows_the_measured_round_trip_as_rfc_6298_says() {
        let mut e = RttEstimator::new(150, 20, 1000);
        assert_eq!(e.rto_ms(), 150, "the initial timeout before a sample");
        e.sample(10);
        // SRTT 10, RTTVAR 5: RTO 10 + 20 = 30.
        assert_eq!(e.rto_ms(), 30);
        for _ in 0..100 {
            e.sample(10);
        }
        // A steady round trip: the variation decays to the floor.
        assert_eq!(e.rto_ms(), 20);
        assert!((e.srtt_ms().unwrap() - 10.0).abs() < 1e-9);
        // A jump in the round trip widens the timeout at once.
        e.sample(200);
        assert!(e.rto_ms() > 200, "{}", e.rto_ms());
        let mut e = RttEstimator::new(150, 20, 1000);
        e.sample(5000);
        assert_eq!(e.rto_ms(), 1000, "bounded above");
    }

    #[test]
    fn loss_is_the_share_of_report_numbers_missing() {
        let mut l = LossEstimator::default();
        let mut seq = 0;
        for i in 0..4000u32 {
            seq += 1;
            // Every fourth report lost.
            if i % 4 != 0 {
                l.report(seq);
            }
        }
        assert!((l.loss() - 0.25).abs() < 0.03, "{}", l.loss());
        // A clean line brings it down again; repeats change nothing.
        for _ in 0..4000 {
            seq += 1;
            l.report(seq);
            l.report(seq);
        }
        assert!(l.loss() < 0.01, "{}", l.loss());
        // A new board starts its numbers again without a jump.
        l.new_board();
        l.report(1);
        assert!(l.loss() < 0.01);
    }

    #[test]
    fn heartbeats_come_faster_on_a_lossy_line() {
        assert_eq!(heartbeat_period_ms(0.0, 400, 25, 100), 100);
        assert_eq!(heartbeat_period_ms(0.01, 400, 25, 100), 100);
        // 25 % loss: 10 frames in the window (0.25^10 < 1e-6).
        assert_eq!(heartbeat_period_ms(0.25, 400, 25, 100), 40);
        assert_eq!(heartbeat_period_ms(0.9, 400, 25, 100), 25);
        // The chance that a window loses every frame stays under the bound.
        for loss in [0.05, 0.1, 0.2, 0.28, 0.4] {
            let period = heartbeat_period_ms(loss, 400, 10, 100);
            let frames = 400 / period;
            assert!(
                loss.powi(frames as i32) <= TRIP_CHANCE * 1.01,
                "{loss}: {period}"
            );
        }
    }
}
