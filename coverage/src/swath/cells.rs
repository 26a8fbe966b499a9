//! Boustrophedon cells and their lines, for one swath angle.
//!
//! In a frame rotated so that the lines run along `u`, the *line region*
//! is where a line's centre may run and still sweep something new: its
//! clearance is at least the level, and (near an obstacle that gets a lap)
//! some part of the mower's cross-section there lies outside the lap's
//! swath. Fine scan lines a few centimetres apart find the region's free
//! intervals; runs of intervals that neither split nor merge form the
//! cells (a boustrophedon decomposition), and every split, merge, top and
//! bottom is located exactly by bisection.
//!
//! Each cell then gets its own lines, evenly spaced at most one swath
//! apart between its bottom and its top. A bottom or top on a wall gets a
//! line exactly on it (so a wall parallel to the lines is swept right up
//! to it); one on a lap is left to the lap; at a split the cell below owns
//! the line, at a merge the cell above, so neighbouring cells never leave
//! more than a swath between their lines.

use std::collections::HashMap;

use crate::field::{ClearanceField, SegmentIndex};

use super::samples::Samples;

/// A rotation: lines run along `d`, and are stacked along `n`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Frame {
    pub d: (f64, f64),
    pub n: (f64, f64),
}

impl Frame {
    /// Lines at angle `theta` (radians) from the x axis.
    pub fn new(theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        Self {
            d: (c, s),
            n: (-s, c),
        }
    }

    /// The world point of frame coordinates `(u, v)`.
    pub fn world(&self, u: f64, v: f64) -> (f64, f64) {
        (u * self.d.0 + v * self.n.0, u * self.d.1 + v * self.n.1)
    }

    /// The frame coordinates of world point `p`.
    pub fn uv(&self, p: (f64, f64)) -> (f64, f64) {
        (
            p.0 * self.d.0 + p.1 * self.d.1,
            p.0 * self.n.0 + p.1 * self.n.1,
        )
    }
}

/// The least step of the scans, metres.
const MIN_STEP: f64 = 0.002;
/// Probes of lines longer than this sample rather than scan, metres.
const SCAN_PROBE_M: f64 = 30.0;
/// The least step of a scan inside the region, metres. A line along a wall
/// at exactly the level would otherwise crawl; what a coarser step might
/// miss (a bump of a wall into the line narrower than this) the final
/// check of every segment catches.
const MIN_STEP_INSIDE: f64 = 0.01;
/// Interval ends are located to this, metres.
const EXACT: f64 = 1e-5;
/// Levels (tops, bottoms, splits, merges, steps) are located to this,
/// metres; a level on a wall is then moved onto it exactly.
const EXACT_V: f64 = 1e-4;
/// Near a lap, a line stops once less than this fraction of the cut width
/// of its swath would fall outside the lap's swath: the rest is left to the
/// lap and the turns beside it, which sweep it anyway.
const LAP_SLACK: f64 = 0.2;
/// A point this little closer to a wall than the level is still on it.
const WALL_TOL: f64 = 1e-9;

/// Where line centres may run: see the module documentation.
pub(crate) struct Region<'a> {
    pub field: &'a dyn ClearanceField,
    pub samples: &'a Samples,
    /// The laps' segments, when there are laps.
    pub laps: Option<&'a SegmentIndex>,
    /// The clearance a centre needs.
    pub level: f64,
    /// The clearance of the laps.
    pub safe: f64,
    /// Half the cut width.
    pub r: f64,
    pub frame: Frame,
}

