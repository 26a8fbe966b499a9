//! The mapper's process shell.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use tankerino_config::write_atomic;
use tankerino_config::MissionConfig;
use tankerino_ipc_types::channel::{Receiver, SliceSender};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Guard, OneShot, Waits};
use tankerino_ipc_types::{Pose, SensorReport, TileHeader, TILE_SIZE};
use tankerino_model::stats::{Histogram, TimingSummary};

use tankerino_model::sensors::rays;

use crate::grid::Layers;
use crate::persist;
pub use crate::persist::STATE_FILE;
/// The explored and visited percentages are recorded this often, mission time.
const PROGRESS_EVERY_MS: u64 = 10_000;
/// A pose jump longer than this is a correction, not motion: the disk is
/// not swept across it, metres.
const MAX_SWEEP_M: f64 = 0.5;
/// Changed tiles are published this often.
const PUBLISH_EVERY: Duration = Duration::from_millis(100);
/// Every tile is published again this often, for late joiners.
const REFRESH_EVERY: Duration = Duration::from_secs(2);
/// The layers are saved this often when they changed.
const PERSIST_EVERY: Duration = Duration::from_secs(1);
/// How well the mapper keeps up ([`Throughput`]) is saved this often.
const TIMING_EVERY: Duration = Duration::from_secs(5);
/// Where [`Throughput`] is saved in the mission state.
pub const TIMING_FILE: &str = "mapper-timing.json";

/// How well the mapper keeps up with the sensor reports (sans-IO): how
/// many came, how many the board sent that never arrived here (gaps in the
/// board's clock between consecutive reports), and how long placing one
/// report's readings in the layers took.
#[derive(Clone, Debug, Default)]
pub struct Throughput {
    last: Option<(u32, u32)>,
    received: u64,
    missed: u64,
    integrate: Histogram,
}

/// [`Throughput`] as the mapper saves it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ThroughputSummary {
    /// Reports received.
    pub reports: u64,
    /// Reports the board sent that never arrived.
    pub missed: u64,
    /// Time to place one report, wall clock.
    pub integrate: TimingSummary,
}

impl Throughput {
    /// Report number `seq` of board `epoch` came. The board numbers its
    /// reports one by one (it sends them slower while the robot stands, so
    /// a gap in time is no loss); a gap in the numbers is.
    pub fn report(&mut self, epoch: u32, seq: u32) {
        self.received += 1;
        match self.last {
            Some((e, s)) if e == epoch && seq <= s => return,
            Some((e, s)) if e == epoch => self.missed += u64::from(seq - s - 1),
            _ => {}
        }
        self.last = Some((epoch, seq));
    }

    /// Placing one report took `us` microseconds.
    pub fn integrated(&mut self, us: u64) {
        self.integrate.record(us);
    }

    /// The figures to save.
    pub fn summary(&self) -> ThroughputSummary {
        ThroughputSummary {
            reports: self.received,
            missed: self.missed,
            integrate: self.integrate.summary(),
        }
    }
}

/// The layers to start from: the saved ones if they fit the mission's map,
/// else fresh ones seeded from the map.
pub fn initial_layers(cfg: &MissionConfig) -> anyhow::Result<Layers> {
    let map = cfg
        .load_map()
        .with_context(|| format!("loading map {}", cfg.map))?;
    let path = cfg.state_file(STATE_FILE);
    match persist::load(&path) {
        Ok(mut l) if l.matches(&map) => {
            tracing::info!(revision = l.revision(), "resuming from saved map layers");
            l.declare(&map);
            return Ok(l);
        }
        Ok(_) => tracing::warn!("saved map layers belong to another map; starting fresh"),
        Err(e) if e.is_not_found() => {}
        Err(e) => tracing::warn!(file = %path.display(), "ignoring saved map layers: {e}"),
    }
    Ok(Layers::from_map(&map))
}

/// Mission time from the board's clock: it restarts with every board
/// epoch, the mission's time does not.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MissionClock {
    epoch: u32,
    offset_ms: u64,
    last_ms: u64,
}

impl MissionClock {
    /// A clock that has reached `last_ms` already (a restart).
    pub fn resume(last_ms: u64) -> Self {
        Self {
            epoch: 0,
            offset_ms: 0,
            last_ms,
        }
    }

