//! The localizer's process shell: builds the estimator the mission names
//! (`mcl` on the mission's map, or `odometry`), feeds it every sensor
//! report, publishes each estimate, persists the estimate with the tick
//! counts it belongs to (and the learned magnetometer calibration), and
//! keeps statistics of the update time in `state/localizer-timing.json`.
//!
//! A restarted localizer starts from the latest estimate ([`LATEST_FILE`],
//! rewritten after every batch of reports that moved it), so the motion it bridges with
//! the cumulative tick counts is a report or two, not the 250 ms since the
//! last periodic save: bridging a turn and a step as one motion would put
//! the pose off for good with odometry alone.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use tankerino_config::{write_atomic, MissionConfig};
use tankerino_ipc_types::channel::{Receiver, Sender, SliceReceiver};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Guard, OneShot, Readable, Waits};
use tankerino_ipc_types::{frame_format, FrameHeader, LawnEdges, Pose, SensorReport};

use crate::compass::CompassCalibration;
use crate::estimator::{Localizer, LocalizerError, Measurement};
use crate::field::DistanceField;
use crate::lawn::{edges_message, sightings, LawnField, LawnModel};
use crate::odometry::Estimate;
use tankerino_model::sensors::LIDAR_MAX_M;
use tankerino_model::stats::{Histogram, TimingSummary};

/// How long after a change the estimate is persisted, wall time.
const PERSIST_EVERY: Duration = Duration::from_millis(250);
/// File of the persisted estimate in the data directory.
pub const STATE_FILE: &str = "localizer.json";
/// File of the latest estimate in the data directory, rewritten in place.
pub const LATEST_FILE: &str = "localizer-latest.json";
/// Size of the record in [`LATEST_FILE`], bytes (an estimate's JSON is
/// about 300, padded with spaces).
const LATEST_LEN: usize = 1024;
/// File of the update-time statistics in the data directory.
pub const TIMING_FILE: &str = "localizer-timing.json";
/// How often the timing statistics are written, wall time.
const TIMING_EVERY: Duration = Duration::from_secs(5);
/// Samples per cell edge of the distance field.
const FIELD_SUBDIVISION: usize = 4;
/// Most reports taken per pass of the loop.
const MAX_BATCH: usize = 64;
/// Of the reports taken at once, this many of the newest are weighed by
/// their readings; older ones only move the particles.
const WEIGH_NEWEST: usize = 3;

/// What the localizer persists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Saved {
    /// The estimate and the ticks it belongs to.
    pub estimate: Estimate,
    /// The learned magnetometer calibration (the particle filter's).
    #[serde(default)]
    pub compass: Option<CompassCalibration>,
}

/// The update-time statistics, as saved.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The estimator's name.
    pub localizer: String,
    /// Wall-clock time of each update (includes waiting for a core).
    pub wall: TimingSummary,
    /// CPU time of each update.
    pub cpu: TimingSummary,
    /// Reports applied for their motion only, because the localizer had
    /// fallen behind.
    #[serde(default)]
    pub motion_only: u64,
    /// On a robot with a camera: its frames read, refused and weighed.
    #[serde(default)]
    pub camera: Option<CameraCounts>,
    /// With a receiver fitted: its sentences read, refused and weighed.
    #[serde(default)]
    pub gnss: Option<GnssCounts>,
}

/// What the localizer did with the camera's frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraCounts {
    /// Frames read off the camera's topic (the newest of those waiting).
    pub frames: u64,
    /// Frames refused: of another size or format than the camera's.
    pub refused: u64,
    /// Frames whose lawn sightings the filter weighed.
    pub weighed: u64,
}

/// CPU time this thread has used: an update's cost without the time the
/// thread waited for a core (the machine is shared).
#[allow(unsafe_code)]
pub fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to fill.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &raw mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(
        ts.tv_sec.max(0) as u64,
        ts.tv_nsec.clamp(0, 999_999_999) as u32,
    )
}

/// The latest estimate, rewritten in place with one positioned write of
/// [`LATEST_LEN`] bytes after every batch of reports that moved it. A kill cannot tear a
/// write, so the file always holds a whole estimate; it is not synced (the
/// periodic save in [`STATE_FILE`] is what survives a power loss).
struct Latest(std::fs::File);

impl Latest {
    fn open(path: &std::path::Path) -> anyhow::Result<Self> {
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map(Self)
            .with_context(|| format!("opening {}", path.display()))
    }

