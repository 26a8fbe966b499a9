//! The V4L2 capture device, through `linuxvideo` (plain ioctls on the
//! device node, no C library): opening it, settling a format the
//! [`Converter`] takes, mmap streaming, and taking the frames the driver
//! has filled without ever blocking.
//!
//! What to ask the driver for is decided by [`choose_layout`] and
//! [`choose_size`], which are sans-IO and tested; the rest is the thin
//! part that needs a real camera, which this repository's CI machines do
//! not have (no `/dev/video*`, no `v4l2loopback`).

use std::io;
use std::os::fd::{AsFd, AsRawFd, RawFd};
use std::path::{Path, PathBuf};

use linuxvideo::format::{FrameSizes, PixFormat, PixelFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, BufTypes, Device, Fract};
use nix::fcntl::{fcntl, FcntlArg, OFlag};

use crate::pixels::{
    shrink_factor, ConvertError, Converter, Layout, SourceFormat, OUT_HEIGHT, OUT_WIDTH,
};

/// The frame interval asked of the driver: four frames a second, the
/// simulated camera's rate (the driver picks the nearest it has; the
/// detector reads only the newest frame in any case).
pub const FRAME_INTERVAL: (u32, u32) = (1, 4);

/// Why the camera cannot be used; each names the device.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The device node is not there (the camera unplugged, another name).
    #[error("camera device {} is missing: {source}", path.display())]
    Missing {
        /// The device's path.
        path: PathBuf,
        /// What opening it said.
        source: io::Error,
    },
    /// The node is there but could not be opened (permissions, busy).
    #[error("cannot open camera device {}: {source}", path.display())]
    Open {
        /// The device's path.
        path: PathBuf,
        /// What opening it said.
        source: io::Error,
    },
    /// The node opens but answers no V4L2 request (`/dev/null`, a serial
    /// port).
    #[error("{} is not a V4L2 device: {source}", path.display())]
    NotV4l2 {
        /// The device's path.
        path: PathBuf,
        /// What the first V4L2 request said.
        source: io::Error,
    },
    /// The device captures no single-plane video.
    #[error("{} is not a video capture device", path.display())]
    NotCapture {
        /// The device's path.
        path: PathBuf,
    },
    /// The device offers neither layout the converter reads.
    #[error("{} offers neither YUYV nor RGB3 (it offers: {offered})", path.display())]
    NoLayout {
        /// The device's path.
        path: PathBuf,
        /// The four-character codes it offers.
        offered: String,
    },
    /// The driver refused the format, or settled on one the converter
    /// cannot read.
    #[error("{}: {what}: {source}", path.display())]
    Negotiate {
        /// The device's path.
        path: PathBuf,
        /// What was asked.
        what: &'static str,
        /// What the driver said.
        source: io::Error,
    },
    /// The driver settled on a size the converter refuses.
    #[error("{}: {source}", path.display())]
    Size {
        /// The device's path.
        path: PathBuf,
        /// Why the size does not do.
        source: ConvertError,
    },
    /// The V4L2 library gave up on the driver's answers (it panicked on
    /// one it did not expect; the panic's message is on stderr).
    #[error("{}: the driver's answers made the V4L2 library give up", path.display())]
    Driver {
        /// The device's path.
        path: PathBuf,
    },
}

impl DeviceError {
    /// Whether the device node is simply not there.
    pub fn is_missing(&self) -> bool {
        matches!(self, DeviceError::Missing { .. })
    }
}

/// The layout to ask for among the four-character codes a device offers:
/// RGB3 where the driver makes it (the Pi camera's: no conversion here,
/// and the driver knows its colours), else YUYV (every UVC webcam's).
pub fn choose_layout(offered: &[[u8; 4]]) -> Option<Layout> {
    [Layout::Rgb24, Layout::Yuyv]
        .into_iter()
        .find(|l| offered.contains(&l.fourcc()))
}

