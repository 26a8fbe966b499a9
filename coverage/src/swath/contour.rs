//! Laps: the closed curves at which the mower's centre keeps exactly the
//! clearance it needs, found with marching squares on the sample grid and
//! then made exact on the field.
//!
//! The reachable part of the lawn (for the mower's centre) is bounded by
//! such curves: one around the outside and one around every obstacle
//! inside. Driven, each sweeps the strip of lawn along its obstacle or
//! edge, which no line can sweep as closely.

use std::collections::HashMap;

use crate::field::{segment_is_clear, ClearanceField};

use super::samples::Samples;

/// How far above the level the contour is traced, metres: its vertices are
/// pushed to this clearance, so its segments keep the level between them.
pub(crate) const LIFT_M: f64 = 0.001;

/// Chords of a simplified lap stay within this of the traced curve, metres.
const SIMPLIFY_M: f64 = 0.004;

/// The closed contours that bound the reachable samples, at the clearance
/// `safe + LIFT_M`: each a loop of world points (the first not repeated at
/// the end). Their segments keep at least `level`.
pub(crate) fn contours(
    samples: &Samples,
    field: &dyn ClearanceField,
    level: f64,
    safe: f64,
) -> Vec<Vec<(f64, f64)>> {
    let target = safe + LIFT_M;
    let (nx, ny) = (samples.nx, samples.ny);
    if nx < 2 || ny < 2 || samples.reach.len() != nx * ny {
        return Vec::new();
    }
    // Unreachable samples count as blocked, so only the reachable part's
    // outline is traced; positive values are inside.
    let value = |i: usize| -> f64 {
        if samples.reach[i] {
            f64::from(samples.f[i]) - target
        } else {
            -1.0
        }
    };
    // Edge ids: 2 * i for the edge from sample i to i + 1 (horizontal),
    // 2 * i + 1 for i to i + nx (vertical). Going counter-clockwise round a
    // square, the curve (inside on its left) enters at an edge from an
    // inside corner to an outside one and leaves at an edge from an
    // outside corner to an inside one; `next[entry] = exit`, and the exit
    // of one square is the entry of its neighbour.
    let mut next: HashMap<usize, usize> = HashMap::new();
    let mut point: HashMap<usize, (f64, f64)> = HashMap::new();
    let cross = |e: usize| -> (f64, f64) {
        let a = e / 2;
        let b = if e.is_multiple_of(2) { a + 1 } else { a + nx };
        let (va, vb) = (value(a), value(b));
        let t = (va / (va - vb)).clamp(0.0, 1.0);
        let (pa, pb) = (samples.pos(a), samples.pos(b));
        (pa.0 + (pb.0 - pa.0) * t, pa.1 + (pb.1 - pa.1) * t)
    };
    for y in 0..ny - 1 {
        for x in 0..nx - 1 {
            let i00 = y * nx + x;
            let corners = [i00, i00 + 1, i00 + nx + 1, i00 + nx];
            let inside = corners.map(|c| value(c) > 0.0);
            if inside.iter().all(|&b| b) || inside.iter().all(|&b| !b) {
                continue;
            }
            // Bottom, right, top, left.
            let edges = [2 * i00, 2 * (i00 + 1) + 1, 2 * (i00 + nx), 2 * i00 + 1];
            let entries: Vec<usize> = (0..4)
                .filter(|&k| inside[k] && !inside[(k + 1) % 4])
                .collect();
            let exits: Vec<usize> = (0..4)
                .filter(|&k| !inside[k] && inside[(k + 1) % 4])
                .collect();
            let mut link = |from: usize, to: usize| {
                let (ef, et) = (edges[from], edges[to]);
                point.entry(ef).or_insert_with(|| cross(ef));
                point.entry(et).or_insert_with(|| cross(et));
                next.insert(ef, et);
            };
            if entries.len() == 1 && exits.len() == 1 {
                link(entries[0], exits[0]);
            } else {
                // A saddle: the centre decides whether the two inside
                // corners are joined across the square.
                let centre: f64 = corners.iter().map(|&c| value(c)).sum::<f64>() / 4.0;
                for &k in &entries {
                    let to = if centre > 0.0 {
                        (k + 1) % 4
                    } else {
                        (k + 3) % 4
                    };
                    link(k, to);
                }
            }
        }
    }
    // Chain the links into loops.
    let mut loops = Vec::new();
    let mut keys: Vec<usize> = next.keys().copied().collect();
    keys.sort_unstable();
    let mut used = std::collections::HashSet::new();
    for k in keys {
        if used.contains(&k) {
            continue;
        }
        let mut ring = Vec::new();
        let mut e = k;
        while used.insert(e) {
            if let Some(&p) = point.get(&e) {
                ring.push(p);
            }
            match next.get(&e) {
                Some(&n) => e = n,
                None => break,
            }
        }
        if ring.len() >= 3 {
            loops.push(ring);
        }
    }
    loops
        .into_iter()
        .filter_map(|l| refine(field, &l, level, safe))
        .collect()
}

/// Pushes `p` along the field's gradient until its clearance is `target`.
fn project(field: &dyn ClearanceField, p: (f64, f64), target: f64) -> (f64, f64) {
    let mut q = p;
    let e = 1e-4;
    for _ in 0..6 {
        let f = field.clearance(q);
        let err = target - f;
        if err.abs() < 1e-5 {
            break;
        }
        let gx = (field.clearance((q.0 + e, q.1)) - field.clearance((q.0 - e, q.1))) / (2.0 * e);
        let gy = (field.clearance((q.0, q.1 + e)) - field.clearance((q.0, q.1 - e))) / (2.0 * e);
        let g2 = gx * gx + gy * gy;
        if g2.is_nan() || g2 <= 0.25 {
            break;
        }
        q = (q.0 + err * gx / g2, q.1 + err * gy / g2);
    }
    q
}

