//! The order in which cells and laps are driven, and the path that joins
//! them.
//!
//! Each cell is driven as a zigzag, entered at one of its four corners.
//! From where the mower is, the next cell is the one whose entry is nearest
//! by driving distance (found lazily: the straight distance is a lower
//! bound, so shortest paths are computed only for entries that could
//! still be nearest). Laps are closed loops; each is spliced into the path
//! where the path passes nearest to it, and driven the way that turns
//! least on the way in.

use crate::field::{segment_is_clear, ClearanceField, SegmentIndex};

use super::cells::{Block, Frame};
use super::samples::{Samples, Scratch};

/// What the tour needs to know about the lawn.
pub(crate) struct Ground<'a> {
    pub field: &'a dyn ClearanceField,
    pub samples: &'a Samples,
    pub level: f64,
    /// Half the cut width.
    pub r: f64,
}

impl Ground<'_> {
    /// Whether a line or connector may run from `a` to `b`.
    fn clear(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        segment_is_clear(self.field, a, b, self.level)
    }

    /// Whether a line or connector may run straight from `a` to `b`: at
    /// the safe clearance when both ends keep it (near a lapped curve),
    /// else at the level (along a wall).
    fn connects(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let safe = self.samples.safe;
        if self.field.clearance(a) >= safe && self.field.clearance(b) >= safe {
            self.open(a, b)
        } else {
            self.clear(a, b)
        }
    }

    /// Whether a transit may run straight from `a` to `b`, keeping the
    /// safe clearance.
    fn open(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        super::samples::open_segment(self.field, a, b, self.level, self.samples.safe)
    }
}

/// Appends `pts` to `path`, skipping a first point equal to the last one.
fn extend(path: &mut Vec<(f64, f64)>, pts: &[(f64, f64)]) {
    for &p in pts {
        if path
            .last()
            .is_none_or(|&q| crate::geom::norm(q.0 - p.0, q.1 - p.1) > 1e-9)
        {
            path.push(p);
        }
    }
}

/// The zigzag of `block` entered from its top or bottom line, at its left
/// (`a`) or right (`b`) end.
///
/// Between two lines the zigzag turns at one end; at the other, where both
/// lines stop at a wall, the strip of the wall between their ends would stay
/// uncut (the mower's disk reaches a wall at a single point). There, after
/// the second line, a *stub* runs along the wall towards the first line's
/// end and back: far enough that no grass deeper than `WALL_STRIP` of the
/// cut is left.
///
/// Each point comes with whether it ends a line or a stub (segments the
/// scans of the region found clear), rather than a turn (to be checked).
fn zigzag(
    ground: &Ground<'_>,
    block: &Block,
    frame: Frame,
    from_top: bool,
    at_left: bool,
) -> Vec<((f64, f64), bool)> {
    let mut out = Vec::with_capacity(block.lines.len() * 3);
    let mut left = at_left;
    let lines: Vec<_> = if from_top {
        block.lines.iter().rev().collect()
    } else {
        block.lines.iter().collect()
    };
    let r = ground.r;
    let depth = WALL_STRIP * 2.0 * r;
    // Along a wall, a disk on the wall's clearance line cuts grass `depth`
    // deep within this of its centre.
    let reach = (r * r - (r - depth) * (r - depth)).max(0.0).sqrt();
    for (k, l) in lines.iter().enumerate() {
        let (s, e) = if left { (l.a, l.b) } else { (l.b, l.a) };
        out.push((frame.world(s, l.v), false));
        let end = frame.world(e, l.v);
        out.push((end, true));
        // The previous line started at the end this line finishes at.
        if k > 0 {
            let prev = lines[k - 1];
            let (prev_start, prev_wall) = if left {
                (prev.b, prev.wall_b)
            } else {
                (prev.a, prev.wall_a)
            };
            let end_wall = if left { l.wall_b } else { l.wall_a };
            if prev_wall && end_wall && (prev_start - e).abs() <= r {
                let other = frame.world(prev_start, prev.v);
                let gap = crate::geom::norm(other.0 - end.0, other.1 - end.1);
                // The turn that follows (to the next line's start) and the
                // stub must stay one turn: together within TURN_GAP_M.
                let turn = match lines.get(k + 1) {
                    Some(n) => {
                        let ns = frame.world(if left { n.b } else { n.a }, n.v);
                        crate::geom::norm(ns.0 - end.0, ns.1 - end.1)
                    }
                    None => 0.0,
                };
                let t = (gap - 2.0 * reach).min(TURN_GAP_M - 0.02 - turn);
                if t > 1e-3 && gap > 0.0 {
                    let tip = (
                        end.0 + (other.0 - end.0) * t / gap,
                        end.1 + (other.1 - end.1) * t / gap,
                    );
                    if ground.clear(end, tip) {
                        out.push((tip, true));
                        out.push((end, true));
                    }
                }
            }
        }
        left = !left;
    }
    out
}

