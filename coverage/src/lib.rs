//! Coverage planning for Tankerino: the algorithms, sans-IO.
//!
//! Planners take a map, a start and a cut width as values and return the
//! path of the mower's centre; they never read a clock, sleep, spawn
//! threads or touch files (the one exception, timing a plan for the
//! offline report, is [`report::plan_report`]). The planner service
//! (`tankerino-planner`) drives them on a mission; `tankerino plan` runs
//! them offline.
//!
//! A planner turns a known map, a start point and a cut width into the path
//! of the mower's centre: every point in order, transits included. The
//! mower is a disk of diameter `cut_width`; every segment of the path keeps
//! its disk off every blocked cell ([`crate::clearance`]), unknown cells
//! counting as blocked. Planners are pure: no clock, no I/O; the same input
//! gives the same path (`swath` plans its angles on several threads and
//! picks among them as if one after the other).
//!
//! - The crate root: the [`CoveragePlanner`] trait, its errors, the registry
//!   of planners by name and the checks every planner shares.
//! - [`swath`] (the default: cells with a swath angle each, wall laps, a
//!   short tour; on a raster or exactly on a polygon [`garden`] through the
//!   clearance [`field`]), [`grid`] (the thesis planner), [`estar`] (e-star
//!   on multiscale potential surfaces); [`laps`]: the thesis planners on a
//!   polygon garden, their rows on its fine raster and `swath`'s laps round
//!   the curved edges.
//! - [`online`]: sessions that repair a plan when an obstacle appears.
//! - [`clearance`]: where the mower's centre may be (the one clearance test).
//! - [`astar`]: shortest paths on the clearance grid, for transits.
//! - `scratch`: the searches' reusable costs, parents and open list; `geom`:
//!   the grid planners' shared geometry.
//! - [`moves`]: from path points to robot moves (turn, forward), fillet
//!   arcs at corners.
//! - [`metrics`]: scores of a path, as CONTRACT.md defines them.
//! - [`report`]: the `tankerino plan --json` report and the path CSV.
//! - [`zoned`]: an owner's garden zone by zone; [`tally`]: a zone's cutting
//!   scored on its lawn, alike for a plan and for the simulator's truth.

pub mod astar;
pub mod clearance;
pub mod estar;
pub mod field;
pub mod garden;
mod geom;
pub mod grid;
pub mod laps;
pub mod metrics;
pub mod moves;
pub mod online;
pub mod report;
mod scratch;
pub mod swath;
pub mod tally;
pub mod zoned;

use tankerino_map::GridMap;
use thiserror::Error;

use crate::clearance::ClearanceGrid;

pub use estar::EstarPlanner;
pub use grid::GridPlanner;
pub use online::CoverageSession;
pub use swath::SwathPlanner;

/// Names of the planners [`planner_by_name`] knows, the default first.
pub const PLANNER_NAMES: &[&str] = &["swath", "grid", "estar"];

/// The planner used when none is named.
pub const DEFAULT_PLANNER: &str = "swath";

/// Why a plan could not be made.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum PlanError {
    /// The cut width is not a positive, finite number of metres.
    #[error("cut width must be a positive number of metres, got {0}")]
    InvalidCutWidth(f64),
    /// The start position is not a finite point.
    #[error("start position ({x}, {y}) is not a finite point")]
    InvalidStart {
        /// Start x, metres.
        x: f64,
        /// Start y, metres.
        y: f64,
    },
    /// The map's resolution is not a positive, finite number of metres.
    #[error("map resolution must be a positive number of metres, got {0}")]
    InvalidResolution(f64),
    /// No cell of the map keeps half the cut width from every blocked cell
    /// (the map is empty, all blocked, or too narrow for this mower).
    #[error("no free cell of the map has {clearance_m} m clearance for a {cut_width_m} m mower")]
    NoClearance {
        /// The mower's cut width, metres.
        cut_width_m: f64,
        /// The clearance its centre needs: half the cut width, metres.
        clearance_m: f64,
    },
    /// The start lacks clearance, and no cell within [`start_snap_radius`]
    /// of it has clearance either.
    #[error("start ({x}, {y}) has no clearance and no clear cell lies within {radius_m} m")]
    StartBlocked {
        /// Start x, metres.
        x: f64,
        /// Start y, metres.
        y: f64,
        /// How far a clear cell was looked for, metres.
        radius_m: f64,
    },
}

/// A coverage path planner. Object safe, so planners can be chosen by name
/// at run time ([`planner_by_name`]).
pub trait CoveragePlanner: Send + Sync {
    /// The planner's name, as `--planner` takes it.
    fn name(&self) -> &'static str;

