//! `swath`: the project's default coverage planner.
//!
//! A lawn mower does best with long straight passes exactly one cut width
//! apart, few turns, and a lap round every curved edge so that the grass
//! along it gets cut. `swath` plans exactly that, in continuous
//! coordinates on a [`ClearanceField`] (the raster of a [`GridMap`], or
//! the polygons of a [`Garden`]):
//!
//! 1. **Clearance.** The mower's centre keeps `cut / 2 + margin` from every
//!    blocked point (on a raster: from every blocked *square*, which is
//!    stricter than the cell-centre rule of [`crate::clearance`]).
//! 2. **Reach.** Clearance is sampled on a grid (the map's cells); the
//!    samples joined to the start are the reachable part
//!    ([`samples`]).
//! 3. **Laps.** The curves where the centre has exactly that clearance
//!    bound the reachable part ([`contour`]). For a swath angle, a curve
//!    that runs mostly along or across the lines (a rectangular lawn or
//!    bed) needs no lap: the lines end on it and sweep it. Any other curve
//!    (a round tree, a slanted edge) gets a lap, and the lines stop where
//!    the lap has already cut everything across them.
//! 4. **Cells and lines.** The rest is split into boustrophedon cells, each
//!    with lines evenly spaced at most one cut apart, with a line exactly
//!    on every wall parallel to them ([`cells`]).
//! 5. **Tour.** Cells are driven as zigzags, next the nearest entry by
//!    driving distance; laps are spliced in where the path passes nearest
//!    ([`tour`]).
//! 6. **Angle.** Steps 3 to 5 run for the lawn's dominant edge directions
//!    and for twelve angles 15 degrees apart (fewer on huge lawns), on as
//!    many threads as the machine has cores (at most [`MAX_THREADS`]); the
//!    path with the least length plus [`TURN_COST_M`] per turn wins, the
//!    earliest angle on a tie.
//!
//! Every segment of the result keeps the clearance all along (checked by
//! sphere tracing, [`crate::field::segment_is_clear`]).

pub(crate) mod cells;
pub(crate) mod contour;
pub(crate) mod samples;
pub(crate) mod tour;

use tankerino_map::GridMap;

use super::field::{ClearanceField, RasterField, SegmentIndex};
use super::garden::Garden;
use super::{validate, CoveragePlanner, PlanError};
use crate::metrics::path_length;

use cells::{decompose, Frame, Region};
use samples::{Samples, Scratch};
use tour::Ground;

/// The default extra clearance beyond half the cut width, metres: none, the
/// disk may touch a straight edge.
pub const DEFAULT_MARGIN_M: f64 = 0.0;

/// The default extra clearance of laps and transits, which follow curved
/// and slanted edges, metres. A polygon drawn through points of a curve
/// lies inside it (a 24-gon of a 1.2 m tree, by a centimetre), and so does
/// a raster's staircase.
pub const DEFAULT_CURVE_MARGIN_M: f64 = 0.02;

/// A plan for one angle: its cost, the angle's index, the path.
type Candidate = (f64, usize, Vec<(f64, f64)>);

/// At most this many threads plan the angles, or sample a field, at once
/// (fewer when the machine has fewer cores or there is less to share).
const MAX_THREADS: usize = 4;

/// How many threads share the work: one per core, at most [`MAX_THREADS`].
pub(crate) fn worker_threads() -> usize {
    std::thread::available_parallelism()
        .map_or(1, std::num::NonZero::get)
        .min(MAX_THREADS)
}

/// How much a turn weighs against length when choosing the angle, metres.
pub const TURN_COST_M: f64 = 0.5;

/// A curve whose length runs at least this fraction along or across the
/// lines gets no lap.
const ALIGNED_FRACTION: f64 = 0.7;

/// Within this of the line direction (or across it) a piece of curve is
/// aligned, radians (3 degrees).
const ALIGNED_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// Above this many samples only the dominant direction is tried, and the
/// fine scans are coarser; a map of more than four times as many cells is
/// sampled every other cell.
const MANY_SAMPLES: usize = 1_000_000;

/// The `swath` planner (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwathPlanner {
    margin: f64,
    curve_margin: f64,
    angle: Option<f64>,
    overlap: f64,
}

impl Default for SwathPlanner {
    fn default() -> Self {
        Self {
            margin: DEFAULT_MARGIN_M,
            curve_margin: DEFAULT_CURVE_MARGIN_M,
            angle: None,
            overlap: 0.0,
        }
    }
}

