//! Scores of a coverage path on a map, as CONTRACT.md (`tankerino plan`)
//! defines them, the same for every planner.
//!
//! - `free_cells`: cells of the map that are [`Cell::Free`].
//! - `reachable_cells`: free cells a disk of diameter `cut_width` can sweep
//!   at all from the start: the cells passing clearance
//!   ([`crate::clearance`]) that are 8-connected to the start's cell, and
//!   then every free cell whose centre is within `cut_width / 2` of such a
//!   cell's centre. The start's cell is the one [`crate::start_cell`]
//!   picks (the start's own cell, or the nearest clear cell close by).
//!   A diagonal step counts only when both cells beside it pass clearance
//!   too, as for the planners' moves ([`crate::astar`]): between two clear
//!   cells that touch only at a corner, the mower's centre would pass
//!   through that corner of two cells that fail clearance, which no path
//!   may do, so what lies beyond is not reachable. (Counting such steps
//!   makes 100 % unreachable by any legal path: on random maps it cost
//!   planners up to 20 points of coverage for cells they must not reach.)
//! - `covered_cells`: reachable cells whose centre is within `cut_width / 2`
//!   of the path (exact distance to every segment, which is the limit of
//!   sampling the segments densely).
//! - `coverage_pct`: `covered_cells / reachable_cells * 100` (0 when nothing
//!   is reachable).
//! - `length_m`: the length of the polyline.
//! - `turns` and `turning_deg`: computed exactly as `turning_of` in
//!   `bench/coverage_eval.py` does: the path is resampled every 2 cm,
//!   heading changes over 1 degree less than 0.3 m apart merge into one
//!   turn, and a turn counts when it changes heading by more than 30 degrees
//!   in all; `turning_deg` sums every absolute heading change.
//!
//! The cost grows with the map's area plus the path's length times the
//! disk's radius, so a 1000 x 1000 map scores in a fraction of a second.

use tankerino_map::{Cell, GridMap};

use crate::clearance::ClearanceGrid;
use crate::field::{segment_is_clear, RasterField};
use crate::geom;
use crate::start_snap_radius;

/// The scores of one path; see the module documentation for each field.
#[derive(Clone, Debug, PartialEq)]
pub struct PathMetrics {
    /// Free cells of the map.
    pub free_cells: usize,
    /// Free cells the mower can sweep at all from the start.
    pub reachable_cells: usize,
    /// Reachable cells the path sweeps.
    pub covered_cells: usize,
    /// `covered_cells / reachable_cells * 100`.
    pub coverage_pct: f64,
    /// Path length, metres.
    pub length_m: f64,
    /// Heading changes of more than 30 degrees, close corners merged.
    pub turns: usize,
    /// Total absolute heading change, degrees.
    pub turning_deg: f64,
}

/// Scores `path` (the mower centre's polyline, world metres) on `map` for a
/// mower of width `cut_width` that starts at `start`.
pub fn score_path(
    map: &GridMap,
    path: &[(f64, f64)],
    start: (f64, f64),
    cut_width: f64,
) -> PathMetrics {
    let reachable = reachable_mask(map, start, cut_width);
    let swept = swept_mask(map, path, cut_width);
    let reachable_cells = reachable.iter().filter(|&&r| r).count();
    let covered_cells = reachable
        .iter()
        .zip(&swept)
        .filter(|(r, s)| **r && **s)
        .count();
    let coverage_pct = if reachable_cells == 0 {
        0.0
    } else {
        covered_cells as f64 * 100.0 / reachable_cells as f64
    };
    let (turning_deg, turns) = turning(path);
    PathMetrics {
        free_cells: map.free_cells(),
        reachable_cells,
        covered_cells,
        coverage_pct,
        length_m: path_length(path),
        turns,
        turning_deg,
    }
}

