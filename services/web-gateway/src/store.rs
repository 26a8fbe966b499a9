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
//!
//! A saved garden is a folder `DATA_DIR/maps/NAME/` holding
//! [`GARDEN_FILE`], the owner's garden as CONTRACT.md's "Gardens" GeoJSON
//! (which `tankerino sim --map` and `tankerino plan --map` read), and,
//! once the owner picked the zones to mow, [`ZONES_FILE`], a JSON list of
//! zone names in the order to mow them. A garden is checked with
//! [`Garden::from_geojson`] before anything is written, and saved as it
//! was sent: a new one in a hidden temporary folder renamed into place,
//! a garden saved again under its name by [`write_atomic`] over its file
//! (so a crash leaves the old garden or the new one, never a mix). The
//! pick is checked against the garden when it is saved and again when it
//! is read, so a zone the garden no longer has is never given out. A
//! garden counts towards [`MAX_SAVED_MAPS`] like a map; a map's name is
//! never taken by a garden, nor a garden's by a map.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tankerino_garden::{Garden, GardenError, MAX_ZONES};
use tankerino_map::manage::{check_name, write_map_server, ManageError, MAX_SAVED_MAPS};
use tankerino_map::{write_atomic, Cell, GridMap, MapError};

use crate::garden::{read_garden_file, GardenFileError};

/// The saved maps' folder inside the data directory.
pub const MAPS_DIR: &str = "maps";
/// Largest `meta.json` read back, bytes.
const MAX_META_BYTES: u64 = 64 << 10;
/// The file of a saved garden inside its folder.
pub const GARDEN_FILE: &str = "garden.geojson";
/// The owner's pick of the zones to mow, beside [`GARDEN_FILE`].
pub const ZONES_FILE: &str = "zones.json";
/// Largest [`ZONES_FILE`] read back, bytes.
const MAX_ZONES_BYTES: u64 = 64 << 10;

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
    /// No garden of that name (there may be a raster map of it).
    #[error("no saved garden named {0:?}")]
    NoGarden(String),
    /// A raster map has the name a garden was to be saved as.
    #[error("a raster map named {0:?} exists already: save the garden under another name")]
    MapNamed(String),
    /// The garden is refused; the message names the feature.
    #[error(transparent)]
    Garden(#[from] GardenError),
    /// The pick of zones to mow is refused.
    #[error("{0}")]
    Zones(String),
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

impl From<GardenFileError> for StoreError {
    fn from(e: GardenFileError) -> Self {
        match e {
            GardenFileError::Io(e) => StoreError::Io(e),
            GardenFileError::Garden(e) => StoreError::Garden(e),
        }
    }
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

/// What the listing shows of a saved garden.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SavedGarden {
    /// The garden's name (its folder).
    pub name: String,
    /// Width of what the garden holds, metres.
    pub width_m: f64,
    /// Height of what the garden holds, metres.
    pub height_m: f64,
    /// The lower-left corner of what it holds, metres in its frame.
    pub origin: [f64; 2],
    /// Its zones' names, in the garden's order.
    pub zones: Vec<String>,
    /// The zones to mow, in order: the owner's pick, else all of them.
    pub mow: Vec<String>,
    /// Whether the owner picked the zones to mow.
    pub picked: bool,
    /// No-go areas.
    pub no_go_areas: usize,
    /// Obstacles.
    pub obstacles: usize,
    /// Walls.
    pub walls: usize,
    /// Passages.
    pub passages: usize,
    /// Whether it has a dock.
    pub dock: bool,
    /// When it was last saved, Unix seconds.
    pub saved_unix_s: u64,
}

impl SavedGarden {
    /// The summary of `garden` saved as `name`, with the zones to mow.
    fn of(name: &str, garden: &Garden, pick: ZonePick, saved_unix_s: u64) -> Self {
        let ((x0, y0), (x1, y1)) = garden.bounds();
        Self {
            name: name.to_owned(),
            width_m: x1 - x0,
            height_m: y1 - y0,
            origin: [x0, y0],
            zones: pick.zones,
            mow: pick.mow,
            picked: pick.picked,
            no_go_areas: garden.no_go.len(),
            obstacles: garden.obstacles.len(),
            walls: garden.walls.len(),
            passages: garden.passages.len(),
            dock: garden.dock.is_some(),
            saved_unix_s,
        }
    }
}

/// A saved garden's zones and the owner's pick of those to mow.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ZonePick {
    /// The garden's zones, in its order.
    pub zones: Vec<String>,
    /// The zones to mow, in the order to mow them: the owner's pick of the
    /// zones the garden has, else all of them.
    pub mow: Vec<String>,
    /// Whether the owner picked them ([`ZONES_FILE`] names at least one
    /// zone the garden has).
    pub picked: bool,
}

