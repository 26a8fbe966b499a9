//! The occupancy map, assembled from the mapper's tiles, and its images for
//! the web gateway's canvases and the report: the combined map, one image
//! per [`Layer`], and the lossless "cells" image that the report's map
//! snapshots are kept in.
//!
//! Tiles may come in any order and any size; each names the whole map's
//! geometry, and a tile with another geometry starts a new map. A tile is
//! checked with the rules every tile receiver applies
//! ([`tankerino_map::tiles`]: the one size limit [`tankerino_map::MAX_CELLS`],
//! the tile inside the map, one byte per cell); unlike the planner's
//! occupancy grid, this one keeps every cell bit and shows a map before all
//! of its tiles have come. Cells are
//! stored in 64 x 64 chunks behind `Arc`s, so a snapshot of the map for the
//! gateway's web side is a cheap clone and a new tile copies only the chunks it
//! touches.

use std::sync::Arc;

use tankerino_ipc_types::{cell_bits, TileHeader};
use tankerino_map::tiles::TileRect;

/// Edge length of a storage chunk in cells.
const CHUNK: usize = 64;
pub use tankerino_map::tiles::{MapGeometry, TileError};

/// How many cells of each kind the map holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CellCounts {
    /// Occupancy unknown.
    pub unknown: u64,
    /// Free lawn.
    pub free: u64,
    /// Obstacle.
    pub occupied: u64,
    /// Free and mowed.
    pub visited_free: u64,
    /// Seen by a range sensor.
    pub explored: u64,
}

impl CellCounts {
    fn add(&mut self, cell: u8, sign: i8) {
        let bump = |c: &mut u64| {
            *c = if sign > 0 {
                *c + 1
            } else {
                c.saturating_sub(1)
            };
        };
        match cell & cell_bits::OCCUPANCY {
            1 => {
                bump(&mut self.free);
                if cell & cell_bits::VISITED != 0 {
                    bump(&mut self.visited_free);
                }
            }
            2 => bump(&mut self.occupied),
            _ => bump(&mut self.unknown),
        }
        if cell & cell_bits::EXPLORED != 0 {
            bump(&mut self.explored);
        }
    }
}

/// The map's geometry as `h` states it.
fn geometry_of(h: &TileHeader) -> MapGeometry {
    MapGeometry {
        width: h.map_width,
        height: h.map_height,
        resolution: h.resolution,
        origin_x: h.origin_x,
        origin_y: h.origin_y,
    }
}

/// Where the tile of `h` lies in the map.
fn rect_of(h: &TileHeader) -> TileRect {
    TileRect {
        x0: h.x0,
        y0: h.y0,
        width: h.width,
        height: h.height,
    }
}

/// The whole map: one byte per cell (see [`cell_bits`]), row 0 at the bottom.
#[derive(Debug, Clone)]
pub struct MapGrid {
    geometry: MapGeometry,
    chunks_x: usize,
    chunks: Vec<Arc<[u8; CHUNK * CHUNK]>>,
    counts: CellCounts,
    revision: u64,
    version: u64,
}

impl MapGrid {
    /// An all-unknown map of `geometry`.
    fn new(geometry: MapGeometry) -> Self {
        let chunks_x = (geometry.width as usize).div_ceil(CHUNK);
        let chunks_y = (geometry.height as usize).div_ceil(CHUNK);
        let blank = Arc::new([0u8; CHUNK * CHUNK]);
        Self {
            geometry,
            chunks_x,
            chunks: vec![blank; chunks_x * chunks_y],
            counts: CellCounts {
                unknown: u64::from(geometry.width) * u64::from(geometry.height),
                ..CellCounts::default()
            },
            revision: 0,
            version: 0,
        }
    }

    /// The map's geometry.
    pub fn geometry(&self) -> MapGeometry {
        self.geometry
    }

    /// Cell counts by kind.
    pub fn counts(&self) -> CellCounts {
        self.counts
    }

