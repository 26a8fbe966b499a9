//! Lawns given as polygons: the vector gardens of `shared/maps/gardens`
//! (a perimeter, obstacle polygons and a start point, in metres), their
//! exact [`PolygonField`], and their rasterization to a [`GridMap`].
//!
//! A polygon lawn is what a mower that recorded its perimeter by RTK GPS
//! knows, and what the CaSSAndRA planner (the peer of the benchmark)
//! plans on; the `swath` planner plans on it exactly, without the half
//! cell of uncertainty a raster adds at every edge.
//!
//! The JSON format:
//!
//! ```json
//! { "name": "backyard", "perimeter": [[0, 0], [20, 0], [20, 12], [0, 12]],
//!   "obstacles": [[[5, 5], [6, 5], [6, 6]]], "start": [0.3, 0.3] }
//! ```
//!
//! Other fields are ignored. The lawn is inside the perimeter and outside
//! every obstacle (obstacles may overlap each other and the perimeter).

use serde::Deserialize;
use tankerino_map::{Cell, GridMap};
use thiserror::Error;

use super::field::{segment_segment, ClearanceField, Nearest, Rect, SegmentIndex, TRACE_STEP_M};

/// The most vertices a garden may have in all (a hostile file stays small).
pub const MAX_VERTICES: usize = 1_000_000;

/// Why a garden could not be read.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum GardenError {
    /// The text is not the garden JSON.
    #[error("bad garden JSON: {0}")]
    Json(String),
    /// A polygon has fewer than three vertices.
    #[error("{0} has fewer than 3 vertices")]
    TooFewVertices(String),
    /// A coordinate is not a finite number.
    #[error("{0} has a coordinate that is not a finite number")]
    NotFinite(String),
    /// More than [`MAX_VERTICES`] vertices.
    #[error("garden has more than {MAX_VERTICES} vertices")]
    TooLarge,
    /// The resolution asked of [`Garden::rasterize`] is not positive, or the
    /// raster would have more than the given number of cells.
    #[error("cannot rasterize at {resolution_m} m: {reason}")]
    Raster {
        /// The resolution asked for, metres.
        resolution_m: f64,
        /// What is wrong with it.
        reason: String,
    },
}

/// How many cells across a cut width the grid planners plan a polygon
/// garden with ([`Garden::grid_planner_resolution`]).
pub const GRID_CELLS_PER_CUT: f64 = 5.0;

/// A lawn as polygons, metres in the world frame.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Garden {
    /// The garden's name.
    #[serde(default)]
    pub name: String,
    /// The lawn's outline.
    pub perimeter: Vec<(f64, f64)>,
    /// Areas inside the perimeter that are not lawn.
    #[serde(default)]
    pub obstacles: Vec<Vec<(f64, f64)>>,
    /// Where the mower starts, if the file says.
    #[serde(default)]
    pub start: Option<(f64, f64)>,
}

impl Garden {
    /// Parses and checks the garden JSON.
    pub fn from_json(text: &str) -> Result<Self, GardenError> {
        let g: Garden = serde_json::from_str(text).map_err(|e| GardenError::Json(e.to_string()))?;
        g.check()?;
        Ok(g)
    }