impl ZonePick {
    /// The pick `saved` (the file's list, if any) of `garden`'s zones:
    /// names the garden does not have, and repeats, are left out.
    fn of(garden: &Garden, saved: Option<Vec<String>>) -> Self {
        let zones: Vec<String> = garden.zones.iter().map(|z| z.name.clone()).collect();
        let mut mow: Vec<String> = Vec::new();
        for name in saved.unwrap_or_default() {
            if zones.contains(&name) && !mow.contains(&name) {
                mow.push(name);
            }
        }
        let picked = !mow.is_empty();
        if !picked {
            mow.clone_from(&zones);
        }
        Self { zones, mow, picked }
    }
}

/// A saved map or garden, as the listing shows it: its fields and
/// `"kind": "map"` or `"kind": "garden"`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Listed {
    /// A raster map.
    Map(SavedMap),
    /// An owner's garden.
    Garden(SavedGarden),
}

impl Listed {
    /// The name it is saved under.
    pub fn name(&self) -> &str {
        match self {
            Listed::Map(m) => &m.name,
            Listed::Garden(g) => &g.name,
        }
    }
}

/// Whether a garden was saved under a new name or over a garden.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GardenSave {
    /// A new garden.
    Created,
    /// A garden of that name was replaced.
    Replaced,
}