impl Region<'_> {
    /// The region's value at `p` (at least 0 inside) split into its wall
    /// part and its lap part.
    pub(crate) fn parts(&self, p: (f64, f64)) -> (f64, f64) {
        let f = self.field.clearance(p);
        let Some(laps) = self.laps else {
            return (f - self.level, f64::INFINITY);
        };
        // Near the curve a lap follows (the lap as far away as the safe
        // clearance is), the safe clearance holds.
        let limit = 4.0 * self.r;
        let wall = if self.near_lap(laps, p, f) {
            f - self.safe
        } else {
            f - self.level
        };
        // Each end of the mower's cross-section: how far from the laps. An
        // end nearer an obstacle than its lap is covered by the lap (or is
        // no lawn at all).
        let n = self.frame.n;
        let end = |e: (f64, f64)| {
            let d = laps.distance(e, limit);
            if d < 2.0 * self.r && self.field.clearance(e) < self.safe {
                0.0
            } else {
                d
            }
        };
        let a = end((p.0 + self.r * n.0, p.1 + self.r * n.1));
        let lap = if a >= limit {
            limit - self.r
        } else {
            a.max(end((p.0 - self.r * n.0, p.1 - self.r * n.1))) - self.r - LAP_SLACK * 2.0 * self.r
        };
        (wall, lap)
    }

    /// Whether `p` is in the region (a point exactly on a wall is).
    fn inside(&self, p: (f64, f64)) -> bool {
        let (w, l) = self.parts(p);
        w >= -WALL_TOL && l >= 0.0
    }

    /// Moves a point just inside a wall-bound edge of the region onto the
    /// wall, along `dir` (a unit vector towards the wall): one Newton step
    /// on the clearance, kept when the clearance there is the level. A
    /// straight wall is then met exactly.
    fn onto_wall(&self, p: (f64, f64), dir: (f64, f64)) -> (f64, f64) {
        let (w, l) = self.parts(p);
        if !(w >= 0.0 && w < l) {
            return p;
        }
        let d = 1e-4;
        let q = (p.0 + d * dir.0, p.1 + d * dir.1);
        let slope = (self.field.clearance(q) - self.field.clearance(p)) / d;
        if slope > -0.5 {
            return p;
        }
        let t = w / -slope;
        let r = (p.0 + t * dir.0, p.1 + t * dir.1);
        let (rw, rl) = self.parts(r);
        if rw.abs() <= WALL_TOL && rl >= 0.0 && t <= 2.0 * EXACT_V {
            r
        } else {
            p
        }
    }

    /// The free intervals `(a, b)` (frame `u`) of the line at `v` between
    /// `u0` and `u1`, in the reachable part of the lawn, in order.
    pub fn scan(&self, v: f64, u0: f64, u1: f64) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        if !(u0.is_finite() && u1.is_finite() && v.is_finite()) || u1 <= u0 {
            return out;
        }
        let at = |u: f64| self.frame.world(u, v);
        let mut u = u0;
        let mut prev = u0;
        let mut start: Option<f64> = None;
        let mut last_in = u0;
        loop {
            let p = at(u);
            let (w, l) = self.parts(p);
            let inside = w >= -WALL_TOL && l >= 0.0;
            match (inside, start) {
                (true, None) => {
                    // Entered between `prev` (outside) and `u`.
                    start = Some(if u > u0 {
                        self.boundary(v, prev, u, false)
                    } else {
                        u
                    });
                }
                (false, Some(a)) => {
                    out.push((a, self.boundary(v, last_in, u, true)));
                    start = None;
                }
                _ => {}
            }
            if inside {
                last_in = u;
            }
            if u >= u1 {
                break;
            }
            let step = self.step(p, w, l, inside);
            prev = u;
            u = (u + step).min(u1);
        }
        if let Some(a) = start {
            out.push((a, last_in));
        }
        out.retain(|&(a, b)| {
            let m = at((a + b) / 2.0);
            self.samples.is_reachable(self.field, m) || {
                // A short interval whose middle sits off the samples: try its ends.
                self.samples.is_reachable(self.field, at(a))
                    || self.samples.is_reachable(self.field, at(b))
            }
        });
        out
    }

    /// Whether the line at `v` meets the region between `u0` and `u1`: by
    /// a scan up to [`SCAN_PROBE_M`], beyond that among samples one
    /// centimetre apart (at most 4001 of them), a quick probe where a scan
    /// would have to prove a long line empty along a wall.
    pub fn probe(&self, v: f64, u0: f64, u1: f64) -> bool {
        if !(u0.is_finite() && u1.is_finite() && v.is_finite()) || u1 < u0 {
            return false;
        }
        if u1 - u0 <= SCAN_PROBE_M {
            return self.meets(v, u0, u1).is_some();
        }
        let n = (((u1 - u0) / 0.01).ceil() as usize).clamp(8, 4000);
        (0..=n).any(|k| {
            let p = self.frame.world(u0 + (u1 - u0) * k as f64 / n as f64, v);
            self.inside(p) && self.samples.is_reachable(self.field, p)
        })
    }

    /// Whether the line at `v` meets the region between `u0` and `u1` (in
    /// the reachable part), and where first: scanning stops there.
    pub fn meets(&self, v: f64, u0: f64, u1: f64) -> Option<f64> {
        if !(u0.is_finite() && u1.is_finite() && v.is_finite()) || u1 < u0 {
            return None;
        }
        let mut u = u0;
        loop {
            let p = self.frame.world(u, v);
            let (w, l) = self.parts(p);
            let inside = w >= -WALL_TOL && l >= 0.0;
            if inside && self.samples.is_reachable(self.field, p) {
                return Some(u);
            }
            if u >= u1 {
                return None;
            }
            u = (u + self.step(p, w, l, inside)).min(u1);
        }
    }

    /// The next step of a scan from `p` (with region parts `w`, `l`).
    fn step(&self, p: (f64, f64), w: f64, l: f64, inside: bool) -> f64 {
        if inside {
            return w.min(l.max(0.01)).max(MIN_STEP_INSIDE);
        }
        let mut s: f64 = MIN_STEP;
        if w < 0.0 {
            // Just below the level (along a wall) the Lipschitz steps would
            // crawl; what a centimetre step skips is too thin to matter.
            s = s.max(self.field.skip(p, self.level));
            if w > -MIN_STEP {
                s = s.max(MIN_STEP_INSIDE);
            }
        }
        if l < 0.0 {
            s = s.max(-l);
        }
        s
    }

    /// Bisects between `a` and `b` on the line at `v` for the region's
    /// edge: returns the point on the inside side (`a` inside when
    /// `leaving`, else `b` inside).
    fn boundary(&self, v: f64, a: f64, b: f64, leaving: bool) -> f64 {
        let (mut lo, mut hi) = (a, b);
        // `lo` is always on the side where `a` lies.
        while (hi - lo).abs() > EXACT {
            let m = (lo + hi) / 2.0;
            let inside = self.inside(self.frame.world(m, v));
            if inside == leaving {
                lo = m;
            } else {
                hi = m;
            }
        }
        let (inner, sign) = if leaving { (lo, 1.0) } else { (hi, -1.0) };
        let d = self.frame.d;
        let p = self.onto_wall(self.frame.world(inner, v), (sign * d.0, sign * d.1));
        let (u, _) = self.frame.uv(p);
        if (u - inner).abs() <= 10.0 * EXACT {
            u
        } else {
            inner
        }
    }

    /// The range of `u` where the line at `v` crosses `bounds` (the field's
    /// bounds), if it does.
    pub fn span(&self, v: f64) -> Option<(f64, f64)> {
        let b = self.field.bounds();
        // Clip the line {u d + v n} to the rectangle: u range per axis.
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let base = self.frame.world(0.0, v);
        for (axis, (min, max)) in [(0, (b.min.0, b.max.0)), (1, (b.min.1, b.max.1))] {
            let (o, d) = if axis == 0 {
                (base.0, self.frame.d.0)
            } else {
                (base.1, self.frame.d.1)
            };
            if d.abs() < 1e-12 {
                if o < min || o > max {
                    return None;
                }
            } else {
                let (t0, t1) = ((min - o) / d, (max - o) / d);
                lo = lo.max(t0.min(t1));
                hi = hi.min(t0.max(t1));
            }
        }
        (lo <= hi).then_some((lo, hi))
    }

    /// The full scan of the line at `v`.
    pub fn scan_line(&self, v: f64) -> Vec<(f64, f64)> {
        match self.span(v) {
            Some((a, b)) => self.scan(v, a, b),
            None => Vec::new(),
        }
    }

    /// Whether the region's edge near `p` is a wall rather than a lap: the
    /// curve of a lap lies as far from its lap as the safe clearance; any
    /// other edge does not.
    fn wall_bound(&self, p: (f64, f64)) -> bool {
        self.laps
            .is_none_or(|laps| !self.near_lap(laps, p, self.field.clearance(p)))
    }

    /// Whether the nearest edge to `p` (of clearance `f`) is a lapped curve.
    fn near_lap(&self, laps: &SegmentIndex, p: (f64, f64), f: f64) -> bool {
        laps.distance(p, 4.0 * self.r) < (f - self.safe).abs() + 0.02
    }
}

