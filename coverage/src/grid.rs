//! `grid`: the thesis's grid-based coverage planner, done carefully.
//!
//! The thesis divides the lawn into coarse cells and gives each a potential
//! that rises row by row ("like a chessboard"), then repeatedly drives to
//! the nearest unvisited coarse cell of lowest potential, with A* between
//! goals. Rows are therefore mowed one after the other, and taking the
//! nearest cell of the lowest row makes the robot sweep left to right, then
//! right to left (boustrophedon). Here:
//!
//! 1. The clearance grid ([`ClearanceGrid`]) says where the mower's centre
//!    may be; only clear cells connected to the start count.
//! 2. Coarse cells are `k` x `k` fine cells with `k = floor(cut / resolution)`
//!    (at least 1), so neighbouring rows are at most one cut width apart and
//!    their swaths overlap. Each coarse cell that holds a reachable clear
//!    cell gets a goal: the reachable cell nearest its lower-left corner
//!    (upper-left when the sweep goes down), pushed to the end of its clear
//!    row, and of its column, when these end inside the coarse cell (so
//!    sweeps reach the lawn's edge). The coarse grid is aligned so that the first row of goals lies
//!    on the first clear row, where the sweep begins.
//! 3. The potential of a coarse cell is its row, counted from the side of
//!    the lawn nearer the start (the bottom when the start is in the lower
//!    half, as in the thesis; else the top).
//! 4. The next goal is the nearest unvisited goal of low potential, by
//!    driving distance (Dijkstra on the fine clearance grid). The thesis
//!    takes the nearest of the lowest potential anywhere; by default this
//!    planner weighs a row of potential against a distance
//!    ([`GridPlanner::with_row_weight`]), which keeps the sweep from
//!    fetching a far piece of every row behind an obstacle; the strict
//!    rule is one setting away. A goal in a neighbouring coarse cell is
//!    reached straight when that segment is clear; otherwise the shortest
//!    8-connected path is taken and straightened (string pulling on the
//!    clearance grid). A coarse cell counts as visited when the path passes
//!    through its goal.
//! 5. Last, a clean-up pass sweeps what the rows miss: bits of lawn beside
//!    obstacles, and at the lawn's edge between row ends that do not turn
//!    into each other. While some reachable free cell is not yet swept, it
//!    drives to the nearest clear cell whose disk sweeps one.
//! 6. Collinear points are removed.
//!
//! Every step goes between the centres of clear cells, and every straight
//! segment that skips cells is checked exactly before it is emitted
//! ([`ClearanceGrid::segment_is_clear`]), so the mower's disk never touches
//! a blocked cell.

use tankerino_map::{Cell, GridMap};

use super::online::{CoverageSession, GridSession};
use super::{cell_path, start_cell, validate, CoveragePlanner, PlanError};
use crate::astar::{remove_collinear, Search};
use crate::clearance::ClearanceGrid;
use crate::geom;

/// The default of [`GridPlanner::with_row_weight`]: climbing a row costs
/// as much as driving five row spacings (1 m at a 0.2 m spacing), so a piece
/// of lawn that close is finished before the sweep moves on. Measured on the
/// five gardens in `shared/maps/gardens` at cut 0.25 m, paths are 6 to 36 %
/// shorter than with the strict thesis rule, and have 12 to 36 % fewer turns
/// (3 % more on `bush_and_wall`).
pub const DEFAULT_ROW_WEIGHT: f64 = 5.0;

/// The thesis grid-based planner (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridPlanner {
    row_weight: f64,
    clean_up: bool,
}

impl Default for GridPlanner {
    fn default() -> Self {
        Self {
            row_weight: DEFAULT_ROW_WEIGHT,
            clean_up: true,
        }
    }
}

impl GridPlanner {
    /// The planner with its default settings.
    pub fn new() -> Self {
        Self::default()
    }

    /// How the next goal trades potential against distance.
    ///
    /// Infinite: the thesis's strict rule, the nearest unvisited goal of the
    /// lowest potential anywhere, so every row is finished before the next
    /// one starts, however far its pieces lie apart.
    ///
    /// Finite `w` (the default is [`DEFAULT_ROW_WEIGHT`]): the unvisited goal
    /// with the least driving distance plus `w` row spacings for each row
    /// it lies above the last goal reached (goals in that row or below cost
    /// nothing extra). Rows are still swept in order where the lawn is open,
    /// but a piece of a row behind an obstacle waits until the sweep comes
    /// near it, instead of being fetched row after row. `0` is the nearest
    /// unvisited goal of any potential. Negative or NaN counts as 0.
    pub fn with_row_weight(self, row_weight: f64) -> Self {
        let row_weight = if row_weight >= 0.0 { row_weight } else { 0.0 };
        Self { row_weight, ..self }
    }

