//! What lies on the ground, as the camera sees it: a garden turned into a
//! raster of [`Ground`] kinds.
//!
//! [`GroundRaster::from_garden`] paints the garden's features cell by cell
//! (a cell is what covers its centre), in order, each over the one before:
//! everything [`Ground::Verge`] (the off-limits ground beyond an open
//! edge), passages and the dock's base [`Ground::Paving`], zones
//! [`Ground::Lawn`], no-go areas [`Ground::Water`] (a name with "pond" or
//! "water") or [`Ground::Bed`], walls and obstacles [`Ground::Wall`]. Each
//! polygon is filled row by row between the crossings of the row's centre
//! line with its rings (even-odd, holes included), so the cost is the
//! cells painted, not cells times polygons. The raster reaches
//! [`RASTER_MARGIN_M`] beyond the garden, further than the camera sees
//! from anywhere on it.
//!
//! The renderer looks the ground up here; [`GroundRaster::lawn_map`] gives
//! the localizer the same lawn as a [`GridMap`] for its lawn-edge distance
//! field, so the detector's edges and the localizer's are one edge.

use std::sync::atomic::{AtomicU64, Ordering};

use geo::{BoundingRect, LineString, Polygon};
use tankerino_garden::Garden;
use tankerino_map::{Cell, GridMap};

/// How far the raster reaches beyond the garden's features, metres: more
/// than the camera's range, so that it never sees the raster's own edge.
pub const RASTER_MARGIN_M: f64 = 4.0;

/// How far the renderer moves a lawn's (or any) edge to and fro to make it
/// ragged, metres; cells within this of another kind are marked for it.
pub(crate) const RAGGEDNESS_M: f64 = 0.012;

/// The most cells a raster may have (a 200 m x 200 m garden at 5 cm).
pub const MAX_RASTER_CELLS: u64 = 16_000_000;

/// A kind of ground.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Ground {
    /// Off-limits ground beyond an open edge: gravel, soil, a border; not
    /// grass. What the raster holds where the garden says nothing.
    Verge = 0,
    /// Grass: a zone's lawn.
    Lawn = 1,
    /// A path or a slab: passages and the dock's base.
    Paving = 2,
    /// A flower or vegetable bed: a no-go area.
    Bed = 3,
    /// A pond: a no-go area named so.
    Water = 4,
    /// The footprint of something solid: a wall, a fence, an obstacle.
    Wall = 5,
}

impl Ground {
    /// Its byte in a raster.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The kind of a raster byte, `None` for a byte that is none.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => Self::Verge,
            1 => Self::Lawn,
            2 => Self::Paving,
            3 => Self::Bed,
            4 => Self::Water,
            5 => Self::Wall,
            _ => return None,
        })
    }
}

/// Why a garden's ground raster was not made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GroundError {
    /// The cell size is not a positive, finite number of metres.
    #[error("the raster's resolution must be a positive number of metres, not {0}")]
    BadResolution(f64),
    /// The garden's outline is not finite.
    #[error("the garden's bounds are not finite")]
    BadBounds,
    /// The raster would hold more than [`MAX_RASTER_CELLS`] cells.
    #[error(
        "a raster of {width} x {height} cells is more than the {limit} cells a raster may have"
    )]
    TooLarge {
        /// Cells per row it would have.
        width: u64,
        /// Rows it would have.
        height: u64,
        /// [`MAX_RASTER_CELLS`].
        limit: u64,
    },
}

/// Numbers every raster made in this process, so that a renderer knows a
/// raster it has seen (its cached shadows) from one it has not.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// A garden as ground kinds: square cells, one byte each ([`Ground::code`]),
/// row 0 at the bottom (south), cell `(0, 0)`'s lower-left corner at
/// [`GroundRaster::origin`].
#[derive(Clone, Debug)]
pub struct GroundRaster {
    origin: (f64, f64),
    resolution: f64,
    /// `1 / resolution`.
    inverse: f64,
    width: usize,
    height: usize,
    cells: Vec<u8>,
    /// Cells within [`RAGGEDNESS_M`] of a cell of another kind.
    border: Vec<bool>,
    /// Which raster this is; a clone is the same raster.
    id: u64,
}

