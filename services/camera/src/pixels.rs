//! Pixel conversion (sans-IO): a captured frame in the camera's layout,
//! YUYV or RGB24, to the RGB24 frame of [`OUT_WIDTH`] x [`OUT_HEIGHT`]
//! that the lawn-edge detector reads.
//!
//! YUYV is YUV 4:2:2, two pixels in four bytes (`Y0 U Y1 V`), converted
//! with the BT.601 limited-range matrix (Y from 16 to 235, chroma from 16
//! to 240 around 128), as UVC webcams and the Pi camera's V4L2 driver send
//! it. A frame larger than the detector's is shrunk by a box filter: each
//! output pixel is the mean of a `factor` x `factor` block, so the frame
//! must be a whole multiple of the output in both directions (640 x 480 is
//! twice, 1280 x 960 four times); any other size is refused with
//! [`ConvertError::NotAMultiple`]. Rows may carry padding past their
//! pixels (the driver's bytes per line); it is skipped.
//!
//! A [`Converter`] is made once per negotiated format and checks it; its
//! [`Converter::convert`] checks the lengths of both buffers before it
//! writes a byte, so a short or truncated buffer is an error, never a
//! panic or a half-written frame.

use tankerino_vision::CameraModel;

/// Width of the frames the detector reads, pixels.
pub const OUT_WIDTH: u32 = CameraModel::PI_CAMERA.width;
/// Height of the frames the detector reads, pixels.
pub const OUT_HEIGHT: u32 = CameraModel::PI_CAMERA.height;
/// Bytes of one output frame (RGB24).
pub const OUT_LEN: usize = OUT_WIDTH as usize * OUT_HEIGHT as usize * 3;

/// How a captured frame's pixels are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// YUV 4:2:2 packed, `Y0 U Y1 V` for each two pixels (V4L2's `YUYV`).
    Yuyv,
    /// Red, green, blue, a byte each (V4L2's `RGB3`).
    Rgb24,
}

impl Layout {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Layout::Yuyv => 2,
            Layout::Rgb24 => 3,
        }
    }

    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            Layout::Yuyv => *b"YUYV",
            Layout::Rgb24 => *b"RGB3",
        }
    }

    /// The layout of a V4L2 four-character code this service reads.
    pub fn from_fourcc(code: [u8; 4]) -> Option<Self> {
        match &code {
            b"YUYV" => Some(Layout::Yuyv),
            b"RGB3" => Some(Layout::Rgb24),
            _ => None,
        }
    }
}

/// The format of the captured frames, as the driver settled it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SourceFormat {
    /// The pixels' layout.
    pub layout: Layout,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes from one row's start to the next's; 0 for rows without
    /// padding (`width` times the bytes per pixel).
    pub stride: u32,
}

/// Why a frame cannot be converted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    /// The frame's size is not a whole multiple of the detector's.
    #[error("a {width} x {height} frame is not a whole multiple of {OUT_WIDTH} x {OUT_HEIGHT}")]
    NotAMultiple {
        /// The frame's width.
        width: u32,
        /// The frame's height.
        height: u32,
    },
    /// The rows are said to be shorter than their pixels.
    #[error("rows of {stride} bytes cannot hold {width} pixels of {bytes_per_pixel} bytes")]
    StrideTooShort {
        /// Bytes per row, as the driver said.
        stride: u32,
        /// The frame's width.
        width: u32,
        /// Bytes per pixel of the layout.
        bytes_per_pixel: usize,
    },
    /// The captured buffer is shorter than the frame.
    #[error("a frame needs {needed} bytes, the buffer holds {got}")]
    ShortBuffer {
        /// Bytes the frame needs.
        needed: usize,
        /// Bytes the buffer holds.
        got: usize,
    },
    /// The output is not one frame of the detector's size.
    #[error("the output must be {needed} bytes, not {got}")]
    OutputLength {
        /// [`OUT_LEN`].
        needed: usize,
        /// The output's length.
        got: usize,
    },
}

/// One pixel of BT.601 limited-range YUV as RGB (integer arithmetic,
/// rounded, clamped to 0..=255): Y 16 is black, Y 235 white, chroma 128
/// grey.
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = 298 * (i32::from(y) - 16);
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let clamp = |x: i32| (x >> 8).clamp(0, 255) as u8;
    [
        clamp(c + 409 * e + 128),
        clamp(c - 100 * d - 208 * e + 128),
        clamp(c + 516 * d + 128),
    ]
}

