//! The camera service's process shell: its iceoryx2 node, the sensor
//! reports it stamps frames with, the V4L2 capture, and one WaitSet loop.
//!
//! The loop sleeps until a sensor report comes, the device has a filled
//! buffer (its descriptor is readable), or the heartbeat interval fires;
//! no loop polls. Each frame is converted straight into the loaned
//! sample's shared memory. Without a usable device the service does not
//! end: it says once why (the device's path and the reason; again only
//! when the reason changes), keeps beating, and tries the device again
//! every [`RETRY_EVERY`], so that a missing camera never makes the
//! supervisor count the service as failing and stop the robot. A camera
//! that fails while streaming (unplugged), or sends nothing for
//! [`STALL`], is closed and tried again the same way, the first time
//! after [`RETRY_EVERY`] (a camera that opens and fails at once never
//! spins the loop).

use std::io;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use tankerino_config::MissionConfig;
use tankerino_ipc_types::channel::{Receiver, SliceSender};
use tankerino_ipc_types::open::{create_node, Heartbeats, IpcError, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Readable};
use tankerino_ipc_types::{FrameHeader, SensorReport};

use crate::device::{Capture, DeviceError};
use crate::pixels::{Converter, OUT_HEIGHT, OUT_LEN, OUT_WIDTH};
use crate::stamp::Stamper;
use crate::{Counts, NODE_NAME};

/// The device opened when the mission names none.
pub const DEFAULT_DEVICE: &str = "/dev/video0";
/// How often a missing or unusable device is tried again.
pub const RETRY_EVERY: Duration = Duration::from_secs(3);
/// A streaming camera that sends no frame for this long is opened again.
pub const STALL: Duration = Duration::from_secs(10);
/// How often the counts are logged while they change.
const COUNTS_EVERY: Duration = Duration::from_secs(60);
/// Most frames taken in one wake-up (the driver holds two buffers).
const MAX_FRAMES_PER_WAKE: usize = 8;
/// Wake-ups in a row by the device with no frame to take after which it
/// counts as failed (a descriptor that stays ready without a buffer would
/// otherwise spin the loop).
const MAX_IDLE_WAKES: u32 = 100;
/// Most reports taken in one wake-up; the rest wake the loop again.
const MAX_REPORTS_PER_WAKE: usize = 256;

/// What the service says about its device (sans-IO), so that a camera
/// that stays missing, or one that opens and fails at once, says so once
/// and not every few seconds: a failure is news when its reason differs
/// from the last one's, an open when none was said since the camera last
/// gave frames; both start afresh once frames come.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OpenAttempts {
    last_reason: Option<String>,
    open_said: bool,
    failed: u64,
}

impl OpenAttempts {
    /// An attempt failed (or a stream ended) for `reason`; whether it is
    /// news.
    pub fn failed(&mut self, reason: &str) -> bool {
        self.failed += 1;
        if self.last_reason.as_deref() == Some(reason) {
            return false;
        }
        self.last_reason = Some(reason.to_string());
        true
    }

    /// The device opened: whether that is news, and how many attempts had
    /// failed since it last gave frames.
    pub fn opened(&mut self) -> (bool, u64) {
        let news = !self.open_said;
        self.open_said = true;
        (news, self.failed)
    }

    /// Frames came: what follows is news again.
    pub fn streaming(&mut self) {
        *self = Self::default();
    }
}

/// Runs the camera service until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let device = cfg
        .camera_device
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_DEVICE));
    let iox = cfg.iox_config()?;
    let node = create_node(NODE_NAME, &iox)?;
    let ports = Ports::new(&node);
    let reports = ports.sensor_reports()?.receiver()?;
    let mut shell = Shell::open(device, &ports)?;
    shell.beats.beat()?;
    tracing::info!(device = %shell.device.display(), "camera service starting");
    let mut at_once = true;
    while let Some(capture) = shell.wait_for_device(&reports, at_once)? {
        // A camera lost is tried again after a pause, not in a loop.
        at_once = false;
        if shell.stream(&reports, capture)? == Streamed::Stopped {
            break;
        }
    }
    tracing::info!(counts = %shell.counts(), "camera service stopping");
    Ok(())
}

