//! `estar`: ε*, the online coverage planner of Song and Gupta ("ε*: An
//! Online Coverage Path Planning Algorithm", IEEE Transactions on Robotics,
//! 2018), as the thesis used it.
//!
//! ε* tiles the lawn into *ε-cells* and drives an *Exploratory Turing
//! Machine* (ETM) over *Multiscale Adaptive Potential Surfaces* (MAPS):
//!
//! - **Tiling.** ε-cells are `k` x `k` map cells, `k` the largest whole
//!   number of cells not wider than the cut, so neighbouring passes overlap.
//!   Each ε-cell is *unexplored* (U), *explored* (E), an *obstacle* (O:
//!   nothing in it to mow) or *forbidden* (F: what is left in it cannot be
//!   reached). Here an ε-cell is explored once every free map cell in it that
//!   the mower can sweep at all has been swept, which is what the paper's
//!   tasking footprint over the cell means on a grid.
//! - **Exogenous field.** A potential `B` in plateaus: equal along each
//!   column of ε-cells, falling by one from column to column away from the
//!   side the mower starts on (the paper: from `Bmax` on the leftmost column
//!   to 1 on the rightmost).
//! - **Level 0.** The potential of an ε-cell is `B` when it is U, 0 when E,
//!   -1 when O or F. The next waypoint is the cell of highest potential in
//!   the robot's neighbourhood (its own cell and the four beside it); ties
//!   go to the direction of the last move, which makes the robot run along
//!   a column and turn into the next one: back and forth.
//! - **Higher levels.** When no cell of the neighbourhood is U (a local
//!   extremum), the ETM looks at level `l`: coarse cells of `2^l` x `2^l`
//!   ε-cells, each of potential `p_U * mean(B)` (the fraction of its
//!   ε-cells still unexplored times their mean exogenous potential). The
//!   coarse cell of highest potential in the robot's coarse neighbourhood
//!   wins, and the waypoint is its unexplored ε-cell nearest to the robot.
//!   The level rises until one is found; at the top level (one coarse cell
//!   for the whole lawn) none means coverage is complete.
//! - **Waypoints and middle points.** The waypoint of an ε-cell is its
//!   *middle point*, the clear map cell nearest its centre; if sweeping it
//!   leaves grass of the cell uncut (beside an obstacle), the cell stays U
//!   and its next waypoint is the clear cell nearest the robot that reaches
//!   the rest. Between waypoints the robot drives straight when it can, else
//!   the shortest way ([`crate::astar`]).
//! - **Dubins.** Last, the corners of the path of middle points become
//!   Dubins arcs of radius `k` cells / 2 (a U-turn between two columns is a
//!   half circle) wherever the arc keeps clearance and the swath laps'
//!   curve margin besides ([`crate::moves::fillet`]).
//!
//! *Online*: an [`EstarSession`] keeps the ETM's state. When the map
//! changes (an obstacle found), [`EstarSession::repair`] updates the tiling
//! and the potentials and lets the ETM carry on from where the mower is:
//! exactly what ε* does with sensor updates.

use tankerino_map::{Cell, GridMap};

use super::online::{CoverageSession, MowedMask};
use super::{cell_path, start_cell, validate, CoveragePlanner, PlanError};
use crate::astar::{remove_collinear, Search};
use crate::clearance::ClearanceGrid;
use crate::geom;
use crate::moves::fillet;
use crate::swath::DEFAULT_CURVE_MARGIN_M;

/// The e-star planner (see the module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstarPlanner;

impl EstarPlanner {
    /// The planner.
    pub fn new() -> Self {
        Self
    }

    /// A session for driving the plan online: see [`EstarSession`].
    pub fn start(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<EstarSession, PlanError> {
        EstarSession::new(map, start, cut_width)
    }
}

impl CoveragePlanner for EstarPlanner {
    fn name(&self) -> &'static str {
        "estar"
    }

    fn plan(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        Ok(self.start(map, start, cut_width)?.remaining().to_vec())
    }

