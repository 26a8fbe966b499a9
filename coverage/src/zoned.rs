//! Plans an owner's garden ([`tankerino_garden::Garden`]) zone by zone.
//! Each zone's lawn (the zone minus the no-go areas and solids in it) gets
//! its `border_laps`: lap `k` follows every outline of the lawn (its edge
//! and the edges of what is not lawn inside it) with the mower's centre
//! `cut / 2 + k * cut` inside, the blade on. The interior is then planned
//! exactly on its polygons by the [`SwathPlanner`] at the zone's
//! `angle_deg` or the best angle; it reaches half a cut into the last lap,
//! so the scallops between the ends of its lines fall on cut grass. The
//! zones are joined by
//! transits with the blade off over the ground the mower may drive (zones
//! and passages, never a no-go area or off-limits ground), planned on a
//! fine raster of it ([`astar::transit`]). The zones go in the owner's
//! order, or each next the nearest by transit from where the mower is.
//!
//! Each zone's figures are scored on a raster of its lawn: coverage of what
//! a cutting disk can reach, and of the edge strip (within
//! [`EDGE_STRIP_M`] of anything that is not lawn), as CONTRACT.md's
//! `zones` list reports them.

use geo::{BooleanOps, Buffer, Coord, InteriorPoint, MultiPolygon, Polygon};
use tankerino_garden::Garden as Owner;
use tankerino_map::{Cell, GridMap};
use thiserror::Error;

use crate::astar::{self, Search};
use crate::clearance::ClearanceGrid;
use crate::garden::{Garden as Lawn, GardenError};
use crate::metrics::{path_length, score_path, turning};
use crate::swath::{SwathPlanner, DEFAULT_CURVE_MARGIN_M, TURN_COST_M};
use crate::tally::ZoneTally;
use crate::PlanError;

/// The edge strip of a zone: lawn within this of anything that is not lawn,
/// metres.
pub const EDGE_STRIP_M: f64 = 0.30;
/// Cell size of the rasters the transits are planned and the zones scored
/// on, metres.
pub const RASTER_M: f64 = 0.025;
/// The most cells such a raster may have.
const MAX_RASTER_CELLS: usize = 40_000_000;

/// One point of the path, and whether the blade turns on the way from it
/// to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// Metres east.
    pub x: f64,
    /// Metres north.
    pub y: f64,
    /// The cutting disk turns on the segment from here to the next point.
    pub blade: bool,
}

/// What the plan of one zone achieves.
#[derive(Clone, Debug, PartialEq)]
pub struct ZoneFigures {
    /// The zone's name.
    pub name: String,
    /// Share of the lawn a cutting disk can reach that the plan cuts, %.
    pub coverage_pct: f64,
    /// The same for the edge strip, %.
    pub edge_coverage_pct: f64,
    /// Length of the zone's own path (the transit to it not included), m.
    pub length_m: f64,
    /// Lawn cells of its raster ([`RASTER_M`]).
    pub free_cells: usize,
    /// Lawn cells a cutting disk can reach.
    pub reachable_cells: usize,
    /// Reachable cells the plan cuts.
    pub covered_cells: usize,
}

/// A garden's plan.
#[derive(Clone, Debug, PartialEq)]
pub struct ZonedPlan {
    /// The whole path, transits included.
    pub path: Vec<PathPoint>,
    /// The zones in the order they are mowed.
    pub zones: Vec<ZoneFigures>,
    /// For each point of `path`, the zone (its index in the garden) the
    /// mower is cutting or on its way to; `None` for the start.
    pub zone_of: Vec<Option<usize>>,
}

impl ZonedPlan {
    /// The path's points without the blade.
    pub fn points(&self) -> Vec<(f64, f64)> {
        self.path.iter().map(|p| (p.x, p.y)).collect()
    }
}

