//! The persisted layers: one PNG image per layer and a JSON metadata file.
//!
//! The metadata file (`map-layers.json`) names the layer images of the
//! current save, with their CRC-32, the grid's geometry, the revision and
//! the explored / visited percentages over time:
//!
//! - `occupancy.png`: the occupancy as map_server draws it (free 254,
//!   occupied 0, unknown 205), with an `occupancy.yaml` beside it, so a
//!   saved map loads as a mission map (`--map`) or in ROS tools;
//! - `log_odds.png`: the log-odds, 16-bit grey, `0..=65535` for
//!   `-CLAMP..=CLAMP` (steps of 0.00012);
//! - `visited.png`, `explored.png`: 255 where set, 0 elsewhere.
//!
//! Image rows run top-down, so row 0 of an image is the grid's top row.
//! A save writes the images of a new generation first (each with write,
//! fsync, rename), then the metadata, then removes the old generation's
//! images: a crash at any point leaves a metadata file whose images are
//! all there, and a torn or foreign file is refused on load.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tankerino_map::{encode_gray16, encode_gray8, encode_png, write_atomic, MapYaml};

use crate::grid::{Geometry, Layers, Progress, CLAMP};

/// The metadata file of the mapper's layers in the mission state
/// (`DATA/state/`); the layer images sit beside it.
pub const STATE_FILE: &str = "map-layers.json";
/// The metadata's format name.
const FORMAT: &str = "tankerino-map-layers";
/// The metadata's format version.
const VERSION: u32 = 2;
/// Largest metadata file read, bytes.
const MAX_META_BYTES: u64 = 16 << 20;
/// Largest layer image read, bytes.
const MAX_IMAGE_BYTES: u64 = 256 << 20;
/// Largest grid accepted, cells: the one map size limit.
const MAX_CELLS: usize = tankerino_map::MAX_CELLS as usize;

/// Why saved layers could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The files are not valid saved layers, or they are damaged.
    #[error("not valid map layers: {0}")]
    Corrupt(String),
}

impl PersistError {
    /// Whether the metadata file does not exist (nothing was saved yet).
    pub fn is_not_found(&self) -> bool {
        matches!(self, PersistError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    }
}

/// One layer image named by the metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct LayerFile {
    /// File name, in the metadata file's folder.
    file: String,
    /// CRC-32 of the file's bytes.
    crc32: u32,
}

/// The layer images of one save.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct LayerFiles {
    occupancy: LayerFile,
    log_odds: LayerFile,
    visited: LayerFile,
    explored: LayerFile,
}

/// The metadata file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Meta {
    format: String,
    version: u32,
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    revision: u64,
    generation: u64,
    log_odds_clamp: f32,
    layers: LayerFiles,
    occupancy_yaml: String,
    progress: Vec<Progress>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> PersistError + '_ {
    move |source| PersistError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The CRC-32 (IEEE 802.3, reflected, as zlib and the firmware's link
/// compute it) the metadata keeps of each layer image.
fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

fn corrupt(m: impl Into<String>) -> PersistError {
    PersistError::Corrupt(m.into())
}

/// Encodes 8-bit grey pixels, `width` per row, rows top-down.
fn png8(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    encode_gray8(width as u32, height as u32, pixels).expect("a layer of the grid's size encodes")
}

/// Encodes 16-bit grey pixels, rows top-down.
fn png16(width: usize, height: usize, pixels: &[u16]) -> Vec<u8> {
    encode_gray16(width as u32, height as u32, pixels).expect("a layer of the grid's size encodes")
}

/// Decodes a grey PNG of exactly `width` x `height` pixels into samples
/// (8-bit images widened to 16 bits by repetition), rows top-down.
fn decode_grey(bytes: &[u8], width: usize, height: usize) -> Result<Vec<u16>, PersistError> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder
        .read_info()
        .map_err(|e| corrupt(format!("bad PNG: {e}")))?;
    let info = reader.info();
    if info.width as usize != width || info.height as usize != height {
        return Err(corrupt(format!(
            "a layer is {} x {}, the map {width} x {height}",
            info.width, info.height
        )));
    }
    if info.color_type != png::ColorType::Grayscale {
        return Err(corrupt("a layer is not a grey image"));
    }
    let depth = info.bit_depth;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| corrupt("a layer is too large to decode"))?;
    let mut buf = vec![0u8; size];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| corrupt(format!("bad PNG: {e}")))?;
    let mut out = Vec::with_capacity(width * height);
    for row in 0..height {
        let line = &buf[row * frame.line_size..];
        match depth {
            png::BitDepth::Eight => out.extend(line[..width].iter().map(|&b| u16::from(b) * 257)),
            png::BitDepth::Sixteen => out.extend(
                line[..2 * width]
                    .chunks_exact(2)
                    .map(|c| u16::from_be_bytes([c[0], c[1]])),
            ),
            _ => return Err(corrupt("a layer has an unsupported bit depth")),
        }
    }
    Ok(out)
}

