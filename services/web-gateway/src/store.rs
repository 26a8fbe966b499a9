//! Saved maps: the New Map page's create, upload and load, and the
//! dashboard's "save map".
//!
//! Each map is a folder `DATA_DIR/maps/NAME/` holding a ROS map_server pair
//! (`map.yaml` naming `map.png`, which `tankerino sim --map` reads, written
//! by [`write_map_server`]) and `meta.json` for the listing. A map is
//! written into a hidden temporary folder first (each file with
//! [`write_atomic`]) and renamed into place in one step, so a crash or a
//! refused upload leaves the saved maps as they were; a name that exists is
//! never overwritten. At most [`MAX_SAVED_MAPS`] maps are kept: one more is
//! refused ([`StoreError::Full`]) before anything is written.
//!
//! Names, blank maps and uploads follow [`tankerino_map::manage`]'s rules
//! (uploads are stored re-encoded, so what is saved is exactly what was
//! checked).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tankerino_map::manage::{check_name, write_map_server, ManageError, MAX_SAVED_MAPS};
use tankerino_map::{write_atomic, Cell, GridMap, MapError};

/// The saved maps' folder inside the data directory.
pub const MAPS_DIR: &str = "maps";
/// Largest `meta.json` read back, bytes.
const MAX_META_BYTES: u64 = 64 << 10;

/// Why a map was not saved or read.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The name is not 1 to 40 letters, digits, `-` or `_`, starting with a
    /// letter or digit ([`check_name`]).
    #[error("{}", ManageError::BadName)]
    BadName,
    /// A map of that name exists; it is not overwritten.
    #[error("a map named {0:?} exists already")]
    Exists(String),
    /// [`MAX_SAVED_MAPS`] maps are saved already.
    #[error("the limit of {MAX_SAVED_MAPS} saved maps is reached: remove a saved map to make room for another")]
    Full,
    /// No map of that name.
    #[error("no saved map named {0:?}")]
    NotFound(String),
    /// A size or resolution is out of range, or a part is missing.
    #[error("{0}")]
    Invalid(String),
    /// The upload is over a limit.
    #[error("{0}")]
    TooLarge(String),
    /// The map could not be decoded, or has no free cell.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The files could not be written or read.
    #[error("cannot store the map: {0}")]
    Io(#[from] std::io::Error),
}

impl From<ManageError> for StoreError {
    fn from(e: ManageError) -> Self {
        match e {
            ManageError::BadName => StoreError::BadName,
            ManageError::Invalid(m) => StoreError::Invalid(m),
            ManageError::TooLarge(m) => StoreError::TooLarge(m),
            ManageError::Map(e) => StoreError::Map(e),
            ManageError::Io { source, .. } => StoreError::Io(source),
        }
    }
}

/// What the listing shows of a saved map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedMap {
    /// The map's name (its folder).
    pub name: String,
    /// Width in cells.
    pub width: usize,
    /// Height in cells.
    pub height: usize,
    /// Metres per cell.
    pub resolution_m: f64,
    /// Width in metres.
    pub width_m: f64,
    /// Height in metres.
    pub height_m: f64,
    /// World position of the lower-left corner, metres.
    pub origin: [f64; 2],
    /// Free cells.
    pub free_cells: usize,
    /// Obstacle cells.
    pub occupied_cells: usize,
    /// Unknown cells.
    pub unknown_cells: usize,
    /// "created", "uploaded" or "mission".
    pub source: String,
    /// When it was saved, Unix seconds.
    pub saved_unix_s: u64,
}

impl SavedMap {
    /// The summary of `map`.
    pub fn of(name: &str, map: &GridMap, source: &str) -> Self {
        let count = |c: Cell| map.cells().iter().filter(|&&x| x == c).count();
        let (width_m, height_m) = map.size_m();
        Self {
            name: name.to_owned(),
            width: map.width(),
            height: map.height(),
            resolution_m: map.resolution(),
            width_m,
            height_m,
            origin: [map.origin().0, map.origin().1],
            free_cells: count(Cell::Free),
            occupied_cells: count(Cell::Occupied),
            unknown_cells: count(Cell::Unknown),
            source: source.to_owned(),
            saved_unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        }
    }
}

