//! End-to-end tests: the real `tankerino` binary, its real processes over
//! real iceoryx2, the serial gateway on a real pseudo-terminal.
//!
//! Every mission runs with its own iceoryx2 instance and data directory,
//! so the tests run in parallel, and each checks that it leaves nothing
//! behind: no process, no iceoryx2 file.

mod common;

use std::process::Command;

use common::{bin, ok, shared, Scratch};
use serde_json::Value;

#[test]
fn mission_on_a_shared_garden_completes_and_cleans_up() {
    let s = Scratch::new("m");
    let map = shared().join("maps/gardens/forest_rows_7x7.yaml");
    let out = s.sim(&[
        "--map",
        map.to_str().unwrap(),
        "--speed",
        "20",
        "--planner",
        "grid",
        "--max-sim-minutes",
        "60",
    ]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("dashboard: http://127.0.0.1:"), "{stdout}");
    assert!(stdout.contains("mission completed"), "{stdout}");
    let r = s.report();
    assert_eq!(r["completed"], true);
    let html =
        std::fs::read_to_string(s.dir.join("report.html")).expect("report.html beside report.json");
    assert!(
        html.contains("<html") && html.len() > 2000,
        "report.html too small"
    );
    let cov = &r["coverage"];
    let reachable = cov["reachable_cells"].as_u64().unwrap();
    let mowed = cov["mowed_cells"].as_u64().unwrap();
    // The garden is 7.5 m x 7.5 m with trees: thousands of reachable cells.
    assert!(reachable > 3000, "{r}");
    // Under the realistic noise calibrated on the thesis' measures, the
    // coverage depends on the localizer; here it must be real, not high.
    assert!(cov["coverage_pct"].as_f64().unwrap() > 10.0, "{r}");
    assert!(
        (cov["coverage_pct"].as_f64().unwrap() - 100.0 * mowed as f64 / reachable as f64).abs()
            < 1e-6
    );
    assert!(r["path"]["length_m"].as_f64().unwrap() > 50.0, "{r}");
    assert_eq!(r["link"]["executed_twice"], 0, "{r}");
    assert_eq!(r["link"]["lost"], 0, "{r}");
    assert!(r["link"]["commands"].as_u64().unwrap() > 100, "{r}");
    // The keep-alives the gateway sent, counted within what it sent.
    let alive = r["link"]["keep_alives"].as_u64().unwrap();
    assert!(
        alive > 10 && alive < r["link"]["sent"].as_u64().unwrap(),
        "{r}"
    );
    assert!(r["sim_time_s"].as_f64().unwrap() > 60.0, "{r}");
    s.assert_nothing_left();
}

