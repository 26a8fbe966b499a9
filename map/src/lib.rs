//! Occupancy grid maps of a lawn: the grid type, loading from PNG or ROS
//! map_server YAML with validation, and the distance transform that planners
//! and the simulator use for clearance; the PNG encoders every crate draws
//! with ([`encode_gray8`], [`encode_gray16`], [`encode_indexed`]); and
//! [`write_atomic`], the one way every crate replaces a file. [`tiles`]
//! assembles a map sent in tiles, under the one size limit [`MAX_CELLS`].
//! [`b64`] writes an image as a `data:` URI.
//!
//! Frame (ROS REP 103): x right, y up, metres. Cell `(0, 0)` is the
//! bottom-left cell; its lower-left corner sits at [`GridMap::origin`].
//! A PNG's top row is therefore the grid's last row.

pub mod b64;
mod distance;
mod files;
mod image;
mod load;
pub mod manage;
pub mod reach;
pub mod safety;
pub mod tiles;

pub use distance::{distance_to_blocked, distance_to_mask};
pub use files::write_atomic;
pub use image::{encode_gray16, encode_gray8, encode_indexed, encode_png};
pub use load::{load_map, parse_png, LoadLimits, MapError, MapYaml};

/// The largest map anywhere in the system, in cells (a 600 m x 600 m lawn
/// at 10 cm): the loader's default limit ([`LoadLimits`]), and the limit of
/// every receiver of the mapper's tiles ([`tiles`]: the planner, the web
/// gateway), so a map that loads is never refused further on.
pub const MAX_CELLS: u64 = 36_000_000;

/// What a cell of the lawn is known to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Cell {
    /// Not known: neither seen free nor seen occupied.
    Unknown = 0,
    /// Free lawn that the mower may drive on.
    Free = 1,
    /// An obstacle, or outside the lawn.
    Occupied = 2,
}

impl Cell {
    /// The cell from its byte value; any value other than 1 or 2 is unknown.
    pub fn from_u8(v: u8) -> Cell {
        match v {
            1 => Cell::Free,
            2 => Cell::Occupied,
            _ => Cell::Unknown,
        }
    }
}

/// A rectangular occupancy grid with square cells.
#[derive(Clone, Debug, PartialEq)]
pub struct GridMap {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    cells: Vec<Cell>,
}

impl GridMap {
    /// A grid of `width` x `height` cells of `resolution` metres, every cell `fill`.
    pub fn new(
        width: usize,
        height: usize,
        resolution: f64,
        origin: (f64, f64),
        fill: Cell,
    ) -> Self {
        Self {
            width,
            height,
            resolution,
            origin,
            cells: vec![fill; width * height],
        }
    }

    /// Cells per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Edge length of one cell in metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// World position of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> (f64, f64) {
        self.origin
    }

    /// All cells, row by row from the bottom row up.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Index of cell `(cx, cy)` into [`GridMap::cells`].
    pub fn index(&self, cx: usize, cy: usize) -> usize {
        cy * self.width + cx
    }

    /// The cell at `(cx, cy)`; outside the grid counts as occupied.
    pub fn get(&self, cx: i64, cy: i64) -> Cell {
        if cx < 0 || cy < 0 || cx as usize >= self.width || cy as usize >= self.height {
            return Cell::Occupied;
        }
        self.cells[cy as usize * self.width + cx as usize]
    }

    /// Sets the cell at `(cx, cy)`; outside the grid is ignored.
    pub fn set(&mut self, cx: usize, cy: usize, value: Cell) {
        if cx < self.width && cy < self.height {
            let i = self.index(cx, cy);
            self.cells[i] = value;
        }
    }

    /// The cell containing world point `(x, y)`, unbounded (may lie outside the grid).
    pub fn world_to_cell(&self, x: f64, y: f64) -> (i64, i64) {
        (
            ((x - self.origin.0) / self.resolution).floor() as i64,
            ((y - self.origin.1) / self.resolution).floor() as i64,
        )
    }

    /// The world position of the centre of cell `(cx, cy)`.
    pub fn cell_center(&self, cx: i64, cy: i64) -> (f64, f64) {
        (
            self.origin.0 + (cx as f64 + 0.5) * self.resolution,
            self.origin.1 + (cy as f64 + 0.5) * self.resolution,
        )
    }

    /// Number of free cells.
    pub fn free_cells(&self) -> usize {
        self.cells.iter().filter(|c| **c == Cell::Free).count()
    }

    /// Width and height of the grid in metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution,
            self.height as f64 * self.resolution,
        )
    }
}

/// The garden built into the binary: a 6 m x 4 m lawn with a fence around
/// it, a round tree, a rectangular flower bed and a shed in one corner, at
/// 10 cm per cell. It is small enough that a whole mission takes minutes.
pub fn builtin_garden() -> GridMap {
    let res = 0.10;
    let (w, h) = (60usize, 40usize);
    let mut map = GridMap::new(w, h, res, (0.0, 0.0), Cell::Free);
    for cy in 0..h {
        for cx in 0..w {
            let (x, y) = map.cell_center(cx as i64, cy as i64);
            let fence = cx == 0 || cy == 0 || cx == w - 1 || cy == h - 1;
            let tree = (x - 1.8).hypot(y - 2.4) < 0.35;
            let bed = (3.4..4.4).contains(&x) && (0.9..1.5).contains(&y);
            let shed = x > 5.0 && y > 3.0;
            if fence || tree || bed || shed {
                map.set(cx, cy, Cell::Occupied);
            }
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_frames_agree() {
        let map = GridMap::new(10, 5, 0.1, (1.0, 2.0), Cell::Free);
        assert_eq!(map.world_to_cell(1.05, 2.05), (0, 0));
        assert_eq!(map.world_to_cell(1.95, 2.45), (9, 4));
        assert_eq!(map.world_to_cell(0.95, 2.05), (-1, 0));
        let (x, y) = map.cell_center(3, 2);
        assert!((x - 1.35).abs() < 1e-9 && (y - 2.25).abs() < 1e-9);
        assert_eq!(map.get(-1, 0), Cell::Occupied);
        assert_eq!(map.get(0, 5), Cell::Occupied);
    }

    #[test]
    fn builtin_garden_has_lawn_and_obstacles() {
        let g = builtin_garden();
        assert!(g.free_cells() > 1500);
        assert_eq!(g.get(0, 0), Cell::Occupied);
        let (tx, ty) = g.world_to_cell(1.8, 2.4);
        assert_eq!(g.get(tx, ty), Cell::Occupied);
        assert_eq!(g.get(10, 10), Cell::Free);
    }
}