/// For every cell of `map`, whether it is a free cell that a mower of width
/// `cut_width` starting at `start` can sweep at all (see the module
/// documentation).
pub fn reachable_mask(map: &GridMap, start: (f64, f64), cut_width: f64) -> Vec<bool> {
    let (w, h) = (map.width(), map.height());
    let grid = ClearanceGrid::new(map, cut_width);
    let Some(s) = grid.nearest_clear(start, start_snap_radius(map, cut_width)) else {
        return vec![false; w * h];
    };
    let centres = grid.reachable_from(s, false);
    let disk = geom::disk_offsets(cut_width / 2.0 / map.resolution());
    let mut out = geom::dilate(&centres, w, h, &disk);
    for (o, c) in out.iter_mut().zip(map.cells()) {
        *o &= *c == Cell::Free;
    }
    out
}

/// For every cell of `map`, whether its centre lies within `cut_width / 2`
/// of `path` (any cell, free or not).
pub fn swept_mask(map: &GridMap, path: &[(f64, f64)], cut_width: f64) -> Vec<bool> {
    let (w, h) = (map.width(), map.height());
    let mut swept = vec![false; w * h];
    let r = cut_width / 2.0 / map.resolution();
    let to_cells = |p| geom::to_cells(p, map.origin(), map.resolution());
    match path {
        [] => {}
        [p] => geom::stamp_segment(&mut swept, w, h, to_cells(*p), to_cells(*p), r, |_| {}),
        _ => {
            for pair in path.windows(2) {
                geom::stamp_segment(
                    &mut swept,
                    w,
                    h,
                    to_cells(pair[0]),
                    to_cells(pair[1]),
                    r,
                    |_| {},
                );
            }
        }
    }
    swept
}

/// How many segments of `path` (or its lone point) bring the mower's disk
/// onto a blocked cell of `map`: their centre line comes closer than
/// `cut_width / 2` to a blocked square or the map's edge, by more than
/// [`crate::field::TRACE_STEP_M`] (the exact distance of
/// [`crate::field::RasterField`], not the cells the centre passes); 0 for a
/// path a planner may emit.
pub fn clearance_violations(map: &GridMap, path: &[(f64, f64)], cut_width: f64) -> usize {
    let field = RasterField::new(map, cut_width);
    let clear = |a, b| segment_is_clear(&field, a, b, cut_width / 2.0);
    match path {
        [] => 0,
        [p] => usize::from(!clear(*p, *p)),
        _ => path.windows(2).filter(|w| !clear(w[0], w[1])).count(),
    }
}

/// Length of the polyline, metres.
pub fn path_length(path: &[(f64, f64)]) -> f64 {
    path.windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum()
}

/// Resampling step of [`turning`], metres.
const TURN_DS_M: f64 = 0.02;
/// At most this many resampled points (a 2,000 km path at [`TURN_DS_M`]);
/// longer paths are resampled more coarsely rather than exhaust memory.
const TURN_MAX_SAMPLES: f64 = 1e8;
/// Turning samples closer than this along the path are one turn, metres.
const TURN_GAP_M: f64 = 0.30;

