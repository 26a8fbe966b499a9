//! The localization benchmark's in-process part: whole missions without
//! processes or pacing (see `harness.rs`), for every garden and seed
//! given, with the localizer's update time measured on this machine.
//!
//! ```text
//! cargo run --release --example localization-bench -- \
//!     [--localizer mcl|odometry] [--seeds 1,2,3] [--minutes 120] [--noise realistic|ideal] \
//!     [--json] [--guard|--no-guard] [--gnss] [--camera] [--kidnap AT_S,LIFT_S,X,Y,THETA] MAP...
//! ```
//!
//! Prints one line per run (or one JSON object per line with `--json`).
//! `--guard` has the mission check its moves with the safety rule on a
//! raster map too, as `tankerino sim --safety-guard` does (on an owner's
//! garden it always runs, as in the planner service; `--no-guard` turns
//! it off there, to measure what it does); `--gnss` fits the simulated RTK
//! receiver, its fixes weighed in by the localizer; `--camera` (on an
//! owner's garden, a `.geojson` MAP) fits the simulated camera, the lawn
//! edges its detector finds weighed against the zones' outlines;
//! `--kidnap` lifts the mower at AT_S, carries it for LIFT_S seconds and
//! sets it down at X, Y, THETA (the text line then says when the mission
//! mowed on and how far off its pose was then).
//! The full benchmark of the real processes is `bench/localization/run.sh`.

#[path = "harness.rs"]
mod harness;

use std::path::Path;
use std::process::ExitCode;

use tankerino_map::{load_map, LoadLimits};
use tankerino_simulator::noise::NoiseModel;

/// Each zone's coverage as a JSON object, `{"name":percent,...}`.
fn zones_json(zones: &[(String, f64)]) -> String {
    let body: Vec<String> = zones
        .iter()
        .map(|(name, pct)| format!("{}:{pct:.2}", serde_json::Value::String(name.clone())))
        .collect();
    format!("{{{}}}", body.join(","))
}

/// On a garden, the no-go and off-limits metres and each zone's coverage
/// for the text line; nothing on a raster garden.
fn garden_text(o: &harness::Outcome) -> String {
    if o.zones.is_empty() {
        return String::new();
    }
    let zones: Vec<String> = o
        .zones
        .iter()
        .map(|(name, pct)| format!("{name} {pct:.1}%"))
        .collect();
    format!(
        " no-go {:.2} m, off limits {:.2} m, zones {},{}",
        o.no_go_m,
        o.off_limits_m,
        zones.join(" / "),
        match (o.found_after_s, o.found_error_m) {
            (Some(t), Some(e)) => format!(
                " found {t:.1} s after the set-down {e:.3} m off, blind mowing {:.2} m,",
                o.blind_mowing_m
            ),
            _ => String::new(),
        }
    )
}

