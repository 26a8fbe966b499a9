//! Saved maps: the New Map page's create, upload and load, and the
//! dashboard's "save map".
//!
//! Each map is a folder `DATA_DIR/maps/NAME/` holding a ROS map_server pair
//! (`map.yaml` naming `map.png`, which `tankerino sim --map` reads) and
//! `meta.json` for the listing. A map is written into a hidden temporary
//! folder first (each file with [`write_atomic`]) and renamed into place in
//! one step, so a crash or a refused upload leaves the saved maps as they
//! were; a name that exists is never overwritten.
//!
//! Uploads are decoded with [`tankerino_map::parse_png`] and
//! [`MapYaml::parse`] under [`upload_limits`], with CONTRACT.md's pixel
//! rules, and stored re-encoded ([`tankerino_map::encode_png`]: free 254,
//! occupied 0, unknown 205), so what is saved is exactly what was checked.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tankerino_map::{
    encode_png, parse_png, write_atomic, Cell, GridMap, LoadLimits, MapError, MapYaml,
};

/// The saved maps' folder inside the data directory.
pub const MAPS_DIR: &str = "maps";
/// Largest uploaded file (PNG or YAML), bytes.
pub const MAX_UPLOAD_FILE: u64 = 8 << 20;
/// Largest map accepted, cells (a 400 m x 400 m lawn at 10 cm).
pub const MAX_CELLS: u64 = 16_000_000;
/// Longest map name.
pub const MAX_NAME: usize = 40;
/// Largest side of a created map, metres.
const MAX_SIDE_M: f64 = 1000.0;
/// Largest `meta.json` read back, bytes.
const MAX_META_BYTES: u64 = 64 << 10;

/// The limits uploads are decoded with.
pub fn upload_limits() -> LoadLimits {
    LoadLimits {
        max_file_bytes: MAX_UPLOAD_FILE,
        max_cells: MAX_CELLS,
    }
}

/// Why a map was not saved or read.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The name is not 1 to 40 letters, digits, `-` or `_`, starting with a
    /// letter or digit.
    #[error("map name must be 1 to {MAX_NAME} letters, digits, '-' or '_', starting with a letter or digit")]
    BadName,
    /// A map of that name exists; it is not overwritten.
    #[error("a map named {0:?} exists already")]
    Exists(String),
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

/// Checks a map name.
pub fn check_name(name: &str) -> Result<(), StoreError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        && name.as_bytes()[0].is_ascii_alphanumeric();
    if ok {
        Ok(())
    } else {
        Err(StoreError::BadName)
    }
}

/// A blank lawn (every cell free) of `width_m` x `height_m` at
/// `resolution_cm` centimetres per cell, as the thesis' "create a new map".
pub fn blank_map(width_m: f64, height_m: f64, resolution_cm: f64) -> Result<GridMap, StoreError> {
    let side = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 && v <= MAX_SIDE_M {
            Ok(v)
        } else {
            Err(StoreError::Invalid(format!(
                "{what} must be more than 0 and at most {MAX_SIDE_M} metres"
            )))
        }
    };
    let (w, h) = (side(width_m, "width")?, side(height_m, "height")?);
    if !(resolution_cm.is_finite() && (1.0..=100.0).contains(&resolution_cm)) {
        return Err(StoreError::Invalid(
            "resolution must be between 1 and 100 cm per cell".into(),
        ));
    }
    let res = resolution_cm / 100.0;
    let cells = |m: f64| ((m / res).round() as u64).max(1);
    let (cw, ch) = (cells(w), cells(h));
    if cw * ch > MAX_CELLS {
        return Err(StoreError::TooLarge(format!(
            "{cw} x {ch} cells; the limit is {MAX_CELLS} cells"
        )));
    }
    Ok(GridMap::new(
        cw as usize,
        ch as usize,
        res,
        (0.0, 0.0),
        Cell::Free,
    ))
}