    /// The mission time of a report at `device_ms` in board `epoch`.
    pub fn at(&mut self, epoch: u32, device_ms: u64) -> u64 {
        if epoch != self.epoch {
            self.epoch = epoch;
            self.offset_ms = self.last_ms.saturating_sub(device_ms);
        }
        self.last_ms = self.last_ms.max(self.offset_ms + device_ms);
        self.last_ms
    }
}

/// Runs the mapper until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let layers = initial_layers(cfg)?;
    let iox = cfg.iox_config()?;
    let node = create_node("mapper", &iox)?;
    let ports = Ports::new(&node);
    let inputs = Inputs::open(&ports)?;
    let mut mapper = Mapper::open(cfg, &ports, layers)?;
    // The loop sleeps until poses or reports come or a timer is due.
    let waits = waitset()?;
    let wakeups = Wakeups::attach(&waits, &inputs)?;
    mapper.beats.beat()?;
    // Poses and reports may be waiting already: take them first.
    let mut more = true;
    loop {
        let Some(due) = wakeups.wait(mapper.timeout(more))? else {
            break;
        };
        more = mapper.take_inputs(&inputs)?;
        mapper.place_readings();
        mapper.on_timers(&due)?;
        mapper.publish_due()?;
        mapper.save_due(due.persist);
        if due.beat {
            mapper.beats.beat()?;
        }
    }
    mapper.shutdown()
}

/// What the mapper's loop receives: the estimated poses and the sensor
/// reports. Kept apart from [`Mapper`], since the WaitSet's guards borrow
/// them while the loop changes the mapper.
struct Inputs {
    poses: Receiver<Pose>,
    reports: Receiver<SensorReport>,
}

impl Inputs {
    /// Opens the subscriptions to the poses and the sensor reports.
    fn open(ports: &Ports) -> anyhow::Result<Self> {
        Ok(Self {
            poses: ports.pose()?.receiver()?,
            reports: ports.sensor_reports()?.receiver()?,
        })
    }
}

/// What the mapper's loop sleeps on: its inputs and its interval timers,
/// attached to one WaitSet.
struct Wakeups<'w, 'a> {
    waits: &'w Waits,
    _poses: Guard<'w, 'a>,
    _reports: Guard<'w, 'a>,
    beat: Guard<'w, 'static>,
    refresh: Guard<'w, 'static>,
    persist: Guard<'w, 'static>,
    timing: Guard<'w, 'static>,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    /// Attaches the inputs and the timers to `waits`.
    fn attach(waits: &'w Waits, inputs: &'a Inputs) -> anyhow::Result<Self> {
        Ok(Self {
            waits,
            _poses: waits.attach_notification(&inputs.poses)?,
            _reports: waits.attach_notification(&inputs.reports)?,
            beat: waits.attach_interval(HEARTBEAT_PERIOD)?,
            refresh: waits.attach_interval(REFRESH_EVERY)?,
            persist: waits.attach_interval(PERSIST_EVERY)?,
            timing: waits.attach_interval(TIMING_EVERY)?,
        })
    }

    /// Sleeps until an input comes or a timer fires, at most `timeout`,
    /// and says which timers fired; `None` when SIGTERM or SIGINT came.
    fn wait(&self, timeout: Option<Duration>) -> anyhow::Result<Option<Due>> {
        let mut due = Due::default();
        let go_on = wait(self.waits, timeout, |id| {
            due.beat |= id.has_event_from(&self.beat);
            due.refresh |= id.has_event_from(&self.refresh);
            due.persist |= id.has_event_from(&self.persist);
            due.timing |= id.has_event_from(&self.timing);
        })?;
        Ok(go_on.then_some(due))
    }
}

/// The timers of the mapper's loop that fired in one wake-up.
#[derive(Default)]
struct Due {
    beat: bool,
    refresh: bool,
    persist: bool,
    timing: bool,
}

