//! A signed distance field of the garden: for any point, how far it is to
//! the nearest surface of an obstacle or of the lawn's edge, negative
//! inside solid ground. It is the map the particle filter weighs range
//! readings against (the "likelihood field" of Thrun et al., Probabilistic
//! Robotics, 6.4, made signed so that a beam ending deep inside a hedge is
//! as unlikely as one ending in open lawn), and its ray casting by sphere
//! tracing tells where a beam would have hit.
//!
//! Every cell of the map that is not free lawn is solid, and so is
//! everything outside the map, as in the simulated world. The field is
//! sampled finer than the map (by default four samples per cell edge, so
//! surfaces sit within about a centimetre) and padded beyond the map by
//! the longest sensor range, so any beam endpoint has a value.

use tankerino_map::{distance_to_mask, Cell, GridMap};

/// Samples in the field are capped at this many; a larger map is sampled
/// more coarsely.
pub const MAX_SAMPLES: usize = 8_000_000;

/// Why a field could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// The map has no cells or a resolution that is not a positive number.
    #[error("the map has no usable size or resolution")]
    BadMap,
    /// Even one sample per cell would exceed [`MAX_SAMPLES`].
    #[error("the map is too large for a distance field ({0} samples)")]
    TooLarge(usize),
}

/// The signed distance field of a map.
#[derive(Clone, Debug)]
pub struct DistanceField {
    width: usize,
    height: usize,
    step: f64,
    origin: (f64, f64),
    /// Signed distance per sample, centimetres (clamped to plus or minus
    /// 1.27 m: beyond that every beam's likelihood is at its floor anyway),
    /// row by row from the bottom. One byte a sample keeps the field in
    /// the cache: its lookups are most of the filter's work.
    cm: Vec<i8>,
}

/// Largest distance stored, metres.
const CLAMP_M: f64 = 1.27;
/// Value of points off the field: solid, far from any surface, metres.
const OFF_FIELD_M: f32 = -1.27;

impl DistanceField {
    /// The field of `map`, `subdivision` samples per cell edge (at least 1),
    /// padded by `pad_m` metres of solid ground on every side.
    pub fn new(map: &GridMap, subdivision: usize, pad_m: f64) -> Result<Self, FieldError> {
        Self::with_limit(map, subdivision, pad_m, MAX_SAMPLES)
    }

    fn with_limit(
        map: &GridMap,
        subdivision: usize,
        pad_m: f64,
        max_samples: usize,
    ) -> Result<Self, FieldError> {
        let res = map.resolution();
        if map.width() == 0 || map.height() == 0 || !(res.is_finite() && res > 0.0) {
            return Err(FieldError::BadMap);
        }
        let pad_cells = (pad_m.max(0.0) / res).ceil() as usize;
        let (gw, gh) = (map.width() + 2 * pad_cells, map.height() + 2 * pad_cells);
        let mut k = subdivision.max(1);
        while k > 1 && (gw * k).saturating_mul(gh * k) > max_samples {
            k -= 1;
        }
        let (w, h) = (gw * k, gh * k);
        if w.saturating_mul(h) > max_samples {
            return Err(FieldError::TooLarge(w.saturating_mul(h)));
        }
        let step = res / k as f64;
        let origin = (
            map.origin().0 - pad_cells as f64 * res,
            map.origin().1 - pad_cells as f64 * res,
        );
        // Solid samples: those inside a non-free map cell, or off the map.
        let mut solid = vec![false; w * h];
        for sy in 0..h {
            let cy = (sy / k) as i64 - pad_cells as i64;
            for sx in 0..w {
                let cx = (sx / k) as i64 - pad_cells as i64;
                solid[sy * w + sx] = map.get(cx, cy) != Cell::Free;
            }
        }
        // Surface samples: solid ones with a free 4-neighbour.
        let mut surface = vec![false; w * h];
        for sy in 0..h {
            for sx in 0..w {
                let i = sy * w + sx;
                if !solid[i] {
                    continue;
                }
                let free = |x: usize, y: usize| !solid[y * w + x];
                surface[i] = (sx > 0 && free(sx - 1, sy))
                    || (sx + 1 < w && free(sx + 1, sy))
                    || (sy > 0 && free(sx, sy - 1))
                    || (sy + 1 < h && free(sx, sy + 1));
            }
        }
        let d = distance_to_mask(&surface, w, h, false);
        // The surface itself lies half a sample from a surface sample's centre.
        let cm = d
            .iter()
            .zip(&solid)
            .map(|(&cells, &s)| {
                let signed = match (cells.is_finite(), s) {
                    (false, false) => CLAMP_M,
                    (false, true) => -CLAMP_M,
                    (true, false) => (cells - 0.5).max(0.0) * step,
                    (true, true) => -(cells + 0.5) * step,
                };
                (signed.clamp(-CLAMP_M, CLAMP_M) * 100.0).round() as i8
            })
            .collect();
        Ok(Self {
            width: w,
            height: h,
            step,
            origin,
            cm,
        })
    }