/// The size to ask for among a device's discrete frame sizes: the
/// smallest whole multiple of the detector's (320 x 240, else 640 x 480,
/// ...), so that the least is captured and shrunk; `None` when none of
/// them is one. A device with ranges of sizes is asked for the detector's.
pub fn choose_size(discrete: &[(u32, u32)]) -> Option<(u32, u32)> {
    discrete
        .iter()
        .copied()
        .filter(|&(w, h)| shrink_factor(w, h).is_some())
        .min_by_key(|&(w, _)| w)
}

/// The four-character code as text.
fn fourcc_text(code: [u8; 4]) -> String {
    code.iter()
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                char::from(b)
            } else {
                '?'
            }
        })
        .collect()
}

/// A streaming capture: the device's mmap buffers queued with the driver,
/// and the converter of its frames.
pub struct Capture {
    path: PathBuf,
    stream: ReadStream,
    converter: Converter,
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("path", &self.path)
            .field("converter", &self.converter)
            .finish_non_exhaustive()
    }
}

impl Capture {
    /// Opens the device at `path`, settles a layout and size the
    /// converter takes, and starts mmap streaming, non-blocking. A panic
    /// of the library on a driver's unexpected answer (it has a few
    /// `unreachable!`s) is an error here, not the end of the service.
    pub fn open(path: &Path) -> Result<Self, DeviceError> {
        std::panic::catch_unwind(|| Self::open_unguarded(path)).unwrap_or_else(|_| {
            Err(DeviceError::Driver {
                path: path.to_path_buf(),
            })
        })
    }