/// Why a garden could not be planned.
#[derive(Debug, Error)]
pub enum ZonedError {
    /// `--zones` named a zone the garden does not have.
    #[error("the garden has no zone `{0}`")]
    UnknownZone(String),
    /// A polygon could not be turned into the planner's lawn.
    #[error("zone `{zone}`: {source}")]
    Lawn {
        /// The zone (or "the drivable ground").
        zone: String,
        /// What went wrong.
        source: GardenError,
    },
    /// The swath planner failed on a zone.
    #[error("zone `{zone}`: {source}")]
    Plan {
        /// The zone.
        zone: String,
        /// What went wrong.
        source: PlanError,
    },
    /// The start is not on ground where the mower fits.
    #[error("the start ({0:.2}, {1:.2}) is not on ground where the mower fits")]
    StartBlocked(f64, f64),
    /// No transit reaches a zone.
    #[error("no way for the mower to zone `{0}` over zones and passages")]
    NoWay(String),
}

/// The planner's lawn of one polygon: its outline and its holes.
fn lawn_of(polygon: &Polygon<f64>, start: Option<(f64, f64)>) -> Lawn {
    let ring = |coords: &[Coord<f64>]| -> Vec<(f64, f64)> {
        let mut pts: Vec<(f64, f64)> = coords.iter().map(|c| (c.x, c.y)).collect();
        if pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
        }
        pts
    };
    Lawn {
        name: String::new(),
        perimeter: ring(&polygon.exterior().0),
        obstacles: polygon.interiors().iter().map(|r| ring(&r.0)).collect(),
        start,
    }
}

/// The lawns of a multipolygon, each part one, largest first.
fn lawns_of(ground: &MultiPolygon<f64>) -> Vec<Lawn> {
    use geo::Area;
    let mut parts: Vec<&Polygon<f64>> = ground.0.iter().collect();
    parts.sort_by(|a, b| b.unsigned_area().total_cmp(&a.unsigned_area()));
    parts.into_iter().map(|p| lawn_of(p, None)).collect()
}

/// Where a zone's plan can begin: its interior point, for a zone the mower
/// reaches from nowhere nearer.
fn inside(polygon: &Polygon<f64>) -> Option<(f64, f64)> {
    polygon.interior_point().map(|p| (p.x(), p.y()))
}

