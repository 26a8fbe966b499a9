//! The robot's camera service: frames from a USB or Pi camera through
//! V4L2, published on [`names::CAMERA_FRAMES`] as the lawn-edge detector in
//! the localizer reads them, 320 x 240 RGB24, each stamped with the board's
//! time of the last sensor report before it. In simulation the simulator
//! renders those frames instead and this service does not run; on the
//! robot `tankerino run` starts it when `tankerino.toml` has a `[camera]`
//! section.
//!
//! The cores are sans-IO and tested on their own:
//! - [`pixels`]: YUYV (BT.601 limited range) or RGB24 to RGB24, shrunk by
//!   a box filter from a whole multiple of the detector's size (640 x 480,
//!   say); any other size, or a short buffer, is a typed error.
//! - [`stamp`]: the newest report's board time for each frame, numbered;
//!   no frame is stamped before a first report, nor with a stale one.
//! - [`device::choose_layout`] and [`device::choose_size`]: what to ask of
//!   the driver.
//!
//! The shell is [`device::Capture`] (the V4L2 device through the pure-Rust
//! `linuxvideo`: format negotiation, mmap streaming, non-blocking dequeue)
//! and [`service::run`] (the WaitSet loop on the device's descriptor, the
//! sensor reports and the heartbeat). A missing or unusable device is
//! said once in the log and tried again every few seconds while the
//! service keeps beating: a robot without its camera mows on.
//!
//! What is not tested here: a real capture. The machines this repository
//! is built and tested on have no `/dev/video*` and no `v4l2loopback`; the
//! tests cover the conversions, the stamps, the choices, the refusal of a
//! device that is not there or is no video device, and (in the root
//! package's `tests/camera_device.rs`) the service process living on, and
//! stopping cleanly, without its camera, alone and under `tankerino run`.
//!
//! [`names::CAMERA_FRAMES`]: tankerino_ipc_types::names::CAMERA_FRAMES

pub mod device;
pub mod pixels;
pub mod service;
pub mod stamp;

/// The service's name: its iceoryx2 node, its heartbeats (one of
/// [`tankerino_ipc_types::SERVICE_NAMES`]) and `tankerino service camera`.
pub const NODE_NAME: &str = "camera";

/// What the service did with the frames it captured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frames published.
    pub published: u64,
    /// Frames dropped: no sensor report yet to stamp them with, or none
    /// for [`stamp::MAX_STAMP_AGE`].
    pub dropped: u64,
    /// Frames refused: a buffer shorter than the frame, or marked corrupt
    /// by the driver.
    pub refused: u64,
}

impl std::fmt::Display for Counts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} published, {} dropped (no fresh sensor report), {} refused (bad buffer)",
            self.published, self.dropped, self.refused
        )
    }
}
