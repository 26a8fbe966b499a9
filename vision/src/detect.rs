//! The lawn-edge detector: from a frame of the camera to where the lawn
//! ends, one observation per column of the image. The same code runs on
//! the robot and in simulation.
//!
//! [`EdgeDetector::classify`] cuts the frame into square blocks
//! ([`DetectorParams::block_px`], 8 pixels) and calls each grass or not.
//! A pixel is grass-coloured when its excess green in chromaticity,
//! `ExG = 2g - r - b` with `g = G / (R + G + B)` and so on, is above
//! [`DetectorParams::min_pixel_exg`]: chromaticity does not change when a
//! shadow, a cloud or the exposure scales the brightness, and stays green
//! under the low sun's warm light. A block's score is the share of its
//! pixels that are grass-coloured, damped when the block lacks grass'
//! texture (the spread of its brightness over its mean, below
//! [`DetectorParams::min_texture`]: smooth leaves, a painted surface), and
//! the block is grass when the score reaches
//! [`DetectorParams::min_green_fraction`].
//!
//! [`EdgeDetector::detect`] then reads each column of blocks from the
//! bottom of the image (near) up (far), after a median filter three blocks
//! tall that takes out a single block the classifier got wrong:
//!
//! - [`EdgeKind::Edge`]: the lawn ends at the last grass block before a run
//!   of at least [`DetectorParams::edge_run_blocks`] blocks that are not,
//!   covering at least [`DetectorParams::min_edge_run_m`] of ground unless
//!   it reaches the end of what the column sees (near the camera a block
//!   covers a centimetre: a leaf there is not the lawn's end);
//!   the boundary is placed on the pixel row where the rows' share of
//!   grass-coloured pixels steps down (the best step fit over the two
//!   blocks), which puts it within a centimetre or two at a metre;
//! - [`EdgeKind::LawnBeyond`]: grass up to the farthest ground the column
//!   sees; the range is that farthest ground's (the lawn goes on at least
//!   that far). A run of blocks that are not grass too short to tell,
//!   cut off by the top of the view, leaves the lawn known to the last
//!   grass block below it;
//! - [`EdgeKind::NotLawn`]: the nearest block is already not grass; the
//!   range is the nearest ground's.
//!
//! Ranges and bearings are those of the ground point through the camera
//! model, in the robot's frame from the wheel axle's centre. Each
//! observation's confidence (0 to 1) says how cleanly the column's blocks
//! follow that reading.

use crate::camera::{CameraError, CameraModel, FrameError};
use crate::ground::{Ground, GroundRaster};

/// The most observations a frame gives: one per column of blocks (the Pi
/// camera's 320 pixels in blocks of 8).
pub const MAX_EDGE_COLUMNS: usize = 40;

/// The detector's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorParams {
    /// A block's side, pixels.
    pub block_px: u32,
    /// The excess green (`2g - r - b` in chromaticity, -1 to 2) a pixel
    /// needs to be grass-coloured.
    pub min_pixel_exg: f32,
    /// The darkest pixel whose colour is trusted, `R + G + B`; a darker one
    /// counts as not grass-coloured.
    pub min_brightness: u32,
    /// The score (share of grass-coloured pixels, damped by a lack of
    /// texture) a block needs to be grass.
    pub min_green_fraction: f32,
    /// The texture grass has at least: the standard deviation of a block's
    /// brightness over its mean. A smoother block's score is scaled down in
    /// proportion.
    pub min_texture: f32,
    /// How many blocks that are not grass, in a row, end the lawn.
    pub edge_run_blocks: u32,
    /// How much ground, metres from its near end to its far end, a run of
    /// blocks that are not grass must cover to end the lawn when there is
    /// grass again beyond it: near the camera a block covers a centimetre,
    /// and a fallen leaf is not the lawn's end.
    pub min_edge_run_m: f32,
}

impl Default for DetectorParams {
    /// Tuned on the renderer's frames of `front_back_16x20` from random
    /// poses under noon, low sun, wet and overcast conditions (the sweep
    /// in `tests/vision.rs`): each threshold's neighbours in the sweep
    /// err by a tenth of a per cent more or less.
    fn default() -> Self {
        Self {
            block_px: 8,
            min_pixel_exg: 0.10,
            min_brightness: 24,
            min_green_fraction: 0.45,
            min_texture: 0.09,
            edge_run_blocks: 2,
            min_edge_run_m: 0.10,
        }
    }
}

