//! The mission record: what is kept over time for the report and the
//! dashboard's history, beyond the latest values.
//!
//! - the map's cell counts over time (the thesis' "maps overview" and
//!   "visited map percentage" tables and their charts),
//! - the robot's estimated trajectory,
//! - map snapshots for the history navigation ("map N of M"),
//! - the commands the planner requested, counted by kind (the thesis'
//!   "messages overview"; see [`CommandCounts`]).
//!
//! [`Recorder`] is sans-IO: it takes [`Observation`]s of the robot's state
//! and the mission time as values and says which snapshot images to write
//! or delete; [`crate::recording`] has the files, and the web gateway's
//! recording task does the file work as the mission goes. Every list is
//! bounded: when one is full, every other entry is dropped and the
//! interval doubles, so a long mission keeps an even, coarser history.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tankerino_ipc_types::{CommandKind, CommandRequest, MissionState, Pose};
use tankerino_map_layers::assembled::{MapGeometry, MapGrid};
use tankerino_model::link::LinkCounters;

/// Most samples of the cell counts kept.
pub const MAX_SAMPLES: usize = 1200;
/// Most trajectory points kept.
pub const MAX_TRACK: usize = 20_000;
/// Most map snapshots kept.
pub const MAX_SNAPSHOTS: usize = 120;
/// Mission seconds between two samples at first.
const SAMPLE_EVERY_S: f64 = 2.0;
/// Mission seconds between two map snapshots at first.
const SNAPSHOT_EVERY_S: f64 = 10.0;
/// A trajectory point is added when the robot moved this far, metres.
const TRACK_STEP_M: f64 = 0.02;

/// The commands the planner requested, counted by kind, as seen on
/// `robot/command_requests`. A request counts once: command IDs only grow,
/// and a repeated request keeps its ID, so a request counts when its ID is
/// larger than every ID seen before.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandCounts {
    /// The largest command ID seen.
    pub max_id: u64,
    /// Forward moves.
    pub forward: u64,
    /// Millimetres of forward moves requested.
    pub forward_mm: u64,
    /// Backward moves.
    pub backward: u64,
    /// Millimetres of backward moves requested.
    pub backward_mm: u64,
    /// Turns to the left.
    pub left: u64,
    /// Turns to the right.
    pub right: u64,
    /// Millidegrees of turns requested, both ways.
    pub turn_mdeg: u64,
    /// Stops.
    pub stops: u64,
    /// Lidar scans.
    pub scans: u64,
    /// Requests to turn the blade on (0 in a record from before blade
    /// commands).
    #[serde(default)]
    pub blade_on: u64,
    /// Requests to turn the blade off.
    #[serde(default)]
    pub blade_off: u64,
    /// Requests of a kind this gateway does not know, or a blade request
    /// whose value is neither 1 (on) nor 0 (off).
    pub unknown: u64,
}

impl CommandCounts {
    /// Counts `request` unless it was counted before.
    pub fn observe(&mut self, request: &CommandRequest) {
        if request.id <= self.max_id {
            return;
        }
        self.max_id = request.id;
        let value = u64::from(request.value);
        match CommandKind::from_u8(request.kind) {
            Some(CommandKind::Forward) => {
                self.forward += 1;
                self.forward_mm += value;
            }
            Some(CommandKind::Backward) => {
                self.backward += 1;
                self.backward_mm += value;
            }
            Some(CommandKind::TurnLeft) => {
                self.left += 1;
                self.turn_mdeg += value;
            }
            Some(CommandKind::TurnRight) => {
                self.right += 1;
                self.turn_mdeg += value;
            }
            Some(CommandKind::Stop) => self.stops += 1,
            Some(CommandKind::Scan) => self.scans += 1,
            Some(CommandKind::Blade) => match request.value {
                1 => self.blade_on += 1,
                0 => self.blade_off += 1,
                _ => self.unknown += 1,
            },
            None => self.unknown += 1,
        }
    }

    /// Commands counted.
    pub fn total(&self) -> u64 {
        self.forward
            + self.backward
            + self.left
            + self.right
            + self.stops
            + self.scans
            + self.blade_on
            + self.blade_off
            + self.unknown
    }
}

/// The map's cell counts at one mission time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Mission time, seconds.
    pub t_s: f64,
    /// Cells in the map.
    pub cells: u64,
    /// Cells of unknown occupancy.
    pub unknown: u64,
    /// Free cells.
    pub free: u64,
    /// Obstacle cells.
    pub obstacle: u64,
    /// Free cells mowed.
    pub visited: u64,
    /// Cells a range sensor has seen.
    pub explored: u64,
}