    fn session(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Box<dyn CoverageSession>, PlanError> {
        Ok(Box::new(self.start(map, start, cut_width)?))
    }
}

/// The state of an ε-cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    /// Grass in it is still to be cut.
    Unexplored,
    /// Everything in it that can be cut is cut.
    Explored,
    /// Nothing in it to cut: obstacle or outside the lawn.
    Obstacle,
    /// What is left in it cannot be reached.
    Forbidden,
}

/// Fine cells per ε-cell edge: the largest whole number of cells not wider
/// than the cut, at least one.
fn eps_size(cut_width: f64, resolution: f64) -> usize {
    let k = (cut_width / resolution + 1e-9).floor();
    if k.is_finite() && k >= 1.0 {
        (k as usize).max(1)
    } else {
        1
    }
}

/// The four level-0 neighbours in the order ties are broken when the last
/// move does not decide: up, down, right, left.
const DIRS: [(i64, i64); 4] = [(0, 1), (0, -1), (1, 0), (-1, 0)];

/// The ETM's state: tiling, MAPS, what is swept, and the path so far.
struct Etm {
    grid: ClearanceGrid,
    /// Fine grid size.
    w: usize,
    h: usize,
    /// Reachable clear fine cells (where the centre may be).
    reach: Vec<bool>,
    /// Free fine cells the disk can sweep at all (from reachable centres).
    target: Vec<bool>,
    swept: Vec<bool>,
    disk: Vec<(i64, i64)>,
    r_cells: f64,
    /// ε-cell edge in fine cells, the ε grid's size, and the shift that
    /// puts the first clear column and row at the bottom-left of their
    /// ε-cells: fine cell `x` is in ε column `(x + sx) / k`.
    k: usize,
    ex: usize,
    ey: usize,
    sx: usize,
    sy: usize,
    state: Vec<CellState>,
    /// Unswept target cells per ε-cell.
    left: Vec<u32>,
    /// Whether the middle point of an ε-cell has been used.
    middle_used: Vec<bool>,
    /// The exogenous potential of each column.
    b: Vec<f64>,
    /// MAPS: per level >= 1, per coarse cell: ε-cells in it, unexplored
    /// among them, and the sum of their `B`.
    levels: Vec<Level>,
    /// The robot's fine cell, and its last move in ε-cells.
    cur: (usize, usize),
    heading: (i64, i64),
    /// The path as fine cells.
    cells: Vec<(usize, usize)>,
    search: Search,
}

/// One level of MAPS.
struct Level {
    /// Coarse cells per row, and rows.
    nx: usize,
    ny: usize,
    /// ε-cells per coarse cell edge.
    size: usize,
    total: Vec<u32>,
    unexplored: Vec<u32>,
    sum_b: Vec<f64>,
}