/// Grass along a wall left uncut by the zigzag is at most this fraction of
/// the cut width deep (see [`zigzag`]).
pub(crate) const WALL_STRIP: f64 = 0.05;

/// Heading changes closer than this along the path are one turn (as the
/// metrics count them), metres.
const TURN_GAP_M: f64 = 0.3;

/// The driven length of a polyline.
fn length(p: &[(f64, f64)]) -> f64 {
    p.windows(2)
        .map(|w| crate::geom::norm(w[1].0 - w[0].0, w[1].1 - w[0].1))
        .sum()
}

/// Joins `to` onto `path` by a clear transit from its last point, or
/// returns false when no transit exists.
fn join(
    ground: &Ground<'_>,
    scratch: &mut Scratch,
    path: &mut Vec<(f64, f64)>,
    to: (f64, f64),
) -> bool {
    let Some(&from) = path.last() else {
        path.push(to);
        return true;
    };
    if ground.open(from, to) {
        extend(path, &[to]);
        return true;
    }
    match ground.samples.transit(ground.field, scratch, from, to) {
        Some(t) => {
            extend(path, &t);
            true
        }
        None => false,
    }
}

/// A block driven one way: entered at one corner, left at another.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Visit {
    block: usize,
    /// 0..4: (from the top?, at the left end?) as bits 1 and 0 inverted:
    /// see [`Tour::entry`].
    way: u8,
}

/// Corners of a block: 0 bottom-left, 1 bottom-right, 2 top-left, 3
/// top-right (the first and last lines' ends).
fn corner(frame: Frame, b: &Block, c: u8) -> (f64, f64) {
    let l = if c >= 2 {
        b.lines[b.lines.len() - 1]
    } else {
        b.lines[0]
    };
    frame.world(if c.is_multiple_of(2) { l.a } else { l.b }, l.v)
}

/// The tour of the blocks: their order and ways, and the driving distances
/// between corners it has needed so far.
struct Tour<'a, 'g> {
    ground: &'a Ground<'g>,
    /// A coarser sample grid, for estimating driving distances, and the
    /// scratch memory of its searches.
    coarse: Samples,
    coarse_scratch: Scratch,
    frame: Frame,
    blocks: &'a [Block],
    start: (f64, f64),
    cache: std::collections::HashMap<(u32, u32), f64>,
}

/// The greedy tour searches for the nearest entry by driving distance when
/// the nearest by straight distance lies within this, metres; beyond, it
/// compares a few aimed searches.
const SEARCH_NEAR_M: f64 = 20.0;

/// Straight entries the greedy tour tries before it searches, at most.
const GREEDY_TRIES: usize = 12;

/// Spacing of the coarse grid the tour estimates distances on, metres.
const COARSE_M: f64 = 0.2;

/// The point id of the start in [`Tour::dist`].
const START: u32 = u32::MAX;

impl Tour<'_, '_> {
    /// Way `w`: bit 1 set enters at the top line, bit 0 set at the right
    /// end. The corner entered, and the corner left.
    fn ends(&self, v: Visit) -> (u32, u32) {
        let b = &self.blocks[v.block];
        let from_top = v.way & 2 != 0;
        let at_left = v.way & 1 == 0;
        let entry = if from_top { 2 } else { 0 } + u8::from(!at_left);
        let even = b.lines.len().is_multiple_of(2);
        let exit_right = at_left ^ even;
        let exit = if from_top { 0 } else { 2 } + u8::from(exit_right);
        let id = |c: u8| (v.block * 4) as u32 + u32::from(c);
        (id(entry), id(exit))
    }