/// What an upload holds: the map file (a PNG or a map YAML), the image the
/// YAML names, and the resolution a bare PNG has.
#[derive(Debug, Default)]
pub struct Upload {
    /// The PNG image or the YAML text.
    pub map: Vec<u8>,
    /// The PNG a YAML names (its `image` field is not followed: the image
    /// comes with the upload).
    pub image: Option<Vec<u8>>,
    /// Centimetres per pixel of a bare PNG (default 10).
    pub resolution_cm: Option<f64>,
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

/// Decodes an upload with CONTRACT.md's rules and [`upload_limits`].
pub fn decode_upload(upload: &Upload) -> Result<GridMap, StoreError> {
    let limits = upload_limits();
    let check_size = |bytes: &[u8], what: &str| {
        if bytes.len() as u64 > limits.max_file_bytes {
            Err(StoreError::TooLarge(format!(
                "{what} is {} bytes; the limit is {}",
                bytes.len(),
                limits.max_file_bytes
            )))
        } else {
            Ok(())
        }
    };
    if upload.map.is_empty() {
        return Err(StoreError::Invalid("the upload has no map file".into()));
    }
    check_size(&upload.map, "the map file")?;
    if upload.map.starts_with(PNG_MAGIC) {
        let resolution_cm = upload.resolution_cm.unwrap_or(10.0);
        if !(resolution_cm.is_finite() && (1.0..=100.0).contains(&resolution_cm)) {
            return Err(StoreError::Invalid(
                "resolution must be between 1 and 100 cm per pixel".into(),
            ));
        }
        let yaml = MapYaml::for_png("upload.png", resolution_cm / 100.0);
        return Ok(parse_png(&upload.map, &yaml, &limits)?);
    }
    let text = std::str::from_utf8(&upload.map)
        .ok()
        .filter(|t| t.lines().any(|l| l.trim_start().starts_with("image")))
        .ok_or_else(|| StoreError::Map(MapError::UnknownFormat(PathBuf::from("upload"))))?;
    let yaml = MapYaml::parse(text)?;
    if yaml.origin[2] != 0.0 {
        return Err(StoreError::Invalid(
            "a rotated map (origin yaw other than 0) is not supported".into(),
        ));
    }
    let image = upload.image.as_deref().ok_or_else(|| {
        StoreError::Invalid(format!(
            "the YAML names the image {}: upload it too",
            yaml.image.display()
        ))
    })?;
    check_size(image, "the image")?;
    if !image.starts_with(PNG_MAGIC) {
        return Err(StoreError::Map(MapError::BadPng(
            "the image is not a PNG".into(),
        )));
    }
    Ok(parse_png(image, &yaml, &limits)?)
}

/// The saved maps in `DATA_DIR/maps/`.
#[derive(Debug, Clone)]
pub struct MapStore {
    dir: PathBuf,
}

/// Tells temporary folders of one process apart.
static NEXT_TMP: AtomicU64 = AtomicU64::new(0);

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
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The YAML file of map `name`, for `tankerino sim --map`.
    #[cfg(test)]
    pub fn yaml_path(&self, name: &str) -> PathBuf {
        self.dir.join(name).join("map.yaml")
    }