/// Where clearance is sampled: `nx` x `ny` points `h` apart from `origin`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleGrid {
    /// World position of the first sample.
    pub origin: (f64, f64),
    /// Spacing, metres.
    pub h: f64,
    /// Samples per row.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
}

impl SampleGrid {
    /// The centres of every `stride`-th cell of a map in both directions.
    pub fn of_map_strided(map: &GridMap, stride: usize) -> Self {
        let r = map.resolution();
        let stride = stride.max(1);
        Self {
            origin: (map.origin().0 + r / 2.0, map.origin().1 + r / 2.0),
            h: r * stride as f64,
            nx: map.width().div_ceil(stride),
            ny: map.height().div_ceil(stride),
        }
    }

    /// Points `h` apart over `field`'s bounds and one step beyond.
    pub fn over(field: &dyn ClearanceField, h: f64) -> Self {
        let b = field.bounds();
        let h = if h.is_finite() && h > 0.0 { h } else { 0.05 };
        let nx = ((b.max.0 - b.min.0) / h).ceil().max(0.0) as usize + 3;
        let ny = ((b.max.1 - b.min.1) / h).ceil().max(0.0) as usize + 3;
        Self {
            origin: (b.min.0 - h, b.min.1 - h),
            h,
            nx,
            ny,
        }
    }
}

impl SwathPlanner {
    /// The planner with its defaults.
    pub fn new() -> Self {
        Self::default()
    }

    /// Extra clearance beyond half the cut width, metres (default
    /// [`DEFAULT_MARGIN_M`]; negative or NaN counts as 0).
    pub fn with_margin(self, margin: f64) -> Self {
        let margin = if margin >= 0.0 && margin.is_finite() {
            margin
        } else {
            0.0
        };
        Self { margin, ..self }
    }

    /// Extra clearance of laps and transits beyond the margin, metres
    /// (default [`DEFAULT_CURVE_MARGIN_M`]; negative or NaN counts as 0).
    pub fn with_curve_margin(self, margin: f64) -> Self {
        let curve_margin = if margin >= 0.0 && margin.is_finite() {
            margin
        } else {
            0.0
        };
        Self {
            curve_margin,
            ..self
        }
    }

    /// How much neighbouring lines overlap, metres (default 0: lines one
    /// cut width apart; negative or NaN counts as 0, at most half the cut
    /// width is used). A robot that follows its lines to a few centimetres
    /// leaves no unmowed strip between them when they overlap by as much.
    pub fn with_overlap(self, overlap: f64) -> Self {
        let overlap = if overlap >= 0.0 && overlap.is_finite() {
            overlap
        } else {
            0.0
        };
        Self { overlap, ..self }
    }

    /// The distance between neighbouring lines for `cut_width`.
    fn spacing(&self, cut_width: f64) -> f64 {
        cut_width - self.overlap.min(cut_width / 2.0)
    }

    /// A fixed swath angle in degrees from the x axis, or `None` (the
    /// default) to choose the best.
    pub fn with_angle(self, degrees: Option<f64>) -> Self {
        Self {
            angle: degrees.filter(|d| d.is_finite()).map(f64::to_radians),
            ..self
        }
    }

    /// Plans the polygon lawn `garden` exactly (see [`Garden`]), sampling
    /// clearance every 5 cm.
    pub fn plan_garden(
        &self,
        garden: &Garden,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        check_cut(cut_width)?;
        let field = garden.field(cut_width / 2.0 + self.margin + self.curve_margin + 0.3);
        let grid = SampleGrid::over(&field, (cut_width / 5.0).min(0.05));
        self.plan_field(&field, grid, start, cut_width)
    }