/// Why a detector was not made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DetectorError {
    /// The camera model is not one.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The block does not fit the image (2 pixels to the image's shorter
    /// side).
    #[error("blocks of {block_px} pixels do not fit a {width} x {height} image")]
    BlockSize {
        /// [`DetectorParams::block_px`].
        block_px: u32,
        /// The image's width.
        width: u32,
        /// The image's height.
        height: u32,
    },
    /// The image has more columns of blocks than a [`LawnEdges`] holds.
    #[error("{columns} columns of blocks, more than the {MAX_EDGE_COLUMNS} a frame's edges hold")]
    TooManyColumns {
        /// Columns of blocks.
        columns: usize,
    },
    /// A threshold is not a number it can be.
    #[error("the detector's {0} is out of range")]
    BadParameter(&'static str),
}

/// One block's call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Block {
    /// The block is grass.
    pub grass: bool,
    /// The block is bright enough to judge: at most half of its pixels are
    /// darker than [`DetectorParams::min_brightness`] (at night, in a deep
    /// shadow, a dark block says nothing either way).
    pub lit: bool,
    /// How grass-like it is, 0 to 1: the share of grass-coloured pixels,
    /// scaled down for a lack of texture (for [`BlockGrid::truth`], the
    /// share of its pixels on the lawn).
    pub score: f32,
}

/// A frame's blocks, row-major, the top row first (as the image).
#[derive(Clone, Debug, PartialEq)]
pub struct BlockGrid {
    cols: usize,
    rows: usize,
    block_px: u32,
    blocks: Vec<Block>,
}

impl BlockGrid {
    /// Columns of blocks.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Rows of blocks.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// A block's side, pixels.
    pub fn block_px(&self) -> u32 {
        self.block_px
    }

    /// Every block, row by row from the top.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// The block in column `col` (from the left) and row `row` (from the
    /// top), `None` outside the grid.
    pub fn get(&self, col: usize, row: usize) -> Option<Block> {
        (col < self.cols && row < self.rows).then(|| self.blocks[row * self.cols + col])
    }

    /// The truth the classifier is judged by: each block of what `camera`
    /// sees from `pose` is grass when more than half of its pixels' ground
    /// points lie on the lawn of `ground` (a pixel that sees no ground is
    /// not lawn). A blemish on the lawn is lawn here.
    pub fn truth(
        camera: &CameraModel,
        block_px: u32,
        ground: &GroundRaster,
        pose: (f64, f64, f64),
    ) -> Self {
        let b = block_px.max(1) as usize;
        let (cols, rows) = (camera.width as usize / b, camera.height as usize / b);
        let (s, c) = pose.2.sin_cos();
        let mut blocks = Vec::with_capacity(cols * rows);
        for row in 0..rows {
            for col in 0..cols {
                let mut lawn = 0usize;
                for v in row * b..(row + 1) * b {
                    for u in col * b..(col + 1) * b {
                        let seen = camera.ray_to_ground(u as f64 + 0.5, v as f64 + 0.5);
                        if let Some((x, y)) = seen {
                            let (wx, wy) = (pose.0 + c * x - s * y, pose.1 + s * x + c * y);
                            lawn += usize::from(ground.at(wx, wy) == Ground::Lawn);
                        }
                    }
                }
                let share = lawn as f32 / (b * b) as f32;
                blocks.push(Block {
                    grass: share > 0.5,
                    lit: true,
                    score: share,
                });
            }
        }
        Self {
            cols,
            rows,
            block_px,
            blocks,
        }
    }

    /// The share of blocks whose grass call differs from `other`'s; `None`
    /// when the grids are not the same shape.
    pub fn error_rate(&self, other: &BlockGrid) -> Option<f64> {
        if self.cols != other.cols || self.rows != other.rows || self.blocks.is_empty() {
            return None;
        }
        let wrong = self
            .blocks
            .iter()
            .zip(&other.blocks)
            .filter(|(a, b)| a.grass != b.grass)
            .count();
        Some(wrong as f64 / self.blocks.len() as f64)
    }
}

/// What an observation says of its column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum EdgeKind {
    /// The lawn ends at the range.
    Edge = 1,
    /// The lawn goes on at least as far as the range: the farthest ground
    /// the column sees is grass.
    LawnBeyond = 2,
    /// No lawn from the range on: the nearest ground the column sees is
    /// not grass.
    NotLawn = 3,
}

impl EdgeKind {
    /// Its code in [`EdgeObservation::kind`].
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The kind of a code, `None` for a code that is none.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Self::Edge,
            2 => Self::LawnBeyond,
            3 => Self::NotLawn,
            _ => return None,
        })
    }
}

