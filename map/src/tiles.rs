//! A map sent in tiles: the rules every receiver applies, and the grid a
//! receiver assembles from them.
//!
//! The mapper publishes its grid as tiles (ipc-types' `TileHeader` and one
//! byte per cell). Each tile names the whole map's [`MapGeometry`] and its
//! own [`TileRect`]; a tile whose geometry differs from the map's starts a
//! new map. A receiver checks each tile ([`MapGeometry::check`],
//! [`TileRect::check`]):
//!
//! - the geometry is usable: at least one cell, at most [`MAX_CELLS`]
//!   (the limit the loader has too, so every map that loads can be sent),
//!   a finite positive resolution and a finite origin;
//! - the tile lies inside the map and its payload holds one byte per cell;
//! - the map is complete once every tile slot (the map cut into squares of
//!   the tile size, the last ones clipped) has been covered by a tile.
//!
//! A refused tile changes nothing, not even the map it would have replaced.
//! [`GridAssembler`] keeps the occupancy as a [`GridMap`] and hands it out
//! once complete (the planner's view); the web gateway keeps every cell
//! byte in its own chunked grid, shown before it is complete, and checks
//! its tiles with the same [`MapGeometry`] and [`TileRect`].
//!
//! A cell byte's low two bits are its occupancy as a [`Cell`] value
//! (ipc-types' `cell_bits::OCCUPANCY`); [`GridAssembler`] ignores the
//! other bits.

use crate::{Cell, GridMap, MAX_CELLS};

/// Mask of a cell byte's occupancy bits.
const OCCUPANCY_BITS: u8 = 0b11;

/// The whole map's geometry, as every tile states it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapGeometry {
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution: f64,
    /// World x of the lower-left corner, metres.
    pub origin_x: f64,
    /// World y of the lower-left corner, metres.
    pub origin_y: f64,
}

impl MapGeometry {
    /// Width times height.
    pub fn cells(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// Checks that the geometry is usable: 1 to [`MAX_CELLS`] cells, a
    /// finite positive resolution and a finite origin.
    pub fn check(&self) -> Result<(), TileError> {
        let cells = self.cells();
        if cells == 0 || cells > MAX_CELLS {
            return Err(TileError::BadMapSize {
                width: self.width,
                height: self.height,
            });
        }
        if !(self.resolution.is_finite()
            && self.resolution > 0.0
            && self.origin_x.is_finite()
            && self.origin_y.is_finite())
        {
            return Err(TileError::BadGeometry);
        }
        Ok(())
    }

    /// An all-unknown grid of this geometry.
    pub fn blank_grid(&self) -> GridMap {
        GridMap::new(
            self.width as usize,
            self.height as usize,
            self.resolution,
            (self.origin_x, self.origin_y),
            Cell::Unknown,
        )
    }
}

/// Where a tile lies in the map, in cells; its payload is `width x height`
/// bytes, row by row from its bottom row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileRect {
    /// Column of the tile's lower-left cell.
    pub x0: u32,
    /// Row of the tile's lower-left cell.
    pub y0: u32,
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
}

impl TileRect {
    /// Checks that the tile lies inside `geometry` and that `payload_len`
    /// is one byte per cell.
    pub fn check(&self, geometry: &MapGeometry, payload_len: usize) -> Result<(), TileError> {
        let fits =
            |start: u32, len: u32, max: u32| start.checked_add(len).is_some_and(|end| end <= max);
        if !fits(self.x0, self.width, geometry.width)
            || !fits(self.y0, self.height, geometry.height)
        {
            return Err(TileError::OutOfBounds {
                x0: self.x0,
                y0: self.y0,
                width: self.width,
                height: self.height,
            });
        }
        let expected = u64::from(self.width) * u64::from(self.height);
        if payload_len as u64 != expected {
            return Err(TileError::BadPayload {
                expected,
                got: payload_len,
            });
        }
        Ok(())
    }

    /// The payload's rows with the map row each belongs to: `(y, row)`.
    /// The tile must have passed [`TileRect::check`].
    pub fn rows<'a>(&self, payload: &'a [u8]) -> impl Iterator<Item = (u32, &'a [u8])> + 'a {
        let y0 = self.y0;
        payload
            .chunks_exact(self.width.max(1) as usize)
            .zip(0..self.height)
            .map(move |(row, r)| (y0 + r, row))
    }
}