    fn point(&self, id: u32) -> (f64, f64) {
        if id == START {
            self.start
        } else {
            corner(self.frame, &self.blocks[id as usize / 4], (id % 4) as u8)
        }
    }

    /// The way that drives `v`'s block backwards (entering where `v` leaves).
    fn reversed(&self, v: Visit) -> Visit {
        let (entry, exit) = self.ends(v);
        (0..4u8)
            .map(|way| Visit {
                block: v.block,
                way,
            })
            .find(|&w| self.ends(w) == (exit, entry))
            .unwrap_or(v)
    }

    /// Straight-line distance between two points (a lower bound).
    fn crow(&self, a: u32, b: u32) -> f64 {
        let (p, q) = (self.point(a), self.point(b));
        crate::geom::norm(p.0 - q.0, p.1 - q.1)
    }

    /// Driving distance between two points (cached); infinite when none.
    fn dist(&mut self, scratch: &mut Scratch, a: u32, b: u32) -> f64 {
        let key = (a.min(b), a.max(b));
        if let Some(&d) = self.cache.get(&key) {
            return d;
        }
        let (p, q) = (self.point(a), self.point(b));
        let d = if self.ground.open(p, q) {
            crate::geom::norm(p.0 - q.0, p.1 - q.1)
        } else {
            let field = self.ground.field;
            match self
                .coarse
                .transit(field, &mut self.coarse_scratch, p, q)
                .or_else(|| self.ground.samples.transit(field, scratch, p, q))
            {
                Some(t) => length(&t),
                None => f64::INFINITY,
            }
        };
        self.cache.insert(key, d);
        d
    }

    /// The point before visit `k` (the start, or the previous exit).
    fn before(&self, seq: &[Visit], k: usize) -> u32 {
        if k == 0 {
            START
        } else {
            self.ends(seq[k - 1]).1
        }
    }

    /// Greedy construction: next the block whose entry is nearest by
    /// driving distance (straight distances bound it from below, so only
    /// the candidates that could win are driven).
    fn greedy(&mut self, scratch: &mut Scratch) -> Vec<Visit> {
        let mut left: Vec<usize> = (0..self.blocks.len()).collect();
        let mut seq = Vec::with_capacity(left.len());
        let mut here = START;
        // Where each corner sits on the coarse grid, for the searches that
        // find the nearest entry when straight distances do not.
        let field = self.ground.field;
        let radius = 4.0 * self.coarse.h;
        let on_coarse: Vec<Option<usize>> = (0..self.blocks.len() * 4)
            .map(|id| self.coarse.attach(field, self.point(id as u32), radius))
            .collect();
        while !left.is_empty() {
            let mut cands: Vec<(f64, usize, Visit)> = Vec::with_capacity(left.len() * 4);
            for (slot, &b) in left.iter().enumerate() {
                for way in 0..4u8 {
                    let v = Visit { block: b, way };
                    cands.push((self.crow(here, self.ends(v).0), slot, v));
                }
            }
            cands.sort_by(|x, y| x.0.total_cmp(&y.0));
            // The nearest entries first, straight when the way is open; the
            // straight distance bounds the driving distance below.
            let mut best: Option<(f64, usize, Visit)> = None;
            for &(lb, slot, v) in cands.iter().take(GREEDY_TRIES) {
                if best.is_some_and(|b| lb >= b.0) {
                    break;
                }
                let (p, q) = (self.point(here), self.point(self.ends(v).0));
                if self.ground.open(p, q) && best.is_none_or(|b| lb < b.0) {
                    best = Some((lb, slot, v));
                }
            }
            let nearest = cands.first().map_or(f64::INFINITY, |c| c.0);
            if best.is_none_or(|b| nearest < b.0 - 1e-9) && nearest > SEARCH_NEAR_M {
                // Far from everything left: the driving distances of the few
                // nearest entries, each by a search aimed at it.
                for &(lb, slot, v) in cands.iter().take(4) {
                    if best.is_some_and(|b| lb >= b.0) {
                        break;
                    }
                    let d = self.dist(scratch, here, self.ends(v).0);
                    if d.is_finite() && best.is_none_or(|b| d < b.0) {
                        best = Some((d, slot, v));
                    }
                }
            } else if best.is_none_or(|b| nearest < b.0 - 1e-9) {
                // Some nearer entry is behind something: one search over the
                // coarse grid finds the nearest entry by driving distance.
                let from = self.coarse.attach(field, self.point(here), radius);
                let mut targets: std::collections::HashMap<usize, (usize, Visit)> =
                    std::collections::HashMap::new();
                for &(_, slot, v) in &cands {
                    if let Some(s) = on_coarse[self.ends(v).0 as usize] {
                        targets.entry(s).or_insert((slot, v));
                    }
                }
                // Nothing farther than the open entry can beat it.
                let limit = best.map_or(f64::INFINITY, |b| b.0);
                if let Some(path) = from.and_then(|f| {
                    self.coarse
                        .search_within(field, &mut self.coarse_scratch, f, limit, |i| {
                            targets.contains_key(&i)
                        })
                }) {
                    let end = path[path.len() - 1];
                    let d = (path.len() as f64 - 1.0) * self.coarse.h;
                    if let Some(&(slot, v)) = targets.get(&end) {
                        if best.is_none_or(|b| d < b.0) {
                            best = Some((d, slot, v));
                        }
                    }
                }
            }
            let Some((_, slot, v)) = best else { break };
            left.swap_remove(slot);
            seq.push(v);
            here = self.ends(v).1;
        }
        seq
    }

