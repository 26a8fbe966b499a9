//! Clearance fields: how far each point of the plane lies from ground the
//! mower must not reach, in continuous coordinates.
//!
//! The grid planners test clearance cell by cell ([`crate::clearance`]).
//! The `swath` planner places its lines and laps anywhere, not only on cell
//! centres, so it asks a [`ClearanceField`] instead: the exact Euclidean
//! distance from a point to the nearest blocked point.
//!
//! - [`RasterField`]: the ground of a [`GridMap`]; a cell that is not
//!   [`Cell::Free`] is a blocked *square*, and so is everything outside the
//!   map. A point at distance `d` from every blocked square also keeps `d`
//!   from every blocked cell's centre, so a path with clearance `cut / 2` in
//!   this field passes [`crate::clearance::passes_clearance`] everywhere.
//! - [`crate::garden::PolygonField`]: a lawn given as polygons.
//!
//! Distances are exact while they are small (below
//! [`ClearanceField::exact_below`]), which is where planners compare them;
//! farther away a field may return any lower bound that is at least that
//! limit, so open lawn costs nothing to query. Every field is 1-Lipschitz
//! where it is exact, which is what sphere tracing ([`segment_is_clear`])
//! relies on.
//!
//! [`SegmentIndex`] is the spatial index of line segments that the polygon
//! field and the laps of the `swath` planner measure distances with.

use tankerino_map::{Cell, GridMap};

/// A line segment between two world points.
pub type Segment = ((f64, f64), (f64, f64));

/// The nearest blocked point in cell units and whether it is a corner.
type NearestInCells = Option<((f64, f64), bool)>;

/// An axis-aligned rectangle in world metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Lower-left corner.
    pub min: (f64, f64),
    /// Upper-right corner.
    pub max: (f64, f64),
}

impl Rect {
    /// Whether `p` lies inside or on the rectangle.
    pub fn contains(&self, p: (f64, f64)) -> bool {
        p.0 >= self.min.0 && p.0 <= self.max.0 && p.1 >= self.min.1 && p.1 <= self.max.1
    }

    /// Distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: (f64, f64)) -> f64 {
        let dx = (self.min.0 - p.0).max(p.0 - self.max.0).max(0.0);
        let dy = (self.min.1 - p.1).max(p.1 - self.max.1).max(0.0);
        crate::geom::norm(dx, dy)
    }
}

/// The nearest blocked point to a point, as [`ClearanceField::nearest`]
/// finds it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// The distance to it, metres (the clearance).
    pub distance: f64,
    /// The point itself.
    pub point: (f64, f64),
    /// Whether it is a corner of the blocked ground (a polygon's vertex, a
    /// blocked square's corner) rather than a point inside a straight edge.
    pub corner: bool,
}

/// The distance from points to ground the mower must not reach.
pub trait ClearanceField: Sync {
    /// Distance in metres from `p` to the nearest blocked point: 0 on
    /// blocked ground and outside [`ClearanceField::bounds`]. Exact when it
    /// is below [`ClearanceField::exact_below`]; otherwise a lower bound of
    /// the distance that is at least that limit.
    fn clearance(&self, p: (f64, f64)) -> f64;

    /// The nearest blocked point to a point `p` of clearance below
    /// [`ClearanceField::exact_below`], if the field knows it (the default
    /// does not).
    fn nearest(&self, p: (f64, f64)) -> Option<Nearest> {
        let _ = p;
        None
    }

    /// Up to which distance [`ClearanceField::clearance`] is exact, metres.
    fn exact_below(&self) -> f64;

    /// A rectangle outside which every point is blocked.
    fn bounds(&self) -> Rect;

    /// Whether every point of the segment `a`-`b` (finite) has clearance at
    /// least `level - TRACE_STEP_M`. The default traces it
    /// ([`trace_segment`]); fields that can, check it exactly.
    fn segment_clear(&self, a: (f64, f64), b: (f64, f64), level: f64) -> bool {
        trace_segment(self, a, b, level)
    }

    /// For a point whose clearance is below `level`: a distance it can move
    /// in any direction without reaching a point of clearance `level` or
    /// more. The default, `level - clearance(p)`, is what the Lipschitz
    /// bound gives; fields that know how deep `p` lies inside blocked
    /// ground say more.
    fn skip(&self, p: (f64, f64), level: f64) -> f64 {
        (level - self.clearance(p)).max(0.0)
    }
}

