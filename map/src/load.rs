//! Loading maps from PNG images and ROS map_server YAML files.
//!
//! Pixel rules follow map_server's trinary mode: with `negate: 0` the
//! occupancy of a pixel of value `v` is `p = (255 - v) / 255`; `p` above
//! `occupied_thresh` is an obstacle, below `free_thresh` is free lawn,
//! anything between is unknown. Colour pixels use the mean of their colour
//! channels; alpha is ignored.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::{Cell, GridMap};

/// Limits that keep a hostile or broken file from exhausting memory.
#[derive(Clone, Copy, Debug)]
pub struct LoadLimits {
    /// Largest file accepted, in bytes.
    pub max_file_bytes: u64,
    /// Largest decoded image accepted, in cells (width x height).
    pub max_cells: u64,
}

impl Default for LoadLimits {
    /// 64 MiB files and [`crate::MAX_CELLS`] cells (36 million: a 600 m x
    /// 600 m lawn at 10 cm).
    fn default() -> Self {
        Self {
            max_file_bytes: 64 << 20,
            max_cells: crate::MAX_CELLS,
        }
    }
}

/// Why a map could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is neither a PNG image nor a map YAML.
    #[error("{0}: not a PNG image or a ROS map YAML")]
    UnknownFormat(PathBuf),
    /// The PNG data could not be decoded.
    #[error("bad PNG image: {0}")]
    BadPng(String),
    /// The YAML file is malformed or has an unusable value.
    #[error("bad map YAML: {0}")]
    BadYaml(String),
    /// The file or the decoded image is over the configured limit.
    #[error("map too large: {0}")]
    TooLarge(String),
    /// The map has no free cell to mow.
    #[error("map has no free cell")]
    NoFreeCell,
}

/// The fields of a ROS map_server YAML file.
#[derive(Clone, Debug, PartialEq)]
pub struct MapYaml {
    /// Image path, relative to the YAML file's folder unless absolute.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// World pose of the bottom-left pixel's corner: x, y, yaw.
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy above which a pixel is an obstacle.
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free.
    pub free_thresh: f64,
}

/// map_server's default `occupied_thresh`.
const OCCUPIED_THRESH: f64 = 0.65;
/// map_server's default `free_thresh`.
const FREE_THRESH: f64 = 0.196;

impl MapYaml {
    /// The description of a bare PNG `image` at `resolution` metres per
    /// pixel: origin (0, 0), not negated, map_server's default thresholds.
    pub fn for_png(image: impl Into<PathBuf>, resolution: f64) -> MapYaml {
        MapYaml {
            image: image.into(),
            resolution,
            origin: [0.0; 3],
            negate: false,
            occupied_thresh: OCCUPIED_THRESH,
            free_thresh: FREE_THRESH,
        }
    }

    /// The description of `map` drawn as `image` by [`crate::encode_png`]:
    /// its resolution and origin (no yaw), not negated, map_server's default
    /// thresholds (which read 254 as free, 0 as occupied and 205 as
    /// unknown).
    pub fn for_map(map: &GridMap, image: impl Into<PathBuf>) -> MapYaml {
        let (x, y) = map.origin();
        MapYaml {
            origin: [x, y, 0.0],
            ..MapYaml::for_png(image, map.resolution())
        }
    }

    /// The YAML text map_server (and [`MapYaml::parse`]) reads: one
    /// `key: value` line per field. An image path that YAML would not read
    /// back as a plain value is single-quoted.
    pub fn to_text(&self) -> String {
        let image = self.image.to_string_lossy();
        let plain = !image.is_empty()
            && image.trim() == image
            && !image.contains(['#', '\'', '"', ':', '\n', '\r'])
            && !image.starts_with(['[', '{', '&', '*', '!', '|', '>', '%', '@', '`', '-', '?']);
        let image = if plain {
            image.into_owned()
        } else {
            format!("'{}'", image.replace('\'', "''"))
        };
        let [x, y, yaw] = self.origin;
        format!(
            "image: {image}\nresolution: {}\norigin: [{x}, {y}, {yaw:?}]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\n",
            self.resolution,
            u8::from(self.negate),
            self.occupied_thresh,
            self.free_thresh,
        )
    }