    /// Plans on any clearance field, sampled on `grid`.
    pub fn plan_field(
        &self,
        field: &dyn ClearanceField,
        grid: SampleGrid,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        check_cut(cut_width)?;
        if !(start.0.is_finite() && start.1.is_finite()) {
            return Err(PlanError::InvalidStart {
                x: start.0,
                y: start.1,
            });
        }
        let r = cut_width / 2.0;
        let level = r + self.margin;
        let no_clearance = PlanError::NoClearance {
            cut_width_m: cut_width,
            clearance_m: level,
        };
        if grid.nx == 0 || grid.ny == 0 || grid.nx.saturating_mul(grid.ny) > 100_000_000 {
            return Err(no_clearance);
        }
        let safe = level + self.curve_margin;
        let mut samples = Samples::new(field, grid.origin, grid.h, grid.nx, grid.ny, level, safe);
        if !samples.f.iter().any(|&f| f64::from(f) >= level) {
            return Err(no_clearance);
        }
        // The start: its own position when it has clearance, else the
        // nearest sample that has.
        samples.reach = (0..samples.f.len()).map(|i| samples.valid(i)).collect();
        let radius = cut_width.max(2.0 * grid.h);
        let first = samples
            .attach(field, start, radius)
            .ok_or(PlanError::StartBlocked {
                x: start.0,
                y: start.1,
                radius_m: radius,
            })?;
        samples.flood(field, first);
        let origin = if field.clearance(start) >= level && samples.is_reachable(field, start) {
            start
        } else {
            samples.pos(first)
        };
        let curves = contour::contours(&samples, field, level, safe);
        let huge = samples.f.len() > MANY_SAMPLES;
        let angles = match self.angle {
            Some(a) => vec![a],
            None => candidate_angles(&curves, huge),
        };
        let ground = Ground {
            field,
            samples: &samples,
            level,
            r,
        };
        let spacing = self.spacing(cut_width);
        // Each thread plans every `threads`-th angle and keeps its best;
        // the best of those, the earliest angle on a tie, is the plan, the
        // same as planning the angles one after the other.
        let best_of = |first: usize, step: usize| {
            let mut scratch = Scratch::default();
            let mut best: Option<Candidate> = None;
            for (k, &theta) in angles.iter().enumerate().skip(first).step_by(step) {
                let path = plan_angle(
                    &ground,
                    &mut scratch,
                    &curves,
                    theta,
                    (r, spacing),
                    origin,
                    huge,
                );
                let cost = path_length(&path) + TURN_COST_M * quick_turns(&path) as f64;
                if best.as_ref().is_none_or(|(c, _, _)| cost < *c) {
                    best = Some((cost, k, path));
                }
            }
            best
        };
        let threads = worker_threads().min(angles.len()).max(1);
        let bests: Vec<_> = if threads == 1 {
            vec![best_of(0, 1)]
        } else {
            std::thread::scope(|s| {
                let workers: Vec<_> = (0..threads)
                    .map(|t| s.spawn(move || best_of(t, threads)))
                    .collect();
                workers
                    .into_iter()
                    .map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                    .collect()
            })
        };
        let path = bests
            .into_iter()
            .flatten()
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
            .map_or_else(|| vec![origin], |(_, _, p)| p);
        Ok(crate::astar::remove_collinear(&path))
    }
}

/// The turns of a polyline, counted from its vertices as
/// [`crate::metrics::turning`] counts them from samples (heading changes
/// closer than 0.3 m together, a turn above 30 degrees): quick, for
/// choosing between plans.
fn quick_turns(path: &[(f64, f64)]) -> usize {
    let (mut turns, mut run, mut since) = (0usize, 0.0f64, f64::INFINITY);
    let mut heading: Option<f64> = None;
    for w in path.windows(2) {
        let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
        let len = crate::geom::norm(dx, dy);
        if len <= 1e-9 {
            continue;
        }
        let h = dy.atan2(dx);
        if let Some(prev) = heading {
            let d = tankerino_model::angle::wrap(h - prev).abs().to_degrees();
            if d > 1.0 {
                if since >= 0.3 {
                    turns += usize::from(run > 30.0);
                    run = 0.0;
                }
                run += d;
                since = 0.0;
            }
        }
        heading = Some(h);
        since += len;
    }
    turns + usize::from(run > 30.0)
}

/// A cut width must be a positive, finite number of metres.
fn check_cut(cut_width: f64) -> Result<(), PlanError> {
    if cut_width.is_finite() && cut_width > 0.0 {
        Ok(())
    } else {
        Err(PlanError::InvalidCutWidth(cut_width))
    }
}

/// Whether a curve runs mostly along or across lines at angle `theta`.
pub(crate) fn aligned(curve: &[(f64, f64)], theta: f64) -> bool {
    let n = curve.len();
    let (mut along, mut total) = (0.0, 0.0);
    for k in 0..n {
        let (a, b) = (curve[k], curve[(k + 1) % n]);
        let len = crate::geom::norm(b.0 - a.0, b.1 - a.1);
        total += len;
        let dir = (b.1 - a.1).atan2(b.0 - a.0) - theta;
        // Distance of `dir` from a multiple of 90 degrees.
        let q = std::f64::consts::FRAC_PI_2;
        let off = (dir / q - (dir / q).round()).abs() * q;
        if off <= ALIGNED_RAD {
            along += len;
        }
    }
    total > 0.0 && along >= ALIGNED_FRACTION * total
}

