//! The clearance grid: which cells the mower's centre may occupy.
//!
//! The mower is a disk of diameter `cut_width`. Its centre may be in a cell
//! when that cell's centre is at least `cut_width / 2` from the centre of
//! every blocked cell, where blocked means anything but [`Cell::Free`]
//! (unknown counts as blocked) and the ring of cells just outside the map
//! counts as blocked too ([`distance_to_blocked`]). The one test is
//! [`passes_clearance`]; every planner, the metrics and the service use it.
//!
//! A path segment is clear when every cell it passes through is clear,
//! corners included (a supercover walk, see [`ClearanceGrid::segment_is_clear`]).

use std::collections::VecDeque;

use tankerino_map::{distance_to_blocked, Cell, GridMap};

use crate::geom;

/// The clearance test: a cell whose centre is `d` metres from the nearest
/// blocked cell centre may hold the centre of a mower of width `cut_width`.
pub fn passes_clearance(d: f64, cut_width: f64) -> bool {
    d >= cut_width / 2.0
}

/// For every cell of `map` (row by row like [`GridMap::cells`]), whether the
/// mower's centre may be there ([`passes_clearance`]).
pub fn clearance_mask(map: &GridMap, cut_width: f64) -> Vec<bool> {
    distance_to_blocked(map, |c| c != Cell::Free)
        .into_iter()
        .map(|d| passes_clearance(d, cut_width))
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
    /// `a`-`b`: every cell the segment passes through, including both cells
    /// beside a corner it passes exactly through, is clear.
    pub fn segment_is_clear(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        self.cells_segment_is_clear(self.to_cells(a), self.to_cells(b))
    }

    /// [`ClearanceGrid::segment_is_clear`] for the segment between the
    /// centres of cells `a` and `b`.
    pub fn cell_segment_is_clear(&self, a: (usize, usize), b: (usize, usize)) -> bool {
        self.cells_segment_is_clear(geom::centre(a), geom::centre(b))
    }

    /// [`ClearanceGrid::segment_is_clear`] in cell units.
    pub(crate) fn cells_segment_is_clear(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        geom::supercover(a, b, |x, y| self.is_clear(x, y))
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
        // Edge cells are 0.1 m from the ring outside the map.
        assert!(!g.is_clear(0, 3));
        assert!(!g.is_clear(3, 0));
        // 0.2 m from the edge and the wall.
        assert!(g.is_clear(2, 2));
        assert!(g.is_clear(3, 3));
        assert!(!g.is_clear(4, 3));
        assert!(!g.is_clear(5, 3));
        assert!(!g.is_clear(-1, 3) && !g.is_clear(3, 99));
        // Clearance of exactly half the cut passes.
        let g2 = ClearanceGrid::new(&m, 0.2);
        assert!(g2.is_clear(0, 3) && g2.is_clear(4, 3));
    }

    #[test]
    fn unknown_cells_count_as_blocked() {
        let mut m = GridMap::new(9, 9, 0.1, (0.0, 0.0), Cell::Free);
        m.set(4, 4, Cell::Unknown);
        let g = ClearanceGrid::new(&m, 0.25);
        assert!(!g.is_clear(4, 5) && !g.is_clear(3, 4));
        assert!(g.is_clear(3, 3));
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
