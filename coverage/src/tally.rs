//! The cutting of a zone, tallied the one way both the plan and the
//! simulator's ground truth score it: on a raster of the zone's lawn at
//! [`RASTER_M`](crate::zoned::RASTER_M), the lawn cells a cutting disk can reach count, those
//! within [`EDGE_STRIP_M`] of anything that is not lawn are its edge
//! strip, and a cell is cut when the disk's centre passes within half a
//! cut of its centre. The plan sweeps its zone's path at once; the
//! simulator sweeps the true pose step by step while the blade turns.

use geo::MultiPolygon;
use tankerino_map::{distance_to_blocked, Cell, GridMap};

use crate::clearance::ClearanceGrid;
use crate::geom;
use crate::metrics::reachable_mask;
use crate::zoned::{raster, ZoneFigures, ZonedError, EDGE_STRIP_M};

/// One zone's lawn and what of it was cut.
#[derive(Clone, Debug)]
pub struct ZoneTally {
    name: String,
    map: GridMap,
    cut_width: f64,
    /// Lawn cells the disk can reach.
    reach: Vec<bool>,
    /// Reachable cells in the edge strip.
    edge: Vec<bool>,
    swept: Vec<bool>,
    reachable_cells: usize,
    edge_cells: usize,
    cut_cells: usize,
    cut_edge_cells: usize,
    /// Where the last sweep ended, cell units, while the disk goes on.
    last: Option<(f64, f64)>,
}

impl ZoneTally {
    /// The tally of zone `name`, whose lawn is `ground`, for a mower of
    /// width `cut`.
    pub fn new(name: &str, ground: &MultiPolygon<f64>, cut: f64) -> Result<Self, ZonedError> {
        let map = raster(ground, name)?;
        let reach = reachable_everywhere(&map, cut);
        let to_edge = distance_to_blocked(&map, |c| c != Cell::Free);
        let edge: Vec<bool> = reach
            .iter()
            .zip(&to_edge)
            .map(|(&r, &d)| r && d <= EDGE_STRIP_M)
            .collect();
        Ok(Self {
            name: name.to_string(),
            reachable_cells: reach.iter().filter(|&&r| r).count(),
            edge_cells: edge.iter().filter(|&&e| e).count(),
            swept: vec![false; reach.len()],
            cut_cells: 0,
            cut_edge_cells: 0,
            cut_width: cut,
            reach,
            edge,
            map,
            last: None,
        })
    }

    /// The tallies of every zone of `garden`, in its order.
    pub fn for_garden(
        garden: &tankerino_garden::Garden,
        cut: f64,
    ) -> Result<Vec<Self>, ZonedError> {
        garden
            .zones
            .iter()
            .map(|z| Self::new(&z.name, &garden.mowable(z), cut))
            .collect()
    }

    /// The zone's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The disk's centre went on to `(x, y)` with the blade turning: the
    /// cells within half a cut of the way from the last point are cut.
    pub fn sweep_to(&mut self, x: f64, y: f64) {
        let p = geom::to_cells((x, y), self.map.origin(), self.map.resolution());
        let from = self.last.unwrap_or(p);
        self.last = Some(p);
        let r = self.cut_width / 2.0 / self.map.resolution();
        let (w, h) = (self.map.width(), self.map.height());
        let (reach, edge) = (&self.reach, &self.edge);
        let (cut, cut_edge) = (&mut self.cut_cells, &mut self.cut_edge_cells);
        geom::stamp_segment(&mut self.swept, w, h, from, p, r, |i| {
            if reach[i] {
                *cut += 1;
                *cut_edge += usize::from(edge[i]);
            }
        });
    }

    /// The blade stopped (or the disk jumped): the next sweep starts anew.
    pub fn lift(&mut self) {
        self.last = None;
    }

    /// Sweeps a whole path.
    pub fn sweep_path(&mut self, path: &[(f64, f64)]) {
        self.lift();
        for &(x, y) in path {
            self.sweep_to(x, y);
        }
        self.lift();
    }

    /// Lawn cells the disk can reach, and how many of them were cut.
    pub fn counts(&self) -> (usize, usize) {
        (self.reachable_cells, self.cut_cells)
    }

    /// Edge-strip cells the disk can reach, and how many were cut.
    pub fn edge_counts(&self) -> (usize, usize) {
        (self.edge_cells, self.cut_edge_cells)
    }

    /// The zone's figures, with `length_m` of path mowing it.
    pub fn figures(&self, length_m: f64) -> ZoneFigures {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                100.0
            } else {
                (100.0 * a as f64 / b as f64 * 100.0).round() / 100.0
            }
        };
        ZoneFigures {
            name: self.name.clone(),
            coverage_pct: pct(self.cut_cells, self.reachable_cells),
            edge_coverage_pct: pct(self.cut_edge_cells, self.edge_cells),
            length_m: (length_m * 100.0).round() / 100.0,
            free_cells: self.map.free_cells(),
            reachable_cells: self.reachable_cells,
            covered_cells: self.cut_cells,
        }
    }
}

/// The cells of `map` a cutting disk can reach from any of its parts (a
/// zone cut in two by a no-go area is mowed part by part).
fn reachable_everywhere(map: &GridMap, cut: f64) -> Vec<bool> {
    let mut all = vec![false; map.width() * map.height()];
    let grid = ClearanceGrid::new(map, cut);
    // Each part, seeded from a clear cell no part found yet.
    for cy in 0..map.height() {
        for cx in 0..map.width() {
            let i = map.index(cx, cy);
            if !all[i] && grid.is_clear(cx as i64, cy as i64) {
                let part = reachable_mask(map, map.cell_center(cx as i64, cy as i64), cut);
                for (a, p) in all.iter_mut().zip(part) {
                    *a |= p;
                }
            }
        }
    }
    all
}