    /// The best ways for the blocks in this order (dynamic programming over
    /// the four ways of each).
    fn best_ways(&mut self, scratch: &mut Scratch, seq: &mut [Visit]) {
        if seq.is_empty() {
            return;
        }
        let n = seq.len();
        let mut cost = vec![[f64::INFINITY; 4]; n];
        let mut from = vec![[0u8; 4]; n];
        for w in 0..4u8 {
            let v = Visit {
                block: seq[0].block,
                way: w,
            };
            cost[0][w as usize] = self.dist(scratch, START, self.ends(v).0);
        }
        for k in 1..n {
            for w in 0..4u8 {
                let entry = self
                    .ends(Visit {
                        block: seq[k].block,
                        way: w,
                    })
                    .0;
                for pw in 0..4u8 {
                    let exit = self
                        .ends(Visit {
                            block: seq[k - 1].block,
                            way: pw,
                        })
                        .1;
                    let c = cost[k - 1][pw as usize];
                    if !c.is_finite() {
                        continue;
                    }
                    // Prune with the straight distance before driving it.
                    if c + self.crow(exit, entry) >= cost[k][w as usize] {
                        continue;
                    }
                    let total = c + self.dist(scratch, exit, entry);
                    if total < cost[k][w as usize] {
                        cost[k][w as usize] = total;
                        from[k][w as usize] = pw;
                    }
                }
            }
        }
        let mut w = (0..4u8)
            .min_by(|&a, &b| cost[n - 1][a as usize].total_cmp(&cost[n - 1][b as usize]))
            .unwrap_or(0);
        if !cost[n - 1][w as usize].is_finite() {
            return;
        }
        for k in (0..n).rev() {
            seq[k].way = w;
            w = from[k][w as usize];
        }
    }