/// How far the lawn goes in one direction: plain data, ready to cross a
/// process boundary as it is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct EdgeObservation {
    /// The direction, radians counter-clockwise from the robot's forward
    /// axis (positive to the left).
    pub bearing_rad: f32,
    /// The distance from the wheel axle's centre, metres.
    pub range_m: f32,
    /// How cleanly the column's blocks follow the reading, 0 to 1.
    pub confidence: f32,
    /// [`EdgeKind`] code.
    pub kind: u8,
}

impl EdgeObservation {
    /// Its kind, `None` if [`EdgeObservation::kind`] holds no kind's code.
    pub fn edge_kind(&self) -> Option<EdgeKind> {
        EdgeKind::from_code(self.kind)
    }
}

/// A frame's observations, one per column of blocks that sees lit ground,
/// from the image's left (the robot's left) to its right.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct LawnEdges {
    len: u32,
    observations: [EdgeObservation; MAX_EDGE_COLUMNS],
}

impl Default for LawnEdges {
    fn default() -> Self {
        Self {
            len: 0,
            observations: [EdgeObservation::default(); MAX_EDGE_COLUMNS],
        }
    }
}

impl LawnEdges {
    /// The observations of `observations`, at most [`MAX_EDGE_COLUMNS`]
    /// (the rest are dropped).
    pub fn from_slice(observations: &[EdgeObservation]) -> Self {
        let mut edges = Self::default();
        for &o in observations {
            edges.push(o);
        }
        edges
    }

    /// Adds `observation`; `false` (and nothing added) when full.
    pub fn push(&mut self, observation: EdgeObservation) -> bool {
        let Some(slot) = self.observations.get_mut(self.len as usize) else {
            return false;
        };
        *slot = observation;
        self.len += 1;
        true
    }

    /// The observations.
    pub fn as_slice(&self) -> &[EdgeObservation] {
        &self.observations[..(self.len as usize).min(MAX_EDGE_COLUMNS)]
    }

