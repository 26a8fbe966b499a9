//! The garden as a mission's world sees it. [`Garden::world_map`] is the
//! grid the simulator's range sensors and the localizer work on: only what
//! is solid (obstacles, walls, the dock) is occupied; a zone's open edges,
//! no-go areas and off-limits ground are free, since no sensor sees them;
//! and the grid reaches [`WORLD_MARGIN_M`] beyond the garden, further than
//! the lidar, so that no sensor ever sees the grid's own edge.
//! [`GroundCheck`] says what ground lies under the mower's disk: over a
//! no-go area, off limits, outside every zone, for the simulator's ground
//! truth.

use geo::{
    BooleanOps, Buffer, Contains, Distance, Euclidean, Intersects, LineString, MultiPolygon, Point,
    Polygon,
};
use tankerino_map::{Cell, GridMap};

use crate::{check, Garden};

/// Cell size of a garden's world map, metres: half a wall's thickness, so
/// that a wall covers the centres of whole cells wherever it runs.
pub const WORLD_RESOLUTION_M: f64 = 0.05;
/// How far the world map reaches beyond the garden's features, metres:
/// more than the lidar's 4 m range ([`tankerino_model::sensors::LIDAR_MAX_M`]).
pub const WORLD_MARGIN_M: f64 = tankerino_model::sensors::LIDAR_MAX_M + 0.5;
/// A disk reaching less than this into ground it must keep out of does
/// not count, metres: a border lap keeps the centre exactly half a cut
/// from the edge, and the mower follows it within millimetres. The same
/// 2 cm as the zoned scorer's (`../shared/bench/zoned_eval.py`), so the
/// simulator's truth and a plan are scored alike.
pub const GROUND_TOLERANCE_M: f64 = 0.02;

impl Garden {
    /// The smallest rectangle holding every feature, `((x0, y0), (x1, y1))`.
    pub fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut grow = |x: f64, y: f64| {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        };
        let polygons = self
            .zones
            .iter()
            .map(|z| &z.polygon)
            .chain(
                [&self.no_go, &self.passages]
                    .into_iter()
                    .flatten()
                    .map(|a| &a.polygon),
            )
            .cloned()
            .chain(self.solids());
        for p in polygons {
            for c in &p.exterior().0 {
                grow(c.x, c.y);
            }
        }
        if let Some((x, y)) = self.start {
            grow(x, y);
        }
        (lo, hi)
    }

    /// The world's grid at [`WORLD_RESOLUTION_M`]: a cell is occupied where
    /// its centre lies on a solid (obstacle, wall, dock), free everywhere
    /// else, and the grid reaches [`WORLD_MARGIN_M`] beyond the garden. A
    /// solid's face is within half a cell of where it is drawn, never
    /// pushed out by a whole cell into the lawn a lap runs on.
    pub fn world_map(&self) -> GridMap {
        let res = WORLD_RESOLUTION_M;
        let ((x0, y0), (x1, y1)) = self.bounds();
        let ox = ((x0 - WORLD_MARGIN_M) / res).floor() * res;
        let oy = ((y0 - WORLD_MARGIN_M) / res).floor() * res;
        let w = ((x1 + WORLD_MARGIN_M - ox) / res).ceil().max(1.0) as usize;
        let h = ((y1 + WORLD_MARGIN_M - oy) / res).ceil().max(1.0) as usize;
        let mut map = GridMap::new(w, h, res, (ox, oy), Cell::Free);
        for solid in self.solids() {
            let Some(b) = geo::BoundingRect::bounding_rect(&solid) else {
                continue;
            };
            let (cx0, cy0) = map.world_to_cell(b.min().x, b.min().y);
            let (cx1, cy1) = map.world_to_cell(b.max().x, b.max().y);
            for cy in cy0.max(0)..=cy1.min(h as i64 - 1) {
                for cx in cx0.max(0)..=cx1.min(w as i64 - 1) {
                    let (px, py) = map.cell_center(cx, cy);
                    if solid.intersects(&Point::new(px, py)) {
                        map.set(cx as usize, cy as usize, Cell::Occupied);
                    }
                }
            }
        }
        map
    }
}

/// What ground lies under the mower's disk.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UnderDisk {
    /// Part of the disk is over a no-go area.
    pub over_no_go: bool,
    /// Part of the disk is off limits: on neither a zone nor a passage.
    pub off_limits: bool,
    /// Part of the disk is outside the zones' lawn (on a passage, a no-go
    /// area or off limits): the blade must not turn there.
    pub outside_zones: bool,
}

/// Answers [`UnderDisk`] for a garden, exactly on its polygons.
#[derive(Clone, Debug)]
pub struct GroundCheck {
    no_go: Vec<Polygon<f64>>,
    /// Zones and passages.
    ground: MultiPolygon<f64>,
    /// Zones less the no-go areas.
    lawn: MultiPolygon<f64>,
}

impl GroundCheck {
    /// The check of `garden`.
    pub fn new(garden: &Garden) -> Self {
        // Zones and passages that touch are one ground: each grown by the
        // seam boolean operations leave, so that their union has no gap
        // where they meet.
        let grown = |p: &Polygon<f64>| p.buffer(check::SEAM_M).0;
        let no_go: Vec<Polygon<f64>> = garden.no_go.iter().map(|a| a.polygon.clone()).collect();
        let ground: Vec<Polygon<f64>> = garden.ground().flat_map(|(_, p)| grown(p)).collect();
        let zones: Vec<Polygon<f64>> = garden
            .zones
            .iter()
            .flat_map(|z| grown(&z.polygon))
            .collect();
        Self {
            ground: check::union_all(&ground),
            lawn: check::union_all(&zones).difference(&check::union_all(&no_go)),
            no_go,
        }
    }

    /// What lies under a disk of radius `r` centred at `(x, y)`; less than
    /// [`GROUND_TOLERANCE_M`] of overlap does not count.
    pub fn under(&self, x: f64, y: f64, r: f64) -> UnderDisk {
        let p = Point::new(x, y);
        let reach = r - GROUND_TOLERANCE_M;
        UnderDisk {
            over_no_go: self.no_go.iter().any(|a| Euclidean.distance(&p, a) < reach),
            off_limits: !within(&self.ground, p, reach),
            outside_zones: !within(&self.lawn, p, reach),
        }
    }
}

/// Whether the disk of radius `r` round `p` lies inside `area`.
fn within(area: &MultiPolygon<f64>, p: Point<f64>, r: f64) -> bool {
    area.0.iter().any(|poly| {
        poly.contains(&p)
            && std::iter::once(poly.exterior())
                .chain(poly.interiors())
                .all(|ring: &LineString<f64>| Euclidean.distance(&p, ring) >= r)
    })
}
