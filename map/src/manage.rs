//! Map handling as the thesis' New Map page offers it, under one set of
//! rules for whoever keeps maps (the web gateway's saved maps): map names,
//! blank maps, uploaded maps checked before anything is kept, and a map
//! written as a ROS map_server pair.
//!
//! - [`check_name`]: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `-` and
//!   `_`, starting with a letter or digit, so a name is a plain file or
//!   folder name.
//! - [`blank`]: a lawn of `width x height` metres (each side at most
//!   [`MAX_SIDE_M`]) at 1 to 100 cm per cell, every cell free; the edge of
//!   the grid is the lawn's edge (a fence), as everywhere.
//! - [`decode_upload`]: decodes an uploaded PNG (with a resolution) or a
//!   ROS map YAML with its image, under [`upload_limits`] checked before
//!   any pixel is decoded, with CONTRACT.md's pixel rules
//!   ([`crate::parse_png`]); a YAML's numbers are checked as a PNG's and a
//!   created map's are: a resolution of [`MIN_RESOLUTION_M`] to
//!   [`MAX_RESOLUTION_M`], an origin within [`MAX_ORIGIN_M`] of 0, every
//!   value finite; a rotated map or one without a free cell is refused.
//! - [`write_map_server`]: `DIR/STEM.png` ([`crate::encode_png`]: free 254,
//!   occupied 0, unknown 205) and then `DIR/STEM.yaml` naming it, each with
//!   [`crate::write_atomic`], so the YAML never names a missing image.
//!
//! Maps made or uploaded here are at most [`MAX_NEW_MAP_CELLS`] cells,
//! below the system's [`crate::MAX_CELLS`]: every map accepted here loads
//! and is sent everywhere. A keeper of maps makes, checks or uploads at
//! most [`MAX_MAPS_IN_PROGRESS`] maps at once, so the maps in its memory
//! stay within a Raspberry Pi's, and keeps at most [`MAX_SAVED_MAPS`], so
//! its folder stays within the SD card.

use std::path::{Path, PathBuf};

use crate::{encode_png, parse_png, write_atomic, Cell, GridMap, LoadLimits, MapError, MapYaml};

/// Default resolution of a new or uploaded map, metres per cell (10 cm = 1 px).
pub const DEFAULT_RESOLUTION_M: f64 = 0.10;
/// Longest map name.
pub const MAX_NAME_LEN: usize = 40;
/// Largest side of a created map, metres.
pub const MAX_SIDE_M: f64 = 1000.0;
/// Finest resolution of a created or uploaded map, metres per cell (1 cm).
pub const MIN_RESOLUTION_M: f64 = 0.01;
/// Coarsest resolution of a created or uploaded map, metres per cell (1 m).
pub const MAX_RESOLUTION_M: f64 = 1.0;
/// Largest uploaded file (PNG or YAML), bytes.
pub const MAX_UPLOAD_FILE: u64 = 8 << 20;
/// Largest map created or uploaded, cells (a 400 m x 400 m lawn at 10 cm).
pub const MAX_NEW_MAP_CELLS: u64 = 16_000_000;
/// Farthest an uploaded map's origin may lie from the world's origin, along
/// x and along y, metres (100 km).
pub const MAX_ORIGIN_M: f64 = 100_000.0;
/// Maps created, checked, uploaded or saved at once at most: the rest are
/// refused while these are in progress (each may hold a map of
/// [`MAX_NEW_MAP_CELLS`] cells and its encoded image).
pub const MAX_MAPS_IN_PROGRESS: usize = 2;
/// Saved maps kept at most: another is refused until one is removed.
pub const MAX_SAVED_MAPS: usize = 100;

const _: () = assert!(MAX_NEW_MAP_CELLS <= crate::MAX_CELLS);

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The limits uploads are decoded with.
pub fn upload_limits() -> LoadLimits {
    LoadLimits {
        max_file_bytes: MAX_UPLOAD_FILE,
        max_cells: MAX_NEW_MAP_CELLS,
    }
}