    /// Checks the polygons: at least three vertices each, finite
    /// coordinates, at most [`MAX_VERTICES`] in all.
    pub fn check(&self) -> Result<(), GardenError> {
        let total: usize =
            self.perimeter.len() + self.obstacles.iter().map(Vec::len).sum::<usize>();
        if total > MAX_VERTICES {
            return Err(GardenError::TooLarge);
        }
        let rings = std::iter::once(("the perimeter".to_string(), &self.perimeter)).chain(
            self.obstacles
                .iter()
                .enumerate()
                .map(|(i, o)| (format!("obstacle {i}"), o)),
        );
        for (name, ring) in rings {
            if ring.len() < 3 {
                return Err(GardenError::TooFewVertices(name));
            }
            if ring.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
                return Err(GardenError::NotFinite(name));
            }
        }
        if let Some(s) = self.start {
            if !(s.0.is_finite() && s.1.is_finite()) {
                return Err(GardenError::NotFinite("the start".into()));
            }
        }
        Ok(())
    }

    /// The exact clearance field of the lawn, exact below `exact_below` m.
    pub fn field(&self, exact_below: f64) -> PolygonField {
        PolygonField::new(self, exact_below)
    }

    /// The cell size the grid planners (`grid`, `estar`) plan a polygon
    /// garden on: at most `resolution`, and at most a fifth of the cut
    /// width ([`GRID_CELLS_PER_CUT`]). On the conservative raster
    /// ([`Garden::rasterize`]) the cells blocked round an edge and the
    /// cell the centre keeps to cost up to a cell each of the lawn beside
    /// every edge, so the cells must be small beside the cut.
    pub fn grid_planner_resolution(resolution: f64, cut_width: f64) -> f64 {
        resolution.min(cut_width / GRID_CELLS_PER_CUT)
    }

    /// The lawn as a grid of `resolution`-metre cells aligned with the
    /// world origin, covering the perimeter. A cell is free when all of its
    /// square is lawn, so no part of an obstacle lies in a free cell. At most
    /// `max_cells` cells.
    pub fn rasterize(&self, resolution: f64, max_cells: usize) -> Result<GridMap, GardenError> {
        let bad = |reason: &str| GardenError::Raster {
            resolution_m: resolution,
            reason: reason.to_string(),
        };
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(bad("not a positive number"));
        }
        self.check()?;
        let field = self.field(resolution);
        let b = field.bounds();
        let x0 = (b.min.0 / resolution).floor();
        let y0 = (b.min.1 / resolution).floor();
        let w = ((b.max.0 / resolution).ceil() - x0).max(1.0);
        let h = ((b.max.1 / resolution).ceil() - y0).max(1.0);
        if w * h > max_cells as f64 {
            return Err(bad("too many cells"));
        }
        let (w, h) = (w as usize, h as usize);
        let origin = (x0 * resolution, y0 * resolution);
        let mut map = GridMap::new(w, h, resolution, origin, Cell::Occupied);
        let half = resolution / 2.0;
        for cy in 0..h {
            for cx in 0..w {
                let c = map.cell_center(cx as i64, cy as i64);
                if field.is_lawn(c) && !field.crosses_square(c, half) {
                    map.set(cx, cy, Cell::Free);
                }
            }
        }
        Ok(map)
    }
}

/// An edge of a garden's polygons and the ring it belongs to.
type Edge = ((f64, f64), (f64, f64), u32);

/// The exact clearance field of a [`Garden`]: the distance from a lawn
/// point to the nearest edge of the perimeter or of an obstacle, 0 off
/// the lawn.
#[derive(Clone, Debug)]
pub struct PolygonField {
    /// Every edge, with the ring (0: perimeter, 1..: obstacles) it belongs to.
    edges: Vec<Edge>,
    rings: usize,
    index: SegmentIndex,
    /// Edges by horizontal band, for the inside test.
    band_y0: f64,
    band: f64,
    bands: Vec<Vec<u32>>,
    bounds: Rect,
    exact_below: f64,
}

