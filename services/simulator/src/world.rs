//! The true garden the simulated robot lives in.

use tankerino_map::{Cell, GridMap};
use tankerino_model::angle::wrap;

/// The ground-truth garden: a grid where non-free cells are solid.
pub struct World {
    map: GridMap,
}

impl World {
    /// A world whose obstacles are the non-free cells of `map`.
    pub fn new(map: GridMap) -> Self {
        Self { map }
    }

    /// The underlying grid.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// Whether world point `(x, y)` is inside a solid cell (or off the map).
    pub fn is_solid(&self, x: f64, y: f64) -> bool {
        let (cx, cy) = self.map.world_to_cell(x, y);
        self.map.get(cx, cy) != Cell::Free
    }

    /// Distance from `(x, y)` to the centre of the nearest solid cell,
    /// looking no further than `max` metres (returns `max` if none closer).
    pub fn clearance(&self, x: f64, y: f64, max: f64) -> f64 {
        let res = self.map.resolution();
        let (cx, cy) = self.map.world_to_cell(x, y);
        let reach = (max / res).ceil() as i64 + 1;
        let mut best = max;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (nx, ny) = (cx + dx, cy + dy);
                if self.map.get(nx, ny) != Cell::Free {
                    let (px, py) = self.map.cell_center(nx, ny);
                    best = best.min((px - x).hypot(py - y));
                }
            }
        }
        best
    }

    /// Distance along the ray from `(x, y)` at heading `angle` to the first
    /// solid cell, marched in steps of 1 cm and refined by bisection to
    /// under a millimetre, or `None` beyond `max_range`.
    pub fn raycast(&self, x: f64, y: f64, angle: f64, max_range: f64) -> Option<f64> {
        let (dx, dy) = (angle.cos(), angle.sin());
        let step = 0.01;
        let mut d = 0.0;
        while d <= max_range {
            if self.is_solid(x + dx * d, y + dy * d) {
                if d == 0.0 {
                    return Some(0.0);
                }
                // The edge lies in (d - step, d]: halve it down to 0.6 mm.
                let (mut lo, mut hi) = (d - step, d);
                for _ in 0..4 {
                    let mid = (lo + hi) / 2.0;
                    if self.is_solid(x + dx * mid, y + dy * mid) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some(hi).filter(|&r| r <= max_range);
            }
            d += step;
        }
        None
    }
}

impl World {
    /// Distance from `(x, y)` to the nearest solid point inside the cone of
    /// half angle `half_cone` around `angle`, or `None` beyond `max_range`:
    /// what an ultrasonic sensor's first echo measures. Exact for the
    /// grid's square cells: the nearest point of a cell lies either inside
    /// the cone (found by scanning the cells in the cone's reach) or on one
    /// of its edges (found by casting along them).
    pub fn cone_range(
        &self,
        x: f64,
        y: f64,
        angle: f64,
        half_cone: f64,
        max_range: f64,
    ) -> Option<f64> {
        let mut best = [angle - half_cone, angle, angle + half_cone]
            .iter()
            .filter_map(|&a| self.raycast(x, y, a, max_range))
            .fold(f64::INFINITY, f64::min);
        if best == 0.0 || half_cone <= 0.0 {
            return best.is_finite().then_some(best);
        }
        let reach = best.min(max_range);
        let res = self.map.resolution();
        let (ox, oy) = self.map.origin();
        // The cone's bounding box: its apex, the ends of its edges, and
        // the circle's extreme points that lie inside the cone.
        let mut xs = vec![x];
        let mut ys = vec![y];
        for a in [angle - half_cone, angle + half_cone] {
            xs.push(x + reach * a.cos());
            ys.push(y + reach * a.sin());
        }
        for (k, (dx, dy)) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
            .into_iter()
            .enumerate()
        {
            let a = k as f64 * std::f64::consts::FRAC_PI_2;
            if wrap(a - angle).abs() <= half_cone {
                xs.push(x + reach * dx);
                ys.push(y + reach * dy);
            }
        }
        let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (cx0, cy0) = self.map.world_to_cell(lo(&xs), lo(&ys));
        let (cx1, cy1) = self.map.world_to_cell(hi(&xs), hi(&ys));
        for cy in cy0..=cy1 {
            for cx in cx0..=cx1 {
                if self.map.get(cx, cy) == Cell::Free {
                    continue;
                }
                let (x0, y0) = (ox + cx as f64 * res, oy + cy as f64 * res);
                let (px, py) = (x.clamp(x0, x0 + res), y.clamp(y0, y0 + res));
                let d = (px - x).hypot(py - y);
                if d >= best {
                    continue;
                }
                if d == 0.0 || wrap((py - y).atan2(px - x) - angle).abs() <= half_cone {
                    best = d;
                }
            }
        }
        (best <= max_range).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raycast_and_clearance_see_a_wall() {
        let mut m = GridMap::new(40, 10, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..10 {
            m.set(30, y, Cell::Occupied);
        }
        let w = World::new(m);
        let d = w.raycast(1.0, 0.5, 0.0, 4.0).unwrap();
        assert!((d - 2.0).abs() < 0.001, "{d}");
        let d = w.raycast(1.0, 0.5, 0.1, 4.0).unwrap();
        assert!((d - 2.0 / 0.1f64.cos()).abs() < 0.001, "{d}");
        assert!(w
            .raycast(1.0, 0.5, std::f64::consts::PI / 2.0, 0.3)
            .is_none());
        assert!((w.clearance(2.75, 0.55, 1.0) - 0.3).abs() < 1e-9);
        assert!(w.is_solid(3.05, 0.5) && w.is_solid(-0.01, 0.5));
    }

    #[test]
    fn a_cone_sees_the_nearest_corner_its_rays_would_miss() {
        let mut m = GridMap::new(60, 60, 0.1, (0.0, 0.0), Cell::Free);
        // A single post at [3.0, 3.1] x [3.3, 3.4], seen from (1.0, 3.0)
        // looking east: its nearest corner (3.0, 3.3) is 8.5 degrees off the
        // axis, and the cone's edge (12 degrees) passes above it.
        m.set(30, 33, Cell::Occupied);
        let w = World::new(m);
        let h = 0.21;
        assert_eq!(w.raycast(1.0, 3.0, h, 2.5), None);
        assert_eq!(w.raycast(1.0, 3.0, 0.0, 2.5), None);
        let d = w.cone_range(1.0, 3.0, 0.0, h, 2.5).unwrap();
        assert!((d - 2.0f64.hypot(0.3)).abs() < 1e-9, "{d}");
        // Beyond the range: nothing; a zero cone is the axis ray.
        assert_eq!(w.cone_range(1.0, 3.0, 0.0, h, 1.9), None);
        assert_eq!(w.cone_range(1.0, 3.0, 0.0, 0.0, 1.9), None);
        let d = w.cone_range(1.0, 0.5, 0.0, h, 9.0).unwrap();
        assert!(
            (d - 0.5 / h.sin()).abs() < 0.002,
            "the edge ray meets the map's south edge: {d}"
        );
    }
}