/// Samples more than this apart along a segment never happen in
/// [`trace_segment`], metres; and the tolerance a segment check allows
/// below the level.
pub const TRACE_STEP_M: f64 = 0.002;

/// Whether every point of the segment `a`-`b` has clearance at least
/// `level - TRACE_STEP_M` in `field` ([`ClearanceField::segment_clear`]).
/// Non-finite input is not clear.
pub fn segment_is_clear(
    field: &dyn ClearanceField,
    a: (f64, f64),
    b: (f64, f64),
    level: f64,
) -> bool {
    if !(a.0.is_finite()
        && a.1.is_finite()
        && b.0.is_finite()
        && b.1.is_finite()
        && level.is_finite())
    {
        return false;
    }
    field.segment_clear(a, b, level)
}

/// [`segment_is_clear`] by sphere tracing: each sample's clearance says
/// how far the next one may be. Any field can be checked this way; a
/// segment that runs along a wall at exactly the level is slow (steps of
/// [`TRACE_STEP_M`]).
pub fn trace_segment<F: ClearanceField + ?Sized>(
    field: &F,
    a: (f64, f64),
    b: (f64, f64),
    level: f64,
) -> bool {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return false;
    }
    let len = crate::geom::norm(b.0 - a.0, b.1 - a.1);
    let hard = level - TRACE_STEP_M;
    // A sample must keep half a step above the hard limit, so that the
    // balls around consecutive samples overlap.
    let accept = hard + TRACE_STEP_M / 2.0;
    let mut t = 0.0;
    loop {
        let p = if len > 0.0 {
            let s = (t / len).min(1.0);
            (a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s)
        } else {
            a
        };
        let f = field.clearance(p);
        if f < accept {
            return false;
        }
        if t >= len {
            return true;
        }
        t = (t + (f - hard).max(TRACE_STEP_M)).min(len);
    }
}

/// The ground of a [`GridMap`] as a clearance field: every cell that is
/// not free is a blocked square, and so is everything outside the map.
#[derive(Clone, Debug)]
pub struct RasterField {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    exact_below: f64,
    blocked: Vec<bool>,
    /// From each cell's centre to the nearest blocked cell's centre (the
    /// ring outside the map included), as a 3-4 chamfer distance: three
    /// units a cell straight, four diagonally ([`chamfer`]).
    centre_dist: Vec<u16>,
    /// The same to the nearest free cell's centre.
    free_dist: Vec<u16>,
    /// Cell offsets with the least distance, metres, between any point of
    /// a cell and any point of the cell at that offset, nearest first.
    offsets: Vec<(i32, i32, f64)>,
}

impl RasterField {
    /// The field of `map`, exact for distances below `exact_below` metres
    /// (at least one cell; non-finite counts as one cell).
    pub fn new(map: &GridMap, exact_below: f64) -> Self {
        let (w, h, res) = (map.width(), map.height(), map.resolution());
        let exact_below = if exact_below.is_finite() {
            exact_below.max(res)
        } else {
            res
        };
        let blocked: Vec<bool> = map.cells().iter().map(|&c| c != Cell::Free).collect();
        let centre_dist = chamfer(&blocked, w, h, true, true);
        let free_dist = chamfer(&blocked, w, h, false, false);
        // Every blocked square within this reach of a point must be looked
        // at; see `clearance`.
        let reach = exact_below + 3.0 * res;
        let k = (reach / res).ceil() as i32 + 1;
        let mut offsets = Vec::new();
        for dy in -k..=k {
            for dx in -k..=k {
                let gap = |d: i32| f64::from((d.abs() - 1).max(0));
                let lb = crate::geom::norm(gap(dx), gap(dy)) * res;
                if lb <= reach {
                    offsets.push((dx, dy, lb));
                }
            }
        }
        offsets.sort_by(|a, b| a.2.total_cmp(&b.2).then((a.1, a.0).cmp(&(b.1, b.0))));
        Self {
            width: w,
            height: h,
            resolution: res,
            origin: map.origin(),
            exact_below,
            blocked,
            centre_dist,
            free_dist,
            offsets,
        }
    }

