//! Shortest paths for the mower's centre on the clearance grid.
//!
//! The graph is the grid of cells that pass clearance
//! ([`crate::clearance`]), 8-connected, with no corner cutting: a diagonal
//! step also needs both cells beside it clear, so the straight segment
//! between the two centres never touches a blocked cell. Straight steps cost
//! 1, diagonal steps √2 (in cells).
//!
//! [`astar`] is the one-shot call. [`Search`] keeps its scratch memory
//! between calls, which is what the planners and the service's online
//! transits use; it also finds the nearest cell that satisfies a predicate
//! ([`Search::nearest`], Dijkstra). [`transit`] plans a world-frame transit
//! and straightens it ([`shortcut`]).

use crate::clearance::{ClearanceGrid, NEIGHBOURS};
use crate::scratch::{Entry, SearchScratch};

/// A* from cell `from` to cell `to` over the cells where `clear` (row by
/// row, `width` x `height`) is true. Returns every cell of a shortest path
/// in order, both ends included, or `None` when `to` cannot be reached, when
/// either end is outside the grid or not clear, or when `clear` is not
/// `width * height` long.
pub fn astar(
    clear: &[bool],
    width: usize,
    height: usize,
    from: (usize, usize),
    to: (usize, usize),
) -> Option<Vec<(usize, usize)>> {
    Search::new().astar(clear, width, height, from, to)
}

/// Plans a transit of the mower's centre from world point `from` to world
/// point `to` on `grid`: A* between their cells, then straightened with
/// [`shortcut`]. The result starts at `from` and ends at `to`, and every
/// segment of it is clear. `None` when either point's cell is not clear or
/// no way connects them.
pub fn transit(grid: &ClearanceGrid, from: (f64, f64), to: (f64, f64)) -> Option<Vec<(f64, f64)>> {
    let a = clear_cell(grid, from)?;
    let b = clear_cell(grid, to)?;
    let cells = astar(grid.mask(), grid.width(), grid.height(), a, b)?;
    let mut pts = Vec::with_capacity(cells.len() + 2);
    pts.push(from);
    pts.extend(cells.iter().map(|&c| grid.center(c)));
    pts.push(to);
    Some(shortcut(grid, &remove_collinear(&pts)))
}

/// The cell of world point `p` when it is in the grid and clear.
fn clear_cell(grid: &ClearanceGrid, p: (f64, f64)) -> Option<(usize, usize)> {
    let (cx, cy) = grid.cell_of(p);
    grid.is_clear(cx, cy).then_some((cx as usize, cy as usize))
}

/// Drops repeated points, and points that lie on the straight segment
/// between their neighbours (collinear and between them, so the path still
/// visits the same places in the same order).
pub fn remove_collinear(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len());
    for &p in points {
        if out
            .last()
            .is_some_and(|&q| (q.0 - p.0).hypot(q.1 - p.1) <= 1e-9)
        {
            continue;
        }
        while out.len() >= 2 {
            let a = out[out.len() - 2];
            let b = out[out.len() - 1];
            let (ux, uy) = (b.0 - a.0, b.1 - a.1);
            let (vx, vy) = (p.0 - b.0, p.1 - b.1);
            let cross = ux * vy - uy * vx;
            let dot = ux * vx + uy * vy;
            let scale = ux.hypot(uy) * vx.hypot(vy);
            if cross.abs() <= 1e-9 * scale && dot > 0.0 {
                out.pop();
            } else {
                break;
            }
        }
        out.push(p);
    }
    out
}

/// Straightens a path whose consecutive points are joined by clear
/// segments: from each kept point, skips ahead to the farthest following
/// point that a clear straight segment still reaches (greedy string
/// pulling). Every segment of the result is clear on `grid`, and the result
/// keeps the first and last points.
pub fn shortcut(grid: &ClearanceGrid, points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let n = points.len();
    if n <= 2 {
        return points.to_vec();
    }
    let mut out = vec![points[0]];
    let mut i = 0;
    while i + 1 < n {
        let mut j = i + 1;
        while j + 1 < n && grid.segment_is_clear(points[i], points[j + 1]) {
            j += 1;
        }
        out.push(points[j]);
        i = j;
    }
    out
}