/// One line of a cell: at `v`, from `a` to `b` (frame coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Line {
    pub v: f64,
    pub a: f64,
    pub b: f64,
    /// Whether the `a` end, and the `b` end, stop at a wall (not a lap).
    pub wall_a: bool,
    pub wall_b: bool,
}

/// A cell: its lines from bottom to top.
#[derive(Clone, Debug, Default)]
pub(crate) struct Block {
    pub lines: Vec<Line>,
}

/// How a cell ends at its bottom or top.
#[derive(Clone, Copy, Debug, PartialEq)]
enum End {
    /// Nothing beyond: a wall or a lap.
    Closed,
    /// A split (at the top) or merge (at the bottom): this cell owns the
    /// line there.
    Owner,
    /// The other side of a split or merge owned by the given cell.
    Child(usize),
}

/// A cell's bottom or top.
#[derive(Clone, Copy, Debug)]
struct Edge {
    /// How the cell ends there.
    end: End,
    /// The level of the edge (unused for a child, whose level is its
    /// owner's line).
    v: f64,
    /// Whether the cell gets a line exactly on the edge: a wall, or a step
    /// the cell owns.
    on_wall: bool,
}

/// Each interval's neighbours on the next line (up or down): for every
/// scan line, for every interval, the indices of those it overlaps.
type Links = Vec<Vec<Vec<usize>>>;