/// One saved map snapshot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotMeta {
    /// Its number; never reused within a mission.
    pub id: u64,
    /// Mission time, seconds.
    pub t_s: f64,
    /// The map's geometry.
    pub geometry: MapGeometry,
    /// Trajectory points recorded by then (the trajectory is thinned later,
    /// so this is the share of the trajectory, see `track_total`).
    pub track_len: usize,
    /// Trajectory length when the snapshot was taken, before any thinning.
    pub track_total: u64,
    /// The estimated pose: x, y (metres), theta (radians).
    pub pose: [f64; 3],
    /// The counts at that time.
    pub counts: Sample,
}

impl SnapshotMeta {
    /// The snapshot image's file name.
    pub fn file_name(&self) -> String {
        snapshot_file(self.id)
    }
}

/// The snapshot image file name of snapshot `id`.
pub fn snapshot_file(id: u64) -> String {
    format!("snapshot-{id:06}.png")
}

/// What is kept, and persisted, of a mission.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Cell counts over time.
    pub samples: Vec<Sample>,
    /// Mission seconds between samples now.
    pub sample_every_s: f64,
    /// The estimated trajectory: x, y, metres.
    pub track: Vec<[f32; 2]>,
    /// Points ever added to the trajectory.
    pub track_total: u64,
    /// Increments whenever the trajectory is thinned (clients reload it).
    pub track_generation: u64,
    /// Map snapshots, oldest first.
    pub snapshots: Vec<SnapshotMeta>,
    /// Mission seconds between snapshots now.
    pub snapshot_every_s: f64,
    /// The next snapshot's ID.
    pub next_snapshot: u64,
    /// Commands requested, by kind.
    pub commands: CommandCounts,
    /// The link counters, as last seen.
    pub link: Option<LinkCounters>,
    /// The latest mission time seen, seconds.
    pub last_t_s: f64,
}

/// A map snapshot to write as a cells image.
#[derive(Debug, Clone)]
pub struct SnapshotJob {
    /// The file name, in the record's folder.
    pub file: String,
    /// The map.
    pub map: Arc<MapGrid>,
}

/// File work a call of [`Recorder::observe`] asks for.
#[derive(Debug, Default)]
pub struct Effects {
    /// A snapshot to write.
    pub write: Option<SnapshotJob>,
    /// Snapshot files no longer listed, to delete.
    pub delete: Vec<String>,
    /// The mission just ended (completed or safe-stopped): save the record
    /// now, so a report written at once finds the end in it.
    pub save_now: bool,
}

/// Drops every other element of `v` except the last, keeping the first.
fn thin<T>(v: &mut Vec<T>) -> Vec<T> {
    let mut kept = Vec::with_capacity(v.len() / 2 + 1);
    let mut dropped = Vec::with_capacity(v.len() / 2);
    let last = v.len().saturating_sub(1);
    for (i, x) in v.drain(..).enumerate() {
        if i % 2 == 0 || i == last {
            kept.push(x);
        } else {
            dropped.push(x);
        }
    }
    *v = kept;
    dropped
}

/// The robot's state at one moment, as far as the record follows it.
#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// The map assembled from the mapper's tiles, once a tile arrived.
    pub map: Option<Arc<MapGrid>>,
    /// The localizer's pose.
    pub pose: Option<Pose>,
    /// The planner's mission state.
    pub mission: Option<MissionState>,
    /// The serial gateway's link counters.
    pub link: Option<LinkCounters>,
    /// The planner's command requests, counted by kind.
    pub commands: CommandCounts,
}

/// Keeps the [`Record`] of a mission up to date from [`Observation`]s.
#[derive(Debug)]
pub struct Recorder {
    record: Record,
    last_map_version: Option<u64>,
    last_mission_state: Option<MissionState>,
    dirty: bool,
    pending: bool,
}

impl Recorder {
    /// A recorder that continues `record` (an empty one for a new mission).
    pub fn new(mut record: Record) -> Self {
        if !(record.sample_every_s.is_finite() && record.sample_every_s > 0.0) {
            record.sample_every_s = SAMPLE_EVERY_S;
        }
        if !(record.snapshot_every_s.is_finite() && record.snapshot_every_s > 0.0) {
            record.snapshot_every_s = SNAPSHOT_EVERY_S;
        }
        Self {
            record,
            last_map_version: None,
            last_mission_state: None,
            dirty: false,
            pending: false,
        }
    }

    /// The record.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// Whether the record changed since [`Recorder::mark_saved`].
    pub fn is_dirty(&self) -> bool {
        self.dirty
    }

