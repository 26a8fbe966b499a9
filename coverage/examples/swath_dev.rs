//! Development helper: plans gardens (JSON polygons, or map YAML) with
//! `swath` and writes the paths.
use std::time::Instant;
use tankerino_coverage::garden::Garden;
use tankerino_coverage::report::write_path_csv;
use tankerino_coverage::CoveragePlanner;
use tankerino_coverage::SwathPlanner;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = std::path::PathBuf::from(&args[0]);
    let angle: Option<f64> = std::env::var("ANGLE").ok().and_then(|a| a.parse().ok());
    let mut planner = SwathPlanner::new().with_angle(angle);
    if let Some(m) = std::env::var("MARGIN").ok().and_then(|a| a.parse().ok()) {
        planner = planner.with_margin(m);
    }
    if let Some(c) = std::env::var("CURVE").ok().and_then(|a| a.parse().ok()) {
        planner = planner.with_curve_margin(c);
    }
    for f in &args[1..] {
        let name = std::path::Path::new(f)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .to_string();
        let t = Instant::now();
        let path = if f.ends_with(".json") {
            let g = Garden::from_json(&std::fs::read_to_string(f)?)?;
            planner.plan_garden(&g, g.start.unwrap_or((0.3, 0.3)), 0.25)?
        } else {
            let map = tankerino_map::load_map(
                std::path::Path::new(f),
                0.1,
                &tankerino_map::LoadLimits::default(),
            )?;
            let s = tankerino_coverage::default_start(&map, 0.25).unwrap();
            planner.plan(&map, s, 0.25)?
        };
        let ms = t.elapsed().as_secs_f64() * 1000.0;
        let (deg, turns) = tankerino_coverage::metrics::turning(&path);
        println!(
            "{name}: {} points, {:.1} m, {turns} turns, {deg:.0} deg, {ms:.0} ms",
            path.len(),
            tankerino_coverage::metrics::path_length(&path)
        );
        write_path_csv(
            &path,
            std::fs::File::create(out.join(format!("{name}.csv")))?,
        )?;
    }
    Ok(())
}
