//! The offline plan report of `tankerino plan --json`, and the path CSV of
//! `--path-out` (CONTRACT.md, `tankerino plan`): of a raster map or a
//! polygon garden ([`PlanReport`]), and of an owner's garden planned zone
//! by zone ([`ZonedReport`], `x,y,blade`).
//!
//! This is the one place in the crate that reads a clock: [`plan_report`]
//! and its siblings time the planner's call for `compute_ms`. The planners
//! themselves never do.

use std::io::Write;
use std::time::Instant;

use serde::Serialize;
use tankerino_map::GridMap;

use crate::garden::Garden;
use crate::metrics::{path_length, score_path, turning};
use crate::zoned::{plan_zoned, PathPoint, ZoneFigures, ZonedError, ZonedPlan, RASTER_M};
use crate::{default_start, CoveragePlanner, PlanError, SwathPlanner};

/// The JSON object `tankerino plan --json` prints, field for field as
/// CONTRACT.md names them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanReport {
    /// The planner's name.
    pub planner: String,
    /// The map's name, as the caller gave it.
    pub map: String,
    /// Metres per cell.
    pub resolution_m: f64,
    /// Cut width (the mower disk's diameter), metres.
    pub cut_width_m: f64,
    /// Free cells of the map.
    pub free_cells: usize,
    /// Free cells the mower can sweep at all from the start.
    pub reachable_cells: usize,
    /// Reachable cells the path sweeps.
    pub covered_cells: usize,
    /// `covered_cells / reachable_cells * 100`, rounded to 0.001.
    pub coverage_pct: f64,
    /// Path length, metres, rounded to the millimetre.
    pub length_m: f64,
    /// Heading changes of more than 30 degrees (close corners merged).
    pub turns: usize,
    /// Total absolute heading change, degrees, rounded to 0.1.
    pub turning_deg: f64,
    /// Time spent in the planner's `plan` call, milliseconds, rounded to 0.001.
    pub compute_ms: f64,
}

/// `x` rounded to `decimals` decimal places.
fn round_to(x: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (x * f).round() / f
}

/// Plans `map` (named `map_name` in the report) with `planner` for a mower
/// of width `cut_width`, from `start` or, when `None`, from
/// [`default_start`] (the clear cell nearest the map's origin corner), and
/// scores the path ([`crate::metrics`]). Returns the report and the path.
pub fn plan_report(
    map: &GridMap,
    map_name: &str,
    planner: &dyn CoveragePlanner,
    cut_width: f64,
    start: Option<(f64, f64)>,
) -> Result<(PlanReport, Vec<(f64, f64)>), PlanError> {
    timed_plan(map, map_name, planner.name(), cut_width, start, |s| {
        planner.plan(map, s, cut_width)
    })
}

/// Plans the polygon lawn `garden` with `planner`, from `start`, or the
/// garden's own start, or [`default_start`] on `map`, and scores the path on
/// `map`, the garden's rasterization (so the figures compare with those of
/// the raster plans), with [`CoveragePlanner::plan_outline`]: `swath`
/// plans the polygons exactly; the thesis planners plan `map` and get laps
/// round the curved edges, so `map` should be at
/// [`Garden::grid_planner_resolution`] for them.
pub fn plan_garden_report(
    garden: &Garden,
    map: &GridMap,
    map_name: &str,
    planner: &dyn CoveragePlanner,
    cut_width: f64,
    start: Option<(f64, f64)>,
) -> Result<(PlanReport, Vec<(f64, f64)>), PlanError> {
    timed_plan(
        map,
        map_name,
        planner.name(),
        cut_width,
        start.or(garden.start),
        |s| planner.plan_outline(garden, map, s, cut_width),
    )
}

/// Checks the input, resolves the start ([`default_start`] when `None`),
/// times `plan` from it and scores its path on `map`.
fn timed_plan(
    map: &GridMap,
    map_name: &str,
    planner: &str,
    cut_width: f64,
    start: Option<(f64, f64)>,
    plan: impl FnOnce((f64, f64)) -> Result<Vec<(f64, f64)>, PlanError>,
) -> Result<(PlanReport, Vec<(f64, f64)>), PlanError> {
    crate::validate(map, start.unwrap_or(map.origin()), cut_width)?;
    let start = match start {
        Some(s) => s,
        None => default_start(map, cut_width).ok_or(PlanError::NoClearance {
            cut_width_m: cut_width,
            clearance_m: cut_width / 2.0,
        })?,
    };
    let t0 = Instant::now();
    let path = plan(start)?;
    let compute_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let report = report_of_path(map, map_name, planner, cut_width, start, &path, compute_ms);
    Ok((report, path))
}

