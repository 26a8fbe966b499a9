//! The thesis planners (`grid`, `estar`) on a polygon garden: their plan
//! of the garden's fine conservative raster, with the laps `swath` drives
//! round every curved or slanted edge spliced in.
//!
//! A grid planner keeps its centre on cell centres, so beside a round tree
//! or a slanted bed it leaves a strip up to a cell wide that its disk never
//! reaches, besides the cells the raster blocks round the edge. On a
//! polygon garden the exact edge is known: the lap at the clearance the
//! mower needs (and the curve margin, [`crate::swath::DEFAULT_CURVE_MARGIN_M`])
//! sweeps that strip, as a mower's border cut does. Edges that run along
//! or across the rows (walls, rectangular beds) need no lap: the rows end
//! on them. The rows themselves are the thesis planner's, unchanged.

use tankerino_map::GridMap;

use crate::garden::Garden;
use crate::swath::samples::{Samples, Scratch};
use crate::swath::tour::{insert_laps, make_clear, Ground};
use crate::swath::{aligned, contour, SampleGrid, DEFAULT_CURVE_MARGIN_M};
use crate::{CoveragePlanner, PlanError};

/// Plans `garden` with `planner` on `map` (the garden's conservative
/// raster, [`Garden::rasterize`], at [`Garden::grid_planner_resolution`])
/// from `start`, then splices in a lap round every curved or slanted edge
/// the path's start reaches. Every segment keeps half the cut width from
/// the garden's exact edges, the laps and their links the curve margin
/// more.
pub fn plan_garden_with_laps<P: CoveragePlanner + ?Sized>(
    planner: &P,
    garden: &Garden,
    map: &GridMap,
    start: (f64, f64),
    cut_width: f64,
) -> Result<Vec<(f64, f64)>, PlanError> {
    let path = planner.plan(map, start, cut_width)?;
    let Some(&first) = path.first() else {
        return Ok(path);
    };
    let r = cut_width / 2.0;
    let (level, safe) = (r, r + DEFAULT_CURVE_MARGIN_M);
    let field = garden.field(safe + 0.3);
    let grid = SampleGrid::over(&field, (cut_width / 2.5).min(0.1));
    let mut samples = Samples::new(&field, grid.origin, grid.h, grid.nx, grid.ny, level, safe);
    samples.reach = (0..samples.f.len()).map(|i| samples.valid(i)).collect();
    let Some(from) = samples.attach(&field, first, cut_width.max(2.0 * grid.h)) else {
        return Ok(path);
    };
    samples.flood(&field, from);
    let laps: Vec<Vec<(f64, f64)>> = contour::contours(&samples, &field, level, safe)
        .into_iter()
        .filter(|c| !aligned(c, 0.0))
        .collect();
    if laps.is_empty() {
        return Ok(path);
    }
    let ground = Ground {
        field: &field,
        samples: &samples,
        level,
        r,
    };
    let mut scratch = Scratch::default();
    let path = insert_laps(&ground, &mut scratch, path, &laps);
    Ok(crate::astar::remove_collinear(&make_clear(
        &ground,
        &mut scratch,
        &path,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::segment_is_clear;
    use crate::metrics::score_path;
    use crate::GridPlanner;

    /// A 6 m x 5 m lawn with a round tree of 0.6 m radius in the middle.
    fn tree_garden() -> Garden {
        let tree: Vec<(f64, f64)> = (0..24)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 24.0;
                (3.0 + 0.6 * a.cos(), 2.5 + 0.6 * a.sin())
            })
            .collect();
        Garden {
            name: "tree".into(),
            perimeter: vec![(0.0, 0.0), (6.0, 0.0), (6.0, 5.0), (0.0, 5.0)],
            obstacles: vec![tree],
            start: Some((0.3, 0.3)),
        }
    }

    #[test]
    fn a_lap_round_the_tree_sweeps_what_the_rows_leave() {
        let garden = tree_garden();
        let cut = 0.25;
        let map = garden
            .rasterize(Garden::grid_planner_resolution(0.1, cut), 1_000_000)
            .unwrap();
        let planner = GridPlanner::new();
        let rows = planner.plan(&map, (0.3, 0.3), cut).unwrap();
        let lapped = plan_garden_with_laps(&planner, &garden, &map, (0.3, 0.3), cut).unwrap();
        // Scored on a raster fine enough to see the strip round the tree.
        let fine = garden.rasterize(0.01, 1_000_000).unwrap();
        let before = score_path(&fine, &rows, (0.3, 0.3), cut).coverage_pct;
        let after = score_path(&fine, &lapped, (0.3, 0.3), cut).coverage_pct;
        assert!(after > before + 0.3, "{before} -> {after}");
        // The lap goes round the tree once: the path gets near the tree on
        // every side, within a centimetre of the clearance.
        for k in 0..8 {
            let a = f64::from(k) * std::f64::consts::TAU / 8.0;
            let p = (3.0 + 0.725 * a.cos(), 2.5 + 0.725 * a.sin());
            let near = lapped
                .windows(2)
                .map(|w| crate::field::point_segment(p, w[0], w[1]).0)
                .fold(f64::INFINITY, f64::min);
            assert!(near < 0.03, "{k}: {near}");
        }
        let field = garden.field(1.0);
        for w in lapped.windows(2) {
            assert!(segment_is_clear(&field, w[0], w[1], cut / 2.0), "{w:?}");
        }
    }

    #[test]
    fn a_garden_of_rectangles_gets_no_lap() {
        let garden = Garden {
            name: "beds".into(),
            perimeter: vec![(0.0, 0.0), (5.0, 0.0), (5.0, 4.0), (0.0, 4.0)],
            obstacles: vec![vec![(2.0, 1.0), (3.0, 1.0), (3.0, 2.0), (2.0, 2.0)]],
            start: None,
        };
        let map = garden.rasterize(0.05, 1_000_000).unwrap();
        let planner = GridPlanner::new();
        let rows = planner.plan(&map, (0.3, 0.3), 0.25).unwrap();
        let lapped = plan_garden_with_laps(&planner, &garden, &map, (0.3, 0.3), 0.25).unwrap();
        assert_eq!(rows, lapped);
    }
}
