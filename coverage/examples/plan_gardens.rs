//! Plans every map given on the command line (ROS YAML, or PNG at 0.1 m)
//! at a cut width (default 0.25 m), prints one report line per map and
//! planner (the `tankerino plan --json` object plus clearance violations),
//! and with `--out DIR` writes each path there as CSV.
//!
//! ```text
//! cargo run --release -p tankerino-coverage --example plan_gardens -- \
//!     [--cut 0.25] [--out DIR] [--row-weight W] [--no-clean-up] MAP...
//! ```
//!
//! Without `--row-weight` or `--no-clean-up` every registered planner
//! runs; with them, the `grid` planner with those settings.

use std::path::{Path, PathBuf};

use tankerino_coverage::metrics::clearance_violations;
use tankerino_coverage::report::{plan_report, write_path_csv};
use tankerino_coverage::GridPlanner;
use tankerino_coverage::{planner_by_name, CoveragePlanner, PLANNER_NAMES};
use tankerino_map::{load_map, LoadLimits};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut cut, mut out, mut maps) = (0.25, None::<PathBuf>, Vec::new());
    let (mut row_weight, mut clean_up) = (None::<f64>, true);
    let value = |args: &mut dyn Iterator<Item = String>, flag: &str| {
        args.next()
            .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))
    };
    while let Some(a) = args.next() {
        match a.as_str() {
            "--cut" => cut = value(&mut args, "--cut")?.parse()?,
            "--out" => out = Some(value(&mut args, "--out")?.into()),
            "--row-weight" => row_weight = Some(value(&mut args, "--row-weight")?.parse()?),
            "--no-clean-up" => clean_up = false,
            _ => maps.push(PathBuf::from(a)),
        }
    }
    let planners: Vec<Box<dyn CoveragePlanner>> = if row_weight.is_some() || !clean_up {
        let mut g = GridPlanner::new().with_clean_up(clean_up);
        if let Some(w) = row_weight {
            g = g.with_row_weight(w);
        }
        vec![Box::new(g)]
    } else {
        PLANNER_NAMES
            .iter()
            .filter_map(|n| planner_by_name(n))
            .collect()
    };
    for path in &maps {
        let map = load_map(path, 0.1, &LoadLimits::default())?;
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("map");
        for planner in &planners {
            let (report, pts) = plan_report(&map, name, planner.as_ref(), cut, None)?;
            let violations = clearance_violations(&map, &pts, cut);
            println!(
                "{} violations={violations} points={}",
                serde_json::to_string(&report)?,
                pts.len()
            );
            if let Some(dir) = &out {
                let file = Path::new(dir).join(format!("{name}_{}.csv", planner.name()));
                write_path_csv(&pts, std::io::BufWriter::new(std::fs::File::create(file)?))?;
            }
        }
    }
    Ok(())
}