    fn write(&self, e: &Estimate) -> anyhow::Result<()> {
        use std::os::unix::fs::FileExt;
        let mut buf = serde_json::to_vec(e).expect("an estimate serialises");
        if buf.len() > LATEST_LEN {
            return Ok(()); // cannot happen: a few hundred bytes
        }
        buf.resize(LATEST_LEN, b' ');
        self.0
            .write_all_at(&buf, 0)
            .context("writing the latest estimate")
    }
}

/// The estimate in [`LATEST_FILE`], if there is a whole one.
fn read_latest(cfg: &MissionConfig) -> Option<Estimate> {
    let bytes = std::fs::read(cfg.state_file(LATEST_FILE)).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// What to start from: the latest estimate and the persisted state, else
/// the mission's start pose.
pub fn initial_state(cfg: &MissionConfig) -> anyhow::Result<Saved> {
    let mut saved = saved_state(cfg)?;
    if let Some(latest) = read_latest(cfg) {
        if let Some(s) = saved.as_mut() {
            s.estimate = latest;
        } else {
            saved = Some(Saved {
                estimate: latest,
                compass: None,
            });
        }
    }
    if let Some(s) = saved {
        return Ok(s);
    }
    let map = cfg
        .load_map()
        .with_context(|| format!("loading map {}", cfg.map))?;
    let (x, y, theta) = cfg.start_pose(&map)?;
    Ok(Saved {
        estimate: Estimate::at(x, y, theta),
        compass: None,
    })
}

/// The periodically persisted state, if there is a readable one.
fn saved_state(cfg: &MissionConfig) -> anyhow::Result<Option<Saved>> {
    let path = cfg.state_file(STATE_FILE);
    match std::fs::read(&path) {
        Ok(bytes) => {
            if let Ok(s) = serde_json::from_slice::<Saved>(&bytes) {
                return Ok(Some(s));
            }
            match serde_json::from_slice::<Estimate>(&bytes) {
                Ok(estimate) => {
                    return Ok(Some(Saved {
                        estimate,
                        compass: None,
                    }))
                }
                Err(e) => {
                    tracing::warn!(file = %path.display(), "ignoring unreadable saved pose: {e}");
                }
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    }
    Ok(None)
}

/// The estimator the mission names, starting from `saved`. A map too
/// large for a distance field leaves the particle filter without one: the
/// localizer then falls back to odometry, and says so.
pub fn estimator(cfg: &MissionConfig, saved: &Saved) -> anyhow::Result<Localizer> {
    let field = || match cfg.load_map() {
        Ok(map) => match DistanceField::new(&map, FIELD_SUBDIVISION, LIDAR_MAX_M + 0.2) {
            Ok(f) => Some(Arc::new(f)),
            Err(e) => {
                tracing::error!("cannot localize on the map: {e}");
                None
            }
        },
        Err(e) => {
            tracing::error!("cannot load the map: {e}");
            None
        }
    };
    let seed = cfg.seed ^ 0x6c6f_6361_6c69_7a65;
    let mut loc = match Localizer::by_name(&cfg.localizer, saved.estimate, field, seed) {
        Ok(l) => l,
        Err(LocalizerError::NoField) => {
            tracing::error!("falling back to odometry");
            Localizer::by_name("odometry", saved.estimate, || None, seed)?
        }
        Err(e) => return Err(e.into()),
    };
    if let Some(c) = saved.compass.clone() {
        match &mut loc {
            Localizer::Mcl(f) => f.set_compass(c),
            Localizer::Odometry(o) => o.set_compass(c),
        }
    }
    if cfg.camera {
        if let Some(field) = lawn_field(cfg)? {
            loc.set_lawn(field, LawnModel::default());
        }
    }
    Ok(loc)
}

/// The zones' lawn as a signed distance field, for the camera's sightings;
/// `None` on a raster map, which has no zones.
fn lawn_field(cfg: &MissionConfig) -> anyhow::Result<Option<LawnField>> {
    let Some(garden) = cfg.load_garden()? else {
        tracing::warn!("the camera's lawn edges need an owner's garden: not weighed");
        return Ok(None);
    };
    let field = crate::lawn::lawn_field(&garden).with_context(|| cfg.map.clone())?;
    Ok(Some(field))
}

/// How long the localizer waits at its start for a fitted receiver's
/// serial device to appear (the simulator makes its pseudo-terminal at
/// its own start), wall time; then it localizes without.
const GNSS_OPEN_WAIT: Duration = Duration::from_secs(5);
/// The receiver's line speed (a u-blox's default for NMEA).
const GNSS_BAUD: u32 = 38_400;

/// A fitted RTK receiver: its serial port, read as bytes come, its NMEA
/// decoded by `tankerino-gnss` and every fix weighed by the filter.
struct Gnss {
    port: serialport::TTYPort,
    reader: tankerino_gnss::NmeaReader,
    buf: [u8; 512],
    /// Fixes weighed.
    weighed: u64,
}

impl Gnss {
    /// The receiver of `g`, its device opened once it is there (at most
    /// [`GNSS_OPEN_WAIT`], beating meanwhile); `None`, said in the log,
    /// when it does not come or the datum is not one.
    fn open(
        g: &tankerino_config::GnssConfig,
        beats: &mut Heartbeats,
    ) -> anyhow::Result<Option<Self>> {
        let Some(datum) = tankerino_gnss::Datum::new(g.datum_lat_deg, g.datum_lon_deg) else {
            tracing::error!(
                lat = g.datum_lat_deg,
                lon = g.datum_lon_deg,
                "the receiver's datum is not a place: no GNSS"
            );
            return Ok(None);
        };
        let waits = waitset()?;
        let _retry = waits.attach_interval(Duration::from_millis(100))?;
        let deadline = Instant::now() + GNSS_OPEN_WAIT;
        loop {
            match serialport::new(g.device.to_string_lossy(), GNSS_BAUD)
                .timeout(Duration::from_millis(1))
                .open_native()
            {
                Ok(port) => {
                    tracing::info!(device = %g.device.display(), "RTK receiver open");
                    return Ok(Some(Self {
                        port,
                        reader: tankerino_gnss::NmeaReader::new(datum),
                        buf: [0; 512],
                        weighed: 0,
                    }));
                }
                Err(e) if Instant::now() >= deadline => {
                    tracing::error!(device = %g.device.display(), "no RTK receiver: {e}");
                    return Ok(None);
                }
                Err(_) => {}
            }
            beats.beat()?;
            if !wait(&waits, None, |_| {})? {
                return Ok(None);
            }
        }
    }

    /// Reads what the receiver sent and weighs every fix in it. A line
    /// that is gone (the receiver unplugged, the simulator's terminal
    /// closed) is an error: the localizer ends, and its restart opens the
    /// receiver anew.
    fn take_bytes(&mut self, loc: &mut Localizer) -> anyhow::Result<()> {
        use std::io::Read;
        loop {
            match self.port.read(&mut self.buf) {
                Ok(0) => return Ok(()),
                Ok(n) => {
                    for r in self.reader.push(&self.buf[..n]) {
                        if let tankerino_gnss::Reading::Fix(f) = r {
                            loc.update_position(f.east_m, f.north_m, f.sigma_m);
                            self.weighed += 1;
                        }
                    }
                    if n < self.buf.len() {
                        return Ok(());
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
                    ) =>
                {
                    return Ok(())
                }
                Err(e) => return Err(e).context("reading the RTK receiver"),
            }
        }
    }

    /// What it counted.
    fn counts(&self) -> GnssCounts {
        let s = self.reader.stats();
        GnssCounts {
            fixes: s.fixes,
            weighed: self.weighed,
            no_fix: s.no_fix,
            bad_checksum: s.bad_checksum,
            malformed: s.malformed,
            not_ascii: s.not_ascii,
            too_long: s.too_long,
        }
    }
}

/// What the localizer did with a fitted receiver's sentences.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GnssCounts {
    /// Positions read.
    pub fixes: u64,
    /// Positions the filter weighed.
    pub weighed: u64,
    /// Sentences that said the receiver has no position.
    pub no_fix: u64,
    /// Lines refused: their checksum did not match.
    pub bad_checksum: u64,
    /// Lines refused: not a sentence, or a field out of range.
    pub malformed: u64,
    /// Lines refused: not ASCII.
    pub not_ascii: u64,
    /// Lines refused: longer than a sentence can be.
    pub too_long: u64,
}

/// The lawn-edge detector of a robot with a camera: frames in, their
/// lawn edges published, and the newest frame's sightings held until the
/// estimate has reached the moment the frame was taken.
struct Vision {
    detector: tankerino_vision::EdgeDetector,
    edges_pub: Sender<LawnEdges>,
    /// The newest frame's reading, not weighed yet.
    pending: Option<LawnEdges>,
    /// Frames read, frames refused (of another size or format).
    frames: u64,
    refused: u64,
    /// Frames whose sightings were weighed.
    weighed: u64,
}

impl Vision {
    /// The detector for the camera's frames, publishing on `ports`.
    fn open(ports: &Ports) -> anyhow::Result<Self> {
        let model = tankerino_vision::CameraModel::PI_CAMERA;
        Ok(Self {
            detector: tankerino_vision::EdgeDetector::new(
                model,
                tankerino_vision::DetectorParams::default(),
            )
            .context("the lawn-edge detector")?,
            edges_pub: ports.lawn_edges()?.sender()?,
            pending: None,
            frames: 0,
            refused: 0,
            weighed: 0,
        })
    }

    /// Reads the frames that came (the newest one only, when several
    /// wait: the older are stale), publishes what the detector found in
    /// it, and holds it to be weighed.
    fn take_frames(&mut self, frames: &SliceReceiver<u8, FrameHeader>) -> anyhow::Result<()> {
        frames.clear_wakeups();
        let mut newest = None;
        while let Some(sample) = frames.receive().context("receiving camera frames")? {
            newest = Some(sample);
        }
        let Some(sample) = newest else {
            return Ok(());
        };
        self.frames += 1;
        let h = *sample.user_header();
        if h.format != frame_format::RGB24 {
            self.refused += 1;
            tracing::warn!(
                format = h.format,
                "camera frame of an unknown format refused"
            );
            return Ok(());
        }
        let seen = match self.detector.detect(sample.payload()) {
            Ok(seen) => seen,
            Err(e) => {
                self.refused += 1;
                tracing::warn!(
                    width = h.width,
                    height = h.height,
                    "camera frame refused: {e}"
                );
                return Ok(());
            }
        };
        let msg = edges_message(&seen, h.seq, h.epoch, h.device_time_ms);
        self.edges_pub.send_copy(msg)?;
        self.pending = Some(msg);
        Ok(())
    }

    /// Weighs the held frame's sightings once the estimate is of its
    /// moment (the same board epoch, a report at or after the frame);
    /// a frame of another epoch is dropped.
    fn weigh_due(&mut self, loc: &mut Localizer) -> bool {
        let Some(msg) = self.pending else {
            return false;
        };
        let e = loc.estimate();
        if e.epoch != msg.epoch {
            self.pending = None;
            return false;
        }
        if e.device_time_ms < msg.device_time_ms {
            return false;
        }
        self.pending = None;
        loc.update_lawn(&sightings(&msg));
        self.weighed += 1;
        true
    }
}

/// Whether a restart from `a` and from `b` starts the same: all but the
/// time of the last report is equal. A robot standing still changes
/// nothing worth a write.
fn same_start(a: &Saved, b: &Saved) -> bool {
    let start = |s: &Saved| Saved {
        estimate: Estimate {
            device_time_ms: 0,
            ..s.estimate
        },
        compass: s.compass.clone(),
    };
    start(a) == start(b)
}

fn saved_of(loc: &Localizer) -> Saved {
    Saved {
        estimate: *loc.estimate(),
        compass: match loc {
            Localizer::Mcl(f) => Some(f.compass().clone()),
            Localizer::Odometry(o) => Some(o.compass().clone()),
        },
    }
}

/// Runs the localizer until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let saved = initial_state(cfg)?;
    let loc = estimator(cfg, &saved)?;
    let initial = saved.estimate;
    tracing::info!(
        localizer = loc.name(),
        x = initial.x,
        y = initial.y,
        theta = initial.theta,
        epoch = initial.epoch,
        "starting from pose"
    );
    let iox = cfg.iox_config()?;
    let node = create_node("localizer", &iox)?;
    let ports = Ports::new(&node);
    let reports = ports.sensor_reports()?.receiver()?;
    // A robot with a camera: its frames too (on a garden, for the mcl).
    let weighs_lawn = matches!(&loc, Localizer::Mcl(_)) && cfg.camera && cfg.is_garden();
    let frames = if weighs_lawn {
        Some(ports.camera_frames()?.receiver()?)
    } else {
        None
    };
    let mut shell = Shell::open(cfg, &ports, loc, saved)?;
    if frames.is_some() {
        shell.vision = Some(Vision::open(&ports)?);
    }
    // A fitted receiver (the particle filter weighs its fixes).
    if let (Some(g), Localizer::Mcl(_)) = (&cfg.gnss, &shell.loc) {
        shell.gnss = Gnss::open(g, &mut shell.beats)?;
    }
    let receiver = shell
        .gnss
        .as_ref()
        .map(|g| Readable::of(&g.port))
        .transpose()?;
    // The loop sleeps until reports, frames or the receiver's bytes come
    // or a timer is due.
    let waits = waitset()?;
    let wakeups = Wakeups::attach(&waits, &reports, frames.as_ref(), receiver.as_ref())?;
    shell.beats.beat()?;
    // Reports may be waiting already: take them before the first sleep.
    let mut more = true;
    loop {
        let Some(due) = wakeups.wait(shell.timeout(more))? else {
            break;
        };
        if let (Some(v), Some(f)) = (shell.vision.as_mut(), frames.as_ref()) {
            v.take_frames(f)?;
        }
        if let Some(g) = shell.gnss.as_mut() {
            g.take_bytes(&mut shell.loc)?;
        }
        more = shell.take_reports(&reports)?;
        shell.update_and_publish()?;
        shell.keep_latest()?;
        shell.save_due()?;
        if due.timing {
            shell.save_timing()?;
        }
        if due.beat {
            shell.beats.beat()?;
        }
    }
    shell.shutdown()
}

/// What the localizer's loop sleeps on: the sensor reports and its
/// interval timers, attached to one WaitSet.
struct Wakeups<'w, 'a> {
    waits: &'w Waits,
    _reports: Guard<'w, 'a>,
    _frames: Option<Guard<'w, 'a>>,
    _receiver: Option<Guard<'w, 'a>>,
    beat: Guard<'w, 'static>,
    timing: Guard<'w, 'static>,
}

/// The timers of the localizer's loop that fired in one wake-up.
struct Due {
    beat: bool,
    timing: bool,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    /// Attaches the reports, the camera's frames if there is a camera, and
    /// the timers to `waits`.
    fn attach(
        waits: &'w Waits,
        reports: &'a Receiver<SensorReport>,
        frames: Option<&'a SliceReceiver<u8, FrameHeader>>,
        receiver: Option<&'a Readable>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            waits,
            _reports: waits.attach_notification(reports)?,
            _frames: frames.map(|f| waits.attach_notification(f)).transpose()?,
            _receiver: receiver.map(|r| waits.attach_notification(r)).transpose()?,
            beat: waits.attach_interval(HEARTBEAT_PERIOD)?,
            timing: waits.attach_interval(TIMING_EVERY)?,
        })
    }

    /// Sleeps until reports come or a timer fires, at most `timeout`, and
    /// says which timers fired; `None` when SIGTERM or SIGINT came.
    fn wait(&self, timeout: Option<Duration>) -> anyhow::Result<Option<Due>> {
        let (mut beat, mut timing) = (false, false);
        let go_on = wait(self.waits, timeout, |id| {
            beat |= id.has_event_from(&self.beat);
            timing |= id.has_event_from(&self.timing);
        })?;
        Ok(go_on.then_some(Due { beat, timing }))
    }
}

