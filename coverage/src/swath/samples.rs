//! The sample grid of the `swath` planner: clearance sampled on a regular
//! grid, the part of it the mower can reach, and shortest transits on it.
//!
//! A sample is *valid* when its clearance is at least the planner's level;
//! two 8-neighbouring valid samples are joined when the straight segment
//! between them keeps that level all along (a cheap Lipschitz test, else
//! sphere tracing). Transits are shortest paths on that graph, then
//! straightened with [`segment_is_clear`].

use crate::field::{segment_is_clear, ClearanceField};
use std::sync::atomic::{AtomicU32, Ordering};

use crate::scratch::{Entry, SearchScratch};

/// A point this little below the level still has it (a line exactly on a
/// wall does).
const TOL: f64 = 1e-9;

/// The 8 neighbour offsets.
const NEIGHBOURS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];

/// Clearance sampled on a grid, and what of it is reachable.
pub(crate) struct Samples {
    /// World position of sample (0, 0).
    pub origin: (f64, f64),
    /// Spacing, metres.
    pub h: f64,
    pub nx: usize,
    pub ny: usize,
    /// Clearance at each sample, row by row.
    pub f: Vec<f32>,
    /// The clearance a mower centre needs.
    pub level: f64,
    /// The clearance transits keep where they can (at least `level`).
    pub safe: f64,
    /// Samples reachable from the start (empty until [`Samples::flood`]).
    pub reach: Vec<bool>,
    /// Which of the 8 edges of each sample keep the level (bits 0 to 7)
    /// and the safe clearance (bits 8 to 15), once known (bits 16, 17).
    /// Atomic so that the angles can be planned on several threads at once;
    /// bits are only ever added, each the same whoever works it out.
    edges: Vec<AtomicU32>,
}

/// Whether a transit may run straight from `a` to `b`: keeping `level`
/// all along and `safe` away from its ends (which may lie on a wall at
/// `level`).
pub(crate) fn open_segment(
    field: &dyn ClearanceField,
    a: (f64, f64),
    b: (f64, f64),
    level: f64,
    safe: f64,
) -> bool {
    if !segment_is_clear(field, a, b, level) {
        return false;
    }
    let len = crate::geom::norm(b.0 - a.0, b.1 - a.1);
    let end = END_M.min(len / 3.0);
    if safe <= level || len <= 2.0 * end {
        return true;
    }
    let at = |t: f64| (a.0 + (b.0 - a.0) * t / len, a.1 + (b.1 - a.1) * t / len);
    segment_is_clear(field, at(end), at(len - end), safe)
}

/// How much the searches towards a goal inflate the octile distance: paths
/// at most this much longer than the shortest, found much faster.
const HEURISTIC_WEIGHT: f64 = 1.5;

/// A search at the safe clearance settles at most this many samples per
/// sample of straight distance before it gives up.
const SAFE_BUDGET: f64 = 40.0;

/// Near its ends a transit need only keep the level, metres.
const END_M: f64 = 0.3;

/// From this many samples on, [`Samples::new`] samples on several threads.
const PARALLEL_SAMPLES: usize = 100_000;

/// Scratch memory of the searches on the samples, reused between calls
/// (parents as `u32`: a 300 m x 200 m lawn has millions of samples).
pub(crate) type Scratch = SearchScratch<u32>;

impl Samples {
    /// Samples `field` on `nx` x `ny` points `h` apart from `origin`.
    pub fn new(
        field: &dyn ClearanceField,
        origin: (f64, f64),
        h: f64,
        nx: usize,
        ny: usize,
        level: f64,
        safe: f64,
    ) -> Self {
        let mut f = vec![0.0f32; nx * ny];
        let fill = |rows: &mut [f32], j0: usize| {
            for (k, v) in rows.iter_mut().enumerate() {
                let (i, j) = (k % nx, j0 + k / nx);
                *v = field.clearance((origin.0 + i as f64 * h, origin.1 + j as f64 * h)) as f32;
            }
        };
        // Large grids are sampled by several threads, each a band of rows.
        let threads = super::worker_threads();
        if threads > 1 && nx * ny >= PARALLEL_SAMPLES && nx > 0 {
            let rows = ny.div_ceil(threads);
            std::thread::scope(|s| {
                for (t, band) in f.chunks_mut(rows * nx).enumerate() {
                    let fill = &fill;
                    s.spawn(move || fill(band, t * rows));
                }
            });
        } else {
            fill(&mut f, 0);
        }
        Self {
            origin,
            h,
            nx,
            ny,
            f,
            level,
            safe: safe.max(level),
            reach: Vec::new(),
            edges: (0..nx * ny).map(|_| AtomicU32::new(0)).collect(),
        }
    }