    /// Whether to run the clean-up pass (step 5); on by default. Without it
    /// the path is the rows of goals alone, as in the thesis.
    pub fn with_clean_up(self, clean_up: bool) -> Self {
        Self { clean_up, ..self }
    }
}

impl CoveragePlanner for GridPlanner {
    fn name(&self) -> &'static str {
        "grid"
    }

    fn plan(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        self.plan_mowed(map, start, cut_width, None)
    }

    fn session(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Box<dyn CoverageSession>, PlanError> {
        Ok(Box::new(GridSession::new(*self, map, start, cut_width)?))
    }
}

impl GridPlanner {
    /// [`CoveragePlanner::plan`] for a lawn of which the cells set in
    /// `mowed` (row by row, as [`GridMap::cells`]) are already cut: coarse
    /// cells whose goal is mowed count as visited, and the clean-up leaves
    /// mowed grass alone. What an online repair does ([`GridSession`]).
    pub fn plan_mowed(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
        mowed: Option<&[bool]>,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        validate(map, start, cut_width)?;
        let grid = ClearanceGrid::new(map, cut_width);
        let s = start_cell(&grid, map, start)?;
        let mut plan = Plan::new(&grid, s);
        let mowed = mowed.filter(|m| m.len() == grid.width() * grid.height());
        plan.sweep_rows(self.row_weight, mowed);
        if self.clean_up {
            plan.clean_up(map, mowed);
        }
        Ok(remove_collinear(&cell_path(&grid, start, s, &plan.cells)))
    }
}

/// Fine cells per coarse cell edge: the largest whole number of cells that
/// is not wider than the cut, and at least one.
fn coarse_size(cut_width: f64, resolution: f64) -> usize {
    let k = (cut_width / resolution + 1e-9).floor();
    if k.is_finite() && k >= 1.0 {
        (k as usize).max(1)
    } else {
        1
    }
}

/// The offset `o` in `(-k, 0]` of a coarse grid of `k`-cell blocks in
/// which cell `base` is the `off`-th cell of its block.
fn align(base: usize, k: usize, off: usize) -> i64 {
    let k = k as i64;
    let m = (base as i64 - off as i64).rem_euclid(k);
    if m == 0 {
        0
    } else {
        m - k
    }
}

/// Marker for "no block" in [`Blocks::goal_of`].
const NONE: usize = usize::MAX;

/// The coarse grid: its goals, their potentials and what is visited.
struct Blocks {
    /// Fine cells per block edge.
    k: usize,
    /// Fine x and y of the lower-left corner of block (0, 0), in `(-k, 0]`.
    ox: i64,
    oy: i64,
    /// Blocks per row, and rows.
    bw: usize,
    bh: usize,
    /// Whether the potential rises with y (else it falls).
    up: bool,
    /// For each fine cell, the block whose goal it is, or [`NONE`].
    goal_of: Vec<usize>,
    /// For each block, whether it has been visited (blocks without a goal
    /// count as visited).
    visited: Vec<bool>,
    /// For each potential level, how many blocks there are still unvisited.
    unvisited_at: Vec<usize>,
    /// No level below this one has unvisited blocks.
    lowest: usize,
}

