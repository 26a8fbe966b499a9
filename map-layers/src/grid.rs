//! The mapper's layers and their update rules (sans-IO).
//!
//! Occupancy is kept as log-odds per cell (Thrun et al., Probabilistic
//! Robotics, 9.2), seeded from the mission's map: cells the map marks free
//! start confidently free, obstacles confidently occupied, the rest
//! unknown. Each range reading updates the cells with the inverse model of
//! its sensor:
//!
//! - the lidar is a narrow beam: the cells it crosses before the echo are
//!   more likely free, the cell the echo lies in more likely occupied;
//! - an ultrasonic sensor answers with the nearest echo inside its cone
//!   (Elfes' sonar model): the cone short of the range is free, weighted
//!   towards its axis; the arc at the range holds the echo somewhere, so
//!   each of its cells gains occupancy in proportion to the share of the
//!   arc it covers;
//! - "no echo" frees the beam or cone only weakly up to a little short of
//!   the sensor's range, because an echo can be missed.
//!
//! Visited cells are those the cutting disk swept along the estimated
//! path; explored cells are those a reading has touched. The explored and
//! visited percentages are recorded over time, as the thesis reported them.

use std::collections::BTreeSet;

use tankerino_ipc_types::{cell_bits, TileHeader, TILE_SIZE};
use tankerino_map::{Cell, GridMap};
use tankerino_model::angle::wrap;
use tankerino_model::sensors::Ray;

/// Log-odds of a map-free cell at start.
pub const PRIOR_FREE: f32 = -2.0;
/// Log-odds of a map obstacle at start.
pub const PRIOR_OCCUPIED: f32 = 3.0;
/// Log-odds added to the cell a lidar echo lies in.
pub const HIT: f32 = 0.85;
/// Log-odds added to cells a lidar beam crosses before its echo.
pub const MISS: f32 = -0.3;
/// Largest log-odds added to one cell of an ultrasonic echo's arc (a
/// cell covering the whole arc); a cell covering a share gets that share,
/// but no less than [`ARC_HIT_MIN`].
pub const ARC_HIT: f32 = 0.85;
/// Smallest log-odds added to a cell of an ultrasonic echo's arc.
pub const ARC_HIT_MIN: f32 = 0.15;
/// Log-odds added on the axis of an ultrasonic cone short of its echo.
pub const CONE_MISS: f32 = -0.2;
/// Factor on the miss of a reading with no echo (an echo can be missed).
pub const NO_ECHO_FACTOR: f32 = 0.4;
/// "No echo" frees cells only this much short of the sensor's range, metres.
pub const NO_ECHO_MARGIN_M: f64 = 0.2;
/// Log-odds are clamped to this magnitude, so the map can change its mind.
pub const CLAMP: f32 = 4.0;
/// Above this a cell is occupied; below its negative, free.
pub const THRESHOLD: f32 = 0.85;
/// Most progress samples kept; older ones are thinned out beyond it.
pub const MAX_PROGRESS: usize = 4096;

/// What explains an echo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Known {
    /// A cell believed occupied.
    Cell(usize, usize),
    /// Beyond the map's edge.
    Edge,
}

/// The explored and visited percentages at one time.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Progress {
    /// Mission time, milliseconds.
    pub time_ms: u64,
    /// Cells touched by a reading, percent of all cells.
    pub explored_pct: f64,
    /// Free cells mowed, percent of the free cells.
    pub visited_pct: f64,
}

/// Size and placement of a grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// World position of cell (0, 0)'s lower-left corner.
    pub origin: (f64, f64),
}

/// The layers of the map.
#[derive(Clone, Debug, PartialEq)]
pub struct Layers {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    log_odds: Vec<f32>,
    visited: Vec<bool>,
    explored: Vec<bool>,
    revision: u64,
    dirty: BTreeSet<(u32, u32)>,
    progress: Vec<Progress>,
    /// Cells the mission's map declares not lawn: readings never free
    /// them, so the lawn never grows beyond what its owner drew.
    declared: Vec<bool>,
    /// Scratch: the cells of an echo's arc.
    arc: Vec<(usize, usize, f32)>,
}