/// Reusable scratch memory for grid searches. Each search costs time in
/// the cells it touches, not in the size of the grid.
#[derive(Debug, Default)]
pub struct Search {
    scratch: SearchScratch<usize>,
}

impl Search {
    /// Empty scratch; it grows to the grid on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// The path from the search's root to cell `i`, root first.
    fn path_to(&self, i: usize, width: usize) -> Vec<(usize, usize)> {
        self.scratch
            .path_to(i)
            .into_iter()
            .map(|i| (i % width, i / width))
            .collect()
    }

    /// Whether `c` lies in the grid and is clear, and the grid is consistent.
    fn valid(clear: &[bool], width: usize, height: usize, c: (usize, usize)) -> bool {
        clear.len() == width.saturating_mul(height)
            && c.0 < width
            && c.1 < height
            && clear[c.1 * width + c.0]
    }

    /// [`astar`], reusing this scratch memory.
    pub fn astar(
        &mut self,
        clear: &[bool],
        width: usize,
        height: usize,
        from: (usize, usize),
        to: (usize, usize),
    ) -> Option<Vec<(usize, usize)>> {
        if !Self::valid(clear, width, height, from) || !Self::valid(clear, width, height, to) {
            return None;
        }
        let h = |i: usize| {
            let dx = (i % width).abs_diff(to.0) as f64;
            let dy = (i / width).abs_diff(to.1) as f64;
            (dx - dy).abs() + std::f64::consts::SQRT_2 * dx.min(dy)
        };
        let goal = to.1 * width + to.0;
        let mut found = None;
        self.run(clear, width, height, from, h, |i, _| {
            if i == goal {
                found = Some(i);
            }
            found.is_none()
        });
        found.map(|i| self.path_to(i, width))
    }

    /// Dijkstra from cell `from` to the nearest clear cell (by path length)
    /// for which `is_target(cx, cy)` holds, `from` itself included. Returns
    /// every cell of the path, both ends included, or `None` when no
    /// reachable cell is a target or `from` is not a clear cell.
    pub fn nearest(
        &mut self,
        clear: &[bool],
        width: usize,
        height: usize,
        from: (usize, usize),
        mut is_target: impl FnMut(usize, usize) -> bool,
    ) -> Option<Vec<(usize, usize)>> {
        if !Self::valid(clear, width, height, from) {
            return None;
        }
        let mut found = None;
        self.run(
            clear,
            width,
            height,
            from,
            |_| 0.0,
            |i, _| {
                if is_target(i % width, i / width) {
                    found = Some(i);
                }
                found.is_none()
            },
        );
        found.map(|i| self.path_to(i, width))
    }

    /// Dijkstra from cell `from` to the clear cell with the lowest sum of
    /// path length (in cells) and `penalty(cx, cy)`, among the cells for
    /// which `penalty` is `Some` (`from` itself included). Every penalty
    /// must be at least 0. Returns every cell of the path, both ends
    /// included, or `None` when no reachable cell has a penalty or `from`
    /// is not a clear cell. Ties go to the cell found first.
    pub fn cheapest(
        &mut self,
        clear: &[bool],
        width: usize,
        height: usize,
        from: (usize, usize),
        mut penalty: impl FnMut(usize, usize) -> Option<f64>,
    ) -> Option<Vec<(usize, usize)>> {
        if !Self::valid(clear, width, height, from) {
            return None;
        }
        let mut best: Option<(f64, usize)> = None;
        self.run(
            clear,
            width,
            height,
            from,
            |_| 0.0,
            |i, g| {
                // Every cell settled from now on costs at least `g`.
                if best.is_some_and(|(b, _)| g >= b) {
                    return false;
                }
                if let Some(p) = penalty(i % width, i / width) {
                    let total = g + p.max(0.0);
                    if best.is_none_or(|(b, _)| total < b) {
                        best = Some((total, i));
                    }
                }
                true
            },
        );
        best.map(|(_, i)| self.path_to(i, width))
    }