    /// Parses the map_server subset of YAML: one `key: value` per line,
    /// `#` comments, plain or single- or double-quoted values (a `#` inside
    /// quotes is part of the value), `origin` as a flow list. Unknown keys
    /// are ignored.
    pub fn parse(text: &str) -> Result<MapYaml, MapError> {
        let mut image = None;
        let mut resolution = None;
        let mut origin = [0.0; 3];
        let mut negate = false;
        let mut occupied_thresh = OCCUPIED_THRESH;
        let mut free_thresh = FREE_THRESH;
        let bad = |m: String| MapError::BadYaml(m);
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (key, value) = line
                .split_once(':')
                .ok_or_else(|| bad(format!("line {}: expected `key: value`", n + 1)))?;
            let value = scalar(value).map_err(|m| bad(format!("line {}: {m}", n + 1)))?;
            let value = value.as_str();
            let num = |v: &str| -> Result<f64, MapError> {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(format!("line {}: `{}` is not a number", n + 1, v.trim())))
            };
            match key.trim() {
                "image" => image = Some(PathBuf::from(value)),
                "resolution" => resolution = Some(num(value)?),
                "origin" => {
                    let inner = value
                        .strip_prefix('[')
                        .and_then(|v| v.strip_suffix(']'))
                        .ok_or_else(|| {
                            bad(format!("line {}: origin must be [x, y, yaw]", n + 1))
                        })?;
                    let parts: Vec<&str> = inner.split(',').collect();
                    if parts.len() != 3 {
                        return Err(bad(format!("line {}: origin must have 3 values", n + 1)));
                    }
                    for (o, p) in origin.iter_mut().zip(parts) {
                        *o = num(p)?;
                    }
                }
                "negate" => {
                    negate = match value {
                        "0" | "false" => false,
                        "1" | "true" => true,
                        v => {
                            return Err(bad(format!(
                                "line {}: negate must be 0 or 1, not `{v}`",
                                n + 1
                            )))
                        }
                    }
                }
                "occupied_thresh" => occupied_thresh = num(value)?,
                "free_thresh" => free_thresh = num(value)?,
                "mode" if value != "trinary" => {
                    return Err(bad(format!(
                        "mode `{value}` is not supported (only trinary)"
                    )))
                }
                _ => {}
            }
        }
        let image = image.ok_or_else(|| bad("missing `image`".into()))?;
        let resolution = resolution.ok_or_else(|| bad("missing `resolution`".into()))?;
        if !(resolution > 0.0 && resolution <= 10.0) {
            return Err(bad(format!(
                "resolution {resolution} must be in (0, 10] metres"
            )));
        }
        if !(0.0..=1.0).contains(&free_thresh)
            || !(0.0..=1.0).contains(&occupied_thresh)
            || free_thresh > occupied_thresh
        {
            return Err(bad(
                "thresholds must satisfy 0 <= free_thresh <= occupied_thresh <= 1".into(),
            ));
        }
        Ok(MapYaml {
            image,
            resolution,
            origin,
            negate,
            occupied_thresh,
            free_thresh,
        })
    }
}

/// The scalar a `key:` is followed by, as YAML reads it: a single- or
/// double-quoted string (where `#` is an ordinary character), or a plain
/// value that ends where a comment begins (a `#` at its start or after a
/// space or tab).
fn scalar(rest: &str) -> Result<String, String> {
    let rest = rest.trim();
    let mut chars = rest.char_indices();
    let (value, after) = match chars.next() {
        Some((_, '"')) => {
            let mut value = String::new();
            let mut end = None;
            while let Some((i, c)) = chars.next() {
                match c {
                    '"' => {
                        end = Some(i + 1);
                        break;
                    }
                    '\\' => match chars.next() {
                        Some((_, 'n')) => value.push('\n'),
                        Some((_, 't')) => value.push('\t'),
                        Some((_, e @ ('"' | '\\' | '/'))) => value.push(e),
                        Some((_, e)) => return Err(format!("unsupported escape `\\{e}`")),
                        None => break,
                    },
                    c => value.push(c),
                }
            }
            let end = end.ok_or("unterminated double-quoted value")?;
            (value, &rest[end..])
        }
        Some((_, '\'')) => {
            let mut value = String::new();
            let mut end = None;
            let mut chars = chars.peekable();
            while let Some((i, c)) = chars.next() {
                if c == '\'' {
                    if chars.peek().is_some_and(|&(_, d)| d == '\'') {
                        chars.next();
                        value.push('\'');
                    } else {
                        end = Some(i + 1);
                        break;
                    }
                } else {
                    value.push(c);
                }
            }
            let end = end.ok_or("unterminated single-quoted value")?;
            (value, &rest[end..])
        }
        _ => {
            let mut cut = rest.len();
            let mut prev_blank = true;
            for (i, c) in rest.char_indices() {
                if c == '#' && prev_blank {
                    cut = i;
                    break;
                }
                prev_blank = c == ' ' || c == '\t';
            }
            return Ok(rest[..cut].trim_end().to_string());
        }
    };
    let after = after.trim_start();
    if after.is_empty() || after.starts_with('#') {
        Ok(value)
    } else {
        Err(format!("unexpected `{after}` after a quoted value"))
    }
}