    /// The highest mapper revision among the applied tiles.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Counts the tiles applied (across changes of geometry too); changes
    /// whenever the map does, and never names two different maps.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The cell at column `x`, row `y` (row 0 at the bottom), if inside.
    #[cfg(test)]
    pub fn cell(&self, x: u32, y: u32) -> Option<u8> {
        if x >= self.geometry.width || y >= self.geometry.height {
            return None;
        }
        let (x, y) = (x as usize, y as usize);
        Some(self.chunks[(y / CHUNK) * self.chunks_x + x / CHUNK][(y % CHUNK) * CHUNK + x % CHUNK])
    }

    /// Whether row `y` from column `x0` holds `cells` already; the caller
    /// checked bounds.
    fn row_holds(&self, y: usize, x0: usize, cells: &[u8]) -> bool {
        let mut x = x0;
        let mut rest = cells;
        while !rest.is_empty() {
            let within = x % CHUNK;
            let take = (CHUNK - within).min(rest.len());
            let chunk = &self.chunks[(y / CHUNK) * self.chunks_x + x / CHUNK];
            if chunk[(y % CHUNK) * CHUNK + within..][..take] != rest[..take] {
                return false;
            }
            x += take;
            rest = &rest[take..];
        }
        true
    }

    /// Writes `cells` into row `y` from column `x0`; the caller checked bounds.
    fn write_row(&mut self, y: usize, x0: usize, cells: &[u8]) {
        let mut x = x0;
        let mut rest = cells;
        while !rest.is_empty() {
            let within = x % CHUNK;
            let take = (CHUNK - within).min(rest.len());
            let chunk = Arc::make_mut(&mut self.chunks[(y / CHUNK) * self.chunks_x + x / CHUNK]);
            let row = &mut chunk[(y % CHUNK) * CHUNK + within..][..take];
            for (old, &new) in row.iter_mut().zip(&rest[..take]) {
                if *old != new {
                    self.counts.add(*old, -1);
                    self.counts.add(new, 1);
                    *old = new;
                }
            }
            x += take;
            rest = &rest[take..];
        }
    }

    /// The cell bytes row by row from the top (north) row down, each mapped
    /// through `f`.
    fn rows_north_up(&self, f: impl Fn(u8) -> u8) -> Vec<u8> {
        let (w, h) = (self.geometry.width as usize, self.geometry.height as usize);
        let mut pixels = Vec::with_capacity(w * h);
        for y in (0..h).rev() {
            let row = (y % CHUNK) * CHUNK;
            let chunks = &self.chunks[(y / CHUNK) * self.chunks_x..][..self.chunks_x];
            for (cx, chunk) in chunks.iter().enumerate() {
                let take = CHUNK.min(w - cx * CHUNK);
                pixels.extend(chunk[row..row + take].iter().map(|&c| f(c)));
            }
        }
        pixels
    }

    /// One layer of the map as an 8-bit indexed PNG, north up, one pixel
    /// per cell (see [`Layer`] for the colours).
    pub fn layer_png(&self, layer: Layer) -> Result<Vec<u8>, png::EncodingError> {
        let pixels = self.rows_north_up(|c| layer.index(c));
        tankerino_map::encode_indexed(
            self.geometry.width,
            self.geometry.height,
            layer.palette(),
            &pixels,
        )
    }