impl Etm {
    /// The ETM over `map` for a mower at fine cell `s`.
    fn new(map: &GridMap, cut_width: f64, s: (usize, usize), swept: Option<Vec<bool>>) -> Self {
        let grid = ClearanceGrid::new(map, cut_width);
        let (w, h) = (grid.width(), grid.height());
        let reach = grid.reachable_from(s, false);
        let r_cells = cut_width / 2.0 / map.resolution();
        let disk = geom::disk_offsets(r_cells);
        let mut target = geom::dilate(&reach, w, h, &disk);
        for (t, c) in target.iter_mut().zip(map.cells()) {
            *t &= *c == Cell::Free;
        }
        let k = eps_size(cut_width, map.resolution()).min(w.max(h).max(1));
        let (mut fx, mut fy) = (usize::MAX, usize::MAX);
        for (i, _) in reach.iter().enumerate().filter(|(_, &r)| r) {
            fx = fx.min(i % w);
            fy = fy.min(i / w);
        }
        let (sx, sy) = if fx == usize::MAX {
            (0, 0)
        } else {
            ((k - fx % k) % k, (k - fy % k) % k)
        };
        let (ex, ey) = ((w + sx).div_ceil(k), (h + sy).div_ceil(k));
        let swept = swept
            .filter(|s| s.len() == w * h)
            .unwrap_or_else(|| vec![false; w * h]);
        let mut left = vec![0u32; ex * ey];
        let mut any_free = vec![false; ex * ey];
        for y in 0..h {
            for x in 0..w {
                let e = ((y + sy) / k) * ex + (x + sx) / k;
                let i = y * w + x;
                if map.cells()[i] == Cell::Free {
                    any_free[e] = true;
                }
                if target[i] && !swept[i] {
                    left[e] += 1;
                }
            }
        }
        let state: Vec<CellState> = (0..ex * ey)
            .map(|e| {
                if left[e] > 0 {
                    CellState::Unexplored
                } else if any_free[e] {
                    CellState::Explored
                } else {
                    CellState::Obstacle
                }
            })
            .collect();
        // Plateaus of B, highest on the column the mower starts nearer to.
        let col = (s.0 + sx) / k;
        let from_left = col <= ex.saturating_sub(1) - col;
        let b: Vec<f64> = (0..ex)
            .map(|c| {
                if from_left {
                    (ex - c) as f64
                } else {
                    (c + 1) as f64
                }
            })
            .collect();
        let mut me = Self {
            grid,
            w,
            h,
            reach,
            target,
            swept,
            disk,
            r_cells,
            k,
            ex,
            ey,
            sx,
            sy,
            state,
            left,
            middle_used: vec![false; ex * ey],
            b,
            levels: Vec::new(),
            cur: s,
            heading: (0, 1),
            cells: vec![s],
            search: Search::new(),
        };
        me.build_levels();
        // The mower sweeps where it stands.
        me.sweep_disk(s);
        me
    }

    /// The MAPS levels, from 2 x 2 ε-cells up to one cell for the lawn.
    fn build_levels(&mut self) {
        let mut size = 2usize;
        loop {
            let (nx, ny) = (self.ex.div_ceil(size), self.ey.div_ceil(size));
            let mut lv = Level {
                nx,
                ny,
                size,
                total: vec![0; nx * ny],
                unexplored: vec![0; nx * ny],
                sum_b: vec![0.0; nx * ny],
            };
            for ey in 0..self.ey {
                for ex in 0..self.ex {
                    let c = (ey / size) * nx + ex / size;
                    lv.total[c] += 1;
                    lv.sum_b[c] += self.b[ex];
                    if self.state[ey * self.ex + ex] == CellState::Unexplored {
                        lv.unexplored[c] += 1;
                    }
                }
            }
            self.levels.push(lv);
            if nx <= 1 && ny <= 1 {
                break;
            }
            size *= 2;
        }
    }

    /// The ε-cell holding fine cell `c`.
    fn eps_of(&self, c: (usize, usize)) -> (usize, usize) {
        ((c.0 + self.sx) / self.k, (c.1 + self.sy) / self.k)
    }

    /// Sets the state of ε-cell `e`, keeping MAPS up to date.
    fn set_state(&mut self, e: usize, s: CellState) {
        let old = self.state[e];
        if old == s {
            return;
        }
        self.state[e] = s;
        let (ex, ey) = (e % self.ex, e / self.ex);
        for lv in &mut self.levels {
            let c = (ey / lv.size) * lv.nx + ex / lv.size;
            if old == CellState::Unexplored {
                lv.unexplored[c] -= 1;
            }
            if s == CellState::Unexplored {
                lv.unexplored[c] += 1;
            }
        }
    }

    /// Marks fine cell `i` swept; an ε-cell with nothing left is explored.
    fn swept_cell(&mut self, i: usize) {
        if !self.target[i] {
            return;
        }
        let (x, y) = (i % self.w, i / self.w);
        let (ex, ey) = self.eps_of((x, y));
        let e = ey * self.ex + ex;
        self.left[e] = self.left[e].saturating_sub(1);
        if self.left[e] == 0 && self.state[e] == CellState::Unexplored {
            self.set_state(e, CellState::Explored);
        }
    }

