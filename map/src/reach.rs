//! Which cells a mower disk can reach and sweep: the reference set that
//! coverage is measured against, by the planners and by the simulator.

use std::collections::VecDeque;

use crate::{distance_to_blocked, distance_to_mask, Cell, GridMap};

/// Cells where a disk of `radius` metres may put its centre: free cells at
/// least `radius` from the centre of every non-free cell and from the edge.
pub fn clearance_mask(map: &GridMap, radius: f64) -> Vec<bool> {
    let d = distance_to_blocked(map, |c| c != Cell::Free);
    map.cells()
        .iter()
        .zip(d)
        .map(|(&c, d)| c == Cell::Free && d >= radius - 1e-9)
        .collect()
}

/// The clearance cells one 8-connected step from cell `i` of `mask` (a map
/// `width` by `height` cells), each with whether the step is diagonal; a
/// diagonal step needs both side cells clear.
fn steps(
    mask: &[bool],
    width: usize,
    height: usize,
    i: usize,
) -> impl Iterator<Item = (usize, bool)> + '_ {
    let (x, y) = ((i % width) as i64, (i / width) as i64);
    let at = move |x: i64, y: i64| mask[y as usize * width + x as usize];
    [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ]
    .into_iter()
    .filter_map(move |(dx, dy)| {
        let (nx, ny) = (x + dx, y + dy);
        if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 || !at(nx, ny) {
            return None;
        }
        let diagonal = dx != 0 && dy != 0;
        if diagonal && !(at(x + dx, y) && at(x, y + dy)) {
            return None;
        }
        Some((ny as usize * width + nx as usize, diagonal))
    })
}

/// The clearance cells 8-connected to `start` (a cell index into the map),
/// found by flood fill. Diagonal steps need both side cells clear.
pub fn connected_from(mask: &[bool], width: usize, height: usize, start: usize) -> Vec<bool> {
    let mut seen = vec![false; mask.len()];
    if start >= mask.len() || !mask[start] {
        return seen;
    }
    let mut queue = VecDeque::from([start]);
    seen[start] = true;
    while let Some(i) = queue.pop_front() {
        for (j, _) in steps(mask, width, height, i) {
            if !seen[j] {
                seen[j] = true;
                queue.push_back(j);
            }
        }
    }
    seen
}

/// The length of the shortest 8-connected way from cell `start` to each
/// clearance cell of `mask` (a map `width` cells wide, cells `resolution`
/// metres), metres; `f64::INFINITY` where none leads. Diagonal steps need
/// both side cells clear, as in [`connected_from`].
pub fn distances_from(mask: &[bool], width: usize, resolution: f64, start: usize) -> Vec<f64> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut dist = vec![f64::INFINITY; mask.len()];
    if start >= mask.len() || !mask[start] {
        return dist;
    }
    let height = mask.len() / width;
    // Distances in whole micro-steps keep the heap's keys exact.
    const STRAIGHT: u64 = 1_000_000;
    const DIAGONAL: u64 = 1_414_214;
    let mut best = vec![u64::MAX; mask.len()];
    let mut heap = BinaryHeap::from([Reverse((0u64, start))]);
    best[start] = 0;
    while let Some(Reverse((d, i))) = heap.pop() {
        if d > best[i] {
            continue;
        }
        for (j, diagonal) in steps(mask, width, height, i) {
            let nd = d + if diagonal { DIAGONAL } else { STRAIGHT };
            if nd < best[j] {
                best[j] = nd;
                heap.push(Reverse((nd, j)));
            }
        }
    }
    for (d, s) in dist.iter_mut().zip(best) {
        if s != u64::MAX {
            *d = s as f64 / STRAIGHT as f64 * resolution;
        }
    }
    dist
}

/// The nearest clearance cell to world point `(x, y)`, by distance to the
/// point (ties to the lower index), if any cell has clearance.
pub fn nearest_clear_cell(map: &GridMap, mask: &[bool], x: f64, y: f64) -> Option<usize> {
    mask.iter()
        .enumerate()
        .filter(|(_, &ok)| ok)
        .map(|(i, _)| {
            let (cx, cy) = map.cell_center((i % map.width()) as i64, (i / map.width()) as i64);
            (i, (cx - x).powi(2) + (cy - y).powi(2))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Free cells whose centre lies within `radius` metres of the centre of a
/// cell set in `centres`.
pub fn swept_by(map: &GridMap, centres: &[bool], radius: f64) -> Vec<bool> {
    let d = distance_to_mask(centres, map.width(), map.height(), false);
    let r_cells = radius / map.resolution() + 1e-9;
    map.cells()
        .iter()
        .zip(d)
        .map(|(&c, d)| c == Cell::Free && d <= r_cells)
        .collect()
}

/// The free cells a mower disk of diameter `cut_width` can sweep at all
/// when it starts from the clearance cell nearest `start`.
pub fn reachable_cells(map: &GridMap, start: (f64, f64), cut_width: f64) -> Vec<bool> {
    let radius = cut_width / 2.0;
    let mask = clearance_mask(map, radius);
    let Some(s) = nearest_clear_cell(map, &mask, start.0, start.1) else {
        return vec![false; mask.len()];
    };
    let centres = connected_from(&mask, map.width(), map.height(), s);
    swept_by(map, &centres, radius)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_go_around_what_blocks_the_way() {
        // 5 x 3 cells of 1 m; a wall in column 2 but for the top row.
        let mut mask = vec![true; 15];
        mask[2] = false;
        mask[7] = false;
        let d = distances_from(&mask, 5, 1.0, 0);
        assert_eq!(d[0], 0.0);
        assert_eq!(d[1], 1.0);
        assert_eq!(d[5], 1.0);
        assert!((d[6] - 2f64.sqrt()).abs() < 1e-6);
        // Up, over the wall's end and down again.
        assert!(
            (d[4] - (3.0 + 2.0 * 2f64.sqrt() + 1.0)).abs() < 1e-6,
            "{}",
            d[4]
        );
        assert!(d[2].is_infinite());
        assert!(distances_from(&mask, 5, 1.0, 2)
            .iter()
            .all(|d| d.is_infinite()));
    }

    #[test]
    fn wall_splits_reach() {
        let mut m = GridMap::new(30, 10, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..10 {
            m.set(15, y, Cell::Occupied);
        }
        let r = reachable_cells(&m, (0.5, 0.5), 0.25);
        let left = (0..15).filter(|&x| r[m.index(x, 5)]).count();
        let right = (16..30).filter(|&x| r[m.index(x, 5)]).count();
        assert_eq!(right, 0);
        // A 0.25 m disk sweeps to within half a cell of the walls: all of
        // row 5 left of the wall.
        assert_eq!(left, 15);
        assert!(!r[m.index(15, 5)]);
    }

    #[test]
    fn narrow_gap_blocks_wide_mower() {
        let mut m = GridMap::new(30, 11, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..11 {
            if y != 5 {
                m.set(15, y, Cell::Occupied);
            }
        }
        let r = reachable_cells(&m, (0.5, 0.5), 0.25);
        assert!(!r[m.index(20, 5)]);
        let r = reachable_cells(&m, (0.5, 0.5), 0.05);
        assert!(r[m.index(20, 5)]);
    }
}