/// The localizer's state between wake-ups, its files and the ports it
/// sends on.
struct Shell {
    loc: Localizer,
    pose_pub: Sender<Pose>,
    beats: Heartbeats,
    state_path: PathBuf,
    latest: Latest,
    timing_path: PathBuf,
    /// Wall-clock time of each weighed update.
    wall: Histogram,
    /// CPU time of each weighed update.
    cpu: Histogram,
    /// The number of the last pose published.
    seq: u32,
    // What the files hold: written again only when a restart from them
    // would start elsewhere. The periodic save is written once in any case.
    /// What [`LATEST_FILE`] holds.
    latest_held: Saved,
    /// What [`STATE_FILE`] holds; `None` until this localizer saved it.
    state_held: Option<Saved>,
    /// The periodic save, due [`PERSIST_EVERY`] after the estimate moved.
    persist: OneShot,
    /// The reports taken in this pass of the loop.
    batch: Vec<Measurement>,
    /// Reports applied for their motion only.
    skipped: u64,
    /// The lawn-edge detector, on a robot with a camera.
    vision: Option<Vision>,
    /// The RTK receiver, where one is fitted.
    gnss: Option<Gnss>,
}

impl Shell {
    /// Opens the ports the localizer sends on and the latest-estimate
    /// file, with the estimator `loc` that starts from `saved`.
    fn open(
        cfg: &MissionConfig,
        ports: &Ports,
        loc: Localizer,
        saved: Saved,
    ) -> anyhow::Result<Self> {
        let pose_pub = ports.pose()?.sender()?;
        let beats = Heartbeats::open(ports, "localizer")?;
        let state_path = cfg.state_file(STATE_FILE);
        let latest = Latest::open(&cfg.state_file(LATEST_FILE))?;
        Ok(Self {
            loc,
            pose_pub,
            beats,
            state_path,
            latest,
            timing_path: cfg.state_file(TIMING_FILE),
            wall: Histogram::default(),
            cpu: Histogram::default(),
            seq: 0,
            latest_held: saved,
            state_held: None,
            persist: OneShot::default(),
            batch: Vec::with_capacity(MAX_BATCH),
            skipped: 0,
            vision: None,
            gnss: None,
        })
    }