impl Blocks {
    /// The coarse grid over the `reach` cells of a `w` x `h` grid, for a
    /// plan starting at `start`.
    fn new(reach: &[bool], w: usize, h: usize, k: usize, start: (usize, usize)) -> Self {
        let (mut x0, mut y0, mut y1) = (usize::MAX, usize::MAX, 0);
        for (i, _) in reach.iter().enumerate().filter(|(_, &r)| r) {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 == usize::MAX {
            (x0, y0, y1) = (start.0, start.1, start.1);
        }
        let up = start.1.saturating_sub(y0) <= y1.saturating_sub(start.1);
        // Goals sit on the left column and on the row of each block nearest
        // the side the sweep starts from; the first ones on the first clear
        // column and row.
        let off_y = if up { 0 } else { k - 1 };
        let ox = align(x0, k, 0);
        let oy = align(if up { y0 } else { y1 }, k, off_y);
        let blocks_along = |n: usize, o: i64| ((n as i64 - o) as usize).div_ceil(k);
        let (bw, bh) = (blocks_along(w, ox), blocks_along(h, oy));
        let mut me = Self {
            k,
            ox,
            oy,
            bw,
            bh,
            up,
            goal_of: vec![NONE; w * h],
            visited: vec![true; bw * bh],
            unvisited_at: vec![0; bh],
            lowest: 0,
        };
        // The goal of a block: its reachable cell nearest the preferred
        // cell, ties to the first in row order.
        let mut best: Vec<(i64, usize)> = vec![(i64::MAX, NONE); bw * bh];
        for (i, _) in reach.iter().enumerate().filter(|(_, &r)| r) {
            let (x, y) = (i % w, i / w);
            let (bx, by) = me.block_of((x, y));
            let px = ox + (bx * k) as i64;
            let py = oy + (by * k + off_y) as i64;
            let d2 = (x as i64 - px).pow(2) + (y as i64 - py).pow(2);
            let b = by * bw + bx;
            if d2 < best[b].0 {
                best[b] = (d2, i);
            }
        }
        // Then pushed to the far end of its row, and of its column, when
        // the clear run ends inside the block: a sweep reaches the lawn's
        // edge, not just the last whole block before it.
        let r = |x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && reach[y as usize * w + x as usize]
        };
        let (ki, dir) = (k as i64, if up { 1 } else { -1 });
        for (b, cell) in best.iter_mut().enumerate() {
            if cell.1 == NONE {
                continue;
            }
            let (bx, by) = ((b % bw) as i64, (b / bw) as i64);
            let (mut x, mut y) = ((cell.1 % w) as i64, (cell.1 / w) as i64);
            let mut e = x;
            while e < ox + (bx + 1) * ki - 1 && r(e + 1, y) {
                e += 1;
            }
            if !r(e + 1, y) {
                x = e;
            }
            let last = if up {
                oy + (by + 1) * ki - 1
            } else {
                oy + by * ki
            };
            let mut f = y;
            while f != last && r(x, f + dir) {
                f += dir;
            }
            if !r(x, f + dir) {
                y = f;
            }
            cell.1 = y as usize * w + x as usize;
        }
        for (b, &(_, i)) in best.iter().enumerate() {
            if i != NONE {
                me.goal_of[i] = b;
                me.visited[b] = false;
                let level = me.level(b);
                me.unvisited_at[level] += 1;
            }
        }
        me
    }

    /// The block holding fine cell `c`.
    fn block_of(&self, c: (usize, usize)) -> (usize, usize) {
        let k = self.k as i64;
        (
            ((c.0 as i64 - self.ox) / k) as usize,
            ((c.1 as i64 - self.oy) / k) as usize,
        )
    }

    /// The potential level of block `b`: its row, counted in sweep order.
    fn level(&self, b: usize) -> usize {
        let by = b / self.bw;
        if self.up {
            by
        } else {
            self.bh - 1 - by
        }
    }

    /// The lowest level with unvisited blocks, if any.
    fn lowest_level(&mut self) -> Option<usize> {
        while self.lowest < self.bh && self.unvisited_at[self.lowest] == 0 {
            self.lowest += 1;
        }
        (self.lowest < self.bh).then_some(self.lowest)
    }

    /// The level of the unvisited block whose goal fine cell `i` is, if any.
    fn unvisited_goal(&self, i: usize) -> Option<usize> {
        let b = self.goal_of[i];
        (b != NONE && !self.visited[b]).then(|| self.level(b))
    }

    /// The path passed through fine cell `i`: visits the block it is the goal of.
    fn pass(&mut self, i: usize) {
        let b = self.goal_of[i];
        if b != NONE && !self.visited[b] {
            self.visited[b] = true;
            let level = self.level(b);
            self.unvisited_at[level] -= 1;
        }
    }

    /// Gives up on every unvisited block at `level` (none can be reached).
    fn abandon(&mut self, level: usize) {
        for b in 0..self.visited.len() {
            if !self.visited[b] && self.level(b) == level {
                self.visited[b] = true;
            }
        }
        self.unvisited_at[level] = 0;
    }