/// How a streaming spell ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Streamed {
    /// SIGTERM or SIGINT.
    Stopped,
    /// The camera failed or went silent: open it again.
    Lost,
}

/// The service's state between wake-ups and the ports it sends on.
struct Shell {
    device: PathBuf,
    frames: SliceSender<u8, FrameHeader>,
    beats: Heartbeats,
    stamper: Stamper,
    published: u64,
    refused: u64,
    attempts: OpenAttempts,
    /// The counts last logged, and when.
    logged: Counts,
    last_log: Instant,
}

impl Shell {
    /// The shell of the camera at `device`, sending on `ports`.
    fn open(device: PathBuf, ports: &Ports) -> Result<Self, IpcError> {
        Ok(Self {
            device,
            frames: ports.camera_frames()?.sender(OUT_LEN)?,
            beats: Heartbeats::open(ports, NODE_NAME)?,
            stamper: Stamper::new(),
            published: 0,
            refused: 0,
            attempts: OpenAttempts::default(),
            logged: Counts::default(),
            last_log: Instant::now(),
        })
    }

    /// What it counted.
    fn counts(&self) -> Counts {
        Counts {
            published: self.published,
            dropped: self.stamper.dropped(),
            refused: self.refused,
        }
    }

    /// Logs the counts when they changed and [`COUNTS_EVERY`] has passed.
    fn log_counts_due(&mut self) {
        let now = self.counts();
        if now != self.logged && self.last_log.elapsed() >= COUNTS_EVERY {
            tracing::info!(counts = %now, "camera frames");
            self.logged = now;
            self.last_log = Instant::now();
        }
    }

    /// Takes the reports that came; the newest stamps the next frames.
    fn take_reports(&mut self, reports: &Receiver<SensorReport>) -> anyhow::Result<()> {
        reports.clear_wakeups();
        let now = Instant::now();
        let stamper = &mut self.stamper;
        reports.take_each(MAX_REPORTS_PER_WAKE, |r| stamper.report(&r, now))?;
        Ok(())
    }

    /// Tries the device (`at_once`, or first after [`RETRY_EVERY`]) and
    /// every [`RETRY_EVERY`] until it opens, beating and taking reports
    /// meanwhile; `None` when the process is asked to stop.
    fn wait_for_device(
        &mut self,
        reports: &Receiver<SensorReport>,
        at_once: bool,
    ) -> anyhow::Result<Option<Capture>> {
        let waits = waitset()?;
        let _reports = waits.attach_notification(reports)?;
        let beat = waits.attach_interval(HEARTBEAT_PERIOD)?;
        let retry = waits.attach_interval(RETRY_EVERY)?;
        let mut try_now = at_once;
        loop {
            if try_now {
                match Capture::open(&self.device) {
                    Ok(capture) => {
                        self.opened(&capture);
                        return Ok(Some(capture));
                    }
                    Err(e) => self.open_failed(&e),
                }
            }
            let (mut beat_due, mut retry_due) = (false, false);
            if !wait(&waits, None, |id| {
                beat_due |= id.has_event_from(&beat);
                retry_due |= id.has_event_from(&retry);
            })? {
                return Ok(None);
            }
            self.take_reports(reports)?;
            if beat_due {
                self.beats.beat()?;
            }
            try_now = retry_due;
        }
    }

    /// Says that the device opened, and in which format.
    fn opened(&mut self, capture: &Capture) {
        let (news, failed) = self.attempts.opened();
        let src = capture.converter().source();
        if !news {
            tracing::debug!(device = %capture.path().display(), "camera open again");
            return;
        }
        tracing::info!(
            device = %capture.path().display(),
            layout = ?src.layout,
            width = src.width,
            height = src.height,
            factor = capture.converter().factor(),
            failed_attempts = failed,
            "camera streaming"
        );
    }

