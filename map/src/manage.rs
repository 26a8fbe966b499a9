//! Map handling as the thesis' New Map page offers it: create an empty
//! map of a given size, validate an uploaded map, and save and load maps
//! as ROS map_server pairs so that a bad file never costs a saved one.
//!
//! - [`blank`]: a lawn of `width x height` metres at a resolution (10 cm
//!   per cell by default, [`DEFAULT_RESOLUTION_M`]), every cell free; the
//!   edge of the grid is the lawn's edge (a fence), as everywhere.
//! - [`validate_upload`]: decodes an uploaded PNG (with a resolution) or a
//!   ROS map YAML with its image, under [`LoadLimits`] checked before any
//!   pixel is decoded, with CONTRACT.md's pixel rules
//!   ([`crate::parse_png`]); a map without a free cell is refused.
//! - [`save`] / [`load`]: `DIR/NAME.yaml` names `DIR/NAME.<crc>.png`; the
//!   image is written first under a new name, the YAML last (each with
//!   [`crate::write_atomic`]), so a crash or a refused upload leaves what was saved intact.

use std::path::{Path, PathBuf};

use crate::{encode_png, load_map, parse_png, Cell, GridMap, LoadLimits, MapError, MapYaml};

/// Default resolution of a new map, metres per cell (10 cm = 1 px).
pub const DEFAULT_RESOLUTION_M: f64 = 0.10;
/// Longest map name.
pub const MAX_NAME_LEN: usize = 64;

/// Why a map could not be created, validated, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum ManageError {
    /// A size or resolution is not a positive finite number in range.
    #[error("bad map size: {0}")]
    BadSize(String),
    /// The name is empty, too long, or has characters other than letters,
    /// digits, `-` and `_`.
    #[error("bad map name `{0}`: use 1 to 64 letters, digits, - or _")]
    BadName(String),
    /// The map itself was refused (format, limits, pixel rules).
    #[error(transparent)]
    Map(#[from] MapError),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

/// A new lawn of `width_m` x `height_m` metres at `resolution_m` metres per
/// cell, every cell free. Sizes are rounded up to whole cells; the map must
/// fit `limits`.
pub fn blank(
    width_m: f64,
    height_m: f64,
    resolution_m: f64,
    limits: &LoadLimits,
) -> Result<GridMap, ManageError> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(width_m) && ok(height_m)) {
        return Err(ManageError::BadSize(format!(
            "{width_m} x {height_m} m: width and height must be positive"
        )));
    }
    if !(ok(resolution_m) && resolution_m <= 10.0) {
        return Err(ManageError::BadSize(format!(
            "resolution {resolution_m} m must be in (0, 10]"
        )));
    }
    let w = (width_m / resolution_m - 1e-9).ceil();
    let h = (height_m / resolution_m - 1e-9).ceil();
    if w * h > limits.max_cells as f64 {
        return Err(ManageError::Map(MapError::TooLarge(format!(
            "{w} x {h} cells, the limit is {}",
            limits.max_cells
        ))));
    }
    Ok(GridMap::new(
        w as usize,
        h as usize,
        resolution_m,
        (0.0, 0.0),
        Cell::Free,
    ))
}

/// An uploaded map.
#[derive(Clone, Copy, Debug)]
pub enum Upload<'a> {
    /// A PNG image; one pixel per cell of `resolution_m` metres.
    Png {
        /// The file's bytes.
        bytes: &'a [u8],
        /// Metres per pixel.
        resolution_m: f64,
    },
    /// A ROS map_server YAML and the image it describes (its `image:`
    /// field is not followed: the image comes with the upload).
    Yaml {
        /// The YAML text's bytes.
        yaml: &'a [u8],
        /// The image's bytes.
        image: &'a [u8],
    },
}