/// Loads a map from a PNG (at `png_resolution` metres per pixel) or a ROS
/// map YAML, refusing anything over `limits` or without a free cell.
pub fn load_map(
    path: &Path,
    png_resolution: f64,
    limits: &LoadLimits,
) -> Result<GridMap, MapError> {
    let bytes = read_limited(path, limits)?;
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        let yaml = MapYaml::for_png(path, png_resolution);
        return parse_png(&bytes, &yaml, limits);
    }
    let text =
        std::str::from_utf8(&bytes).map_err(|_| MapError::UnknownFormat(path.to_path_buf()))?;
    if !text.lines().any(|l| l.trim_start().starts_with("image")) {
        return Err(MapError::UnknownFormat(path.to_path_buf()));
    }
    let yaml = MapYaml::parse(text)?;
    let image_path = if yaml.image.is_absolute() {
        yaml.image.clone()
    } else {
        path.parent().unwrap_or(Path::new(".")).join(&yaml.image)
    };
    let image = read_limited(&image_path, limits)?;
    parse_png(&image, &yaml, limits)
}

fn read_limited(path: &Path, limits: &LoadLimits) -> Result<Vec<u8>, MapError> {
    let io = |source| MapError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.len() > limits.max_file_bytes {
        return Err(MapError::TooLarge(format!(
            "{} is {} bytes, the limit is {}",
            path.display(),
            meta.len(),
            limits.max_file_bytes
        )));
    }
    std::fs::read(path).map_err(io)
}