impl PolygonField {
    /// The field of `garden`, exact below `exact_below` metres.
    pub fn new(garden: &Garden, exact_below: f64) -> Self {
        let mut edges = Vec::new();
        let rings: Vec<&Vec<(f64, f64)>> = std::iter::once(&garden.perimeter)
            .chain(garden.obstacles.iter())
            .collect();
        for (r, ring) in rings.iter().enumerate() {
            let finite: Vec<(f64, f64)> = ring
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            for k in 0..finite.len() {
                let (a, b) = (finite[k], finite[(k + 1) % finite.len()]);
                if a != b {
                    edges.push((a, b, r as u32));
                }
            }
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(p, _, r) in &edges {
            if r == 0 {
                x0 = x0.min(p.0);
                y0 = y0.min(p.1);
                x1 = x1.max(p.0);
                y1 = y1.max(p.1);
            }
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        let span = (x1 - x0).max(y1 - y0).max(1e-3);
        let bucket = (span / 256.0).clamp(0.25, 4.0);
        let exact_below = if exact_below.is_finite() {
            exact_below.max(1e-3)
        } else {
            1.0
        };
        let index = SegmentIndex::new(
            edges.iter().map(|&(a, b, _)| (a, b)).collect(),
            bucket,
            exact_below,
        );
        let band = bucket;
        let nb = ((y1 - y0) / band).floor() as usize + 1;
        let mut bands = vec![Vec::new(); nb];
        for (k, &(a, b, _)) in edges.iter().enumerate() {
            let lo = ((a.1.min(b.1) - y0) / band).floor().max(0.0) as usize;
            let hi = (((a.1.max(b.1) - y0) / band).floor().max(0.0) as usize).min(nb - 1);
            for list in bands.iter_mut().take(hi + 1).skip(lo.min(nb - 1)) {
                list.push(k as u32);
            }
        }
        Self {
            edges,
            rings: rings.len(),
            index,
            band_y0: y0,
            band,
            bands,
            bounds: Rect {
                min: (x0, y0),
                max: (x1, y1),
            },
            exact_below,
        }
    }

    /// Whether `p` is lawn: inside the perimeter and inside no obstacle
    /// (crossings of a ray towards +x, counted ring by ring).
    pub fn is_lawn(&self, p: (f64, f64)) -> bool {
        if !self.bounds.contains(p) {
            return false;
        }
        let b = ((p.1 - self.band_y0) / self.band).floor();
        let Some(list) = (b >= 0.0).then(|| self.bands.get(b as usize)).flatten() else {
            return false;
        };
        // The band's edges are in ring order: count crossings ring by ring.
        let mut inside_perimeter = false;
        let mut ring = u32::MAX;
        let mut odd = false;
        for &k in list {
            let (a, q, r) = self.edges[k as usize];
            if r != ring {
                if odd && ring != 0 && ring != u32::MAX {
                    return false;
                }
                if ring == 0 {
                    inside_perimeter = odd;
                }
                ring = r;
                odd = false;
            }
            if (a.1 > p.1) != (q.1 > p.1) {
                let x = a.0 + (p.1 - a.1) * (q.0 - a.0) / (q.1 - a.1);
                if x > p.0 {
                    odd = !odd;
                }
            }
        }
        if ring == 0 {
            inside_perimeter = odd;
        } else if odd && ring != u32::MAX {
            return false;
        }
        inside_perimeter && self.rings > 0
    }
}

impl PolygonField {
    /// Whether an edge passes through the open square of half-width `half`
    /// centred on `c` (an edge that only touches its rim does not).
    fn crosses_square(&self, c: (f64, f64), half: f64) -> bool {
        let lo = (c.0 - half + 1e-9, c.1 - half + 1e-9);
        let hi = (c.0 + half - 1e-9, c.1 + half - 1e-9);
        self.index
            .any_near(c, half * std::f64::consts::SQRT_2, |a, b| {
                // Liang-Barsky: does any part of a-b lie inside lo-hi?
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
                            return false;
                        }
                    } else if p < 0.0 {
                        t0 = t0.max(q / p);
                    } else {
                        t1 = t1.min(q / p);
                    }
                }
                t0 <= t1
            })
    }
}

impl ClearanceField for PolygonField {
    fn clearance(&self, p: (f64, f64)) -> f64 {
        if !p.0.is_finite() || !p.1.is_finite() || !self.is_lawn(p) {
            return 0.0;
        }
        self.index.distance(p, self.exact_below)
    }

    fn nearest(&self, p: (f64, f64)) -> Option<Nearest> {
        if !p.0.is_finite() || !p.1.is_finite() || !self.is_lawn(p) {
            return None;
        }
        let (k, d, at) = self.index.nearest(p, self.exact_below)?;
        let (a, b) = self.index.segments()[k];
        let end = |q: (f64, f64)| crate::geom::norm(q.0 - at.0, q.1 - at.1) < 1e-9;
        Some(Nearest {
            distance: d,
            point: at,
            corner: end(a) || end(b),
        })
    }