    /// How many there are.
    pub fn len(&self) -> usize {
        self.as_slice().len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What a column of blocks sees, worked out once per camera.
#[derive(Clone, Debug)]
struct Column {
    /// Its centre, image columns.
    u: f64,
    /// Blocks from the bottom up whose ground is within range.
    visible: usize,
    /// The nearest ground it sees (the bottom pixel row's), robot frame.
    near: (f64, f64),
    /// The range of the lower edge of each visible block, from the bottom
    /// up, and of the top one's upper edge: `visible + 1` of them, metres.
    edges_m: Vec<f64>,
}

/// The lawn-edge detector (see the module doc).
#[derive(Clone, Debug)]
pub struct EdgeDetector {
    camera: CameraModel,
    params: DetectorParams,
    cols: usize,
    rows: usize,
    columns: Vec<Column>,
}

impl EdgeDetector {
    /// A detector for frames of `camera` with `params`, refused when the
    /// camera is not one or the settings do not fit it.
    pub fn new(camera: CameraModel, params: DetectorParams) -> Result<Self, DetectorError> {
        camera.check()?;
        let b = params.block_px;
        if b < 2 || b > camera.width.min(camera.height) {
            return Err(DetectorError::BlockSize {
                block_px: b,
                width: camera.width,
                height: camera.height,
            });
        }
        let (cols, rows) = ((camera.width / b) as usize, (camera.height / b) as usize);
        if cols > MAX_EDGE_COLUMNS {
            return Err(DetectorError::TooManyColumns { columns: cols });
        }
        if !(params.min_pixel_exg.is_finite() && (-1.0..=2.0).contains(&params.min_pixel_exg)) {
            return Err(DetectorError::BadParameter("excess green threshold"));
        }
        if !(0.0..=1.0).contains(&params.min_green_fraction) {
            return Err(DetectorError::BadParameter("block score threshold"));
        }
        if !(params.min_texture.is_finite() && params.min_texture >= 0.0) {
            return Err(DetectorError::BadParameter("texture threshold"));
        }
        if params.min_brightness > 3 * 255 {
            return Err(DetectorError::BadParameter("brightness floor"));
        }
        if params.edge_run_blocks == 0 {
            return Err(DetectorError::BadParameter("edge run"));
        }
        if !(params.min_edge_run_m.is_finite() && params.min_edge_run_m >= 0.0) {
            return Err(DetectorError::BadParameter("edge run length"));
        }
        let bf = f64::from(b);
        let image_rows = rows as f64 * bf;
        let columns = (0..cols)
            .map(|col| {
                let u = (col as f64 + 0.5) * bf;
                // Block `k` from the bottom spans rows up from
                // `image_rows - k * b`; it is visible when its top row's
                // ground is within range (range grows up the image).
                let visible = (0..rows)
                    .take_while(|&k| {
                        let top = image_rows - (k as f64 + 1.0) * bf + 0.5;
                        camera.pixel_to_ground(u, top).is_some()
                    })
                    .count();
                let near = camera
                    .pixel_to_ground(u, image_rows - 0.5)
                    .unwrap_or((0.0, 0.0));
                let edges_m = (0..=visible)
                    .map(|k| {
                        let v = image_rows - k as f64 * bf;
                        camera
                            .ray_to_ground(u, v)
                            .map_or(f64::INFINITY, |(x, y)| x.hypot(y))
                    })
                    .collect();
                Column {
                    u,
                    visible,
                    near,
                    edges_m,
                }
            })
            .collect();
        Ok(Self {
            camera,
            params,
            cols,
            rows,
            columns,
        })
    }

    /// The camera its frames come from.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Its settings.
    pub fn params(&self) -> &DetectorParams {
        &self.params
    }

    /// Whether pixel `(r, g, b)` is grass-coloured.
    #[inline]
    fn green(&self, r: u8, g: u8, b: u8, threshold: i32) -> bool {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let sum = r + g + b;
        sum >= self.params.min_brightness as i32 && (2 * g - r - b) * 1024 > threshold * sum
    }

    /// The excess green threshold in 1024ths, for [`EdgeDetector::green`].
    fn threshold(&self) -> i32 {
        (self.params.min_pixel_exg * 1024.0).round() as i32
    }

    /// Calls every block of `frame` (RGB24, top row first) grass or not.
    pub fn classify(&self, frame: &[u8]) -> Result<BlockGrid, FrameError> {
        self.camera.check_frame(frame.len())?;
        let b = self.params.block_px as usize;
        let width = self.camera.width as usize;
        let threshold = self.threshold();
        let n = (b * b) as f64;
        let mut blocks = Vec::with_capacity(self.cols * self.rows);
        let floor = u64::from(self.params.min_brightness);
        // Per block of the current row: grass-coloured pixels, dark pixels,
        // the sum of brightness and of its square.
        let mut stats = vec![(0u32, 0u32, 0u64, 0u64); self.cols];
        for row in 0..self.rows {
            stats.fill((0, 0, 0, 0));
            for v in row * b..(row + 1) * b {
                let line = &frame[v * width * 3..(v + 1) * width * 3];
                for (col, st) in stats.iter_mut().enumerate() {
                    for px in line[col * b * 3..(col + 1) * b * 3].chunks_exact(3) {
                        let s = u64::from(px[0]) + u64::from(px[1]) + u64::from(px[2]);
                        st.0 += u32::from(self.green(px[0], px[1], px[2], threshold));
                        st.1 += u32::from(s < floor);
                        st.2 += s;
                        st.3 += s * s;
                    }
                }
            }
            for &(greens, dark, sum, sq) in &stats {
                let mean = sum as f64 / n;
                let var = (sq as f64 / n - mean * mean).max(0.0);
                let texture = if mean > 0.0 { var.sqrt() / mean } else { 0.0 };
                let damp = if self.params.min_texture > 0.0 {
                    (texture / f64::from(self.params.min_texture)).min(1.0)
                } else {
                    1.0
                };
                let score = (f64::from(greens) / n * damp) as f32;
                let lit = f64::from(dark) * 2.0 <= n;
                blocks.push(Block {
                    grass: lit && score >= self.params.min_green_fraction,
                    lit,
                    score,
                });
            }
        }
        Ok(BlockGrid {
            cols: self.cols,
            rows: self.rows,
            block_px: self.params.block_px,
            blocks,
        })
    }

    /// The lawn's edges in `frame` (RGB24, top row first): one observation
    /// per column of blocks that sees ground.
    pub fn detect(&self, frame: &[u8]) -> Result<LawnEdges, FrameError> {
        let grid = self.classify(frame)?;
        let mut edges = LawnEdges::default();
        let mut raw = Vec::with_capacity(self.rows);
        for (col, column) in self.columns.iter().enumerate() {
            if column.visible == 0 {
                continue;
            }
            // Bottom (near) up (far), as far as the ground is seen and lit.
            raw.clear();
            raw.extend(
                (0..column.visible)
                    .map(|k| grid.blocks[(self.rows - 1 - k) * self.cols + col])
                    .take_while(|block| block.lit)
                    .map(|block| block.grass),
            );
            if raw.is_empty() {
                continue;
            }
            if let Some(o) = self.read_column(frame, col, column, &raw) {
                edges.push(o);
            }
        }
        Ok(edges)
    }

    /// One column's observation from its blocks' calls `raw`, bottom up.
    fn read_column(
        &self,
        frame: &[u8],
        col: usize,
        column: &Column,
        raw: &[bool],
    ) -> Option<EdgeObservation> {
        let n = raw.len();
        let labels: Vec<bool> = (0..n)
            .map(|k| {
                let below = raw[k.saturating_sub(1)];
                let above = raw[(k + 1).min(n - 1)];
                // The majority of three.
                u8::from(below) + u8::from(raw[k]) + u8::from(above) >= 2
            })
            .collect();
        let observe = |(x, y): (f64, f64), confidence: f64, kind: EdgeKind| EdgeObservation {
            bearing_rad: y.atan2(x) as f32,
            range_m: x.hypot(y) as f32,
            confidence: confidence.clamp(0.0, 1.0) as f32,
            kind: kind.code(),
        };
        let run_of =
            |from: usize, grass: bool| labels[from..].iter().take_while(|&&l| l == grass).count();
        let agree = |range: std::ops::Range<usize>, grass: bool| {
            raw[range].iter().filter(|&&l| l == grass).count()
        };
        if !labels[0] {
            let run = run_of(0, false);
            let confidence = agree(0..run, false) as f64 / run as f64;
            return Some(observe(column.near, confidence, EdgeKind::NotLawn));
        }
        let need = self.params.edge_run_blocks as usize;
        // How far up the lawn is known to go, blocks.
        let mut lawn = n;
        let mut k = 1;
        while k < n {
            if labels[k] {
                k += 1;
                continue;
            }
            let run = run_of(k, false);
            let covers = column.edges_m[k + run] - column.edges_m[k];
            let short = run < need || covers < f64::from(self.params.min_edge_run_m);
            if short && k + run < n {
                // Grass again beyond: a blemish, not the lawn's end.
                k += run;
                continue;
            }
            if run < need {
                // Too short to tell, cut off by the end of what is seen:
                // the lawn goes on at least to here.
                lawn = k;
                break;
            }
            let (v_edge, sharpness) = self.refine(frame, col, k);
            let point = self
                .camera
                .pixel_to_ground(column.u, v_edge)
                .or_else(|| self.camera.ray_to_ground(column.u, v_edge))?;
            let agreement =
                (agree(0..k, true) + agree(k..k + run, false)) as f64 / (k + run) as f64;
            return Some(observe(point, agreement * sharpness, EdgeKind::Edge));
        }
        // The farthest lawn: the top row of its top block.
        let b = f64::from(self.params.block_px);
        let top = (self.rows - lawn) as f64 * b + 0.5;
        let far = self
            .camera
            .pixel_to_ground(column.u, top)
            .unwrap_or(column.near);
        let confidence = agree(0..lawn, true) as f64 / lawn as f64;
        Some(observe(far, confidence, EdgeKind::LawnBeyond))
    }

    /// The image row (a boundary between pixel rows, from the top) where the
    /// lawn ends in column `col` between block `k - 1` (grass) and block `k`
    /// (not), counted from the bottom; and how sharp the step is, 0 to 1.
    fn refine(&self, frame: &[u8], col: usize, k: usize) -> (f64, f64) {
        let b = self.params.block_px as usize;
        let width = self.camera.width as usize;
        let threshold = self.threshold();
        // From the top of block k down to the bottom of block k - 1.
        let top = (self.rows - 1 - k) * b;
        let mut share = vec![0.0f64; 2 * b];
        for (i, s) in share.iter_mut().enumerate() {
            let v = top + i;
            let line = &frame[(v * width + col * b) * 3..(v * width + (col + 1) * b) * 3];
            let greens = line
                .chunks_exact(3)
                .filter(|px| self.green(px[0], px[1], px[2], threshold))
                .count();
            *s = greens as f64 / b as f64;
        }
        // The best step: rows above the split not grass, rows below grass.
        // cost(split) = sum of grass above + sum of non-grass below.
        let mut cost: f64 = share.iter().map(|s| 1.0 - s).sum();
        let mut best = (cost, 0usize);
        for (i, s) in share.iter().enumerate() {
            cost += s - (1.0 - s);
            if cost < best.0 {
                best = (cost, i + 1);
            }
        }
        let sharpness = (1.0 - 2.0 * best.0 / share.len() as f64).clamp(0.0, 1.0);
        ((top + best.1) as f64, sharpness)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: CameraModel = CameraModel::PI_CAMERA;

    /// A frame whose rows below `edge_row` (from the top) are grass and
    /// above are grey, with some texture.
    fn step_frame(edge_row: usize) -> Vec<u8> {
        let mut f = vec![0u8; CAM.frame_len()];
        for (i, px) in f.chunks_exact_mut(3).enumerate() {
            let (u, v) = (i % 320, i / 320);
            let m = 0.7 + 0.6 * (((u * 7 + v * 13) % 11) as f64 / 10.0);
            let c = if v >= edge_row {
                [50.0, 110.0, 30.0]
            } else {
                [120.0, 118.0, 112.0]
            };
            for k in 0..3 {
                px[k] = (c[k] * m).min(255.0) as u8;
            }
        }
        f
    }

    #[test]
    fn a_sharp_step_is_found_to_the_row() {
        let det = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
        for edge_row in [45, 100, 123, 180] {
            let edges = det.detect(&step_frame(edge_row)).expect("frame");
            assert_eq!(edges.len(), 40);
            for o in edges.as_slice() {
                assert_eq!(o.edge_kind(), Some(EdgeKind::Edge), "{edge_row}");
                let (x, y) = (
                    f64::from(o.range_m) * f64::from(o.bearing_rad).cos(),
                    f64::from(o.range_m) * f64::from(o.bearing_rad).sin(),
                );
                let (_, v) = CAM.ground_to_pixel(x, y).expect("in the image");
                assert!((v - edge_row as f64).abs() < 1e-3, "{edge_row}: {v}");
                assert!(o.confidence > 0.9, "{}", o.confidence);
            }
        }
    }

    #[test]
    fn all_grass_and_no_grass() {
        let det = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
        let grass = det.detect(&step_frame(0)).expect("frame");
        assert!(grass
            .as_slice()
            .iter()
            .all(|o| o.edge_kind() == Some(EdgeKind::LawnBeyond) && o.range_m > 1.5));
        let none = det.detect(&step_frame(240)).expect("frame");
        assert!(none
            .as_slice()
            .iter()
            .all(|o| o.edge_kind() == Some(EdgeKind::NotLawn) && o.range_m < 0.5));
    }

    #[test]
    fn a_single_wrong_block_is_filtered_out() {
        let det = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
        let mut f = step_frame(0);
        // A grey block in column 5, the 10th block from the bottom.
        for v in 160..168 {
            for u in 40..48 {
                let i = (v * 320 + u) * 3;
                f[i..i + 3].copy_from_slice(&[120, 118, 112]);
            }
        }
        let grid = det.classify(&f).expect("frame");
        assert_eq!(grid.get(5, 20).map(|b| b.grass), Some(false));
        let edges = det.detect(&f).expect("frame");
        assert_eq!(edges.as_slice()[5].edge_kind(), Some(EdgeKind::LawnBeyond));
    }

    #[test]
    fn codes_and_the_edges_container() {
        for code in 0..=255u8 {
            match EdgeKind::from_code(code) {
                Some(k) => assert_eq!(k.code(), code),
                None => assert!(code == 0 || code > 3),
            }
        }
        let o = EdgeObservation {
            kind: EdgeKind::Edge.code(),
            ..EdgeObservation::default()
        };
        let mut edges = LawnEdges::from_slice(&[o; 50]);
        assert_eq!(edges.len(), MAX_EDGE_COLUMNS);
        assert!(!edges.push(o));
        assert!(LawnEdges::default().is_empty());
        assert_eq!(EdgeObservation::default().edge_kind(), None);
    }

    #[test]
    fn bad_settings_are_refused() {
        let p = DetectorParams::default();
        for bad in [
            DetectorParams { block_px: 0, ..p },
            DetectorParams { block_px: 4, ..p },
            DetectorParams {
                min_pixel_exg: f32::NAN,
                ..p
            },
            DetectorParams {
                min_green_fraction: 1.5,
                ..p
            },
            DetectorParams {
                edge_run_blocks: 0,
                ..p
            },
        ] {
            assert!(EdgeDetector::new(CAM, bad).is_err(), "{bad:?}");
        }
    }
}