fn main() -> ExitCode {
    let mut localizer = "mcl".to_string();
    let mut seeds = vec![1u64];
    let mut minutes = 120.0;
    let mut noise = NoiseModel::REALISTIC;
    let mut json = false;
    let mut guard: Option<bool> = None;
    let mut gnss = false;
    let mut camera = false;
    let mut kidnap = None;
    let mut maps = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| {
            args.next().unwrap_or_else(|| {
                eprintln!("{name} needs a value");
                std::process::exit(2)
            })
        };
        match a.as_str() {
            "--localizer" => localizer = value("--localizer"),
            "--seeds" => {
                let v = value("--seeds");
                seeds = match v.split(',').map(|s| s.trim().parse()).collect() {
                    Ok(s) => s,
                    Err(_) => {
                        eprintln!("--seeds: `{v}` is not a list of numbers");
                        return ExitCode::from(2);
                    }
                }
            }
            "--minutes" => {
                let v = value("--minutes");
                minutes = match v.parse() {
                    Ok(m) => m,
                    Err(_) => {
                        eprintln!("--minutes: `{v}` is not a number");
                        return ExitCode::from(2);
                    }
                }
            }
            "--noise" => {
                noise = match value("--noise").as_str() {
                    "ideal" => NoiseModel::IDEAL,
                    "realistic" => NoiseModel::REALISTIC,
                    other => {
                        eprintln!("--noise: `{other}` is not ideal or realistic");
                        return ExitCode::from(2);
                    }
                }
            }
            "--json" => json = true,
            "--guard" => guard = Some(true),
            "--no-guard" => guard = Some(false),
            "--gnss" => gnss = true,
            "--camera" => camera = true,
            "--kidnap" => {
                let v = value("--kidnap");
                let parts: Vec<f64> = v.split(',').filter_map(|s| s.trim().parse().ok()).collect();
                let [at_s, lift_s, x, y, th] = parts[..] else {
                    eprintln!("--kidnap: `{v}` is not AT_S,LIFT_S,X,Y,THETA");
                    return ExitCode::from(2);
                };
                kidnap = Some(harness::Kidnap {
                    at_s,
                    lift_s,
                    pose: (x, y, th),
                });
            }
            _ => maps.push(a),
        }
    }
    if maps.is_empty() {
        eprintln!("usage: localization-bench [--localizer NAME] [--seeds 1,2,3] [--minutes M] [--noise ideal|realistic] [--json] [--guard|--no-guard] [--gnss] [--camera] [--kidnap AT_S,LIFT_S,X,Y,THETA] MAP...");
        return ExitCode::from(2);
    }
    for path in &maps {
        // An owner's garden (GeoJSON) or a raster garden.
        let loaded = if tankerino_config::is_garden_file(Path::new(path)) {
            tankerino_config::read_garden(Path::new(path))
                .map(|g| (g.world_map(), Some(std::sync::Arc::new(g))))
                .map_err(|e| e.to_string())
        } else {
            load_map(Path::new(path), 0.1, &LoadLimits::default())
                .map(|m| (m, None))
                .map_err(|e| e.to_string())
        };
        let (map, garden) = match loaded {
            Ok(v) => v,
            Err(e) => {
                eprintln!("{path}: {e}");
                return ExitCode::from(2);
            }
        };
        for &seed in &seeds {
            let setup = harness::Setup {
                map: map.clone(),
                garden: garden.clone(),
                noise,
                seed,
                localizer: localizer.clone(),
                planner: tankerino_coverage::DEFAULT_PLANNER.into(),
                max_sim_s: minutes * 60.0,
                cut_width: tankerino_config::CUT_WIDTH_M,
                guard: guard.unwrap_or(garden.is_some()),
                gnss,
                camera,
                kidnap,
            };
            let wall = std::time::Instant::now();
            let o = harness::run(&setup);
            let name = Path::new(path)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let opt = |v: Option<f64>| v.map_or("null".to_string(), |s| format!("{:.1}", s / 60.0));
            if json {
                println!(
                    "{{\"map\":\"{name}\",\"localizer\":\"{localizer}\",\"seed\":{seed},\"completed\":{},\"sim_min\":{:.1},\"coverage_pct\":{:.1},\"collisions\":{},\"outside_area_cells\":{},\"first_collision_min\":{},\"first_outside_min\":{},\"first_error_over_25cm_min\":{},\"rms_error_m\":{:.3},\"max_error_m\":{:.3},\"max_heading_deg\":{:.1},\"inside_2sigma_pct\":{:.1},\"no_go_m\":{:.2},\"off_limits_m\":{:.2},\"zones\":{},\"gnss\":{gnss},\"camera\":{camera},\"camera_frames\":{},\"gnss_fixes\":{},\"gnss_refused\":{},\"update_p50_us\":{},\"update_p99_us\":{},\"update_max_us\":{},\"update_cpu_p99_us\":{},\"explored_pct\":{:.1},\"wall_s\":{:.1}}}",
                    o.completed,
                    o.sim_s / 60.0,
                    o.coverage_pct,
                    o.collisions,
                    o.outside_cells,
                    opt(o.first_collision_s),
                    opt(o.first_outside_s),
                    opt(o.first_error_over_s),
                    o.rms_m,
                    o.max_m,
                    o.max_heading_rad.to_degrees(),
                    o.inside_2sigma_pct,
                    o.no_go_m,
                    o.off_limits_m,
                    zones_json(&o.zones),
                    o.gnss_fixes,
                    o.gnss_refused,
                    o.camera_frames,
                    o.update.p50_us,
                    o.update.p99_us,
                    o.update.max_us,
                    o.update_cpu.p99_us,
                    o.explored_pct,
                    wall.elapsed().as_secs_f64(),
                );
            } else {
                println!(
                    "{name:24} {localizer:8}{} seed {seed}: {} {:.1} min, coverage {:.1}%, collisions {} (first {} min), outside {} (first {} min), error over 0.25 m first at {} min, rms {:.3} m, max {:.3} m, heading max {:.1} deg, inside 2 sigma {:.1}%,{} update p50 {} us p99 {} us max {} us (cpu p99 {} us), false obstacles {}, {:.1} s",
                    match (gnss, camera) {
                        (true, true) => " +gnss+cam",
                        (true, false) => " +gnss",
                        (false, true) => " +camera",
                        (false, false) => "",
                    },
                    if o.completed { "done" } else { "open" },
                    o.sim_s / 60.0,
                    o.coverage_pct,
                    o.collisions,
                    opt(o.first_collision_s),
                    o.outside_cells,
                    opt(o.first_outside_s),
                    opt(o.first_error_over_s),
                    o.rms_m,
                    o.max_m,
                    o.max_heading_rad.to_degrees(),
                    o.inside_2sigma_pct,
                    garden_text(&o),
                    o.update.p50_us,
                    o.update.p99_us,
                    o.update.max_us,
                    o.update_cpu.p99_us,
                    o.false_occupied,
                    wall.elapsed().as_secs_f64(),
                );
            }
        }
    }
    ExitCode::SUCCESS
}