    /// Gives up on every unvisited block (none can be reached).
    fn abandon_all(&mut self) {
        self.visited.iter_mut().for_each(|v| *v = true);
        self.unvisited_at.iter_mut().for_each(|n| *n = 0);
    }

    /// Whether fine cells `a` and `b` lie in the same or neighbouring blocks.
    fn adjacent(&self, a: (usize, usize), b: (usize, usize)) -> bool {
        let (ba, bb) = (self.block_of(a), self.block_of(b));
        ba.0.abs_diff(bb.0) <= 1 && ba.1.abs_diff(bb.1) <= 1
    }
}

/// A plan being built: the path so far as fine cells, whose consecutive
/// centres are joined by segments that were checked clear.
struct Plan<'a> {
    grid: &'a ClearanceGrid,
    /// The clear cells connected to the start (no corner cutting).
    reach: Vec<bool>,
    /// The path's vertices.
    cells: Vec<(usize, usize)>,
    /// Where the path ends now.
    cur: (usize, usize),
    search: Search,
}

impl<'a> Plan<'a> {
    /// An empty plan starting at clear cell `s`.
    fn new(grid: &'a ClearanceGrid, s: (usize, usize)) -> Self {
        Self {
            grid,
            reach: grid.reachable_from(s, false),
            cells: vec![s],
            cur: s,
            search: Search::new(),
        }
    }

    /// Index of fine cell `c`.
    fn idx(&self, c: (usize, usize)) -> usize {
        c.1 * self.grid.width() + c.0
    }

    /// Steps 2 to 4 of the module documentation: rows of coarse goals.
    fn sweep_rows(&mut self, row_weight: f64, mowed: Option<&[bool]>) {
        let (w, h) = (self.grid.width(), self.grid.height());
        // (A clear cell exists, so the cut is narrower than the map; the
        // cap only keeps the arithmetic sane whatever the input.)
        let k = coarse_size(self.grid.cut_width(), self.grid.resolution()).min(w.max(h).max(1));
        let mut blocks = Blocks::new(&self.reach, w, h, k, self.cur);
        blocks.pass(self.idx(self.cur));
        if let Some(m) = mowed {
            for (i, _) in m.iter().enumerate().filter(|(_, &m)| m) {
                blocks.pass(i);
            }
        }
        let per_level = row_weight * k as f64;
        // The level of the last goal reached.
        let mut here = 0usize;
        while let Some(lowest) = blocks.lowest_level() {
            let found = self.search.cheapest(&self.reach, w, h, self.cur, |x, y| {
                let level = blocks.unvisited_goal(y * w + x)?;
                if per_level.is_finite() {
                    Some(level.saturating_sub(here) as f64 * per_level)
                } else {
                    (level == lowest).then_some(0.0)
                }
            });
            let Some(path) = found else {
                // No goal this search may pick can be reached from here.
                if per_level.is_finite() {
                    blocks.abandon_all();
                } else {
                    blocks.abandon(lowest);
                }
                continue;
            };
            let goal = path[path.len() - 1];
            here = blocks.unvisited_goal(self.idx(goal)).unwrap_or(here);
            if blocks.adjacent(self.cur, goal) && self.grid.cell_segment_is_clear(self.cur, goal) {
                self.push(goal, |i| blocks.pass(i));
            } else {
                for c in straighten(self.grid, &path).into_iter().skip(1) {
                    self.push(c, |i| blocks.pass(i));
                }
            }
        }
    }

