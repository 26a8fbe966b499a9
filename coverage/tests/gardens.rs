//! The grid planner on every garden in `shared/maps/gardens` at a 0.25 m
//! cut: at least 99 % of the reachable cells covered, no segment through a
//! cell that fails clearance, and the moves drive the path exactly.

use std::path::{Path, PathBuf};

use tankerino_coverage::metrics::{clearance_violations, score_path};
use tankerino_coverage::moves::{path_to_moves, Move, Pose, MAX_STEP_M};
use tankerino_coverage::CoveragePlanner;
use tankerino_coverage::{default_start, GridPlanner};
use tankerino_map::{load_map, LoadLimits};

const CUT: f64 = 0.25;

fn gardens() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps/gardens");
    let mut maps: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    maps.sort();
    maps
}

#[test]
fn grid_covers_every_garden_without_violations() {
    let maps = gardens();
    assert!(maps.len() >= 5, "gardens missing: {maps:?}");
    for path in maps {
        let map = load_map(&path, 0.1, &LoadLimits::default()).expect("garden loads");
        let start = default_start(&map, CUT).expect("a clear start");
        let plan = GridPlanner::new().plan(&map, start, CUT).expect("a plan");
        let m = score_path(&map, &plan, start, CUT);
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        assert!(m.coverage_pct >= 99.0, "{name}: {m:?}");
        assert!(
            m.reachable_cells * 100 >= m.free_cells * 95,
            "{name}: {m:?}"
        );
        assert_eq!(clearance_violations(&map, &plan, CUT), 0, "{name}");
        // Driving the moves from the start, facing +x, ends where the path does.
        let moves = path_to_moves(Pose::new(start.0, start.1, 0.0), &plan);
        let end = moves
            .iter()
            .fold(Pose::new(start.0, start.1, 0.0), |p, m| p.after(*m));
        let last = plan[plan.len() - 1];
        assert!(
            (end.x - last.0).hypot(end.y - last.1) < 0.05,
            "{name}: {end:?} vs {last:?}"
        );
        assert!(moves.iter().all(|m| match m {
            Move::Forward { distance_m } => *distance_m <= MAX_STEP_M + 1e-12,
            Move::Turn { angle_rad } => angle_rad.abs() <= std::f64::consts::PI + 1e-12,
        }));
    }
}