/// The fine scan of the region the cells are read from.
struct Scan {
    /// The level of the lowest scan line.
    vmin: f64,
    /// The scan lines' levels, from `vmin` up, `fine` apart.
    vs: Vec<f64>,
    /// Each scan line's free intervals, in order.
    ivs: Vec<Vec<(f64, f64)>>,
    /// For each interval, the overlapping intervals of the line above.
    up: Links,
    /// For each interval, the overlapping intervals of the line below.
    down: Links,
}

/// A step between two scan lines: an interval's end jumps by more than a
/// swath (a wall parallel to the lines ends there).
#[derive(Clone, Copy, Debug)]
struct Step {
    /// The level of the step.
    v: f64,
    /// The lower interval reaches farther out (a wall above its overhang):
    /// the lower cell owns the line there.
    lower_owns: bool,
    /// The upper interval reaches farther out: the upper cell owns it.
    upper_owns: bool,
}

/// The cells: chains of intervals with one neighbour each way, broken at
/// steps, numbered bottom first.
struct Cells {
    /// For each interval of the scan, its cell.
    cell_of: Vec<Vec<usize>>,
    /// The steps a chain was broken at, by the interval `(line, index)`
    /// just above the step.
    steps: HashMap<(usize, usize), Step>,
    /// Each cell's intervals `(line, index)`, bottom to top.
    chains: Vec<Vec<(usize, usize)>>,
}

/// Locates levels exactly (tops, bottoms, splits, merges, steps) with
/// local scans around the intervals of the fine scan.
struct Levels<'r, 'a> {
    region: &'r Region<'a>,
    /// The most the lines of a cell are apart.
    spacing: f64,
    /// The spacing of the scan lines.
    fine: f64,
    /// How far beyond an interval a local scan looks: four scan lines.
    slack: f64,
}

/// Whether the intervals `x` and `y` share a point.
fn overlap(x: (f64, f64), y: (f64, f64)) -> bool {
    x.0.max(y.0) <= x.1.min(y.1)
}

/// The level in `[lo, hi]` where `pred` turns true (false at `lo`, true at
/// `hi`), by bisection to [`EXACT_V`]; the value returned is on the true
/// side.
fn bisect(mut lo: f64, mut hi: f64, pred: &dyn Fn(f64) -> bool) -> f64 {
    while hi - lo > EXACT_V {
        let m = (lo + hi) / 2.0;
        if pred(m) {
            hi = m;
        } else {
            lo = m;
        }
    }
    hi
}

/// The decomposition of the region into cells with their lines, for lines
/// `spacing` apart at most, scanning every `fine` metres.
pub(crate) fn decompose(region: &Region<'_>, spacing: f64, fine: f64) -> Vec<Block> {
    let Some(scan) = Scan::new(region, fine) else {
        return Vec::new();
    };
    let levels = Levels {
        region,
        spacing,
        fine,
        slack: 4.0 * fine,
    };
    let cells = chain_cells(&scan, &levels);
    let (bottom, top): (Vec<Edge>, Vec<Edge>) = (0..cells.chains.len())
        .map(|c| {
            (
                cell_bottom(&scan, &cells, &levels, c),
                cell_top(&scan, &cells, &levels, c),
            )
        })
        .unzip();
    lay_lines(&scan, &cells, &bottom, &top, &levels)
}

/// The range of `v` the reachable samples span, widened by one sample
/// spacing each way; `None` when no sample is reachable.
fn reachable_span(region: &Region<'_>) -> Option<(f64, f64)> {
    let s = region.samples;
    let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, &r) in s.reach.iter().enumerate() {
        if r {
            let v = region.frame.uv(s.pos(i)).1;
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
    }
    if vmin > vmax {
        return None;
    }
    Some((vmin - s.h, vmax + s.h))
}

