//! Online coverage: a plan being driven, that knows what has been mowed
//! and repairs the rest when the map changes.
//!
//! A [`CoverageSession`] is made by [`crate::CoveragePlanner::session`]
//! from the map known at the start. While the mission runs, the executor
//! reports every leg the mower drove ([`CoverageSession::mowed`]); when the
//! mapper finds an obstacle, it hands the session the new map and the
//! mower's position ([`CoverageSession::repair`]) and drives the repaired
//! [`CoverageSession::remaining`] path from there. Sessions are sans-IO and
//! deterministic, like the planners.
//!
//! - `estar` and `grid` repair by carrying on their own algorithm from the
//!   mower's position over what is still unmowed
//!   ([`crate::estar::EstarSession`], [`GridSession`]).
//! - Any other planner gets a [`RepairSession`]: the remaining path is kept
//!   where it is still clear, blocked legs are driven round the new obstacle,
//!   and the grass the old path would have cut beside it is swept by a short
//!   clean-up there.

use tankerino_map::{Cell, GridMap};

use super::grid::GridPlanner;
use super::{start_cell, validate, PlanError};
use crate::astar::{remove_collinear, Search};
use crate::clearance::ClearanceGrid;
use crate::geom;

/// A coverage plan being driven (see the module documentation).
pub trait CoverageSession: Send {
    /// The planner's name.
    fn name(&self) -> &'static str;

    /// The path still to drive, in order: its first point is where the
    /// mower was at the last (re)plan.
    fn remaining(&self) -> &[(f64, f64)];

    /// The mower drove straight from `from` to `to` (world metres), cutting
    /// grass. When `to` is one of the next waypoints, the remaining path
    /// starts there from now on.
    fn mowed(&mut self, from: (f64, f64), to: (f64, f64));

    /// The map changed and the mower is at `pose`: repairs the plan and
    /// returns the new remaining path, which starts there (or at the
    /// nearest cell with clearance) and keeps clearance on `map`.
    fn repair(&mut self, map: &GridMap, pose: (f64, f64)) -> Result<&[(f64, f64)], PlanError>;
}

/// Drops the waypoints of `remaining` before `to` when `to` is one of its
/// first waypoints (within a centimetre): the mower has driven there.
pub(crate) fn advance(remaining: &mut Vec<(f64, f64)>, to: (f64, f64)) {
    let near = |p: &(f64, f64)| (p.0 - to.0).hypot(p.1 - to.1) <= 0.01;
    if let Some(k) = remaining.iter().take(64).position(near) {
        remaining.drain(..k);
    }
}

/// What has been mowed, cell by cell of a map: cells whose centre a disk of
/// the cut width swept.
#[derive(Clone, Debug, PartialEq)]
pub struct MowedMask {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    r_cells: f64,
    mask: Vec<bool>,
}

impl MowedMask {
    /// Nothing mowed yet on a map like `map`, for a mower of `cut_width`.
    pub fn new(map: &GridMap, cut_width: f64) -> Self {
        Self {
            width: map.width(),
            height: map.height(),
            resolution: map.resolution(),
            origin: map.origin(),
            r_cells: cut_width / 2.0 / map.resolution(),
            mask: vec![false; map.width() * map.height()],
        }
    }

    /// The mower drove straight from `from` to `to`.
    pub fn stamp(&mut self, from: (f64, f64), to: (f64, f64)) {
        let c = |p| geom::to_cells(p, self.origin, self.resolution);
        geom::stamp_segment(
            &mut self.mask,
            self.width,
            self.height,
            c(from),
            c(to),
            self.r_cells,
            |_| {},
        );
    }

    /// The mask, row by row, when it belongs to a map of `map`'s geometry.
    pub fn on(&self, map: &GridMap) -> Option<&[bool]> {
        (self.width == map.width()
            && self.height == map.height()
            && self.resolution == map.resolution()
            && self.origin == map.origin())
        .then_some(&self.mask)
    }

    /// How many cells are mowed.
    pub fn count(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }
}

/// The planner-agnostic session: local repair of a fixed path.
pub struct RepairSession {
    name: &'static str,
    cut_width: f64,
    remaining: Vec<(f64, f64)>,
    mowed: MowedMask,
}

impl RepairSession {
    /// A session driving `path`, planned by `name` on `map`.
    pub fn new(name: &'static str, map: &GridMap, path: Vec<(f64, f64)>, cut_width: f64) -> Self {
        Self {
            name,
            cut_width,
            remaining: path,
            mowed: MowedMask::new(map, cut_width),
        }
    }
}