/// Mows `tests/gardens/two_lawns.geojson` (two lawns, a bed, a tree, a
/// fence and a dock) under ideal noise with the exact odometry, `extra`
/// added, and checks what every such mission must hold: it completes,
/// nothing is cut or driven over the bed or off the lawns and the path,
/// no collision, nothing executed twice or lost, each zone cut to 99 %.
/// Returns the report.
fn mow_two_lawns(s: &Scratch, extra: &[&str]) -> Value {
    let garden = common::two_lawns();
    let mut args = common::ideal_on(&garden, &["--max-sim-minutes", "60"]);
    args.extend_from_slice(extra);
    ok(&s.sim(&args));
    let r = s.report();
    assert_eq!(r["completed"], true, "{r}");
    for field in ["no_go_violation_m", "outside_m", "blade_on_outside_zone_m"] {
        assert_eq!(r["safety"][field].as_f64(), Some(0.0), "{field}: {r}");
    }
    assert_eq!(r["safety"]["collisions"], 0, "{r}");
    let zones = r["zones"].as_array().expect("zones in the report");
    let names: Vec<&str> = zones.iter().map(|z| z["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["west", "east"], "{r}");
    for z in zones {
        assert!(z["coverage_pct"].as_f64().unwrap() >= 99.0, "{z}: {r}");
        assert!(z["length_m"].as_f64().unwrap() > 10.0, "{z}");
    }
    assert_eq!(r["link"]["executed_twice"], 0, "{r}");
    assert_eq!(r["link"]["lost"], 0, "{r}");
    r
}

/// An owner's garden: the mower cuts both lawns and their edges, the
/// blade switched by its own commands, off on the path; the report says
/// so from the simulator's ground truth.
#[test]
fn mission_on_an_owners_garden_cuts_inside_its_zones_only() {
    let s = Scratch::new("z");
    let r = mow_two_lawns(&s, &[]);
    for z in r["zones"].as_array().unwrap() {
        assert!(z["edge_coverage_pct"].as_f64().unwrap() >= 99.0, "{z}: {r}");
    }
    // The blade was switched by commands of its own, both ways.
    let log = std::fs::read_to_string(s.dir.join("state/commands.log")).unwrap();
    let blade = |v: &str| {
        log.lines()
            .filter(|l| l.starts_with("req ") && l.ends_with(&format!(" 7 {v}")))
            .count()
    };
    assert!(blade("1") >= 2 && blade("0") >= 2, "{log}");
    s.assert_nothing_left();
}

/// The planner and the localizer killed while the garden is mowed: the
/// mission goes on in the zone and at the waypoint it had reached, and
/// still cuts nothing outside the lawns.
#[test]
fn a_garden_mission_resumes_where_it_was_after_kills() {
    let s = Scratch::new("k");
    let r = mow_two_lawns(&s, &["--kill", "planner@8s,localizer@16s,planner@24s"]);
    assert_eq!(r["supervisor"]["kills_injected"], 3, "{r}");
    // The saved plan, its blade and zones with it, ran to its end.
    let plan: Value =
        serde_json::from_str(&std::fs::read_to_string(s.dir.join("state/plan.json")).unwrap())
            .unwrap();
    let waypoints = plan["waypoints"].as_array().unwrap().len();
    assert_eq!(plan["next"].as_u64(), Some(waypoints as u64), "{plan}");
    assert_eq!(plan["blade"].as_array().unwrap().len(), waypoints);
    assert_eq!(plan["zone"].as_array().unwrap().len(), waypoints);
    s.assert_nothing_left();
}

#[test]
fn bad_maps_are_refused_with_exit_code_2_and_nothing_written() {
    let s = Scratch::new("b");
    let bad = s.dir.join("bad.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
    let out = s.sim(&["--map", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("bad.png"), "{err}");
    assert!(!s.dir.join("mission.json").exists());
    // A broken garden, a zone it does not have, zones of a raster map:
    // one line each, naming what is wrong, nothing written.
    let broken = s.dir.join("broken.geojson");
    std::fs::write(
        &broken,
        r#"{"type": "FeatureCollection", "features": [{"type": "Feature",
            "properties": {"kind": "zone", "name": "bow"}, "geometry": {"type": "Polygon",
            "coordinates": [[[0, 0], [4, 4], [4, 0], [0, 4], [0, 0]]]}}]}"#,
    )
    .unwrap();
    let garden = shared().join("maps/zoned/allotment_14x10.geojson");
    let raster = shared().join("maps/gardens/forest_rows_7x7.yaml");
    for (args, says) in [
        (vec!["--map", broken.to_str().unwrap()], "zone `bow`"),
        (
            vec!["--map", garden.to_str().unwrap(), "--zones", "lawn,orchard"],
            "no zone `orchard`",
        ),
        (
            vec!["--map", raster.to_str().unwrap(), "--zones", "lawn"],
            "--zones needs a .geojson garden",
        ),
    ] {
        let out = s.sim(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!s.dir.join("mission.json").exists());
    }
    let out = Command::new(bin())
        .args(["plan", "--map", "/nonexistent/map.yaml", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
}

#[test]
fn plan_prints_the_contract_json_and_writes_the_path() {
    let s = Scratch::new("p");
    let csv = s.dir.join("p.csv");
    let map = shared().join("maps/gardens/backyard_20x12.yaml");
    let out = Command::new(bin())
        .args([
            "plan",
            "--map",
            map.to_str().unwrap(),
            "--json",
            "--path-out",
            csv.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    ok(&out);
    let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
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
    ] {
        assert!(j.get(key).is_some(), "missing {key}: {j}");
    }
    assert_eq!(j["cut_width_m"], 0.25);
    assert!(j["coverage_pct"].as_f64().unwrap() > 95.0, "{j}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y"));
    let points: Vec<(f64, f64)> = lines
        .map(|l| {
            let (x, y) = l.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect();
    assert!(points.len() > 50);
    let length: f64 = points
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum();
    assert!((length - j["length_m"].as_f64().unwrap()).abs() < 0.01 * length.max(1.0));
    let list = Command::new(bin())
        .args(["plan", "--list"])
        .output()
        .unwrap();
    ok(&list);
    assert!(String::from_utf8_lossy(&list.stdout).contains("grid"));
}

#[test]
fn plan_takes_a_polygon_garden_and_refuses_a_broken_one() {
    let s = Scratch::new("g");
    let garden = shared().join("maps/gardens/forest_rows_7x7.json");
    let out = Command::new(bin())
        .args(["plan", "--map", garden.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    ok(&out);
    let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(j["planner"], "swath", "{j}");
    assert_eq!(j["resolution_m"], 0.1, "{j}");
    // Planned on the polygons, scored on their 10 cm raster.
    assert!(j["coverage_pct"].as_f64().unwrap() > 99.0, "{j}");
    // The thesis planner plans the garden's 5 cm raster, with laps round
    // the trees: its path comes within 1.5 cm of the lap round the first
    // tree (0.33 m in radius at (0.79, 1.19)) all the way round.
    let csv = s.dir.join("grid.csv");
    let out = Command::new(bin())
        .args([
            "plan",
            "--map",
            garden.to_str().unwrap(),
            "--planner",
            "grid",
            "--json",
        ])
        .args(["--path-out", csv.to_str().unwrap()])
        .output()
        .unwrap();
    ok(&out);
    let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(j["planner"], "grid", "{j}");
    assert_eq!(j["resolution_m"], 0.05, "{j}");
    let path: Vec<(f64, f64)> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let mut f = l.split(',').map(|v| v.trim().parse::<f64>());
            Some((f.next()?.ok()?, f.next()?.ok()?))
        })
        .collect();
    // The lap keeps half the cut and the 2 cm curve margin from the tree's
    // 24-gon: 0.475 m from its centre. Without the lap the path passes up
    // to 7 cm from that ring.
    let tree = (0.7905, 1.1943);
    for k in 0..12 {
        let a = f64::from(k) * std::f64::consts::TAU / 12.0;
        let p = (tree.0 + 0.475 * a.cos(), tree.1 + 0.475 * a.sin());
        let near = path
            .windows(2)
            .map(|w| tankerino_coverage::field::point_segment(p, w[0], w[1]).0)
            .fold(f64::INFINITY, f64::min);
        assert!(near < 0.015, "{k}: the path passes {near} m from the lap");
    }
    let bad = s.dir.join("bad.json");
    std::fs::write(&bad, br#"{"perimeter": [[0, 0], [1, 0]]}"#).unwrap();
    let out = Command::new(bin())
        .args(["plan", "--map", bad.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("fewer than 3 vertices"), "{err}");
}

#[test]
fn plan_takes_an_owners_garden_zone_by_zone_and_refuses_a_broken_one() {
    let s = Scratch::new("z");
    let garden = shared().join("maps/zoned/front_back_16x20.geojson");
    let csv = s.dir.join("path.csv");
    let out = Command::new(bin())
        .args(["plan", "--map", garden.to_str().unwrap(), "--json"])
        .args(["--zones", "back,front", "--path-out", csv.to_str().unwrap()])
        .output()
        .unwrap();
    ok(&out);
    let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for field in [
        "planner",
        "coverage_pct",
        "length_m",
        "turns",
        "turning_deg",
        "compute_ms",
    ] {
        assert!(!j[field].is_null(), "{field} missing: {j}");
    }
    let zones = j["zones"].as_array().expect("a zones list");
    let names: Vec<&str> = zones.iter().map(|z| z["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["back", "front"], "in the owner's order");
    for z in zones {
        assert!(z["coverage_pct"].as_f64().unwrap() >= 99.0, "{z}");
        assert!(z["edge_coverage_pct"].as_f64().unwrap() > 0.0, "{z}");
        assert!(z["length_m"].as_f64().unwrap() > 0.0, "{z}");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,blade"));
    let blades: Vec<&str> = lines.map(|l| l.rsplit(',').next().unwrap()).collect();
    assert!(
        blades.contains(&"0") && blades.contains(&"1"),
        "transits and cuts"
    );

    // A zone that no passage joins: one error naming it, exit 2, nothing written.
    let bad = s.dir.join("islands.geojson");
    let square = |x0: f64, y0: f64| {
        serde_json::json!({"type": "Polygon", "coordinates":
            [[[x0, y0], [x0 + 4.0, y0], [x0 + 4.0, y0 + 4.0], [x0, y0 + 4.0], [x0, y0]]]})
    };
    let zone = |name: &str, x0: f64| {
        serde_json::json!({"type": "Feature", "properties": {"kind": "zone", "name": name},
                           "geometry": square(x0, 0.0)})
    };
    let text = serde_json::json!({"type": "FeatureCollection",
                                  "features": [zone("east", 0.0), zone("west", 10.0)]});
    std::fs::write(&bad, text.to_string()).unwrap();
    let bad_csv = s.dir.join("bad.csv");
    let out = Command::new(bin())
        .args(["plan", "--map", bad.to_str().unwrap(), "--json"])
        .args(["--path-out", bad_csv.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("zone `west` cannot be reached"), "{err}");
    assert!(!bad_csv.exists());
    // A zone the garden does not have.
    let out = Command::new(bin())
        .args(["plan", "--map", garden.to_str().unwrap(), "--zones", "side"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no zone `side`"));
}
