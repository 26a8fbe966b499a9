//! The record's files, in the mission state folder
//! `DATA_DIR/state/web-gateway/` (the web gateway keeps the record as the
//! mission goes; the supervisor clears `DATA_DIR/state/` when a new mission
//! starts):
//!
//! - `record.json`: the [`Record`] ([`save_record`], written atomically;
//!   [`load_record`] reads it back);
//! - `snapshot-NNNNNN.png`: map snapshots as cells images
//!   ([`MapGrid::to_cells_png`]), each written atomically
//!   ([`write_snapshot`]) before the record that names it is saved, and
//!   read back with [`read_snapshot`].
//!
//! Only files: the web gateway's recording task decides when.

use std::path::Path;

use tankerino_map_layers::assembled::{CellsError, MapGrid};

use crate::record::{Record, SnapshotJob, SnapshotMeta};

/// The record's folder inside the data directory.
pub const RECORD_DIR: &str = "state/web-gateway";
/// The record's file in that folder.
pub const RECORD_FILE: &str = "record.json";
/// Largest record file read back, bytes.
const MAX_RECORD_BYTES: u64 = 32 << 20;

/// Why a snapshot image could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// No snapshot has that ID.
    #[error("no map snapshot {0}")]
    Unknown(u64),
    /// Its file could not be read.
    #[error("cannot read map snapshot {id}: {source}")]
    Io {
        /// The snapshot.
        id: u64,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// Its file is not a cells image of its geometry.
    #[error("map snapshot {id} is damaged: {source}")]
    Damaged {
        /// The snapshot.
        id: u64,
        /// What is wrong with it.
        source: CellsError,
    },
}

/// Reads the record kept in `data_dir`, or an empty one when there is none
/// or it is unreadable (a damaged record is logged and replaced).
pub fn load_record(data_dir: &Path) -> Record {
    let path = data_dir.join(RECORD_DIR).join(RECORD_FILE);
    let too_big = std::fs::metadata(&path).is_ok_and(|m| m.len() > MAX_RECORD_BYTES);
    if too_big {
        tracing::warn!(path = %path.display(), "mission record too large; starting a new one");
        return Record::default();
    }
    match std::fs::read(&path) {
        Ok(bytes) => match serde_json::from_slice(&bytes) {
            Ok(record) => record,
            Err(error) => {
                tracing::warn!(path = %path.display(), %error, "mission record unreadable; starting a new one");
                Record::default()
            }
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Record::default(),
        Err(error) => {
            tracing::warn!(path = %path.display(), %error, "cannot read the mission record");
            Record::default()
        }
    }
}

/// Writes `record` as `record.json` in the record folder `dir` (made if
/// missing), atomically.
pub fn save_record(dir: &Path, record: &Record) -> std::io::Result<()> {
    let json = serde_json::to_vec(record).map_err(std::io::Error::other)?;
    std::fs::create_dir_all(dir)?;
    tankerino_map::write_atomic(&dir.join(RECORD_FILE), &json)
}

/// Writes the snapshot image `job` asks for into the record folder `dir`
/// (made if missing), atomically.
pub fn write_snapshot(dir: &Path, job: &SnapshotJob) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let png = job.map.to_cells_png().map_err(std::io::Error::other)?;
    tankerino_map::write_atomic(&dir.join(&job.file), &png)
}

/// Deletes the snapshot image `file` from the record folder `dir`; one
/// that is already gone is no error.
pub fn delete_snapshot(dir: &Path, file: &str) -> std::io::Result<()> {
    match std::fs::remove_file(dir.join(file)) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        other => other,
    }
}

/// Reads snapshot `meta` from the record folder `dir`.
pub fn read_snapshot(dir: &Path, meta: &SnapshotMeta) -> Result<MapGrid, SnapshotError> {
    let bytes = std::fs::read(dir.join(meta.file_name())).map_err(|source| SnapshotError::Io {
        id: meta.id,
        source,
    })?;
    MapGrid::from_cells_png(meta.geometry, &bytes).map_err(|source| SnapshotError::Damaged {
        id: meta.id,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{Observation, Recorder};
    use tankerino_ipc_types::TileHeader;
    use tankerino_map_layers::assembled::apply_tile;

    #[test]
    fn the_record_and_its_snapshots_read_back() {
        let data = tempfile::tempdir().unwrap();
        let dir = data.path().join(RECORD_DIR);
        let header = TileHeader {
            map_width: 3,
            map_height: 2,
            resolution: 0.1,
            width: 3,
            height: 2,
            ..TileHeader::default()
        };
        let mut map = None;
        apply_tile(&mut map, &header, &[1, 2, 0, 1 | 4, 1 | 8, 2]).unwrap();
        let mut recorder = Recorder::new(Record::default());
        let effects = recorder.observe(
            &Observation {
                map: map.clone(),
                ..Observation::default()
            },
            1.0,
            true,
        );
        let job = effects.write.expect("the first map is a snapshot");
        write_snapshot(&dir, &job).unwrap();
        save_record(&dir, recorder.record()).unwrap();

        let record = load_record(data.path());
        assert_eq!(&record, recorder.record());
        let grid = read_snapshot(&dir, &record.snapshots[0]).unwrap();
        let original = map.unwrap();
        assert_eq!(grid.counts(), original.counts());
        assert_eq!(
            grid.to_cells_png().unwrap(),
            original.to_cells_png().unwrap()
        );

        delete_snapshot(&dir, &job.file).unwrap();
        delete_snapshot(&dir, &job.file).unwrap();
        assert!(matches!(
            read_snapshot(&dir, &record.snapshots[0]),
            Err(SnapshotError::Io { id: 0, .. })
        ));
    }

    #[test]
    fn a_missing_or_damaged_record_reads_as_empty() {
        let data = tempfile::tempdir().unwrap();
        assert_eq!(load_record(data.path()), Record::default());
        let dir = data.path().join(RECORD_DIR);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(RECORD_FILE), b"{not json").unwrap();
        assert_eq!(load_record(data.path()), Record::default());
    }
}