    /// The disk swept with the centre on fine cell `c`.
    fn sweep_disk(&mut self, c: (usize, usize)) {
        let mut newly = Vec::new();
        geom::stamp_offsets(&mut self.swept, self.w, self.h, c, &self.disk, |i| {
            newly.push(i);
        });
        for i in newly {
            self.swept_cell(i);
        }
    }

    /// Drives the centre straight from the current cell to `c`.
    fn drive_to(&mut self, c: (usize, usize)) {
        let mut newly = Vec::new();
        geom::stamp_segment(
            &mut self.swept,
            self.w,
            self.h,
            geom::centre(self.cur),
            geom::centre(c),
            self.r_cells,
            |i| newly.push(i),
        );
        for i in newly {
            self.swept_cell(i);
        }
        let e0 = self.eps_of(self.cur);
        let e1 = self.eps_of(c);
        let d = (e1.0 as i64 - e0.0 as i64, e1.1 as i64 - e0.1 as i64);
        if d != (0, 0) {
            self.heading = (d.0.signum(), d.1.signum());
        }
        self.cells.push(c);
        self.cur = c;
    }

    /// The potential of ε-cell `(x, y)` at level 0.
    fn potential0(&self, x: i64, y: i64) -> f64 {
        if x < 0 || y < 0 || x as usize >= self.ex || y as usize >= self.ey {
            return -1.0;
        }
        match self.state[y as usize * self.ex + x as usize] {
            CellState::Unexplored => self.b[x as usize],
            CellState::Explored => 0.0,
            CellState::Obstacle | CellState::Forbidden => -1.0,
        }
    }