    fn open_unguarded(path: &Path) -> Result<Self, DeviceError> {
        let path_buf = path.to_path_buf();
        let device = Device::open(path).map_err(|source| {
            if source.kind() == io::ErrorKind::NotFound {
                DeviceError::Missing {
                    path: path_buf.clone(),
                    source,
                }
            } else if source.raw_os_error() == Some(nix::libc::ENOTTY) {
                DeviceError::NotV4l2 {
                    path: path_buf.clone(),
                    source,
                }
            } else {
                DeviceError::Open {
                    path: path_buf.clone(),
                    source,
                }
            }
        })?;
        if !device
            .supported_buf_types()
            .contains(BufTypes::VIDEO_CAPTURE)
        {
            return Err(DeviceError::NotCapture { path: path_buf });
        }
        let offered: Vec<[u8; 4]> = device
            .formats(BufType::VIDEO_CAPTURE)
            .map_while(Result::ok)
            .map(|d| d.pixel_format().as_fourcc())
            .collect();
        let Some(layout) = choose_layout(&offered) else {
            return Err(DeviceError::NoLayout {
                path: path_buf,
                offered: offered
                    .iter()
                    .map(|c| fourcc_text(*c))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        let pixel_format = PixelFormat::from_fourcc(layout.fourcc());
        // Drivers that cannot list their sizes are asked for the detector's.
        let (width, height) = match device.frame_sizes(pixel_format) {
            Ok(FrameSizes::Discrete(sizes)) => {
                let sizes: Vec<(u32, u32)> =
                    sizes.iter().map(|s| (s.width(), s.height())).collect();
                choose_size(&sizes).unwrap_or((OUT_WIDTH, OUT_HEIGHT))
            }
            _ => (OUT_WIDTH, OUT_HEIGHT),
        };
        let negotiate = |what, source| DeviceError::Negotiate {
            path: path_buf.clone(),
            what,
            source,
        };
        let capture = device
            .video_capture(PixFormat::new(width, height, pixel_format))
            .map_err(|e| negotiate("setting the capture format", e))?;
        let settled = capture.format();
        let Some(layout) = Layout::from_fourcc(settled.pixel_format().as_fourcc()) else {
            return Err(DeviceError::NoLayout {
                path: path_buf,
                offered: format!(
                    "the driver settled on {}",
                    fourcc_text(settled.pixel_format().as_fourcc())
                ),
            });
        };
        let converter = Converter::new(SourceFormat {
            layout,
            width: settled.width(),
            height: settled.height(),
            stride: settled.bytes_per_line(),
        })
        .map_err(|source| DeviceError::Size {
            path: path_buf.clone(),
            source,
        })?;
        // Not every driver lets the rate be chosen: then it keeps its own.
        if let Err(e) = capture.set_frame_interval(Fract::new(FRAME_INTERVAL.0, FRAME_INTERVAL.1)) {
            tracing::debug!(device = %path.display(), "frame interval not set: {e}");
        }
        let stream = capture
            .into_stream()
            .map_err(|e| negotiate("starting the mmap stream", e))?;
        let flags = fcntl(stream.as_fd(), FcntlArg::F_GETFL)
            .map_err(|e| negotiate("reading the descriptor's flags", e.into()))?;
        fcntl(
            stream.as_fd(),
            FcntlArg::F_SETFL(OFlag::from_bits_retain(flags) | OFlag::O_NONBLOCK),
        )
        .map_err(|e| negotiate("making the descriptor non-blocking", e.into()))?;
        Ok(Self {
            path: path_buf,
            stream,
            converter,
        })
    }

    /// The device's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The converter of the settled format.
    pub fn converter(&self) -> &Converter {
        &self.converter
    }

    /// Takes the next filled buffer, if the driver has one, passes its
    /// bytes (the used part) to `f` and queues it again. `Ok(None)` when
    /// no buffer is filled yet; an error when the device failed (it was
    /// unplugged, say).
    pub fn next_frame<T>(&mut self, f: impl FnOnce(&[u8], bool) -> T) -> io::Result<Option<T>> {
        match self.stream.dequeue(|view| {
            let corrupt = view.is_error();
            Ok(f(&view, corrupt))
        }) {
            Ok(t) => Ok(Some(t)),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(None),
            Err(e) => Err(e),
        }
    }
}

impl AsRawFd for Capture {
    fn as_raw_fd(&self) -> RawFd {
        self.stream.as_raw_fd()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb3_is_preferred_then_yuyv_and_nothing_else_is_taken() {
        assert_eq!(
            choose_layout(&[*b"MJPG", *b"YUYV", *b"RGB3"]),
            Some(Layout::Rgb24)
        );
        assert_eq!(choose_layout(&[*b"MJPG", *b"YUYV"]), Some(Layout::Yuyv));
        assert_eq!(choose_layout(&[*b"MJPG", *b"NV12"]), None);
        assert_eq!(choose_layout(&[]), None);
    }

    #[test]
    fn the_smallest_whole_multiple_of_the_detectors_size_is_asked_for() {
        let webcam = [(1280, 720), (640, 480), (800, 600), (320, 240), (160, 120)];
        assert_eq!(choose_size(&webcam), Some((320, 240)));
        assert_eq!(
            choose_size(&[(1280, 960), (640, 480), (1920, 1080)]),
            Some((640, 480))
        );
        assert_eq!(choose_size(&[(1920, 1080), (1280, 720), (640, 360)]), None);
        assert_eq!(choose_size(&[(0, 0)]), None);
    }

    #[test]
    fn a_device_that_is_not_there_is_missing_and_says_its_path() {
        let path = Path::new("/nonexistent/tankerino-video9");
        let e = Capture::open(path).unwrap_err();
        assert!(e.is_missing(), "{e}");
        let text = e.to_string();
        assert!(
            text.contains("/nonexistent/tankerino-video9") && text.contains("missing"),
            "{text}"
        );
    }

    #[test]
    fn a_file_that_is_no_video_device_is_refused_with_its_reason() {
        // /dev/null opens, but answers no V4L2 ioctl.
        let e = Capture::open(Path::new("/dev/null")).unwrap_err();
        assert!(matches!(e, DeviceError::NotV4l2 { .. }), "{e}");
        assert!(
            e.to_string().contains("/dev/null is not a V4L2 device"),
            "{e}"
        );
        assert_eq!(fourcc_text(*b"YU\x00V"), "YU?V");
    }
}