    /// Step 5 of the module documentation: sweep what the rows missed.
    fn clean_up(&mut self, map: &GridMap, mowed: Option<&[bool]>) {
        let (w, h) = (self.grid.width(), self.grid.height());
        let r = self.grid.cut_width() / 2.0 / self.grid.resolution();
        let disk = geom::disk_offsets(r);
        let mut target = geom::dilate(&self.reach, w, h, &disk);
        for (t, c) in target.iter_mut().zip(map.cells()) {
            *t &= *c == Cell::Free;
        }
        let mut swept = mowed.map_or_else(|| vec![false; w * h], <[bool]>::to_vec);
        geom::stamp_offsets(&mut swept, w, h, self.cells[0], &disk, |_| {});
        for pair in self.cells.windows(2) {
            let (a, b) = (geom::centre(pair[0]), geom::centre(pair[1]));
            geom::stamp_segment(&mut swept, w, h, a, b, r, |_| {});
        }
        let mut left = target
            .iter()
            .zip(&swept)
            .filter(|(t, s)| **t && !**s)
            .count();
        while left > 0 {
            let wanted = |x: usize, y: usize| {
                disk.iter().any(|&(dx, dy)| {
                    let (tx, ty) = (x as i64 + dx, y as i64 + dy);
                    if tx < 0 || ty < 0 || tx as usize >= w || ty as usize >= h {
                        return false;
                    }
                    let t = ty as usize * w + tx as usize;
                    target[t] && !swept[t]
                })
            };
            let Some(path) = self.search.nearest(&self.reach, w, h, self.cur, wanted) else {
                break;
            };
            let goal = path[path.len() - 1];
            for c in straighten(self.grid, &path).into_iter().skip(1) {
                let a = geom::centre(self.cur);
                geom::stamp_segment(&mut swept, w, h, a, geom::centre(c), r, |i| {
                    left -= usize::from(target[i]);
                });
                self.push(c, |_| {});
            }
            // The goal's own disk, exactly as `wanted` saw it, so every
            // round sweeps at least one more target cell.
            geom::stamp_offsets(&mut swept, w, h, goal, &disk, |i| {
                left -= usize::from(target[i]);
            });
        }
    }

    /// Extends the path with a clear segment to cell `c`, calling `pass`
    /// with every cell the segment passes through.
    fn push(&mut self, c: (usize, usize), mut pass: impl FnMut(usize)) {
        let w = self.grid.width();
        geom::supercover(geom::centre(self.cur), geom::centre(c), |x, y| {
            if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < self.grid.height() {
                pass(y as usize * w + x as usize);
            }
            true
        });
        self.cells.push(c);
        self.cur = c;
    }
}