    /// Whether fine cell `c` sweeps a target of ε-cell `e` not yet swept.
    fn sweeps_left_of(&self, c: (usize, usize), e: usize) -> bool {
        let (ex, ey) = (e % self.ex, e / self.ex);
        self.disk.iter().any(|&(dx, dy)| {
            let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
            if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
                return false;
            }
            let (x, y) = (x as usize, y as usize);
            let i = y * self.w + x;
            self.eps_of((x, y)) == (ex, ey) && self.target[i] && !self.swept[i]
        })
    }

    /// The next waypoint for ε-cell `e`: its middle point the first time,
    /// afterwards the reachable clear cell nearest the robot that sweeps
    /// what is left of it. `None`: nothing left can be reached.
    fn waypoint(&mut self, e: usize) -> Option<(usize, usize)> {
        let (ex, ey) = (e % self.ex, e / self.ex);
        let k = self.k as i64;
        let pad = self.r_cells.ceil() as i64;
        let (bx, by) = (
            ex as i64 * k - self.sx as i64,
            ey as i64 * k - self.sy as i64,
        );
        let (x0, y0) = ((bx - pad).max(0), (by - pad).max(0));
        let x1 = (bx + k - 1 + pad).min(self.w as i64 - 1);
        let y1 = (by + k - 1 + pad).min(self.h as i64 - 1);
        // The middle point: the cell at the middle (the lower left of the
        // middle four when the edge is even), so that waypoints line up.
        let mid = (k - 1) / 2;
        let centre = geom::centre(((bx + mid).max(0) as usize, (by + mid).max(0) as usize));
        let here = geom::centre(self.cur);
        let first = !self.middle_used[e];
        let mut best: Option<(f64, (usize, usize))> = None;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = (x as usize, y as usize);
                // The middle point need only be reachable; later waypoints
                // must sweep something still left of the cell.
                if !self.reach[c.1 * self.w + c.0] || (!first && !self.sweeps_left_of(c, e)) {
                    continue;
                }
                let p = geom::centre(c);
                let to = if first { centre } else { here };
                let d = geom::norm(p.0 - to.0, p.1 - to.1);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            }
        }
        self.middle_used[e] = true;
        best.map(|(_, c)| c)
    }

    /// Level 0: the neighbourhood's unexplored ε-cell of highest potential;
    /// among equals the one ahead (in the last move's direction), then the
    /// robot's own, then up, down, right, left. (Going on ahead also sweeps
    /// what the robot's own cell may still have in its far corner.)
    fn choose0(&self) -> Option<usize> {
        let (x, y) = self.eps_of(self.cur);
        let (x, y) = (x as i64, y as i64);
        let mut best: Option<(f64, usize, usize)> = None;
        let own = self.potential0(x, y);
        if own > 0.0 {
            best = Some((own, 1, y as usize * self.ex + x as usize));
        }
        for (rank, &(dx, dy)) in DIRS.iter().enumerate() {
            let p = self.potential0(x + dx, y + dy);
            if p <= 0.0 {
                continue;
            }
            let rank = if (dx, dy) == self.heading {
                0
            } else {
                2 + rank
            };
            let e = (y + dy) as usize * self.ex + (x + dx) as usize;
            let better = match best {
                None => true,
                Some((bp, br, _)) => p > bp || (p == bp && rank < br),
            };
            if better {
                best = Some((p, rank, e));
            }
        }
        best.map(|(_, _, e)| e)
    }

    /// Higher levels: the coarse cell of highest `p_U * mean(B)` in the
    /// robot's coarse neighbourhood, lowest level first, and in it the
    /// unexplored ε-cell nearest the robot.
    fn choose_up(&self) -> Option<usize> {
        let (x, y) = self.eps_of(self.cur);
        for lv in &self.levels {
            let (cx, cy) = ((x / lv.size) as i64, (y / lv.size) as i64);
            let mut best: Option<(f64, usize)> = None;
            for (dx, dy) in [(0, 0), (0, 1), (0, -1), (1, 0), (-1, 0)] {
                let (nx, ny) = (cx + dx, cy + dy);
                if nx < 0 || ny < 0 || nx as usize >= lv.nx || ny as usize >= lv.ny {
                    continue;
                }
                let c = ny as usize * lv.nx + nx as usize;
                if lv.unexplored[c] == 0 || lv.total[c] == 0 {
                    continue;
                }
                let p_u = f64::from(lv.unexplored[c]) / f64::from(lv.total[c]);
                let mean_b = lv.sum_b[c] / f64::from(lv.total[c]);
                let pot = p_u * mean_b;
                if best.is_none_or(|(bp, _)| pot > bp) {
                    best = Some((pot, c));
                }
            }
            let Some((_, c)) = best else { continue };
            // I(.): the unexplored ε-cell of that coarse cell nearest the robot.
            let (bx, by) = ((c % lv.nx) * lv.size, (c / lv.nx) * lv.size);
            let here = (x as f64, y as f64);
            let mut near: Option<(f64, usize)> = None;
            for ey in by..(by + lv.size).min(self.ey) {
                for ex in bx..(bx + lv.size).min(self.ex) {
                    let e = ey * self.ex + ex;
                    if self.state[e] != CellState::Unexplored {
                        continue;
                    }
                    let d = geom::norm(ex as f64 - here.0, ey as f64 - here.1);
                    if near.is_none_or(|(nd, _)| d < nd) {
                        near = Some((d, e));
                    }
                }
            }
            if let Some((_, e)) = near {
                return Some(e);
            }
        }
        None
    }

    /// Runs the ETM until coverage is complete.
    fn run(&mut self) {
        // Every step either explores, forbids or sweeps a cell, so this
        // bounds the loop whatever happens.
        let mut budget = 4 * self.ex * self.ey + self.w * self.h + 16;
        while budget > 0 {
            budget -= 1;
            let Some(e) = self.choose0().or_else(|| self.choose_up()) else {
                break;
            };
            let Some(goal) = self.waypoint(e) else {
                self.set_state(e, CellState::Forbidden);
                continue;
            };
            if goal == self.cur {
                // Standing on it already: its disk is swept; nothing else of
                // the cell can be reached from here by this waypoint.
                if self.state[e] == CellState::Unexplored && !self.sweeps_left_of(goal, e) {
                    continue;
                }
                self.sweep_disk(goal);
                continue;
            }
            if self.grid.cell_segment_is_clear(self.cur, goal) {
                self.drive_to(goal);
            } else {
                let path = self
                    .search
                    .astar(self.grid.mask(), self.w, self.h, self.cur, goal);
                match path {
                    Some(p) => {
                        for c in straighten(&self.grid, &p).into_iter().skip(1) {
                            self.drive_to(c);
                        }
                    }
                    None => {
                        self.set_state(e, CellState::Forbidden);
                        continue;
                    }
                }
            }
            // The waypoint's own disk, as `waypoint` saw it.
            self.sweep_disk(goal);
        }
    }
}