/// Decodes PNG bytes into a grid with the pixel rules of `yaml`. The image
/// header is checked against `limits` before any pixel is decoded.
pub fn parse_png(bytes: &[u8], yaml: &MapYaml, limits: &LoadLimits) -> Result<GridMap, MapError> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .map_err(|e| MapError::BadPng(e.to_string()))?;
    let (w, h) = {
        let info = reader.info();
        (info.width as usize, info.height as usize)
    };
    if w == 0 || h == 0 {
        return Err(MapError::BadPng("image has no pixels".into()));
    }
    if (w as u64) * (h as u64) > limits.max_cells {
        return Err(MapError::TooLarge(format!(
            "{w} x {h} pixels, the limit is {} cells",
            limits.max_cells
        )));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| MapError::BadPng("image too large to decode".into()))?;
    let mut buf = vec![0u8; size];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| MapError::BadPng(e.to_string()))?;
    let channels = frame.color_type.samples();
    let colour = match frame.color_type {
        png::ColorType::GrayscaleAlpha => 1,
        png::ColorType::Rgba => 3,
        _ => channels,
    };
    let mut map = GridMap::new(
        w,
        h,
        yaml.resolution,
        (yaml.origin[0], yaml.origin[1]),
        Cell::Unknown,
    );
    for row in 0..h {
        let line = &buf[row * frame.line_size..row * frame.line_size + w * channels];
        for col in 0..w {
            let px = &line[col * channels..col * channels + colour];
            let v = px.iter().map(|&b| f64::from(b)).sum::<f64>() / colour as f64;
            let p = if yaml.negate {
                v / 255.0
            } else {
                (255.0 - v) / 255.0
            };
            let cell = if p > yaml.occupied_thresh {
                Cell::Occupied
            } else if p < yaml.free_thresh {
                Cell::Free
            } else {
                Cell::Unknown
            };
            // PNG rows run top-down; grid rows run bottom-up.
            map.set(col, h - 1 - row, cell);
        }
    }
    if map.free_cells() == 0 {
        return Err(MapError::NoFreeCell);
    }
    Ok(map)
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Cell::Unknown => "unknown",
            Cell::Free => "free",
            Cell::Occupied => "occupied",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode_png;

    #[test]
    fn yaml_parses_map_server_fields() {
        let y = MapYaml::parse(
            "image: g.png\nresolution: 0.05\norigin: [-1.5, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196 # c\n",
        )
        .unwrap();
        assert_eq!(y.image, PathBuf::from("g.png"));
        assert_eq!(y.resolution, 0.05);
        assert_eq!(y.origin, [-1.5, 2.0, 0.0]);
    }

    #[test]
    fn yaml_quoted_values_keep_hashes_and_comments_are_dropped() {
        let y = MapYaml::parse("image: \"a#b.png\"\nresolution: 0.1\n").unwrap();
        assert_eq!(y.image, PathBuf::from("a#b.png"));
        let y = MapYaml::parse("image: 'a #b.png' # the image\nresolution: 0.1\n").unwrap();
        assert_eq!(y.image, PathBuf::from("a #b.png"));
        let y = MapYaml::parse("image: a.png # comment\nresolution: 0.1 #c\n").unwrap();
        assert_eq!(y.image, PathBuf::from("a.png"));
        assert_eq!(y.resolution, 0.1);
        // A `#` not preceded by a space is part of a plain value, as in YAML.
        let y = MapYaml::parse("image: a#b.png\nresolution: 0.1\n").unwrap();
        assert_eq!(y.image, PathBuf::from("a#b.png"));
        let y = MapYaml::parse("image: 'it''s.png'\nresolution: 0.1\n").unwrap();
        assert_eq!(y.image, PathBuf::from("it's.png"));
        let y = MapYaml::parse("image: \"q\\\"#.png\"\nresolution: 0.1\n").unwrap();
        assert_eq!(y.image, PathBuf::from("q\"#.png"));
        assert!(MapYaml::parse("image: \"a.png\nresolution: 0.1\n").is_err());
        assert!(MapYaml::parse("image: 'a.png' b\nresolution: 0.1\n").is_err());
    }

    #[test]
    fn yaml_of_a_map_is_map_servers_text_and_parses_back() {
        let m = GridMap::new(4, 3, 0.05, (1.5, -2.0), Cell::Free);
        let y = MapYaml::for_map(&m, "home.png");
        assert_eq!(
            y.to_text(),
            "image: home.png\nresolution: 0.05\norigin: [1.5, -2, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
        );
        assert_eq!(MapYaml::parse(&y.to_text()).unwrap(), y);
        let odd = MapYaml {
            image: "it's a #1: map.png".into(),
            negate: true,
            origin: [0.0, 0.0, 1e-7],
            ..MapYaml::for_png("x", 0.1)
        };
        assert_eq!(MapYaml::parse(&odd.to_text()).unwrap(), odd);
        let png = MapYaml::for_png("g.png", 0.1);
        assert_eq!(MapYaml::parse(&png.to_text()).unwrap(), png);
    }

    #[test]
    fn yaml_errors_are_clear() {
        assert!(matches!(
            MapYaml::parse("resolution: 0.1\n"),
            Err(MapError::BadYaml(_))
        ));
        assert!(MapYaml::parse("image: a.png\nresolution: -1\n").is_err());
        assert!(MapYaml::parse("image: a.png\nresolution: 0.1\norigin: [1, 2]\n").is_err());
        assert!(MapYaml::parse("image: a.png\nresolution: x\n").is_err());
    }

    #[test]
    fn png_round_trip_keeps_cells_and_orientation() {
        let mut m = GridMap::new(4, 3, 0.1, (0.0, 0.0), Cell::Free);
        m.set(0, 0, Cell::Occupied);
        m.set(3, 2, Cell::Unknown);
        let bytes = encode_png(&m);
        let yaml = MapYaml::for_png("x", 0.1);
        let back = parse_png(&bytes, &yaml, &LoadLimits::default()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn refuses_garbage_huge_and_empty_maps() {
        let yaml = MapYaml::for_png("x", 0.1);
        assert!(matches!(
            parse_png(
                b"\x89PNG\r\n\x1a\nnot really",
                &yaml,
                &LoadLimits::default()
            ),
            Err(MapError::BadPng(_))
        ));
        let m = GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free);
        let small = LoadLimits {
            max_file_bytes: 1 << 20,
            max_cells: 50,
        };
        assert!(matches!(
            parse_png(&encode_png(&m), &yaml, &small),
            Err(MapError::TooLarge(_))
        ));
        let all_black = GridMap::new(5, 5, 0.1, (0.0, 0.0), Cell::Occupied);
        assert!(matches!(
            parse_png(&encode_png(&all_black), &yaml, &LoadLimits::default()),
            Err(MapError::NoFreeCell)
        ));
    }

    #[test]
    fn loads_the_shared_gardens() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps/gardens");
        let entries = std::fs::read_dir(&dir).expect("shared/maps/gardens beside the project");
        let mut n = 0;
        for e in entries.flatten() {
            if e.path().extension().is_some_and(|x| x == "yaml") {
                let m = load_map(&e.path(), 0.1, &LoadLimits::default()).unwrap();
                assert!(m.free_cells() > 1000, "{}", e.path().display());
                n += 1;
            }
        }
        assert!(n >= 5);
    }
}