/// The loop made exact: vertices on the lifted safe clearance, every
/// segment clear at `level` (split where it is not), then simplified.
/// `None` when it cannot be made clear.
fn refine(
    field: &dyn ClearanceField,
    raw: &[(f64, f64)],
    level: f64,
    safe: f64,
) -> Option<Vec<(f64, f64)>> {
    let target = safe + LIFT_M;
    let mut pts: Vec<(f64, f64)> = raw
        .iter()
        .map(|&p| project(field, p, target))
        .filter(|&p| field.clearance(p) >= level)
        .collect();
    pts.dedup_by(|a, b| crate::geom::norm(a.0 - b.0, a.1 - b.1) < 1e-6);
    if pts.len() < 3 {
        return None;
    }
    // Split segments that dip below the level, a few times at most.
    for _ in 0..4 {
        let n = pts.len();
        let mut out = Vec::with_capacity(n * 2);
        let mut changed = false;
        for k in 0..n {
            let (a, b) = (pts[k], pts[(k + 1) % n]);
            out.push(a);
            if !segment_is_clear(field, a, b, level) {
                let m = project(
                    field,
                    ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0),
                    target + LIFT_M,
                );
                if field.clearance(m) >= level {
                    out.push(m);
                    changed = true;
                }
            }
        }
        pts = out;
        if !changed {
            break;
        }
    }
    let n = pts.len();
    if (0..n).any(|k| !segment_is_clear(field, pts[k], pts[(k + 1) % n], level)) {
        return None;
    }
    Some(simplify_loop(field, &pts, level))
}

/// Douglas-Peucker on a closed loop: chords that stay within
/// [`SIMPLIFY_M`] of the points they replace and keep the level.
fn simplify_loop(field: &dyn ClearanceField, pts: &[(f64, f64)], level: f64) -> Vec<(f64, f64)> {
    let n = pts.len();
    if n <= 4 {
        return pts.to_vec();
    }
    // Split the loop at its first point and at the point farthest from it.
    let far = (1..n)
        .max_by(|&a, &b| {
            let d = |k: usize| crate::geom::norm(pts[k].0 - pts[0].0, pts[k].1 - pts[0].1);
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(n / 2);
    let mut keep = vec![false; n + 1];
    keep[0] = true;
    keep[far] = true;
    keep[n] = true;
    let at = |k: usize| pts[k % n];
    let mut stack = vec![(0usize, far), (far, n)];
    while let Some((i, j)) = stack.pop() {
        if j <= i + 1 {
            continue;
        }
        let (a, b) = (at(i), at(j));
        let mut worst = (0.0f64, i + 1);
        for k in i + 1..j {
            let d = crate::field::point_segment(at(k), a, b).0;
            if d > worst.0 {
                worst = (d, k);
            }
        }
        if worst.0 > SIMPLIFY_M || !segment_is_clear(field, a, b, level) {
            keep[worst.1] = true;
            stack.push((i, worst.1));
            stack.push((worst.1, j));
        }
    }
    (0..n).filter(|&k| keep[k]).map(|k| pts[k]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::RasterField;
    use tankerino_map::{Cell, GridMap};

    #[test]
    fn a_lawn_with_a_post_has_two_laps() {
        let mut m = GridMap::new(40, 30, 0.1, (0.0, 0.0), Cell::Free);
        for x in 18..22 {
            for y in 13..17 {
                m.set(x, y, Cell::Occupied);
            }
        }
        let f = RasterField::new(&m, 0.5);
        let level = 0.13;
        let mut s = Samples::new(&f, (0.05, 0.05), 0.1, 40, 30, level, level);
        s.reach = (0..s.f.len()).map(|i| s.valid(i)).collect();
        let start = s.attach(&f, (0.5, 0.5), 0.5).unwrap();
        s.flood(&f, start);
        let laps = contours(&s, &f, level, level);
        assert_eq!(laps.len(), 2, "{laps:?}");
        for lap in &laps {
            let n = lap.len();
            for k in 0..n {
                let (a, b) = (lap[k], lap[(k + 1) % n]);
                assert!(segment_is_clear(&f, a, b, level), "{a:?} {b:?}");
                let c = f.clearance(a);
                assert!((c - level).abs() < 0.01, "{a:?}: {c}");
            }
        }
        // The outer one is a rounded rectangle 0.13 m in from the edge:
        // about 2 (3.74 + 2.74) m round.
        let len = |l: &Vec<(f64, f64)>| {
            (0..l.len())
                .map(|k| {
                    let (a, b) = (l[k], l[(k + 1) % l.len()]);
                    crate::geom::norm(a.0 - b.0, a.1 - b.1)
                })
                .sum::<f64>()
        };
        let mut lens: Vec<f64> = laps.iter().map(len).collect();
        lens.sort_by(f64::total_cmp);
        assert!((lens[1] - 12.96).abs() < 0.1, "{lens:?}");
        // The inner one: a 0.4 m square grown by 0.13 m with round corners.
        let inner = 4.0 * 0.4 + 2.0 * std::f64::consts::PI * 0.13;
        assert!((lens[0] - inner).abs() < 0.05, "{lens:?}");
    }
}