impl CoverageSession for RepairSession {
    fn name(&self) -> &'static str {
        self.name
    }

    fn remaining(&self) -> &[(f64, f64)] {
        &self.remaining
    }

    fn mowed(&mut self, from: (f64, f64), to: (f64, f64)) {
        self.mowed.stamp(from, to);
        advance(&mut self.remaining, to);
    }

    fn repair(&mut self, map: &GridMap, pose: (f64, f64)) -> Result<&[(f64, f64)], PlanError> {
        validate(map, pose, self.cut_width)?;
        if self.mowed.on(map).is_none() {
            self.mowed = MowedMask::new(map, self.cut_width);
        }
        let grid = ClearanceGrid::new(map, self.cut_width);
        let s = start_cell(&grid, map, pose)?;
        self.remaining = local_repair(&grid, map, s, pose, &self.remaining, &self.mowed.mask);
        Ok(&self.remaining)
    }
}

/// Repairs `old` (a path planned on an older map) on `grid` for a mower at
/// clear cell `s` (`pose` when that is its cell): waypoints that lost
/// clearance are dropped, legs that lost it are driven round by the
/// shortest way, and the grass the old path would have cut but the new one
/// does not (beside the new obstacle), unless `mowed`, is swept by a
/// clean-up where the path first had to give way.
pub(crate) fn local_repair(
    grid: &ClearanceGrid,
    map: &GridMap,
    s: (usize, usize),
    pose: (f64, f64),
    old: &[(f64, f64)],
    mowed: &[bool],
) -> Vec<(f64, f64)> {
    let (w, h) = (grid.width(), grid.height());
    let start = if grid.cell_of(pose) == (s.0 as i64, s.1 as i64) {
        pose
    } else {
        grid.center(s)
    };
    let reach = grid.reachable_from(s, false);
    let reachable = |p: (f64, f64)| {
        let (x, y) = grid.cell_of(p);
        grid.is_clear(x, y) && reach[y as usize * w + x as usize]
    };
    let mut out = vec![start];
    let mut detour_at: Option<usize> = None;
    for &p in old {
        if !reachable(p) {
            detour_at.get_or_insert(out.len() - 1);
            continue;
        }
        let last = out[out.len() - 1];
        if grid.segment_is_clear(last, p) {
            out.push(p);
            continue;
        }
        detour_at.get_or_insert(out.len() - 1);
        match crate::astar::transit(grid, last, p) {
            Some(t) => out.extend_from_slice(&t[1..]),
            None => continue,
        }
    }
    // What the old path would have cut that the new one does not.
    let r = grid.cut_width() / 2.0 / grid.resolution();
    let disk = geom::disk_offsets(r);
    let mut target = geom::dilate(&reach, w, h, &disk);
    for (t, c) in target.iter_mut().zip(map.cells()) {
        *t &= *c == Cell::Free;
    }
    let to_cells = |p| grid.to_cells(p);
    let mut wanted = vec![false; w * h];
    for pair in old.windows(2) {
        geom::stamp_segment(
            &mut wanted,
            w,
            h,
            to_cells(pair[0]),
            to_cells(pair[1]),
            r,
            |_| {},
        );
    }
    let mut swept = mowed.to_vec();
    if swept.len() != w * h {
        swept = vec![false; w * h];
    }
    for pair in out.windows(2) {
        geom::stamp_segment(
            &mut swept,
            w,
            h,
            to_cells(pair[0]),
            to_cells(pair[1]),
            r,
            |_| {},
        );
    }
    let lost: Vec<bool> = (0..w * h)
        .map(|i| wanted[i] && target[i] && !swept[i])
        .collect();
    if !lost.iter().any(|&l| l) {
        return remove_collinear(&out);
    }
    let at = detour_at.unwrap_or(out.len() - 1).min(out.len() - 1);
    let from = out[at];
    let Some(fc) = grid.nearest_clear(from, 4.0 * grid.resolution()) else {
        return remove_collinear(&out);
    };
    let tour = sweep_lost(grid, &reach, &lost, &mut swept, &disk, fc);
    if tour.len() <= 1 {
        return remove_collinear(&out);
    }
    // Out from `from` along the clean-up, and back to it.
    let mut splice: Vec<(f64, f64)> = Vec::with_capacity(tour.len() + 4);
    let first = grid.center(tour[0]);
    if first != from {
        splice.extend(
            crate::astar::transit(grid, from, first)
                .unwrap_or_default()
                .into_iter()
                .skip(1),
        );
    }
    splice.extend(tour.iter().skip(1).map(|&c| grid.center(c)));
    let end = *splice.last().unwrap_or(&from);
    if let Some(back) = crate::astar::transit(grid, end, from) {
        splice.extend(back.into_iter().skip(1));
    }
    let mut repaired = Vec::with_capacity(out.len() + splice.len());
    repaired.extend_from_slice(&out[..=at]);
    repaired.extend(splice);
    repaired.extend_from_slice(&out[at + 1..]);
    remove_collinear(&repaired)
}