impl Layers {
    /// Layers seeded from `map`.
    pub fn from_map(map: &GridMap) -> Self {
        let log_odds = map
            .cells()
            .iter()
            .map(|c| match c {
                Cell::Free => PRIOR_FREE,
                Cell::Occupied => PRIOR_OCCUPIED,
                Cell::Unknown => 0.0,
            })
            .collect();
        let n = map.cells().len();
        let mut l = Self {
            width: map.width(),
            height: map.height(),
            resolution: map.resolution(),
            origin: map.origin(),
            log_odds,
            visited: vec![false; n],
            explored: vec![false; n],
            revision: 0,
            dirty: BTreeSet::new(),
            progress: Vec::new(),
            declared: map.cells().iter().map(|&c| c != Cell::Free).collect(),
            arc: Vec::new(),
        };
        l.mark_all_dirty();
        l
    }

    /// Declares the non-free cells of `map` (of the same size) as not
    /// lawn: readings will not free them. Layers from a file know nothing
    /// declared until this is called.
    pub fn declare(&mut self, map: &GridMap) {
        if self.matches(map) {
            self.declared = map.cells().iter().map(|&c| c != Cell::Free).collect();
        }
    }

    /// Rebuilds layers from their parts (see [`crate::persist`]); `None`
    /// when the layers' lengths do not match the size.
    pub fn from_parts(
        geometry: Geometry,
        log_odds: Vec<f32>,
        visited: Vec<bool>,
        explored: Vec<bool>,
        revision: u64,
    ) -> Option<Self> {
        let Geometry {
            width,
            height,
            resolution,
            origin,
        } = geometry;
        let n = width.checked_mul(height)?;
        if log_odds.len() != n || visited.len() != n || explored.len() != n {
            return None;
        }
        let mut l = Self {
            width,
            height,
            resolution,
            origin,
            log_odds,
            visited,
            explored,
            revision,
            dirty: BTreeSet::new(),
            progress: Vec::new(),
            declared: vec![false; n],
            arc: Vec::new(),
        };
        l.mark_all_dirty();
        Some(l)
    }

    /// Width in cells.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in cells.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// World position of cell (0, 0)'s lower-left corner.
    pub fn origin(&self) -> (f64, f64) {
        self.origin
    }
    /// Size and placement.
    pub fn geometry(&self) -> Geometry {
        Geometry {
            width: self.width,
            height: self.height,
            resolution: self.resolution,
            origin: self.origin,
        }
    }
    /// Log-odds per cell.
    pub fn log_odds(&self) -> &[f32] {
        &self.log_odds
    }
    /// Visited flags per cell.
    pub fn visited(&self) -> &[bool] {
        &self.visited
    }
    /// Explored flags per cell.
    pub fn explored(&self) -> &[bool] {
        &self.explored
    }
    /// Increments with every change.
    pub fn revision(&self) -> u64 {
        self.revision
    }
    /// The explored and visited percentages over time, oldest first.
    pub fn progress(&self) -> &[Progress] {
        &self.progress
    }

    /// Replaces the progress record (a saved one), keeping it in time order.
    pub fn set_progress(&mut self, mut progress: Vec<Progress>) {
        progress.sort_by_key(|p| p.time_ms);
        progress.truncate(MAX_PROGRESS);
        self.progress = progress;
    }

    /// Whether the layers fit `map` (same size, resolution and origin).
    pub fn matches(&self, map: &GridMap) -> bool {
        self.width == map.width()
            && self.height == map.height()
            && self.resolution == map.resolution()
            && self.origin == map.origin()
    }

    /// The occupancy state of cell `i`, with hysteresis: a cell is
    /// occupied while its log-odds are over [`THRESHOLD`]; otherwise it is
    /// free once anything is known of it (the map said so, or a ray saw it),
    /// so a few stray echoes near an edge do not turn lawn into unknown.
    /// Only a cell nobody has ever seen is unknown.
    pub fn cell(&self, i: usize) -> Cell {
        let v = self.log_odds[i];
        if v > THRESHOLD {
            Cell::Occupied
        } else if self.explored[i] || v != 0.0 {
            Cell::Free
        } else {
            Cell::Unknown
        }
    }

    /// The occupancy layer as a grid map.
    pub fn occupancy(&self) -> GridMap {
        let mut m = GridMap::new(
            self.width,
            self.height,
            self.resolution,
            self.origin,
            Cell::Unknown,
        );
        for y in 0..self.height {
            for x in 0..self.width {
                m.set(x, y, self.cell(y * self.width + x));
            }
        }
        m
    }