    /// Says why the device cannot be used, once per reason.
    fn open_failed(&mut self, e: &DeviceError) {
        let reason = e.to_string();
        if self.attempts.failed(&reason) {
            tracing::error!(
                device = %self.device.display(),
                "{reason}; no camera frames, trying again every {} s",
                RETRY_EVERY.as_secs()
            );
        } else {
            tracing::debug!(device = %self.device.display(), "{reason}");
        }
    }

    /// Streams from `capture` until the process is asked to stop or the
    /// camera fails or goes silent.
    fn stream(
        &mut self,
        reports: &Receiver<SensorReport>,
        mut capture: Capture,
    ) -> anyhow::Result<Streamed> {
        let readable = Readable::of(&capture)?;
        let waits = waitset()?;
        let _reports = waits.attach_notification(reports)?;
        let device = waits.attach_notification(&readable)?;
        let beat = waits.attach_interval(HEARTBEAT_PERIOD)?;
        let mut last_frame = Instant::now();
        let mut idle_wakes = 0;
        loop {
            let (mut beat_due, mut device_due) = (false, false);
            if !wait(&waits, None, |id| {
                beat_due |= id.has_event_from(&beat);
                device_due |= id.has_event_from(&device);
            })? {
                return Ok(Streamed::Stopped);
            }
            // Reports first: a frame carries the newest one before it.
            self.take_reports(reports)?;
            match self.take_frames(&mut capture) {
                Ok(0) if device_due => {
                    idle_wakes += 1;
                    if idle_wakes >= MAX_IDLE_WAKES {
                        tracing::warn!(
                            device = %self.device.display(),
                            "the device keeps waking with no frame: opening the camera again"
                        );
                        return Ok(Streamed::Lost);
                    }
                }
                Ok(0) => {}
                Ok(_) => {
                    last_frame = Instant::now();
                    idle_wakes = 0;
                    self.attempts.streaming();
                }
                Err(e) => {
                    self.open_failed(&DeviceError::Negotiate {
                        path: self.device.clone(),
                        what: "capturing",
                        source: e,
                    });
                    return Ok(Streamed::Lost);
                }
            }
            if beat_due {
                self.beats.beat()?;
                if last_frame.elapsed() >= STALL {
                    tracing::warn!(
                        device = %self.device.display(),
                        "no frame for {} s: opening the camera again",
                        STALL.as_secs()
                    );
                    return Ok(Streamed::Lost);
                }
                self.log_counts_due();
            }
        }
    }

    /// Takes the frames the driver has filled and publishes each; how
    /// many it took. An error is the device's.
    fn take_frames(&mut self, capture: &mut Capture) -> io::Result<usize> {
        let converter = *capture.converter();
        let mut taken = 0;
        while taken < MAX_FRAMES_PER_WAKE {
            let Some(sent) =
                capture.next_frame(|data, corrupt| self.publish(&converter, data, corrupt))?
            else {
                break;
            };
            sent.map_err(io::Error::other)?;
            taken += 1;
        }
        Ok(taken)
    }