/// For each interval of `ivs` (scan lines bottom to top), the intervals it
/// overlaps on the line above and on the line below.
fn link_neighbours(ivs: &[Vec<(f64, f64)>]) -> (Links, Links) {
    let mut up: Links = ivs.iter().map(|l| vec![Vec::new(); l.len()]).collect();
    let mut down: Links = up.clone();
    for j in 0..ivs.len().saturating_sub(1) {
        for (k, &x) in ivs[j].iter().enumerate() {
            for (m, &y) in ivs[j + 1].iter().enumerate() {
                if overlap(x, y) {
                    up[j][k].push(m);
                    down[j + 1][m].push(k);
                }
            }
        }
    }
    (up, down)
}

impl Scan {
    /// Scans the region along lines `fine` apart across the reachable
    /// span and links each interval to those it overlaps on the lines
    /// below and above; `None` when nothing is reachable.
    fn new(region: &Region<'_>, fine: f64) -> Option<Self> {
        let (vmin, vmax) = reachable_span(region)?;
        let nlines = ((vmax - vmin) / fine).ceil() as usize + 1;
        let vs: Vec<f64> = (0..nlines).map(|j| vmin + j as f64 * fine).collect();
        let ivs: Vec<Vec<(f64, f64)>> = vs.iter().map(|&v| region.scan_line(v)).collect();
        let (up, down) = link_neighbours(&ivs);
        Some(Self {
            vmin,
            vs,
            ivs,
            up,
            down,
        })
    }
}

impl Levels<'_, '_> {
    /// A level `v` found just inside a wall, moved onto it (at `u`, the
    /// wall being towards `sign` n); `v` itself when the wall is not met
    /// within a few [`EXACT_V`].
    fn snap(&self, v: f64, u: f64, sign: f64) -> f64 {
        let region = self.region;
        let n = region.frame.n;
        let q = region.onto_wall(region.frame.world(u, v), (sign * n.0, sign * n.1));
        let w = region.frame.uv(q).1;
        if (w - v).abs() <= 2.0 * EXACT_V {
            w
        } else {
            v
        }
    }

    /// Where the gaps between neighbouring intervals `ivs` (sorted, at one
    /// end of [lo, hi]) close: each gap is watched in a window of its own.
    /// With `opening`, gaps are closed at `lo` and open at `hi`: the level
    /// where the first opens (the split); else open at `lo`, closed at
    /// `hi`: where the last closes (the merge). Also the middle of that gap.
    fn gaps_close(
        &self,
        ivs: &[(f64, f64)],
        lo: f64,
        hi: f64,
        opening: bool,
    ) -> (f64, Option<f64>) {
        let mut best: Option<(f64, f64)> = None;
        for w in ivs.windows(2) {
            let (g0, g1) = (w[0].1, w[1].0);
            if g1 < g0 {
                continue;
            }
            let (x0, x1) = (g0 - self.slack, g1 + self.slack);
            // Closed: one interval spans the whole window.
            let closed = |v: f64| {
                let got = self.region.scan(v, x0, x1);
                got.len() == 1 && got[0].0 <= x0 + EXACT && got[0].1 >= x1 - EXACT
            };
            let v = if opening {
                // Lowest level where the gap is open.
                bisect(lo, hi, &|v| !closed(v))
            } else {
                // Lowest level where it is closed.
                bisect(lo, hi, &closed)
            };
            let m = (g0 + g1) / 2.0;
            let better = match best {
                None => true,
                Some((b, _)) => (opening && v < b) || (!opening && v > b),
            };
            if better {
                best = Some((v, m));
            }
        }
        match best {
            Some((v, m)) => (v, Some(m)),
            None => (if opening { lo } else { hi }, None),
        }
    }