    /// How long the loop may sleep: not at all while more reports may be
    /// waiting (`more`), else until the periodic save is due.
    fn timeout(&self, more: bool) -> Option<Duration> {
        if more {
            Some(Duration::ZERO)
        } else {
            self.persist.timeout(Instant::now())
        }
    }

    /// Takes the reports that are waiting into the batch. Returns whether
    /// more may be waiting.
    fn take_reports(&mut self, reports: &Receiver<SensorReport>) -> anyhow::Result<bool> {
        reports.clear_wakeups();
        // Take what is waiting (at most a batch, so the heartbeat goes on
        // however fast reports come). When the localizer fell behind, the
        // older reports move the particles and only the newest are weighed.
        self.batch.clear();
        while self.batch.len() < MAX_BATCH {
            match reports.receive().context("receiving sensor reports")? {
                Some(r) => self.batch.push(Measurement::from(&*r)),
                None => break,
            }
        }
        Ok(self.batch.len() == MAX_BATCH)
    }

    /// Feeds the batch to the estimator (the newest [`WEIGH_NEWEST`]
    /// weighed by their readings and timed, the older ones for their motion
    /// only) and publishes the estimate after each report.
    fn update_and_publish(&mut self) -> anyhow::Result<()> {
        let weigh_from = self.batch.len().saturating_sub(WEIGH_NEWEST);
        for (i, m) in self.batch.iter().enumerate() {
            let (t0, c0) = (Instant::now(), thread_cpu_time());
            let flags = m.flags;
            let e = if i >= weigh_from {
                let e = self.loc.update(m);
                self.wall.record(t0.elapsed().as_micros() as u64);
                self.cpu
                    .record(thread_cpu_time().saturating_sub(c0).as_micros() as u64);
                e
            } else {
                self.skipped += 1;
                self.loc.update_motion(m)
            };
            // The camera's frame of this moment, once the estimate is there.
            let weighed = self
                .vision
                .as_mut()
                .is_some_and(|v| v.weigh_due(&mut self.loc));
            let e = if weighed { *self.loc.estimate() } else { e };
            self.seq = self.seq.wrapping_add(1);
            self.pose_pub.send_copy(Pose {
                x: e.x,
                y: e.y,
                theta: e.theta,
                covariance: e.covariance,
                ticks_left: e.ticks_left,
                ticks_right: e.ticks_right,
                epoch: e.epoch,
                device_time_ms: e.device_time_ms,
                seq: self.seq,
                flags,
            })?;
        }
        Ok(())
    }