/// How many times a frame of `width` x `height` is the detector's in
/// both directions; `None` when it is not a whole multiple (or empty).
pub fn shrink_factor(width: u32, height: u32) -> Option<u32> {
    let whole = width > 0
        && width.is_multiple_of(OUT_WIDTH)
        && height.is_multiple_of(OUT_HEIGHT)
        && width / OUT_WIDTH == height / OUT_HEIGHT;
    whole.then_some(width / OUT_WIDTH)
}

/// Converts frames of one [`SourceFormat`] to the detector's RGB24 frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Converter {
    source: SourceFormat,
    /// Source pixels per output pixel along each axis.
    factor: usize,
    /// Bytes per source row.
    stride: usize,
}

impl Converter {
    /// A converter of frames in `source`, refused when the size is not a
    /// whole multiple of [`OUT_WIDTH`] x [`OUT_HEIGHT`] (the same in both
    /// directions) or the rows are too short for their pixels.
    pub fn new(source: SourceFormat) -> Result<Self, ConvertError> {
        let not_a_multiple = ConvertError::NotAMultiple {
            width: source.width,
            height: source.height,
        };
        let Some(factor) = shrink_factor(source.width, source.height) else {
            return Err(not_a_multiple);
        };
        let bpp = source.layout.bytes_per_pixel();
        let row = source.width as usize * bpp;
        let stride = if source.stride == 0 {
            row
        } else {
            source.stride as usize
        };
        if stride < row {
            return Err(ConvertError::StrideTooShort {
                stride: source.stride,
                width: source.width,
                bytes_per_pixel: bpp,
            });
        }
        Ok(Self {
            source,
            factor: factor as usize,
            stride,
        })
    }

    /// The format it converts.
    pub fn source(&self) -> SourceFormat {
        self.source
    }

    /// Source pixels per output pixel along each axis (1 for a frame of
    /// the detector's size).
    pub fn factor(&self) -> u32 {
        self.factor as u32
    }

    /// The fewest bytes a captured buffer must hold: every row but the
    /// last with its padding, the last without.
    pub fn needed_len(&self) -> usize {
        let rows = self.source.height as usize;
        let row = self.source.width as usize * self.source.layout.bytes_per_pixel();
        self.stride * (rows - 1) + row
    }

    /// Checks that a captured buffer of `len` bytes holds a whole frame.
    pub fn check(&self, len: usize) -> Result<(), ConvertError> {
        let needed = self.needed_len();
        if len < needed {
            return Err(ConvertError::ShortBuffer { needed, got: len });
        }
        Ok(())
    }

    /// Converts the captured frame `data` into `out`, [`OUT_LEN`] bytes of
    /// RGB24. Both lengths are checked before anything is written.
    pub fn convert(&self, data: &[u8], out: &mut [u8]) -> Result<(), ConvertError> {
        self.check(data.len())?;
        if out.len() != OUT_LEN {
            return Err(ConvertError::OutputLength {
                needed: OUT_LEN,
                got: out.len(),
            });
        }
        match self.source.layout {
            Layout::Yuyv => self.box_filter(out, |sums, x, y| {
                // The pair's four bytes: Y0 U Y1 V.
                let pair = y * self.stride + (x / 2) * 4;
                sums[0] += u32::from(data[pair + (x & 1) * 2]);
                sums[1] += u32::from(data[pair + 1]);
                sums[2] += u32::from(data[pair + 3]);
            }),
            Layout::Rgb24 => self.box_filter(out, |sums, x, y| {
                let at = y * self.stride + x * 3;
                for (s, b) in sums.iter_mut().zip(&data[at..at + 3]) {
                    *s += u32::from(*b);
                }
            }),
        }
        Ok(())
    }