    /// The step between the interval `lower` on the scan line at `v0` and
    /// the interval `upper` on the one at `v1` above it, if an end jumps by
    /// more than the spacing there: its level and which side owns the line.
    fn step(&self, v0: f64, v1: f64, lower: (f64, f64), upper: (f64, f64)) -> Option<Step> {
        let (region, fine, slack) = (self.region, self.fine, self.slack);
        let common = (lower.0.max(upper.0), lower.1.min(upper.1));
        // Only the neighbourhood of the end is scanned: the interval that
        // reaches into the common part is the one.
        let end_at = |v: f64, left: bool| -> Option<f64> {
            let (x0, x1) = if left {
                (lower.0.min(upper.0) - slack, common.0 + fine)
            } else {
                (common.1 - fine, lower.1.max(upper.1) + slack)
            };
            let ivs = region.scan(v, x0, x1);
            if left {
                ivs.into_iter().rfind(|iv| iv.1 >= common.0).map(|iv| iv.0)
            } else {
                ivs.into_iter().find(|iv| iv.0 <= common.1).map(|iv| iv.1)
            }
        };
        let mut found: Option<Step> = None;
        for left in [true, false] {
            let (x0, x1) = if left {
                (lower.0, upper.0)
            } else {
                (lower.1, upper.1)
            };
            if (x1 - x0).abs() <= self.spacing {
                continue;
            }
            // Where does the end go from near x0 to near x1?
            let near_upper =
                |v: f64| end_at(v, left).is_none_or(|x| (x - x1).abs() < (x - x0).abs());
            let v = bisect(v0, v1, &near_upper);
            let (below, above) = (end_at(v - EXACT_V, left), end_at(v, left));
            if let (Some(b), Some(a)) = (below, above) {
                if (a - b).abs() > self.spacing {
                    // The lower interval reaches farther out at this end: a
                    // wall above its overhang, the lower cell owns the line.
                    let lower_wider = if left { b < a } else { b > a };
                    let f = found.get_or_insert(Step {
                        v,
                        lower_owns: false,
                        upper_owns: false,
                    });
                    f.v = f.v.min(v);
                    if lower_wider {
                        f.lower_owns = true;
                    } else {
                        f.upper_owns = true;
                    }
                }
            }
        }
        found
    }
}

/// Chains the scan's intervals into cells: an interval continues the cell
/// of the one below when each is the other's only neighbour and no step
/// lies between them; any other interval starts a cell.
fn chain_cells(scan: &Scan, levels: &Levels<'_, '_>) -> Cells {
    let (ivs, up, down) = (&scan.ivs, &scan.up, &scan.down);
    let mut cell_of: Vec<Vec<usize>> = ivs.iter().map(|l| vec![usize::MAX; l.len()]).collect();
    let mut steps: HashMap<(usize, usize), Step> = HashMap::new();
    let mut chains: Vec<Vec<(usize, usize)>> = Vec::new();
    for j in 0..ivs.len() {
        for k in 0..ivs[j].len() {
            let d = &down[j][k];
            let mut cont = d.len() == 1 && up[j - 1][d[0]].len() == 1;
            if cont {
                let (v0, v1) = (scan.vs[j - 1], scan.vs[j]);
                if let Some(st) = levels.step(v0, v1, ivs[j - 1][d[0]], ivs[j][k]) {
                    steps.insert((j, k), st);
                    cont = false;
                }
            }
            let c = if cont {
                cell_of[j - 1][d[0]]
            } else {
                chains.push(Vec::new());
                chains.len() - 1
            };
            cell_of[j][k] = c;
            chains[c].push((j, k));
        }
    }
    Cells {
        cell_of,
        steps,
        chains,
    }
}

/// The bottom of cell `c`: the region's edge below its first interval
/// (located by bisection, snapped onto a wall), a merge it owns (where the
/// last gap between the intervals below closes), a step, or the top of the
/// cell below it.
fn cell_bottom(scan: &Scan, cells: &Cells, levels: &Levels<'_, '_>, c: usize) -> Edge {
    let (region, slack) = (levels.region, levels.slack);
    let (ivs, vs) = (&scan.ivs, &scan.vs);
    let chain = &cells.chains[c];
    let (j0, k0) = chain[0];
    let (a0, b0) = ivs[j0][k0];
    let below = vs[j0] - levels.fine;
    let d = &scan.down[j0][k0];
    let child = || Edge {
        end: End::Child(cells.cell_of[j0 - 1][d[0]]),
        v: 0.0,
        on_wall: false,
    };
    if d.is_empty() {
        let v = bisect(below, vs[j0], &|v| region.probe(v, a0 - slack, b0 + slack));
        let v = (v + EXACT_V).min(vs[j0]);
        let mid = region.scan(v, a0 - slack, b0 + slack);
        let m = mid
            .iter()
            .find(|iv| overlap(**iv, (a0, b0)))
            .map_or((a0 + b0) / 2.0, |iv| (iv.0 + iv.1) / 2.0);
        let wall = region.wall_bound(region.frame.world(m, v));
        Edge {
            end: End::Closed,
            v: if wall { levels.snap(v, m, -1.0) } else { v },
            on_wall: wall,
        }
    } else if d.len() >= 2 {
        // A merge: each gap between the merging intervals closes at some
        // level; the merge is where the last one does.
        let below_ivs: Vec<(f64, f64)> = d.iter().map(|&k| ivs[j0 - 1][k]).collect();
        let (v, mid) = levels.gaps_close(&below_ivs, below, vs[j0], false);
        let wall = mid.is_none_or(|m| region.wall_bound(region.frame.world(m, v - 2.0 * EXACT_V)));
        let v = (v + EXACT_V).min(vs[j0]);
        let v = match mid {
            Some(m) if wall => levels.snap(v, m, -1.0),
            _ => v,
        };
        Edge {
            end: End::Owner,
            v,
            on_wall: wall,
        }
    } else if let Some(st) = cells.steps.get(&(j0, k0)) {
        if st.upper_owns {
            Edge {
                end: End::Owner,
                v: (st.v + EXACT_V).min(vs[j0]),
                on_wall: true,
            }
        } else {
            child()
        }
    } else {
        child()
    }
}