    fn segment_clear(&self, a: (f64, f64), b: (f64, f64), level: f64) -> bool {
        // Both ends on the lawn, and no edge nearer the segment than the
        // level (an edge that crossed it would be at distance 0): chunk by
        // chunk, the edges near each.
        if !(self.is_lawn(a) && self.is_lawn(b)) {
            return false;
        }
        let hard = level - TRACE_STEP_M;
        let len = crate::geom::norm(b.0 - a.0, b.1 - a.1);
        let pieces = ((len / 1.0).ceil() as usize).max(1);
        for k in 0..pieces {
            let t0 = k as f64 / pieces as f64;
            let t1 = (k + 1) as f64 / pieces as f64;
            let p = (a.0 + (b.0 - a.0) * t0, a.1 + (b.1 - a.1) * t0);
            let q = (a.0 + (b.0 - a.0) * t1, a.1 + (b.1 - a.1) * t1);
            let m = ((p.0 + q.0) / 2.0, (p.1 + q.1) / 2.0);
            let radius = len / pieces as f64 / 2.0 + hard.max(0.0);
            if self
                .index
                .any_near(m, radius, |c, d| segment_segment(p, q, c, d) < hard)
            {
                return false;
            }
        }
        true
    }

    fn exact_below(&self) -> f64 {
        self.exact_below
    }

    fn bounds(&self) -> Rect {
        self.bounds
    }

    fn skip(&self, p: (f64, f64), level: f64) -> f64 {
        if !(p.0.is_finite() && p.1.is_finite()) {
            return 0.0;
        }
        if self.is_lawn(p) {
            (level - self.clearance(p)).max(0.0)
        } else {
            // Back onto the lawn first: at least the distance to its edge.
            let out = self.index.distance(p, 1e6).max(self.bounds.distance(p));
            out + level.max(0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const JSON: &str = r#"{"name": "t", "width_m": 10, "perimeter": [[0,0],[10,0],[10,6],[0,6]],
        "obstacles": [[[2,2],[4,2],[4,4],[2,4]], [[3,3],[5,3],[5,5],[3,5]]], "start": [0.3, 0.3]}"#;

    #[test]
    fn parses_and_measures_distances() {
        let g = Garden::from_json(JSON).unwrap();
        assert_eq!(g.name, "t");
        assert_eq!(g.start, Some((0.3, 0.3)));
        let f = g.field(1.0);
        assert!((f.clearance((1.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((f.clearance((0.3, 3.0)) - 0.3).abs() < 1e-12);
        assert!((f.clearance((1.5, 3.0)) - 0.5).abs() < 1e-12);
        // Inside an obstacle, inside their overlap, and outside.
        assert_eq!(f.clearance((2.5, 2.5)), 0.0);
        assert_eq!(f.clearance((3.5, 3.5)), 0.0);
        assert_eq!(f.clearance((4.5, 4.5)), 0.0);
        assert_eq!(f.clearance((11.0, 3.0)), 0.0);
        // Far from everything: a lower bound at least the limit.
        assert!(f.clearance((8.0, 3.0)) >= 1.0);
        assert!(f.skip((3.5, 3.5), 0.2) >= 0.7 - 1e-9);
        assert!(f.skip((-1.0, 3.0), 0.2) >= 1.2 - 1e-9);
    }

    #[test]
    fn bad_gardens_are_refused() {
        assert!(matches!(Garden::from_json("{"), Err(GardenError::Json(_))));
        assert!(matches!(
            Garden::from_json(r#"{"perimeter": [[0,0],[1,0]]}"#),
            Err(GardenError::TooFewVertices(_))
        ));
        let g = Garden::from_json(r#"{"perimeter": [[0,0],[1,0],[1,1]]}"#).unwrap();
        assert!(g.obstacles.is_empty() && g.start.is_none());
        assert!(matches!(
            g.rasterize(0.0, 100),
            Err(GardenError::Raster { .. })
        ));
        assert!(matches!(
            g.rasterize(1e-4, 100),
            Err(GardenError::Raster { .. })
        ));
    }

    #[test]
    fn rasterized_free_cells_are_all_lawn() {
        let g = Garden::from_json(JSON).unwrap();
        let m = g.rasterize(0.1, 1 << 20).unwrap();
        assert_eq!((m.width(), m.height()), (100, 60));
        let f = g.field(1.0);
        let mut free = 0;
        for cy in 0..m.height() {
            for cx in 0..m.width() {
                if m.get(cx as i64, cy as i64) == Cell::Free {
                    free += 1;
                    let c = m.cell_center(cx as i64, cy as i64);
                    assert!(f.clearance(c) >= 0.05 - 1e-9, "{c:?}");
                }
            }
        }
        // 60 m2 of lawn less the 7 m2 of the two overlapping obstacles.
        assert_eq!(free, 6000 - 700);
    }
}
