//! Serial-line fault injection (sans-IO), driven by `tankerino sim --faults SPEC`.
//!
//! A [`FaultyLine`] sits between the pty and the firmware core, one per
//! direction. Bytes go in as they were written; it cuts them into frames at
//! the zero delimiter and, per frame, may drop it, flip bits in it,
//! duplicate it, hold it back so a later frame overtakes it, delay it, or
//! let it out in pieces across several reads; between frames it may add
//! stray bytes. Time is a value (simulated milliseconds), the randomness is
//! seeded, so a run is repeatable.
//!
//! SPEC is a comma-separated list of `KEY=VALUE`; a key applies to both
//! directions, or to one with the prefix `to_robot.` or `to_host.`:
//! `drop=P`, `corrupt=P` (per frame: one to three bit flips), `dup=P`,
//! `reorder=P`, `delay_ms=A..B` (uniform extra delay per frame),
//! `split=P` (a frame is let out in two parts one control period apart),
//! `stray=P` (per frame: garbage bytes before it). `reset@T` (e.g.
//! `reset@30s`) resets the board at simulated time T; it may repeat.
//! T has its unit, `ms`, `s` or `m`; the delays of `delay_ms` are plain
//! numbers of milliseconds, the unit being in the key's name.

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

/// A parsed `--faults` spec.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultSpec {
    /// Faults on bytes from the host to the robot.
    pub to_robot: LineFaults,
    /// Faults on bytes from the robot to the host.
    pub to_host: LineFaults,
    /// Simulated times (ms) at which the board resets, ascending.
    pub resets_ms: Vec<u64>,
}

/// A point in time such as `30s`: the unit is required.
fn parse_time_ms(s: &str) -> Result<u64, String> {
    tankerino_config::parse_duration_ms(s).map_err(|e| format!("reset@{}: {e}", s.trim()))
}

/// One bound of `delay_ms=A..B`: a whole number of milliseconds.
fn parse_delay_ms(key: &str, value: &str, bound: &str) -> Result<u64, String> {
    bound.trim().parse().map_err(|_| {
        format!(
            "{key}={value}: `{}` is not a whole number of milliseconds (e.g. {key}=0..50)",
            bound.trim()
        )
    })
}

fn parse_p(key: &str, v: &str) -> Result<f64, String> {
    let p: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{key}={v}: not a probability"))?;
    if !(0.0..=1.0).contains(&p) {
        return Err(format!("{key}={v}: a probability is between 0 and 1"));
    }
    Ok(p)
}

impl FaultSpec {
    /// Parses SPEC; an empty spec injects nothing.
    pub fn parse(spec: &str) -> Result<FaultSpec, String> {
        let mut out = FaultSpec::default();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            if let Some(t) = item.strip_prefix("reset@") {
                out.resets_ms.push(parse_time_ms(t)?);
                continue;
            }
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| format!("`{item}`: expected KEY=VALUE or reset@TIME"))?;
            let (dirs, name): (&[bool], &str) = if let Some(k) = key.strip_prefix("to_robot.") {
                (&[true], k)
            } else if let Some(k) = key.strip_prefix("to_host.") {
                (&[false], k)
            } else {
                (&[true, false], key)
            };
            for &to_robot in dirs {
                let line = if to_robot {
                    &mut out.to_robot
                } else {
                    &mut out.to_host
                };
                match name {
                    "drop" => line.drop = parse_p(key, value)?,
                    "corrupt" => line.corrupt = parse_p(key, value)?,
                    "dup" => line.dup = parse_p(key, value)?,
                    "reorder" => line.reorder = parse_p(key, value)?,
                    "split" => line.split = parse_p(key, value)?,
                    "stray" => line.stray = parse_p(key, value)?,
                    "delay_ms" => {
                        let (a, b) = value.split_once("..").unwrap_or((value, value));
                        let (a, b) = (
                            parse_delay_ms(key, value, a)?,
                            parse_delay_ms(key, value, b)?,
                        );
                        if a > b || b > 60_000 {
                            return Err(format!(
                                "{key}={value}: expected A..B with A <= B <= 60000"
                            ));
                        }
                        line.delay_ms = (a, b);
                    }
                    other => return Err(format!("unknown fault `{other}`")),
                }
            }
        }
        out.resets_ms.sort_unstable();
        Ok(out)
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
    fn parses_specs_and_refuses_bad_ones() {
        let s = FaultSpec::parse(
            "drop=0.2,to_host.corrupt=0.05,dup=0.05,reorder=0.05,delay_ms=0..50,reset@30s",
        )
        .unwrap();
        assert_eq!(s.to_robot.drop, 0.2);
        assert_eq!(s.to_host.drop, 0.2);
        assert_eq!(s.to_host.corrupt, 0.05);
        assert_eq!(s.to_robot.corrupt, 0.0);
        assert_eq!(s.to_robot.delay_ms, (0, 50));
        assert_eq!(s.resets_ms, [30_000]);
        assert_eq!(FaultSpec::parse("").unwrap(), FaultSpec::default());
        assert!(FaultSpec::parse("drop=2").is_err());
        assert!(FaultSpec::parse("explode=0.1").is_err());
        assert!(FaultSpec::parse("delay_ms=50..10").is_err());
        assert!(FaultSpec::parse("drop").is_err());
        assert!(FaultSpec::parse("reset@soon").is_err());
    }

    #[test]
    fn reset_times_need_a_unit_and_delays_are_milliseconds() {
        assert_eq!(FaultSpec::parse("reset@1500ms").unwrap().resets_ms, [1500]);
        assert_eq!(FaultSpec::parse("reset@2m").unwrap().resets_ms, [120_000]);
        let e = FaultSpec::parse("reset@30").unwrap_err();
        assert!(e.contains("unit") && e.contains("30s"), "{e}");
        // The unit of delay_ms is in its name (CONTRACT.md: `delay_ms=0..50`).
        let s = FaultSpec::parse("delay_ms=0..50").unwrap();
        assert_eq!(
            (s.to_robot.delay_ms, s.to_host.delay_ms),
            ((0, 50), (0, 50))
        );
        assert_eq!(
            FaultSpec::parse("to_host.delay_ms=20")
                .unwrap()
                .to_host
                .delay_ms,
            (20, 20)
        );
        for other_unit in ["delay_ms=0..1s", "delay_ms=1m", "delay_ms=0..2.5"] {
            let e = FaultSpec::parse(other_unit).unwrap_err();
            assert!(e.contains("milliseconds"), "{other_unit}: {e}");
        }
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