/// A path of 8-neighbouring cells with the fewest corners that stays
/// clear: runs of equal steps are merged, then each corner is skipped while
/// a clear straight segment reaches past it.
fn straighten(grid: &ClearanceGrid, path: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let mut corners: Vec<(usize, usize)> = Vec::with_capacity(path.len());
    for &c in path {
        if corners.len() >= 2 {
            let a = corners[corners.len() - 2];
            let b = corners[corners.len() - 1];
            let step = |p: (usize, usize), q: (usize, usize)| {
                (
                    (q.0 as i64 - p.0 as i64).signum(),
                    (q.1 as i64 - p.1 as i64).signum(),
                )
            };
            if step(a, b) == step(b, c) {
                corners.pop();
            }
        }
        corners.push(c);
    }
    let n = corners.len();
    if n <= 2 {
        return corners;
    }
    let mut out = vec![corners[0]];
    let mut i = 0;
    while i + 1 < n {
        let mut j = i + 1;
        while j + 1 < n && grid.cell_segment_is_clear(corners[i], corners[j + 1]) {
            j += 1;
        }
        out.push(corners[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{clearance_violations, path_length, score_path};

    /// A `w` x `h` lawn at 0.1 m with a fence of blocked border cells.
    fn lawn(w: usize, h: usize) -> GridMap {
        let mut m = GridMap::new(w, h, 0.1, (0.0, 0.0), Cell::Free);
        for x in 0..w {
            m.set(x, 0, Cell::Occupied);
            m.set(x, h - 1, Cell::Occupied);
        }
        for y in 0..h {
            m.set(0, y, Cell::Occupied);
            m.set(w - 1, y, Cell::Occupied);
        }
        m
    }

    fn plan(map: &GridMap, start: (f64, f64), cut: f64) -> Vec<(f64, f64)> {
        GridPlanner::new().plan(map, start, cut).expect("a plan")
    }

    #[test]
    fn coarse_cells_are_never_wider_than_the_cut() {
        assert_eq!(coarse_size(0.25, 0.1), 2);
        assert_eq!(coarse_size(0.3, 0.1), 3);
        assert_eq!(coarse_size(0.05, 0.1), 1);
        assert_eq!(coarse_size(f64::INFINITY, 0.1), 1);
        for (base, k, off) in [
            (0, 1, 0),
            (3, 2, 0),
            (4, 2, 1),
            (7, 3, 2),
            (1, 3, 2),
            (0, 4, 0),
        ] {
            let o = align(base, k, off);
            assert!(o <= 0 && o > -(k as i64));
            assert_eq!((base as i64 - o - off as i64).rem_euclid(k as i64), 0);
        }
    }

    #[test]
    fn covers_a_garden_with_an_obstacle_without_violations() {
        let mut map = lawn(60, 40);
        // A round bush and a wall stub.
        for cy in 0..40 {
            for cx in 0..60 {
                let (x, y) = map.cell_center(cx, cy);
                if (x - 2.2).hypot(y - 2.0) < 0.6 || ((4.0..4.2).contains(&x) && y < 2.8) {
                    map.set(cx as usize, cy as usize, Cell::Occupied);
                }
            }
        }
        let start = (0.3, 0.3);
        let path = plan(&map, start, 0.25);
        let m = score_path(&map, &path, start, 0.25);
        assert!(m.coverage_pct >= 99.0, "{m:?}");
        assert_eq!(clearance_violations(&map, &path, 0.25), 0);
        assert_eq!(path[0], start);
    }

    #[test]
    fn sweeps_left_to_right_then_right_to_left() {
        let map = lawn(40, 20);
        let path = plan(&map, (0.25, 0.25), 0.25);
        // The first row goes right to the far side, the second comes back.
        assert!(
            path[1].0 > 3.0 && (path[1].1 - path[0].1).abs() < 1e-9,
            "{:?}",
            &path[..4]
        );
        assert!(path[3].0 < 1.0 && path[3].1 > path[1].1, "{:?}", &path[..4]);
        let m = score_path(&map, &path, (0.25, 0.25), 0.25);
        assert!(m.coverage_pct >= 99.99, "{m:?}");
        // Nine rows of 3.5 m, 0.2 m apart, then the cells between row ends
        // at the left and right edges (the lower bound is 27 m).
        assert!(m.length_m < 36.0, "{m:?}");
    }

    #[test]
    fn a_start_near_the_top_sweeps_downwards() {
        let map = lawn(30, 30);
        let start = (0.25, 2.75);
        let path = plan(&map, start, 0.25);
        // Fifteen rows from the top down before the clean-up.
        assert!(
            path.windows(2).take(25).all(|w| w[1].1 <= w[0].1 + 1e-9),
            "{path:?}"
        );
        assert!(path[25].1 < 0.3, "{path:?}");
        let m = score_path(&map, &path, start, 0.25);
        assert!(m.coverage_pct >= 99.99, "{m:?}");
        assert_eq!(clearance_violations(&map, &path, 0.25), 0);
    }

    #[test]
    fn a_start_without_clearance_snaps_to_a_clear_cell() {
        let map = lawn(30, 30);
        let path = plan(&map, (0.12, 0.12), 0.25);
        let grid = ClearanceGrid::new(&map, 0.25);
        let (cx, cy) = grid.cell_of(path[0]);
        assert!(grid.is_clear(cx, cy));
        assert_eq!(clearance_violations(&map, &path, 0.25), 0);
    }

    /// Times the path crosses the line x = `x`.
    fn crossings(path: &[(f64, f64)], x: f64) -> usize {
        path.windows(2)
            .filter(|w| (w[0].0 - x) * (w[1].0 - x) < 0.0)
            .count()
    }

    #[test]
    fn the_strict_thesis_rule_fetches_every_row_behind_a_wall() {
        // Two bays divided by a wall from the bottom to y = 2 m.
        let mut map = lawn(40, 30);
        for y in 0..20 {
            map.set(20, y, Cell::Occupied);
        }
        let start = (0.25, 0.25);
        let strict = GridPlanner::new().with_row_weight(f64::INFINITY);
        let thesis = strict.plan(&map, start, 0.25).unwrap();
        let ours = plan(&map, start, 0.25);
        for path in [&thesis, &ours] {
            let m = score_path(&map, path, start, 0.25);
            assert!(m.coverage_pct >= 99.0, "{m:?}");
            assert_eq!(clearance_violations(&map, path, 0.25), 0);
        }
        // The thesis goes over the wall for every row of the bays; the
        // weighted rule sweeps one bay, then the other.
        // (The rows above the wall cross it too, in both.)
        let (ct, co) = (crossings(&thesis, 2.05), crossings(&ours, 2.05));
        assert!(ct >= 2 * co && ct >= 10, "{ct} vs {co}");
        let (lt, lo) = (path_length(&thesis), path_length(&ours));
        assert!(lo < 0.85 * lt, "{lo} vs {lt}");
    }

    #[test]
    fn without_clean_up_the_rows_alone_leave_the_edges() {
        let map = lawn(40, 20);
        let rows = GridPlanner::new().with_clean_up(false);
        let path = rows.plan(&map, (0.25, 0.25), 0.25).unwrap();
        let m = score_path(&map, &path, (0.25, 0.25), 0.25);
        assert!(m.coverage_pct < 100.0 && m.coverage_pct > 97.0, "{m:?}");
        assert_eq!(
            GridPlanner::new().with_row_weight(-3.0),
            GridPlanner::new().with_row_weight(0.0)
        );
    }

    #[test]
    fn unreachable_parts_are_left_alone() {
        // Two rooms with no door: only the start's room is planned.
        let mut map = lawn(40, 20);
        for y in 0..20 {
            map.set(20, y, Cell::Occupied);
        }
        let path = plan(&map, (0.3, 0.3), 0.25);
        assert!(path.iter().all(|p| p.0 < 2.0));
        let m = score_path(&map, &path, (0.3, 0.3), 0.25);
        assert!(
            m.coverage_pct >= 99.99 && m.reachable_cells < m.free_cells / 2 + 40,
            "{m:?}"
        );
    }

    #[test]
    fn degenerate_maps_give_errors_not_panics() {
        let p = GridPlanner::new();
        let empty = GridMap::new(0, 0, 0.1, (0.0, 0.0), Cell::Free);
        assert!(matches!(
            p.plan(&empty, (0.0, 0.0), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        let one = GridMap::new(1, 1, 0.1, (0.0, 0.0), Cell::Free);
        assert!(matches!(
            p.plan(&one, (0.05, 0.05), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        // A single free cell is enough for a mower narrower than the cell.
        assert_eq!(p.plan(&one, (0.05, 0.05), 0.1), Ok(vec![(0.05, 0.05)]));
        let blocked = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Occupied);
        assert!(matches!(
            p.plan(&blocked, (1.0, 1.0), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        let unknown = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Unknown);
        assert!(matches!(
            p.plan(&unknown, (1.0, 1.0), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        let map = lawn(20, 20);
        assert!(matches!(
            p.plan(&map, (50.0, 1.0), 0.25),
            Err(PlanError::StartBlocked { .. })
        ));
        assert!(matches!(
            p.plan(&map, (1.0, 1.0), -1.0),
            Err(PlanError::InvalidCutWidth(_))
        ));
        assert!(matches!(
            p.plan(&map, (1.0, 1.0), 5.0),
            Err(PlanError::NoClearance { .. })
        ));
    }

    #[test]
    fn random_maps_are_covered_without_panics_or_violations() {
        // A small xorshift generator keeps the test deterministic.
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let planner = GridPlanner::new();
        let mut planned = 0;
        for _ in 0..300 {
            let (w, h) = (1 + (next() % 24) as usize, 1 + (next() % 24) as usize);
            let mut map = GridMap::new(w, h, 0.1, (-0.7, 0.3), Cell::Free);
            let density = next() % 30;
            for cy in 0..h {
                for cx in 0..w {
                    let roll = next() % 100;
                    if roll < density {
                        map.set(cx, cy, Cell::Occupied);
                    } else if roll < density + 3 {
                        map.set(cx, cy, Cell::Unknown);
                    }
                }
            }
            let cut = 0.05 + (next() % 40) as f64 / 100.0;
            let start = (
                -0.7 + (next() % 1000) as f64 / 1000.0 * w as f64 * 0.1,
                0.3 + (next() % 1000) as f64 / 1000.0 * h as f64 * 0.1,
            );
            match planner.plan(&map, start, cut) {
                Ok(path) => {
                    planned += 1;
                    assert!(!path.is_empty());
                    assert_eq!(
                        clearance_violations(&map, &path, cut),
                        0,
                        "{w}x{h} cut {cut}"
                    );
                    let m = score_path(&map, &path, start, cut);
                    assert!(m.coverage_pct >= 99.0, "{w}x{h} cut {cut} {m:?}");
                }
                Err(PlanError::NoClearance { .. } | PlanError::StartBlocked { .. }) => {}
                Err(e) => panic!("{e}"),
            }
        }
        assert!(planned > 100, "{planned}");
    }

    #[test]
    fn plans_are_deterministic() {
        let map = tankerino_map::builtin_garden();
        let a = plan(&map, (0.3, 0.3), 0.25);
        let b = plan(&map, (0.3, 0.3), 0.25);
        assert_eq!(a, b);
    }
}