    /// Publishes one captured frame, converted into the loaned sample:
    /// refused when its buffer is short or marked corrupt, dropped (by
    /// the stamper) without a fresh report.
    fn publish(
        &mut self,
        converter: &Converter,
        data: &[u8],
        corrupt: bool,
    ) -> Result<(), IpcError> {
        let checked = if corrupt {
            Err("the driver marked the buffer corrupt".to_string())
        } else {
            converter.check(data.len()).map_err(|e| e.to_string())
        };
        if let Err(why) = checked {
            if self.refused == 0 {
                tracing::warn!(device = %self.device.display(), "camera frame refused: {why}");
            }
            self.refused += 1;
            return Ok(());
        }
        let Some(header) = self.stamper.stamp(OUT_WIDTH, OUT_HEIGHT, Instant::now()) else {
            if self.stamper.dropped() == 1 {
                tracing::info!("camera frames dropped until a fresh sensor report comes");
            }
            return Ok(());
        };
        let mut converted = Ok(());
        self.frames.send_with(header, OUT_LEN, |out| {
            converted = converter.convert(data, out);
        })?;
        match converted {
            Ok(()) => {
                self.published += 1;
                if self.published == 1 {
                    tracing::info!(seq = header.seq, "first camera frame published");
                }
            }
            // Checked above: only a converter that disagrees with itself.
            Err(e) => {
                self.refused += 1;
                tracing::warn!(device = %self.device.display(), "camera frame refused: {e}");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pixels::{Layout, SourceFormat};

    #[test]
    fn a_captured_frame_is_converted_into_the_sample_and_stamped_once_a_report_came() {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        let instance = format!("camunit{}", std::process::id());
        let iox = tankerino_ipc_types::config_for_instance(Some(&instance)).unwrap();
        {
            let node = create_node("camera-unit-test", &iox).unwrap();
            let ports = Ports::new(&node);
            let received = ports.camera_frames().unwrap().receiver().unwrap();
            let mut shell = Shell::open(PathBuf::from("/dev/video-test"), &ports).unwrap();
            // A white VGA frame in YUYV, as a webcam sends it.
            let vga = Converter::new(SourceFormat {
                layout: Layout::Yuyv,
                width: 640,
                height: 480,
                stride: 0,
            })
            .unwrap();
            let white = [235u8, 128, 235, 128].repeat(640 * 480 / 2);
            // No report yet: dropped.
            shell.publish(&vga, &white, false).unwrap();
            shell.stamper.report(
                &SensorReport {
                    epoch: 2,
                    device_time_ms: 1_234,
                    ..SensorReport::default()
                },
                Instant::now(),
            );
            // A truncated buffer, and one the driver marked corrupt: refused.
            shell.publish(&vga, &white[..1000], false).unwrap();
            shell.publish(&vga, &white, true).unwrap();
            shell.publish(&vga, &white, false).unwrap();
            assert_eq!(
                shell.counts(),
                Counts {
                    published: 1,
                    dropped: 1,
                    refused: 2
                }
            );
            let sample = received.receive().unwrap().expect("a frame was published");
            let h = *sample.user_header();
            assert_eq!(
                (
                    h.seq,
                    h.epoch,
                    h.device_time_ms,
                    h.width,
                    h.height,
                    h.format
                ),
                (
                    0,
                    2,
                    1_234,
                    320,
                    240,
                    tankerino_ipc_types::frame_format::RGB24
                )
            );
            assert_eq!(sample.payload().len(), OUT_LEN);
            assert!(sample.payload().iter().all(|&b| b == 255));
            assert!(received.receive().unwrap().is_none(), "one frame only");
        }
        // The instance's management segment, once its node is gone.
        let prefix = format!("iox2_tk_{instance}_");
        for e in std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
        {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }

    #[test]
    fn a_failure_is_news_once_per_reason_and_frames_start_afresh() {
        let mut a = OpenAttempts::default();
        assert!(a.failed("missing"));
        assert!(!a.failed("missing"));
        assert!(!a.failed("missing"));
        assert!(a.failed("permission denied"));
        assert!(a.failed("missing"), "the reason changed back");
        assert_eq!(a.opened(), (true, 5));
        // A camera that opens and fails at once, over and over: said once.
        assert!(a.failed("capturing: no such device"));
        assert_eq!(a.opened(), (false, 6));
        assert!(!a.failed("capturing: no such device"));
        // Frames came: the next loss and the next open are news.
        a.streaming();
        assert!(a.failed("capturing: no such device"));
        assert_eq!(a.opened(), (true, 1));
    }
}
