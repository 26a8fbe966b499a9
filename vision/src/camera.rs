//! The camera's geometry: a pinhole camera on the robot, looking forward
//! and pitched down at flat ground, and the frames it gives.
//!
//! The camera sits [`CameraModel::forward_m`] ahead of the wheel axle's
//! centre, [`CameraModel::mount_height_m`] above the ground, its optical
//! axis pitched [`CameraModel::pitch_down_rad`] below the horizontal,
//! looking straight ahead. Pixels are square, the principal point is the
//! image's centre, there is no lens distortion (a calibrated real camera's
//! frames are undistorted before they come here). A pixel's ray meets the
//! flat ground at a point in the robot's frame (x forward, y left, from
//! the wheel axle's centre); [`CameraModel::pixel_to_ground`] and
//! [`CameraModel::ground_to_pixel`] go from one to the other.

/// A camera's mounting, image size and field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    /// Columns, pixels.
    pub width: u32,
    /// Rows, pixels.
    pub height: u32,
    /// The lens' height above the ground, metres.
    pub mount_height_m: f64,
    /// How far ahead of the wheel axle's centre the lens sits, metres.
    pub forward_m: f64,
    /// The optical axis' angle below the horizontal, radians.
    pub pitch_down_rad: f64,
    /// The horizontal field of view, radians; the vertical one follows from
    /// the image's aspect ratio (square pixels).
    pub hfov_rad: f64,
    /// Ground farther than this from the wheel axle's centre is not used,
    /// metres: beyond it a pixel covers too much ground to tell grass.
    pub max_range_m: f64,
}

/// The widest or tallest image a camera model may have, pixels.
pub const MAX_IMAGE_SIDE: u32 = 4096;

/// Why a camera model is refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The image has no pixels or is larger than [`MAX_IMAGE_SIDE`] on a side.
    #[error("a {width} x {height} image: each side must be 1 to {MAX_IMAGE_SIDE} pixels")]
    BadSize {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// A length or an angle is not a number it can be.
    #[error("the camera's {0} is out of range")]
    BadGeometry(&'static str),
}

/// A frame that does not fit the camera.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The buffer is not `width x height x 3` bytes.
    #[error("an RGB24 frame of this camera is {expected} bytes, this one is {actual}")]
    WrongLength {
        /// [`CameraModel::frame_len`].
        expected: usize,
        /// The buffer's length.
        actual: usize,
    },
}

impl CameraModel {
    /// The Raspberry Pi camera v2 at 320 x 240 (62.2 degrees across), 0.30 m
    /// above the ground and 0.15 m ahead of the wheel axle's centre, pitched
    /// 35 degrees down: it sees the ground from about 0.33 m to 1.75 m
    /// ahead, about 1.8 m across at the far edge.
    pub const PI_CAMERA: CameraModel = CameraModel {
        width: 320,
        height: 240,
        mount_height_m: 0.30,
        forward_m: 0.15,
        pitch_down_rad: 35.0_f64.to_radians(),
        hfov_rad: 62.2_f64.to_radians(),
        max_range_m: 3.0,
    };

    /// Checks that the model describes a camera: a size within
    /// [`MAX_IMAGE_SIDE`], a lens above the ground, a pitch from level to
    /// straight down, a field of view under 180 degrees, a positive range.
    pub fn check(&self) -> Result<(), CameraError> {
        let side = 1..=MAX_IMAGE_SIDE;
        if !(side.contains(&self.width) && side.contains(&self.height)) {
            return Err(CameraError::BadSize {
                width: self.width,
                height: self.height,
            });
        }
        let finite_in = |v: f64, lo: f64, hi: f64| v.is_finite() && v > lo && v < hi;
        if !finite_in(self.mount_height_m, 0.0, 100.0) {
            return Err(CameraError::BadGeometry("mount height"));
        }
        if !finite_in(self.forward_m, -100.0, 100.0) {
            return Err(CameraError::BadGeometry("forward offset"));
        }
        if !finite_in(
            self.pitch_down_rad,
            -1e-9,
            std::f64::consts::FRAC_PI_2 + 1e-9,
        ) {
            return Err(CameraError::BadGeometry("pitch"));
        }
        if !finite_in(self.hfov_rad, 0.0, std::f64::consts::PI) {
            return Err(CameraError::BadGeometry("field of view"));
        }
        if !finite_in(self.max_range_m, 0.0, 1e6) {
            return Err(CameraError::BadGeometry("maximum range"));
        }
        Ok(())
    }