    /// The map as a lossless 8-bit grayscale PNG, north up, whose pixel
    /// values are the cell bytes (see [`cell_bits`]); [`MapGrid::from_cells_png`]
    /// reads it back. Map snapshots are kept in this form.
    pub fn to_cells_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        let pixels = self.rows_north_up(|c| c);
        tankerino_map::encode_gray8(self.geometry.width, self.geometry.height, &pixels)
    }

    /// The occupancy as a [`tankerino_map::GridMap`] (visited and explored
    /// bits dropped), for saving the map the robot has built.
    pub fn to_grid_map(&self) -> tankerino_map::GridMap {
        let g = self.geometry;
        let (w, h) = (g.width as usize, g.height as usize);
        let mut map = tankerino_map::GridMap::new(
            w,
            h,
            g.resolution,
            (g.origin_x, g.origin_y),
            tankerino_map::Cell::Unknown,
        );
        for y in 0..h {
            for x in 0..w {
                let c = self.chunks[(y / CHUNK) * self.chunks_x + x / CHUNK]
                    [(y % CHUNK) * CHUNK + x % CHUNK];
                map.set(x, y, tankerino_map::Cell::from_u8(c & cell_bits::OCCUPANCY));
            }
        }
        map
    }

    /// A map of `geometry` from its cell bytes, row by row from the bottom
    /// row up (the mapper's order).
    pub fn from_cells(geometry: MapGeometry, cells: &[u8]) -> Result<Self, CellsError> {
        geometry.check()?;
        let w = geometry.width as usize;
        if cells.len() as u64 != u64::from(geometry.width) * u64::from(geometry.height) {
            return Err(CellsError::Shape);
        }
        let mut grid = Self::new(geometry);
        for (y, row) in cells.chunks_exact(w).enumerate() {
            grid.write_row(y, 0, row);
        }
        Ok(grid)
    }

    /// A map of `geometry` from an image made by [`MapGrid::to_cells_png`].
    pub fn from_cells_png(geometry: MapGeometry, bytes: &[u8]) -> Result<Self, CellsError> {
        geometry.check()?;
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder
            .read_info()
            .map_err(|e| CellsError::Png(e.to_string()))?;
        let info = reader.info();
        if (info.width, info.height) != (geometry.width, geometry.height)
            || info.color_type != png::ColorType::Grayscale
            || info.bit_depth != png::BitDepth::Eight
        {
            return Err(CellsError::Shape);
        }
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| CellsError::Png("image too large".into()))?;
        let mut buf = vec![0u8; size];
        let frame = reader
            .next_frame(&mut buf)
            .map_err(|e| CellsError::Png(e.to_string()))?;
        let (w, h) = (geometry.width as usize, geometry.height as usize);
        let mut grid = Self::new(geometry);
        for row in 0..h {
            let line = &buf[row * frame.line_size..][..w];
            grid.write_row(h - 1 - row, 0, line);
        }
        Ok(grid)
    }
}

/// Why a cells image could not be read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellsError {
    /// The geometry is unusable.
    #[error(transparent)]
    Geometry(#[from] TileError),
    /// The image is not a PNG that can be decoded.
    #[error("bad cells image: {0}")]
    Png(String),
    /// The image is not an 8-bit grayscale image of the map's size.
    #[error("the cells image does not match the map's size")]
    Shape,
}

/// One view of the map, drawn as its own image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layer {
    /// Occupancy and mowing together: free white, occupied black, unknown
    /// grey (#808080), visited green (#3cb043).
    Combined,
    /// The obstacles map: free white, occupied black, unknown grey.
    Obstacles,
    /// The visited (mowed) map: mowed green, lawn not mowed yet white,
    /// obstacles dark grey, unknown light grey.
    Visited,
    /// The explored map: cells a range sensor has seen light blue, obstacles
    /// it has seen dark blue, cells never seen grey.
    Explored,
}

impl Layer {
    /// Every layer, in the dashboard's order.
    pub const ALL: [Layer; 4] = [
        Self::Combined,
        Self::Obstacles,
        Self::Visited,
        Self::Explored,
    ];

    /// The layer of a URL segment: "combined", "obstacles", "visited", "explored".
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The layer's name in URLs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Combined => "combined",
            Self::Obstacles => "obstacles",
            Self::Visited => "visited",
            Self::Explored => "explored",
        }
    }

    /// The RGB palette of the layer's image.
    pub fn palette(self) -> &'static [u8] {
        match self {
            Self::Combined => &PALETTE,
            Self::Obstacles => &PALETTE[..9],
            Self::Visited => &[
                0xd6, 0xd6, 0xd6, // unknown: light grey
                0xff, 0xff, 0xff, // lawn not mowed yet: white
                0x42, 0x42, 0x42, // obstacle: dark grey
                0x3c, 0xb0, 0x43, // mowed: green
            ],
            Self::Explored => &[
                0x9e, 0x9e, 0x9e, // never seen: grey
                0xbb, 0xde, 0xfb, // seen: light blue
                0x0d, 0x47, 0xa1, // obstacle seen: dark blue
                0x21, 0x21, 0x21, // obstacle from the map, not seen: near black
            ],
        }
    }

    /// The palette entry of a cell byte in this layer.
    pub fn index(self, cell: u8) -> u8 {
        let occupancy = cell & cell_bits::OCCUPANCY;
        match self {
            Self::Combined | Self::Visited => palette_index(cell),
            Self::Obstacles => match occupancy {
                1 => 1,
                2 => 2,
                _ => 0,
            },
            Self::Explored => match (occupancy, cell & cell_bits::EXPLORED != 0) {
                (2, true) => 2,
                (2, false) => 3,
                (_, true) => 1,
                _ => 0,
            },
        }
    }
}