/// Decodes and checks an upload: file sizes, decoded size, pixel rules,
/// at least one free cell.
pub fn validate_upload(upload: Upload<'_>, limits: &LoadLimits) -> Result<GridMap, ManageError> {
    let too_big = |what: &str, n: usize| {
        ManageError::Map(MapError::TooLarge(format!(
            "the {what} is {n} bytes, the limit is {}",
            limits.max_file_bytes
        )))
    };
    let (yaml, image) = match upload {
        Upload::Png {
            bytes,
            resolution_m,
        } => {
            if !(resolution_m.is_finite() && resolution_m > 0.0 && resolution_m <= 10.0) {
                return Err(ManageError::BadSize(format!(
                    "resolution {resolution_m} m must be in (0, 10]"
                )));
            }
            (MapYaml::for_png("upload.png", resolution_m), bytes)
        }
        Upload::Yaml { yaml, image } => {
            if yaml.len() as u64 > limits.max_file_bytes {
                return Err(too_big("YAML", yaml.len()));
            }
            let text = std::str::from_utf8(yaml)
                .map_err(|_| MapError::BadYaml("the YAML is not UTF-8 text".into()))?;
            (MapYaml::parse(text)?, image)
        }
    };
    if image.len() as u64 > limits.max_file_bytes {
        return Err(too_big("image", image.len()));
    }
    if !image.starts_with(b"\x89PNG\r\n\x1a\n") {
        return Err(MapError::BadPng("the image is not a PNG".into()).into());
    }
    Ok(parse_png(image, &yaml, limits)?)
}