impl PartialEq for GroundRaster {
    fn eq(&self, other: &Self) -> bool {
        self.origin == other.origin
            && self.resolution == other.resolution
            && self.width == other.width
            && self.height == other.height
            && self.cells == other.cells
    }
}

impl GroundRaster {
    /// The ground of `garden` in cells of `resolution_m` metres, reaching
    /// [`RASTER_MARGIN_M`] beyond its features (see the module doc for
    /// what each kind is painted from).
    pub fn from_garden(garden: &Garden, resolution_m: f64) -> Result<Self, GroundError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GroundError::BadResolution(resolution_m));
        }
        let ((x0, y0), (x1, y1)) = garden.bounds();
        if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
            return Err(GroundError::BadBounds);
        }
        let res = resolution_m;
        let ox = ((x0 - RASTER_MARGIN_M) / res).floor() * res;
        let oy = ((y0 - RASTER_MARGIN_M) / res).floor() * res;
        let w = ((x1 + RASTER_MARGIN_M - ox) / res).ceil().max(1.0);
        let h = ((y1 + RASTER_MARGIN_M - oy) / res).ceil().max(1.0);
        // Compared as floats first: a tiny resolution gives counts no
        // integer holds.
        if w * h > MAX_RASTER_CELLS as f64 {
            return Err(GroundError::TooLarge {
                width: w.min(u64::MAX as f64) as u64,
                height: h.min(u64::MAX as f64) as u64,
                limit: MAX_RASTER_CELLS,
            });
        }
        let (width, height) = (w as usize, h as usize);
        let mut raster = Self {
            origin: (ox, oy),
            resolution: res,
            inverse: 1.0 / res,
            width,
            height,
            cells: vec![Ground::Verge.code(); width * height],
            border: Vec::new(),
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        };
        for passage in &garden.passages {
            raster.fill(&passage.polygon, Ground::Paving);
        }
        for zone in &garden.zones {
            raster.fill(&zone.polygon, Ground::Lawn);
        }
        if let Some(dock) = garden.dock {
            raster.fill(&dock.footprint(), Ground::Paving);
        }
        for area in &garden.no_go {
            let watery = area.name.as_deref().is_some_and(|n| {
                let n = n.to_lowercase();
                n.contains("pond") || n.contains("water")
            });
            let kind = if watery { Ground::Water } else { Ground::Bed };
            raster.fill(&area.polygon, kind);
        }
        for solid in garden.walls.iter().chain(&garden.obstacles) {
            raster.fill(&solid.polygon, Ground::Wall);
        }
        raster.border = raster.borders();
        Ok(raster)
    }

    /// Which cells lie within [`RAGGEDNESS_M`] of a cell of another kind:
    /// those next to one, grown by as many cells as that reaches.
    fn borders(&self) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        let mut border = vec![false; w * h];
        for cy in 0..h {
            for cx in 0..w {
                let i = cy * w + cx;
                let here = self.cells[i];
                let differs = (cx + 1 < w && self.cells[i + 1] != here)
                    || (cy + 1 < h && self.cells[i + w] != here);
                if differs {
                    border[i] = true;
                    if cx + 1 < w && self.cells[i + 1] != here {
                        border[i + 1] = true;
                    }
                    if cy + 1 < h && self.cells[i + w] != here {
                        border[i + w] = true;
                    }
                }
            }
        }
        let grow = (RAGGEDNESS_M / self.resolution).ceil() as usize;
        if grow <= 1 {
            return border;
        }
        // A box dilation, along rows and then along columns.
        let reach = grow - 1;
        let mut rows = vec![false; w * h];
        for cy in 0..h {
            for cx in 0..w {
                if border[cy * w + cx] {
                    let (lo, hi) = (cx.saturating_sub(reach), (cx + reach).min(w - 1));
                    rows[cy * w + lo..=cy * w + hi].fill(true);
                }
            }
        }
        let mut grown = rows.clone();
        for cy in 0..h {
            for cx in 0..w {
                if rows[cy * w + cx] {
                    for ny in cy.saturating_sub(reach)..=(cy + reach).min(h - 1) {
                        grown[ny * w + cx] = true;
                    }
                }
            }
        }
        grown
    }

    /// Paints `kind` on every cell whose centre lies inside `polygon`
    /// (even-odd between the crossings of each row's centre line with the
    /// polygon's rings).
    fn fill(&mut self, polygon: &Polygon<f64>, kind: Ground) {
        let Some(bounds) = polygon.bounding_rect() else {
            return;
        };
        let res = self.resolution;
        let (ox, oy) = self.origin;
        let row_lo = ((bounds.min().y - oy) / res - 0.5).ceil().max(0.0);
        let row_hi = ((bounds.max().y - oy) / res - 0.5)
            .floor()
            .min(self.height as f64 - 1.0);
        if row_lo > row_hi {
            return;
        }
        let rings: Vec<&LineString<f64>> = std::iter::once(polygon.exterior())
            .chain(polygon.interiors())
            .collect();
        let mut crossings: Vec<f64> = Vec::new();
        for row in row_lo as usize..=row_hi as usize {
            let yc = oy + (row as f64 + 0.5) * res;
            crossings.clear();
            for ring in &rings {
                for seg in ring.lines() {
                    let (a, b) = (seg.start, seg.end);
                    // Half-open in y, so a vertex on the line counts once.
                    if (a.y <= yc) != (b.y <= yc) {
                        crossings.push(a.x + (yc - a.y) * (b.x - a.x) / (b.y - a.y));
                    }
                }
            }
            crossings.sort_by(f64::total_cmp);
            let base = row * self.width;
            for pair in crossings.chunks_exact(2) {
                let lo = ((pair[0] - ox) / res - 0.5).ceil().max(0.0);
                let hi = ((pair[1] - ox) / res - 0.5)
                    .floor()
                    .min(self.width as f64 - 1.0);
                if lo <= hi {
                    self.cells[base + lo as usize..=base + hi as usize].fill(kind.code());
                }
            }
        }
    }

    /// World position of the lower-left corner of cell `(0, 0)`, metres.
    pub fn origin(&self) -> (f64, f64) {
        self.origin
    }

    /// Edge length of a cell, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Cells per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Every cell's [`Ground::code`], row by row from the bottom row up.
    pub fn cells(&self) -> &[u8] {
        &self.cells
    }

    /// Which raster this is: the same for a clone, different for every
    /// raster made (a cache's key).
    pub(crate) fn id(&self) -> u64 {
        self.id
    }

    /// The index into [`GroundRaster::cells`] of the cell holding world
    /// point `(x, y)`, `None` off the raster.
    #[inline]
    pub(crate) fn index_at(&self, x: f64, y: f64) -> Option<usize> {
        // Truncation is the floor for what is not negative, and what is
        // negative (or NaN, which fails every comparison) is off the
        // raster: no library call for `floor` on a pixel's path.
        let fx = (x - self.origin.0) * self.inverse;
        let fy = (y - self.origin.1) * self.inverse;
        if fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64 {
            Some(fy as usize * self.width + fx as usize)
        } else {
            None
        }
    }

    /// Whether cell `i` lies within [`RAGGEDNESS_M`] of another kind.
    #[inline]
    pub(crate) fn near_border(&self, i: usize) -> bool {
        self.border.get(i).copied().unwrap_or(false)
    }

    /// The ground at world point `(x, y)`; [`Ground::Verge`] off the raster.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> Ground {
        self.index_at(x, y)
            .and_then(|i| Ground::from_code(self.cells[i]))
            .unwrap_or(Ground::Verge)
    }

    /// Whether world point `(x, y)` is on the lawn.
    pub fn is_lawn(&self, x: f64, y: f64) -> bool {
        self.at(x, y) == Ground::Lawn
    }

    /// The raster as an occupancy grid of the same cells: free where lawn,
    /// occupied everywhere else (the localizer's lawn-edge distance field
    /// is built on it).
    pub fn lawn_map(&self) -> GridMap {
        let mut map = GridMap::new(
            self.width,
            self.height,
            self.resolution,
            self.origin,
            Cell::Occupied,
        );
        for (i, &code) in self.cells.iter().enumerate() {
            if code == Ground::Lawn.code() {
                map.set(i % self.width, i / self.width, Cell::Free);
            }
        }
        map
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for code in 0..=255u8 {
            if let Some(g) = Ground::from_code(code) {
                assert_eq!(g.code(), code);
            } else {
                assert!(code > 5, "{code}");
            }
        }
    }
}