/// RGB palette of the PNG: unknown, free, occupied, visited.
pub const PALETTE: [u8; 12] = [
    0x80, 0x80, 0x80, // unknown: grey
    0xff, 0xff, 0xff, // free: white
    0x00, 0x00, 0x00, // occupied: black
    0x3c, 0xb0, 0x43, // visited: green
];

/// The palette entry of a cell byte.
fn palette_index(cell: u8) -> u8 {
    match cell & cell_bits::OCCUPANCY {
        2 => 2,
        _ if cell & cell_bits::VISITED != 0 => 3,
        1 => 1,
        _ => 0,
    }
}

/// Applies `header` + `payload` to `map`, starting a new map when there is
/// none or the geometry changed, and says whether the map changed. A tile
/// the map holds already (the mapper sends every tile again now and then,
/// for late joiners) changes nothing: the map is not copied and its
/// version stays, so nobody downstream redraws it.
pub fn apply_tile(
    map: &mut Option<Arc<MapGrid>>,
    header: &TileHeader,
    payload: &[u8],
) -> Result<bool, TileError> {
    let geometry = geometry_of(header);
    geometry.check()?;
    let tile = rect_of(header);
    tile.check(&geometry, payload.len())?;
    if let Some(grid) = map.as_mut().filter(|g| g.geometry == geometry) {
        let held = tile
            .rows(payload)
            .all(|(y, row)| grid.row_holds(y as usize, tile.x0 as usize, row));
        if held {
            if header.revision > grid.revision {
                Arc::make_mut(grid).revision = header.revision;
            }
            return Ok(false);
        }
    }
    // Versions keep counting across a change of geometry, so a version
    // never names two different maps.
    let prior_version = map.as_ref().map_or(0, |g| g.version);
    if map.as_ref().is_some_and(|g| g.geometry != geometry) {
        *map = None;
    }
    let grid = Arc::make_mut(map.get_or_insert_with(|| {
        let mut grid = MapGrid::new(geometry);
        grid.version = prior_version;
        Arc::new(grid)
    }));
    for (y, row) in tile.rows(payload) {
        grid.write_row(y as usize, tile.x0 as usize, row);
    }
    grid.revision = grid.revision.max(header.revision);
    grid.version += 1;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(x0: u32, y0: u32, width: u32, height: u32) -> TileHeader {
        TileHeader {
            map_width: 100,
            map_height: 70,
            resolution: 0.1,
            origin_x: 0.0,
            origin_y: 0.0,
            x0,
            y0,
            width,
            height,
            revision: 1,
        }
    }

    #[test]
    fn tiles_in_any_order_assemble_the_map() {
        let mut map = None;
        // Upper-right tile first, then the lower-left one.
        let h = header(64, 64, 36, 6);
        apply_tile(&mut map, &h, &vec![2u8; 36 * 6]).unwrap();
        let h = header(0, 0, 64, 64);
        let mut cells = vec![1u8; 64 * 64];
        cells[0] = 1 | cell_bits::VISITED; // (0, 0)
        cells[64 + 5] = 2; // (5, 1)
        apply_tile(&mut map, &h, &cells).unwrap();
        let map = map.unwrap();
        assert_eq!(map.cell(0, 0), Some(1 | cell_bits::VISITED));
        assert_eq!(map.cell(5, 1), Some(2));
        assert_eq!(map.cell(63, 63), Some(1));
        assert_eq!(map.cell(99, 69), Some(2));
        assert_eq!(map.cell(64, 0), Some(0));
        assert_eq!(map.cell(100, 0), None);
        let c = map.counts();
        assert_eq!(c.free, 64 * 64 - 1);
        assert_eq!(c.occupied, 36 * 6 + 1);
        assert_eq!(c.visited_free, 1);
        assert_eq!(c.unknown, 100 * 70 - c.free - c.occupied);
        assert_eq!(map.version(), 2);
    }

    #[test]
    fn unaligned_tiles_and_overwrites_keep_counts_right() {
        let mut map = None;
        apply_tile(&mut map, &header(60, 10, 10, 3), &[1u8; 30]).unwrap();
        apply_tile(&mut map, &header(62, 11, 4, 1), &[2u8; 4]).unwrap();
        let m = map.as_ref().unwrap();
        assert_eq!(m.cell(61, 11), Some(1));
        assert_eq!(m.cell(62, 11), Some(2));
        assert_eq!(m.cell(65, 11), Some(2));
        assert_eq!(m.cell(66, 11), Some(1));
        assert_eq!(m.counts().free, 26);
        assert_eq!(m.counts().occupied, 4);
    }

    #[test]
    fn a_tile_the_map_holds_already_changes_nothing() {
        let mut map = None;
        let cells: Vec<u8> = (0..64 * 64).map(|i| (i % 3) as u8).collect();
        assert_eq!(
            apply_tile(&mut map, &header(0, 0, 64, 64), &cells),
            Ok(true)
        );
        let before = map.clone().unwrap();
        // The mapper's refresh: the same cells, a later revision.
        let mut h = header(0, 0, 64, 64);
        h.revision = 9;
        assert_eq!(apply_tile(&mut map, &h, &cells), Ok(false));
        let after = map.clone().unwrap();
        assert_eq!(after.version(), before.version(), "no redraw downstream");
        assert_eq!(after.revision(), 9);
        // One cell different is a change.
        let mut changed = cells.clone();
        changed[64 * 64 - 1] = 2;
        assert_eq!(apply_tile(&mut map, &h, &changed), Ok(true));
        assert_eq!(map.unwrap().version(), before.version() + 1);
    }

    #[test]
    fn snapshot_is_not_changed_by_later_tiles() {
        let mut map = None;
        apply_tile(&mut map, &header(0, 0, 2, 1), &[1, 1]).unwrap();
        let snapshot = map.clone().unwrap();
        apply_tile(&mut map, &header(0, 0, 2, 1), &[2, 2]).unwrap();
        assert_eq!(snapshot.cell(0, 0), Some(1));
        assert_eq!(map.unwrap().cell(0, 0), Some(2));
    }

    #[test]
    fn bad_tiles_are_refused() {
        let mut map = None;
        assert!(matches!(
            apply_tile(&mut map, &header(95, 0, 10, 1), &[0; 10]),
            Err(TileError::OutOfBounds { .. })
        ));
        assert!(matches!(
            apply_tile(&mut map, &header(0, 0, 10, 1), &[0; 9]),
            Err(TileError::BadPayload { .. })
        ));
        let mut h = header(u32::MAX, 0, 2, 1);
        assert!(apply_tile(&mut map, &h, &[0; 2]).is_err());
        h = header(0, 0, 1, 1);
        h.map_width = 0;
        assert!(matches!(
            apply_tile(&mut map, &h, &[0]),
            Err(TileError::BadMapSize { .. })
        ));
        h = header(0, 0, 1, 1);
        h.resolution = f64::NAN;
        assert_eq!(apply_tile(&mut map, &h, &[0]), Err(TileError::BadGeometry));
        assert!(map.is_none());
    }

    #[test]
    fn new_geometry_starts_a_new_map() {
        let mut map = None;
        apply_tile(&mut map, &header(0, 0, 1, 1), &[2]).unwrap();
        let mut h = header(0, 0, 1, 1);
        h.map_width = 50;
        apply_tile(&mut map, &h, &[1]).unwrap();
        let m = map.unwrap();
        assert_eq!(m.geometry().width, 50);
        assert_eq!(m.counts().occupied, 0);
        assert_eq!(m.version(), 2, "versions keep counting");
    }

    #[test]
    fn png_of_a_multi_chunk_map_matches_the_cells() {
        let mut map = None;
        let mut h = header(0, 0, 100, 70);
        let cells: Vec<u8> = (0..100 * 70).map(|i| (i % 7) as u8).collect();
        h.revision = 3;
        apply_tile(&mut map, &h, &cells).unwrap();
        let map = map.unwrap();
        let mut decoder = png::Decoder::new(std::io::Cursor::new(
            map.layer_png(Layer::Combined).unwrap(),
        ));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        for y in 0..70u32 {
            for x in 0..100u32 {
                let pixel = buf[((69 - y) * 100 + x) as usize];
                assert_eq!(
                    pixel,
                    palette_index(map.cell(x, y).unwrap()),
                    "cell ({x}, {y})"
                );
            }
        }
    }

    fn decode_indexed(bytes: Vec<u8>) -> (u32, u32, Vec<u8>) {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    #[test]
    fn layers_colour_the_cells_they_show() {
        let mut map = None;
        let mut h = header(0, 0, 4, 1);
        h.map_width = 4;
        h.map_height = 1;
        let e = cell_bits::EXPLORED;
        // unknown, free + visited, occupied + explored, free + explored
        apply_tile(&mut map, &h, &[0, 1 | cell_bits::VISITED, 2 | e, 1 | e]).unwrap();
        let map = map.unwrap();
        let pixels = |l| decode_indexed(map.layer_png(l).unwrap()).2;
        assert_eq!(pixels(Layer::Combined), [0, 3, 2, 1]);
        assert_eq!(pixels(Layer::Obstacles), [0, 1, 2, 1]);
        assert_eq!(pixels(Layer::Visited), [0, 3, 2, 1]);
        assert_eq!(pixels(Layer::Explored), [0, 0, 2, 1]);
        for l in Layer::ALL {
            assert_eq!(Layer::from_name(l.name()), Some(l));
            let colours = l.palette().len() / 3;
            assert!(pixels(l).iter().all(|&p| (p as usize) < colours), "{l:?}");
        }
        assert_eq!(Layer::from_name("potential"), None);
    }

    #[test]
    fn cells_image_round_trips() {
        let mut map = None;
        let h = header(0, 0, 100, 70);
        let cells: Vec<u8> = (0..100 * 70).map(|i| (i % 16) as u8).collect();
        apply_tile(&mut map, &h, &cells).unwrap();
        let map = map.unwrap();
        let png = map.to_cells_png().unwrap();
        let back = MapGrid::from_cells_png(map.geometry(), &png).unwrap();
        for y in 0..70 {
            for x in 0..100 {
                assert_eq!(back.cell(x, y), map.cell(x, y));
            }
        }
        assert_eq!(back.counts(), map.counts());
        let grid = map.to_grid_map();
        assert_eq!(
            grid.get(5, 2),
            tankerino_map::Cell::from_u8(map.cell(5, 2).unwrap() & 3)
        );
        assert_eq!(grid.free_cells() as u64, map.counts().free);
        let same = MapGrid::from_cells(map.geometry(), &cells).unwrap();
        assert_eq!(same.counts(), map.counts());
        assert_eq!(same.cell(7, 3), map.cell(7, 3));
        let mut other = map.geometry();
        other.width = 99;
        assert_eq!(
            MapGrid::from_cells_png(other, &png).unwrap_err(),
            CellsError::Shape
        );
        assert!(MapGrid::from_cells_png(map.geometry(), b"not a png").is_err());
        assert_eq!(
            MapGrid::from_cells(map.geometry(), &cells[1..]).unwrap_err(),
            CellsError::Shape
        );
    }

    #[test]
    fn png_is_north_up_with_the_palette() {
        let mut map = None;
        let mut h = header(0, 0, 2, 2);
        h.map_width = 2;
        h.map_height = 2;
        // Bottom row: free, occupied; top row: visited, unknown.
        apply_tile(&mut map, &h, &[1, 2, 1 | cell_bits::VISITED, 0]).unwrap();
        let png_bytes = map.unwrap().layer_png(Layer::Combined).unwrap();
        let mut decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (2, 2));
        assert_eq!(&buf[..info.buffer_size()], &[3, 0, 1, 2]);
    }
}