    /// Local search: 2-opt (reverse a run of visits) and moving one visit
    /// elsewhere, while either shortens the tour, at most `rounds` times.
    fn improve(&mut self, scratch: &mut Scratch, seq: &mut Vec<Visit>, rounds: usize) {
        let eps = 1e-6;
        for _ in 0..rounds {
            let mut better = false;
            let n = seq.len();
            // 2-opt.
            for i in 0..n {
                for j in i + 1..n {
                    let a = self.before(seq, i);
                    let (ei, _) = self.ends(seq[i]);
                    let (_, xj) = self.ends(seq[j]);
                    let next = (j + 1 < n).then(|| self.ends(seq[j + 1]).0);
                    let old_lb =
                        self.dist(scratch, a, ei) + next.map_or(0.0, |e| self.dist(scratch, xj, e));
                    let new_lb = self.crow(a, xj) + next.map_or(0.0, |e| self.crow(ei, e));
                    if new_lb >= old_lb - eps {
                        continue;
                    }
                    let new =
                        self.dist(scratch, a, xj) + next.map_or(0.0, |e| self.dist(scratch, ei, e));
                    if new < old_lb - eps {
                        seq[i..=j].reverse();
                        for v in &mut seq[i..=j] {
                            *v = self.reversed(*v);
                        }
                        better = true;
                    }
                }
            }
            // Move one visit.
            let mut i = 0;
            while i < seq.len() {
                let n = seq.len();
                let v = seq[i];
                let a = self.before(seq, i);
                let (e, x) = self.ends(v);
                let next = (i + 1 < n).then(|| self.ends(seq[i + 1]).0);
                let gain = self.dist(scratch, a, e)
                    + next.map_or(0.0, |q| self.dist(scratch, x, q))
                    - next.map_or(0.0, |q| self.dist(scratch, a, q));
                let mut rest = seq.clone();
                rest.remove(i);
                let mut best: Option<(f64, usize, Visit)> = None;
                for k in 0..=rest.len() {
                    let p = self.before(&rest, k);
                    let q = (k < rest.len()).then(|| self.ends(rest[k]).0);
                    let base = q.map_or(0.0, |q| self.dist(scratch, p, q));
                    for way in 0..4u8 {
                        let w = Visit {
                            block: v.block,
                            way,
                        };
                        let (we, wx) = self.ends(w);
                        let lb = self.crow(p, we) + q.map_or(0.0, |q| self.crow(wx, q)) - base;
                        let bound = best.map_or(gain - eps, |b| b.0);
                        if lb >= bound {
                            continue;
                        }
                        let c = self.dist(scratch, p, we)
                            + q.map_or(0.0, |q| self.dist(scratch, wx, q))
                            - base;
                        if c < bound {
                            best = Some((c, k, w));
                        }
                    }
                }
                if let Some((_, k, w)) = best {
                    rest.insert(k, w);
                    *seq = rest;
                    better = true;
                }
                i += 1;
            }
            self.best_ways(scratch, seq);
            if !better {
                break;
            }
        }
    }
}

/// The path that drives every block from `start`: zigzags in the order and
/// ways a greedy tour and local search find, joined by the shortest
/// transits.
pub(crate) fn order_blocks(
    ground: &Ground<'_>,
    scratch: &mut Scratch,
    frame: Frame,
    blocks: &[Block],
    start: (f64, f64),
) -> Vec<(f64, f64)> {
    let stride = (COARSE_M / ground.samples.h).round().max(1.0) as usize;
    let mut tour = Tour {
        ground,
        coarse: ground.samples.coarse(stride),
        coarse_scratch: Scratch::default(),
        frame,
        blocks,
        start,
        cache: std::collections::HashMap::new(),
    };
    let mut seq = tour.greedy(scratch);
    // Ways and local search cost about the square of the blocks: huge lawns
    // keep the greedy tour.
    if seq.len() <= 100 {
        tour.best_ways(scratch, &mut seq);
        tour.improve(scratch, &mut seq, 8);
    }

    let mut path = vec![start];
    for v in seq {
        let (e, _) = tour.ends(v);
        let entry = tour.point(e);
        if !join(ground, scratch, &mut path, entry) {
            continue;
        }
        let b = &blocks[v.block];
        let z = zigzag(ground, b, frame, v.way & 2 != 0, v.way & 1 == 0);
        for (p, line) in z {
            let last = path[path.len() - 1];
            // Lines were found clear by the scans (and the final check
            // checks everything once more); turns between them are checked.
            if line || ground.connects(last, p) || !join(ground, scratch, &mut path, p) {
                extend(&mut path, &[p]);
            }
        }
    }
    path
}

