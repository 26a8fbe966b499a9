//! `tankerino plan`: offline coverage planning on a known map.

use std::process::ExitCode;

use anyhow::Context;
use tankerino_config::CUT_WIDTH_M;
use tankerino_coverage::garden::Garden;
use tankerino_coverage::report::{
    plan_garden_report, plan_report, plan_zoned_report, write_blade_path_csv, write_path_csv,
};
use tankerino_coverage::zoned::ZonedError;
use tankerino_coverage::{planner_by_name, DEFAULT_PLANNER, PLANNER_NAMES};
use tankerino_map::GridMap;
use tankerino_map::{load_map, LoadLimits};

use crate::cli::PlanArgs;
use crate::UsageError;

fn parse_start(s: &str) -> Result<(f64, f64), UsageError> {
    let bad = || UsageError(format!("--start `{s}`: expected X,Y in metres"));
    let (x, y) = s.split_once(',').ok_or_else(bad)?;
    let x: f64 = x.trim().parse().map_err(|_| bad())?;
    let y: f64 = y.trim().parse().map_err(|_| bad())?;
    if !(x.is_finite() && y.is_finite()) {
        return Err(bad());
    }
    Ok((x, y))
}

/// Reads `path`, refusing a file of more than `limit` bytes (a `what`)
/// before reading it.
fn read_within(path: &std::path::Path, limit: u64, what: &str) -> anyhow::Result<Vec<u8>> {
    let size = std::fs::metadata(path).context("cannot read it")?.len();
    if size > limit {
        anyhow::bail!("{size} bytes, more than the {limit} a {what} may have");
    }
    std::fs::read(path).context("cannot read it")
}

/// Reads a polygon garden (`shared/maps/gardens/*.json`) and its raster at
/// `resolution` metres per cell, within the limits maps are loaded with.
fn load_garden(path: &std::path::Path, resolution: f64) -> anyhow::Result<(Garden, GridMap)> {
    let limits = LoadLimits::default();
    let bytes = read_within(path, limits.max_file_bytes, "map")?;
    let text = String::from_utf8(bytes).context("cannot read it")?;
    let garden = Garden::from_json(&text)?;
    let map = garden.rasterize(resolution, limits.max_cells as usize)?;
    Ok((garden, map))
}

/// Plans an owner's garden zone by zone
/// ([`tankerino_coverage::report::plan_zoned_report`]).
fn plan_owner_garden(
    args: &PlanArgs,
    path: &std::path::Path,
    shown: &str,
    cut: f64,
    start: Option<(f64, f64)>,
) -> anyhow::Result<ExitCode> {
    let (_, garden) = tankerino_config::read_garden_file(path)
        .map_err(|e| UsageError(format!("{shown}: {e}")))?;
    let (report, plan) =
        plan_zoned_report(&garden, shown, cut, &args.zones, start).map_err(|e| match e {
            ZonedError::UnknownZone(_) => anyhow::Error::from(UsageError(format!("--zones: {e}"))),
            other => UsageError(format!("cannot plan: {other}")).into(),
        })?;
    if let Some(out) = &args.path_out {
        let mut buf = Vec::new();
        write_blade_path_csv(&plan.path, &mut buf).context("formatting the path")?;
        std::fs::write(out, buf).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).context("formatting the report")?
        );
    } else {
        let r = &report.plan;
        println!(
            "{} on {} zones: coverage {:.2}%, length {:.1} m, {} turns, {:.1} ms",
            r.planner,
            report.zones.len(),
            r.coverage_pct,
            r.length_m,
            r.turns,
            r.compute_ms
        );
        for z in &report.zones {
            println!(
                "  {}: coverage {:.2}%, edge strip {:.2}%, {:.1} m",
                z.name, z.coverage_pct, z.edge_coverage_pct, z.length_m
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs the command.
pub fn run(args: PlanArgs) -> anyhow::Result<ExitCode> {
    if args.list {
        for name in PLANNER_NAMES {
            let default = if *name == DEFAULT_PLANNER {
                " (default)"
            } else {
                ""
            };
            println!("{name}{default}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let map_path = args
        .map
        .clone()
        .ok_or_else(|| UsageError("--map is required".into()))?;
    let name = args.planner.as_deref().unwrap_or(DEFAULT_PLANNER);
    let planner = planner_by_name(name).ok_or_else(|| {
        UsageError(format!(
            "unknown planner `{name}`; one of: {}",
            PLANNER_NAMES.join(", ")
        ))
    })?;
    let cut = args.cut_width.unwrap_or(CUT_WIDTH_M);
    if !(cut.is_finite() && cut > 0.0 && cut < 10.0) {
        return Err(UsageError(format!(
            "--cut-width {cut}: must be between 0 and 10 metres"
        ))
        .into());
    }
    if !(args.resolution.is_finite() && args.resolution > 0.0) {
        return Err(UsageError(format!(
            "--resolution {}: must be positive",
            args.resolution
        ))
        .into());
    }
    let start = args.start.as_deref().map(parse_start).transpose()?;
    let shown = map_path.display().to_string();
    if map_path.extension().is_some_and(|e| e == "geojson") {
        if args.planner.as_deref().is_some_and(|p| p != "swath") {
            return Err(UsageError(format!(
                "a .geojson garden is planned by swath, zone by zone, not by `{name}`"
            ))
            .into());
        }
        return plan_owner_garden(&args, &map_path, &shown, cut, start);
    }
    if !args.zones.is_empty() {
        return Err(UsageError("--zones needs a .geojson garden".into()).into());
    }
    let planned = if map_path.extension().is_some_and(|e| e == "json") {
        // swath plans the polygons exactly and is scored on the raster; the
        // grid planners plan (with laps round the curved edges) and are
        // scored on a finer conservative raster.
        let resolution = if planner.name() == "swath" {
            args.resolution
        } else {
            Garden::grid_planner_resolution(args.resolution, cut)
        };
        let (garden, map) =
            load_garden(&map_path, resolution).map_err(|e| UsageError(format!("{shown}: {e}")))?;
        plan_garden_report(&garden, &map, &shown, planner.as_ref(), cut, start)
    } else {
        let map = load_map(&map_path, args.resolution, &LoadLimits::default())
            .map_err(|e| UsageError(format!("{shown}: {e}")))?;
        plan_report(&map, &shown, planner.as_ref(), cut, start)
    };
    let (report, path) = planned.map_err(|e| UsageError(format!("cannot plan: {e}")))?;
    if let Some(out) = &args.path_out {
        let mut buf = Vec::new();
        write_path_csv(&path, &mut buf).context("formatting the path")?;
        std::fs::write(out, buf).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).context("formatting the report")?
        );
    } else {
        println!(
            "{}: coverage {:.2}% ({} of {} reachable cells), length {:.1} m, {} turns, {:.0} deg turning, {:.1} ms",
            report.planner,
            report.coverage_pct,
            report.covered_cells,
            report.reachable_cells,
            report.length_m,
            report.turns,
            report.turning_deg,
            report.compute_ms
        );
    }
    Ok(if path.is_empty() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