    /// Every `stride`-th sample in both directions: a coarser grid for quick
    /// estimates of driving distances.
    pub fn coarse(&self, stride: usize) -> Samples {
        let stride = stride.max(1);
        let nx = self.nx.div_ceil(stride);
        let ny = self.ny.div_ceil(stride);
        let mut f = Vec::with_capacity(nx * ny);
        let mut reach = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let k = (j * stride) * self.nx + i * stride;
                f.push(self.f[k]);
                reach.push(self.reach.get(k).copied().unwrap_or(false));
            }
        }
        Samples {
            origin: self.origin,
            h: self.h * stride as f64,
            nx,
            ny,
            f,
            level: self.level,
            safe: self.safe,
            reach,
            edges: (0..nx * ny).map(|_| AtomicU32::new(0)).collect(),
        }
    }

    /// World position of sample `i`.
    pub fn pos(&self, i: usize) -> (f64, f64) {
        (
            self.origin.0 + (i % self.nx) as f64 * self.h,
            self.origin.1 + (i / self.nx) as f64 * self.h,
        )
    }

    /// Whether sample `i` has the level of clearance.
    pub fn valid(&self, i: usize) -> bool {
        f64::from(self.f[i]) >= self.level
    }

    /// Whether the straight segment between samples `i` and `j` (or world
    /// points with those clearances) keeps the level.
    fn joined(
        &self,
        field: &dyn ClearanceField,
        a: (f64, f64),
        fa: f64,
        b: (f64, f64),
        fb: f64,
    ) -> bool {
        self.joined_at(field, a, fa, b, fb, self.level)
    }

    /// [`Samples::joined`] at clearance `level`.
    fn joined_at(
        &self,
        field: &dyn ClearanceField,
        a: (f64, f64),
        fa: f64,
        b: (f64, f64),
        fb: f64,
        level: f64,
    ) -> bool {
        let half = crate::geom::norm(b.0 - a.0, b.1 - a.1) / 2.0;
        if fa.min(fb) >= level + half + 1e-9 {
            return true;
        }
        fa >= level - TOL && fb >= level - TOL && segment_is_clear(field, a, b, level)
    }

    /// The 8-neighbours of `i` joined to it, with the step length.
    fn for_each_edge(&self, field: &dyn ClearanceField, i: usize, visit: impl FnMut(usize, f64)) {
        self.for_each_edge_at(field, i, self.level, visit);
    }

    /// [`Samples::for_each_edge`] at clearance `level`.
    fn for_each_edge_at(
        &self,
        field: &dyn ClearanceField,
        i: usize,
        level: f64,
        mut visit: impl FnMut(usize, f64),
    ) {
        let (x, y) = ((i % self.nx) as i64, (i / self.nx) as i64);
        // The edges of a sample are worked out once per clearance.
        let (shift, known) = if level == self.level {
            (0, 1 << 16)
        } else if level == self.safe {
            (8, 1 << 17)
        } else {
            (32, 0)
        };
        let cached = self.edges[i].load(Ordering::Relaxed);
        let mask = if shift < 32 && cached & known != 0 {
            (cached >> shift) & 0xff
        } else {
            let (pa, fa) = (self.pos(i), f64::from(self.f[i]));
            let mut mask = 0u32;
            for (k, (dx, dy)) in NEIGHBOURS.iter().enumerate() {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= self.nx as i64 || ny >= self.ny as i64 {
                    continue;
                }
                let j = ny as usize * self.nx + nx as usize;
                let fb = f64::from(self.f[j]);
                if fb >= level && self.joined_at(field, pa, fa, self.pos(j), fb, level) {
                    mask |= 1 << k;
                }
            }
            if shift < 32 {
                self.edges[i].fetch_or(known | (mask << shift), Ordering::Relaxed);
            }
            mask
        };
        for (k, (dx, dy)) in NEIGHBOURS.iter().enumerate() {
            if mask & (1 << k) == 0 {
                continue;
            }
            let j = (y + dy) as usize * self.nx + (x + dx) as usize;
            let step = if *dx != 0 && *dy != 0 {
                std::f64::consts::SQRT_2
            } else {
                1.0
            } * self.h;
            visit(j, step);
        }
    }

    /// Marks the samples reachable from sample `start`.
    pub fn flood(&mut self, field: &dyn ClearanceField, start: usize) {
        let mut reach = vec![false; self.f.len()];
        if start < self.f.len() && self.valid(start) {
            // A sample at least a diagonal deeper than the level is joined to
            // every valid neighbour: no step from it can dip below the level.
            let deep = (self.level + std::f64::consts::SQRT_2 * self.h + 1e-9) as f32;
            let (nx, ny) = (self.nx as i64, self.ny as i64);
            reach[start] = true;
            let mut stack = vec![start];
            while let Some(i) = stack.pop() {
                if self.f[i] >= deep {
                    let (x, y) = ((i % self.nx) as i64, (i / self.nx) as i64);
                    for (dx, dy) in NEIGHBOURS {
                        let (px, py) = (x + dx, y + dy);
                        if px < 0 || py < 0 || px >= nx || py >= ny {
                            continue;
                        }
                        let j = py as usize * self.nx + px as usize;
                        if !reach[j] && self.valid(j) {
                            reach[j] = true;
                            stack.push(j);
                        }
                    }
                } else {
                    self.for_each_edge(field, i, |j, _| {
                        if !reach[j] {
                            reach[j] = true;
                            stack.push(j);
                        }
                    });
                }
            }
        }
        self.reach = reach;
    }

    /// The samples of the cell of the sample lattice around `p`.
    fn around(&self, p: (f64, f64)) -> impl Iterator<Item = usize> + '_ {
        let gx = ((p.0 - self.origin.0) / self.h).floor();
        let gy = ((p.1 - self.origin.1) / self.h).floor();
        let (nx, ny) = (self.nx as f64, self.ny as f64);
        [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
            .into_iter()
            .filter_map(move |(dx, dy)| {
                let (x, y) = (gx + dx, gy + dy);
                (x >= 0.0 && y >= 0.0 && x < nx && y < ny)
                    .then(|| y as usize * self.nx + x as usize)
            })
    }

    /// A reachable sample joined by a clear segment to world point `p`,
    /// nearest first among the four around it; else the nearest reachable
    /// sample within `radius` that a clear segment joins.
    pub fn attach(&self, field: &dyn ClearanceField, p: (f64, f64), radius: f64) -> Option<usize> {
        if !(p.0.is_finite() && p.1.is_finite()) || self.reach.is_empty() {
            return None;
        }
        let fp = field.clearance(p);
        let mut near: Vec<(f64, usize)> = self
            .around(p)
            .filter(|&i| self.reach[i])
            .map(|i| {
                let q = self.pos(i);
                (crate::geom::norm(q.0 - p.0, q.1 - p.1), i)
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, i) in &near {
            if self.joined(field, p, fp, self.pos(i), f64::from(self.f[i])) {
                return Some(i);
            }
        }
        let k = (radius / self.h).ceil().clamp(1.0, 1e6) as i64;
        let cx = ((p.0 - self.origin.0) / self.h).round() as i64;
        let cy = ((p.1 - self.origin.1) / self.h).round() as i64;
        let mut best: Option<(f64, usize)> = None;
        for y in (cy - k).max(0)..=(cy + k).min(self.ny as i64 - 1) {
            for x in (cx - k).max(0)..=(cx + k).min(self.nx as i64 - 1) {
                let i = y as usize * self.nx + x as usize;
                if !self.reach[i] {
                    continue;
                }
                let q = self.pos(i);
                let d = crate::geom::norm(q.0 - p.0, q.1 - p.1);
                if d <= radius && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, i));
                }
            }
        }
        best.map(|(_, i)| i)
    }

    /// Whether world point `p` lies in the reachable part: a reachable
    /// sample around it is joined to it by a clear segment.
    pub fn is_reachable(&self, field: &dyn ClearanceField, p: (f64, f64)) -> bool {
        let fp = field.clearance(p);
        fp >= self.level - TOL
            && self.around(p).any(|i| {
                self.reach[i] && self.joined(field, p, fp, self.pos(i), f64::from(self.f[i]))
            })
    }

    /// Shortest path over reachable samples from `from` to the first
    /// sample for which `target` holds (Dijkstra when `to` is `None`, A*
    /// towards `to` otherwise). Every sample of the path, both ends included.
    pub fn search(
        &self,
        field: &dyn ClearanceField,
        scratch: &mut Scratch,
        from: usize,
        to: Option<(f64, f64)>,
        target: impl FnMut(usize) -> bool,
    ) -> Option<Vec<usize>> {
        self.search_at(field, scratch, from, to, self.level, target)
    }

    /// [`Samples::search`] without a goal, giving up beyond `limit` metres.
    pub fn search_within(
        &self,
        field: &dyn ClearanceField,
        scratch: &mut Scratch,
        from: usize,
        limit: f64,
        target: impl FnMut(usize) -> bool,
    ) -> Option<Vec<usize>> {
        self.search_limited(field, scratch, from, None, self.level, limit, target)
    }

    /// [`Samples::search`] over samples and steps that keep `level`.
    fn search_at(
        &self,
        field: &dyn ClearanceField,
        scratch: &mut Scratch,
        from: usize,
        to: Option<(f64, f64)>,
        level: f64,
        target: impl FnMut(usize) -> bool,
    ) -> Option<Vec<usize>> {
        self.search_limited(field, scratch, from, to, level, f64::INFINITY, target)
    }

    /// The search itself: settled samples farther than `limit` end it.
    #[allow(clippy::too_many_arguments)]
    fn search_limited(
        &self,
        field: &dyn ClearanceField,
        scratch: &mut Scratch,
        from: usize,
        to: Option<(f64, f64)>,
        level: f64,
        limit: f64,
        mut target: impl FnMut(usize) -> bool,
    ) -> Option<Vec<usize>> {
        if from >= self.f.len() || self.reach.is_empty() || !self.reach[from] {
            return None;
        }
        scratch.reset(self.f.len());
        scratch.set(from, 0.0, from);
        // The octile distance: exact on an open 8-connected grid, so the
        // search stays narrow.
        // On a grid, many staircases are equally short; an inflated
        // heuristic picks one quickly (straightening then recovers the
        // lost length).
        let h = |i: usize| {
            to.map_or(0.0, |t| {
                let p = self.pos(i);
                let (dx, dy) = ((p.0 - t.0).abs(), (p.1 - t.1).abs());
                HEURISTIC_WEIGHT * (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy))
            })
        };
        scratch.heap.push(Entry {
            f: h(from),
            g: 0.0,
            idx: from,
        });

        while let Some(Entry { g, idx, .. }) = scratch.heap.pop() {
            if g > scratch.cost(idx) {
                continue;
            }
            if g > limit {
                return None;
            }
            if target(idx) {
                return Some(scratch.path_to(idx));
            }
            let mut next = Vec::with_capacity(8);
            self.for_each_edge_at(field, idx, level, |j, step| next.push((j, step)));
            for (j, step) in next {
                if !self.reach[j] {
                    continue;
                }
                let ng = g + step;
                if ng < scratch.cost(j) {
                    scratch.set(j, ng, idx);
                    scratch.heap.push(Entry {
                        f: ng + h(j),
                        g: ng,
                        idx: j,
                    });
                }
            }
        }
        None
    }

    /// A clear transit from world point `a` to world point `b` (both in the
    /// reachable part): straight when that is clear, else a shortest path
    /// on the samples, straightened, keeping the safe clearance wherever it
    /// can. Both ends included.
    pub fn transit(
        &self,
        field: &dyn ClearanceField,
        scratch: &mut Scratch,
        a: (f64, f64),
        b: (f64, f64),
    ) -> Option<Vec<(f64, f64)>> {
        if open_segment(field, a, b, self.level, self.safe) {
            return Some(vec![a, b]);
        }
        let radius = 4.0 * self.h;
        let sa = self.attach(field, a, radius)?;
        let sb = self.attach(field, b, radius)?;
        // Keeping the safe clearance when a way does, else the level.
        let goal = Some(self.pos(sb));
        // The safe graph may be cut where the lawn narrows: a search there
        // gives up after a while, and the level's search takes over.
        let cells = if f64::from(self.f[sa]) >= self.safe && f64::from(self.f[sb]) >= self.safe {
            let d = crate::geom::norm(
                self.pos(sa).0 - self.pos(sb).0,
                self.pos(sa).1 - self.pos(sb).1,
            );
            let budget = (SAFE_BUDGET * (d / self.h + 10.0)) as usize;
            let mut settled = 0usize;
            self.search_at(field, scratch, sa, goal, self.safe, |i| {
                settled += 1;
                i == sb || settled > budget
            })
            .filter(|c| c.last() == Some(&sb))
        } else {
            None
        };
        let cells = match cells {
            Some(c) => c,
            None => self.search(field, scratch, sa, goal, |i| i == sb)?,
        };
        let mut pts = Vec::with_capacity(cells.len() + 2);
        pts.push(a);
        pts.extend(cells.iter().map(|&i| self.pos(i)));
        pts.push(b);
        Some(straighten(field, &pts, self.safe, self.level))
    }
}

