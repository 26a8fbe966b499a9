//! A model of the serial line with faults (sans-IO): the line the
//! simulator puts between its pty and the firmware core (`tankerino sim
//! --faults SPEC`, parsed by `tankerino_simulator::faults`), and the one the
//! link's tests and benchmark put between the gateway's host core and the
//! firmware's device core.
//!
//! A [`FaultyLine`] is one direction. Bytes go in as they were written; it
//! cuts them into frames at the zero delimiter and, per frame, may drop it,
//! flip bits in it, duplicate it, hold it back so a later frame overtakes
//! it, delay it, or let it out in pieces across several reads; between
//! frames it may add stray bytes ([`LineFaults`]). It can be paced at a
//! baud rate ([`BAUD`], the robot's). Time is a value (simulated
//! milliseconds), the randomness is seeded, so a run is repeatable.

use std::collections::VecDeque;

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// Fault probabilities and delays of one direction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LineFaults {
    /// Probability a frame is lost.
    pub drop: f64,
    /// Probability a frame has bits flipped.
    pub corrupt: f64,
    /// Probability a frame arrives twice.
    pub dup: f64,
    /// Probability a frame is held back behind the next one.
    pub reorder: f64,
    /// Extra delay per frame, uniform in this range, ms.
    pub delay_ms: (u64, u64),
    /// Probability a frame is let out in two reads.
    pub split: f64,
    /// Probability garbage bytes precede a frame.
    pub stray: f64,
}

impl LineFaults {
    /// Whether this direction injects anything.
    pub fn is_clean(&self) -> bool {
        *self == LineFaults::default()
    }
}

/// Counters of what a line did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LineStats {
    /// Frames that went in.
    pub frames: u64,
    /// Frames dropped.
    pub dropped: u64,
    /// Frames corrupted.
    pub corrupted: u64,
    /// Frames duplicated.
    pub duplicated: u64,
    /// Frames reordered.
    pub reordered: u64,
    /// Frames split.
    pub split: u64,
    /// Stray bursts added.
    pub stray: u64,
}

/// The serial line's speed: 115200 baud, 8N1 (10 bits on the wire per byte).
pub const BAUD: u32 = 115_200;

/// One direction of a faulty serial line, paced at a baud rate.
pub struct FaultyLine {
    faults: LineFaults,
    /// Bytes per millisecond the line carries, if paced.
    bytes_per_ms: Option<f64>,
    credit: f64,
    last_pull: Option<u64>,
    rng: SmallRng,
    partial: Vec<u8>,
    held: Option<Vec<u8>>,
    queue: VecDeque<(u64, Vec<u8>)>,
    stats: LineStats,
}

impl FaultyLine {
    /// A line with `faults`, its randomness seeded with `seed`.
    pub fn new(faults: LineFaults, seed: u64) -> Self {
        Self {
            faults,
            bytes_per_ms: None,
            credit: 0.0,
            last_pull: None,
            rng: SmallRng::seed_from_u64(seed),
            partial: Vec::new(),
            held: None,
            queue: VecDeque::new(),
            stats: LineStats::default(),
        }
    }

    /// The same line carrying at most `baud` / 10 bytes per second.
    pub fn with_baud(mut self, baud: u32) -> Self {
        self.bytes_per_ms = Some(f64::from(baud) / 10.0 / 1000.0);
        self
    }

    /// What the line did so far.
    pub fn stats(&self) -> LineStats {
        self.stats
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.random_bool(p)
    }

    /// Puts bytes on the line at time `now`.
    pub fn push(&mut self, bytes: &[u8], now: u64) {
        if self.faults.is_clean() {
            if !bytes.is_empty() {
                self.queue.push_back((now, bytes.to_vec()));
            }
            return;
        }
        for &b in bytes {
            self.partial.push(b);
            if b == 0 {
                let frame = std::mem::take(&mut self.partial);
                self.frame(frame, now);
            }
        }
    }

    fn frame(&mut self, mut frame: Vec<u8>, now: u64) {
        self.stats.frames += 1;
        if self.chance(self.faults.drop) {
            self.stats.dropped += 1;
            return;
        }
        if self.chance(self.faults.corrupt) && frame.len() > 1 {
            self.stats.corrupted += 1;
            let flips = self.rng.random_range(1..=3);
            for _ in 0..flips {
                let i = self.rng.random_range(0..frame.len() - 1);
                frame[i] ^= 1 << self.rng.random_range(0..8);
            }
        }
        let (lo, hi) = self.faults.delay_ms;
        let at = now
            + if hi > lo {
                self.rng.random_range(lo..=hi)
            } else {
                lo
            };
        if self.chance(self.faults.stray) {
            self.stats.stray += 1;
            let n = self.rng.random_range(1..8);
            let junk: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
            self.queue.push_back((at, junk));
        }
        let copies = if self.chance(self.faults.dup) {
            self.stats.duplicated += 1;
            2
        } else {
            1
        };
        for _ in 0..copies {
            if self.held.is_none() && self.chance(self.faults.reorder) {
                self.stats.reordered += 1;
                self.held = Some(frame.clone());
                continue;
            }
            if self.chance(self.faults.split) && frame.len() > 2 {
                self.stats.split += 1;
                let cut = self.rng.random_range(1..frame.len());
                self.queue.push_back((at, frame[..cut].to_vec()));
                self.queue.push_back((at + 10, frame[cut..].to_vec()));
            } else {
                self.queue.push_back((at, frame.clone()));
            }
            // A held frame goes out right after the one that overtook it.
            if let Some(h) = self.held.take() {
                self.queue.push_back((at, h));
            }
        }
    }

