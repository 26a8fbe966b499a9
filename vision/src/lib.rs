//! The robot's camera and what it makes of the lawn: the simulated camera
//! and the lawn-edge detector, and the geometry both share.
//!
//! The robot carries a camera looking forward and down at the ground in
//! front of it. In simulation the simulator renders what it would see from
//! the true pose; on every robot, simulated or real, the lawn-edge
//! detector turns each frame into edge observations (how far the lawn goes
//! in each direction) that the localizer weighs against the zones'
//! outlines.
//!
//! Sans-IO like every core of the project: frames, poses and conditions go
//! in as values, frames and observations come out; no thread, no clock, no
//! port. The simulator (rendering into an iceoryx2 sample) and the
//! localizer (detecting in the frames it reads) own the I/O.
//!
//! - [`ground`]: what lies on the ground, [`GroundRaster`], a garden as a
//!   raster of [`Ground`] kinds (lawn, paving, bed, water, wall, verge),
//!   and its lawn as a [`tankerino_map::GridMap`] for the localizer's
//!   lawn-edge distance field.
//! - [`camera`]: [`CameraModel`], the pinhole camera's mounting and
//!   field of view (the Pi camera v2 by default, [`CameraModel::PI_CAMERA`]),
//!   from pixel to ground point in the robot's frame and back.
//! - [`render`]: [`Renderer`], the simulated camera: RGB24 frames of the
//!   ground from a pose under [`Conditions`] (sun, cloud, wet grass), with
//!   the trouble a real camera has: texture, shadows, glare, blemishes on
//!   the lawn, sensor noise and auto-exposure.
//! - [`detect`]: [`EdgeDetector`], the lawn-edge detector: blocks of the
//!   frame classified as grass or not by their excess green and texture,
//!   then one [`EdgeObservation`] per block column: where the lawn ends,
//!   that it goes on beyond what the camera sees, or that there is no lawn
//!   ahead.
//!
//! Frames (REP 103 as everywhere): the world's x east, y north, yaw
//! counter-clockwise, metres and radians; the robot's frame x forward, y
//! left, its origin the centre of the wheel axle. Images: `u` the column
//! from the left, `v` the row from the top, a pixel's centre at `+0.5`;
//! frames RGB24, row-major, top row first.

pub mod camera;
pub mod detect;
pub mod ground;
pub mod render;

pub use camera::{CameraError, CameraModel, FrameError};
pub use detect::{
    Block, BlockGrid, DetectorError, DetectorParams, EdgeDetector, EdgeKind, EdgeObservation,
    LawnEdges, MAX_EDGE_COLUMNS,
};
pub use ground::{Ground, GroundError, GroundRaster, MAX_RASTER_CELLS, RASTER_MARGIN_M};
pub use render::{Conditions, Renderer};