/// Why a tile was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TileError {
    /// The map's dimensions are zero or above [`MAX_CELLS`].
    #[error("map of {width} x {height} cells is empty or over the limit of {MAX_CELLS} cells")]
    BadMapSize {
        /// Map width in cells.
        width: u32,
        /// Map height in cells.
        height: u32,
    },
    /// The resolution is not a positive finite number, or the origin is not finite.
    #[error("map resolution or origin is not a finite positive value")]
    BadGeometry,
    /// The tile reaches outside the map.
    #[error("tile at ({x0}, {y0}) of {width} x {height} cells leaves the map")]
    OutOfBounds {
        /// Tile column.
        x0: u32,
        /// Tile row.
        y0: u32,
        /// Tile width.
        width: u32,
        /// Tile height.
        height: u32,
    },
    /// The payload does not hold width x height bytes.
    #[error("tile payload has {got} bytes, expected {expected}")]
    BadPayload {
        /// Bytes expected.
        expected: u64,
        /// Bytes received.
        got: usize,
    },
}

/// What [`TileAssembly::accept`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Accepted {
    /// The tile belongs to the current map.
    SameMap,
    /// The tile starts a new map (the first tile, or another geometry):
    /// the receiver starts an all-unknown grid before writing it.
    NewMap,
}

/// The current map's geometry and which of its tile slots have come.
#[derive(Debug, Clone)]
struct TileAssembly {
    tile_size: u32,
    geometry: Option<MapGeometry>,
    slots_x: u32,
    seen: Vec<bool>,
    seen_count: usize,
}

impl TileAssembly {
    /// No map yet; the map is cut into slots of `tile_size` cells a side
    /// (the mapper's tile size; at least 1).
    fn new(tile_size: u32) -> Self {
        Self {
            tile_size: tile_size.max(1),
            geometry: None,
            slots_x: 0,
            seen: Vec::new(),
            seen_count: 0,
        }
    }

    /// Checks a tile of a map of `geometry` with `payload_len` bytes; on
    /// success notes the slots it covers whole and says whether it starts
    /// a new map. A refused tile changes nothing.
    fn accept(
        &mut self,
        geometry: MapGeometry,
        tile: TileRect,
        payload_len: usize,
    ) -> Result<Accepted, TileError> {
        geometry.check()?;
        tile.check(&geometry, payload_len)?;
        let accepted = if self.geometry == Some(geometry) {
            Accepted::SameMap
        } else {
            let t = self.tile_size;
            self.slots_x = geometry.width.div_ceil(t);
            let slots = self.slots_x as usize * geometry.height.div_ceil(t) as usize;
            self.seen = vec![false; slots];
            self.seen_count = 0;
            self.geometry = Some(geometry);
            Accepted::NewMap
        };
        self.cover(&geometry, &tile);
        Ok(accepted)
    }

    /// Marks the slots `tile` covers whole.
    fn cover(&mut self, g: &MapGeometry, tile: &TileRect) {
        let t = self.tile_size;
        // Slots along one axis whose whole extent lies in [start, start + len).
        let whole = |start: u32, len: u32, size: u32| {
            let end = start + len;
            let first = start.div_ceil(t);
            let last = end.div_ceil(t); // exclusive, if the clipped last slot ends at `end`
            (first..last).filter(move |&s| s * t >= start && ((s + 1) * t).min(size) <= end)
        };
        for sy in whole(tile.y0, tile.height, g.height) {
            for sx in whole(tile.x0, tile.width, g.width) {
                let i = sy as usize * self.slots_x as usize + sx as usize;
                if !self.seen[i] {
                    self.seen[i] = true;
                    self.seen_count += 1;
                }
            }
        }
    }

    /// Tile slots covered so far, and how many the map has.
    fn progress(&self) -> (usize, usize) {
        (self.seen_count, self.seen.len())
    }