    /// Whether the last observation held something the record did not take
    /// because it was not due yet (a sample of changed counts, a snapshot
    /// of a changed map): observing the same state again later records it.
    /// A shell that observes on change looks again while this holds.
    pub fn pending(&self) -> bool {
        self.pending
    }

    /// Notes that the record as it is now has been persisted.
    pub fn mark_saved(&mut self) {
        self.dirty = false;
    }

    /// Takes in the state at mission time `t_s`. `force` takes a sample and
    /// a snapshot now (at the end, or when asked to).
    pub fn observe(&mut self, seen: &Observation, t_s: f64, force: bool) -> Effects {
        let mut effects = Effects::default();
        let t_s = if t_s.is_finite() { t_s.max(0.0) } else { 0.0 };
        self.record.last_t_s = self.record.last_t_s.max(t_s);
        if seen.commands != self.record.commands {
            self.record.commands = seen.commands;
            self.dirty = true;
        }
        let link = seen.link;
        if link.is_some() && link != self.record.link {
            self.record.link = link;
            self.dirty = true;
        }
        if let Some(pose) = seen.pose {
            self.track(pose.x, pose.y);
        }
        // The mission's end (or a safe stop) is worth a sample and a snapshot.
        let state = seen.mission;
        let ended = state != self.last_mission_state
            && matches!(
                state,
                Some(MissionState::Completed | MissionState::SafeStopped)
            );
        self.last_mission_state = state;
        effects.save_now = ended;
        let force = force || ended;
        self.pending = false;
        let Some(map) = seen.map.as_ref() else {
            return effects;
        };
        let c = map.counts();
        let g = map.geometry();
        let sample = Sample {
            t_s,
            cells: u64::from(g.width) * u64::from(g.height),
            unknown: c.unknown,
            free: c.free,
            obstacle: c.occupied,
            visited: c.visited_free,
            explored: c.explored,
        };
        let sample_due = self
            .record
            .samples
            .last()
            .is_none_or(|s| t_s - s.t_s >= self.record.sample_every_s || t_s < s.t_s);
        let counts_changed = self.record.samples.last().is_some_and(|s| {
            Sample {
                t_s: sample.t_s,
                ..*s
            } != sample
        });
        if !(sample_due || force) && counts_changed {
            self.pending = true;
        }
        if sample_due || force {
            self.record.samples.push(sample);
            if self.record.samples.len() > MAX_SAMPLES {
                thin(&mut self.record.samples);
                self.record.sample_every_s *= 2.0;
            }
            self.dirty = true;
        }
        let changed = self.last_map_version != Some(map.version());
        let snapshot_due = self
            .record
            .snapshots
            .last()
            .is_none_or(|s| t_s - s.t_s >= self.record.snapshot_every_s || t_s < s.t_s);
        if changed && !(snapshot_due || force) {
            self.pending = true;
        }
        if changed && (snapshot_due || force) {
            self.last_map_version = Some(map.version());
            let pose = seen.pose.unwrap_or_default();
            let meta = SnapshotMeta {
                id: self.record.next_snapshot,
                t_s,
                geometry: g,
                track_len: self.record.track.len(),
                track_total: self.record.track_total,
                pose: [pose.x, pose.y, pose.theta],
                counts: sample,
            };
            self.record.next_snapshot += 1;
            effects.write = Some(SnapshotJob {
                file: meta.file_name(),
                map: Arc::clone(map),
            });
            self.record.snapshots.push(meta);
            if self.record.snapshots.len() > MAX_SNAPSHOTS {
                effects.delete = thin(&mut self.record.snapshots)
                    .iter()
                    .map(SnapshotMeta::file_name)
                    .collect();
                self.record.snapshot_every_s *= 2.0;
            }
            self.dirty = true;
        }
        effects
    }