/// The report of `path`, planned from `start` by the planner named
/// `planner` in `compute_ms`, scored on `map` ([`score_path`]).
fn report_of_path(
    map: &GridMap,
    map_name: &str,
    planner: &str,
    cut_width: f64,
    start: (f64, f64),
    path: &[(f64, f64)],
    compute_ms: f64,
) -> PlanReport {
    let m = score_path(map, path, start, cut_width);
    PlanReport {
        planner: planner.to_string(),
        map: map_name.to_string(),
        resolution_m: map.resolution(),
        cut_width_m: cut_width,
        free_cells: m.free_cells,
        reachable_cells: m.reachable_cells,
        covered_cells: m.covered_cells,
        coverage_pct: round_to(m.coverage_pct, 3),
        length_m: round_to(m.length_m, 3),
        turns: m.turns,
        turning_deg: round_to(m.turning_deg, 1),
        compute_ms: round_to(compute_ms, 3),
    }
}

/// The JSON object `tankerino plan --json` prints for an owner's garden:
/// the figures over all its zones (scored on their [`RASTER_M`] rasters),
/// and each zone's.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ZonedReport {
    /// The figures over all zones.
    #[serde(flatten)]
    pub plan: PlanReport,
    /// Each zone's, in the order they are mowed.
    pub zones: Vec<ZoneReport>,
}

/// One zone of a [`ZonedReport`], field for field as CONTRACT.md names
/// them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ZoneReport {
    /// The zone's name.
    pub name: String,
    /// See [`ZoneFigures::coverage_pct`].
    pub coverage_pct: f64,
    /// See [`ZoneFigures::edge_coverage_pct`].
    pub edge_coverage_pct: f64,
    /// See [`ZoneFigures::length_m`].
    pub length_m: f64,
}

/// Plans an owner's garden zone by zone ([`plan_zoned`]: the zones of
/// `order`, else all) for a mower of width `cut_width` from `start`, times
/// it and reports it as [`ZonedReport`]. Returns the report and the plan.
pub fn plan_zoned_report(
    garden: &tankerino_garden::Garden,
    map_name: &str,
    cut_width: f64,
    order: &[String],
    start: Option<(f64, f64)>,
) -> Result<(ZonedReport, ZonedPlan), ZonedError> {
    let t0 = Instant::now();
    let plan = plan_zoned(garden, order, cut_width, start)?;
    let compute_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let points = plan.points();
    let (turning_deg, turns) = turning(&points);
    let sum = |f: fn(&ZoneFigures) -> usize| plan.zones.iter().map(f).sum::<usize>();
    let (reachable, covered) = (sum(|z| z.reachable_cells), sum(|z| z.covered_cells));
    let report = ZonedReport {
        plan: PlanReport {
            planner: SwathPlanner::new().name().to_string(),
            map: map_name.to_string(),
            resolution_m: RASTER_M,
            cut_width_m: cut_width,
            free_cells: sum(|z| z.free_cells),
            reachable_cells: reachable,
            covered_cells: covered,
            coverage_pct: round_to(100.0 * covered as f64 / reachable.max(1) as f64, 3),
            length_m: round_to(path_length(&points), 3),
            turns,
            turning_deg: round_to(turning_deg, 1),
            compute_ms: round_to(compute_ms, 3),
        },
        zones: plan
            .zones
            .iter()
            .map(|z| ZoneReport {
                name: z.name.clone(),
                coverage_pct: z.coverage_pct,
                edge_coverage_pct: z.edge_coverage_pct,
                length_m: z.length_m,
            })
            .collect(),
    };
    Ok((report, plan))
}

/// Writes a zoned plan's path as CSV: the header `x,y,blade`, then one
/// point a line (blade 1 on the segment from it to the next where the
/// cutting disk turns), metres in the world frame to the micrometre.
pub fn write_blade_path_csv(path: &[PathPoint], mut w: impl Write) -> std::io::Result<()> {
    writeln!(w, "x,y,blade")?;
    for p in path {
        writeln!(w, "{:.6},{:.6},{}", p.x, p.y, u8::from(p.blade))?;
    }
    w.flush()
}

