//! The planner benchmark (not a test: it measures, it does not judge).
//!
//! ```text
//! planner_bench table  --maps DIR... [--out DIR] [--cut M] [--repeat N]
//! planner_bench scale  --out DIR [--planner NAME] [--polygons]
//! planner_bench repair --map YAML [--runs N]
//! ```
//!
//! - `table`: every planner on every map (`*.yaml`) under the given
//!   folders, at the resolution the YAML gives; one row per map and
//!   planner: free and reachable cells, coverage, length, turns, turning,
//!   compute time (the least of `--repeat` runs, default 1) and clearance
//!   violations, as a Markdown table. With
//!   `--out`, every path goes there as `MAP_PLANNER.csv`, and for every map
//!   with a vector garden (`MAP.json`) beside it, the `swath` plan of the
//!   polygons as `MAP_swath-polygons.csv` and the `grid` and `estar` plans
//!   of its conservative raster at a fifth of the cut with laps round the
//!   curved edges
//!   (`MAP_grid-polygons.csv`, `MAP_estar-polygons.csv`), each with its compute time
//!   beside it (`.ms`): what `bench/planners_side_by_side.py` scores
//!   against the CaSSAndRA planner.
//! - `scale`: the 300 m x 200 m lawn with 60 trees at 10 cm (6 million
//!   cells), written to `DIR/scale_300x200.json` for the peer; one planner
//!   plans it (the raster, or with `--polygons` the polygons), and the line
//!   gives its time and the process's peak memory.
//! - `repair`: on a map, each planner's online session drives 40 % of its
//!   plan, then a bush 0.6 m wide appears 1.5 m ahead on its path; the line
//!   gives the time of the repair (the median of `--runs`, default 7), and
//!   checks that the repaired path keeps clearance on the new map and what
//!   it leaves unmowed.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use tankerino_coverage::garden::Garden;
use tankerino_coverage::metrics::{clearance_violations, reachable_mask, score_path, swept_mask};
use tankerino_coverage::report::{plan_garden_report, plan_report, write_path_csv, PlanReport};
use tankerino_coverage::{default_start, CoveragePlanner, PlanError, SwathPlanner};
use tankerino_coverage::{planner_by_name, PLANNER_NAMES};
use tankerino_map::{load_map, Cell, GridMap, LoadLimits};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cmd) = args.first() else {
        bail!("usage: planner_bench table|scale|repair ... (see the source)");
    };
    let opt = |name: &str| -> Option<String> {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let cut: f64 = opt("--cut").map_or(Ok(0.25), |c| c.parse())?;
    match cmd.as_str() {
        "table" => {
            let mut dirs = Vec::new();
            let mut i = 1;
            while i < args.len() {
                if args[i] == "--maps" {
                    i += 1;
                    while i < args.len() && !args[i].starts_with("--") {
                        dirs.push(PathBuf::from(&args[i]));
                        i += 1;
                    }
                } else {
                    i += 1;
                }
            }
            let repeat = opt("--repeat").map_or(Ok(1), |r| r.parse())?;
            table(&dirs, opt("--out").map(PathBuf::from), cut, repeat)
        }
        "scale" => scale(
            &PathBuf::from(opt("--out").context("--out DIR")?),
            &opt("--planner").unwrap_or_else(|| "swath".into()),
            args.iter().any(|a| a == "--polygons"),
            cut,
        ),
        "repair" => repair(
            &PathBuf::from(opt("--map").context("--map YAML")?),
            opt("--runs").map_or(Ok(7), |r| r.parse())?,
            cut,
        ),
        other => bail!("unknown command `{other}`"),
    }
}