    /// Adds a trajectory point when the robot moved or turned enough.
    fn track(&mut self, x: f64, y: f64) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let r = &mut self.record;
        let moved = r
            .track
            .last()
            .is_none_or(|&[lx, ly]| (x - f64::from(lx)).hypot(y - f64::from(ly)) >= TRACK_STEP_M);
        if !moved {
            return;
        }
        r.track.push([x as f32, y as f32]);
        r.track_total += 1;
        if r.track.len() > MAX_TRACK {
            let before = r.track.len();
            thin(&mut r.track);
            r.track_generation += 1;
            // Snapshots name trajectory lengths; scale them like the track.
            let after = r.track.len();
            for s in &mut r.snapshots {
                s.track_len = s.track_len * after / before.max(1);
            }
        }
        self.dirty = true;
    }

    /// Forgets a snapshot whose image could not be written.
    pub fn drop_snapshot(&mut self, file: &str) {
        self.record.snapshots.retain(|s| s.file_name() != file);
        self.dirty = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_ipc_types::TileHeader;
    use tankerino_map_layers::assembled::apply_tile;

    fn req(id: u64, kind: CommandKind, value: u32) -> CommandRequest {
        CommandRequest {
            id,
            kind: kind as u8,
            value,
        }
    }

    #[test]
    fn commands_count_once_each() {
        let mut c = CommandCounts::default();
        c.observe(&req(1, CommandKind::Forward, 400));
        c.observe(&req(1, CommandKind::Forward, 400)); // a repeat
        c.observe(&req(2, CommandKind::TurnLeft, 90_000));
        c.observe(&req(5, CommandKind::TurnRight, 45_000));
        c.observe(&req(4, CommandKind::Backward, 100)); // older: a replay
        c.observe(&req(6, CommandKind::Backward, 100));
        c.observe(&req(7, CommandKind::Scan, 0));
        c.observe(&req(8, CommandKind::Stop, 0));
        c.observe(&CommandRequest {
            id: 9,
            kind: 99,
            value: 0,
        });
        assert_eq!((c.forward, c.forward_mm), (1, 400));
        assert_eq!((c.backward, c.backward_mm), (1, 100));
        assert_eq!((c.left, c.right, c.turn_mdeg), (1, 1, 135_000));
        assert_eq!((c.scans, c.stops, c.unknown), (1, 1, 1));
        assert_eq!(c.total(), 7);
        assert_eq!(c.max_id, 9);
    }

    #[test]
    fn blade_requests_count_on_and_off_and_a_bad_value_as_unknown() {
        let mut c = CommandCounts::default();
        c.observe(&req(1, CommandKind::Blade, 1));
        c.observe(&req(1, CommandKind::Blade, 1)); // a repeat
        c.observe(&req(2, CommandKind::Forward, 400));
        c.observe(&req(3, CommandKind::Blade, 0));
        c.observe(&req(4, CommandKind::Blade, 1));
        c.observe(&req(5, CommandKind::Blade, 2));
        assert_eq!((c.blade_on, c.blade_off, c.unknown), (2, 1, 1));
        assert_eq!(c.total(), 5);
        // A record written before blade commands still reads.
        let old = r#"{"max_id": 3, "forward": 1, "forward_mm": 400, "backward": 0,
            "backward_mm": 0, "left": 0, "right": 0, "turn_mdeg": 0, "stops": 1,
            "scans": 1, "unknown": 0}"#;
        let c: CommandCounts = serde_json::from_str(old).unwrap();
        assert_eq!((c.blade_on, c.blade_off, c.total()), (0, 0, 3));
    }

    /// Builds observations of one map that changes, as the gateway's mirror
    /// does.
    #[derive(Default)]
    struct World {
        map: Option<Arc<MapGrid>>,
    }

    impl World {
        fn snapshot(&mut self, cells: &[u8], x: f64) -> Observation {
            let header = TileHeader {
                map_width: cells.len() as u32,
                map_height: 1,
                resolution: 0.1,
                width: cells.len() as u32,
                height: 1,
                ..TileHeader::default()
            };
            apply_tile(&mut self.map, &header, cells).unwrap();
            Observation {
                map: self.map.clone(),
                pose: Some(Pose {
                    x,
                    ..Pose::default()
                }),
                ..Observation::default()
            }
        }
    }

    #[test]
    fn a_change_that_was_not_due_is_pending_until_a_later_look_records_it() {
        let mut r = Recorder::new(Record::default());
        let mut w = World::default();
        let s = w.snapshot(&[1, 1, 2, 0], 0.0);
        r.observe(&s, 0.0, false);
        assert!(!r.pending(), "the first look records all");
        r.observe(&s, 0.5, false);
        assert!(!r.pending(), "nothing new");
        // The robot mows a cell: not yet due for a sample or a snapshot.
        let s2 = w.snapshot(&[1 | 4, 1, 2, 0], 0.0);
        r.observe(&s2, 1.0, false);
        assert!(r.pending());
        assert_eq!(r.record().samples.len(), 1);
        // The same state, looked at again when due, is taken.
        r.observe(&s2, 2.5, false);
        assert_eq!(r.record().samples.len(), 2);
        assert_eq!(r.record().samples[1].visited, 1);
        assert!(r.pending(), "the snapshot is not due yet");
        let e = r.observe(&s2, 10.5, false);
        assert!(e.write.is_some());
        assert!(!r.pending(), "all taken");
    }

    #[test]
    fn samples_and_snapshots_follow_mission_time() {
        let mut r = Recorder::new(Record::default());
        let mut w = World::default();
        let s = w.snapshot(&[1, 1, 2, 0], 0.0);
        let e = r.observe(&s, 0.0, false);
        assert!(e.write.is_some(), "the first map is a snapshot");
        assert_eq!(r.record().samples.len(), 1);
        let e = r.observe(&s, 1.0, false);
        assert!(e.write.is_none());
        assert_eq!(r.record().samples.len(), 1, "not yet due");
        r.observe(&s, 2.5, false);
        assert_eq!(r.record().samples.len(), 2);
        let s2 = w.snapshot(&[1 | 4, 1, 2, 0], 0.5);
        assert!(
            r.observe(&s2, 5.0, false).write.is_none(),
            "snapshot not due"
        );
        let e = r.observe(&s2, 11.0, false);
        let job = e.write.expect("due and changed");
        assert_eq!(job.file, "snapshot-000001.png");
        let last = r.record().samples.last().unwrap();
        assert_eq!(
            (last.visited, last.free, last.obstacle, last.unknown),
            (1, 2, 1, 1)
        );
        assert!(r.record().track.len() >= 2, "the robot moved 0.5 m");
        assert!(r.is_dirty());
        r.mark_saved();
        assert!(!r.is_dirty());
        // Unchanged map: no snapshot even when due; forced sample still taken.
        assert!(r.observe(&s2, 30.0, true).write.is_none());
        assert_eq!(r.record().samples.last().unwrap().t_s, 30.0);
    }

    #[test]
    fn the_end_of_the_mission_is_recorded() {
        let mut r = Recorder::new(Record::default());
        let mut w = World::default();
        let mut s = w.snapshot(&[1, 1], 0.0);
        r.observe(&s, 0.0, false);
        s = Observation {
            mission: Some(MissionState::Completed),
            ..w.snapshot(&[1 | 4, 1], 0.0)
        };
        let e = r.observe(&s, 0.5, false);
        assert!(e.write.is_some(), "completion forces a snapshot");
        assert!(e.save_now, "and a save");
        assert_eq!(r.record().samples.len(), 2);
        let again = r.observe(&s, 0.6, false);
        assert!(again.write.is_none() && !again.save_now, "only once");
    }

    #[test]
    fn lists_stay_bounded_and_old_snapshot_files_are_deleted() {
        let mut r = Recorder::new(Record::default());
        let mut w = World::default();
        let mut deleted = Vec::new();
        let mut written = 0;
        for i in 0..(MAX_SNAPSHOTS as u64 * 3) {
            let cells = [1u8, if i % 2 == 0 { 1 } else { 2 }];
            let s = w.snapshot(&cells, i as f64);
            let e = r.observe(&s, i as f64 * 100.0, false);
            written += usize::from(e.write.is_some());
            deleted.extend(e.delete);
        }
        let rec = r.record();
        assert!(rec.snapshots.len() <= MAX_SNAPSHOTS);
        assert!(rec.samples.len() <= MAX_SAMPLES);
        assert_eq!(written - deleted.len(), rec.snapshots.len());
        for s in &rec.snapshots {
            assert!(!deleted.contains(&s.file_name()));
        }
        assert!(rec.snapshots.windows(2).all(|w| w[0].t_s < w[1].t_s));
        assert!(rec.snapshot_every_s > SNAPSHOT_EVERY_S);
    }

    #[test]
    fn trajectory_is_thinned_and_counted() {
        let mut r = Recorder::new(Record::default());
        for i in 0..(MAX_TRACK + 10) {
            r.track(i as f64 * 0.05, 0.0);
        }
        let rec = r.record();
        assert!(rec.track.len() <= MAX_TRACK);
        assert_eq!(rec.track_total, (MAX_TRACK + 10) as u64);
        assert_eq!(rec.track_generation, 1);
        r.track(f64::NAN, 0.0);
        assert_eq!(r.record().track_total, (MAX_TRACK + 10) as u64);
    }

    #[test]
    fn a_record_round_trips_through_json() {
        let mut r = Recorder::new(Record::default());
        r.observe(&World::default().snapshot(&[1, 2], 0.3), 1.0, true);
        let json = serde_json::to_string(r.record()).unwrap();
        let back: Record = serde_json::from_str(&json).unwrap();
        assert_eq!(&back, r.record());
    }
}