/// A raster of `ground` at [`RASTER_M`].
pub(crate) fn raster(ground: &MultiPolygon<f64>, what: &str) -> Result<GridMap, ZonedError> {
    // The union of the parts' rasters, on the grid of the largest's bounds.
    let lawns = lawns_of(ground);
    let mut maps = Vec::new();
    for lawn in &lawns {
        maps.push(
            lawn.rasterize(RASTER_M, MAX_RASTER_CELLS)
                .map_err(|source| ZonedError::Lawn {
                    zone: what.to_string(),
                    source,
                })?,
        );
    }
    let Some(first) = maps.first() else {
        return Err(ZonedError::Lawn {
            zone: what.to_string(),
            source: GardenError::TooFewVertices(what.to_string()),
        });
    };
    // One grid covering every part.
    let (mut x0, mut y0) = first.origin();
    let (mut x1, mut y1) = (x0 + first.size_m().0, y0 + first.size_m().1);
    for m in &maps[1..] {
        let (ox, oy) = m.origin();
        x0 = x0.min(ox);
        y0 = y0.min(oy);
        x1 = x1.max(ox + m.size_m().0);
        y1 = y1.max(oy + m.size_m().1);
    }
    let w = ((x1 - x0) / RASTER_M).round().max(1.0) as usize;
    let h = ((y1 - y0) / RASTER_M).round().max(1.0) as usize;
    let mut out = GridMap::new(w, h, RASTER_M, (x0, y0), Cell::Occupied);
    for m in &maps {
        for cy in 0..m.height() {
            for cx in 0..m.width() {
                if m.get(cx as i64, cy as i64) == Cell::Free {
                    let (x, y) = m.cell_center(cx as i64, cy as i64);
                    let (ox, oy) = out.world_to_cell(x, y);
                    if ox >= 0 && oy >= 0 && (ox as usize) < w && (oy as usize) < h {
                        out.set(ox as usize, oy as usize, Cell::Free);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// A zone to plan: its name, the owner's angle, its lawns.
struct ZoneJob {
    name: String,
    angle_deg: Option<f64>,
    border_laps: u32,
    lawns: Vec<Lawn>,
    /// The zone's lawn, as the owner drew it: what it is scored on.
    ground: MultiPolygon<f64>,
    /// The lawn less [`DEFAULT_CURVE_MARGIN_M`] more round every curve:
    /// what its laps and interior keep half a cut inside.
    lap_ground: MultiPolygon<f64>,
}

/// Whether `polygon` is a curve drawn through points (a tree, a pond): a
/// vertex turns by less than 30 degrees. The true curve bulges beyond its
/// chords, so the mower keeps [`DEFAULT_CURVE_MARGIN_M`] more from it, as
/// the swath planner's laps do.
fn is_curve(polygon: &Polygon<f64>) -> bool {
    let pts = &polygon.exterior().0;
    let n = pts.len().saturating_sub(1);
    (0..n).any(|i| {
        let (a, b, c) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
        let (u, v) = ((b.x - a.x, b.y - a.y), (c.x - b.x, c.y - b.y));
        let turn = (u.0 * v.1 - u.1 * v.0).atan2(u.0 * v.0 + u.1 * v.1).abs();
        turn > 1f64.to_radians() && turn < 30f64.to_radians()
    })
}

/// Plans `garden` for a mower of width `cut` from `start` (else the
/// garden's start, else inside the first zone). `order` names the zones to
/// mow in that order; empty mows every zone, nearest first.
pub fn plan_zoned(
    garden: &Owner,
    order: &[String],
    cut: f64,
    start: Option<(f64, f64)>,
) -> Result<ZonedPlan, ZonedError> {
    plan_zoned_keeping(garden, order, cut, start, 0.0)
}

/// [`plan_zoned`], the laps and the interior kept `edge_margin` (metres)
/// further inside every zone's lawn than half a cut: room for a pose that
/// is not known to the centimetre, so that the disk stays off the no-go
/// areas and the ground beyond the open edges (the lawn's last
/// centimetres go uncut). A margin that is not a positive number is none.
pub fn plan_zoned_keeping(
    garden: &Owner,
    order: &[String],
    cut: f64,
    start: Option<(f64, f64)>,
    edge_margin: f64,
) -> Result<ZonedPlan, ZonedError> {
    let zones: Vec<&tankerino_garden::Zone> = if order.is_empty() {
        garden.zones.iter().collect()
    } else {
        order
            .iter()
            .map(|n| {
                garden
                    .zone(n)
                    .ok_or_else(|| ZonedError::UnknownZone(n.clone()))
            })
            .collect::<Result<_, _>>()?
    };
    let curves: Vec<Polygon<f64>> = garden
        .no_go
        .iter()
        .chain(&garden.obstacles)
        .chain(&garden.walls)
        .map(|a| &a.polygon)
        .filter(|p| is_curve(p))
        .flat_map(|p| p.buffer(DEFAULT_CURVE_MARGIN_M).0)
        .collect();
    let curves = geo::unary_union(&curves);
    let mut jobs: Vec<ZoneJob> = zones
        .iter()
        .map(|z| {
            let ground = garden.mowable(z);
            let mut lap_ground = ground.difference(&curves);
            if edge_margin > 0.0 {
                lap_ground = inset(&lap_ground, edge_margin);
            }
            ZoneJob {
                name: z.name.clone(),
                angle_deg: z.angle_deg,
                border_laps: z.border_laps,
                lawns: lawns_of(&lap_ground),
                ground,
                lap_ground,
            }
        })
        .collect();
    let drive_map = raster(&garden.drivable(), "the drivable ground")?;
    let drive = ClearanceGrid::new(&drive_map, cut);
    let roomy = ClearanceGrid::new(&drive_map, cut + 2.0 * TRANSIT_MARGIN_M);
    let ways = Ways {
        roomy: &roomy,
        tight: &drive,
    };
    let first_inside = jobs
        .first()
        .and_then(|j| j.ground.0.first())
        .and_then(inside);
    let start = start
        .or_else(|| garden.start_point())
        .or(first_inside)
        .ok_or(ZonedError::StartBlocked(0.0, 0.0))?;
    let start_cell = drive
        .nearest_clear(start, cut)
        .ok_or(ZonedError::StartBlocked(start.0, start.1))?;
    let mut here = drive.center(start_cell);
    let mut path = vec![PathPoint {
        x: start.0,
        y: start.1,
        blade: false,
    }];
    if here != start {
        push(&mut path, here, false);
    }
    let mut search = Search::new();
    let mut figures = Vec::new();
    let mut zone_of = vec![None; path.len()];
    let explicit = !order.is_empty();
    while !jobs.is_empty() {
        // The next zone: the owner's next, or the nearest by driving.
        let (index, way) = next_zone(&ways, &mut search, here, &jobs, explicit, cut)?;
        let job = jobs.remove(index);
        for (x, y) in way.into_iter().skip(1) {
            push(&mut path, (x, y), false);
        }
        here = path.last().map_or(here, |p| (p.x, p.y));
        let mut zone_path: Vec<(f64, f64)> = Vec::new();
        for ring in laps(&job.lap_ground, job.border_laps, cut, here) {
            // Drive to the lap's nearest point, blade off, and go round.
            let entry = ring[0];
            let way =
                drive_to(&ways, here, entry).ok_or_else(|| ZonedError::NoWay(job.name.clone()))?;
            let round: Vec<(f64, f64)> = ring.iter().copied().chain([entry]).collect();
            drive_then_cut(&mut path, way, &round);
            zone_path.extend(round);
            here = entry;
        }
        let interior = if job.border_laps == 0 {
            job.lawns.clone()
        } else {
            let by = f64::from(job.border_laps) * cut - cut / 2.0;
            lawns_of(&inset(&job.lap_ground, by))
        };
        for lawn in &interior {
            // Drive to the part, blade off. A part too narrow for the
            // disk is a sliver the laps cut already; any other part must
            // be reached.
            let Some(to) = lawn_entry(&ways, &mut search, here, lawn, cut) else {
                if has_room(lawn, cut) {
                    return Err(ZonedError::NoWay(job.name.clone()));
                }
                continue;
            };
            let from = to.last().copied().unwrap_or(here);
            let planned = plan_interior(lawn, from, cut, job.angle_deg).map_err(|source| {
                ZonedError::Plan {
                    zone: job.name.clone(),
                    source,
                }
            })?;
            drive_then_cut(&mut path, to, &planned);
            here = path.last().map_or(here, |p| (p.x, p.y));
            zone_path.extend(planned);
        }
        figures.push(score_zone(&job, &zone_path, cut)?);
        let index = garden.zones.iter().position(|z| z.name == job.name);
        zone_of.resize(path.len(), index);
    }
    Ok(ZonedPlan {
        path,
        zones: figures,
        zone_of,
    })
}

/// The raster of the ground the mower may drive on, grown by `margin`
/// metres: the map a mission checks its moves against. The plan's border
/// laps keep the disk exactly half a cut from the edges; the margin keeps
/// rounding from taking their clearance away.
pub fn drive_map(garden: &Owner, margin: f64) -> Result<GridMap, ZonedError> {
    raster(&garden.drivable().buffer(margin), "the drivable ground")
}

/// The border laps of `ground`: lap `k` is every ring of `ground` inset by
/// `cut / 2 + k * cut`, outer laps first, each ring starting at its
/// vertex nearest to where the last one ended (from `from`) and closed
/// by driving back to that vertex.
fn laps(
    ground: &MultiPolygon<f64>,
    count: u32,
    cut: f64,
    from: (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut here = from;
    for k in 0..count {
        let ring_ground = inset(ground, cut / 2.0 + f64::from(k) * cut);
        let mut rings: Vec<Vec<(f64, f64)>> = ring_ground
            .0
            .iter()
            .flat_map(|p| std::iter::once(p.exterior()).chain(p.interiors()))
            .map(|r| {
                let mut pts: Vec<(f64, f64)> = r.0.iter().map(|c| (c.x, c.y)).collect();
                if pts.len() > 1 && pts.first() == pts.last() {
                    pts.pop();
                }
                pts
            })
            .filter(|r| r.len() >= 3)
            .collect();
        // Each next ring: the nearest to where the mower is.
        while !rings.is_empty() {
            let dist = |p: &(f64, f64)| (p.0 - here.0).hypot(p.1 - here.1);
            let (ri, vi) = rings
                .iter()
                .enumerate()
                .flat_map(|(ri, r)| r.iter().enumerate().map(move |(vi, p)| (ri, vi, p)))
                .min_by(|a, b| dist(a.2).total_cmp(&dist(b.2)))
                .map_or((0, 0), |(ri, vi, _)| (ri, vi));
            let mut ring = rings.swap_remove(ri);
            ring.rotate_left(vi);
            here = ring[0];
            out.push(ring);
        }
    }
    out
}

/// `ground` inset by `by` metres. Where what is not lawn has a corner
/// (a bed, a shed), the inset keeps the corner sharp (a mitre) instead of
/// rounding it: a lap then passes a corner no nearer than it passes the
/// sides, which no polygon drawn of the corner (a benchmark's raster, a
/// sensor's view) can cut.
fn inset(ground: &MultiPolygon<f64>, by: f64) -> MultiPolygon<f64> {
    use geo::algorithm::buffer::{BufferStyle, LineJoin};
    ground.buffer_with_style(
        BufferStyle::new(-by).line_join(LineJoin::Miter(std::f64::consts::PI / 8.0)),
    )
}

/// A transit from `from` to `to` over the drivable raster: between the
/// clear cells nearest to each (a lap runs exactly half a cut from an
/// edge, where the raster's cells may not count as clear), straightened.
fn drive_to(ways: &Ways, from: (f64, f64), to: (f64, f64)) -> Option<Vec<(f64, f64)>> {
    if (from.0 - to.0).hypot(from.1 - to.1) < 1e-9 {
        return Some(vec![from]);
    }
    let drive = ways.tight;
    let snap = 0.1;
    let a = drive.center(drive.nearest_clear(from, snap)?);
    let b = drive.center(drive.nearest_clear(to, snap)?);
    let mut way = vec![from];
    way.extend(ways.transit(a, b)?);
    way.push(to);
    Some(way)
}

/// A transit keeps this much more than half a cut from the edges of the
/// drivable ground where it has the room, metres: the mower follows it
/// within a few millimetres, and an edge of a path is open.
pub const TRANSIT_MARGIN_M: f64 = 0.05;

/// The drivable ground's clearance, for the mower and with
/// [`TRANSIT_MARGIN_M`] to spare.
struct Ways<'a> {
    roomy: &'a ClearanceGrid,
    tight: &'a ClearanceGrid,
}

/// The ways over an owner's garden with the blade off, found as the zoned
/// plan's transits are (A* over the drivable ground's raster, with
/// [`TRANSIT_MARGIN_M`] to spare where there is room): for a mission's
/// errands, home to the dock and back to where mowing stopped.
pub struct GardenWays {
    roomy: ClearanceGrid,
    tight: ClearanceGrid,
}

impl GardenWays {
    /// The ways of `garden` for a mower of `cut` width.
    pub fn new(garden: &Owner, cut: f64) -> Result<Self, ZonedError> {
        let drive_map = raster(&garden.drivable(), "the drivable ground")?;
        Ok(Self {
            roomy: ClearanceGrid::new(&drive_map, cut + 2.0 * TRANSIT_MARGIN_M),
            tight: ClearanceGrid::new(&drive_map, cut),
        })
    }

    /// The way from `from` to `to`, both ends included; `None` when none
    /// leads there (or either end is more than 10 cm from clear ground).
    pub fn way(&self, from: (f64, f64), to: (f64, f64)) -> Option<Vec<(f64, f64)>> {
        let ways = Ways {
            roomy: &self.roomy,
            tight: &self.tight,
        };
        drive_to(&ways, from, to)
    }
}

impl Ways<'_> {
    /// The transit from `a` to `b` (both clear for the mower): on the
    /// roomy clearance where it leads there, else on the tight one.
    fn transit(&self, a: (f64, f64), b: (f64, f64)) -> Option<Vec<(f64, f64)>> {
        let snap = 2.0 * TRANSIT_MARGIN_M + 0.05;
        let roomy = |p| {
            self.roomy
                .nearest_clear(p, snap)
                .map(|c| self.roomy.center(c))
        };
        if let (Some(ra), Some(rb)) = (roomy(a), roomy(b)) {
            let hops_clear =
                self.tight.segment_is_clear(a, ra) && self.tight.segment_is_clear(rb, b);
            if let Some(mid) = hops_clear
                .then(|| astar::transit(self.roomy, ra, rb))
                .flatten()
            {
                let mut way = vec![a];
                way.extend(mid);
                way.push(b);
                way.dedup_by(|p, q| (p.0 - q.0).hypot(p.1 - q.1) < 1e-9);
                return Some(way);
            }
        }
        astar::transit(self.tight, a, b)
    }
}

/// Appends the drive `way` (from the path's last point on) with the blade
/// off, then `cutting` with the blade on, turned off again at its end.
fn drive_then_cut(path: &mut Vec<PathPoint>, way: Vec<(f64, f64)>, cutting: &[(f64, f64)]) {
    for p in way.into_iter().skip(1) {
        push(path, p, false);
    }
    if cutting.is_empty() {
        return;
    }
    if let Some(l) = path.last_mut() {
        l.blade = true;
    }
    for &p in cutting {
        push(path, p, true);
    }
    if let Some(l) = path.last_mut() {
        l.blade = false;
    }
}

/// Appends `p` unless it repeats the last point.
fn push(path: &mut Vec<PathPoint>, p: (f64, f64), blade: bool) {
    if path.last().is_some_and(|l| (l.x, l.y) == p) {
        if let Some(l) = path.last_mut() {
            l.blade = blade;
        }
        return;
    }
    path.push(PathPoint {
        x: p.0,
        y: p.1,
        blade,
    });
}

/// The next zone to mow and the transit to it from `here`.
fn next_zone(
    ways: &Ways,
    search: &mut Search,
    here: (f64, f64),
    jobs: &[ZoneJob],
    explicit: bool,
    cut: f64,
) -> Result<(usize, Vec<(f64, f64)>), ZonedError> {
    // (transit length, zone, transit)
    type Best = (f64, usize, Vec<(f64, f64)>);
    let mut best: Option<Best> = None;
    let candidates = if explicit { 1 } else { jobs.len() };
    for (i, job) in jobs.iter().enumerate().take(candidates) {
        let Some(lawn) = job.lawns.first() else {
            continue;
        };
        let Some(way) = lawn_entry(ways, search, here, lawn, cut) else {
            continue;
        };
        let length = path_length(&way);
        if best.as_ref().is_none_or(|(l, _, _)| length < *l) {
            best = Some((length, i, way));
        }
    }
    best.map(|(_, i, way)| (i, way))
        .ok_or_else(|| ZonedError::NoWay(jobs[0].name.clone()))
}

/// The transit from `here` to the nearest point of `lawn` where the
/// mower's disk fits inside it.
fn lawn_entry(
    ways: &Ways,
    search: &mut Search,
    here: (f64, f64),
    lawn: &Lawn,
    cut: f64,
) -> Option<Vec<(f64, f64)>> {
    use crate::field::ClearanceField;
    let drive = ways.tight;
    let (field, need) = entry_field(lawn, cut);
    if field.clearance(here) >= need {
        return Some(vec![here]);
    }
    // From the clear cell nearest to the mower: a lap runs exactly half a
    // cut from an edge, where the raster's cells may not count as clear.
    let from = drive.nearest_clear(here, 0.1)?;
    let cells = search.nearest(
        drive.mask(),
        drive.width(),
        drive.height(),
        from,
        |cx, cy| field.clearance(drive.center((cx, cy))) >= need,
    )?;
    let to = drive.center(*cells.last()?);
    let mut way = vec![here];
    way.extend(ways.transit(drive.center(from), to)?);
    Some(way)
}

/// The interior of a zone below this coverage of its own part, %, is
/// planned again at the fixed angles of [`RETRY_ANGLES_DEG`].
const RETRY_BELOW_PCT: f64 = 99.5;
/// The angles tried when the best angle's plan left lawn uncut, degrees.
const RETRY_ANGLES_DEG: [f64; 4] = [0.0, 90.0, 45.0, 135.0];

/// The swath plan of one interior part from `here`, at the owner's angle,
/// else at the swath planner's best. The best angle is chosen by length
/// and turns, and on some outlines the shortest plan leaves lawn uncut (a
/// lawn inset round mitred beds, planned at 90 degrees, loses 4 %): such
/// a plan, scored on the part's raster, is planned again at fixed angles
/// and the one that cuts most (then the shortest) is kept.
fn plan_interior(
    lawn: &Lawn,
    here: (f64, f64),
    cut: f64,
    angle_deg: Option<f64>,
) -> Result<Vec<(f64, f64)>, PlanError> {
    let plan = |angle| {
        SwathPlanner::new()
            .with_angle(angle)
            .plan_garden(lawn, here, cut)
    };
    let best = plan(angle_deg)?;
    if angle_deg.is_some() {
        return Ok(best);
    }
    let Ok(map) = lawn.rasterize(0.05, MAX_RASTER_CELLS) else {
        return Ok(best);
    };
    let coverage = |path: &[(f64, f64)]| score_path(&map, path, here, cut).coverage_pct;
    let mut kept = (coverage(&best), best);
    if kept.0 >= RETRY_BELOW_PCT {
        return Ok(kept.1);
    }
    // Length with a turn weighed as the swath planner weighs it.
    let cost = |path: &[(f64, f64)]| path_length(path) + TURN_COST_M * turning(path).1 as f64;
    for a in RETRY_ANGLES_DEG {
        let Ok(path) = plan(Some(a)) else { continue };
        let c = coverage(&path);
        let better = c > kept.0 + 0.1 || ((c - kept.0).abs() <= 0.1 && cost(&path) < cost(&kept.1));
        if better {
            kept = (c, path);
        }
    }
    Ok(kept.1)
}

/// Beyond half the cut, the clearance a point needs to begin a plan of a
/// lawn part, metres.
const ENTRY_MARGIN_M: f64 = 0.03;

/// The clearance field of `lawn` and the clearance a point of it needs to
/// begin a plan there.
fn entry_field(lawn: &Lawn, cut: f64) -> (crate::garden::PolygonField, f64) {
    (lawn.field(cut + 0.3), cut / 2.0 + ENTRY_MARGIN_M)
}

/// Whether the mower's disk fits anywhere in `lawn` (with the margin
/// [`lawn_entry`] asks for): sampled every 5 cm.
fn has_room(lawn: &Lawn, cut: f64) -> bool {
    use crate::field::ClearanceField;
    let (field, need) = entry_field(lawn, cut);
    let b = field.bounds();
    let step = 0.05;
    let (nx, ny) = (
        ((b.max.0 - b.min.0) / step).ceil() as usize,
        ((b.max.1 - b.min.1) / step).ceil() as usize,
    );
    (0..=ny).any(|j| {
        (0..=nx).any(|i| {
            let p = (b.min.0 + i as f64 * step, b.min.1 + j as f64 * step);
            field.clearance(p) >= need
        })
    })
}

/// The figures of a zone's path, scored on a raster of its lawn
/// ([`ZoneTally`]).
fn score_zone(job: &ZoneJob, path: &[(f64, f64)], cut: f64) -> Result<ZoneFigures, ZonedError> {
    let mut tally = ZoneTally::new(&job.name, &job.ground, cut)?;
    tally.sweep_path(path);
    Ok(tally.figures(path_length(path)))
}