/// Why a map was not made, accepted or written.
#[derive(Debug, thiserror::Error)]
pub enum ManageError {
    /// The name is not 1 to [`MAX_NAME_LEN`] letters, digits, `-` or `_`
    /// starting with a letter or digit.
    #[error("map name must be 1 to {MAX_NAME_LEN} letters, digits, '-' or '_', starting with a letter or digit")]
    BadName,
    /// A size or resolution is out of range, or a part of an upload is
    /// missing or unsupported.
    #[error("{0}")]
    Invalid(String),
    /// The map or a file is over a limit.
    #[error("{0}")]
    TooLarge(String),
    /// The map could not be decoded, or has no free cell.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

/// Checks a map name: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `-`,
/// `_`, starting with a letter or digit.
pub fn check_name(name: &str) -> Result<(), ManageError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        && name.as_bytes()[0].is_ascii_alphanumeric();
    if ok {
        Ok(())
    } else {
        Err(ManageError::BadName)
    }
}

/// Whether `resolution_m` is one a new map may have.
fn resolution_ok(resolution_m: f64) -> bool {
    resolution_m.is_finite() && (MIN_RESOLUTION_M..=MAX_RESOLUTION_M).contains(&resolution_m)
}

/// A blank lawn (every cell free) of `width_m` x `height_m` at
/// `resolution_m` metres per cell, as the thesis' "create a new map". Each
/// side is rounded to the nearest whole number of cells, at least one.
pub fn blank(width_m: f64, height_m: f64, resolution_m: f64) -> Result<GridMap, ManageError> {
    let side = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 && v <= MAX_SIDE_M {
            Ok(v)
        } else {
            Err(ManageError::Invalid(format!(
                "{what} must be more than 0 and at most {MAX_SIDE_M} metres"
            )))
        }
    };
    let (w, h) = (side(width_m, "width")?, side(height_m, "height")?);
    if !resolution_ok(resolution_m) {
        return Err(ManageError::Invalid(
            "resolution must be between 1 and 100 cm per cell".into(),
        ));
    }
    let cells = |m: f64| ((m / resolution_m).round() as u64).max(1);
    let (cw, ch) = (cells(w), cells(h));
    if cw * ch > MAX_NEW_MAP_CELLS {
        return Err(ManageError::TooLarge(format!(
            "{cw} x {ch} cells; the limit is {MAX_NEW_MAP_CELLS} cells"
        )));
    }
    Ok(GridMap::new(
        cw as usize,
        ch as usize,
        resolution_m,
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
    /// Metres per pixel of a bare PNG (default [`DEFAULT_RESOLUTION_M`]).
    pub resolution_m: Option<f64>,
}

/// Decodes an upload with CONTRACT.md's pixel rules under
/// [`upload_limits`]: file sizes first, then the image header, then the
/// pixels; a YAML must come with its image and have no yaw.
pub fn decode_upload(upload: &Upload) -> Result<GridMap, ManageError> {
    let limits = upload_limits();
    let check_size = |bytes: &[u8], what: &str| {
        if bytes.len() as u64 > limits.max_file_bytes {
            Err(ManageError::TooLarge(format!(
                "{what} is {} bytes; the limit is {}",
                bytes.len(),
                limits.max_file_bytes
            )))
        } else {
            Ok(())
        }
    };
    if upload.map.is_empty() {
        return Err(ManageError::Invalid("the upload has no map file".into()));
    }
    check_size(&upload.map, "the map file")?;
    if upload.map.starts_with(PNG_MAGIC) {
        let resolution_m = upload.resolution_m.unwrap_or(DEFAULT_RESOLUTION_M);
        if !resolution_ok(resolution_m) {
            return Err(ManageError::Invalid(
                "resolution must be between 1 and 100 cm per pixel".into(),
            ));
        }
        let yaml = MapYaml::for_png("upload.png", resolution_m);
        return Ok(parse_png(&upload.map, &yaml, &limits)?);
    }
    let text = std::str::from_utf8(&upload.map)
        .ok()
        .filter(|t| t.lines().any(|l| l.trim_start().starts_with("image")))
        .ok_or_else(|| MapError::UnknownFormat(PathBuf::from("upload")))?;
    let yaml = MapYaml::parse(text)?;
    check_yaml(&yaml)?;
    let image = upload.image.as_deref().ok_or_else(|| {
        ManageError::Invalid(format!(
            "the YAML names the image {}: upload it too",
            yaml.image.display()
        ))
    })?;
    check_size(image, "the image")?;
    if !image.starts_with(PNG_MAGIC) {
        return Err(MapError::BadPng("the image is not a PNG".into()).into());
    }
    Ok(parse_png(image, &yaml, &limits)?)
}

/// Checks the numbers of an uploaded map YAML as a PNG's and a created
/// map's are checked: every value finite, the resolution
/// [`MIN_RESOLUTION_M`] to [`MAX_RESOLUTION_M`], the origin within
/// [`MAX_ORIGIN_M`] along each axis, no yaw. The error names the field.
fn check_yaml(yaml: &MapYaml) -> Result<(), ManageError> {
    let invalid = |m: String| Err(ManageError::Invalid(m));
    for (field, v) in [
        ("resolution", yaml.resolution),
        ("origin x", yaml.origin[0]),
        ("origin y", yaml.origin[1]),
        ("origin yaw", yaml.origin[2]),
        ("occupied_thresh", yaml.occupied_thresh),
        ("free_thresh", yaml.free_thresh),
    ] {
        if !v.is_finite() {
            return invalid(format!("the YAML's {field} {v:?} is not a finite number"));
        }
    }
    if !resolution_ok(yaml.resolution) {
        return invalid(format!(
            "the YAML's resolution {:?} must be between {MIN_RESOLUTION_M} and {MAX_RESOLUTION_M} \
             metres per pixel (1 to 100 cm)",
            yaml.resolution
        ));
    }
    for (field, v) in [("origin x", yaml.origin[0]), ("origin y", yaml.origin[1])] {
        if v.abs() > MAX_ORIGIN_M {
            return invalid(format!(
                "the YAML's {field} {v:?} must be within {MAX_ORIGIN_M} metres of 0"
            ));
        }
    }
    if yaml.origin[2] != 0.0 {
        return invalid("a rotated map (origin yaw other than 0) is not supported".into());
    }
    Ok(())
}

/// Writes `map` as the map_server pair `dir/STEM.png` and `dir/STEM.yaml`
/// (the image first, each file atomically), what `tankerino sim --map` and
/// ROS tools read. `stem` is a plain file name without extension. Returns
/// the YAML's path.
pub fn write_map_server(dir: &Path, stem: &str, map: &GridMap) -> Result<PathBuf, ManageError> {
    let write = |path: PathBuf, bytes: &[u8]| {
        write_atomic(&path, bytes)
            .map(|()| path.clone())
            .map_err(|source| ManageError::Io { path, source })
    };
    let image = format!("{stem}.png");
    write(dir.join(&image), &encode_png(map))?;
    let yaml = MapYaml::for_map(map, image).to_text();
    write(dir.join(format!("{stem}.yaml")), yaml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{encode_gray8, load_map};

    fn gray_png(w: u32, h: u32, pixels: &[u8]) -> Vec<u8> {
        encode_gray8(w, h, pixels).unwrap()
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
        for good in [
            "garden",
            "Home_2",
            "a",
            "back_yard-2",
            &"x".repeat(MAX_NAME_LEN),
        ] {
            assert!(check_name(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "-x",
            "_x",
            "../x",
            "a/b",
            "a b",
            ".tmp",
            &"x".repeat(MAX_NAME_LEN + 1),
            "é",
        ] {
            assert!(
                matches!(check_name(bad), Err(ManageError::BadName)),
                "{bad}"
            );
        }
    }

    #[test]
    fn blank_maps_have_the_asked_size_all_lawn() {
        let m = blank(3.0, 2.0, 0.1).unwrap();
        assert_eq!((m.width(), m.height()), (30, 20));
        assert_eq!(m.free_cells(), 600);
        assert_eq!(m.get(-1, 0), Cell::Occupied, "the edge is a fence");
        assert!((m.resolution() - 0.1).abs() < 1e-12);
        assert_eq!(blank(0.01, 0.01, 0.1).unwrap().free_cells(), 1);
        assert!(blank(0.0, 2.0, 0.1).is_err());
        assert!(blank(f64::NAN, 2.0, 0.1).is_err());
        assert!(blank(MAX_SIDE_M + 1.0, 2.0, 0.1).is_err());
        assert!(matches!(
            blank(3.0, 2.0, 0.005),
            Err(ManageError::Invalid(_))
        ));
        assert!(blank(3.0, 2.0, -0.1).is_err());
        assert!(blank(3.0, 2.0, 1.5).is_err());
        assert!(matches!(
            blank(1000.0, 1000.0, 0.01),
            Err(ManageError::TooLarge(_))
        ));
    }

    #[test]
    fn uploads_follow_the_pixel_rules() {
        // white free, black occupied, mid grey unknown; top row first.
        let png = gray_png(3, 2, &[255, 0, 128, 254, 254, 254]);
        let m = decode_upload(&Upload {
            map: png.clone(),
            resolution_m: Some(0.05),
            ..Upload::default()
        })
        .unwrap();
        assert_eq!((m.width(), m.height()), (3, 2));
        assert!((m.resolution() - 0.05).abs() < 1e-12);
        assert_eq!(m.get(0, 1), Cell::Free);
        assert_eq!(m.get(1, 1), Cell::Occupied);
        assert_eq!(m.get(2, 1), Cell::Unknown);
        assert_eq!(m.get(2, 0), Cell::Free);
        let default = decode_upload(&Upload {
            map: png.clone(),
            ..Upload::default()
        })
        .unwrap();
        assert_eq!(default.resolution(), DEFAULT_RESOLUTION_M);

        let yaml = "image: garden.png\nresolution: 0.2\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n";
        let m = decode_upload(&Upload {
            map: yaml.as_bytes().to_vec(),
            image: Some(png.clone()),
            resolution_m: None,
        })
        .unwrap();
        assert_eq!(m.origin(), (1.0, 2.0));
        assert!((m.resolution() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn bad_uploads_are_refused_with_a_clear_error() {
        let png = gray_png(3, 2, &[255, 0, 128, 254, 254, 254]);
        let yaml = "image: garden.png\nresolution: 0.2\n";
        let refused = |u: Upload| decode_upload(&u).unwrap_err();
        assert!(matches!(
            refused(Upload::default()),
            ManageError::Invalid(_)
        ));
        let e = refused(Upload {
            map: yaml.as_bytes().to_vec(),
            ..Upload::default()
        });
        assert!(matches!(e, ManageError::Invalid(_)) && e.to_string().contains("garden.png"));
        assert!(matches!(
            refused(Upload {
                map: b"hello".to_vec(),
                ..Upload::default()
            }),
            ManageError::Map(MapError::UnknownFormat(_))
        ));
        let mut broken = png.clone();
        broken.truncate(30);
        assert!(matches!(
            refused(Upload {
                map: broken,
                ..Upload::default()
            }),
            ManageError::Map(MapError::BadPng(_))
        ));
        assert!(matches!(
            refused(Upload {
                map: yaml.as_bytes().to_vec(),
                image: Some(b"GIF89a".to_vec()),
                ..Upload::default()
            }),
            ManageError::Map(MapError::BadPng(_))
        ));
        assert!(matches!(
            refused(Upload {
                map: gray_png(2, 1, &[0, 0]),
                ..Upload::default()
            }),
            ManageError::Map(MapError::NoFreeCell)
        ));
        assert!(matches!(
            refused(Upload {
                map: b"image: x.png\nresolution: 0.1\norigin: [0, 0, 1.5]\n".to_vec(),
                image: Some(png.clone()),
                ..Upload::default()
            }),
            ManageError::Invalid(_)
        ));
        assert!(matches!(
            refused(Upload {
                map: png.clone(),
                resolution_m: Some(0.0),
                ..Upload::default()
            }),
            ManageError::Invalid(_)
        ));
        // A header claiming a huge image is refused before decoding.
        assert!(matches!(
            refused(Upload {
                map: with_size(&png, 5000, 5000),
                ..Upload::default()
            }),
            ManageError::Map(MapError::TooLarge(_))
        ));
        assert!(matches!(
            refused(Upload {
                map: vec![0; MAX_UPLOAD_FILE as usize + 1],
                ..Upload::default()
            }),
            ManageError::TooLarge(_)
        ));
        assert!(matches!(
            refused(Upload {
                map: yaml.as_bytes().to_vec(),
                image: Some(vec![0x89; MAX_UPLOAD_FILE as usize + 1]),
                ..Upload::default()
            }),
            ManageError::TooLarge(_)
        ));
    }

    #[test]
    fn yaml_uploads_have_the_resolution_and_origin_rules_of_a_png() {
        let png = gray_png(3, 2, &[255, 0, 128, 254, 254, 254]);
        let upload = |yaml: &str| Upload {
            map: yaml.as_bytes().to_vec(),
            image: Some(png.clone()),
            resolution_m: None,
        };
        let yaml = |resolution: &str, origin: &str| {
            format!("image: g.png\nresolution: {resolution}\norigin: [{origin}]\nnegate: 0\n")
        };
        // The limits themselves are accepted.
        for (resolution, origin) in [
            ("0.01", "0, 0, 0"),
            ("1.0", "100000, -100000, 0"),
            ("0.1", "-100000, 100000, 0.0"),
        ] {
            let m = decode_upload(&upload(&yaml(resolution, origin))).unwrap();
            assert_eq!(m.width(), 3, "{resolution} {origin}");
        }
        // Out of range: refused with the field's name.
        for (resolution, origin, field) in [
            ("1e-300", "0, 0, 0", "resolution"),
            ("0.005", "0, 0, 0", "resolution"),
            ("1.5", "0, 0, 0", "resolution"),
            ("0.1", "1e308, 0, 0", "origin x"),
            ("0.1", "0, -1e308, 0", "origin y"),
            ("0.1", "100000.5, 0, 0", "origin x"),
        ] {
            let e = decode_upload(&upload(&yaml(resolution, origin))).unwrap_err();
            assert!(
                matches!(e, ManageError::Invalid(_)) && e.to_string().contains(field),
                "{resolution} {origin}: {e}"
            );
        }
        // NaN and infinities, however spelled, are refused.
        for (resolution, origin) in [
            ("nan", "0, 0, 0"),
            ("NaN", "0, 0, 0"),
            (".nan", "0, 0, 0"),
            ("inf", "0, 0, 0"),
            ("0.1", "inf, 0, 0"),
            ("0.1", "0, -inf, 0"),
            ("0.1", "1e400, 0, 0"),
            ("0.1", "0, 0, nan"),
            ("0.1", "0, 0, .inf"),
        ] {
            assert!(
                decode_upload(&upload(&yaml(resolution, origin))).is_err(),
                "{resolution} {origin}"
            );
        }
        for thresh in [
            "occupied_thresh: nan",
            "free_thresh: NaN",
            "occupied_thresh: inf",
        ] {
            let text = format!("{}{thresh}\n", yaml("0.1", "0, 0, 0"));
            assert!(decode_upload(&upload(&text)).is_err(), "{thresh}");
        }
        // The check itself refuses a non-finite value in any field, whatever
        // the YAML parser lets through.
        let good = MapYaml::for_png("g.png", 0.1);
        assert!(check_yaml(&good).is_ok());
        for (field, set) in [
            (
                "resolution",
                (|y: &mut MapYaml| y.resolution = f64::NAN) as fn(&mut MapYaml),
            ),
            ("origin x", |y| y.origin[0] = f64::INFINITY),
            ("origin y", |y| y.origin[1] = f64::NAN),
            ("origin yaw", |y| y.origin[2] = f64::NAN),
            ("occupied_thresh", |y| y.occupied_thresh = f64::NAN),
            ("free_thresh", |y| y.free_thresh = f64::NEG_INFINITY),
        ] {
            let mut bad = good.clone();
            set(&mut bad);
            let e = check_yaml(&bad).unwrap_err();
            assert!(e.to_string().contains(field), "{field}: {e}");
        }
    }

    #[test]
    fn a_map_server_pair_of_one_stem_loads_and_leaves_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let mut map = blank(2.0, 1.0, 0.1).unwrap();
        map.set(3, 4, Cell::Occupied);
        map.set(5, 5, Cell::Unknown);
        let yaml = write_map_server(dir.path(), "home", &map).unwrap();
        assert_eq!(yaml, dir.path().join("home.yaml"));
        let loaded = load_map(&yaml, 0.5, &LoadLimits::default()).unwrap();
        assert_eq!(loaded, map);
        // The YAML and the PNG of one stem, written again: each keeps its
        // own bytes and no temporary file is left.
        map.set(0, 0, Cell::Occupied);
        write_map_server(dir.path(), "home", &map).unwrap();
        assert_eq!(load_map(&yaml, 0.5, &LoadLimits::default()).unwrap(), map);
        let mut files: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        files.sort_unstable();
        assert_eq!(files, ["home.png", "home.yaml"]);
        assert!(matches!(
            write_map_server(&dir.path().join("missing"), "home", &map),
            Err(ManageError::Io { .. })
        ));
    }
}
