//! Gardens on the gateway's side: reading a garden file within its size
//! limit ([`read_garden_file`]), and the mission's garden
//! ([`MissionGarden`]), read once when the gateway starts, for
//! `GET /api/garden` and the zones of `/api/state`.
//!
//! A garden is CONTRACT.md's "Gardens" GeoJSON, read and checked by
//! [`tankerino_garden::Garden::from_geojson`]; the text served is the
//! file's as it was read and checked, byte for byte. No message here
//! names a folder of the machine.

use std::path::Path;

use axum::body::Bytes;

/// Why a garden file could not be used, and reading one within its limit:
/// the mission's own reader.
pub use tankerino_config::{read_garden_file, GardenFileError};

/// Whether the map at `path` is an owner's garden (`NAME.geojson`), as the
/// mission configuration tells them apart.
pub fn is_garden_path(path: &str) -> bool {
    Path::new(path)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("geojson"))
}

/// The garden the mission runs on, as the gateway read it when it started.
#[derive(Debug, Clone)]
pub enum MissionGarden {
    /// The mission's map is a raster map (or the built-in garden).
    NotAGarden,
    /// The garden, read and checked.
    Loaded {
        /// The file's text as read.
        text: Bytes,
        /// Its zones' names, in the garden's order.
        zones: Vec<String>,
    },
    /// The garden file could not be read or was refused, and why.
    Unreadable(String),
}

impl MissionGarden {
    /// The mission's garden when `map` (the mission's map file) names one,
    /// read now; else [`MissionGarden::NotAGarden`].
    pub fn load(map: &str) -> Self {
        if !is_garden_path(map) {
            return Self::NotAGarden;
        }
        match read_garden_file(Path::new(map)) {
            Ok((bytes, garden)) => Self::Loaded {
                text: Bytes::from(bytes),
                zones: garden.zones.into_iter().map(|z| z.name).collect(),
            },
            Err(e) => {
                tracing::warn!(error = %e, "the mission's garden cannot be served");
                Self::Unreadable(e.to_string())
            }
        }
    }

    /// The names of the garden's zones, in its order; empty when the
    /// mission is not on a garden.
    pub fn zone_names(&self) -> &[String] {
        match self {
            Self::Loaded { zones, .. } => zones,
            Self::NotAGarden | Self::Unreadable(_) => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_garden::{GardenError, MAX_FILE_BYTES};

    fn allotment() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/maps/zoned/allotment_14x10.geojson")
    }

    #[test]
    fn a_garden_is_read_as_it_is_and_a_raster_map_is_not_a_garden() {
        let path = allotment();
        let garden = MissionGarden::load(path.to_str().unwrap());
        let MissionGarden::Loaded { text, zones } = &garden else {
            panic!("not loaded: {garden:?}");
        };
        assert_eq!(&text[..], &std::fs::read(&path).unwrap()[..]);
        assert_eq!(zones, &["lawn".to_owned()]);
        assert_eq!(garden.zone_names(), ["lawn".to_owned()]);
        for map in ["builtin:garden", "/some/where/map.yaml", "lawn.png"] {
            assert!(matches!(
                MissionGarden::load(map),
                MissionGarden::NotAGarden
            ));
        }
    }

    #[test]
    fn a_missing_or_broken_garden_says_why_without_its_folder() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("gone.geojson");
        let MissionGarden::Unreadable(why) = MissionGarden::load(missing.to_str().unwrap()) else {
            panic!("a missing file is unreadable");
        };
        assert!(why.starts_with("cannot read the garden"), "{why}");
        assert!(!why.contains(dir.path().to_str().unwrap()), "{why}");
        let broken = dir.path().join("broken.geojson");
        std::fs::write(&broken, br#"{"type": "FeatureCollection", "features": []}"#).unwrap();
        let MissionGarden::Unreadable(why) = MissionGarden::load(broken.to_str().unwrap()) else {
            panic!("a garden without a zone is refused");
        };
        assert_eq!(why, GardenError::NoZone.to_string());
        let big = dir.path().join("big.geojson");
        std::fs::write(&big, vec![b' '; MAX_FILE_BYTES + 1]).unwrap();
        let e = read_garden_file(&big).unwrap_err();
        assert!(
            matches!(e, GardenFileError::Garden(GardenError::TooLarge { .. })),
            "{e}"
        );
    }
}