/// The top of cell `c`: the region's edge above its last interval (located
/// by bisection, snapped onto a wall), a split it owns (where the first gap
/// between the intervals above opens), a step, or the bottom of the cell
/// above it.
fn cell_top(scan: &Scan, cells: &Cells, levels: &Levels<'_, '_>, c: usize) -> Edge {
    let (region, slack) = (levels.region, levels.slack);
    let (ivs, vs) = (&scan.ivs, &scan.vs);
    let chain = &cells.chains[c];
    let (j1, k1) = chain[chain.len() - 1];
    let (a1, b1) = ivs[j1][k1];
    let above = vs[j1] + levels.fine;
    let u = &scan.up[j1][k1];
    let child = || Edge {
        end: End::Child(cells.cell_of[j1 + 1][u[0]]),
        v: 0.0,
        on_wall: false,
    };
    if u.is_empty() {
        let v = bisect(-above, -vs[j1], &|w| {
            region.probe(-w, a1 - slack, b1 + slack)
        });
        let v = (-v - EXACT_V).max(vs[j1]);
        let mid = region.scan(v, a1 - slack, b1 + slack);
        let m = mid
            .iter()
            .find(|iv| overlap(**iv, (a1, b1)))
            .map_or((a1 + b1) / 2.0, |iv| (iv.0 + iv.1) / 2.0);
        let wall = region.wall_bound(region.frame.world(m, v));
        Edge {
            end: End::Closed,
            v: if wall { levels.snap(v, m, 1.0) } else { v },
            on_wall: wall,
        }
    } else if u.len() >= 2 {
        // A split: each gap between the intervals above opens at some
        // level; the split is where the first one does.
        let above_ivs: Vec<(f64, f64)> = u.iter().map(|&k| ivs[j1 + 1][k]).collect();
        let (v, mid) = levels.gaps_close(&above_ivs, vs[j1], above, true);
        let wall = mid.is_none_or(|m| region.wall_bound(region.frame.world(m, v + 2.0 * EXACT_V)));
        let v = (v - EXACT_V).max(vs[j1]);
        let v = match mid {
            Some(m) if wall => levels.snap(v, m, 1.0),
            _ => v,
        };
        Edge {
            end: End::Owner,
            v,
            on_wall: wall,
        }
    } else if let Some(st) = cells.steps.get(&(j1 + 1, u[0])) {
        if st.lower_owns {
            Edge {
                end: End::Owner,
                v: (st.v - 2.0 * EXACT_V).max(vs[j1]),
                on_wall: true,
            }
        } else {
            child()
        }
    } else {
        child()
    }
}