fn encode_log_odds(v: f32) -> u16 {
    (((v.clamp(-CLAMP, CLAMP) + CLAMP) / (2.0 * CLAMP)) * 65535.0).round() as u16
}

fn decode_log_odds(v: u16) -> f32 {
    f32::from(v) / 65535.0 * 2.0 * CLAMP - CLAMP
}

/// Index into the grid of pixel `k` of an image whose rows run top-down.
fn grid_index(k: usize, width: usize, height: usize) -> usize {
    let (col, row) = (k % width, k / width);
    (height - 1 - row) * width + col
}

/// Reads a file of at most `limit` bytes.
fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>, PersistError> {
    let meta = std::fs::metadata(path).map_err(io(path))?;
    if meta.len() > limit {
        return Err(corrupt(format!(
            "{} is {} bytes, more than {limit}",
            path.display(),
            meta.len()
        )));
    }
    std::fs::read(path).map_err(io(path))
}

/// The prefix of the images saved next to metadata file `meta`: its
/// name without the `.json` extension.
fn prefix(meta: &Path) -> String {
    meta.file_stem()
        .map_or_else(|| "map-layers".into(), |s| s.to_string_lossy().into_owned())
}

/// Saves layers next to the metadata file `meta`, as a new generation.
/// Returns the generation written.
pub fn save(meta: &Path, l: &Layers) -> Result<u64, PersistError> {
    let dir = meta.parent().unwrap_or(Path::new("."));
    let previous = read_meta(meta).ok();
    let generation = previous.as_ref().map_or(1, |m| m.generation + 1);
    let stem = format!("{}.{generation}", prefix(meta));
    let (w, h) = (l.width(), l.height());
    let n = w * h;
    let flag = |layer: &[bool]| -> Vec<u8> {
        (0..n)
            .map(|k| if layer[grid_index(k, w, h)] { 255 } else { 0 })
            .collect()
    };
    let occupancy_map = l.occupancy();
    let occupancy = encode_png(&occupancy_map);
    let log_odds = png16(
        w,
        h,
        &(0..n)
            .map(|k| encode_log_odds(l.log_odds()[grid_index(k, w, h)]))
            .collect::<Vec<_>>(),
    );
    let visited = png8(w, h, &flag(l.visited()));
    let explored = png8(w, h, &flag(l.explored()));
    let file = |name: &str, bytes: &[u8]| -> Result<LayerFile, PersistError> {
        let file = format!("{stem}.{name}.png");
        let path = dir.join(&file);
        write_atomic(&path, bytes).map_err(io(&path))?;
        Ok(LayerFile {
            file,
            crc32: crc32(bytes),
        })
    };
    let layers = LayerFiles {
        occupancy: file("occupancy", &occupancy)?,
        log_odds: file("log_odds", &log_odds)?,
        visited: file("visited", &visited)?,
        explored: file("explored", &explored)?,
    };
    let yaml_name = format!("{stem}.occupancy.yaml");
    let yaml = MapYaml::for_map(&occupancy_map, &layers.occupancy.file).to_text();
    let yaml_path = dir.join(&yaml_name);
    write_atomic(&yaml_path, yaml.as_bytes()).map_err(io(&yaml_path))?;
    let m = Meta {
        format: FORMAT.into(),
        version: VERSION,
        width: w,
        height: h,
        resolution: l.resolution(),
        origin: [l.origin().0, l.origin().1],
        revision: l.revision(),
        generation,
        log_odds_clamp: CLAMP,
        layers,
        occupancy_yaml: yaml_name,
        progress: l.progress().to_vec(),
    };
    let text = serde_json::to_vec_pretty(&m).expect("metadata serialises");
    write_atomic(meta, &text).map_err(io(meta))?;
    remove_other_generations(dir, &prefix(meta), generation);
    Ok(generation)
}