/// The mapper's state between wake-ups, and the ports it sends on.
struct Mapper {
    layers: Layers,
    tiles: SliceSender<u8, TileHeader>,
    beats: Heartbeats,
    state_path: PathBuf,
    /// Half the cut width: the radius of the disk swept along the path.
    radius: f64,
    /// The latest pose, where the next swept segment starts.
    last_pose: Option<Pose>,
    pairing: Pairing,
    clock: MissionClock,
    /// The revision of the layers last handed to the saver.
    saved_revision: u64,
    saver: Saver,
    throughput: Throughput,
    timing_path: PathBuf,
    /// Changed tiles go out PUBLISH_EVERY after the first change: a timer
    /// armed only when there is something to publish.
    publish: OneShot,
}

impl Mapper {
    /// Opens the ports the mapper sends on and starts the saver's thread,
    /// with `layers` to start from.
    fn open(cfg: &MissionConfig, ports: &Ports, layers: Layers) -> anyhow::Result<Self> {
        let tiles = ports
            .map_tiles()?
            .sender((TILE_SIZE * TILE_SIZE) as usize)?;
        let beats = Heartbeats::open(ports, "mapper")?;
        let state_path = cfg.state_file(STATE_FILE);
        let clock = MissionClock::resume(layers.progress().last().map_or(0, |p| p.time_ms));
        let saved_revision = layers.revision();
        let saver = Saver::start(state_path.clone());
        Ok(Self {
            layers,
            tiles,
            beats,
            state_path,
            radius: cfg.cut_width_m / 2.0,
            last_pose: None,
            pairing: Pairing::default(),
            clock,
            saved_revision,
            saver,
            throughput: Throughput::default(),
            timing_path: cfg.state_file(TIMING_FILE),
            publish: OneShot::default(),
        })
    }

    /// How long the loop may sleep: not at all while more inputs may be
    /// waiting (`more`), else until the changed tiles are due.
    fn timeout(&self, more: bool) -> Option<Duration> {
        if more {
            Some(Duration::ZERO)
        } else {
            self.publish.timeout(Instant::now())
        }
    }

    /// Takes the poses and the reports that are waiting, at most a batch
    /// of each: each pose sweeps the cutting disk from the last one, and
    /// both go to the pairing. Returns whether more may be waiting.
    fn take_inputs(&mut self, inputs: &Inputs) -> anyhow::Result<bool> {
        inputs.poses.clear_wakeups();
        inputs.reports.clear_wakeups();
        let mut more = false;
        for i in 0..MAX_BATCH {
            let Some(p) = inputs.poses.receive().context("receiving poses")? else {
                break;
            };
            more |= i + 1 == MAX_BATCH;
            let from = self
                .last_pose
                .filter(|q| q.epoch == p.epoch)
                .map_or((p.x, p.y), |q| (q.x, q.y));
            self.layers
                .mow_segment(from, (p.x, p.y), self.radius, MAX_SWEEP_M);
            self.last_pose = Some(*p);
            self.pairing.pose(*p);
        }
        for i in 0..MAX_BATCH {
            let Some(r) = inputs.reports.receive().context("receiving reports")? else {
                break;
            };
            more |= i + 1 == MAX_BATCH;
            self.throughput.report(r.epoch, r.seq);
            self.pairing.report(*r);
        }
        Ok(more)
    }

    /// Places the readings of the reports paired so far in the layers, and
    /// records the progress at their mission time.
    fn place_readings(&mut self) {
        // Each report's readings are placed with the pose estimated for
        // the same report, once it has come.
        while let Some((r, p)) = self.pairing.take_paired() {
            let started = Instant::now();
            let sigma_m = p.covariance[0].max(p.covariance[4]).max(0.0).sqrt();
            let sigma_rad = p.covariance[8].max(0.0).sqrt();
            for ray in rays(
                p.x,
                p.y,
                p.theta,
                &r.ultrasonic_mm,
                r.lidar_mm,
                r.lidar_angle_mdeg,
            ) {
                self.layers.integrate_uncertain(&ray, sigma_m, sigma_rad);
            }
            let now = self.clock.at(r.epoch, r.device_time_ms);
            self.layers.record_progress(now, PROGRESS_EVERY_MS);
            self.throughput
                .integrated(started.elapsed().as_micros() as u64);
        }
    }