    /// Takes the bytes due by time `now`, in order, as many as the baud
    /// rate lets through since the last pull.
    pub fn pull(&mut self, now: u64) -> Vec<u8> {
        let mut budget = usize::MAX;
        if let Some(rate) = self.bytes_per_ms {
            let elapsed = now.saturating_sub(self.last_pull.unwrap_or(now)) as f64;
            // An idle line stores no time: at most a fraction of a byte
            // carries over between pulls.
            self.credit = self.credit.clamp(0.0, 1.0) + elapsed * rate;
            budget = self.credit as usize;
        }
        self.last_pull = Some(now);
        let mut out = Vec::new();
        // Delays may differ per frame; a frame leaves when it is due and
        // every frame before it has left (a serial line keeps order).
        while out.len() < budget && self.queue.front().is_some_and(|(at, _)| *at <= now) {
            let room = budget - out.len();
            let Some((at, mut bytes)) = self.queue.pop_front() else {
                break;
            };
            if bytes.len() > room {
                let rest = bytes.split_off(room);
                self.queue.push_front((at, rest));
            }
            out.extend_from_slice(&bytes);
        }
        if self.bytes_per_ms.is_some() {
            self.credit -= out.len() as f64;
        }
        out
    }

    /// Bytes waiting on the line.
    pub fn backlog(&self) -> usize {
        self.queue.iter().map(|(_, b)| b.len()).sum::<usize>() + self.partial.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(n: u8) -> Vec<u8> {
        let mut v = Vec::new();
        for i in 1..=n {
            v.extend_from_slice(&[i, i, i, 0]);
        }
        v
    }

    fn split_frames(bytes: &[u8]) -> Vec<Vec<u8>> {
        bytes
            .split_inclusive(|&b| b == 0)
            .map(<[u8]>::to_vec)
            .collect()
    }

    #[test]
    fn clean_line_passes_bytes_through() {
        let mut l = FaultyLine::new(LineFaults::default(), 1);
        l.push(&[1, 2, 0, 3], 0);
        assert_eq!(l.pull(0), [1, 2, 0, 3]);
    }

    #[test]
    fn drop_all_loses_everything_and_dup_all_doubles() {
        let mut l = FaultyLine::new(
            LineFaults {
                drop: 1.0,
                ..Default::default()
            },
            1,
        );
        l.push(&frames(5), 0);
        assert!(l.pull(100).is_empty());
        assert_eq!(l.stats().dropped, 5);
        let mut l = FaultyLine::new(
            LineFaults {
                dup: 1.0,
                ..Default::default()
            },
            1,
        );
        l.push(&frames(3), 0);
        assert_eq!(split_frames(&l.pull(0)).len(), 6);
    }

    #[test]
    fn reorder_swaps_neighbours_and_delay_holds_back() {
        let mut l = FaultyLine::new(
            LineFaults {
                reorder: 1.0,
                ..Default::default()
            },
            1,
        );
        l.push(&frames(2), 0);
        let got = split_frames(&l.pull(0));
        assert_eq!(got, vec![vec![2, 2, 2, 0], vec![1, 1, 1, 0]]);
        let mut l = FaultyLine::new(
            LineFaults {
                delay_ms: (30, 30),
                ..Default::default()
            },
            1,
        );
        l.push(&frames(1), 0);
        assert!(l.pull(29).is_empty());
        assert_eq!(l.pull(30), [1, 1, 1, 0]);
    }

    #[test]
    fn corruption_changes_bytes_but_keeps_the_delimiter() {
        let mut l = FaultyLine::new(
            LineFaults {
                corrupt: 1.0,
                ..Default::default()
            },
            3,
        );
        let input = frames(20);
        l.push(&input, 0);
        let out = l.pull(0);
        assert_eq!(out.len(), input.len());
        assert_ne!(out, input);
        assert!(out.iter().filter(|&&b| b == 0).count() >= 20);
    }

    #[test]
    fn the_baud_rate_limits_the_bytes_per_millisecond() {
        let mut l = FaultyLine::new(LineFaults::default(), 1).with_baud(115_200);
        l.push(&[7u8; 1000], 0);
        assert!(l.pull(0).is_empty());
        let mut got = 0;
        for t in 1..=100 {
            got += l.pull(t * 10).len();
            // 11.52 bytes per millisecond.
            assert!(got as f64 <= 11.52 * (t * 10) as f64 + 1.0);
        }
        assert_eq!(got, 1000);
        assert_eq!(l.backlog(), 0);
    }

    #[test]
    fn split_frames_arrive_in_two_reads() {
        let mut l = FaultyLine::new(
            LineFaults {
                split: 1.0,
                ..Default::default()
            },
            5,
        );
        l.push(&[1, 2, 3, 4, 5, 0], 0);
        let first = l.pull(0);
        assert!(!first.is_empty() && first.len() < 6);
        let mut all = first;
        all.extend(l.pull(10));
        assert_eq!(all, [1, 2, 3, 4, 5, 0]);
    }
}
