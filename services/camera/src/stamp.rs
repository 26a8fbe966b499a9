//! Stamping frames with the board's clock (sans-IO).
//!
//! The detector's sightings are weighed against the pose of the moment a
//! frame was taken, and the poses are of sensor reports: the board's boot
//! (`epoch`) and its clock (`device_time_ms`). The camera has no such
//! clock, so a frame carries the time of the newest report the service
//! had received when it took the frame. Before the first report (the
//! board not connected yet), or when none came for [`MAX_STAMP_AGE`] (the
//! board sends one at least every 500 ms, standing or moving), a frame
//! has no time it could honestly carry: it is dropped, and counted.

use std::time::{Duration, Instant};

use tankerino_ipc_types::{frame_format, FrameHeader, ReportTime, SensorReport};

/// The oldest report a frame is stamped with, by this host's clock: four
/// of the board's report periods when it stands still.
pub const MAX_STAMP_AGE: Duration = Duration::from_secs(2);

/// Keeps the newest sensor report's time and numbers the frames it
/// stamps.
#[derive(Clone, Debug, Default)]
pub struct Stamper {
    /// The newest report's time, and when it came (host clock).
    latest: Option<(ReportTime, Instant)>,
    /// The number of the next stamped frame.
    next_seq: u64,
    /// Frames dropped for want of a (fresh) report.
    dropped: u64,
}

impl Stamper {
    /// A stamper that has seen no report.
    pub fn new() -> Self {
        Self::default()
    }

    /// The report `r` came at `now`.
    pub fn report(&mut self, r: &SensorReport, now: Instant) {
        self.latest = Some((ReportTime::of_report(r), now));
    }

    /// The header of a frame of `width` x `height` RGB24 pixels taken at
    /// `now`: the newest report's time and the next number. `None`, and
    /// the frame counted as dropped, without a report or with one older
    /// than [`MAX_STAMP_AGE`].
    pub fn stamp(&mut self, width: u32, height: u32, now: Instant) -> Option<FrameHeader> {
        let fresh = self
            .latest
            .filter(|(_, at)| now.saturating_duration_since(*at) <= MAX_STAMP_AGE);
        let Some((time, _)) = fresh else {
            self.dropped += 1;
            return None;
        };
        let seq = self.next_seq;
        self.next_seq += 1;
        Some(FrameHeader {
            seq,
            device_time_ms: time.device_time_ms,
            epoch: time.epoch,
            width,
            height,
            format: frame_format::RGB24,
        })
    }

    /// Frames stamped so far.
    pub fn stamped(&self) -> u64 {
        self.next_seq
    }

    /// Frames dropped so far: no report yet, or none for
    /// [`MAX_STAMP_AGE`].
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Whether any report has come.
    pub fn has_report(&self) -> bool {
        self.latest.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(epoch: u32, device_time_ms: u64) -> SensorReport {
        SensorReport {
            epoch,
            device_time_ms,
            ..SensorReport::default()
        }
    }

    #[test]
    fn frames_before_the_first_report_are_dropped_and_counted() {
        let t0 = Instant::now();
        let mut s = Stamper::new();
        assert!(!s.has_report());
        assert_eq!(s.stamp(320, 240, t0), None);
        assert_eq!(s.stamp(320, 240, t0), None);
        assert_eq!((s.stamped(), s.dropped()), (0, 2));
        s.report(&report(3, 1_000), t0);
        let h = s.stamp(320, 240, t0).unwrap();
        assert_eq!(
            h,
            FrameHeader {
                seq: 0,
                device_time_ms: 1_000,
                epoch: 3,
                width: 320,
                height: 240,
                format: frame_format::RGB24,
            }
        );
        assert_eq!((s.stamped(), s.dropped()), (1, 2));
    }

    #[test]
    fn each_frame_carries_the_newest_report_and_the_next_number() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut s = Stamper::new();
        s.report(&report(1, 100), t0);
        s.report(&report(1, 150), t0 + ms(50));
        let a = s.stamp(320, 240, t0 + ms(60)).unwrap();
        assert_eq!((a.seq, a.epoch, a.device_time_ms), (0, 1, 150));
        let b = s.stamp(320, 240, t0 + ms(70)).unwrap();
        assert_eq!(
            (b.seq, b.device_time_ms),
            (1, 150),
            "no new report: the same time"
        );
        // The board reset: its new boot's clock starts again.
        s.report(&report(2, 20), t0 + ms(80));
        let c = s.stamp(320, 240, t0 + ms(90)).unwrap();
        assert_eq!((c.seq, c.epoch, c.device_time_ms), (2, 2, 20));
    }

    #[test]
    fn a_report_older_than_the_limit_stamps_nothing() {
        let t0 = Instant::now();
        let mut s = Stamper::new();
        s.report(&report(1, 100), t0);
        assert!(s.stamp(320, 240, t0 + MAX_STAMP_AGE).is_some());
        assert_eq!(
            s.stamp(320, 240, t0 + MAX_STAMP_AGE + Duration::from_millis(1)),
            None
        );
        assert_eq!((s.stamped(), s.dropped()), (1, 1));
        // A report again: frames are stamped again, numbered on.
        s.report(&report(1, 3_000), t0 + Duration::from_secs(3));
        let h = s.stamp(320, 240, t0 + Duration::from_secs(3)).unwrap();
        assert_eq!((h.seq, h.device_time_ms), (1, 3_000));
    }
}