/// Whether the segment `a`-`b` keeps the clearance and the curve margin
/// the swath laps keep besides ([`DEFAULT_CURVE_MARGIN_M`]): what e-star's
/// shortcuts and arcs, which cut across cells and past obstacles' corners,
/// must keep.
fn keeps_curve_margin(grid: &ClearanceGrid, a: (f64, f64), b: (f64, f64)) -> bool {
    grid.segment_keeps(a, b, grid.cut_width() / 2.0 + DEFAULT_CURVE_MARGIN_M)
}

/// A path of 8-neighbouring cells with its corners skipped while a clear
/// straight segment reaches past them. A shortcut cuts across cells,
/// often past an obstacle's corner, so it keeps the curve margin the swath
/// laps keep besides the clearance.
fn straighten(grid: &ClearanceGrid, path: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let n = path.len();
    if n <= 2 {
        return path.to_vec();
    }
    let shortcut = |a, b| keeps_curve_margin(grid, grid.center(a), grid.center(b));
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < n {
        let mut j = i + 1;
        while j + 1 < n && shortcut(path[i], path[j + 1]) {
            j += 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}

/// An e-star plan being driven: the ETM's state, what has been mowed, and
/// the rest of the path. See the module documentation.
pub struct EstarSession {
    cut_width: f64,
    mowed: MowedMask,
    remaining: Vec<(f64, f64)>,
}

impl EstarSession {
    fn new(map: &GridMap, start: (f64, f64), cut_width: f64) -> Result<Self, PlanError> {
        let mut me = Self {
            cut_width,
            mowed: MowedMask::new(map, cut_width),
            remaining: Vec::new(),
        };
        me.replan(map, start)?;
        Ok(me)
    }

    /// Plans from `start` on `map`, counting what is mowed as explored.
    fn replan(&mut self, map: &GridMap, start: (f64, f64)) -> Result<(), PlanError> {
        validate(map, start, self.cut_width)?;
        if self.mowed.on(map).is_none() {
            self.mowed = MowedMask::new(map, self.cut_width);
        }
        let grid = ClearanceGrid::new(map, self.cut_width);
        let s = start_cell(&grid, map, start)?;
        let swept = self.mowed.on(map).map(<[bool]>::to_vec);
        let mut etm = Etm::new(map, self.cut_width, s, swept);
        etm.run();
        let points = cell_path(&grid, start, s, &etm.cells);
        let radius = etm.k as f64 * map.resolution() / 2.0;
        // An arc cuts the corner of its cells, often beside an obstacle's
        // corner: it keeps the curve margin too.
        self.remaining = fillet(&remove_collinear(&points), radius, |a, b| {
            keeps_curve_margin(&grid, a, b)
        });
        Ok(())
    }
}

impl CoverageSession for EstarSession {
    fn name(&self) -> &'static str {
        "estar"
    }

    fn remaining(&self) -> &[(f64, f64)] {
        &self.remaining
    }

    fn mowed(&mut self, from: (f64, f64), to: (f64, f64)) {
        self.mowed.stamp(from, to);
        super::online::advance(&mut self.remaining, to);
    }

    fn repair(&mut self, map: &GridMap, pose: (f64, f64)) -> Result<&[(f64, f64)], PlanError> {
        self.replan(map, pose)?;
        Ok(&self.remaining)
    }
}
