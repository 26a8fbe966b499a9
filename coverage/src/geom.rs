//! Grid geometry shared by the planners and the metrics: which cells a
//! segment passes through, and which cell centres lie within a radius of a
//! point or a segment.
//!
//! Everything here works in *cell units*: a world point `(x, y)` becomes
//! `((x - origin.x) / resolution, (y - origin.y) / resolution)`, so cell
//! `(cx, cy)` is the unit square `[cx, cx + 1) x [cy, cy + 1)` and its centre
//! is `(cx + 0.5, cy + 0.5)`.

/// Slack, in cells, of every "within radius" test, so that a centre exactly
/// on the rim counts as inside whatever rounding did to it.
pub(crate) const RADIUS_EPS: f64 = 1e-9;

/// The length of the vector `(dx, dy)`: a plain square root, much faster
/// than `f64::hypot` (which guards against overflow that finite map
/// coordinates never reach; an overflow gives infinity, which still reads as
/// "far").
#[inline]
pub(crate) fn norm(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

/// A world point in cell units of a grid with this `origin` and `resolution`.
pub(crate) fn to_cells(p: (f64, f64), origin: (f64, f64), resolution: f64) -> (f64, f64) {
    ((p.0 - origin.0) / resolution, (p.1 - origin.1) / resolution)
}

/// The centre of cell `(cx, cy)` in cell units.
pub(crate) fn centre(c: (usize, usize)) -> (f64, f64) {
    (c.0 as f64 + 0.5, c.1 as f64 + 0.5)
}

/// The cell containing the point `p` (cell units), unbounded.
pub(crate) fn cell_of(p: (f64, f64)) -> (i64, i64) {
    // `as` saturates, so points far away land far outside any grid.
    (p.0.floor() as i64, p.1.floor() as i64)
}

/// Calls `visit` with every cell that the segment `a`-`b` (cell units)
/// passes through, in order from `a`'s cell to `b`'s cell; stops early and
/// returns `false` as soon as `visit` does.
///
/// This is a supercover walk (Amanatides and Woo): where the segment passes
/// exactly through a cell corner, both cells beside the corner are visited
/// too, so a caller that rejects a blocked cell also rejects cutting a corner
/// between two blocked cells.
pub(crate) fn supercover(
    a: (f64, f64),
    b: (f64, f64),
    mut visit: impl FnMut(i64, i64) -> bool,
) -> bool {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return false;
    }
    let (mut cx, mut cy) = cell_of(a);
    let (ex, ey) = cell_of(b);
    if !visit(cx, cy) {
        return false;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let step_x: i64 = if dx > 0.0 {
        1
    } else if dx < 0.0 {
        -1
    } else {
        0
    };
    let step_y: i64 = if dy > 0.0 {
        1
    } else if dy < 0.0 {
        -1
    } else {
        0
    };
    let delta_x = if dx == 0.0 {
        f64::INFINITY
    } else {
        1.0 / dx.abs()
    };
    let delta_y = if dy == 0.0 {
        f64::INFINITY
    } else {
        1.0 / dy.abs()
    };
    let mut t_x = match step_x {
        1 => (cx as f64 + 1.0 - a.0) / dx,
        -1 => (a.0 - cx as f64) / -dx,
        _ => f64::INFINITY,
    };
    let mut t_y = match step_y {
        1 => (cy as f64 + 1.0 - a.1) / dy,
        -1 => (a.1 - cy as f64) / -dy,
        _ => f64::INFINITY,
    };
    // Each step moves one cell closer to the end cell in x or y (or both),
    // so this bounds the walk even if rounding made it miss the end cell.
    let max_steps = ex
        .abs_diff(cx)
        .saturating_add(ey.abs_diff(cy))
        .saturating_add(2);
    let mut steps = 0u64;
    const T_EPS: f64 = 1e-9;
    while (cx, cy) != (ex, ey) && steps < max_steps {
        steps += 1;
        let t = t_x.min(t_y);
        if t > 1.0 + T_EPS {
            break;
        }
        if (t_x - t_y).abs() <= T_EPS {
            // Through a corner: the two side cells, then the diagonal one.
            if !visit(cx + step_x, cy) || !visit(cx, cy + step_y) {
                return false;
            }
            cx += step_x;
            cy += step_y;
            t_x += delta_x;
            t_y += delta_y;
        } else if t_x < t_y {
            cx += step_x;
            t_x += delta_x;
        } else {
            cy += step_y;
            t_y += delta_y;
        }
        if !visit(cx, cy) {
            return false;
        }
    }
    true
}

/// Offsets `(dx, dy)` of every cell whose centre lies within `r_cells` of a
/// cell's centre (the cell itself included), nearest first.
pub(crate) fn disk_offsets(r_cells: f64) -> Vec<(i64, i64)> {
    if r_cells.is_nan() || r_cells < 0.0 || r_cells.is_infinite() {
        return vec![(0, 0)];
    }
    let n = (r_cells + RADIUS_EPS).floor() as i64;
    let lim = r_cells + RADIUS_EPS;
    let mut out = Vec::new();
    for dy in -n..=n {
        for dx in -n..=n {
            if ((dx * dx + dy * dy) as f64).sqrt() <= lim {
                out.push((dx, dy));
            }
        }
    }
    out.sort_by_key(|&(dx, dy)| (dx * dx + dy * dy, dy, dx));
    out
}

/// Distance from point `p` to segment `a`-`b`.
fn point_segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let (wx, wy) = (p.0 - a.0, p.1 - a.1);
    let len2 = vx * vx + vy * vy;
    let t = if len2 > 0.0 {
        ((wx * vx + wy * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (wx - t * vx).hypot(wy - t * vy)
}

/// Sets `mask` on every cell of a `width` x `height` grid whose centre lies
/// within `r_cells` of the segment `a`-`b` (cell units, exact distance), and
/// calls `newly` with the index of every cell it set that was not set before.
///
/// The segment is cut into pieces of about the disk's diameter, and each
/// piece only looks at the cells in its own bounding box, so the cost grows
/// with the length of the segment times the radius, not with the area of
/// its bounding box.
pub(crate) fn stamp_segment(
    mask: &mut [bool],
    width: usize,
    height: usize,
    a: (f64, f64),
    b: (f64, f64),
    r_cells: f64,
    mut newly: impl FnMut(usize),
) {
    if width == 0 || height == 0 || mask.len() != width * height {
        return;
    }
    if !(a.0.is_finite()
        && a.1.is_finite()
        && b.0.is_finite()
        && b.1.is_finite()
        && r_cells.is_finite())
    {
        return;
    }
    let r = r_cells.max(0.0);
    let lim = r + RADIUS_EPS;
    // Only the part of the segment near the grid can sweep a cell.
    let margin = lim + 1.0;
    let Some((a, b)) = clip(
        a,
        b,
        (-margin, -margin),
        (width as f64 + margin, height as f64 + margin),
    ) else {
        return;
    };
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let piece = (2.0 * r).max(2.0);
    let pieces = ((len / piece).ceil() as usize).max(1);
    for k in 0..pieces {
        let t0 = k as f64 / pieces as f64;
        let t1 = (k + 1) as f64 / pieces as f64;
        let p0 = (a.0 + (b.0 - a.0) * t0, a.1 + (b.1 - a.1) * t0);
        let p1 = if k + 1 == pieces {
            b
        } else {
            (a.0 + (b.0 - a.0) * t1, a.1 + (b.1 - a.1) * t1)
        };
        // Cells whose centre c + 0.5 lies in [min - lim, max + lim].
        let lo_x = (p0.0.min(p1.0) - lim - 0.5).ceil().max(0.0);
        let hi_x = (p0.0.max(p1.0) + lim - 0.5).floor().min(width as f64 - 1.0);
        let lo_y = (p0.1.min(p1.1) - lim - 0.5).ceil().max(0.0);
        let hi_y = (p0.1.max(p1.1) + lim - 0.5)
            .floor()
            .min(height as f64 - 1.0);
        if lo_x > hi_x || lo_y > hi_y {
            continue;
        }
        let (lo_x, hi_x, lo_y, hi_y) = (lo_x as usize, hi_x as usize, lo_y as usize, hi_y as usize);
        for cy in lo_y..=hi_y {
            for cx in lo_x..=hi_x {
                let i = cy * width + cx;
                if mask[i] {
                    continue;
                }
                if point_segment_distance(centre((cx, cy)), p0, p1) <= lim {
                    mask[i] = true;
                    newly(i);
                }
            }
        }
    }
}

/// The part of segment `a`-`b` inside the rectangle `lo`-`hi`
/// (Liang-Barsky), or `None` when no part is.
fn clip(
    a: (f64, f64),
    b: (f64, f64),
    lo: (f64, f64),
    hi: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - lo.0),
        (dx, hi.0 - a.0),
        (-dy, a.1 - lo.1),
        (dy, hi.1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| (a.0 + dx * t, a.1 + dy * t);
    Some((
        if t0 > 0.0 { at(t0) } else { a },
        if t1 < 1.0 { at(t1) } else { b },
    ))
}

/// Sets `mask` on every cell at `offsets` from cell `c` that lies in the
/// grid, and calls `newly` with the index of every cell it newly set.
pub(crate) fn stamp_offsets(
    mask: &mut [bool],
    width: usize,
    height: usize,
    c: (usize, usize),
    offsets: &[(i64, i64)],
    mut newly: impl FnMut(usize),
) {
    for &(dx, dy) in offsets {
        let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
        if x < 0 || y < 0 || x as usize >= width || y as usize >= height {
            continue;
        }
        let i = y as usize * width + x as usize;
        if !mask[i] {
            mask[i] = true;
            newly(i);
        }
    }
}

/// Every cell whose centre lies within the disk `offsets` of some cell of
/// `region` (the region itself included).
///
/// Only the region's boundary cells (those with a 4-neighbour outside it)
/// are stamped: a cell outside the region that is near some region cell is
/// as near a boundary cell, found by walking a monotone staircase from the
/// region cell towards it, so the result is exact.
pub(crate) fn dilate(
    region: &[bool],
    width: usize,
    height: usize,
    offsets: &[(i64, i64)],
) -> Vec<bool> {
    let mut out = region.to_vec();
    if region.len() != width * height {
        return out;
    }
    for cy in 0..height {
        for cx in 0..width {
            if !region[cy * width + cx] {
                continue;
            }
            let inside = |x: i64, y: i64| {
                x >= 0
                    && y >= 0
                    && (x as usize) < width
                    && (y as usize) < height
                    && region[y as usize * width + x as usize]
            };
            let (x, y) = (cx as i64, cy as i64);
            let boundary =
                !(inside(x - 1, y) && inside(x + 1, y) && inside(x, y - 1) && inside(x, y + 1));
            if boundary {
                stamp_offsets(&mut out, width, height, (cx, cy), offsets, |_| {});
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(a: (f64, f64), b: (f64, f64)) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        supercover(a, b, |x, y| {
            v.push((x, y));
            true
        });
        v
    }

    #[test]
    fn supercover_walks_rows_and_columns() {
        assert_eq!(
            cells((0.5, 0.5), (3.5, 0.5)),
            vec![(0, 0), (1, 0), (2, 0), (3, 0)]
        );
        assert_eq!(cells((0.5, 2.5), (0.5, 0.5)), vec![(0, 2), (0, 1), (0, 0)]);
        assert_eq!(cells((1.5, 1.5), (1.5, 1.5)), vec![(1, 1)]);
    }

    #[test]
    fn supercover_visits_both_cells_beside_a_corner() {
        let v = cells((0.5, 0.5), (1.5, 1.5));
        assert_eq!(v, vec![(0, 0), (1, 0), (0, 1), (1, 1)]);
    }

    #[test]
    fn supercover_finds_a_clipped_corner() {
        // From (0.1, 0.5) to (2.9, 1.6): passes through (1, 0) before rising.
        let v = cells((0.1, 0.5), (2.9, 1.6));
        assert!(v.contains(&(1, 0)) && v.contains(&(1, 1)) && v.contains(&(2, 1)));
        assert_eq!(v.first(), Some(&(0, 0)));
        assert_eq!(v.last(), Some(&(2, 1)));
    }

    #[test]
    fn supercover_stops_when_told() {
        let mut n = 0;
        let ok = supercover((0.5, 0.5), (9.5, 0.5), |x, _| {
            n += 1;
            x < 3
        });
        assert!(!ok);
        assert_eq!(n, 4);
        assert!(!supercover((f64::NAN, 0.0), (1.0, 1.0), |_, _| true));
    }

    #[test]
    fn disk_offsets_of_radius() {
        assert_eq!(disk_offsets(0.0), vec![(0, 0)]);
        assert_eq!(disk_offsets(1.0).len(), 5);
        assert_eq!(disk_offsets(1.25).len(), 5);
        assert_eq!(disk_offsets(2f64.sqrt()).len(), 9);
        assert_eq!(disk_offsets(f64::NAN), vec![(0, 0)]);
    }

    #[test]
    fn stamping_a_segment_matches_brute_force() {
        let (w, h) = (20, 15);
        let (a, b) = ((2.3, 3.1), (17.2, 11.7));
        let r = 1.7;
        let mut mask = vec![false; w * h];
        let mut count = 0;
        stamp_segment(&mut mask, w, h, a, b, r, |_| count += 1);
        let mut expect = 0;
        for cy in 0..h {
            for cx in 0..w {
                let inside = point_segment_distance(centre((cx, cy)), a, b) <= r + RADIUS_EPS;
                assert_eq!(mask[cy * w + cx], inside, "({cx},{cy})");
                expect += usize::from(inside);
            }
        }
        assert_eq!(count, expect);
        // Stamping again sets nothing new.
        stamp_segment(&mut mask, w, h, a, b, r, |_| panic!("set twice"));
    }

    #[test]
    fn stamping_clips_far_segments_to_the_grid() {
        let (w, h) = (10, 10);
        let mut mask = vec![false; w * h];
        // Light years long, through the grid's middle row: quick, and exact.
        stamp_segment(&mut mask, w, h, (-1e15, 5.5), (1e15, 5.5), 0.5, |_| {});
        for cy in 0..h {
            for cx in 0..w {
                assert_eq!(mask[cy * w + cx], cy == 5, "({cx},{cy})");
            }
        }
        let mut mask = vec![false; w * h];
        stamp_segment(&mut mask, w, h, (-1e15, 50.0), (1e15, 50.0), 0.5, |_| {
            panic!("far away")
        });
        stamp_segment(&mut mask, w, h, (20.0, -1e15), (20.0, 1e15), 1e300, |_| {});
        assert!(mask.iter().all(|&m| m));
        assert_eq!(
            clip((0.0, 0.0), (10.0, 0.0), (2.0, -1.0), (4.0, 1.0)),
            Some(((2.0, 0.0), (4.0, 0.0)))
        );
        assert_eq!(clip((0.0, 5.0), (10.0, 5.0), (2.0, -1.0), (4.0, 1.0)), None);
    }

    #[test]
    fn dilation_matches_brute_force() {
        let (w, h) = (12, 9);
        let mut region = vec![false; w * h];
        for (x, y) in [(3, 3), (4, 3), (5, 3), (4, 4), (4, 5), (9, 1), (10, 7)] {
            region[y * w + x] = true;
        }
        for r in [0.0, 1.0, 1.5, 2.3] {
            let offs = disk_offsets(r);
            let got = dilate(&region, w, h, &offs);
            for cy in 0..h {
                for cx in 0..w {
                    let near = (0..w * h).filter(|&i| region[i]).any(|i| {
                        let (rx, ry) = ((i % w) as f64, (i / w) as f64);
                        (rx - cx as f64).hypot(ry - cy as f64) <= r + RADIUS_EPS
                    });
                    assert_eq!(got[cy * w + cx], near, "r {r} ({cx},{cy})");
                }
            }
        }
    }
}