    /// Writes each output pixel from the rounded mean of its block's
    /// channels, which `add` sums for source pixel (x, y); YUV means are
    /// converted to RGB (the conversion is affine, so the mean of the YUV
    /// is the mean of the RGB, up to clamping).
    fn box_filter(&self, out: &mut [u8], mut add: impl FnMut(&mut [u32; 3], usize, usize)) {
        let k = self.factor;
        let n = (k * k) as u32;
        let yuv = self.source.layout == Layout::Yuyv;
        for (oy, row) in out.chunks_exact_mut(OUT_WIDTH as usize * 3).enumerate() {
            for (ox, px) in row.chunks_exact_mut(3).enumerate() {
                let mut sums = [0u32; 3];
                for y in oy * k..(oy + 1) * k {
                    for x in ox * k..(ox + 1) * k {
                        add(&mut sums, x, y);
                    }
                }
                let mean = sums.map(|s| ((s + n / 2) / n) as u8);
                let rgb = if yuv {
                    yuv_to_rgb(mean[0], mean[1], mean[2])
                } else {
                    mean
                };
                px.copy_from_slice(&rgb);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = OUT_WIDTH as usize;
    const H: usize = OUT_HEIGHT as usize;

    /// A packed YUYV frame of `width` x `height` whose pixel (x, y) is
    /// `yuv(x, y)`; each pair takes its left pixel's chroma.
    fn yuyv(width: usize, height: usize, yuv: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        let mut f = Vec::with_capacity(width * height * 2);
        for y in 0..height {
            for x in (0..width).step_by(2) {
                let [y0, u, v] = yuv(x, y);
                let [y1, _, _] = yuv(x + 1, y);
                f.extend_from_slice(&[y0, u, y1, v]);
            }
        }
        f
    }

    fn source(layout: Layout, width: usize, height: usize) -> SourceFormat {
        SourceFormat {
            layout,
            width: width as u32,
            height: height as u32,
            stride: 0,
        }
    }

    fn converted(src: SourceFormat, data: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; OUT_LEN];
        Converter::new(src)
            .unwrap()
            .convert(data, &mut out)
            .unwrap();
        out
    }

    fn pixel(out: &[u8], x: usize, y: usize) -> [u8; 3] {
        let i = (y * W + x) * 3;
        [out[i], out[i + 1], out[i + 2]]
    }

    #[test]
    fn bt601_limited_range_white_black_grey_and_red() {
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(126, 128, 128), [128, 128, 128]);
        // BT.601's pure red (Y 81, Cb 90, Cr 240) and pure blue.
        assert_eq!(yuv_to_rgb(81, 90, 240), [255, 0, 0]);
        assert_eq!(yuv_to_rgb(41, 240, 110), [0, 0, 255]);
        // Out of the legal range: clamped, not wrapped.
        assert_eq!(yuv_to_rgb(255, 128, 128), [255, 255, 255]);
        assert_eq!(yuv_to_rgb(0, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(255, 255, 255)[0], 255);
        assert_eq!(yuv_to_rgb(0, 0, 0)[0], 0);
    }

    #[test]
    fn a_yuyv_frame_of_the_detectors_size_converts_pixel_by_pixel() {
        // Grey, with a red patch at (10..14, 20..22).
        let frame = yuyv(W, H, |x, y| {
            if (10..14).contains(&x) && (20..22).contains(&y) {
                [81, 90, 240]
            } else {
                [126, 128, 128]
            }
        });
        let out = converted(source(Layout::Yuyv, W, H), &frame);
        assert_eq!(pixel(&out, 10, 20), [255, 0, 0]);
        assert_eq!(pixel(&out, 13, 21), [255, 0, 0]);
        assert_eq!(pixel(&out, 9, 20), [128, 128, 128]);
        assert_eq!(pixel(&out, 14, 21), [128, 128, 128]);
        assert_eq!(pixel(&out, 10, 22), [128, 128, 128]);
        let red = out.chunks_exact(3).filter(|p| *p == [255, 0, 0]).count();
        assert_eq!(red, 8);
        // All white, all black.
        let white = converted(
            source(Layout::Yuyv, W, H),
            &yuyv(W, H, |_, _| [235, 128, 128]),
        );
        assert!(white.iter().all(|&b| b == 255));
        let black = converted(
            source(Layout::Yuyv, W, H),
            &yuyv(W, H, |_, _| [16, 128, 128]),
        );
        assert!(black.iter().all(|&b| b == 0));
    }

    #[test]
    fn rgb24_of_the_detectors_size_passes_through_unchanged() {
        let frame: Vec<u8> = (0..OUT_LEN).map(|i| (i * 7 % 251) as u8).collect();
        assert_eq!(converted(source(Layout::Rgb24, W, H), &frame), frame);
    }

    #[test]
    fn a_vga_frame_is_shrunk_by_the_mean_of_each_two_by_two_block() {
        // Black and white columns: every block is two of each, mid grey.
        let stripes: Vec<u8> = (0..2 * W * 2 * H)
            .flat_map(|i| {
                let v = if i % 2 == 0 { 0 } else { 255 };
                [v, v, v]
            })
            .collect();
        let c = Converter::new(source(Layout::Rgb24, 2 * W, 2 * H)).unwrap();
        assert_eq!(c.factor(), 2);
        let mut out = vec![0u8; OUT_LEN];
        c.convert(&stripes, &mut out).unwrap();
        assert!(out.iter().all(|&b| b == 128), "(0 + 255) / 2 rounded");
        // A red 2 x 2 block at output pixel (5, 7) in a white YUYV frame,
        // and a block only half red beside it.
        let frame = yuyv(2 * W, 2 * H, |x, y| {
            let red =
                (10..12).contains(&x) && (14..16).contains(&y) || (12..14).contains(&x) && y == 14;
            if red {
                [81, 90, 240]
            } else {
                [235, 128, 128]
            }
        });
        let out = converted(source(Layout::Yuyv, 2 * W, 2 * H), &frame);
        assert_eq!(pixel(&out, 5, 7), [255, 0, 0]);
        assert_eq!(pixel(&out, 4, 7), [255, 255, 255]);
        assert_eq!(pixel(&out, 5, 8), [255, 255, 255]);
        let [r, g, b] = pixel(&out, 6, 7);
        assert_eq!(r, 255);
        assert!(
            (120..=135).contains(&g) && (120..=135).contains(&b),
            "pink: {g} {b}"
        );
    }

    #[test]
    fn padding_at_the_end_of_each_row_is_skipped() {
        let packed = yuyv(W, H, |x, y| [(16 + (x + y) % 200) as u8, 128, 128]);
        let stride = W * 2 + 60;
        let mut padded = vec![0xAA; stride * H];
        for (row, src) in padded.chunks_mut(stride).zip(packed.chunks(W * 2)) {
            row[..W * 2].copy_from_slice(src);
        }
        // The last row needs no padding.
        padded.truncate(stride * (H - 1) + W * 2);
        let src = SourceFormat {
            stride: stride as u32,
            ..source(Layout::Yuyv, W, H)
        };
        assert_eq!(
            converted(src, &padded),
            converted(source(Layout::Yuyv, W, H), &packed)
        );
    }

    #[test]
    fn sizes_that_are_not_a_whole_multiple_are_refused() {
        for (w, h) in [
            (800, 600),
            (640, 360),
            (480, 240),
            (320, 480),
            (0, 0),
            (160, 120),
        ] {
            assert_eq!(
                Converter::new(source(Layout::Yuyv, w, h)),
                Err(ConvertError::NotAMultiple {
                    width: w as u32,
                    height: h as u32
                }),
                "{w} x {h}"
            );
        }
        assert!(Converter::new(source(Layout::Yuyv, 1280, 960)).is_ok());
        let narrow = SourceFormat {
            stride: 320,
            ..source(Layout::Yuyv, W, H)
        };
        assert!(matches!(
            Converter::new(narrow),
            Err(ConvertError::StrideTooShort { stride: 320, .. })
        ));
    }

    #[test]
    fn a_short_buffer_or_output_is_an_error_and_nothing_is_written() {
        let c = Converter::new(source(Layout::Yuyv, W, H)).unwrap();
        let frame = yuyv(W, H, |_, _| [235, 128, 128]);
        let mut out = vec![7u8; OUT_LEN];
        assert_eq!(
            c.convert(&frame[..frame.len() - 1], &mut out),
            Err(ConvertError::ShortBuffer {
                needed: W * H * 2,
                got: W * H * 2 - 1
            })
        );
        assert_eq!(
            c.convert(&[], &mut out),
            Err(ConvertError::ShortBuffer {
                needed: W * H * 2,
                got: 0
            })
        );
        assert!(out.iter().all(|&b| b == 7), "untouched");
        let mut small = vec![0u8; OUT_LEN - 3];
        assert_eq!(
            c.convert(&frame, &mut small),
            Err(ConvertError::OutputLength {
                needed: OUT_LEN,
                got: OUT_LEN - 3
            })
        );
        // A longer buffer (a driver's page-rounded one) is fine.
        let mut long = frame.clone();
        long.extend_from_slice(&[0; 4096]);
        c.convert(&long, &mut out).unwrap();
        assert!(out.iter().all(|&b| b == 255));
    }

    #[test]
    fn fourcc_codes_round_trip() {
        for l in [Layout::Yuyv, Layout::Rgb24] {
            assert_eq!(Layout::from_fourcc(l.fourcc()), Some(l));
        }
        assert_eq!(Layout::from_fourcc(*b"MJPG"), None);
    }
}