/// Drops points that repeat, or lie on the segment between their
/// neighbours, then greedily skips every point that a straight segment
/// from the last kept point reaches past keeping `safe` clearance. The
/// input's own segments must keep `level`; they are kept where no
/// shortcut keeps `safe`.
pub(crate) fn straighten(
    field: &dyn ClearanceField,
    points: &[(f64, f64)],
    safe: f64,
    level: f64,
) -> Vec<(f64, f64)> {
    let _ = level;
    let pts = crate::astar::remove_collinear(points);
    let n = pts.len();
    if n <= 2 {
        return pts;
    }
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i + 1 < n {
        let mut j = i + 1;
        while j + 1 < n && segment_is_clear(field, pts[i], pts[j + 1], safe) {
            j += 1;
        }
        out.push(pts[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::RasterField;
    use tankerino_map::{Cell, GridMap};

    /// A 4 m x 2 m lawn with a wall from the bottom to 1.5 m at x = 2 m.
    fn walled() -> (GridMap, RasterField) {
        let mut m = GridMap::new(40, 20, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..15 {
            m.set(20, y, Cell::Occupied);
        }
        let f = RasterField::new(&m, 0.5);
        (m, f)
    }

    fn samples(m: &GridMap, f: &RasterField, level: f64) -> Samples {
        Samples::new(f, (0.05, 0.05), 0.1, m.width(), m.height(), level, level)
    }

    #[test]
    fn flood_and_transit_go_round_the_wall() {
        let (m, f) = walled();
        let mut s = samples(&m, &f, 0.13);
        let start = s.attach(&f, (0.5, 0.5), 1.0);
        assert!(start.is_none(), "nothing is reachable before the flood");
        s.reach = vec![true; s.f.len()];
        let start = s.attach(&f, (0.5, 0.5), 1.0).unwrap();
        s.flood(&f, start);
        assert!(s.is_reachable(&f, (3.5, 0.5)));
        assert!(!s.is_reachable(&f, (2.05, 0.5)));
        let mut scratch = Scratch::default();
        let path = s.transit(&f, &mut scratch, (0.5, 0.5), (3.5, 0.5)).unwrap();
        for w in path.windows(2) {
            assert!(segment_is_clear(&f, w[0], w[1], 0.13), "{w:?}");
        }
        assert!(path.len() <= 5, "{path:?}");
        assert!(path.iter().any(|p| p.1 > 1.6));
    }

    #[test]
    fn a_closed_wall_splits_the_lawn() {
        let mut m = GridMap::new(40, 20, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..20 {
            m.set(20, y, Cell::Occupied);
        }
        let f = RasterField::new(&m, 0.5);
        let mut s = samples(&m, &f, 0.13);
        s.reach = vec![true; s.f.len()];
        let start = s.attach(&f, (0.5, 0.5), 1.0).unwrap();
        s.flood(&f, start);
        assert!(!s.is_reachable(&f, (3.5, 0.5)));
        let mut scratch = Scratch::default();
        assert!(s
            .transit(&f, &mut scratch, (0.5, 0.5), (3.5, 0.5))
            .is_none());
    }
}
