//! The clearance grid: which cells the mower's centre may occupy.
//!
//! The mower is a disk of diameter `cut_width`. Its centre may be in a cell
//! when that cell's centre is at least `cut_width / 2` from every blocked
//! cell's *square* (its nearest edge or corner, not its centre), where
//! blocked means anything but [`Cell::Free`] (unknown counts as blocked)
//! and everything outside the map counts as blocked too. A disk on a clear
//! cell's centre then touches no blocked cell at all: a blocked cell says
//! something is somewhere in it, so the margin is to its edge. The one test
//! is [`passes_clearance`]; every planner, the metrics and the service use
//! it.
//!
//! A path segment is clear when the mower's disk keeps off every blocked
//! square all along it: the exact distance of [`RasterField`], so that a
//! straight segment between two clear cells does not graze a blocked
//! corner beside it ([`ClearanceGrid::segment_is_clear`]).

use std::collections::VecDeque;
use std::sync::Arc;

use tankerino_map::{distance_to_mask, Cell, GridMap};

use crate::field::{segment_is_clear, RasterField};
use crate::geom;

/// The clearance test: a cell whose centre is `d` metres from the nearest
/// blocked cell's square may hold the centre of a mower of width
/// `cut_width`.
pub fn passes_clearance(d: f64, cut_width: f64) -> bool {
    d >= cut_width / 2.0
}

/// Distance in metres from the centre of a cell to the square of a cell
/// `(dx, dy)` cells away from it.
fn to_square(dx: i64, dy: i64, resolution: f64) -> f64 {
    let gap = |d: i64| (d.unsigned_abs() as f64 - 0.5).max(0.0) * resolution;
    gap(dx).hypot(gap(dy))
}

/// For every cell of `map` (row by row like [`GridMap::cells`]), whether the
/// mower's centre may be there ([`passes_clearance`]).
///
/// The distance transform gives every cell's distance to the nearest
/// blocked cell *centre*, `c`; the distance to the nearest blocked *square*
/// lies between `c - resolution / sqrt 2` and `c`. Only the cells where
/// that band straddles half the cut width (a thin rim round every
/// obstacle) look at their neighbourhood cell by cell.
pub fn clearance_mask(map: &GridMap, cut_width: f64) -> Vec<bool> {
    let (w, h, res) = (map.width(), map.height(), map.resolution());
    let blocked: Vec<bool> = map.cells().iter().map(|&c| c != Cell::Free).collect();
    let centre = distance_to_mask(&blocked, w, h, true);
    let half = cut_width / 2.0;
    if !(half.is_finite() && half >= 0.0 && res.is_finite() && res > 0.0) {
        return vec![false; w * h];
    }
    // The offsets whose squares come closer than half the cut; beyond the
    // map's own size every cell fails on its distance to the edge first.
    let reach = (half / res + 1.0).ceil().min((w + h + 2) as f64) as i64;
    let mut near = Vec::new();
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            if !passes_clearance(to_square(dx, dy, res), cut_width) {
                near.push((dx, dy));
            }
        }
    }
    let blocked_at = |x: i64, y: i64| {
        x < 0 || y < 0 || x >= w as i64 || y >= h as i64 || blocked[y as usize * w + x as usize]
    };
    let rim = res * std::f64::consts::FRAC_1_SQRT_2;
    centre
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let c = c * res;
            if !passes_clearance(c, cut_width) {
                false
            } else if passes_clearance(c - rim, cut_width) {
                true
            } else {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                !near.iter().any(|&(dx, dy)| blocked_at(x + dx, y + dy))
            }
        })
        .collect()
}

/// The clearance mask of a map with its geometry, and the queries planners
/// make on it. Built once per map and cut width; cheap to query.
#[derive(Clone, Debug)]
pub struct ClearanceGrid {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    cut_width: f64,
    clear: Vec<bool>,
    /// The blocked squares, for the exact segment test.
    field: Arc<RasterField>,
}