    /// Saves `map` as `name`; refuses a name that exists.
    pub fn save(&self, name: &str, map: &GridMap, source: &str) -> Result<SavedMap, StoreError> {
        check_name(name)?;
        let target = self.dir.join(name);
        if target.exists() {
            return Err(StoreError::Exists(name.to_owned()));
        }
        std::fs::create_dir_all(&self.dir)?;
        let meta = SavedMap::of(name, map, source);
        let tmp = self.dir.join(format!(
            ".tmp-{name}-{}-{}",
            std::process::id(),
            NEXT_TMP.fetch_add(1, Ordering::Relaxed)
        ));
        let written = (|| -> Result<(), StoreError> {
            std::fs::create_dir(&tmp)?;
            write_atomic(&tmp.join("map.png"), &encode_png(map))?;
            write_atomic(
                &tmp.join("map.yaml"),
                MapYaml::for_map(map, "map.png").to_text().as_bytes(),
            )?;
            let json = serde_json::to_vec_pretty(&meta)
                .map_err(|e| StoreError::Io(std::io::Error::other(e)))?;
            write_atomic(&tmp.join("meta.json"), &json)?;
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

    fn gray_png(w: u32, h: u32, pixels: &[u8]) -> Vec<u8> {
        tankerino_map::encode_gray8(w, h, pixels).unwrap()
    }

    /// CRC-32 (IEEE), for patching a PNG chunk.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xedb8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// `png` with its header claiming `w` x `h` pixels (CRC fixed).
    fn with_size(png: &[u8], w: u32, h: u32) -> Vec<u8> {
        let mut out = png.to_vec();
        // Signature (8), length (4), "IHDR" (4), width, height, ...
        out[16..20].copy_from_slice(&w.to_be_bytes());
        out[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&out[12..29]);
        out[29..33].copy_from_slice(&crc.to_be_bytes());
        out
    }

    #[test]
    fn names_are_checked() {
        for good in ["garden", "Home_2", "a", &"x".repeat(MAX_NAME)] {
            assert!(check_name(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "-x",
            "../x",
            "a/b",
            "a b",
            ".tmp",
            &"x".repeat(MAX_NAME + 1),
            "é",
        ] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn blank_maps_have_the_asked_size() {
        let m = blank_map(3.0, 2.0, 10.0).unwrap();
        assert_eq!((m.width(), m.height()), (30, 20));
        assert_eq!(m.free_cells(), 600);
        assert!((m.resolution() - 0.1).abs() < 1e-12);
        assert!(blank_map(0.0, 2.0, 10.0).is_err());
        assert!(blank_map(f64::NAN, 2.0, 10.0).is_err());
        assert!(blank_map(3.0, 2.0, 0.5).is_err());
        assert!(matches!(
            blank_map(1000.0, 1000.0, 1.0),
            Err(StoreError::TooLarge(_))
        ));
    }

    #[test]
    fn uploads_follow_the_pixel_rules() {
        // white free, black occupied, mid grey unknown; top row first.
        let png = gray_png(3, 2, &[255, 0, 128, 254, 254, 254]);
        let m = decode_upload(&Upload {
            map: png.clone(),
            resolution_cm: Some(5.0),
            ..Upload::default()
        })
        .unwrap();
        assert_eq!((m.width(), m.height()), (3, 2));
        assert!((m.resolution() - 0.05).abs() < 1e-12);
        assert_eq!(m.get(0, 1), Cell::Free);
        assert_eq!(m.get(1, 1), Cell::Occupied);
        assert_eq!(m.get(2, 1), Cell::Unknown);
        assert_eq!(m.get(2, 0), Cell::Free);

        let yaml = "image: garden.png\nresolution: 0.2\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n";
        let m = decode_upload(&Upload {
            map: yaml.as_bytes().to_vec(),
            image: Some(png.clone()),
            resolution_cm: None,
        })
        .unwrap();
        assert_eq!(m.origin(), (1.0, 2.0));
        assert!((m.resolution() - 0.2).abs() < 1e-12);

        let refused = |u: Upload| decode_upload(&u).unwrap_err();
        assert!(matches!(
            refused(Upload {
                map: yaml.as_bytes().to_vec(),
                ..Upload::default()
            }),
            StoreError::Invalid(_)
        ));
        assert!(matches!(
            refused(Upload {
                map: b"hello".to_vec(),
                ..Upload::default()
            }),
            StoreError::Map(MapError::UnknownFormat(_))
        ));
        let mut broken = png.clone();
        broken.truncate(30);
        assert!(matches!(
            refused(Upload {
                map: broken,
                ..Upload::default()
            }),
            StoreError::Map(MapError::BadPng(_))
        ));
        assert!(matches!(
            refused(Upload {
                map: gray_png(2, 1, &[0, 0]),
                ..Upload::default()
            }),
            StoreError::Map(MapError::NoFreeCell)
        ));
        assert!(matches!(
            refused(Upload {
                map: b"image: x.png\nresolution: 0.1\norigin: [0, 0, 1.5]\n".to_vec(),
                image: Some(png.clone()),
                ..Upload::default()
            }),
            StoreError::Invalid(_)
        ));
        assert!(matches!(
            refused(Upload {
                map: png.clone(),
                resolution_cm: Some(0.0),
                ..Upload::default()
            }),
            StoreError::Invalid(_)
        ));
        // A header claiming a huge image is refused before decoding.
        let huge = with_size(&png, 5000, 5000);
        assert!(matches!(
            refused(Upload {
                map: huge,
                ..Upload::default()
            }),
            StoreError::Map(MapError::TooLarge(_))
        ));
        assert!(matches!(
            refused(Upload {
                map: vec![0; MAX_UPLOAD_FILE as usize + 1],
                ..Upload::default()
            }),
            StoreError::TooLarge(_)
        ));
    }

    #[test]
    fn saved_maps_load_with_the_map_crate_and_are_never_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let store = MapStore::new(dir.path());
        assert!(store.list().is_empty());
        let mut map = blank_map(2.0, 1.0, 10.0).unwrap();
        map.set(3, 4, Cell::Occupied);
        map.set(5, 5, Cell::Unknown);
        let saved = store.save("lawn", &map, "created").unwrap();
        assert_eq!(saved.free_cells, 198);
        let loaded =
            tankerino_map::load_map(&store.yaml_path("lawn"), 0.1, &LoadLimits::default()).unwrap();
        assert_eq!(loaded.cells(), map.cells());
        assert_eq!(store.list(), vec![saved.clone()]);
        assert!(store.image("lawn").unwrap().starts_with(PNG_MAGIC));

        let other = blank_map(1.0, 1.0, 10.0).unwrap();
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
        std::fs::create_dir(store.dir().join(".tmp-x-1-1")).unwrap();
        store.clean_up();
        assert!(!store.dir().join(".tmp-x-1-1").exists());
    }
}