    /// The length of one RGB24 frame, bytes: `width x height x 3`.
    pub fn frame_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// The focal length, pixels.
    pub fn focal_px(&self) -> f64 {
        f64::from(self.width) / 2.0 / (self.hfov_rad / 2.0).tan()
    }

    /// The vertical field of view, radians (square pixels).
    pub fn vfov_rad(&self) -> f64 {
        2.0 * (f64::from(self.height) / 2.0 / self.focal_px()).atan()
    }

    /// The direction of the ray through image point `(u, v)` in the
    /// robot's frame (x forward, y left, z up), not normalised: the optical
    /// axis' component is 1.
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        let f = self.focal_px();
        let xn = (u - f64::from(self.width) / 2.0) / f;
        let yn = (v - f64::from(self.height) / 2.0) / f;
        let (s, c) = self.pitch_down_rad.sin_cos();
        [c - yn * s, -xn, -s - yn * c]
    }

    /// Where the ray through image point `(u, v)` meets the ground, in the
    /// robot's frame, however far; `None` at or above the horizon.
    pub fn ray_to_ground(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let d = self.ray(u, v);
        // A ray that barely descends meets the ground farther than anything
        // the camera could make out.
        if d[2].is_nan() || d[2] >= -1e-9 {
            return None;
        }
        let t = self.mount_height_m / -d[2];
        Some((self.forward_m + t * d[0], t * d[1]))
    }

    /// The ground point seen at image point `(u, v)` (`u` from the left,
    /// `v` from the top, a pixel's centre at `+0.5`), in the robot's frame,
    /// metres; `None` above the horizon or farther than
    /// [`CameraModel::max_range_m`] from the wheel axle's centre.
    pub fn pixel_to_ground(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        self.ray_to_ground(u, v)
            .filter(|(x, y)| x.hypot(*y) <= self.max_range_m)
    }

    /// The image point `(u, v)` where ground point `(x, y)` of the robot's
    /// frame appears; `None` behind the camera or outside the image.
    pub fn ground_to_pixel(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (s, c) = self.pitch_down_rad.sin_cos();
        let (dx, h) = (x - self.forward_m, self.mount_height_m);
        // The point in the camera's frame: along the optical axis, to the
        // right, downwards.
        let along = dx * c + h * s;
        let right = -y;
        let down = -dx * s + h * c;
        if along.is_nan() || along <= 1e-9 {
            return None;
        }
        let f = self.focal_px();
        let u = f64::from(self.width) / 2.0 + f * right / along;
        let v = f64::from(self.height) / 2.0 + f * down / along;
        let inside = (0.0..=f64::from(self.width)).contains(&u)
            && (0.0..=f64::from(self.height)).contains(&v);
        inside.then_some((u, v))
    }

    /// Checks that a buffer of `frame_len` bytes is one RGB24 frame of this
    /// camera.
    pub fn check_frame(&self, frame_len: usize) -> Result<(), FrameError> {
        if frame_len == self.frame_len() {
            Ok(())
        } else {
            Err(FrameError::WrongLength {
                expected: self.frame_len(),
                actual: frame_len,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: CameraModel = CameraModel::PI_CAMERA;

    #[test]
    fn the_pi_camera_is_a_camera() {
        assert_eq!(CAM.check(), Ok(()));
        assert_eq!(CAM.frame_len(), 320 * 240 * 3);
        // Square pixels: 4:3 gives about 48.8 degrees top to bottom.
        let vfov = CAM.vfov_rad().to_degrees();
        assert!((vfov - 48.8).abs() < 0.3, "{vfov}");
    }

    #[test]
    fn pixel_and_ground_round_trip() {
        for v in (0..240).step_by(7) {
            for u in (0..320).step_by(11) {
                let (pu, pv) = (f64::from(u) + 0.5, f64::from(v) + 0.5);
                let (x, y) = CAM
                    .pixel_to_ground(pu, pv)
                    .expect("the whole image is ground");
                let (bu, bv) = CAM.ground_to_pixel(x, y).expect("in the image");
                assert!((bu - pu).abs() < 1e-9 && (bv - pv).abs() < 1e-9, "{u},{v}");
            }
        }
        for (x, y) in [(0.5, 0.0), (1.0, 0.3), (1.5, -0.6), (0.4, 0.1)] {
            let (u, v) = CAM.ground_to_pixel(x, y).expect("seen");
            let (bx, by) = CAM.pixel_to_ground(u, v).expect("ground");
            assert!((bx - x).abs() < 1e-9 && (by - y).abs() < 1e-9, "{x},{y}");
        }
    }

    #[test]
    fn the_centre_column_looks_straight_ahead() {
        for v in [0.5, 60.0, 120.0, 239.5] {
            let (x, y) = CAM.pixel_to_ground(160.0, v).expect("ground");
            assert!(y.abs() < 1e-12 && x > 0.3, "{v}: {x} {y}");
        }
        // Left of the image is left of the robot.
        let (_, y) = CAM.pixel_to_ground(10.0, 120.0).expect("ground");
        assert!(y > 0.1, "{y}");
        // The optical axis meets the ground h / tan(pitch) ahead of the lens.
        let (x, _) = CAM.pixel_to_ground(160.0, 120.0).expect("ground");
        let expect = CAM.forward_m + CAM.mount_height_m / CAM.pitch_down_rad.tan();
        assert!((x - expect).abs() < 1e-9, "{x} {expect}");
    }

    #[test]
    fn the_bottom_row_is_nearer_than_the_top() {
        let near = CAM.pixel_to_ground(160.0, 239.5).expect("ground").0;
        let far = CAM.pixel_to_ground(160.0, 0.5).expect("ground").0;
        assert!(near < far, "{near} {far}");
        assert!((0.3..0.4).contains(&near), "{near}");
        assert!((1.5..1.9).contains(&far), "{far}");
        // Range grows monotonically up the image.
        let mut last = 0.0;
        for v in (0..240).rev() {
            let x = CAM
                .pixel_to_ground(160.0, f64::from(v) + 0.5)
                .expect("ground")
                .0;
            assert!(x > last, "{v}");
            last = x;
        }
    }

    #[test]
    fn the_horizon_and_the_range_limit_are_not_ground() {
        let level = CameraModel {
            pitch_down_rad: 0.0,
            ..CAM
        };
        assert_eq!(
            level.pixel_to_ground(160.0, 60.0),
            None,
            "above the horizon"
        );
        // Just below the horizon the ground is far beyond the range.
        assert_eq!(
            level.pixel_to_ground(160.0, 121.0),
            None,
            "beyond the range"
        );
        assert!(level.ray_to_ground(160.0, 121.0).is_some());
        assert!(level.pixel_to_ground(160.0, 239.0).is_some());
        assert_eq!(CAM.ground_to_pixel(-1.0, 0.0), None, "behind");
        assert_eq!(CAM.ground_to_pixel(1.0, 3.0), None, "outside the image");
    }

    #[test]
    fn a_bad_model_is_refused() {
        let bad = [
            CameraModel { width: 0, ..CAM },
            CameraModel {
                height: MAX_IMAGE_SIDE + 1,
                ..CAM
            },
            CameraModel {
                mount_height_m: -0.3,
                ..CAM
            },
            CameraModel {
                hfov_rad: f64::NAN,
                ..CAM
            },
            CameraModel {
                pitch_down_rad: 2.0,
                ..CAM
            },
            CameraModel {
                max_range_m: 0.0,
                ..CAM
            },
        ];
        for cam in bad {
            assert!(cam.check().is_err(), "{cam:?}");
        }
        assert!(CAM.check_frame(10).is_err());
        assert!(CAM.check_frame(CAM.frame_len()).is_ok());
    }
}