    /// The work of the interval timers that fired besides the heartbeat
    /// and the save: the timing figures are saved, and every tile is marked
    /// to be published again for late joiners.
    fn on_timers(&mut self, due: &Due) -> anyhow::Result<()> {
        if due.timing {
            save_timing(&self.timing_path, &self.throughput)?;
        }
        if due.refresh {
            self.layers.mark_all_dirty();
        }
        Ok(())
    }

    /// Arms the publication timer when tiles changed, and publishes the
    /// changed tiles when it is due.
    fn publish_due(&mut self) -> anyhow::Result<()> {
        if self.layers.has_dirty_tiles() {
            self.publish.arm(Instant::now(), PUBLISH_EVERY);
        }
        if self.publish.fire(Instant::now()) {
            for (h, bytes) in self.layers.take_dirty_tiles() {
                self.tiles.send(h, &bytes).context("sending a tile")?;
            }
        }
        Ok(())
    }

    /// Hands changed layers to the saver when the save timer fired
    /// (`persist`) and the saver is idle, and logs a save that failed.
    fn save_due(&mut self, persist: bool) {
        if self.layers.revision() != self.saved_revision && persist && self.saver.idle() {
            self.saved_revision = self.layers.revision();
            self.saver.save(self.layers.clone());
        }
        if let Some(e) = self.saver.take_error() {
            tracing::warn!("saving the map layers failed: {e}");
        }
    }

    /// Waits for the saver's last save, then saves the timing figures and
    /// the layers.
    fn shutdown(self) -> anyhow::Result<()> {
        drop(self.saver);
        save_timing(&self.timing_path, &self.throughput)?;
        persist::save(&self.state_path, &self.layers)
            .with_context(|| format!("saving {}", self.state_path.display()))?;
        Ok(())
    }
}

/// Saves the figures of `t` at `path`, as [`ThroughputSummary`].
fn save_timing(path: &Path, t: &Throughput) -> anyhow::Result<()> {
    let bytes = serde_json::to_vec_pretty(&t.summary()).expect("figures serialise");
    write_atomic(path, &bytes).with_context(|| format!("saving {}", path.display()))
}

/// Most poses or reports taken per pass of the loop, so the heartbeat goes
/// on however fast they come.
const MAX_BATCH: usize = 256;
/// Reports and poses waiting to be paired are kept this long, board time.
const PAIRING_MS: u64 = 2_000;

/// Pairs each sensor report with the pose the localizer estimated from it
/// (same board epoch and time), which comes a moment after the report.
#[derive(Default)]
pub struct Pairing {
    poses: std::collections::VecDeque<Pose>,
    reports: std::collections::VecDeque<tankerino_ipc_types::SensorReport>,
}

impl Pairing {
    /// A pose came.
    pub fn pose(&mut self, p: Pose) {
        self.poses.push_back(p);
        while self.poses.len() > 1
            && self.poses.front().is_some_and(|f| {
                f.epoch != p.epoch || f.device_time_ms + PAIRING_MS < p.device_time_ms
            })
        {
            self.poses.pop_front();
        }
    }

    /// A report came.
    pub fn report(&mut self, r: tankerino_ipc_types::SensorReport) {
        self.reports.push_back(r);
        while self.reports.len() > 1
            && self.reports.front().is_some_and(|f| {
                f.epoch != r.epoch || f.device_time_ms + PAIRING_MS < r.device_time_ms
            })
        {
            self.reports.pop_front();
        }
    }

    /// The oldest report whose pose is known, with that pose. A report
    /// whose own pose never came is paired with the next later pose, or
    /// dropped when that is far later.
    pub fn take_paired(&mut self) -> Option<(tankerino_ipc_types::SensorReport, Pose)> {
        loop {
            let r = *self.reports.front()?;
            let later = self
                .poses
                .iter()
                .find(|p| p.epoch == r.epoch && p.device_time_ms >= r.device_time_ms)
                .copied();
            match later {
                Some(p) if p.device_time_ms <= r.device_time_ms + PAIRING_MS => {
                    self.reports.pop_front();
                    return Some((r, p));
                }
                Some(_) => {
                    // Only poses long after it: its own never came.
                    self.reports.pop_front();
                    continue;
                }
                None => {
                    let stale = self.poses.back().is_some_and(|p| {
                        p.epoch != r.epoch || p.device_time_ms > r.device_time_ms + PAIRING_MS
                    });
                    if stale {
                        self.reports.pop_front();
                        continue;
                    }
                    return None;
                }
            }
        }
    }
}