/// Writes `path` as CSV: the header `x,y`, then one point a line, metres in
/// the world frame to the micrometre.
pub fn write_path_csv(path: &[(f64, f64)], mut w: impl Write) -> std::io::Result<()> {
    writeln!(w, "x,y")?;
    for &(x, y) in path {
        writeln!(w, "{x:.6},{y:.6}")?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::GridPlanner;
    use tankerino_map::Cell;

    #[test]
    fn report_has_the_contract_fields() {
        let map = tankerino_map::builtin_garden();
        let (r, path) = plan_report(&map, "builtin", &GridPlanner::new(), 0.25, None).unwrap();
        assert_eq!(r.planner, "grid");
        assert_eq!(r.map, "builtin");
        assert_eq!((r.resolution_m, r.cut_width_m), (0.1, 0.25));
        assert_eq!(r.free_cells, map.free_cells());
        assert!(r.reachable_cells <= r.free_cells && r.covered_cells <= r.reachable_cells);
        assert!(r.coverage_pct >= 99.0, "{r:?}");
        assert!(r.length_m > 0.0 && r.turns > 0 && r.turning_deg > 0.0);
        assert!(!path.is_empty());
        let length: f64 = path
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum();
        assert!(
            (r.length_m - length).abs() <= 0.0005,
            "{} vs {length}",
            r.length_m
        );
        let pct = r.covered_cells as f64 / r.reachable_cells as f64 * 100.0;
        assert!((r.coverage_pct - pct).abs() <= 0.0005, "{r:?}");
        let json = serde_json::to_value(&r).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(std::string::String::as_str)
            .collect();
        let mut expect = vec![
            "planner",
            "map",
            "resolution_m",
            "cut_width_m",
            "free_cells",
            "reachable_cells",
            "covered_cells",
            "coverage_pct",
            "length_m",
            "turns",
            "turning_deg",
            "compute_ms",
        ];
        let mut got = keys.clone();
        got.sort_unstable();
        expect.sort_unstable();
        assert_eq!(got, expect);
    }

    /// The grid planner, 30 ms slower.
    struct Slow(GridPlanner);

    impl CoveragePlanner for Slow {
        fn name(&self) -> &'static str {
            "slow"
        }

        fn plan(
            &self,
            map: &GridMap,
            start: (f64, f64),
            cut_width: f64,
        ) -> Result<Vec<(f64, f64)>, PlanError> {
            std::thread::sleep(std::time::Duration::from_millis(30));
            self.0.plan(map, start, cut_width)
        }
    }

    #[test]
    fn compute_ms_is_the_time_of_the_plan_call_in_milliseconds() {
        let map = tankerino_map::builtin_garden();
        let (r, _) = plan_report(&map, "b", &Slow(GridPlanner::new()), 0.25, None).unwrap();
        assert_eq!(r.planner, "slow");
        assert!(r.compute_ms >= 30.0 && r.compute_ms.is_finite(), "{r:?}");
        assert_eq!(r.compute_ms, round_to(r.compute_ms, 3));
    }

    #[test]
    fn report_uses_the_given_start_and_passes_errors_on() {
        let map = tankerino_map::builtin_garden();
        let (_, path) =
            plan_report(&map, "b", &GridPlanner::new(), 0.25, Some((2.93, 0.71))).unwrap();
        assert_eq!(path[0], (2.93, 0.71));
        let blocked = GridMap::new(5, 5, 0.1, (0.0, 0.0), Cell::Occupied);
        assert!(matches!(
            plan_report(&blocked, "b", &GridPlanner::new(), 0.25, None),
            Err(PlanError::NoClearance { .. })
        ));
        assert!(matches!(
            plan_report(&map, "b", &GridPlanner::new(), f64::NAN, None),
            Err(PlanError::InvalidCutWidth(_))
        ));
    }

    #[test]
    fn csv_has_a_header_and_a_line_per_point() {
        let mut out = Vec::new();
        write_path_csv(&[(0.05, 1.0), (-2.5, 3.123_456_7)], &mut out).unwrap();
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "x,y\n0.050000,1.000000\n-2.500000,3.123457\n"
        );
        let mut out = Vec::new();
        write_path_csv(&[], &mut out).unwrap();
        assert_eq!(out, b"x,y\n");
    }
}