/// Removes the images and YAML of generations other than `keep`.
fn remove_other_generations(dir: &Path, prefix: &str, keep: u64) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let current = format!("{prefix}.{keep}.");
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&format!("{prefix}.")) else {
            continue;
        };
        let generation = rest.split('.').next().unwrap_or("");
        let ours = !generation.is_empty()
            && generation.bytes().all(|b| b.is_ascii_digit())
            && (name.ends_with(".png") || name.ends_with(".yaml"));
        if ours && !name.starts_with(&current) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn read_meta(meta: &Path) -> Result<Meta, PersistError> {
    let bytes = read_limited(meta, MAX_META_BYTES)?;
    let m: Meta =
        serde_json::from_slice(&bytes).map_err(|e| corrupt(format!("bad metadata: {e}")))?;
    if m.format != FORMAT || m.version != VERSION {
        return Err(corrupt(format!(
            "format {} version {}, expected {FORMAT} version {VERSION}",
            m.format, m.version
        )));
    }
    Ok(m)
}

/// Loads the layers saved with metadata file `meta`.
pub fn load(meta: &Path) -> Result<Layers, PersistError> {
    let m = read_meta(meta)?;
    let dir = meta.parent().unwrap_or(Path::new("."));
    let n = m
        .width
        .checked_mul(m.height)
        .filter(|&n| n > 0 && n <= MAX_CELLS)
        .ok_or_else(|| corrupt(format!("unusable size {} x {}", m.width, m.height)))?;
    let usable = m.resolution.is_finite()
        && m.resolution > 0.0
        && m.origin.iter().all(|o| o.is_finite())
        && m.log_odds_clamp == CLAMP;
    if !usable {
        return Err(corrupt("unusable resolution, origin or clamp"));
    }
    let read = |f: &LayerFile| -> Result<Vec<u16>, PersistError> {
        if f.file.contains('/') || f.file.contains('\\') || f.file.starts_with('.') {
            return Err(corrupt(format!(
                "layer file name `{}` is not plain",
                f.file
            )));
        }
        let path = dir.join(&f.file);
        let bytes = read_limited(&path, MAX_IMAGE_BYTES)?;
        if crc32(&bytes) != f.crc32 {
            return Err(corrupt(format!("{} does not match its checksum", f.file)));
        }
        decode_grey(&bytes, m.width, m.height)
    };
    let to_grid = |pixels: Vec<u16>, f: &dyn Fn(u16) -> bool| -> Vec<bool> {
        let mut out = vec![false; n];
        for (k, v) in pixels.into_iter().enumerate() {
            out[grid_index(k, m.width, m.height)] = f(v);
        }
        out
    };
    let mut log_odds = vec![0.0f32; n];
    for (k, v) in read(&m.layers.log_odds)?.into_iter().enumerate() {
        log_odds[grid_index(k, m.width, m.height)] = decode_log_odds(v);
    }
    // The occupancy image is derived from the log-odds; it is checked
    // (checksum, size) but not needed to rebuild the layers.
    read(&m.layers.occupancy)?;
    let visited = to_grid(read(&m.layers.visited)?, &|v| v >= 0x8000);
    let explored = to_grid(read(&m.layers.explored)?, &|v| v >= 0x8000);
    let mut l = Layers::from_parts(
        Geometry {
            width: m.width,
            height: m.height,
            resolution: m.resolution,
            origin: (m.origin[0], m.origin[1]),
        },
        log_odds,
        visited,
        explored,
        m.revision,
    )
    .ok_or_else(|| corrupt("inconsistent layers"))?;
    l.set_progress(m.progress);
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::{Cell, GridMap};
    use tankerino_model::sensors::Ray;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tk-persist-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn sample() -> Layers {
        let mut map = GridMap::new(7, 5, 0.1, (1.0, -2.0), Cell::Free);
        map.set(6, 4, Cell::Occupied);
        let mut l = Layers::from_map(&map);
        l.mow(1.3, -1.7, 0.125);
        l.integrate(&Ray {
            x: 1.05,
            y: -1.55,
            angle: 0.0,
            range: Some(0.4),
            max: 4.0,
            half_cone: 0.0,
        });
        l.record_progress(1000, 1000);
        l
    }

    #[test]
    fn round_trip_through_png_layers() {
        let d = dir("rt");
        let meta = d.join("map-layers.json");
        let l = sample();
        assert_eq!(save(&meta, &l).unwrap(), 1);
        let back = load(&meta).unwrap();
        assert_eq!(back.visited(), l.visited());
        assert_eq!(back.explored(), l.explored());
        assert_eq!(back.geometry(), l.geometry());
        assert_eq!(back.revision(), l.revision());
        assert_eq!(back.progress(), l.progress());
        for (a, b) in back.log_odds().iter().zip(l.log_odds()) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
        for i in 0..35 {
            assert_eq!(back.cell(i), l.cell(i));
        }
        // The saved occupancy loads as a mission map (through the YAML the
        // metadata names), the right way up.
        let m = read_meta(&meta).unwrap();
        let yaml = d.join(&m.occupancy_yaml);
        let limits = tankerino_map::LoadLimits::default();
        let occ = tankerino_map::load_map(&yaml, m.resolution, &limits).unwrap();
        assert_eq!(occ.cells(), l.occupancy().cells());
        assert_eq!(occ.get(6, 4), Cell::Occupied);
        // A second save replaces the first generation's files.
        assert_eq!(save(&meta, &l).unwrap(), 2);
        let names: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(
            names.iter().all(|n| !n.starts_with("map-layers.1.")),
            "{names:?}"
        );
        assert_eq!(names.len(), 6, "{names:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn damaged_or_missing_files_are_refused() {
        let d = dir("bad");
        let meta = d.join("map-layers.json");
        assert!(load(&meta).unwrap_err().is_not_found());
        save(&meta, &sample()).unwrap();
        let png = d.join("map-layers.1.visited.png");
        let mut bytes = std::fs::read(&png).unwrap();
        let k = bytes.len() / 2;
        bytes[k] ^= 0x55;
        std::fs::write(&png, &bytes).unwrap();
        assert!(matches!(load(&meta), Err(PersistError::Corrupt(_))));
        std::fs::remove_file(&png).unwrap();
        assert!(matches!(load(&meta), Err(PersistError::Io { .. })));
        std::fs::write(&meta, b"{\"format\": 3}").unwrap();
        assert!(matches!(load(&meta), Err(PersistError::Corrupt(_))));
        std::fs::write(&meta, b"junk").unwrap();
        assert!(matches!(load(&meta), Err(PersistError::Corrupt(_))));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_layer_of_the_wrong_size_is_refused() {
        let d = dir("size");
        let meta = d.join("map-layers.json");
        save(&meta, &sample()).unwrap();
        let mut m = read_meta(&meta).unwrap();
        m.width = 8;
        std::fs::write(&meta, serde_json::to_vec(&m).unwrap()).unwrap();
        let e = load(&meta).unwrap_err();
        assert!(e.to_string().contains("7 x 5"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_image_checksum_is_the_standard_crc32() {
        // The check value of CRC-32/ISO-HDLC: files saved before keep loading.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn log_odds_survive_their_16_bit_encoding() {
        for v in [-CLAMP, -1.234, 0.0, 0.85, CLAMP, 100.0] {
            let back = decode_log_odds(encode_log_odds(v));
            assert!(
                (back - v.clamp(-CLAMP, CLAMP)).abs() < 2e-4,
                "{v} -> {back}"
            );
        }
    }
}