/// Lays every cell's lines, bottom cells first. A child's range starts
/// where its owner's line is. Lines follow one phase, from the lowest
/// bottom, except that a wall gets a line on it and a cell between two
/// walls spreads its lines evenly.
fn lay_lines(
    scan: &Scan,
    cells: &Cells,
    bottom: &[Edge],
    top: &[Edge],
    levels: &Levels<'_, '_>,
) -> Vec<Block> {
    let ncells = cells.chains.len();
    let spacing = levels.spacing;
    let bottom_level = |c: usize| match bottom[c].end {
        End::Child(o) => top[o].v,
        _ => bottom[c].v,
    };
    let top_level = |c: usize| match top[c].end {
        End::Child(o) => bottom[o].v,
        _ => top[c].v,
    };
    // The cells below each cell's bottom (its children when it owns a merge).
    let mut below_of: Vec<Vec<usize>> = vec![Vec::new(); ncells];
    for (c, t) in top.iter().enumerate() {
        if let End::Child(o) = t.end {
            below_of[o].push(c);
        }
    }
    // Each cell's last line (or where it would be), for the cells above;
    // chains are numbered bottom first, so those below come first.
    let mut last_line = vec![f64::NEG_INFINITY; ncells];
    let mut blocks = Vec::with_capacity(ncells);
    // Cells on one phase share their line levels: each level is scanned once.
    let mut scanned: HashMap<u64, Vec<(f64, f64)>> = HashMap::new();
    for (c, chain) in cells.chains.iter().enumerate() {
        let (lo, hi) = (bottom_level(c), top_level(c));
        let (own_lo, own_hi) = (bottom[c].on_wall, top[c].on_wall);
        // The first line: on a wall; else one swath above the last line
        // below (the lowest of several, at a merge), or above a lap.
        let first = if own_lo {
            lo
        } else {
            let from_below = match bottom[c].end {
                End::Child(o) => last_line[o],
                _ => below_of[c]
                    .iter()
                    .map(|&b| last_line[b])
                    .fold(f64::INFINITY, f64::min),
            };
            if from_below.is_finite() {
                (from_below + spacing).max(lo)
            } else {
                lo + spacing
            }
        };
        let line_levels = cell_levels(first, hi, own_lo, own_hi, spacing);
        last_line[c] = line_levels.last().copied().unwrap_or(first - spacing);
        let lines = cell_lines(
            levels.region,
            scan,
            chain,
            line_levels,
            levels.fine,
            &mut scanned,
        );
        if !lines.is_empty() {
            blocks.push(Block { lines });
        }
    }
    blocks
}

/// The levels of a cell's lines from `first` up to its top at `hi`: with
/// a wall at the top (`own_hi`) spread evenly, at most `spacing` apart,
/// from `first` to the wall; else `spacing` apart below `hi` (at least the
/// one line at `first` when it lies on a wall at the bottom, `own_lo`).
fn cell_levels(first: f64, hi: f64, own_lo: bool, own_hi: bool, spacing: f64) -> Vec<f64> {
    let tiny = 1e-6;
    let mut levels = Vec::new();
    if own_hi {
        // Spread evenly from the first line to the wall at the top.
        if hi - first <= tiny {
            levels.push(hi);
        } else {
            let n = ((hi - first) / spacing - 1e-9).ceil().max(1.0) as usize;
            let step = (hi - first) / n as f64;
            levels.extend((0..=n).map(|i| first + i as f64 * step));
        }
    } else {
        let mut v = first;
        while v < hi - tiny || (v <= hi + tiny && own_lo && levels.is_empty()) {
            levels.push(v);
            v += spacing;
        }
    }
    levels
}

/// The lines of the cell with intervals `chain` at `levels`: each level's
/// full scan (kept in `scanned`, shared by the cells on one phase), the
/// interval overlapping the cell's own interval nearest that level the
/// most, and whether each end lies on a wall.
fn cell_lines(
    region: &Region<'_>,
    scan: &Scan,
    chain: &[(usize, usize)],
    levels: Vec<f64>,
    fine: f64,
    scanned: &mut HashMap<u64, Vec<(f64, f64)>>,
) -> Vec<Line> {
    let (jfirst, jlast) = (chain[0].0, chain[chain.len() - 1].0);
    let mut lines = Vec::with_capacity(levels.len());
    for v in levels {
        let j = (((v - scan.vmin) / fine).round().max(0.0) as usize).clamp(jfirst, jlast);
        let k = chain[j - jfirst].1;
        let want = scan.ivs[j][k];
        let got = scanned
            .entry(v.to_bits())
            .or_insert_with(|| region.scan_line(v));
        let best = got
            .iter()
            .map(|&iv| (iv.1.min(want.1) - iv.0.max(want.0), iv))
            .filter(|(o, _)| *o >= 0.0)
            .max_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((_, (a, b))) = best {
            let on_wall = |u: f64| {
                let p = region.frame.world(u, v);
                let (w, l) = region.parts(p);
                w.abs() < 1e-3 && w < l && region.wall_bound(p)
            };
            lines.push(Line {
                v,
                a,
                b,
                wall_a: on_wall(a),
                wall_b: on_wall(b),
            });
        }
    }
    lines
}