    /// Distance between samples, metres.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// Samples per row and rows.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The field's extent, `((x0, y0), (x1, y1))`, metres.
    pub fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let (x0, y0) = self.origin;
        (
            (x0, y0),
            (
                x0 + self.width as f64 * self.step,
                y0 + self.height as f64 * self.step,
            ),
        )
    }

    /// Signed distance from `(x, y)` to the nearest surface, metres:
    /// positive on free lawn, negative inside solid ground and off the field.
    #[inline]
    pub fn distance(&self, x: f64, y: f64) -> f32 {
        let fx = (x - self.origin.0) / self.step;
        let fy = (y - self.origin.1) / self.step;
        if !(fx >= 0.0 && fy >= 0.0) {
            return OFF_FIELD_M;
        }
        let (sx, sy) = (fx as usize, fy as usize);
        if sx >= self.width || sy >= self.height {
            return OFF_FIELD_M;
        }
        f32::from(self.cm[sy * self.width + sx]) * 0.01
    }

    /// Whether the ray from `(x, y)` along the unit vector `(dx, dy)` meets
    /// a surface within `max`: a coarse sphere trace (steps of at least
    /// 3 cm), enough to tell whether a beam should have had an echo.
    #[inline]
    pub fn hits_within(&self, x: f64, y: f64, dx: f64, dy: f64, max: f64) -> bool {
        let mut t = 0.0;
        for _ in 0..128 {
            let d = f64::from(self.distance(x + dx * t, y + dy * t));
            if d <= 0.005 {
                return true;
            }
            t += d.max(0.03);
            if t > max {
                return false;
            }
        }
        false
    }

    /// Distance along the ray from `(x, y)` at `angle` to the first surface,
    /// by sphere tracing; `None` when nothing is hit within `max`. A ray
    /// that starts inside solid ground hits at once.
    pub fn raycast(&self, x: f64, y: f64, angle: f64, max: f64) -> Option<f64> {
        let (s, c) = angle.sin_cos();
        let min_step = self.step * 0.5;
        let mut t = 0.0;
        for _ in 0..256 {
            let d = f64::from(self.distance(x + c * t, y + s * t));
            if d <= min_step * 0.5 {
                return (t <= max).then_some(t);
            }
            t += d.max(min_step);
            if t > max {
                return None;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walled() -> GridMap {
        // A 4 m x 2 m lawn with a post at cell (20, 10) = [2.0, 2.1] x [1.0, 1.1].
        let mut m = GridMap::new(40, 20, 0.1, (0.0, 0.0), Cell::Free);
        m.set(20, 10, Cell::Occupied);
        m
    }

    #[test]
    fn distances_are_signed_and_surfaces_sharp() {
        let f = DistanceField::new(&walled(), 4, 1.0).unwrap();
        // 0.5 m from the west edge of the map (x = 0).
        assert!((f.distance(0.5, 0.55) - 0.5).abs() < 0.015);
        // 0.3 m south of the post's south face, nearer than any edge.
        assert!((f.distance(2.05, 0.7) - 0.3).abs() < 0.015);
        // Inside the post and beyond the map: solid.
        assert!(f.distance(2.05, 1.05) < 0.0);
        assert!(f.distance(-0.3, 1.0) < 0.0);
        assert!(f.distance(-50.0, 1.0) < 0.0);
        assert!(f.distance(f64::NAN, 1.0) < 0.0);
    }

    #[test]
    fn sphere_tracing_finds_the_first_surface() {
        let f = DistanceField::new(&walled(), 4, 1.0).unwrap();
        let d = f.raycast(0.5, 1.05, 0.0, 4.0).unwrap();
        assert!((d - 1.5).abs() < 0.015, "{d}");
        let d = f.raycast(0.5, 0.55, 0.0, 4.0).unwrap();
        assert!((d - 3.5).abs() < 0.015, "{d}");
        assert_eq!(f.raycast(0.5, 0.55, 0.0, 3.0), None);
        assert_eq!(f.raycast(2.05, 1.05, 1.0, 3.0), Some(0.0));
        assert!(f.hits_within(0.5, 1.05, 1.0, 0.0, 1.6));
        assert!(!f.hits_within(0.5, 1.05, 1.0, 0.0, 1.4));
        assert!(!f.hits_within(0.5, 0.55, 1.0, 0.0, 3.4));
    }

    #[test]
    fn huge_maps_are_sampled_coarser_or_refused() {
        let m = GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free);
        let f = DistanceField::with_limit(&m, 4, 0.0, 50_000).unwrap();
        assert!((f.step() - 0.05).abs() < 1e-12 && f.size() == (200, 200));
        assert!(matches!(
            DistanceField::with_limit(&m, 4, 0.0, 5_000),
            Err(FieldError::TooLarge(10_000))
        ));
        let m = GridMap::new(0, 4, 0.1, (0.0, 0.0), Cell::Free);
        assert_eq!(
            DistanceField::new(&m, 4, 0.0).unwrap_err(),
            FieldError::BadMap
        );
    }
}