    /// After a batch, rewrites the latest-estimate file when a restart
    /// from it would start elsewhere, and arms the periodic save when the
    /// saved state is behind it.
    fn keep_latest(&mut self) -> anyhow::Result<()> {
        if !self.batch.is_empty() {
            let now = saved_of(&self.loc);
            if !same_start(&now, &self.latest_held) {
                self.latest.write(&now.estimate)?;
                self.latest_held = now;
            }
            if !self
                .state_held
                .as_ref()
                .is_some_and(|held| same_start(&self.latest_held, held))
            {
                self.persist.arm(Instant::now(), PERSIST_EVERY);
            }
        }
        Ok(())
    }

    /// Writes the periodic save when it is due.
    fn save_due(&mut self) -> anyhow::Result<()> {
        if self.persist.fire(Instant::now()) {
            self.state_held = Some(saved_of(&self.loc));
            self.save()?;
        }
        Ok(())
    }

    /// Writes the estimate and the calibration to [`STATE_FILE`].
    fn save(&self) -> anyhow::Result<()> {
        let bytes = serde_json::to_vec(&saved_of(&self.loc)).expect("the state serialises");
        write_atomic(&self.state_path, &bytes)
            .with_context(|| format!("saving {}", self.state_path.display()))
    }

    /// Writes the update-time statistics to [`TIMING_FILE`].
    fn save_timing(&self) -> anyhow::Result<()> {
        let t = Timing {
            localizer: self.loc.name().to_string(),
            wall: self.wall.summary(),
            cpu: self.cpu.summary(),
            motion_only: self.skipped,
            camera: self.vision.as_ref().map(|v| CameraCounts {
                frames: v.frames,
                refused: v.refused,
                weighed: v.weighed,
            }),
            gnss: self.gnss.as_ref().map(Gnss::counts),
        };
        let bytes = serde_json::to_vec_pretty(&t).expect("timing serialises");
        write_atomic(&self.timing_path, &bytes)
            .with_context(|| format!("saving {}", self.timing_path.display()))
    }