    /// Cell edge, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The cell containing `p` and `p` in cell units, when `p` is on the map.
    fn locate(&self, p: (f64, f64)) -> Option<(usize, usize, f64, f64)> {
        let x = (p.0 - self.origin.0) / self.resolution;
        let y = (p.1 - self.origin.1) / self.resolution;
        if !(x >= 0.0 && y >= 0.0 && x < self.width as f64 && y < self.height as f64) {
            return None;
        }
        Some((x as usize, y as usize, x, y))
    }
}

impl RasterField {
    /// The clearance at `p`, and (when it is exact) the nearest blocked
    /// point in cell units and whether it is a corner of a blocked square.
    fn measure(&self, p: (f64, f64)) -> (f64, NearestInCells) {
        let Some((cx, cy, x, y)) = self.locate(p) else {
            return (0.0, None);
        };
        let i = cy * self.width + cx;
        if self.blocked[i] {
            return (0.0, Some(((x, y), true)));
        }
        let res = self.resolution;
        // From p to its cell's centre, and from a blocked centre to its
        // square, each at most half a diagonal.
        let lower = chamfer_lower(self.centre_dist[i]) * res - res * std::f64::consts::SQRT_2;
        if lower >= self.exact_below {
            return (lower, None);
        }
        // The ring outside the map: the distance to the map's edge.
        let (w, h) = (self.width as f64, self.height as f64);
        let edges = [
            (x, (0.0, y)),
            (w - x, (w, y)),
            (y, (x, 0.0)),
            (h - y, (x, h)),
        ];
        let (e, at) = edges
            .into_iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap_or((0.0, (x, y)));
        let mut best = e * res;
        let mut nearest = (at, false);
        for &(dx, dy, lb) in &self.offsets {
            if lb >= best {
                break;
            }
            let (nx, ny) = (cx as i64 + i64::from(dx), cy as i64 + i64::from(dy));
            if nx < 0 || ny < 0 || nx >= self.width as i64 || ny >= self.height as i64 {
                continue;
            }
            if !self.blocked[ny as usize * self.width + nx as usize] {
                continue;
            }
            let gx = (nx as f64 - x).max(x - (nx as f64 + 1.0)).max(0.0);
            let gy = (ny as f64 - y).max(y - (ny as f64 + 1.0)).max(0.0);
            let d = crate::geom::norm(gx, gy) * res;
            if d < best {
                best = d;
                let q = (
                    x.clamp(nx as f64, nx as f64 + 1.0),
                    y.clamp(ny as f64, ny as f64 + 1.0),
                );
                nearest = (q, gx > 0.0 && gy > 0.0);
            }
        }
        (best, Some(nearest))
    }
}

impl ClearanceField for RasterField {
    fn clearance(&self, p: (f64, f64)) -> f64 {
        self.measure(p).0
    }

    fn nearest(&self, p: (f64, f64)) -> Option<Nearest> {
        let (d, at) = self.measure(p);
        at.map(|((x, y), corner)| Nearest {
            distance: d,
            point: (
                self.origin.0 + x * self.resolution,
                self.origin.1 + y * self.resolution,
            ),
            corner,
        })
    }