/// Total absolute heading change in degrees, and the number of turns, as
/// `turning_of` in `bench/coverage_eval.py` computes them (see the module
/// documentation). A sharp corner and a smooth arc count alike.
pub fn turning(path: &[(f64, f64)]) -> (f64, usize) {
    let dist = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0).hypot(b.1 - a.1);
    // Points that moved from their predecessor in the original path.
    let p: Vec<(f64, f64)> = path
        .iter()
        .enumerate()
        .filter(|&(i, &q)| i == 0 || dist(path[i - 1], q) > 1e-9)
        .map(|(_, &q)| q)
        .collect();
    if p.len() < 3 || p.iter().any(|q| !(q.0.is_finite() && q.1.is_finite())) {
        return (0.0, 0);
    }
    let mut s = Vec::with_capacity(p.len());
    s.push(0.0);
    for w in p.windows(2) {
        let last = s[s.len() - 1];
        s.push(last + dist(w[0], w[1]));
    }
    let total = s[s.len() - 1];
    let ds = TURN_DS_M.max(total / TURN_MAX_SAMPLES);
    // numpy: arange(0, total, ds) has ceil(total / ds) samples i * ds.
    let n = (total / ds).ceil().max(0.0) as usize;
    let mut q = Vec::with_capacity(n + 1);
    let mut j = 0;
    for i in 0..n {
        let x = i as f64 * ds;
        while j + 2 < s.len() && s[j + 1] < x {
            j += 1;
        }
        let slope = |a: f64, b: f64| (b - a) / (s[j + 1] - s[j]);
        q.push((
            slope(p[j].0, p[j + 1].0) * (x - s[j]) + p[j].0,
            slope(p[j].1, p[j + 1].1) * (x - s[j]) + p[j].1,
        ));
    }
    q.push(p[p.len() - 1]);
    let headings: Vec<f64> = q
        .windows(2)
        .map(|w| (w[1].0 - w[0].0, w[1].1 - w[0].1))
        .filter(|d| d.0.hypot(d.1) > 1e-9)
        .map(|d| d.1.atan2(d.0))
        .collect();
    let dh: Vec<f64> = headings
        .windows(2)
        .map(|w| tankerino_model::angle::wrap(w[1] - w[0]).abs().to_degrees())
        .collect();
    let total_deg = dh.iter().sum();
    let (mut turns, mut run, mut last) = (0usize, 0.0f64, None::<usize>);
    for (i, &d) in dh.iter().enumerate().filter(|(_, &d)| d > 1.0) {
        if last.is_some_and(|l| (i - l) as f64 * ds >= TURN_GAP_M) {
            turns += usize::from(run > 30.0);
            run = 0.0;
        }
        run += d;
        last = Some(i);
    }
    turns += usize::from(run > 30.0);
    (total_deg, turns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_line_does_not_turn() {
        assert_eq!(turning(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]), (0.0, 0));
        assert_eq!(turning(&[(0.0, 0.0), (1.0, 0.0)]), (0.0, 0));
        assert_eq!(turning(&[]), (0.0, 0));
    }

    #[test]
    fn one_corner_is_one_turn() {
        let (deg, turns) = turning(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]);
        assert_eq!(turns, 1);
        assert!((deg - 90.0).abs() < 1e-6, "{deg}");
    }

    #[test]
    fn close_corners_merge_into_one_turn() {
        // A U-turn of two right angles 0.25 m apart: one turn of 180 degrees.
        let u = [(0.0, 0.0), (2.0, 0.0), (2.0, 0.25), (0.0, 0.25)];
        let (deg, turns) = turning(&u);
        assert_eq!(turns, 1);
        assert!((deg - 180.0).abs() < 1e-6, "{deg}");
        // The same corners 1 m apart are two turns.
        let wide = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)];
        assert_eq!(turning(&wide).1, 2);
        // Small wiggles under 30 degrees in all do not count.
        let wiggle = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.1), (3.0, 0.1)];
        let (deg, turns) = turning(&wiggle);
        assert_eq!(turns, 0);
        assert!(deg > 10.0 && deg < 12.0, "{deg}");
        // Repeated points change nothing.
        let dup = [(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (1.0, 1.0)];
        assert_eq!(turning(&dup).1, 1);
    }

    #[test]
    fn a_reversal_is_a_half_turn() {
        let (deg, turns) = turning(&[(0.0, 0.0), (1.0, 0.0), (0.5, 0.0)]);
        assert_eq!(turns, 1);
        assert!((deg - 180.0).abs() < 1e-6, "{deg}");
    }

    #[test]
    fn length_sums_segments() {
        assert!((path_length(&[(0.0, 0.0), (3.0, 4.0), (3.0, 5.0)]) - 6.0).abs() < 1e-12);
        assert_eq!(path_length(&[(1.0, 1.0)]), 0.0);
    }

    #[test]
    fn a_line_sweeps_a_band_of_the_cut_width() {
        let map = GridMap::new(20, 10, 0.1, (0.0, 0.0), Cell::Free);
        // Along row 5's centres, radius 0.125 m: rows 4, 5 and 6.
        let swept = swept_mask(&map, &[(0.25, 0.55), (1.75, 0.55)], 0.25);
        for cy in 0..10 {
            for cx in 0..20 {
                // The band, and one more cell on the line beyond each end.
                let expect = ((2..=17).contains(&cx) && (4..=6).contains(&cy))
                    || ((cx == 1 || cx == 18) && cy == 5);
                assert_eq!(swept[cy * 20 + cx], expect, "({cx},{cy})");
            }
        }
    }

    #[test]
    fn reachable_excludes_what_the_disk_cannot_reach() {
        // 30 x 10 lawn, a closed wall at column 15 and a 1-cell pocket.
        let mut map = GridMap::new(30, 10, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..10 {
            map.set(15, y, Cell::Occupied);
        }
        map.set(3, 3, Cell::Unknown);
        let r = reachable_mask(&map, (0.55, 0.55), 0.25);
        // The left room: every free cell but its four corners, which the
        // disk cannot reach into.
        let corners = [(0, 0), (14, 0), (0, 9), (14, 9)];
        for x in 0..15 {
            for y in 0..10 {
                assert_eq!(
                    r[y * 30 + x],
                    (x, y) != (3, 3) && !corners.contains(&(x, y)),
                    "({x},{y})"
                );
            }
        }
        assert!((15..30).all(|x| (0..10).all(|y| !r[y * 30 + x])));
        let m = score_path(&map, &[(0.55, 0.55)], (0.55, 0.55), 0.25);
        assert_eq!(m.free_cells, 289);
        assert_eq!(m.reachable_cells, 145);
        assert_eq!(m.covered_cells, 5);
        assert!((m.coverage_pct - 500.0 / 145.0).abs() < 1e-9);
        // Nothing reachable: 0 %, and no panic.
        let m = score_path(&map, &[], (50.0, 50.0), 0.25);
        assert_eq!((m.reachable_cells, m.coverage_pct), (0, 0.0));
    }

    #[test]
    fn no_reaching_past_a_corner_pinch() {
        // Two clear cells that touch only at a corner: the mower's centre
        // cannot pass from one to the other.
        let mut map = GridMap::new(5, 5, 1.0, (0.0, 0.0), Cell::Occupied);
        map.set(1, 1, Cell::Free);
        map.set(2, 2, Cell::Free);
        let m = score_path(&map, &[(1.5, 1.5)], (1.5, 1.5), 1.0);
        assert_eq!(
            (m.free_cells, m.reachable_cells, m.covered_cells),
            (2, 1, 1)
        );
        map.set(2, 1, Cell::Free);
        let m = score_path(&map, &[(1.5, 1.5)], (1.5, 1.5), 1.0);
        assert_eq!(m.reachable_cells, 3);
    }

    #[test]
    fn violations_are_found() {
        let mut map = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Free);
        map.set(10, 10, Cell::Occupied);
        assert_eq!(
            clearance_violations(&map, &[(0.25, 1.05), (1.75, 1.05)], 0.25),
            1
        );
        assert_eq!(
            clearance_violations(&map, &[(0.25, 0.55), (1.75, 0.55)], 0.25),
            0
        );
        assert_eq!(clearance_violations(&map, &[(0.05, 0.55)], 0.25), 1);
        assert_eq!(clearance_violations(&map, &[], 0.25), 0);
    }

    #[test]
    fn degenerate_input_does_not_panic() {
        let empty = GridMap::new(0, 0, 0.1, (0.0, 0.0), Cell::Free);
        let m = score_path(&empty, &[(0.0, 0.0), (1.0, 1.0)], (0.0, 0.0), 0.25);
        assert_eq!(
            (m.free_cells, m.reachable_cells, m.covered_cells),
            (0, 0, 0)
        );
        let one = GridMap::new(1, 1, 0.1, (0.0, 0.0), Cell::Free);
        let m = score_path(&one, &[(0.05, 0.05)], (0.05, 0.05), 0.1);
        assert_eq!((m.reachable_cells, m.covered_cells), (1, 1));
        let m = score_path(
            &one,
            &[(f64::NAN, 0.05), (0.05, 0.05)],
            (0.05, 0.05),
            f64::NAN,
        );
        assert_eq!(m.reachable_cells, 0);
    }
}