    /// Best-first search from `from` with heuristic `h`, calling `settle`
    /// with each cell as it is settled and its path cost, until `settle`
    /// returns `false` or every reachable cell is settled.
    fn run(
        &mut self,
        clear: &[bool],
        width: usize,
        height: usize,
        from: (usize, usize),
        h: impl Fn(usize) -> f64,
        mut settle: impl FnMut(usize, f64) -> bool,
    ) {
        let s = &mut self.scratch;
        s.reset(width * height);
        let root = from.1 * width + from.0;
        s.set(root, 0.0, root);
        s.heap.push(Entry {
            f: h(root),
            g: 0.0,
            idx: root,
        });
        let ok = |x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < width
                && (y as usize) < height
                && clear[y as usize * width + x as usize]
        };
        while let Some(Entry { g, idx, .. }) = s.heap.pop() {
            if g > s.cost(idx) {
                continue;
            }
            if !settle(idx, g) {
                return;
            }
            let (x, y) = ((idx % width) as i64, (idx / width) as i64);
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (x + dx, y + dy);
                if !ok(nx, ny) {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                if diagonal && !(ok(x + dx, y) && ok(x, y + dy)) {
                    continue;
                }
                let n = ny as usize * width + nx as usize;
                let ng = g + if diagonal {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                if ng < s.cost(n) {
                    s.set(n, ng, idx);
                    s.heap.push(Entry {
                        f: ng + h(n),
                        g: ng,
                        idx: n,
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::{Cell, GridMap};

    /// A 10 x 10 all-clear mask with a wall at column 5, rows 0..=`top`.
    fn wall(top: usize) -> Vec<bool> {
        let mut m = vec![true; 100];
        for y in 0..=top {
            m[y * 10 + 5] = false;
        }
        m
    }

    fn length(p: &[(usize, usize)]) -> f64 {
        p.windows(2)
            .map(|w| (w[0].0.abs_diff(w[1].0) as f64).hypot(w[0].1.abs_diff(w[1].1) as f64))
            .sum()
    }

    fn steps_are_legal(clear: &[bool], p: &[(usize, usize)]) {
        for w in p.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(
                a.0.abs_diff(b.0) <= 1 && a.1.abs_diff(b.1) <= 1 && a != b,
                "{a:?} -> {b:?}"
            );
            assert!(clear[b.1 * 10 + b.0]);
            // No corner cutting.
            assert!(
                clear[a.1 * 10 + b.0] && clear[b.1 * 10 + a.0],
                "{a:?} -> {b:?} cuts a corner"
            );
        }
    }

    #[test]
    fn finds_the_way_around_a_wall() {
        let clear = wall(7);
        let p = astar(&clear, 10, 10, (2, 2), (8, 2)).expect("a way over the wall");
        assert_eq!(p.first(), Some(&(2, 2)));
        assert_eq!(p.last(), Some(&(8, 2)));
        steps_are_legal(&clear, &p);
        assert!(p.iter().any(|c| c.1 >= 8), "goes over the wall's top");
        // Shortest: from (2,2) up to row 8 and back down, with diagonals.
        let best = 2.0 * (2.0 * 2f64.sqrt() + 4.0) + 2.0;
        assert!((length(&p) - best).abs() < 1e-9, "{} vs {best}", length(&p));
    }

    #[test]
    fn no_way_through_a_closed_wall() {
        let clear = wall(9);
        assert_eq!(astar(&clear, 10, 10, (2, 2), (8, 2)), None);
        let mut s = Search::new();
        assert_eq!(s.nearest(&clear, 10, 10, (2, 2), |x, _| x > 5), None);
    }

    #[test]
    fn does_not_cut_corners() {
        // Clear cells (0,0) and (1,1) meet only at a corner.
        let mut clear = vec![false; 100];
        clear[0] = true;
        clear[11] = true;
        assert_eq!(astar(&clear, 10, 10, (0, 0), (1, 1)), None);
        clear[1] = true;
        assert_eq!(
            astar(&clear, 10, 10, (0, 0), (1, 1)),
            Some(vec![(0, 0), (1, 0), (1, 1)])
        );
    }

    #[test]
    fn refuses_bad_input() {
        let clear = wall(7);
        assert_eq!(astar(&clear, 10, 10, (5, 0), (8, 2)), None);
        assert_eq!(astar(&clear, 10, 10, (2, 2), (10, 2)), None);
        assert_eq!(astar(&clear, 9, 10, (2, 2), (3, 2)), None);
        assert_eq!(astar(&[], 0, 0, (0, 0), (0, 0)), None);
        assert_eq!(astar(&clear, 10, 10, (3, 3), (3, 3)), Some(vec![(3, 3)]));
    }

    #[test]
    fn nearest_finds_the_closest_target_by_path() {
        let clear = wall(7);
        let mut s = Search::new();
        // (4, 2) is near (6, 2) as the crow flies but far by path; (2, 9) is nearer.
        let p = s
            .nearest(&clear, 10, 10, (4, 2), |x, y| {
                (x, y) == (6, 2) || (x, y) == (4, 9)
            })
            .unwrap();
        assert_eq!(p.last(), Some(&(4, 9)));
        // Reuse gives the same answer.
        let q = s
            .nearest(&clear, 10, 10, (4, 2), |x, y| {
                (x, y) == (6, 2) || (x, y) == (4, 9)
            })
            .unwrap();
        assert_eq!(p, q);
        assert_eq!(
            s.nearest(&clear, 10, 10, (4, 2), |x, y| (x, y) == (4, 2)),
            Some(vec![(4, 2)])
        );
    }

    #[test]
    fn cheapest_weighs_distance_against_penalty() {
        let clear = vec![true; 100];
        let mut s = Search::new();
        // (9, 0) is 7 away with no penalty; (3, 0) is 1 away with penalty 10.
        let pen = |x: usize, y: usize| match (x, y) {
            (9, 0) => Some(0.0),
            (3, 0) => Some(10.0),
            _ => None,
        };
        let p = s.cheapest(&clear, 10, 10, (2, 0), pen).unwrap();
        assert_eq!(p.last(), Some(&(9, 0)));
        assert_eq!(p.len(), 8);
        let pen = |x: usize, y: usize| match (x, y) {
            (9, 0) => Some(0.0),
            (3, 0) => Some(5.0),
            _ => None,
        };
        assert_eq!(
            s.cheapest(&clear, 10, 10, (2, 0), pen).unwrap().last(),
            Some(&(3, 0))
        );
        assert_eq!(s.cheapest(&clear, 10, 10, (2, 0), |_, _| None), None);
    }

    #[test]
    fn collinear_points_are_removed_but_reversals_kept() {
        let p = [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (2.0, 0.5),
            (3.0, 1.5),
        ];
        assert_eq!(
            remove_collinear(&p),
            vec![(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 0.5), (3.0, 1.5)]
        );
        assert!(remove_collinear(&[]).is_empty());
    }

    #[test]
    fn transit_is_straightened_and_clear() {
        let mut map = GridMap::new(30, 30, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..20 {
            map.set(15, y, Cell::Occupied);
        }
        let grid = ClearanceGrid::new(&map, 0.25);
        let from = (0.52, 0.43);
        let to = (2.61, 0.37);
        let path = transit(&grid, from, to).expect("around the wall");
        assert_eq!(path.first(), Some(&from));
        assert_eq!(path.last(), Some(&to));
        for w in path.windows(2) {
            assert!(
                grid.segment_is_clear(w[0], w[1]),
                "{:?} -> {:?}",
                w[0],
                w[1]
            );
        }
        // Over the wall's end and back: a few corners, not a staircase.
        assert!(path.len() <= 6, "{path:?}");
        assert_eq!(transit(&grid, (1.55, 0.5), to), None);
    }
}