/// The saved maps in `DATA_DIR/maps/`.
#[derive(Debug, Clone)]
pub struct MapStore {
    dir: PathBuf,
}

/// Tells temporary folders of one process apart.
static NEXT_TMP: AtomicU64 = AtomicU64::new(0);
/// Held from counting the saved maps to renaming a new one into place, so
/// that saves at once cannot pass [`MAX_SAVED_MAPS`] together.
static PLACING: Mutex<()> = Mutex::new(());

fn sync_dir(path: &Path) {
    if let Ok(d) = std::fs::File::open(path) {
        let _ = d.sync_all();
    }
}

impl MapStore {
    /// The store of the data directory `data_dir`.
    pub fn new(data_dir: &Path) -> Self {
        Self {
            dir: data_dir.join(MAPS_DIR),
        }
    }

    /// The folder of the maps.
    #[cfg(test)]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The YAML file of map `name`, for `tankerino sim --map`.
    #[cfg(test)]
    pub fn yaml_path(&self, name: &str) -> PathBuf {
        self.dir.join(name).join("map.yaml")
    }

    /// How many maps are saved: the folders with a map's name, whether or
    /// not their files can be read.
    pub fn count(&self) -> usize {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return 0;
        };
        entries
            .flatten()
            .filter(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| check_name(n).is_ok())
                    && e.file_type().is_ok_and(|t| t.is_dir())
            })
            .count()
    }

    /// Refuses with [`StoreError::Full`] when [`MAX_SAVED_MAPS`] maps are
    /// saved, so a map is not made or decoded only to be refused.
    pub fn check_room(&self) -> Result<(), StoreError> {
        if self.count() >= MAX_SAVED_MAPS {
            Err(StoreError::Full)
        } else {
            Ok(())
        }
    }

    /// Whether a map could be saved as `name` now: refuses a bad name, a
    /// name that exists and, after those, a full store.
    pub fn check_new(&self, name: &str) -> Result<(), StoreError> {
        check_name(name)?;
        if self.dir.join(name).exists() {
            return Err(StoreError::Exists(name.to_owned()));
        }
        self.check_room()
    }

    /// Saves `map` as `name`; refuses what [`MapStore::check_new`] refuses.
    pub fn save(&self, name: &str, map: &GridMap, source: &str) -> Result<SavedMap, StoreError> {
        self.check_new(name)?;
        let target = self.dir.join(name);
        std::fs::create_dir_all(&self.dir)?;
        let meta = SavedMap::of(name, map, source);
        let tmp = self.dir.join(format!(
            ".tmp-{name}-{}-{}",
            std::process::id(),
            NEXT_TMP.fetch_add(1, Ordering::Relaxed)
        ));
        let written = (|| -> Result<(), StoreError> {
            std::fs::create_dir(&tmp)?;
            write_map_server(&tmp, "map", map)?;
            let json = serde_json::to_vec_pretty(&meta)
                .map_err(|e| StoreError::Io(std::io::Error::other(e)))?;
            write_atomic(&tmp.join("meta.json"), &json)?;
            let _placing = PLACING
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            self.check_room()?;
            // rename(2) of a folder onto an existing, non-empty one fails:
            // a map saved meanwhile under the same name is kept.
            std::fs::rename(&tmp, &target).map_err(|e| {
                if target.exists() {
                    StoreError::Exists(name.to_owned())
                } else {
                    StoreError::Io(e)
                }
            })?;
            sync_dir(&self.dir);
            Ok(())
        })();
        if written.is_err() {
            let _ = std::fs::remove_dir_all(&tmp);
        }
        written.map(|()| meta)
    }

    /// The saved maps, by name.
    pub fn list(&self) -> Vec<SavedMap> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut maps: Vec<SavedMap> = entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_str()?.to_owned();
                check_name(&name).ok()?;
                let meta = e.path().join("meta.json");
                if std::fs::metadata(&meta).ok()?.len() > MAX_META_BYTES {
                    return None;
                }
                let saved: SavedMap = serde_json::from_slice(&std::fs::read(meta).ok()?).ok()?;
                (saved.name == name).then_some(saved)
            })
            .collect();
        maps.sort_by(|a, b| a.name.cmp(&b.name));
        maps
    }

    /// The PNG image of map `name` (map_server colours).
    pub fn image(&self, name: &str) -> Result<Vec<u8>, StoreError> {
        check_name(name)?;
        let path = self.dir.join(name).join("map.png");
        match std::fs::read(&path) {
            Ok(bytes) => Ok(bytes),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                Err(StoreError::NotFound(name.to_owned()))
            }
            Err(e) => Err(StoreError::Io(e)),
        }
    }

    /// Removes temporary folders that a crash left behind.
    pub fn clean_up(&self) {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return;
        };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(".tmp-") {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::manage::blank;
    use tankerino_map::LoadLimits;

    #[test]
    fn saved_maps_load_with_the_map_crate_and_are_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let store = MapStore::new(dir.path());
        assert!(store.list().is_empty());
        let mut map = blank(2.0, 1.0, 0.1).unwrap();
        map.set(3, 4, Cell::Occupied);
        map.set(5, 5, Cell::Unknown);
        let saved = store.save("lawn", &map, "created").unwrap();
        assert_eq!(saved.free_cells, 198);
        let loaded =
            tankerino_map::load_map(&store.yaml_path("lawn"), 0.1, &LoadLimits::default()).unwrap();
        assert_eq!(loaded.cells(), map.cells());
        assert_eq!(store.list(), vec![saved.clone()]);
        assert!(store
            .image("lawn")
            .unwrap()
            .starts_with(b"\x89PNG\r\n\x1a\n"));

        let other = blank(1.0, 1.0, 0.1).unwrap();
        assert!(matches!(
            store.save("lawn", &other, "created"),
            Err(StoreError::Exists(_))
        ));
        assert!(matches!(
            store.save("../evil", &other, "created"),
            Err(StoreError::BadName)
        ));
        assert_eq!(store.list(), vec![saved], "nothing changed");
        assert!(matches!(store.image("nope"), Err(StoreError::NotFound(_))));
        let leftovers: Vec<_> = std::fs::read_dir(store.dir())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(leftovers, vec![std::ffi::OsString::from("lawn")]);
        assert_eq!(store.count(), 1);
        std::fs::create_dir(store.dir().join(".tmp-x-1-1")).unwrap();
        store.clean_up();
        assert!(!store.dir().join(".tmp-x-1-1").exists());
    }

    #[test]
    fn no_more_than_the_limit_of_maps_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        let store = MapStore::new(dir.path());
        let map = blank(0.1, 0.1, 0.1).unwrap();
        for i in 0..MAX_SAVED_MAPS {
            store.save(&format!("m{i:03}"), &map, "created").unwrap();
        }
        // A folder that is not a map's does not count.
        std::fs::create_dir(store.dir().join(".tmp-x-1-1")).unwrap();
        assert_eq!(store.count(), MAX_SAVED_MAPS);
        store.clean_up();
        let before = store.list();
        assert!(matches!(store.check_room(), Err(StoreError::Full)));
        let e = store.save("one-more", &map, "created").unwrap_err();
        assert!(matches!(e, StoreError::Full));
        assert!(e.to_string().contains(&MAX_SAVED_MAPS.to_string()), "{e}");
        assert!(matches!(
            store.save("m000", &map, "created"),
            Err(StoreError::Exists(_))
        ));
        assert_eq!(store.list(), before, "nothing changed");
        assert_eq!(
            std::fs::read_dir(store.dir()).unwrap().count(),
            MAX_SAVED_MAPS,
            "no temporary folder left"
        );
        std::fs::remove_dir_all(store.dir().join("m000")).unwrap();
        store.save("one-more", &map, "created").unwrap();
    }
}