/// The angles to try: the curves' dominant direction and the one across
/// it, then (unless `few`) every 15 degrees.
fn candidate_angles(curves: &[Vec<(f64, f64)>], few: bool) -> Vec<f64> {
    // Histogram of directions modulo 90 degrees, by length, 1-degree bins.
    let mut bins = [0.0f64; 90];
    for c in curves {
        let n = c.len();
        for k in 0..n {
            let (a, b) = (c[k], c[(k + 1) % n]);
            let len = crate::geom::norm(b.0 - a.0, b.1 - a.1);
            let deg = (b.1 - a.1).atan2(b.0 - a.0).to_degrees().rem_euclid(90.0);
            bins[(deg.round() as usize) % 90] += len;
        }
    }
    let peak = (0..90)
        .max_by(|&a, &b| bins[a].total_cmp(&bins[b]))
        .unwrap_or(0) as f64;
    let mut out = vec![peak, peak + 90.0];
    if few {
        // Huge lawns: the one of the two along which the curves run longer.
        let along = |deg: f64| {
            let t = deg.to_radians();
            curves
                .iter()
                .flat_map(|c| (0..c.len()).map(move |k| (c[k], c[(k + 1) % c.len()])))
                .map(|(a, b)| ((b.0 - a.0) * t.cos() + (b.1 - a.1) * t.sin()).abs())
                .sum::<f64>()
        };
        if along(peak + 90.0) > along(peak) {
            out.swap(0, 1);
        }
        out.truncate(1);
    } else {
        for k in 0..6 {
            let a = f64::from(k) * 30.0;
            let near = |b: f64| {
                let d = (a - b).rem_euclid(180.0);
                d.min(180.0 - d) < 1.0
            };
            if !out.iter().any(|&b| near(b)) {
                out.push(a);
            }
        }
    }
    out.into_iter().map(f64::to_radians).collect()
}

/// The whole path for swath angle `theta`.
fn plan_angle(
    ground: &Ground<'_>,
    scratch: &mut Scratch,
    curves: &[Vec<(f64, f64)>],
    theta: f64,
    (r, spacing): (f64, f64),
    start: (f64, f64),
    huge: bool,
) -> Vec<(f64, f64)> {
    let laps: Vec<Vec<(f64, f64)>> = curves
        .iter()
        .filter(|c| !aligned(c, theta))
        .cloned()
        .collect();
    let index = (!laps.is_empty()).then(|| {
        let mut segs = Vec::new();
        for l in &laps {
            for k in 0..l.len() {
                segs.push((l[k], l[(k + 1) % l.len()]));
            }
        }
        SegmentIndex::new(segs, 0.25, 4.0 * r)
    });
    let frame = Frame::new(theta);
    let region = Region {
        field: ground.field,
        samples: ground.samples,
        laps: index.as_ref(),
        level: ground.level,
        safe: ground.samples.safe,
        r,
        frame,
    };
    // Fine scan lines find the cells (bisection then places their ends
    // exactly); on huge lawns, every 0.8 swath.
    let fine = if huge {
        0.8 * spacing
    } else {
        (spacing / 2.5).min(0.1)
    };
    let blocks = decompose(&region, spacing, fine);
    let path = tour::order_blocks(ground, scratch, frame, &blocks, start);
    let path = tour::insert_laps(ground, scratch, path, &laps);
    tour::make_clear(ground, scratch, &path)
}