    /// Saves the state and the statistics a last time.
    fn shutdown(self) -> anyhow::Result<()> {
        self.save()?;
        self.save_timing()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restart_starts_from_the_latest_estimate_over_the_periodic_save() {
        let dir = std::env::temp_dir().join(format!("tk-loc-latest-{}", std::process::id()));
        let cfg = MissionConfig {
            instance: None,
            data_dir: dir.clone(),
            map: tankerino_config::BUILTIN_MAP.into(),
            planner: "grid".into(),
            localizer: "odometry".into(),
            speed: 1.0,
            seed: 1,
            noise: tankerino_config::NoiseLevel::Ideal,
            faults: String::new(),
            cut_width_m: tankerino_config::CUT_WIDTH_M,
            listen: "127.0.0.1:0".into(),
            serial_device: dir.join("robot.tty"),
            autostart: true,
            mode: "simulation".into(),
            safety_guard: false,
            camera: false,
            camera_device: None,
            gnss: None,
            zones: Vec::new(),
            fixed_link_timing: false,
            one_move_at_a_time: false,
            mqtt: None,
            day: None,
            epoch_unix_ms: None,
        };
        std::fs::create_dir_all(cfg.state_dir()).unwrap();
        let compass = CompassCalibration::default();
        let old = Saved {
            estimate: Estimate::at(1.0, 1.0, 0.0),
            compass: Some(compass.clone()),
        };
        std::fs::write(
            cfg.state_file(STATE_FILE),
            serde_json::to_vec(&old).unwrap(),
        )
        .unwrap();
        assert_eq!(initial_state(&cfg).unwrap(), old);
        let latest = Latest::open(&cfg.state_file(LATEST_FILE)).unwrap();
        let mut far = Estimate::at(2.0, 3.0, 1.5);
        far.ticks_left = 123_456;
        latest.write(&far).unwrap();
        latest.write(&Estimate::at(2.5, 3.0, 1.5)).unwrap();
        let s = initial_state(&cfg).unwrap();
        assert_eq!(
            s.estimate,
            Estimate::at(2.5, 3.0, 1.5),
            "the last write, whole"
        );
        assert_eq!(s.compass, Some(compass), "the calibration from the save");
        // A record that does not parse is ignored.
        std::fs::write(cfg.state_file(LATEST_FILE), b"{\"x\": 1").unwrap();
        assert_eq!(initial_state(&cfg).unwrap(), old);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn saved_state_reads_both_formats() {
        let e = Estimate::at(1.0, 2.0, 0.5);
        let s = Saved {
            estimate: e,
            compass: Some(CompassCalibration::default()),
        };
        let back: Saved = serde_json::from_slice(&serde_json::to_vec(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        // An older file holds the bare estimate.
        let old = serde_json::to_vec(&e).unwrap();
        assert!(serde_json::from_slice::<Saved>(&old).is_err());
        assert_eq!(serde_json::from_slice::<Estimate>(&old).unwrap(), e);
        assert!(thread_cpu_time() > Duration::ZERO);
    }
}