impl ClearanceGrid {
    /// The clearance grid of `map` for a mower of width `cut_width` metres.
    pub fn new(map: &GridMap, cut_width: f64) -> Self {
        Self {
            width: map.width(),
            height: map.height(),
            resolution: map.resolution(),
            origin: map.origin(),
            cut_width,
            clear: clearance_mask(map, cut_width),
            field: Arc::new(RasterField::new(map, cut_width)),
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

    /// The mower width this grid was built for, metres.
    pub fn cut_width(&self) -> f64 {
        self.cut_width
    }

    /// The clearance mask, row by row from the bottom row up.
    pub fn mask(&self) -> &[bool] {
        &self.clear
    }

    /// Whether cell `(cx, cy)` passes clearance; cells outside never do.
    pub fn is_clear(&self, cx: i64, cy: i64) -> bool {
        cx >= 0
            && cy >= 0
            && (cx as usize) < self.width
            && (cy as usize) < self.height
            && self.clear[cy as usize * self.width + cx as usize]
    }

    /// Whether any cell passes clearance.
    pub fn any_clear(&self) -> bool {
        self.clear.iter().any(|&c| c)
    }

    /// The cell containing world point `p`, unbounded.
    pub fn cell_of(&self, p: (f64, f64)) -> (i64, i64) {
        geom::cell_of(self.to_cells(p))
    }

    /// The world position of the centre of cell `c`.
    pub fn center(&self, c: (usize, usize)) -> (f64, f64) {
        (
            self.origin.0 + (c.0 as f64 + 0.5) * self.resolution,
            self.origin.1 + (c.1 as f64 + 0.5) * self.resolution,
        )
    }

    /// A world point in cell units (see the `geom` module).
    pub(crate) fn to_cells(&self, p: (f64, f64)) -> (f64, f64) {
        geom::to_cells(p, self.origin, self.resolution)
    }

    /// Whether the mower's centre may travel the straight world segment
    /// `a`-`b`: every point of it keeps `cut_width / 2` from every blocked
    /// square and from the map's edge (to [`crate::field::TRACE_STEP_M`]).
    pub fn segment_is_clear(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        self.segment_keeps(a, b, self.cut_width / 2.0)
    }

    /// Whether every point of the world segment `a`-`b` keeps `clearance`
    /// metres from every blocked square and the map's edge (exact up to
    /// the cut width; to [`crate::field::TRACE_STEP_M`]).
    pub fn segment_keeps(&self, a: (f64, f64), b: (f64, f64), clearance: f64) -> bool {
        segment_is_clear(self.field.as_ref(), a, b, clearance)
    }

    /// [`ClearanceGrid::segment_is_clear`] for the segment between the
    /// centres of cells `a` and `b`.
    pub fn cell_segment_is_clear(&self, a: (usize, usize), b: (usize, usize)) -> bool {
        self.segment_is_clear(self.center(a), self.center(b))
    }

    /// The clear cell whose centre is nearest to world point `p` and at most
    /// `max_dist_m` from it; `p`'s own cell when it is clear. Ties go to the
    /// first cell in row order.
    pub fn nearest_clear(&self, p: (f64, f64), max_dist_m: f64) -> Option<(usize, usize)> {
        if !(p.0.is_finite() && p.1.is_finite()) || self.width == 0 || self.height == 0 {
            return None;
        }
        let (px, py) = self.cell_of(p);
        if self.is_clear(px, py) {
            return Some((px as usize, py as usize));
        }
        if !(max_dist_m.is_finite() && max_dist_m >= 0.0) {
            return None;
        }
        let reach = (max_dist_m / self.resolution).ceil() + 1.0;
        let reach = if reach.is_finite() {
            reach.min(i64::MAX as f64 / 4.0) as i64
        } else {
            0
        };
        let x0 = px.saturating_sub(reach).max(0);
        let x1 = px.saturating_add(reach).min(self.width as i64 - 1);
        let y0 = py.saturating_sub(reach).max(0);
        let y1 = py.saturating_add(reach).min(self.height as i64 - 1);
        let mut best: Option<(f64, (usize, usize))> = None;
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                if !self.is_clear(cx, cy) {
                    continue;
                }
                let c = (cx as usize, cy as usize);
                let (x, y) = self.center(c);
                let d = (x - p.0).hypot(y - p.1);
                if d <= max_dist_m && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// The clear cells connected to `start` through clear cells, 8-connected.
    /// With `corner_cutting` false a diagonal step also needs both cells
    /// beside it clear (the rule of [`crate::astar`]); with it true any two
    /// diagonal neighbours connect (the rule of the metrics' reachable set).
    /// Empty when `start` is not clear.
    pub fn reachable_from(&self, start: (usize, usize), corner_cutting: bool) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        let mut seen = vec![false; w * h];
        if !self.is_clear(start.0 as i64, start.1 as i64) {
            return seen;
        }
        let mut queue = VecDeque::new();
        seen[start.1 * w + start.0] = true;
        queue.push_back(start);
        while let Some((x, y)) = queue.pop_front() {
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if !self.is_clear(nx, ny) {
                    continue;
                }
                if dx != 0
                    && dy != 0
                    && !corner_cutting
                    && !(self.is_clear(x as i64 + dx, y as i64)
                        && self.is_clear(x as i64, y as i64 + dy))
                {
                    continue;
                }
                let i = ny as usize * w + nx as usize;
                if !seen[i] {
                    seen[i] = true;
                    queue.push_back((nx as usize, ny as usize));
                }
            }
        }
        seen
    }
}

/// The 8 neighbour offsets, the 4 straight ones first.
pub(crate) const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 x 10 free cells at 0.1 m, with a wall at column 5 from row 0 to 6.
    fn walled() -> GridMap {
        let mut m = GridMap::new(10, 10, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..7 {
            m.set(5, y, Cell::Occupied);
        }
        m
    }

    #[test]
    fn clearance_keeps_half_the_cut_from_walls_and_edges() {
        let m = walled();
        let g = ClearanceGrid::new(&m, 0.25);
        // Edge cells' centres are 0.05 m from the ring outside the map.
        assert!(!g.is_clear(0, 3));
        assert!(!g.is_clear(3, 0));
        assert!(g.is_clear(1, 3), "0.15 m from the edge");
        // 0.25 m from the edge, 0.25 m and 0.15 m from the wall's squares.
        assert!(g.is_clear(2, 2));
        assert!(g.is_clear(3, 3));
        assert!(!g.is_clear(4, 3));
        assert!(!g.is_clear(5, 3));
        assert!(!g.is_clear(-1, 3) && !g.is_clear(3, 99));
        // Clearance of exactly half the cut passes.
        let g2 = ClearanceGrid::new(&m, 0.1);
        assert!(g2.is_clear(0, 3) && g2.is_clear(4, 3));
        assert!(!ClearanceGrid::new(&m, 0.11).is_clear(0, 3));
    }

    #[test]
    fn the_margin_is_to_the_blocked_square_not_its_centre() {
        let mut m = GridMap::new(9, 9, 0.1, (0.0, 0.0), Cell::Free);
        m.set(4, 4, Cell::Occupied);
        let g = ClearanceGrid::new(&m, 0.25);
        // The diagonal neighbour's centre is 0.141 m from the blocked
        // centre but 0.071 m from the blocked square's corner.
        assert!(!g.is_clear(5, 5) && !g.is_clear(3, 3) && !g.is_clear(5, 3));
        assert!(!g.is_clear(5, 4) && !g.is_clear(4, 3));
        // 0.15 m and 0.158 m from the square.
        assert!(g.is_clear(6, 4) && g.is_clear(4, 2) && g.is_clear(6, 5));
        assert!(g.is_clear(2, 6) && g.is_clear(6, 6));
        // The same grid through the slow path: a wider mower, finer cells.
        let mut fine = GridMap::new(40, 40, 0.025, (0.0, 0.0), Cell::Free);
        fine.set(20, 20, Cell::Occupied);
        let g = ClearanceGrid::new(&fine, 0.25);
        for y in 0..40i64 {
            for x in 0..40i64 {
                let d = to_square(x - 20, y - 20, 0.025)
                    .min((x as f64 + 0.5) * 0.025)
                    .min((y as f64 + 0.5) * 0.025)
                    .min((40.0 - x as f64 - 0.5) * 0.025)
                    .min((40.0 - y as f64 - 0.5) * 0.025);
                assert_eq!(g.is_clear(x, y), d >= 0.125, "({x}, {y})");
            }
        }
    }

    #[test]
    fn unknown_cells_count_as_blocked() {
        let mut m = GridMap::new(9, 9, 0.1, (0.0, 0.0), Cell::Free);
        m.set(4, 4, Cell::Unknown);
        let g = ClearanceGrid::new(&m, 0.25);
        assert!(!g.is_clear(4, 5) && !g.is_clear(3, 4) && !g.is_clear(3, 3));
        assert!(g.is_clear(2, 3));
    }

    #[test]
    fn segments_through_the_wall_are_not_clear() {
        let g = ClearanceGrid::new(&walled(), 0.25);
        assert!(g.cell_segment_is_clear((2, 2), (2, 7)));
        assert!(!g.cell_segment_is_clear((2, 3), (7, 3)));
        // Over the top of the wall, 0.2 m from its end and from the edge.
        assert!(g.cell_segment_is_clear((2, 8), (7, 8)));
        assert!(!g.cell_segment_is_clear((2, 7), (7, 7)));
        assert!(!g.segment_is_clear((0.25, 0.25), (f64::NAN, 0.3)));
    }

    #[test]
    fn nearest_clear_snaps_within_the_limit() {
        let g = ClearanceGrid::new(&walled(), 0.25);
        assert_eq!(g.nearest_clear((0.25, 0.25), 0.0), Some((2, 2)));
        // (0.05, 0.25) is in the edge cell (0, 2); (1, 2) is 0.1 m away.
        assert!(!g.is_clear(0, 2) && g.is_clear(1, 2));
        assert_eq!(g.nearest_clear((0.05, 0.25), 0.25), Some((1, 2)));
        assert_eq!(g.nearest_clear((0.05, 0.25), 0.05), None);
        assert_eq!(g.nearest_clear((-50.0, 0.25), 0.25), None);
        assert_eq!(g.nearest_clear((f64::INFINITY, 0.25), 0.25), None);
        assert_eq!(g.nearest_clear((1e300, -1e300), 1e300), None);
    }

    #[test]
    fn reachable_respects_the_corner_rule() {
        // Two clear cells touching only at a corner.
        let mut m = GridMap::new(6, 6, 1.0, (0.0, 0.0), Cell::Occupied);
        m.set(2, 2, Cell::Free);
        m.set(3, 3, Cell::Free);
        let g = ClearanceGrid::new(&m, 1.0);
        assert!(g.is_clear(2, 2) && g.is_clear(3, 3));
        let strict = g.reachable_from((2, 2), false);
        assert_eq!(strict.iter().filter(|&&c| c).count(), 1);
        let loose = g.reachable_from((2, 2), true);
        assert_eq!(loose.iter().filter(|&&c| c).count(), 2);
        assert!(g.reachable_from((0, 0), true).iter().all(|&c| !c));
    }
}
