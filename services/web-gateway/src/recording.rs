//! The shell around the [`Recorder`]: a tokio task that feeds it the
//! mirror's snapshots when they change (at most every [`OBSERVE_EVERY`]),
//! looks again now and then while the recorder holds a change it did not
//! take yet or the record is unsaved, writes the snapshot images it asks
//! for, and persists the record, so that a restarted gateway (or the report
//! at the end of the mission) continues from it. A robot standing still
//! with nothing new wakes it only when the mirror changes. The files and where they are kept
//! (`DATA_DIR/state/web-gateway/`) are [`tankerino_report::recording`]'s:
//! the record is written every few seconds when it changed, and on
//! shutdown; a snapshot image is written before the record that names it
//! is saved, and dropped from the record if it cannot be written.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tankerino_ipc_types::MissionState;
use tankerino_map_layers::assembled::MapGrid;
use tankerino_model::link::LinkCounters;
use tankerino_report::record::{Effects, Observation, Recorder, SnapshotMeta};
use tankerino_report::recording::{
    delete_snapshot, load_record, read_snapshot, save_record, write_snapshot, SnapshotError,
    RECORD_DIR,
};
use tokio::sync::watch;

use crate::bridge::mirror::Snapshot;

/// The recorder looks at the mirror at most this often.
const OBSERVE_EVERY: Duration = Duration::from_millis(100);
/// While a change waits to be recorded or the record to be saved, the
/// recorder looks again this long after the last look, change or not.
const LOOK_AGAIN: Duration = Duration::from_secs(1);
/// How often a changed record is persisted.
const PERSIST_EVERY: Duration = Duration::from_secs(3);

/// The recorder shared by the recording task and the handlers.
#[derive(Debug, Clone)]
pub struct SharedRecorder {
    inner: Arc<Mutex<Recorder>>,
    dir: Arc<PathBuf>,
    started: Instant,
    base_t_s: f64,
}

/// What the recorder follows of a mirror snapshot.
fn observation(snapshot: &Snapshot) -> Observation {
    Observation {
        map: snapshot.map.clone(),
        pose: snapshot.pose.map(|p| p.value),
        mission: snapshot
            .mission
            .map(|m| MissionState::from_u8(m.value.state)),
        link: snapshot.link.map(|l| LinkCounters::from(&l.value)),
        commands: snapshot.commands,
    }
}

impl SharedRecorder {
    /// A recorder for the mission kept in `data_dir`, continuing its record.
    pub fn open(data_dir: &Path) -> Self {
        let record = load_record(data_dir);
        let base_t_s = record.last_t_s;
        Self {
            inner: Arc::new(Mutex::new(Recorder::new(record))),
            dir: Arc::new(data_dir.join(RECORD_DIR)),
            started: Instant::now(),
            base_t_s,
        }
    }

    /// The recorder, locked (a panic elsewhere does not lock it for good).
    pub fn lock(&self) -> MutexGuard<'_, Recorder> {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The mission time of `snapshot` now: the simulator's time when there is
    /// one, else the time the gateway has been up, added to what the record
    /// had reached before.
    pub fn mission_time_s(&self, snapshot: &Snapshot, now: Instant) -> f64 {
        match snapshot.truth {
            Some(t) => t.value.sim_time_ms as f64 / 1000.0,
            None => self.base_t_s + now.saturating_duration_since(self.started).as_secs_f64(),
        }
    }

    /// Reads snapshot `id`, with its metadata.
    pub fn snapshot(&self, id: u64) -> Result<(SnapshotMeta, MapGrid), SnapshotError> {
        let meta = self
            .lock()
            .record()
            .snapshots
            .iter()
            .find(|s| s.id == id)
            .cloned()
            .ok_or(SnapshotError::Unknown(id))?;
        let grid = read_snapshot(&self.dir, &meta)?;
        Ok((meta, grid))
    }

    /// Observes `snapshot`; returns the file work it asks for.
    fn observe(&self, snapshot: &Snapshot, force: bool) -> Effects {
        let t = self.mission_time_s(snapshot, Instant::now());
        self.lock().observe(&observation(snapshot), t, force)
    }

    /// Whether the recorder wants another look though nothing changed: a
    /// change it did not take yet, or a record not saved.
    fn wants_another_look(&self) -> bool {
        let recorder = self.lock();
        recorder.pending() || recorder.is_dirty()
    }

    /// Whether `effects` ask for file work.
    fn has_file_work(effects: &Effects) -> bool {
        effects.write.is_some() || !effects.delete.is_empty() || effects.save_now
    }

    /// Writes and deletes snapshot images, and saves the record if asked.
    fn apply(&self, effects: Effects) {
        let save_now = effects.save_now;
        if let Some(job) = effects.write {
            if let Err(error) = write_snapshot(&self.dir, &job) {
                tracing::warn!(file = %job.file, %error, "cannot write a map snapshot");
                self.lock().drop_snapshot(&job.file);
            }
        }
        for file in effects.delete {
            if let Err(error) = delete_snapshot(&self.dir, &file) {
                tracing::warn!(%file, %error, "cannot delete an old map snapshot");
            }
        }
        if save_now {
            self.persist();
        }
    }

    /// Persists the record if it changed.
    fn persist(&self) {
        let record = {
            let recorder = self.lock();
            if !recorder.is_dirty() {
                return;
            }
            recorder.record().clone()
        };
        match save_record(&self.dir, &record) {
            Ok(()) => self.lock().mark_saved(),
            Err(error) => tracing::warn!(%error, "cannot save the mission record"),
        }
    }

    /// Runs the recording until `shutdown` turns true, then takes a last
    /// sample and snapshot and persists the record.
    pub async fn run(
        self,
        snapshots: watch::Receiver<Arc<Snapshot>>,
        mut shutdown: watch::Receiver<bool>,
    ) {
        let mut snapshots = snapshots;
        // The state the mirror holds already is the first look.
        snapshots.mark_changed();
        let mut last_persist = Instant::now();
        let mut mirror_open = true;
        loop {
            let again = self.wants_another_look();
            tokio::select! {
                changed = snapshots.changed(), if mirror_open => mirror_open = changed.is_ok(),
                () = tokio::time::sleep(LOOK_AGAIN), if again || !mirror_open => {}
                _ = shutdown.wait_for(|d| *d) => break,
            }
            let snapshot = Arc::clone(&snapshots.borrow_and_update());
            let effects = self.observe(&snapshot, false);
            let persist = last_persist.elapsed() >= PERSIST_EVERY && self.lock().is_dirty();
            if persist {
                last_persist = Instant::now();
            }
            if persist || Self::has_file_work(&effects) {
                // File work stays off the async workers.
                let me = self.clone();
                let _ = tokio::task::spawn_blocking(move || {
                    me.apply(effects);
                    if persist {
                        me.persist();
                    }
                })
                .await;
            }
            // Changes that come meanwhile are taken at the next look.
            tokio::select! {
                () = tokio::time::sleep(OBSERVE_EVERY) => {}
                _ = shutdown.wait_for(|d| *d) => break,
            }
        }
        let snapshot = Arc::clone(&snapshots.borrow());
        let me = self.clone();
        let _ = tokio::task::spawn_blocking(move || {
            let effects = me.observe(&snapshot, true);
            me.apply(effects);
            me.persist();
        })
        .await;
    }
}