impl CoveragePlanner for SwathPlanner {
    fn name(&self) -> &'static str {
        "swath"
    }

    fn plan(
        &self,
        map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        validate(map, start, cut_width)?;
        let level = cut_width / 2.0 + self.margin;
        let field = RasterField::new(map, level + self.curve_margin + 0.3);
        // Huge lawns are sampled every other cell (the lines and laps stay
        // exact; only narrow passages under two cells of slack are lost).
        let cells = map.width().saturating_mul(map.height());
        let stride = if cells > 4 * MANY_SAMPLES { 2 } else { 1 };
        self.plan_field(
            &field,
            SampleGrid::of_map_strided(map, stride),
            start,
            cut_width,
        )
    }

    fn plan_outline(
        &self,
        garden: &Garden,
        _map: &GridMap,
        start: (f64, f64),
        cut_width: f64,
    ) -> Result<Vec<(f64, f64)>, PlanError> {
        self.plan_garden(garden, start, cut_width)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{clearance_violations, score_path};
    use tankerino_map::Cell;

    fn lawn(w: usize, h: usize) -> GridMap {
        GridMap::new(w, h, 0.1, (0.0, 0.0), Cell::Free)
    }

    fn check(map: &GridMap, path: &[(f64, f64)], cut: f64) {
        let field = RasterField::new(map, 1.0);
        assert_eq!(clearance_violations(map, path, cut), 0);
        for w in path.windows(2) {
            assert!(
                super::super::field::segment_is_clear(&field, w[0], w[1], cut / 2.0),
                "{w:?}"
            );
        }
    }

    #[test]
    fn an_open_lawn_is_long_lines_one_cut_apart() {
        let map = lawn(60, 40);
        let p = SwathPlanner::new().plan(&map, (0.3, 0.3), 0.25).unwrap();
        check(&map, &p, 0.25);
        let m = score_path(&map, &p, (0.3, 0.3), 0.25);
        assert!(m.coverage_pct >= 99.5, "{m:?}");
        // 16 lines of 5.75 m, 0.25 m apart: 15 turns at the ends, and short
        // stubs along the walls where the lines do not turn.
        assert!(m.length_m < 16.0 * 5.75 + 15.0 * 0.25 + 2.0, "{m:?}");
        assert!(m.turns <= 17, "{m:?}");
    }

    #[test]
    fn overlapping_lines_are_closer_together_and_keep_clearance() {
        let map = lawn(60, 40);
        let lines = |p: &[(f64, f64)]| {
            let mut ys: Vec<i64> = p
                .windows(2)
                .filter(|w| (w[1].0 - w[0].0).abs() > 3.0 && (w[1].1 - w[0].1).abs() < 1e-6)
                .map(|w| (w[0].1 * 1000.0).round() as i64)
                .collect();
            ys.sort_unstable();
            ys.dedup();
            ys
        };
        let plain = SwathPlanner::new().plan(&map, (0.3, 0.3), 0.25).unwrap();
        let over = SwathPlanner::new()
            .with_overlap(0.05)
            .plan(&map, (0.3, 0.3), 0.25)
            .unwrap();
        check(&map, &over, 0.25);
        let (a, b) = (lines(&plain), lines(&over));
        assert!(b.len() > a.len(), "{a:?} {b:?}");
        let gaps: Vec<i64> = b.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(
            gaps.iter().all(|&g| g <= 200),
            "lines 0.2 m apart at most: {gaps:?}"
        );
    }

    #[test]
    fn a_round_bed_gets_a_lap_and_no_violation() {
        let mut map = lawn(60, 50);
        for cy in 0..50 {
            for cx in 0..60 {
                let (x, y) = map.cell_center(cx, cy);
                if crate::geom::norm(x - 3.0, y - 2.5) < 0.8 {
                    map.set(cx as usize, cy as usize, Cell::Occupied);
                }
            }
        }
        let p = SwathPlanner::new().plan(&map, (0.3, 0.3), 0.25).unwrap();
        check(&map, &p, 0.25);
        let m = score_path(&map, &p, (0.3, 0.3), 0.25);
        assert!(m.coverage_pct >= 99.0, "{m:?}");
    }

    #[test]
    fn bad_input_gives_errors() {
        let p = SwathPlanner::new();
        let empty = GridMap::new(0, 0, 0.1, (0.0, 0.0), Cell::Free);
        assert!(matches!(
            p.plan(&empty, (0.0, 0.0), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        let blocked = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Occupied);
        assert!(matches!(
            p.plan(&blocked, (1.0, 1.0), 0.25),
            Err(PlanError::NoClearance { .. })
        ));
        let map = lawn(20, 20);
        assert!(matches!(
            p.plan(&map, (50.0, 1.0), 0.25),
            Err(PlanError::StartBlocked { .. })
        ));
        assert!(matches!(
            p.plan(&map, (1.0, 1.0), 5.0),
            Err(PlanError::NoClearance { .. })
        ));
        assert!(matches!(
            p.plan(&map, (1.0, 1.0), f64::NAN),
            Err(PlanError::InvalidCutWidth(_))
        ));
    }
}