/// When a file was last changed, Unix seconds (0 when unknown).
fn modified_unix_s(path: &Path) -> u64 {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_secs())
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

    /// The saved maps and gardens, by name. A folder whose files cannot be
    /// read or are refused is left out.
    pub fn list(&self) -> Vec<Listed> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut maps: Vec<Listed> = entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_str()?.to_owned();
                check_name(&name).ok()?;
                if e.path().join(GARDEN_FILE).exists() {
                    return self.garden_summary(&name).ok().map(Listed::Garden);
                }
                let meta = e.path().join("meta.json");
                if std::fs::metadata(&meta).ok()?.len() > MAX_META_BYTES {
                    return None;
                }
                let saved: SavedMap = serde_json::from_slice(&std::fs::read(meta).ok()?).ok()?;
                (saved.name == name).then_some(Listed::Map(saved))
            })
            .collect();
        maps.sort_by(|a, b| a.name().cmp(b.name()));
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

    /// The folder of `name`, after its name is checked.
    fn folder(&self, name: &str) -> Result<PathBuf, StoreError> {
        check_name(name)?;
        Ok(self.dir.join(name))
    }

    /// Saves the garden `bytes` (GeoJSON) as `name`: checked with
    /// [`Garden::from_geojson`] first, then a new garden is placed as a
    /// folder and a garden of that name is replaced by
    /// [`write_atomic`]. Refuses a bad name, a garden that is refused (the
    /// error names the feature), a raster map's name, and a new garden
    /// when [`MAX_SAVED_MAPS`] are saved; nothing is written then.
    pub fn save_garden(
        &self,
        name: &str,
        bytes: &[u8],
    ) -> Result<(SavedGarden, GardenSave), StoreError> {
        let target = self.folder(name)?;
        let garden = Garden::from_geojson(bytes)?;
        std::fs::create_dir_all(&self.dir)?;
        // Held while the name is looked at and the garden written, so a
        // map and a garden, or two gardens, saved at once under one name
        // do not pass each other.
        let _placing = PLACING
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let how = if target.join(GARDEN_FILE).exists() {
            write_atomic(&target.join(GARDEN_FILE), bytes)?;
            GardenSave::Replaced
        } else if target.exists() {
            return Err(StoreError::MapNamed(name.to_owned()));
        } else {
            self.check_room()?;
            let tmp = self.dir.join(format!(
                ".tmp-{name}-{}-{}",
                std::process::id(),
                NEXT_TMP.fetch_add(1, Ordering::Relaxed)
            ));
            let written = (|| -> Result<(), StoreError> {
                std::fs::create_dir(&tmp)?;
                write_atomic(&tmp.join(GARDEN_FILE), bytes)?;
                std::fs::rename(&tmp, &target)?;
                sync_dir(&self.dir);
                Ok(())
            })();
            if written.is_err() {
                let _ = std::fs::remove_dir_all(&tmp);
            }
            written?;
            GardenSave::Created
        };
        let pick = ZonePick::of(&garden, self.saved_pick(&target));
        let saved = SavedGarden::of(
            name,
            &garden,
            pick,
            modified_unix_s(&target.join(GARDEN_FILE)),
        );
        Ok((saved, how))
    }

    /// The garden saved as `name`, read and checked: its file's bytes and
    /// the garden.
    fn read_garden(&self, name: &str) -> Result<(Vec<u8>, Garden), StoreError> {
        let path = self.folder(name)?.join(GARDEN_FILE);
        match read_garden_file(&path) {
            Err(GardenFileError::Io(e)) if e.kind() == std::io::ErrorKind::NotFound => {
                Err(StoreError::NoGarden(name.to_owned()))
            }
            other => Ok(other?),
        }
    }

    /// The GeoJSON text of the garden saved as `name`.
    pub fn garden(&self, name: &str) -> Result<Vec<u8>, StoreError> {
        self.read_garden(name).map(|(bytes, _)| bytes)
    }

    /// The listing's summary of the garden saved as `name`.
    pub fn garden_summary(&self, name: &str) -> Result<SavedGarden, StoreError> {
        let (_, garden) = self.read_garden(name)?;
        let folder = self.dir.join(name);
        let pick = ZonePick::of(&garden, self.saved_pick(&folder));
        Ok(SavedGarden::of(
            name,
            &garden,
            pick,
            modified_unix_s(&folder.join(GARDEN_FILE)),
        ))
    }

    /// The list in a garden folder's [`ZONES_FILE`], if it has one that
    /// reads.
    fn saved_pick(&self, folder: &Path) -> Option<Vec<String>> {
        let path = folder.join(ZONES_FILE);
        if std::fs::metadata(&path).ok()?.len() > MAX_ZONES_BYTES {
            return None;
        }
        serde_json::from_slice(&std::fs::read(path).ok()?).ok()
    }

    /// The zones of the garden saved as `name` and the owner's pick.
    pub fn zones(&self, name: &str) -> Result<ZonePick, StoreError> {
        let (_, garden) = self.read_garden(name)?;
        Ok(ZonePick::of(&garden, self.saved_pick(&self.dir.join(name))))
    }

    /// Saves the owner's pick of the zones to mow of the garden `name`, in
    /// the order to mow them, as its [`ZONES_FILE`]. Refuses an empty
    /// pick, a zone the garden does not have and a zone named twice;
    /// nothing is written then.
    pub fn save_zones(&self, name: &str, pick: &[String]) -> Result<ZonePick, StoreError> {
        let folder = self.folder(name)?;
        let _placing = PLACING
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let (_, garden) = self.read_garden(name)?;
        if pick.is_empty() {
            return Err(StoreError::Zones(
                "pick at least one zone to mow".to_owned(),
            ));
        }
        if pick.len() > MAX_ZONES {
            return Err(StoreError::Zones(format!(
                "{} zones picked, more than the {MAX_ZONES} a garden may have",
                pick.len()
            )));
        }
        for (i, zone) in pick.iter().enumerate() {
            if garden.zone(zone).is_none() {
                let known: Vec<&str> = garden.zones.iter().map(|z| z.name.as_str()).collect();
                return Err(StoreError::Zones(format!(
                    "the garden {name:?} has no zone `{}`; its zones are: {}",
                    zone.chars().take(64).collect::<String>(),
                    known.join(", ")
                )));
            }
            if pick[..i].contains(zone) {
                return Err(StoreError::Zones(format!("zone `{zone}` is picked twice")));
            }
        }
        let json = serde_json::to_vec_pretty(pick)
            .map_err(|e| StoreError::Io(std::io::Error::other(e)))?;
        write_atomic(&folder.join(ZONES_FILE), &json)?;
        Ok(ZonePick::of(&garden, Some(pick.to_vec())))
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
        assert_eq!(store.list(), vec![Listed::Map(saved.clone())]);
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
        assert_eq!(store.list(), vec![Listed::Map(saved)], "nothing changed");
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

    fn allotment() -> Vec<u8> {
        std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../../shared/maps/zoned/allotment_14x10.geojson"),
        )
        .unwrap()
    }

    /// The folder's entries, by name.
    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        names.sort();
        names
    }

    #[test]
    fn gardens_are_saved_as_sent_replaced_and_listed_beside_maps() {
        let dir = tempfile::tempdir().unwrap();
        let store = MapStore::new(dir.path());
        let text = allotment();
        let (saved, how) = store.save_garden("allot", &text).unwrap();
        assert_eq!(how, GardenSave::Created);
        assert_eq!(saved.zones, vec!["lawn".to_owned()]);
        assert_eq!(saved.mow, saved.zones);
        assert!(!saved.picked);
        assert_eq!((saved.no_go_areas, saved.obstacles, saved.walls), (3, 1, 1));
        assert_eq!(saved.origin, [0.0, 0.0]);
        assert!((saved.width_m - 14.0).abs() < 1e-9, "{saved:?}");
        assert_eq!(store.garden("allot").unwrap(), text, "saved as sent");
        assert_eq!(
            std::fs::read(store.dir().join("allot").join(GARDEN_FILE)).unwrap(),
            text
        );
        store
            .save("raster", &blank(1.0, 1.0, 0.1).unwrap(), "created")
            .unwrap();
        let kinds: Vec<_> = store
            .list()
            .iter()
            .map(|l| serde_json::to_value(l).unwrap()["kind"].clone())
            .collect();
        assert_eq!(kinds, vec!["garden", "map"]);

        // The pick of zones, checked against the garden.
        let pick = store.save_zones("allot", &["lawn".to_owned()]).unwrap();
        assert!(pick.picked);
        for bad in [
            vec![],
            vec!["lawn".to_owned(), "lawn".to_owned()],
            vec!["pond".to_owned()],
        ] {
            let e = store.save_zones("allot", &bad).unwrap_err();
            assert!(matches!(e, StoreError::Zones(_)), "{e}");
        }
        assert_eq!(
            store.zones("allot").unwrap(),
            pick,
            "a refused pick changes nothing"
        );
        assert!(matches!(
            store.save_zones("raster", &["lawn".to_owned()]),
            Err(StoreError::NoGarden(_))
        ));

        // Saved again under its name: replaced. A pick naming a zone the
        // garden no longer has is not given out.
        let renamed = String::from_utf8(text.clone())
            .unwrap()
            .replace("\"lawn\"", "\"grass\"");
        let (saved, how) = store.save_garden("allot", renamed.as_bytes()).unwrap();
        assert_eq!(how, GardenSave::Replaced);
        assert_eq!(saved.zones, vec!["grass".to_owned()]);
        assert!(!saved.picked, "{saved:?}");
        assert_eq!(store.garden("allot").unwrap(), renamed.as_bytes());

        // Refused: nothing written.
        let before = entries(store.dir());
        let broken = renamed.replace("\"grass\"", "\"bed 1\"");
        let e = store.save_garden("allot", broken.as_bytes()).unwrap_err();
        assert!(
            matches!(e, StoreError::Garden(GardenError::DuplicateName(_))),
            "{e}"
        );
        let e = store.save_garden("other", broken.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("bed 1"), "{e}");
        assert!(matches!(
            store.save_garden("raster", &text),
            Err(StoreError::MapNamed(_))
        ));
        assert!(matches!(
            store.save_garden("../evil", &text),
            Err(StoreError::BadName)
        ));
        assert_eq!(entries(store.dir()), before, "nothing written");
        assert_eq!(store.garden("allot").unwrap(), renamed.as_bytes());
        assert!(matches!(store.garden("nope"), Err(StoreError::NoGarden(_))));
    }
}