/// From clear cell `from`, visits the nearest clear cell whose disk sweeps
/// a `lost` cell not yet `swept`, until none is left: the cells visited.
fn sweep_lost(
    grid: &ClearanceGrid,
    reach: &[bool],
    lost: &[bool],
    swept: &mut [bool],
    disk: &[(i64, i64)],
    from: (usize, usize),
) -> Vec<(usize, usize)> {
    let (w, h) = (grid.width(), grid.height());
    let r = grid.cut_width() / 2.0 / grid.resolution();
    let mut left = (0..w * h).filter(|&i| lost[i] && !swept[i]).count();
    let mut search = Search::new();
    let mut cur = from;
    let mut cells = vec![from];
    while left > 0 {
        let wants = |x: usize, y: usize, swept: &[bool]| {
            disk.iter().any(|&(dx, dy)| {
                let (tx, ty) = (x as i64 + dx, y as i64 + dy);
                tx >= 0
                    && ty >= 0
                    && (tx as usize) < w
                    && (ty as usize) < h
                    && lost[ty as usize * w + tx as usize]
                    && !swept[ty as usize * w + tx as usize]
            })
        };
        let Some(path) = search.nearest(reach, w, h, cur, |x, y| wants(x, y, swept)) else {
            break;
        };
        let goal = path[path.len() - 1];
        // Driving the path sweeps on the way, and the goal's own disk (as
        // `wants` saw it) sweeps at least one more lost cell.
        let mut count = |i: usize| {
            if lost[i] {
                left = left.saturating_sub(1);
            }
        };
        for pair in path.windows(2) {
            geom::stamp_segment(
                swept,
                w,
                h,
                geom::centre(pair[0]),
                geom::centre(pair[1]),
                r,
                &mut count,
            );
        }
        geom::stamp_offsets(swept, w, h, goal, disk, &mut count);
        cells.extend(path.into_iter().skip(1));
        cur = goal;
    }
    // (Not straightened: every cell visited is there to sweep something.)
    cells.dedup();
    cells
}

/// The `grid` planner online: a repair replans the rest of the lawn from
/// the mower's position with what is mowed counted as done.
pub struct GridSession {
    planner: GridPlanner,
    cut_width: f64,
    remaining: Vec<(f64, f64)>,
    mowed: MowedMask,
}

impl GridSession {
    /// A session for `planner` on `map` from `start`.
    pub fn new(
        planner: GridPlanner,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Self, PlanError> {
        let remaining = planner.plan_mowed(map, start, cut_width, None)?;
        Ok(Self {
            planner,
            cut_width,
            remaining,
            mowed: MowedMask::new(map, cut_width),
        })
    }
}

impl CoverageSession for GridSession {
    fn name(&self) -> &'static str {
        "grid"
    }

    fn remaining(&self) -> &[(f64, f64)] {
        &self.remaining
    }

    fn mowed(&mut self, from: (f64, f64), to: (f64, f64)) {
        self.mowed.stamp(from, to);
        advance(&mut self.remaining, to);
    }

    fn repair(&mut self, map: &GridMap, pose: (f64, f64)) -> Result<&[(f64, f64)], PlanError> {
        if self.mowed.on(map).is_none() {
            self.mowed = MowedMask::new(map, self.cut_width);
        }
        self.remaining = self
            .planner
            .plan_mowed(map, pose, self.cut_width, self.mowed.on(map))?;
        Ok(&self.remaining)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{reachable_mask, swept_mask};

    /// A 12 m x 3 m lawn, one line along its top wall and back along the
    /// bottom.
    fn lawn() -> (GridMap, Vec<(f64, f64)>) {
        let map = GridMap::new(120, 30, 0.1, (0.0, 0.0), Cell::Free);
        let path = vec![(0.15, 2.85), (11.85, 2.85), (11.85, 0.15), (0.15, 0.15)];
        (map, path)
    }

    #[test]
    fn a_bush_on_the_line_is_driven_round_and_its_surroundings_mowed() {
        let (map, path) = lawn();
        let mut s = RepairSession::new("test", &map, path.clone(), 0.25);
        assert_eq!(s.remaining(), &path[..]);
        let mut new = map.clone();
        for y in 24..30 {
            for x in 20..26 {
                new.set(x, y, Cell::Occupied);
            }
        }
        let rest = s.repair(&new, (0.15, 2.85)).unwrap().to_vec();
        let grid = ClearanceGrid::new(&new, 0.25);
        for w in rest.windows(2) {
            assert!(grid.segment_is_clear(w[0], w[1]), "{w:?}");
        }
        // Everything the old line would have cut that can still be cut is cut.
        let wanted = swept_mask(&map, &path, 0.25);
        let got = swept_mask(&new, &rest, 0.25);
        let reach = reachable_mask(&new, (0.15, 2.85), 0.25);
        let missed: Vec<usize> = (0..wanted.len())
            .filter(|&i| wanted[i] && reach[i] && !got[i])
            .collect();
        assert!(
            missed.is_empty(),
            "{} cells missed, e.g. {:?}",
            missed.len(),
            missed
                .iter()
                .take(5)
                .map(|i| (i % 120, i / 120))
                .collect::<Vec<_>>()
        );
        assert_eq!(rest[0], (0.15, 2.85));
    }
}