/// Checks a map name: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `-`, `_`,
/// not starting with `-`.
pub fn check_name(name: &str) -> Result<(), ManageError> {
    let good = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && !name.starts_with('-')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if good {
        Ok(())
    } else {
        Err(ManageError::BadName(name.chars().take(80).collect()))
    }
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), ManageError> {
    crate::write_atomic(path, bytes).map_err(|source| ManageError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Saves `map` as `dir/NAME.yaml` with its image, replacing a map of that
/// name only once the new one is complete. Returns the YAML's path (what
/// `--map` takes).
pub fn save(dir: &Path, name: &str, map: &GridMap) -> Result<PathBuf, ManageError> {
    check_name(name)?;
    std::fs::create_dir_all(dir).map_err(|source| ManageError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let png = encode_png(map);
    let crc = crc32(&png);
    let image = format!("{name}.{crc:08x}.png");
    write_synced(&dir.join(&image), &png)?;
    let yaml = MapYaml::for_map(map, &image).to_text();
    let yaml_path = dir.join(format!("{name}.yaml"));
    let previous = std::fs::read_to_string(&yaml_path)
        .ok()
        .and_then(|t| MapYaml::parse(&t).ok())
        .map(|y| y.image);
    write_synced(&yaml_path, yaml.as_bytes())?;
    if let Some(old) = previous.filter(|p| p.as_os_str() != image.as_str()) {
        // Only an image of this name's own pattern, in this folder.
        let plain = old.components().count() == 1;
        let ours = old
            .to_str()
            .is_some_and(|s| s.starts_with(&format!("{name}.")) && s.ends_with(".png"));
        if plain && ours {
            let _ = std::fs::remove_file(dir.join(old));
        }
    }
    Ok(yaml_path)
}

/// Loads the map saved as `dir/NAME.yaml`.
pub fn load(dir: &Path, name: &str, limits: &LoadLimits) -> Result<GridMap, ManageError> {
    check_name(name)?;
    Ok(load_map(
        &dir.join(format!("{name}.yaml")),
        DEFAULT_RESOLUTION_M,
        limits,
    )?)
}

/// The names of the maps saved in `dir`, sorted.
pub fn list(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            let stem = n.strip_suffix(".yaml")?.to_string();
            check_name(&stem).is_ok().then_some(stem)
        })
        .collect();
    names.sort();
    names
}

/// CRC-32 (IEEE), for naming image files by their content.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0xEDB8_8320 & (!(crc & 1)).wrapping_add(1));
        }
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tk-manage-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_blank_map_has_the_asked_size_all_lawn() {
        let m = blank(3.0, 2.05, DEFAULT_RESOLUTION_M, &LoadLimits::default()).unwrap();
        assert_eq!((m.width(), m.height()), (30, 21));
        assert_eq!(m.free_cells(), 30 * 21);
        assert_eq!(m.get(-1, 0), Cell::Occupied, "the edge is a fence");
        assert!(blank(0.0, 2.0, 0.1, &LoadLimits::default()).is_err());
        assert!(blank(f64::NAN, 2.0, 0.1, &LoadLimits::default()).is_err());
        assert!(blank(3.0, 2.0, -0.1, &LoadLimits::default()).is_err());
        let small = LoadLimits {
            max_file_bytes: 1 << 20,
            max_cells: 100,
        };
        assert!(matches!(
            blank(3.0, 2.0, 0.1, &small),
            Err(ManageError::Map(MapError::TooLarge(_)))
        ));
    }

    #[test]
    fn uploads_are_validated_before_anything_is_kept() {
        let mut m = GridMap::new(8, 6, 0.1, (0.0, 0.0), Cell::Free);
        m.set(2, 3, Cell::Occupied);
        let png = encode_png(&m);
        let limits = LoadLimits::default();
        let got = validate_upload(
            Upload::Png {
                bytes: &png,
                resolution_m: 0.1,
            },
            &limits,
        )
        .unwrap();
        assert_eq!(got, m);
        let yaml = b"image: ignored.png\nresolution: 0.05\norigin: [1.0, 2.0, 0.0]\n";
        let got = validate_upload(Upload::Yaml { yaml, image: &png }, &limits).unwrap();
        assert_eq!((got.resolution(), got.origin()), (0.05, (1.0, 2.0)));
        // Garbage, oversized, bad YAML, no lawn: refused with a clear error.
        let bad = |u| validate_upload(u, &limits).unwrap_err().to_string();
        assert!(bad(Upload::Png {
            bytes: b"GIF89a",
            resolution_m: 0.1
        })
        .contains("not a PNG"));
        let tiny = LoadLimits {
            max_file_bytes: 10,
            max_cells: 1000,
        };
        assert!(validate_upload(
            Upload::Png {
                bytes: &png,
                resolution_m: 0.1
            },
            &tiny
        )
        .unwrap_err()
        .to_string()
        .contains("too large"));
        assert!(bad(Upload::Yaml {
            yaml: b"resolution: 0.1\n",
            image: &png
        })
        .contains("image"));
        let black = encode_png(&GridMap::new(4, 4, 0.1, (0.0, 0.0), Cell::Occupied));
        assert!(bad(Upload::Png {
            bytes: &black,
            resolution_m: 0.1
        })
        .contains("no free cell"));
        let few = LoadLimits {
            max_file_bytes: 1 << 20,
            max_cells: 10,
        };
        assert!(validate_upload(
            Upload::Png {
                bytes: &png,
                resolution_m: 0.1
            },
            &few
        )
        .is_err());
    }

    #[test]
    fn save_load_list_and_replace_keep_one_image() {
        let d = dir("save");
        let a = blank(1.0, 0.5, 0.1, &LoadLimits::default()).unwrap();
        let mut b = a.clone();
        b.set(3, 2, Cell::Occupied);
        let path = save(&d, "home", &a).unwrap();
        assert!(path.ends_with("home.yaml"));
        assert_eq!(load(&d, "home", &LoadLimits::default()).unwrap(), a);
        save(&d, "home", &b).unwrap();
        assert_eq!(load(&d, "home", &LoadLimits::default()).unwrap(), b);
        save(&d, "back_yard-2", &a).unwrap();
        assert_eq!(
            list(&d),
            vec!["back_yard-2".to_string(), "home".to_string()]
        );
        let files = std::fs::read_dir(&d).unwrap().count();
        assert_eq!(
            files, 4,
            "two YAMLs, two images: the replaced image is gone"
        );
        // A bad name is refused before anything is written.
        for name in ["", "../x", "a b", "-x", &"x".repeat(65)] {
            assert!(
                matches!(save(&d, name, &a), Err(ManageError::BadName(_))),
                "{name}"
            );
        }
        assert!(load(&d, "missing", &LoadLimits::default()).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }
}