/// Saves layers on a thread of their own, so a slow disk never holds up
/// the loop (and its heartbeat).
struct Saver {
    tx: Option<std::sync::mpsc::SyncSender<Layers>>,
    busy: std::sync::Arc<std::sync::atomic::AtomicBool>,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Saver {
    fn start(path: std::path::PathBuf) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Layers>(1);
        let busy = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let error = std::sync::Arc::new(std::sync::Mutex::new(None));
        let (b, e) = (busy.clone(), error.clone());
        let thread = std::thread::Builder::new()
            .name("map-saver".into())
            .spawn(move || {
                for l in rx {
                    if let Err(err) = persist::save(&path, &l) {
                        if let Ok(mut slot) = e.lock() {
                            *slot = Some(err.to_string());
                        }
                    }
                    b.store(false, std::sync::atomic::Ordering::Release);
                }
            })
            .ok();
        Self {
            tx: Some(tx),
            busy,
            error,
            thread,
        }
    }

    fn idle(&self) -> bool {
        !self.busy.load(std::sync::atomic::Ordering::Acquire)
    }

    fn save(&self, l: Layers) {
        if let Some(tx) = &self.tx {
            self.busy.store(true, std::sync::atomic::Ordering::Release);
            if tx.try_send(l).is_err() {
                self.busy.store(false, std::sync::atomic::Ordering::Release);
            }
        }
    }

    fn take_error(&self) -> Option<String> {
        self.error.lock().ok().and_then(|mut e| e.take())
    }
}

impl Drop for Saver {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(t: u64) -> tankerino_ipc_types::SensorReport {
        tankerino_ipc_types::SensorReport {
            epoch: 1,
            device_time_ms: t,
            ..Default::default()
        }
    }

    fn pose(t: u64, x: f64) -> Pose {
        Pose {
            epoch: 1,
            device_time_ms: t,
            x,
            ..Default::default()
        }
    }

    #[test]
    fn throughput_counts_the_reports_that_never_came() {
        let mut t = Throughput::default();
        for seq in [0, 1, 2, 5, 6] {
            t.report(1, seq);
        }
        // 3 and 4 never came; a repeat and a new board epoch are no gap.
        t.report(1, 6);
        t.report(2, 0);
        t.report(2, 1);
        t.integrated(120);
        let s = t.summary();
        assert_eq!((s.reports, s.missed), (8, 2));
        assert_eq!(s.integrate.count, 1);
    }

    #[test]
    fn reports_wait_for_their_own_pose() {
        let mut p = Pairing::default();
        p.pose(pose(0, 0.0));
        p.report(report(50));
        assert!(p.take_paired().is_none(), "its pose has not come yet");
        p.report(report(100));
        p.pose(pose(50, 0.5));
        let (r, q) = p.take_paired().unwrap();
        assert_eq!((r.device_time_ms, q.x), (50, 0.5));
        assert!(p.take_paired().is_none());
        // A lost pose: the report goes with the next one.
        p.pose(pose(150, 1.5));
        assert_eq!(p.take_paired().unwrap().1.x, 1.5);
        // Far older than any pose: dropped.
        p.report(report(200));
        p.pose(pose(5_000, 9.0));
        assert!(p.take_paired().is_none());
        p.report(report(4_990));
        assert_eq!(p.take_paired().unwrap().1.x, 9.0);
    }

    #[test]
    fn mission_time_runs_on_across_board_resets_and_restarts() {
        let mut c = MissionClock::default();
        assert_eq!(c.at(7, 1_000), 1_000);
        assert_eq!(c.at(7, 5_000), 5_000);
        // The board reset: its clock starts again, the mission's does not.
        assert_eq!(c.at(8, 100), 5_000);
        assert_eq!(c.at(8, 2_100), 7_000);
        // A restarted mapper resumes from its last record.
        let mut c = MissionClock::resume(7_000);
        assert_eq!(c.at(8, 2_200), 7_000);
        assert_eq!(c.at(8, 3_200), 8_000);
    }
}