    /// Whether every tile slot of the current map has been covered.
    fn is_complete(&self) -> bool {
        !self.seen.is_empty() && self.seen_count == self.seen.len()
    }
}

/// Assembles tiles into a [`GridMap`] of their occupancy; hands the map
/// out once it is complete, and again whenever it changed.
#[derive(Debug, Clone)]
pub struct GridAssembler {
    assembly: TileAssembly,
    map: Option<GridMap>,
    changed: bool,
}

impl GridAssembler {
    /// No map yet; tiles are `tile_size` cells a side.
    pub fn new(tile_size: u32) -> Self {
        Self {
            assembly: TileAssembly::new(tile_size),
            map: None,
            changed: false,
        }
    }

    /// Applies one tile, checked as the module documentation says; a
    /// refused tile changes nothing.
    pub fn add(
        &mut self,
        geometry: MapGeometry,
        tile: TileRect,
        payload: &[u8],
    ) -> Result<(), TileError> {
        let covered = self.assembly.progress().0;
        if self.assembly.accept(geometry, tile, payload.len())? == Accepted::NewMap {
            self.map = Some(geometry.blank_grid());
        }
        let map = self.map.as_mut().expect("an accepted tile has a map");
        for (y, row) in tile.rows(payload) {
            for (dx, &b) in row.iter().enumerate() {
                let (x, y) = (tile.x0 as usize + dx, y as usize);
                let c = Cell::from_u8(b & OCCUPANCY_BITS);
                if map.cells()[map.index(x, y)] != c {
                    map.set(x, y, c);
                    self.changed = true;
                }
            }
        }
        if self.assembly.progress().0 != covered {
            self.changed = true;
        }
        Ok(())
    }