    fn segment_clear(&self, a: (f64, f64), b: (f64, f64), level: f64) -> bool {
        let res = self.resolution;
        let hard = (level - TRACE_STEP_M) / res;
        let to = |p: (f64, f64)| ((p.0 - self.origin.0) / res, (p.1 - self.origin.1) / res);
        let (ca, cb) = (to(a), to(b));
        let (w, h) = (self.width as f64, self.height as f64);
        // The map's edge: the segment lies in the map, and its ends (the
        // rectangle being convex) keep the level from the edge.
        for p in [ca, cb] {
            if !(p.0 >= 0.0 && p.1 >= 0.0 && p.0 < w && p.1 < h) {
                return false;
            }
            if p.0.min(w - p.0).min(p.1).min(h - p.1) < hard {
                return false;
            }
        }
        // Then chunk by chunk: a chunk far enough from every blocked
        // centre is clear at once, else its nearby blocked squares are
        // measured.
        let len = crate::geom::norm(cb.0 - ca.0, cb.1 - ca.1);
        let chunk = 4.0;
        let pieces = ((len / chunk).ceil() as usize).max(1);
        for k in 0..pieces {
            let t0 = k as f64 / pieces as f64;
            let t1 = (k + 1) as f64 / pieces as f64;
            let p = (ca.0 + (cb.0 - ca.0) * t0, ca.1 + (cb.1 - ca.1) * t0);
            let q = (ca.0 + (cb.0 - ca.0) * t1, ca.1 + (cb.1 - ca.1) * t1);
            let m = ((p.0 + q.0) / 2.0, (p.1 + q.1) / 2.0);
            let half = len / pieces as f64 / 2.0;
            let (mx, my) = (m.0.floor() as usize, m.1.floor() as usize);
            let i = my.min(self.height - 1) * self.width + mx.min(self.width - 1);
            let lower = chamfer_lower(self.centre_dist[i]) - std::f64::consts::SQRT_2;
            if lower - half >= hard {
                continue;
            }
            let x0 = (p.0.min(q.0) - hard - 1.0).floor().max(0.0) as usize;
            let x1 = ((p.0.max(q.0) + hard + 1.0).floor() as usize).min(self.width - 1);
            let y0 = (p.1.min(q.1) - hard - 1.0).floor().max(0.0) as usize;
            let y1 = ((p.1.max(q.1) + hard + 1.0).floor() as usize).min(self.height - 1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if !self.blocked[y * self.width + x] {
                        continue;
                    }
                    let lo = (x as f64, y as f64);
                    if segment_box(p, q, lo, (lo.0 + 1.0, lo.1 + 1.0)) < hard {
                        return false;
                    }
                }
            }
        }
        true
    }

    fn exact_below(&self) -> f64 {
        self.exact_below
    }

    fn bounds(&self) -> Rect {
        Rect {
            min: self.origin,
            max: (
                self.origin.0 + self.width as f64 * self.resolution,
                self.origin.1 + self.height as f64 * self.resolution,
            ),
        }
    }

    fn skip(&self, p: (f64, f64), level: f64) -> f64 {
        let level = level.max(0.0);
        match self.locate(p) {
            None => self.bounds().distance(p) + level,
            Some((cx, cy, _, _)) => {
                let i = cy * self.width + cx;
                if self.blocked[i] {
                    // Out of the blocked ground first, then `level` beyond it.
                    let out = chamfer_lower(self.free_dist[i]) * self.resolution
                        - self.resolution * std::f64::consts::SQRT_2;
                    out.max(0.0) + level
                } else {
                    (level - self.clearance(p)).max(0.0)
                }
            }
        }
    }
}

/// The 3-4 chamfer distance transform of a `w` x `h` grid: for every cell,
/// the least sum of 3 per straight step and 4 per diagonal step to a cell
/// where `mask` equals `target` (saturating at `u16::MAX`); with
/// `edge_set`, the ring just outside the grid counts as such a cell. Two
/// passes, much cheaper than an exact Euclidean transform;
/// [`chamfer_lower`] turns it into a lower bound of the Euclidean distance.
fn chamfer(mask: &[bool], w: usize, h: usize, target: bool, edge_set: bool) -> Vec<u16> {
    let inf = u16::MAX;
    let mut d: Vec<u16> = mask
        .iter()
        .map(|&m| if m == target { 0 } else { inf })
        .collect();
    let edge = if edge_set { 3u16 } else { inf };
    let at = |d: &[u16], x: i64, y: i64, step: u16, diag: bool| -> u16 {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            if edge == inf {
                inf
            } else {
                // A cell of the ring, reached in one step.
                if diag {
                    4
                } else {
                    3
                }
            }
        } else {
            d[y as usize * w + x as usize].saturating_add(step)
        }
    };
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let i = y as usize * w + x as usize;
            let m = d[i]
                .min(at(&d, x - 1, y, 3, false))
                .min(at(&d, x, y - 1, 3, false))
                .min(at(&d, x - 1, y - 1, 4, true))
                .min(at(&d, x + 1, y - 1, 4, true));
            d[i] = m;
        }
    }
    for y in (0..h as i64).rev() {
        for x in (0..w as i64).rev() {
            let i = y as usize * w + x as usize;
            let m = d[i]
                .min(at(&d, x + 1, y, 3, false))
                .min(at(&d, x, y + 1, 3, false))
                .min(at(&d, x + 1, y + 1, 4, true))
                .min(at(&d, x - 1, y + 1, 4, true));
            d[i] = m;
        }
    }
    d
}