    /// The byte of cell `i` as published (see `cell_bits`).
    pub fn cell_byte(&self, i: usize) -> u8 {
        self.cell(i) as u8
            | if self.visited[i] {
                cell_bits::VISITED
            } else {
                0
            }
            | if self.explored[i] {
                cell_bits::EXPLORED
            } else {
                0
            }
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.origin.0) / self.resolution).floor();
        let cy = ((y - self.origin.1) / self.resolution).floor();
        if !(cx >= 0.0 && cy >= 0.0 && cx < self.width as f64 && cy < self.height as f64) {
            return None;
        }
        Some((cx as usize, cy as usize))
    }

    fn center(&self, cx: usize, cy: usize) -> (f64, f64) {
        (
            self.origin.0 + (cx as f64 + 0.5) * self.resolution,
            self.origin.1 + (cy as f64 + 0.5) * self.resolution,
        )
    }

    fn touch(&mut self, cx: usize, cy: usize) {
        self.dirty
            .insert((cx as u32 / TILE_SIZE, cy as u32 / TILE_SIZE));
        self.revision += 1;
    }

    /// Whether a tile changed since [`MapLayers::take_dirty_tiles`] took
    /// them last (or was marked for publishing).
    pub fn has_dirty_tiles(&self) -> bool {
        !self.dirty.is_empty()
    }

    /// Marks every tile for publishing.
    pub fn mark_all_dirty(&mut self) {
        for ty in 0..(self.height as u32).div_ceil(TILE_SIZE) {
            for tx in 0..(self.width as u32).div_ceil(TILE_SIZE) {
                self.dirty.insert((tx, ty));
            }
        }
    }

    /// Marks the cells under a cutting disk of `radius` at `(x, y)` visited.
    pub fn mow(&mut self, x: f64, y: f64, radius: f64) {
        let reach = (radius / self.resolution).ceil() as i64 + 1;
        let Some((cx, cy)) = self.cell_of(x, y) else {
            return;
        };
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (nx, ny) = (cx as i64 + dx, cy as i64 + dy);
                if nx < 0 || ny < 0 || nx >= self.width as i64 || ny >= self.height as i64 {
                    continue;
                }
                let (px, py) = self.center(nx as usize, ny as usize);
                let i = ny as usize * self.width + nx as usize;
                if (px - x).hypot(py - y) <= radius && !self.visited[i] {
                    self.visited[i] = true;
                    self.touch(nx as usize, ny as usize);
                }
            }
        }
    }

    /// Marks the cells the cutting disk sweeps moving from `from` to `to`
    /// visited. A jump longer than `max_gap` (a correction of the estimate,
    /// not motion) marks only the end.
    pub fn mow_segment(&mut self, from: (f64, f64), to: (f64, f64), radius: f64, max_gap: f64) {
        let len = (to.0 - from.0).hypot(to.1 - from.1);
        if !len.is_finite() || len > max_gap {
            self.mow(to.0, to.1, radius);
            return;
        }
        let n = (len / (self.resolution / 2.0)).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            self.mow(
                from.0 + (to.0 - from.0) * t,
                from.1 + (to.1 - from.1) * t,
                radius,
            );
        }
    }

    /// Applies one range reading with its sensor's inverse model, taken
    /// from a pose known exactly.
    pub fn integrate(&mut self, ray: &Ray) {
        self.integrate_uncertain(ray, 0.0, 0.0);
    }

    /// Applies one range reading taken from a pose whose position is
    /// uncertain by `sigma_m` metres and heading by `sigma_rad` radians
    /// (standard deviations). The echo's place is then uncertain too: an
    /// obstacle already known that near it explains it, and evidence of a
    /// new obstacle is weighed down when the place is vague.
    pub fn integrate_uncertain(&mut self, ray: &Ray, sigma_m: f64, sigma_rad: f64) {
        if !(ray.x.is_finite() && ray.y.is_finite() && ray.angle.is_finite()) {
            return;
        }
        let r = ray.range.unwrap_or(ray.max).min(ray.max);
        let sensor = 0.01 + 0.01 * r;
        let sigma = sensor + sigma_m.max(0.0) + r * sigma_rad.max(0.0);
        let sigma = if sigma.is_finite() { sigma } else { 1.0 };
        if ray.half_cone > 0.0 {
            self.integrate_cone(ray, sigma);
        } else {
            self.integrate_beam(ray, sigma);
        }
    }

    /// How much a hit on a new obstacle counts when the echo's place is
    /// uncertain by `sigma`.
    fn new_hit_weight(&self, sigma: f64) -> f32 {
        (self.resolution / (2.0 * sigma)).clamp(0.2, 1.0) as f32
    }

    /// Cells searched around an echo for a known obstacle.
    fn search_cells(&self, sigma: f64) -> i64 {
        ((2.0 * sigma / self.resolution).ceil() as i64).clamp(1, 3)
    }

    fn integrate_beam(&mut self, ray: &Ray, sigma: f64) {
        let (dx, dy) = (ray.angle.cos(), ray.angle.sin());
        let echo = ray.range.filter(|&r| r <= ray.max);
        let (free_len, miss) = match echo {
            Some(r) => (r - self.resolution / 2.0, MISS),
            None => (ray.max - NO_ECHO_MARGIN_M, MISS * NO_ECHO_FACTOR),
        };
        let step = self.resolution / 2.0;
        let mut last = None;
        let mut d = 0.0;
        while d < free_len {
            if let Some(c) = self.cell_of(ray.x + dx * d, ray.y + dy * d) {
                if last != Some(c) {
                    last = Some(c);
                    self.update(c, miss);
                }
            }
            d += step;
        }
        if let Some(r) = echo {
            // An obstacle already known next to the echo explains it (the
            // echo's place is only as good as the pose); else the cell a
            // little behind the range, where the beam enters the obstacle.
            let (ex, ey) = (ray.x + dx * r, ray.y + dy * r);
            if let Some(k) = self.known_near(ex, ey, self.search_cells(sigma)) {
                if let Known::Cell(cx, cy) = k {
                    self.update((cx, cy), HIT);
                }
            } else {
                let d = r + self.resolution / 4.0;
                if let Some(c) = self.cell_of(ray.x + dx * d, ray.y + dy * d) {
                    self.update(c, HIT * self.new_hit_weight(sigma));
                }
            }
        }
    }

    /// What explains an echo at `(x, y)`: the cell believed occupied
    /// nearest to it among those at most `reach` cells away in either
    /// direction. Beyond the map's edge everything counts as occupied (the
    /// lawn's edge is a wall), so an echo from there is explained too.
    fn known_near(&self, x: f64, y: f64, reach: i64) -> Option<Known> {
        let fx = ((x - self.origin.0) / self.resolution).floor() as i64;
        let fy = ((y - self.origin.1) / self.resolution).floor() as i64;
        let mut best: Option<(Known, f64)> = None;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (cx, cy) = (fx + dx, fy + dy);
                let off = cx < 0 || cy < 0 || cx >= self.width as i64 || cy >= self.height as i64;
                if !off && self.log_odds[cy as usize * self.width + cx as usize] <= THRESHOLD {
                    continue;
                }
                let px = self.origin.0 + (cx as f64 + 0.5) * self.resolution;
                let py = self.origin.1 + (cy as f64 + 0.5) * self.resolution;
                let d = (px - x).hypot(py - y);
                if best.is_none_or(|(_, b)| d < b) {
                    let k = if off {
                        Known::Edge
                    } else {
                        Known::Cell(cx as usize, cy as usize)
                    };
                    best = Some((k, d));
                }
            }
        }
        best.map(|(k, _)| k)
    }

    fn integrate_cone(&mut self, ray: &Ray, sigma: f64) {
        let res = self.resolution;
        let h = ray.half_cone;
        let echo = ray.range.filter(|&r| r <= ray.max);
        let (reach, miss) = match echo {
            Some(r) => (r + 0.75 * res, CONE_MISS),
            None => (ray.max - NO_ECHO_MARGIN_M, CONE_MISS * NO_ECHO_FACTOR),
        };
        if reach <= 0.0 {
            return;
        }
        let (x0, x1) = (ray.x - reach, ray.x + reach);
        let (y0, y1) = (ray.y - reach, ray.y + reach);
        let c0 = (
            ((x0 - self.origin.0) / res).floor().max(0.0) as usize,
            ((y0 - self.origin.1) / res).floor().max(0.0) as usize,
        );
        let c1 = (
            (((x1 - self.origin.0) / res).floor().max(-1.0) as i64).min(self.width as i64 - 1),
            (((y1 - self.origin.1) / res).floor().max(-1.0) as i64).min(self.height as i64 - 1),
        );
        if c1.0 < 0 || c1.1 < 0 {
            return;
        }
        let mut arc = std::mem::take(&mut self.arc);
        arc.clear();
        for cy in c0.1..=c1.1 as usize {
            for cx in c0.0..=c1.0 as usize {
                let (px, py) = self.center(cx, cy);
                let (vx, vy) = (px - ray.x, py - ray.y);
                let dist = vx.hypot(vy);
                if dist > reach || dist < 1e-9 {
                    continue;
                }
                let off = wrap(vy.atan2(vx) - ray.angle).abs();
                let axis = (1.0 - (off / h).min(1.0).powi(2)).max(0.1) as f32;
                match echo {
                    // A cell straddling the cone's edge may hold the echo
                    // when its centre is within half a cell of the edge.
                    Some(r) if dist >= r - 0.02 && off <= h + (res / 2.0) / dist => {
                        arc.push((cx, cy, axis));
                    }
                    Some(r) if dist >= r - 0.02 => {}
                    // Free space only well inside the cone.
                    Some(r) if dist < r - res && off <= h => self.update((cx, cy), miss * axis),
                    None if off <= h => self.update((cx, cy), miss * axis),
                    _ => {}
                }
            }
        }
        if let Some(r) = echo {
            // The echo came from somewhere on the arc. Cells already known
            // as obstacles explain it; only when none does, the arc's
            // cells share the evidence of something new.
            let mut known: Vec<((usize, usize), f32)> = Vec::new();
            let mut explained = false;
            let reach = self.search_cells(sigma);
            for &(cx, cy, axis) in &arc {
                let (px, py) = self.center(cx, cy);
                match self.known_near(px, py, reach) {
                    Some(Known::Cell(kx, ky)) => {
                        explained = true;
                        if !known.iter().any(|(k, _)| *k == (kx, ky)) {
                            known.push(((kx, ky), axis));
                        }
                    }
                    Some(Known::Edge) => explained = true,
                    None => {}
                }
            }
            if explained {
                for (c, axis) in known {
                    self.update(c, ARC_HIT * axis.max(0.5));
                }
            } else {
                let share = (ARC_HIT * (res / (2.0 * h * r).max(res)) as f32).max(ARC_HIT_MIN)
                    * self.new_hit_weight(sigma);
                for &(cx, cy, axis) in &arc {
                    self.update((cx, cy), share * axis);
                }
            }
        }
        self.arc = arc;
    }

    fn update(&mut self, (cx, cy): (usize, usize), delta: f32) {
        let i = cy * self.width + cx;
        if delta < 0.0 && self.declared[i] {
            // Seen, but never freed.
            if !self.explored[i] {
                self.explored[i] = true;
                self.touch(cx, cy);
            }
            return;
        }
        let before = self.cell_byte(i);
        self.log_odds[i] = (self.log_odds[i] + delta).clamp(-CLAMP, CLAMP);
        self.explored[i] = true;
        if self.cell_byte(i) != before {
            self.touch(cx, cy);
        }
    }

    /// Takes the tiles changed since the last call, as headers and cell bytes.
    pub fn take_dirty_tiles(&mut self) -> Vec<(TileHeader, Vec<u8>)> {
        let dirty = std::mem::take(&mut self.dirty);
        dirty
            .into_iter()
            .map(|(tx, ty)| self.tile(tx, ty))
            .collect()
    }

    /// The tile at tile coordinates `(tx, ty)`.
    pub fn tile(&self, tx: u32, ty: u32) -> (TileHeader, Vec<u8>) {
        let x0 = tx * TILE_SIZE;
        let y0 = ty * TILE_SIZE;
        let w = TILE_SIZE.min(self.width as u32 - x0);
        let h = TILE_SIZE.min(self.height as u32 - y0);
        let mut bytes = Vec::with_capacity((w * h) as usize);
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                bytes.push(self.cell_byte(y as usize * self.width + x as usize));
            }
        }
        let header = TileHeader {
            map_width: self.width as u32,
            map_height: self.height as u32,
            resolution: self.resolution,
            origin_x: self.origin.0,
            origin_y: self.origin.1,
            x0,
            y0,
            width: w,
            height: h,
            revision: self.revision,
        };
        (header, bytes)
    }

    /// Percentages of the cells that are explored, and of the free cells visited.
    pub fn percentages(&self) -> (f64, f64) {
        let n = self.log_odds.len().max(1) as f64;
        let explored = self.explored.iter().filter(|&&e| e).count() as f64 / n * 100.0;
        let mut free = 0usize;
        let mut visited = 0usize;
        for i in 0..self.log_odds.len() {
            if self.cell(i) == Cell::Free {
                free += 1;
                visited += usize::from(self.visited[i]);
            }
        }
        (explored, visited as f64 / free.max(1) as f64 * 100.0)
    }

    /// Records the percentages at mission time `time_ms`, unless the last
    /// record is less than `every_ms` old. Past [`MAX_PROGRESS`] records,
    /// every second old one is dropped, so the record spans the whole
    /// mission at a coarser step.
    pub fn record_progress(&mut self, time_ms: u64, every_ms: u64) {
        if self
            .progress
            .last()
            .is_some_and(|p| time_ms < p.time_ms.saturating_add(every_ms))
        {
            return;
        }
        let (explored_pct, visited_pct) = self.percentages();
        if self.progress.len() >= MAX_PROGRESS {
            let kept: Vec<Progress> = self.progress.iter().copied().step_by(2).collect();
            self.progress = kept;
        }
        self.progress.push(Progress {
            time_ms,
            explored_pct,
            visited_pct,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lidar(x: f64, y: f64, angle: f64, range: Option<f64>) -> Ray {
        Ray {
            x,
            y,
            angle,
            range,
            max: 4.0,
            half_cone: 0.0,
        }
    }

    fn sonar(x: f64, y: f64, angle: f64, range: Option<f64>) -> Ray {
        Ray {
            x,
            y,
            angle,
            range,
            max: 2.0,
            half_cone: 0.21,
        }
    }

    #[test]
    fn rays_clear_free_space_and_find_a_new_obstacle() {
        let map = GridMap::new(50, 20, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        l.take_dirty_tiles();
        let ray = lidar(0.55, 0.55, 0.0, Some(2.0));
        let hit_cell = 0.55 + 2.0 + 0.05;
        let i = 5 * 50 + (hit_cell / 0.1) as usize;
        for _ in 0..6 {
            l.integrate(&ray);
        }
        assert_eq!(l.cell(i), Cell::Occupied);
        assert_eq!(l.cell(5 * 50 + 10), Cell::Free);
        assert!(l.explored()[5 * 50 + 10]);
        let tiles = l.take_dirty_tiles();
        assert_eq!(tiles.len(), 1);
        assert_eq!(tiles[0].1[i] & cell_bits::OCCUPANCY, Cell::Occupied as u8);
    }

    #[test]
    fn a_sonar_cone_clears_its_inside_and_spreads_its_echo_over_the_arc() {
        let map = GridMap::new(40, 40, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        fn at(l: &Layers, x: f64, y: f64) -> f32 {
            let (cx, cy) = l.cell_of(x, y).unwrap();
            l.log_odds()[cy * 40 + cx] - PRIOR_FREE
        }
        // Looking east from (1.05, 2.05) with an echo at 1.5 m.
        let ray = sonar(1.05, 2.05, 0.0, Some(1.5));
        l.integrate(&ray);
        // On the axis, short of the echo: freer; at the echo: occupied-ish.
        assert!(at(&l, 1.85, 2.05) < 0.0);
        let axis_hit = at(&l, 2.55, 2.05);
        assert!(axis_hit >= ARC_HIT_MIN - 1e-4, "{axis_hit}");
        // The arc's edge, 12 degrees off at 1.5 m = 0.31 m to the side, gets less.
        let edge = at(&l, 2.55, 2.05 + 0.3);
        assert!(edge > 0.0 && edge <= axis_hit, "{edge} vs {axis_hit}");
        // Outside the cone and beyond the echo nothing changes.
        assert_eq!(at(&l, 1.85, 2.95), 0.0);
        assert_eq!(at(&l, 3.0, 2.05), 0.0);
        // Repeated echoes from one place make an obstacle, and once it is
        // known it explains the echo: the rest of the arc gains nothing more.
        for _ in 0..30 {
            l.integrate(&ray);
        }
        let i = l.cell_of(2.55, 2.05).map(|(x, y)| y * 40 + x).unwrap();
        assert_eq!(l.cell(i), Cell::Occupied);
        let edge_then = at(&l, 2.55, 2.05 + 0.3);
        l.integrate(&ray);
        assert_eq!(at(&l, 2.55, 2.05 + 0.3), edge_then);
        // No echo frees weakly.
        let before = at(&l, 1.5, 3.05);
        l.integrate(&sonar(1.05, 3.05, 0.0, None));
        let after = at(&l, 1.5, 3.05);
        assert!(after < before && after > before + CONE_MISS);
    }

    #[test]
    fn the_declared_edge_is_never_freed_but_new_obstacles_are() {
        let mut map = GridMap::new(40, 10, 0.1, (0.0, 0.0), Cell::Free);
        map.set(20, 5, Cell::Occupied);
        let mut l = Layers::from_map(&map);
        // Beams through the declared post (pose error) and through a
        // cell that readings made an obstacle.
        let new = 5 * 40 + 30;
        for _ in 0..8 {
            l.integrate(&lidar(1.05, 0.55, 0.0, Some(1.95)));
        }
        assert_eq!(l.cell(new), Cell::Occupied);
        for _ in 0..100 {
            l.integrate(&lidar(0.55, 0.55, 0.0, Some(3.4)));
        }
        assert_eq!(l.cell(5 * 40 + 20), Cell::Occupied);
        assert_eq!(l.cell(new), Cell::Free);
        assert!(l.explored()[5 * 40 + 20]);
    }

    #[test]
    fn readings_off_the_map_or_broken_change_nothing() {
        let map = GridMap::new(10, 10, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        let rev = l.revision();
        l.integrate(&sonar(-5.0, -5.0, 0.0, Some(1.0)));
        l.integrate(&lidar(f64::NAN, 0.5, 0.0, Some(1.0)));
        l.integrate(&sonar(0.5, 0.5, f64::INFINITY, None));
        assert_eq!(l.revision(), rev);
        assert!(l.explored().iter().all(|&e| !e));
    }

    #[test]
    fn mowing_marks_the_disk_visited() {
        let map = GridMap::new(130, 70, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        let tiles = l.take_dirty_tiles();
        assert_eq!(tiles.len(), 6);
        assert_eq!(tiles[5].0.width, 2);
        assert_eq!(tiles[5].0.height, 6);
        l.mow(1.0, 1.0, 0.125);
        assert_eq!(l.visited().iter().filter(|&&v| v).count(), 4);
        assert_eq!(l.take_dirty_tiles().len(), 1);
    }

    #[test]
    fn a_segment_sweeps_a_strip_and_a_jump_does_not() {
        let map = GridMap::new(60, 20, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        l.mow_segment((1.0, 1.0), (3.0, 1.0), 0.125, 3.0);
        // 2 m of strip two cells wide (the rows whose centres are 5 cm off).
        let n = l.visited().iter().filter(|&&v| v).count();
        assert!((40..=46).contains(&n), "{n}");
        let mut j = Layers::from_map(&map);
        j.mow_segment((1.0, 1.0), (3.0, 1.0), 0.125, 1.0);
        assert_eq!(j.visited().iter().filter(|&&v| v).count(), 4);
        assert!(l.percentages().1 > j.percentages().1);
    }

    #[test]
    fn progress_is_recorded_over_time_and_thinned() {
        let map = GridMap::new(10, 10, 0.1, (0.0, 0.0), Cell::Free);
        let mut l = Layers::from_map(&map);
        l.record_progress(0, 1000);
        l.record_progress(500, 1000);
        l.mow(0.5, 0.5, 0.2);
        l.record_progress(1000, 1000);
        assert_eq!(l.progress().len(), 2);
        assert_eq!(l.progress()[0].visited_pct, 0.0);
        assert!(l.progress()[1].visited_pct > 0.0);
        for t in 2..(MAX_PROGRESS as u64 + 10) {
            l.record_progress(t * 1000, 1000);
        }
        assert!(l.progress().len() <= MAX_PROGRESS);
        assert_eq!(l.progress()[0].time_ms, 0);
        assert!(l.progress().windows(2).all(|w| w[0].time_ms < w[1].time_ms));
    }
}