    /// The map, if it is complete and changed since it was last taken.
    pub fn take_if_changed(&mut self) -> Option<GridMap> {
        if self.changed && self.assembly.is_complete() {
            self.changed = false;
            return self.map.clone();
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry(width: u32, height: u32) -> MapGeometry {
        MapGeometry {
            width,
            height,
            resolution: 0.1,
            origin_x: 0.0,
            origin_y: 0.0,
        }
    }

    fn rect(x0: u32, y0: u32, width: u32, height: u32) -> TileRect {
        TileRect {
            x0,
            y0,
            width,
            height,
        }
    }

    #[test]
    fn tiles_out_of_bounds_or_with_a_wrong_payload_are_refused() {
        let g = geometry(100, 70);
        let mut a = GridAssembler::new(64);
        assert!(matches!(
            a.add(g, rect(95, 0, 10, 1), &[1; 10]),
            Err(TileError::OutOfBounds { .. })
        ));
        assert!(matches!(
            a.add(g, rect(0, 65, 1, 6), &[1; 6]),
            Err(TileError::OutOfBounds { .. })
        ));
        // x0 + width overflows u32: refused, not wrapped.
        assert!(matches!(
            a.add(g, rect(u32::MAX, 0, 2, 1), &[1; 2]),
            Err(TileError::OutOfBounds { .. })
        ));
        assert!(matches!(
            a.add(g, rect(0, 0, 10, 1), &[1; 9]),
            Err(TileError::BadPayload {
                expected: 10,
                got: 9
            })
        ));
        assert_eq!(a.assembly.geometry, None, "nothing was accepted");
        // A refused tile of another geometry keeps the map there is.
        a.add(g, rect(0, 0, 1, 1), &[1]).unwrap();
        assert!(a
            .add(geometry(50, 50), rect(49, 49, 2, 2), &[1; 4])
            .is_err());
        assert_eq!(a.assembly.geometry, Some(g));
    }

    #[test]
    fn maps_over_the_size_limit_or_without_cells_are_refused() {
        let mut a = GridAssembler::new(64);
        // 6001 x 6000 cells: one row over MAX_CELLS (36 million).
        let big = geometry(6001, 6000);
        assert!(big.cells() > MAX_CELLS);
        assert!(matches!(
            a.add(big, rect(0, 0, 1, 1), &[1]),
            Err(TileError::BadMapSize { .. })
        ));
        let limit = geometry(6000, 6000);
        assert_eq!(limit.cells(), MAX_CELLS);
        assert_eq!(limit.check(), Ok(()));
        assert!(matches!(
            a.add(geometry(0, 5), rect(0, 0, 0, 0), &[]),
            Err(TileError::BadMapSize { .. })
        ));
        let mut nan = geometry(4, 4);
        nan.resolution = f64::NAN;
        assert_eq!(
            a.add(nan, rect(0, 0, 1, 1), &[1]),
            Err(TileError::BadGeometry)
        );
        let mut far = geometry(4, 4);
        far.origin_y = f64::INFINITY;
        assert_eq!(far.check(), Err(TileError::BadGeometry));
        assert!(a.take_if_changed().is_none());
    }

    #[test]
    fn the_map_is_complete_only_when_every_tile_has_come() {
        // 100 x 70 cells in 64-cell tiles: 2 x 2 slots, the last clipped.
        let g = geometry(100, 70);
        let mut a = GridAssembler::new(64);
        let tiles = [
            (rect(64, 64, 36, 6), 2u8),
            (rect(0, 0, 64, 64), 1),
            (rect(64, 0, 36, 64), 1),
            (rect(0, 64, 64, 6), 1),
        ];
        for (i, (t, cell)) in tiles.iter().enumerate() {
            assert!(a.take_if_changed().is_none(), "incomplete after {i} tiles");
            let payload = vec![*cell; (t.width * t.height) as usize];
            a.add(g, *t, &payload).unwrap();
            assert_eq!(a.assembly.progress(), (i + 1, 4));
        }
        assert!(a.assembly.is_complete());
        let map = a.take_if_changed().expect("complete");
        assert_eq!((map.width(), map.height()), (100, 70));
        assert_eq!(map.get(99, 69), Cell::Occupied);
        assert_eq!(map.get(0, 0), Cell::Free);
        assert_eq!(map.free_cells(), 100 * 70 - 36 * 6);
        // Nothing new: nothing handed out; a changed cell: the map again.
        assert!(a.take_if_changed().is_none());
        a.add(g, rect(0, 0, 1, 1), &[1]).unwrap();
        assert!(a.take_if_changed().is_none(), "the same cell");
        a.add(g, rect(0, 0, 1, 1), &[2 | 0b100]).unwrap();
        assert_eq!(a.take_if_changed().unwrap().get(0, 0), Cell::Occupied);
    }

    #[test]
    fn a_partial_tile_covers_no_slot_and_a_new_geometry_starts_over() {
        let g = geometry(10, 10);
        let mut a = GridAssembler::new(8);
        a.add(g, rect(0, 0, 8, 7), &[1; 56]).unwrap();
        a.add(g, rect(4, 0, 5, 8), &[1; 40]).unwrap();
        assert_eq!(a.assembly.progress(), (0, 4), "no slot covered whole");
        a.add(g, rect(0, 0, 10, 10), &[1; 100]).unwrap();
        assert!(a.assembly.is_complete());
        assert!(a.take_if_changed().is_some());
        let moved = MapGeometry { origin_x: 1.0, ..g };
        let mut t = TileAssembly::new(8);
        assert_eq!(t.accept(g, rect(0, 0, 1, 1), 1), Ok(Accepted::NewMap));
        assert_eq!(t.accept(g, rect(1, 0, 1, 1), 1), Ok(Accepted::SameMap));
        assert_eq!(t.accept(moved, rect(0, 0, 1, 1), 1), Ok(Accepted::NewMap));
        a.add(moved, rect(8, 8, 2, 2), &[2; 4]).unwrap();
        assert_eq!(a.assembly.progress(), (1, 4));
        assert!(a.take_if_changed().is_none(), "a new map, incomplete");
    }

    #[test]
    fn rows_name_their_map_row() {
        let t = rect(3, 5, 2, 3);
        let payload = [1, 2, 3, 4, 5, 6];
        let rows: Vec<(u32, &[u8])> = t.rows(&payload).collect();
        assert_eq!(
            rows,
            [(5, &[1u8, 2][..]), (6, &[3, 4][..]), (7, &[5, 6][..])]
        );
        assert_eq!(rect(0, 0, 0, 4).rows(&[]).count(), 0);
    }
}