/// A lower bound, in cells, of the Euclidean distance behind a 3-4 chamfer
/// distance `d`: the chamfer length of a step `(a, b)`, `a >= b`, is
/// `3a + b`, at most `3 * 1.0541` times its Euclidean length.
fn chamfer_lower(d: u16) -> f64 {
    if d == u16::MAX {
        return f64::INFINITY;
    }
    f64::from(d) / (3.0 * 1.0541)
}

/// A spatial index of line segments: the exact distance from a point to the
/// nearest of them, found by looking only at nearby buckets.
#[derive(Clone, Debug)]
pub struct SegmentIndex {
    segments: Vec<Segment>,
    origin: (f64, f64),
    bucket: f64,
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<u32>>,
    /// For each bucket, every segment within `reach` of some point of it.
    near: Vec<Vec<u32>>,
    reach: f64,
}

/// Whether the segments `a`-`b` and `c`-`d` cross or touch.
pub(crate) fn segments_meet(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> bool {
    let cross = |o: (f64, f64), p: (f64, f64), q: (f64, f64)| {
        (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0)
    };
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    ((d1 > 0.0) != (d2 > 0.0) || d1 == 0.0 || d2 == 0.0)
        && ((d3 > 0.0) != (d4 > 0.0) || d3 == 0.0 || d4 == 0.0)
}

/// Distance between the segments `a`-`b` and `c`-`d`.
pub fn segment_segment(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> f64 {
    if segments_meet(a, b, c, d) {
        let touch = [
            point_segment(a, c, d).0,
            point_segment(b, c, d).0,
            point_segment(c, a, b).0,
            point_segment(d, a, b).0,
        ];
        // Collinear non-overlapping segments "meet" by the sign test only
        // when they touch; a real crossing is distance 0.
        let m = touch.iter().copied().fold(f64::INFINITY, f64::min);
        let cross = |o: (f64, f64), p: (f64, f64), q: (f64, f64)| {
            (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0)
        };
        if cross(a, b, c) != 0.0 || cross(a, b, d) != 0.0 {
            return 0.0;
        }
        return m;
    }
    point_segment(a, c, d)
        .0
        .min(point_segment(b, c, d).0)
        .min(point_segment(c, a, b).0)
        .min(point_segment(d, a, b).0)
}

/// Distance from the segment `a`-`b` to the axis-aligned box `lo`-`hi`.
fn segment_box(a: (f64, f64), b: (f64, f64), lo: (f64, f64), hi: (f64, f64)) -> f64 {
    let inside = |p: (f64, f64)| p.0 >= lo.0 && p.0 <= hi.0 && p.1 >= lo.1 && p.1 <= hi.1;
    if inside(a) || inside(b) {
        return 0.0;
    }
    let corners = [lo, (hi.0, lo.1), hi, (lo.0, hi.1)];
    let mut best = f64::INFINITY;
    for k in 0..4 {
        best = best.min(segment_segment(a, b, corners[k], corners[(k + 1) % 4]));
    }
    best
}

/// Distance from `p` to the segment `a`-`b`, and the nearest point on it.
pub fn point_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> (f64, (f64, f64)) {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let len2 = vx * vx + vy * vy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * vx + (p.1 - a.1) * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = (a.0 + vx * t, a.1 + vy * t);
    (crate::geom::norm(p.0 - q.0, p.1 - q.1), q)
}

impl SegmentIndex {
    /// An index of `segments` with square buckets of about `bucket` metres
    /// (at least a millimetre). Queries closer than `reach` metres look at
    /// one bucket only. Segments with a non-finite end are dropped.
    pub fn new(segments: Vec<Segment>, bucket: f64, reach: f64) -> Self {
        let reach = if reach.is_finite() {
            reach.max(0.0)
        } else {
            0.0
        };
        let segments: Vec<_> = segments
            .into_iter()
            .filter(|(a, b)| {
                a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()
            })
            .collect();
        let bucket = if bucket.is_finite() {
            bucket.max(1e-3)
        } else {
            1.0
        };
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (a, b) in &segments {
            x0 = x0.min(a.0).min(b.0);
            y0 = y0.min(a.1).min(b.1);
            x1 = x1.max(a.0).max(b.0);
            y1 = y1.max(a.1).max(b.1);
        }
        if segments.is_empty() {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        // Keep the bucket count sane for huge extents.
        let span = (x1 - x0).max(y1 - y0);
        let bucket = bucket.max(span / 4096.0);
        let nx = ((x1 - x0) / bucket).floor() as usize + 1;
        let ny = ((y1 - y0) / bucket).floor() as usize + 1;
        let mut buckets = vec![Vec::new(); nx * ny];
        for (k, (a, b)) in segments.iter().enumerate() {
            let bx0 = ((a.0.min(b.0) - x0) / bucket).floor() as usize;
            let bx1 = (((a.0.max(b.0) - x0) / bucket).floor() as usize).min(nx - 1);
            let by0 = ((a.1.min(b.1) - y0) / bucket).floor() as usize;
            let by1 = (((a.1.max(b.1) - y0) / bucket).floor() as usize).min(ny - 1);
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    // Only buckets the segment actually comes near.
                    let c = (
                        x0 + (bx as f64 + 0.5) * bucket,
                        y0 + (by as f64 + 0.5) * bucket,
                    );
                    if point_segment(c, *a, *b).0 <= bucket * std::f64::consts::FRAC_1_SQRT_2 + 1e-9
                    {
                        buckets[by * nx + bx].push(k as u32);
                    }
                }
            }
        }
        // Near lists: a segment within `reach` of a bucket comes within
        // reach plus half a diagonal of its centre.
        let mut near = vec![Vec::new(); nx * ny];
        let grow = reach + bucket * std::f64::consts::FRAC_1_SQRT_2 + 1e-9;
        let cell =
            |x: f64, o: f64, n: usize| (((x - o) / bucket).floor().max(0.0) as usize).min(n - 1);
        for (k, (a, b)) in segments.iter().enumerate() {
            let (bx0, bx1) = (
                cell(a.0.min(b.0) - grow, x0, nx),
                cell(a.0.max(b.0) + grow, x0, nx),
            );
            let (by0, by1) = (
                cell(a.1.min(b.1) - grow, y0, ny),
                cell(a.1.max(b.1) + grow, y0, ny),
            );
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    let c = (
                        x0 + (bx as f64 + 0.5) * bucket,
                        y0 + (by as f64 + 0.5) * bucket,
                    );
                    if point_segment(c, *a, *b).0 <= grow {
                        near[by * nx + bx].push(k as u32);
                    }
                }
            }
        }
        Self {
            segments,
            origin: (x0, y0),
            bucket,
            nx,
            ny,
            buckets,
            near,
            reach,
        }
    }

    /// The indexed segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The nearest segment to `p` closer than `limit`: its index, the
    /// distance and the nearest point on it. `None` when none is that close.
    pub fn nearest(&self, p: (f64, f64), limit: f64) -> Option<(usize, f64, (f64, f64))> {
        if self.segments.is_empty() || !(p.0.is_finite() && p.1.is_finite()) {
            return None;
        }
        let b = self.bucket;
        let fx = ((p.0 - self.origin.0) / b).floor();
        let fy = ((p.1 - self.origin.1) / b).floor();
        let mut best: Option<(usize, f64, (f64, f64))> = None;
        if limit <= self.reach
            && fx >= 0.0
            && fy >= 0.0
            && fx < self.nx as f64
            && fy < self.ny as f64
        {
            // One bucket's near list holds every segment that close.
            for &k in &self.near[fy as usize * self.nx + fx as usize] {
                let (a, q) = self.segments[k as usize];
                let (d, at) = point_segment(p, a, q);
                if d < limit && best.is_none_or(|(_, bd, _)| d < bd) {
                    best = Some((k as usize, d, at));
                }
            }
            return best;
        }
        if limit <= self.reach && self.near.is_empty() {
            return None;
        }
        let cx = fx.clamp(0.0, (self.nx - 1) as f64) as i64;
        let cy = fy.clamp(0.0, (self.ny - 1) as f64) as i64;
        let max_ring = self.nx.max(self.ny) as i64;
        // Buckets of ring k lie at least (k - 1) buckets from p's bucket
        // (p projected onto the grid when it lies outside).
        let grid = Rect {
            min: self.origin,
            max: (
                self.origin.0 + self.nx as f64 * b,
                self.origin.1 + self.ny as f64 * b,
            ),
        };
        let outside = grid.distance(p);
        for ring in 0..=max_ring {
            let lower = crate::geom::norm((ring - 1).max(0) as f64 * b, outside);
            let bound = best.map_or(limit, |(_, d, _)| d.min(limit));
            if lower >= bound {
                break;
            }
            for by in (cy - ring)..=(cy + ring) {
                if by < 0 || by >= self.ny as i64 {
                    continue;
                }
                for bx in (cx - ring)..=(cx + ring) {
                    if bx < 0 || bx >= self.nx as i64 {
                        continue;
                    }
                    if (bx - cx).abs() != ring && (by - cy).abs() != ring {
                        continue;
                    }
                    // Skip a bucket that lies farther than the best so far.
                    let rect = Rect {
                        min: (self.origin.0 + bx as f64 * b, self.origin.1 + by as f64 * b),
                        max: (
                            self.origin.0 + (bx + 1) as f64 * b,
                            self.origin.1 + (by + 1) as f64 * b,
                        ),
                    };
                    let bound = best.map_or(limit, |(_, d, _)| d.min(limit));
                    if rect.distance(p) >= bound {
                        continue;
                    }
                    for &k in &self.buckets[by as usize * self.nx + bx as usize] {
                        let (a, q) = self.segments[k as usize];
                        let (d, at) = point_segment(p, a, q);
                        if d < limit && best.is_none_or(|(_, bd, _)| d < bd) {
                            best = Some((k as usize, d, at));
                        }
                    }
                }
            }
        }
        best
    }

    /// Calls `visit` with every segment that comes within `radius` of `p`
    /// (possibly more than once); stops and returns `true` as soon as
    /// `visit` does.
    pub fn any_near(
        &self,
        p: (f64, f64),
        radius: f64,
        mut visit: impl FnMut((f64, f64), (f64, f64)) -> bool,
    ) -> bool {
        if self.segments.is_empty() || !(p.0.is_finite() && p.1.is_finite() && radius >= 0.0) {
            return false;
        }
        let b = self.bucket;
        let cell = |x: f64, o: f64, n: usize| (((x - o) / b).floor().max(0.0) as usize).min(n - 1);
        let (x0, x1) = (
            cell(p.0 - radius, self.origin.0, self.nx),
            cell(p.0 + radius, self.origin.0, self.nx),
        );
        let (y0, y1) = (
            cell(p.1 - radius, self.origin.1, self.ny),
            cell(p.1 + radius, self.origin.1, self.ny),
        );
        for by in y0..=y1 {
            for bx in x0..=x1 {
                for &k in &self.buckets[by * self.nx + bx] {
                    let (a, q) = self.segments[k as usize];
                    if point_segment(p, a, q).0 <= radius && visit(a, q) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Distance from `p` to the nearest segment, or `limit` when none is
    /// closer than `limit`.
    pub fn distance(&self, p: (f64, f64), limit: f64) -> f64 {
        self.nearest(p, limit).map_or(limit, |(_, d, _)| d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: distance from `p` to the nearest blocked square of
    /// `map`, or to the outside.
    fn brute(map: &GridMap, p: (f64, f64)) -> f64 {
        let res = map.resolution();
        let (ox, oy) = map.origin();
        let (w, h) = (map.width() as f64 * res, map.height() as f64 * res);
        let (x, y) = (p.0 - ox, p.1 - oy);
        if !(x >= 0.0 && y >= 0.0 && x < w && y < h) {
            return 0.0;
        }
        let mut best = x.min(w - x).min(y).min(h - y);
        for cy in 0..map.height() {
            for cx in 0..map.width() {
                if map.get(cx as i64, cy as i64) == Cell::Free {
                    continue;
                }
                let (x0, y0) = (cx as f64 * res, cy as f64 * res);
                let gx = (x0 - x).max(x - x0 - res).max(0.0);
                let gy = (y0 - y).max(y - y0 - res).max(0.0);
                best = best.min(crate::geom::norm(gx, gy));
            }
        }
        best
    }

    fn garden() -> GridMap {
        let mut m = GridMap::new(30, 20, 0.1, (-1.0, 2.0), Cell::Free);
        for (x, y) in [(10, 10), (11, 10), (11, 11), (20, 3), (5, 15)] {
            m.set(x, y, Cell::Occupied);
        }
        m.set(25, 12, Cell::Unknown);
        m
    }

    #[test]
    fn raster_clearance_is_the_distance_to_blocked_squares() {
        let m = garden();
        let f = RasterField::new(&m, 0.6);
        let mut seed = 12345u64;
        for _ in 0..2000 {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = -1.2 + (seed >> 33) as f64 / (1u64 << 31) as f64 * 3.4;
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = 1.8 + (seed >> 33) as f64 / (1u64 << 31) as f64 * 2.4;
            let exact = brute(&m, (x, y));
            let got = f.clearance((x, y));
            if exact < f.exact_below() {
                assert!((got - exact).abs() < 1e-9, "({x}, {y}): {got} vs {exact}");
            } else {
                assert!(got >= f.exact_below() && got <= exact + 1e-9, "({x}, {y})");
            }
        }
        assert_eq!(f.clearance((f64::NAN, 3.0)), 0.0);
        assert_eq!(
            f.clearance((0.05, 3.05)),
            0.0,
            "inside the blocked (10, 10)"
        );
    }

    #[test]
    fn skip_never_jumps_into_clear_ground() {
        let mut m = GridMap::new(40, 10, 0.1, (0.0, 0.0), Cell::Free);
        for x in 10..30 {
            for y in 0..10 {
                m.set(x, y, Cell::Occupied);
            }
        }
        let f = RasterField::new(&m, 0.5);
        let level = 0.2;
        // From inside the block, skipping lands short of clearance 0.2.
        let p = (1.5, 0.5);
        let s = f.skip(p, level);
        assert!(s > 0.5, "{s}");
        let q = (p.0 - s + 1e-6, p.1);
        assert!(f.clearance(q) < level + 1e-6, "{}", f.clearance(q));
        assert!(f.skip((-1.0, 0.5), level) >= 1.0 + level);
    }

    #[test]
    fn segments_are_traced_exactly() {
        let m = garden();
        let f = RasterField::new(&m, 0.6);
        // Row y = 3.05 passes through the blocked cell (10, 10).
        assert!(!segment_is_clear(&f, (-0.5, 3.05), (1.5, 3.05), 0.05));
        // At y = 3.45 the segment keeps 0.25 m from the top of (11, 11).
        assert!(segment_is_clear(&f, (0.0, 3.45), (0.3, 3.45), 0.245));
        assert!(!segment_is_clear(&f, (0.0, 3.45), (0.3, 3.45), 0.26));
        assert!(!segment_is_clear(&f, (0.0, 3.45), (f64::NAN, 3.45), 0.1));
        assert!(segment_is_clear(&f, (0.5, 3.5), (0.5, 3.5), 0.1));
    }

    #[test]
    fn segment_index_finds_the_nearest() {
        let segs = vec![
            ((0.0, 0.0), (10.0, 0.0)),
            ((0.0, 5.0), (0.0, 6.0)),
            ((20.0, 20.0), (21.0, 21.0)),
        ];
        let idx = SegmentIndex::new(segs.clone(), 0.5, 1.0);
        let mut seed = 7u64;
        for _ in 0..500 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let x = -5.0 + (seed >> 40) as f64 / (1u64 << 24) as f64 * 30.0;
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let y = -5.0 + (seed >> 40) as f64 / (1u64 << 24) as f64 * 30.0;
            let brute = segs
                .iter()
                .map(|(a, b)| point_segment((x, y), *a, *b).0)
                .fold(f64::INFINITY, f64::min);
            let got = idx.distance((x, y), 100.0);
            assert!((got - brute).abs() < 1e-9, "({x},{y}) {got} {brute}");
            let capped = idx.distance((x, y), 1.0);
            assert!((capped - brute.min(1.0)).abs() < 1e-9);
        }
        assert!(SegmentIndex::new(vec![], 1.0, 1.0)
            .nearest((0.0, 0.0), 5.0)
            .is_none());
    }
}