/// Splices every loop of `laps` into `path` where the path passes nearest
/// to it: out along a clear link, once round the loop, and back.
pub(crate) fn insert_laps(
    ground: &Ground<'_>,
    scratch: &mut Scratch,
    path: Vec<(f64, f64)>,
    laps: &[Vec<(f64, f64)>],
) -> Vec<(f64, f64)> {
    if path.is_empty() {
        return path;
    }
    let segs: Vec<crate::field::Segment> = if path.len() >= 2 {
        path.windows(2).map(|w| (w[0], w[1])).collect()
    } else {
        vec![(path[0], path[0])]
    };
    let index = SegmentIndex::new(segs, 1.0, 0.0);
    // Each lap's detour, and the segment of the path it leaves from: all
    // found on the path as it is, then spliced in at once.
    // (segment of the path, distance along it, the detour)
    let mut detours: Vec<Detour> = Vec::new();
    for lap in laps {
        if lap.len() < 2 {
            continue;
        }
        // The nearest pair (lap vertex, point on the path) with a clear link.
        let mut pairs: Vec<(f64, usize, usize, (f64, f64))> = Vec::with_capacity(lap.len());
        for (k, &q) in lap.iter().enumerate() {
            if let Some((seg, d, at)) = index.nearest(q, f64::INFINITY) {
                pairs.push((d, k, seg, at));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, k, seg, at) in pairs.iter().take(32) {
            let q = lap[k];
            let link = if ground.open(at, q) {
                vec![at, q]
            } else if let Some(t) = ground.samples.transit(ground.field, scratch, at, q) {
                t
            } else {
                continue;
            };
            // The loop from q, either way round; take the one that turns
            // less coming off the link.
            let n = lap.len();
            let fwd: Vec<(f64, f64)> = (0..=n).map(|i| lap[(k + i) % n]).collect();
            let back: Vec<(f64, f64)> = (0..=n).map(|i| lap[(k + n - i) % n]).collect();
            let into = link[link.len() - 2];
            let turn = |l: &[(f64, f64)]| {
                let (a, b, c) = (into, l[0], l[1]);
                let h1 = (b.1 - a.1).atan2(b.0 - a.0);
                let h2 = (c.1 - b.1).atan2(c.0 - b.0);
                tankerino_model::angle::wrap(h2 - h1).abs()
            };
            let round = if turn(&fwd) <= turn(&back) { fwd } else { back };
            let mut detour = link.clone();
            extend(&mut detour, &round);
            let mut back_link = link.clone();
            back_link.reverse();
            extend(&mut detour, &back_link);
            // Where along the segment the detour leaves.
            let (a, _) = index.segments()[seg];
            let along = crate::geom::norm(at.0 - a.0, at.1 - a.1);
            detours.push((seg, along, detour));
            break;
        }
    }
    detours.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let mut out = Vec::with_capacity(path.len() + detours.iter().map(|d| d.2.len()).sum::<usize>());
    let mut next = detours.iter().peekable();
    for (i, &p) in path.iter().enumerate() {
        extend(&mut out, &[p]);
        while let Some((_, _, detour)) = next.next_if(|d| d.0 == i) {
            extend(&mut out, detour);
        }
    }
    for (_, _, detour) in next {
        extend(&mut out, detour);
    }
    out
}

/// A lap's detour from the path: the path's segment it leaves from, how far
/// along it, and the points of the detour.
type Detour = (usize, f64, Vec<(f64, f64)>);

/// Replaces every segment of `path` that is not clear by a transit (a
/// safety net: the parts are built clear).
pub(crate) fn make_clear(
    ground: &Ground<'_>,
    scratch: &mut Scratch,
    path: &[(f64, f64)],
) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(path.len());
    for &p in path {
        match out.last() {
            None => out.push(p),
            Some(&q) if ground.clear(q, p) => out.push(p),
            Some(_) => {
                if !join(ground, scratch, &mut out, p) {
                    // Unreachable: leave the point out.
                    continue;
                }
            }
        }
    }
    out
}