    /// Plans the path of the mower's centre that sweeps every free cell it
    /// can reach from `start` (world metres), for a mower of width
    /// `cut_width` metres. Every point in order, transits included; the
    /// first point is `start` when it keeps the clearance (and, for the
    /// grid planners, so does the way to its cell's centre), else the
    /// centre of the nearest clear cell within [`start_snap_radius`].
    fn plan(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError>;

    /// The plan as an online session ([`online`]): the mission executor
    /// reports what the mower mowed and, when the map changes, has the
    /// rest repaired. The default drives [`CoveragePlanner::plan`]'s path
    /// and repairs it locally ([`online::RepairSession`]); `grid` and
    /// `estar` carry on their own algorithm instead.
    fn session(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Box<dyn CoverageSession>, PlanError> {
        let path = self.plan(map, start, cut_width)?;
        Ok(Box::new(online::RepairSession::new(
            self.name(),
            map,
            path,
            cut_width,
        )))
    }

    /// Plans the polygon lawn `garden` from `start`; `map` is its raster
    /// (at [`garden::Garden::grid_planner_resolution`] for the grid
    /// planners). The default plans `map` and splices in laps round the
    /// curved edges ([`laps::plan_garden_with_laps`]); `swath` plans the
    /// polygons themselves ([`SwathPlanner::plan_garden`]).
    fn plan_outline(
        &self,
        garden: &garden::Garden,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        laps::plan_garden_with_laps(self, garden, map, start, cut_width)
    }
}

/// The planner named `name` (one of [`PLANNER_NAMES`]), or `None`.
pub fn planner_by_name(name: &str) -> Option<Box<dyn CoveragePlanner>> {
    match name {
        "swath" => Some(Box::new(SwathPlanner::new())),
        "grid" => Some(Box::new(GridPlanner::new())),
        "estar" => Some(Box::new(EstarPlanner::new())),
        _ => None,
    }
}

/// How much the lines of a mission's plan overlap, metres: the robot
/// follows its lines to a few centimetres (localization and execution), and
/// lines exactly one cut width apart would leave thin unmowed strips.
pub const MISSION_OVERLAP_M: f64 = 0.04;

/// The planner named `name` as a mission drives it: [`planner_by_name`],
/// with `swath`'s lines overlapping by [`MISSION_OVERLAP_M`] (the thesis
/// planners keep their own layout).
pub fn mission_planner_by_name(name: &str) -> Option<Box<dyn CoveragePlanner>> {
    match name {
        "swath" => Some(Box::new(
            SwathPlanner::new().with_overlap(MISSION_OVERLAP_M),
        )),
        _ => planner_by_name(name),
    }
}

/// How far from a start without clearance a planner looks for a clear cell
/// to begin at: one cut width, and at least two cells. Getting from the
/// start to that cell is the caller's business (the mower is already too
/// close to something there).
pub fn start_snap_radius(map: &GridMap, cut_width: f64) -> f64 {
    cut_width.max(2.0 * map.resolution())
}

/// Checks the inputs every planner takes.
pub fn validate(map: &GridMap, start: (f64, f64), cut_width: f64) -> Result<(), PlanError> {
    if !(cut_width.is_finite() && cut_width > 0.0) {
        return Err(PlanError::InvalidCutWidth(cut_width));
    }
    let res = map.resolution();
    if !(res.is_finite() && res > 0.0) {
        return Err(PlanError::InvalidResolution(res));
    }
    let (ox, oy) = map.origin();
    if !(start.0.is_finite() && start.1.is_finite() && ox.is_finite() && oy.is_finite()) {
        return Err(PlanError::InvalidStart {
            x: start.0,
            y: start.1,
        });
    }
    Ok(())
}

/// The points of a grid planner's path through `cells`, which begins in
/// `first` (the [`start_cell`] of `start`): `start` itself when it lies in
/// `first` and keeps the clearance on the way to its centre, then the
/// centres of `cells` in order.
pub(crate) fn cell_path(
    grid: &ClearanceGrid,
    start: (f64, f64),
    first: (usize, usize),
    cells: &[(usize, usize)],
) -> Vec<(f64, f64)> {
    let mut points = Vec::with_capacity(cells.len() + 1);
    if grid.cell_of(start) == (first.0 as i64, first.1 as i64)
        && grid.segment_is_clear(start, grid.center(first))
    {
        points.push(start);
    }
    points.extend(cells.iter().map(|&c| grid.center(c)));
    points
}

/// The cell a plan from `start` begins in: `start`'s own cell when it is
/// clear, else the nearest clear cell within [`start_snap_radius`].
pub fn start_cell(
    grid: &ClearanceGrid,
    map: &GridMap,
    start: (f64, f64),
) -> Result<(usize, usize), PlanError> {
    if !grid.any_clear() {
        return Err(PlanError::NoClearance {
            cut_width_m: grid.cut_width(),
            clearance_m: grid.cut_width() / 2.0,
        });
    }
    let radius_m = start_snap_radius(map, grid.cut_width());
    grid.nearest_clear(start, radius_m)
        .ok_or(PlanError::StartBlocked {
            x: start.0,
            y: start.1,
            radius_m,
        })
}

/// The default start for a map and cut width: the centre of the clear cell
/// nearest the map's origin corner (ties: first in row order), or `None`
/// when no cell has that clearance or the inputs are invalid.
pub fn default_start(map: &GridMap, cut_width: f64) -> Option<(f64, f64)> {
    validate(map, map.origin(), cut_width).ok()?;
    let grid = ClearanceGrid::new(map, cut_width);
    let (w, h) = (grid.width(), grid.height());
    let mut best: Option<(f64, (usize, usize))> = None;
    for cy in 0..h {
        for cx in 0..w {
            if !grid.mask()[cy * w + cx] {
                continue;
            }
            let d = (cx as f64 + 0.5).hypot(cy as f64 + 0.5);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, (cx, cy)));
            }
        }
    }
    best.map(|(_, c)| grid.center(c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::Cell;

    #[test]
    fn registry_knows_every_name_and_the_default() {
        assert!(PLANNER_NAMES.contains(&DEFAULT_PLANNER));
        assert_eq!(PLANNER_NAMES.first(), Some(&DEFAULT_PLANNER));
        for name in PLANNER_NAMES {
            assert_eq!(planner_by_name(name).map(|p| p.name()), Some(*name));
        }
        assert!(planner_by_name("nope").is_none());
    }

    #[test]
    fn bad_inputs_are_refused() {
        let map = GridMap::new(10, 10, 0.1, (0.0, 0.0), Cell::Free);
        assert_eq!(
            validate(&map, (0.5, 0.5), 0.0),
            Err(PlanError::InvalidCutWidth(0.0))
        );
        assert!(matches!(
            validate(&map, (0.5, 0.5), f64::NAN),
            Err(PlanError::InvalidCutWidth(_))
        ));
        assert!(matches!(
            validate(&map, (f64::NAN, 0.5), 0.2),
            Err(PlanError::InvalidStart { .. })
        ));
        let bad = GridMap::new(10, 10, 0.0, (0.0, 0.0), Cell::Free);
        assert_eq!(
            validate(&bad, (0.5, 0.5), 0.2),
            Err(PlanError::InvalidResolution(0.0))
        );
        assert_eq!(validate(&map, (0.5, 0.5), 0.2), Ok(()));
    }

    #[test]
    fn default_start_is_the_clear_cell_nearest_the_origin() {
        let mut map = GridMap::new(10, 10, 0.1, (1.0, 2.0), Cell::Free);
        // (1, 1) and (2, 1) would be nearer, but the blocked (1, 2)'s
        // square is 0.05 m and 0.07 m from their centres.
        map.set(1, 2, Cell::Occupied);
        let s = default_start(&map, 0.25).unwrap();
        assert!(
            (s.0 - 1.35).abs() < 1e-9 && (s.1 - 2.15).abs() < 1e-9,
            "{s:?}"
        );
        assert_eq!(
            default_start(&GridMap::new(0, 0, 0.1, (0.0, 0.0), Cell::Free), 0.25),
            None
        );
        assert_eq!(default_start(&map, 5.0), None);
    }

    #[test]
    fn start_cell_snaps_or_explains() {
        let map = GridMap::new(10, 10, 0.1, (0.0, 0.0), Cell::Free);
        let grid = ClearanceGrid::new(&map, 0.25);
        assert_eq!(start_cell(&grid, &map, (0.45, 0.45)), Ok((4, 4)));
        assert_eq!(start_cell(&grid, &map, (0.05, 0.05)), Ok((1, 1)));
        assert!(matches!(
            start_cell(&grid, &map, (5.0, 5.0)),
            Err(PlanError::StartBlocked { .. })
        ));
        let blocked = GridMap::new(3, 3, 0.1, (0.0, 0.0), Cell::Occupied);
        let g = ClearanceGrid::new(&blocked, 0.25);
        assert!(matches!(
            start_cell(&g, &blocked, (0.1, 0.1)),
            Err(PlanError::NoClearance { .. })
        ));
    }
}