/// Every `*.yaml` under `dir`, sorted.
fn yamls(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| dir.display().to_string())? {
        let p = e?.path();
        if p.is_dir() {
            out.extend(yamls(&p)?);
        } else if p.extension().is_some_and(|x| x == "yaml") {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Runs `plan` `repeat` times (at least once; the plans are the same) and
/// keeps the run with the least compute time: on a shared machine the
/// least time is the one least disturbed.
fn least_time(
    repeat: usize,
    mut plan: impl FnMut() -> Result<(PlanReport, Vec<(f64, f64)>), PlanError>,
) -> Result<(PlanReport, Vec<(f64, f64)>), PlanError> {
    let mut best = plan()?;
    for _ in 1..repeat {
        let next = plan()?;
        if next.0.compute_ms < best.0.compute_ms {
            best = next;
        }
    }
    Ok(best)
}

/// One row of the table, `res` in its resolution column.
fn print_row(name: &str, res: &str, r: &PlanReport, violations: usize) {
    println!(
        "| {name} | {res} | {} | {} | {} | {:.2} | {:.1} | {} | {:.0} | {:.0} | {violations} |",
        r.planner,
        r.free_cells,
        r.reachable_cells,
        r.coverage_pct,
        r.length_m,
        r.turns,
        r.turning_deg,
        r.compute_ms
    );
}

/// Writes `path` and its compute time as `STEM.csv` and `STEM.ms` in `out`.
fn write_plan(out: &Path, stem: &str, path: &[(f64, f64)], ms: f64) -> anyhow::Result<()> {
    let f = std::fs::File::create(out.join(format!("{stem}.csv")))?;
    write_path_csv(path, std::io::BufWriter::new(f))?;
    std::fs::write(out.join(format!("{stem}.ms")), format!("{ms:.1}\n"))?;
    Ok(())
}

fn table(dirs: &[PathBuf], out: Option<PathBuf>, cut: f64, repeat: usize) -> anyhow::Result<()> {
    if let Some(o) = &out {
        std::fs::create_dir_all(o)?;
    }
    println!("| map | res m | planner | free | reachable | coverage % | length m | turns | turning deg | compute ms | violations |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for dir in dirs {
        for yaml in yamls(dir)? {
            let map = load_map(&yaml, 0.1, &LoadLimits::default())?;
            let name = yaml.file_stem().and_then(|s| s.to_str()).unwrap_or("map");
            for planner in PLANNER_NAMES.iter().filter_map(|n| planner_by_name(n)) {
                let (r, path) = least_time(repeat, || {
                    plan_report(&map, name, planner.as_ref(), cut, None)
                })?;
                let res = r.resolution_m.to_string();
                print_row(name, &res, &r, clearance_violations(&map, &path, cut));
                if let Some(o) = &out {
                    write_plan(o, &format!("{name}_{}", r.planner), &path, r.compute_ms)?;
                }
            }
            // The vector garden beside the raster: swath plans it exactly,
            // scored on the raster; the grid planners plan its finer
            // conservative raster, with laps round the curved edges.
            let json = yaml.with_extension("json");
            if let (Some(o), true) = (&out, json.exists()) {
                let garden = Garden::from_json(&std::fs::read_to_string(&json)?)?;
                let start = garden.start.unwrap_or(map.origin());
                let res = Garden::grid_planner_resolution(map.resolution(), cut);
                let fine = garden.rasterize(res, 50_000_000)?;
                let fine_label = format!("polygons, {res}");
                let plans: [(Box<dyn CoveragePlanner>, &GridMap, &str); 3] = [
                    (Box::new(SwathPlanner::new()), &map, "polygons"),
                    (planner_by_name("grid").context("grid")?, &fine, &fine_label),
                    (
                        planner_by_name("estar").context("estar")?,
                        &fine,
                        &fine_label,
                    ),
                ];
                for (planner, on, label) in plans {
                    let (r, path) = least_time(repeat, || {
                        plan_garden_report(&garden, on, name, planner.as_ref(), cut, Some(start))
                    })?;
                    print_row(name, label, &r, clearance_violations(on, &path, cut));
                    let stem = format!("{name}_{}-polygons", r.planner);
                    write_plan(o, &stem, &path, r.compute_ms)?;
                }
            }
        }
    }
    Ok(())
}

/// The 300 m x 200 m lawn with 60 round trees (24-gons, 0.3 to 1.0 m in
/// radius), placed by a fixed xorshift sequence so that every run and the
/// peer plan the same garden.
fn scale_garden() -> Garden {
    let mut seed = 0x1234_5678_9abc_def0u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut obstacles = Vec::new();
    for _ in 0..60 {
        let (cx, cy, r) = (
            5.0 + next() * 290.0,
            5.0 + next() * 190.0,
            0.3 + next() * 0.7,
        );
        obstacles.push(
            (0..24)
                .map(|k| {
                    let a = f64::from(k) * std::f64::consts::PI / 12.0;
                    (cx + r * a.cos(), cy + r * a.sin())
                })
                .collect(),
        );
    }
    Garden {
        name: "scale_300x200".into(),
        perimeter: vec![(0.0, 0.0), (300.0, 0.0), (300.0, 200.0), (0.0, 200.0)],
        obstacles,
        start: Some((0.3, 0.3)),
    }
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn scale(out: &Path, planner: &str, polygons: bool, cut: f64) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)?;
    let garden = scale_garden();
    let json = serde_json::json!({
        "name": garden.name, "width_m": 300, "height_m": 200, "resolution_m": 0.1,
        "perimeter": garden.perimeter, "obstacles": garden.obstacles, "start": garden.start,
    });
    std::fs::write(out.join("scale_300x200.json"), json.to_string())?;
    let start = garden.start.unwrap_or((0.3, 0.3));
    let (ms, path, map) = if polygons {
        if planner != "swath" {
            bail!("--polygons plans with swath only");
        }
        let t = Instant::now();
        let path = SwathPlanner::new().plan_garden(&garden, start, cut)?;
        let ms = t.elapsed().as_secs_f64() * 1000.0;
        // Scored on the 10 cm raster, as the raster plans are (not timed).
        (ms, path, Some(garden.rasterize(0.1, 40_000_000)?))
    } else {
        let map = garden.rasterize(0.1, 40_000_000)?;
        let p = planner_by_name(planner).context("unknown planner")?;
        let start = default_start(&map, cut).context("no start")?;
        let t = Instant::now();
        let path = p.plan(&map, start, cut)?;
        (t.elapsed().as_secs_f64() * 1000.0, path, Some(map))
    };
    let len: f64 = path
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum();
    let coverage = map.as_ref().map_or(f64::NAN, |m| {
        score_path(m, &path, path.first().copied().unwrap_or(start), cut).coverage_pct
    });
    let what = if polygons {
        "polygons"
    } else {
        "raster 3000x2000 cells"
    };
    println!(
        "scale {planner} ({what}): plan {ms:.0} ms, {len:.0} m, coverage {coverage:.2} %, peak memory {:.0} MB",
        peak_rss_mb()
    );
    let f = std::fs::File::create(out.join(format!(
        "scale_{planner}{}.csv",
        if polygons { "-polygons" } else { "" }
    )))?;
    write_path_csv(&path, std::io::BufWriter::new(f))?;
    Ok(())
}

/// The point `ahead` metres along `path` from its start.
fn along(path: &[(f64, f64)], ahead: f64) -> Option<(f64, f64)> {
    let mut left = ahead;
    for w in path.windows(2) {
        let l = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
        if l >= left && l > 0.0 {
            let t = left / l;
            return Some((
                w[0].0 + (w[1].0 - w[0].0) * t,
                w[0].1 + (w[1].1 - w[0].1) * t,
            ));
        }
        left -= l;
    }
    None
}

fn repair(yaml: &Path, runs: usize, cut: f64) -> anyhow::Result<()> {
    let map = load_map(yaml, 0.1, &LoadLimits::default())?;
    let start = default_start(&map, cut).context("no start")?;
    println!(
        "repair on {} ({} x {} cells), a 0.6 m bush 1.5 m ahead after 40 % of the plan:",
        yaml.display(),
        map.width(),
        map.height()
    );
    println!("| planner | repair ms (median of {runs}) | repaired path clear | unmowed reachable after % |");
    println!("|---|---|---|---|");
    for name in PLANNER_NAMES {
        let planner = planner_by_name(name).context("planner")?;
        let mut times = Vec::new();
        let mut report = String::new();
        for _ in 0..runs.max(1) {
            let mut session = planner.session(&map, start, cut)?;
            let plan = session.remaining().to_vec();
            let k = (plan.len() * 2 / 5).max(1);
            for w in plan[..=k.min(plan.len() - 1)].windows(2) {
                session.mowed(w[0], w[1]);
            }
            let pose = plan[k.min(plan.len() - 1)];
            let rest = &plan[k.min(plan.len() - 1)..];
            let bush = along(rest, 1.5).unwrap_or(pose);
            let mut new_map = map.clone();
            let half = 0.3;
            let (x0, y0) = new_map.world_to_cell(bush.0 - half, bush.1 - half);
            let (x1, y1) = new_map.world_to_cell(bush.0 + half, bush.1 + half);
            for y in y0.max(0)..=y1.min(new_map.height() as i64 - 1) {
                for x in x0.max(0)..=x1.min(new_map.width() as i64 - 1) {
                    new_map.set(x as usize, y as usize, Cell::Occupied);
                }
            }
            let t = Instant::now();
            let repaired = session.repair(&new_map, pose)?.to_vec();
            times.push(t.elapsed().as_secs_f64() * 1000.0);
            let clear = clearance_violations(&new_map, &repaired, cut) == 0;
            let left = unmowed(
                &new_map,
                pose,
                &plan[..=k.min(plan.len() - 1)],
                &repaired,
                cut,
            );
            if std::env::var("DUMP").is_ok() {
                let f = std::fs::File::create(format!("/tmp/rep_{name}.csv"))?;
                write_path_csv(&repaired, std::io::BufWriter::new(f))?;
                let f = std::fs::File::create(format!("/tmp/rep_{name}_done.csv"))?;
                write_path_csv(&plan[..=k.min(plan.len() - 1)], std::io::BufWriter::new(f))?;
                let f = std::fs::File::create(format!("/tmp/rep_{name}_old.csv"))?;
                write_path_csv(rest, std::io::BufWriter::new(f))?;
                eprintln!("{name}: bush at {bush:?}, pose {pose:?}");
            }
            report = format!("{} | {left:.2}", if clear { "yes" } else { "NO" });
        }
        times.sort_by(f64::total_cmp);
        println!("| {name} | {:.2} | {report} |", times[times.len() / 2]);
    }
    Ok(())
}

/// Of the cells reachable on `map` from `pose`, the percentage neither the
/// mowed part of the plan nor the repaired rest sweeps.
fn unmowed(
    map: &GridMap,
    pose: (f64, f64),
    done: &[(f64, f64)],
    rest: &[(f64, f64)],
    cut: f64,
) -> f64 {
    let reach = reachable_mask(map, pose, cut);
    let a = swept_mask(map, done, cut);
    let b = swept_mask(map, rest, cut);
    let total = reach.iter().filter(|&&r| r).count().max(1);
    let left = (0..reach.len())
        .filter(|&i| reach[i] && !a[i] && !b[i])
        .count();
    100.0 * left as f64 / total as f64
}
