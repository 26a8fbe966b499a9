//! The simulated camera: what the robot's camera sees of a garden's
//! ground from a pose, under the day's light, as an RGB24 frame.
//!
//! [`Renderer::new`] works out once, for every pixel, where its ray meets
//! the ground in the robot's frame, so a frame is a walk through that
//! table: each pixel's ground point is moved to the world by the pose,
//! looked up in the [`GroundRaster`] and shaded. What makes a real
//! camera's life hard is all here, deterministic from the seed, and stuck
//! to the world where it is physical (the same blade of grass looks the
//! same from wherever the robot sees it):
//!
//! - texture by ground kind: grass blades of a few millimetres in tufts of
//!   about 1.2 cm (some dry tips, dark gaps between), paving slabs with
//!   their joints, bed soil a third covered by plants of broad smooth
//!   leaves (most of them green), dark water with glints that move from
//!   frame to frame, gravel or soil on the verge, walls' footprints dark
//!   grey; each texture averaged out where a far pixel covers more than
//!   its grain, as a lens does; lawn edges ragged by a centimetre or so,
//!   as grass overhangs its edge;
//! - shadows: walls and obstacles ([`WALL_HEIGHT_M`] tall) shade the
//!   ground away from the sun (a mask worked out once per raster and sun),
//!   and clouds cast soft shadows drifting with the wind;
//! - the sun low: a warm light, a veil of glare over the side of the image
//!   towards the sun (none when the lens stands in a wall's shadow), lower
//!   contrast;
//! - wet grass: darker, more saturated, with dew glinting;
//! - blemishes, the classifier's few per cent of errors: patches 10 to
//!   24 cm across of daisies, fallen leaves (both scattered among the
//!   grass) and bare soil on the lawn, tufts of grassy weeds in beds and on
//!   the verge, covering [`Conditions::blemish_fraction`] of the ground;
//! - the sensor: Gaussian noise (about [`NOISE_SIGMA`] levels), and an
//!   auto-exposure that meters the first frame and then follows the
//!   scene's brightness a frame late, with a small drift of its own (after
//!   a jump from night to day it takes a few frames to settle).
//!
//! Colours are reflectances times light, scaled by the exposure; no
//! gamma. The renderer does no I/O: the simulator renders straight into
//! the buffer it publishes.

use rand::rngs::SmallRng;
use rand::{Rng, RngCore, SeedableRng};
use rand_distr::StandardNormal;

use crate::camera::{CameraError, CameraModel, FrameError};
use crate::ground::{Ground, GroundRaster, RAGGEDNESS_M};

/// How tall walls and obstacles stand for their shadows, metres.
pub const WALL_HEIGHT_M: f64 = 1.5;

/// The sensor's noise, levels of 255 (one standard deviation).
pub const NOISE_SIGMA: f32 = 3.0;

/// The share of the ground blemishes cover unless told otherwise.
pub const DEFAULT_BLEMISH_FRACTION: f64 = 0.03;

/// Shadows longer than this are cut short, metres (the sun at the horizon).
const MAX_SHADOW_M: f64 = 12.0;

/// How many samples the sensor's noise is drawn from: more than a frame's
/// bytes, read from a new place every frame.
const NOISE_TABLE: usize = 1 << 18;

/// The pitch of the pixel grid clouds' shadows are worked out on, pixels.
const CLOUD_STEP: usize = 8;

/// The mean brightness the auto-exposure aims at, of 1.
const EXPOSURE_TARGET: f32 = 0.40;
/// The auto-exposure's range of gains.
const MIN_GAIN: f32 = 0.05;
/// See [`MIN_GAIN`].
const MAX_GAIN: f32 = 30.0;

/// The light and the ground's state a frame is rendered under.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conditions {
    /// The sun's height above the horizon, degrees; at or below 0 it is
    /// night, lit only by a dim sky.
    pub sun_elevation_deg: f64,
    /// The direction towards the sun, degrees counter-clockwise from east
    /// (REP 103, like every heading of the project): -90 is south.
    pub sun_azimuth_deg: f64,
    /// The grass is wet (dew or rain).
    pub wet: bool,
    /// How much of the sky is cloud, 0 clear to 1 overcast; between the
    /// two, clouds' shadows drift across the ground.
    pub cloud: f64,
    /// The share of the ground covered by blemishes, 0 to 1 (default
    /// [`DEFAULT_BLEMISH_FRACTION`]).
    pub blemish_fraction: f64,
}

impl Default for Conditions {
    /// [`Conditions::noon`].
    fn default() -> Self {
        Self::noon()
    }
}

impl Conditions {
    /// A clear summer noon: the sun 60 degrees up in the south, hard short
    /// shadows.
    pub fn noon() -> Self {
        Self {
            sun_elevation_deg: 60.0,
            sun_azimuth_deg: -90.0,
            wet: false,
            cloud: 0.0,
            blemish_fraction: DEFAULT_BLEMISH_FRACTION,
        }
    }

    /// A clear evening: the sun 8 degrees up in the west-south-west, warm
    /// light, long shadows, glare when the camera faces it.
    pub fn low_sun() -> Self {
        Self {
            sun_elevation_deg: 8.0,
            sun_azimuth_deg: -160.0,
            ..Self::noon()
        }
    }

    /// A dewy morning: the sun 25 degrees up in the south-east, the grass
    /// wet, a third of the sky cloud.
    pub fn wet() -> Self {
        Self {
            sun_elevation_deg: 25.0,
            sun_azimuth_deg: -40.0,
            wet: true,
            cloud: 0.3,
            ..Self::noon()
        }
    }

    /// An overcast day: soft, even light, no shadows.
    pub fn overcast() -> Self {
        Self {
            sun_elevation_deg: 40.0,
            cloud: 1.0,
            ..Self::noon()
        }
    }

    /// The clear sky at `hour` (0 to 24, local solar time) on a simple day
    /// arc: the sun rises in the east at 6, stands 60 degrees up in the
    /// south at 12, sets in the west at 18, and is below the horizon at
    /// night.
    pub fn at_time_of_day(hour: f64, wet: bool) -> Self {
        let hour = if hour.is_finite() {
            hour.rem_euclid(24.0)
        } else {
            12.0
        };
        let arc = (hour - 6.0) / 12.0 * std::f64::consts::PI;
        Self {
            sun_elevation_deg: 60.0 * arc.sin(),
            sun_azimuth_deg: -15.0 * (hour - 6.0),
            wet,
            ..Self::noon()
        }
    }
}

/// Where a pixel's ray goes, worked out once per camera.
#[derive(Clone, Copy, Debug)]
struct PixelRay {
    /// The ground point in the robot's frame, metres; NaN for the sky.
    x: f32,
    /// See `x`.
    y: f32,
    /// How much of the sky's haze veils the ground there, 0 to 1.
    haze: f32,
    /// One over the side of the ground the pixel covers (the square root
    /// of its area), per metre: texture finer than that averages out.
    sharpness: f32,
    /// The ray's unit direction in the robot's frame (x forward, y left,
    /// z up).
    dir: [f32; 3],
}

/// The shadows walls and obstacles cast on one raster under one sun.
#[derive(Clone, Debug)]
struct ShadowMask {
    /// [`GroundRaster::id`] of the raster.
    raster: u64,
    /// The sun's elevation and azimuth, tenths of a degree (the sun moves
    /// a tenth of a degree in 24 s: a mission's frames share a mask for
    /// a hundred frames).
    sun: (i64, i64),
    /// The raster's solid cells with a free side, which cast the shadows.
    rims: Vec<usize>,
    /// 1 where the cell is in a shadow, per raster cell.
    shaded: Vec<u8>,
}

/// The light of one frame, in the robot's frame.
#[derive(Clone, Copy, Debug)]
struct Light {
    /// The sky's diffuse light, per channel.
    ambient: [f32; 3],
    /// The sun's direct light on the ground, per channel (0 at night and
    /// under a full overcast).
    direct: [f32; 3],
    /// The colour of the sky's haze, reflectance-scaled like the ground.
    sky: [f32; 3],
    /// Unit vector towards the sun, robot frame.
    sun: [f32; 3],
    /// Glare at its brightest (a ray straight at the sun), levels.
    glare: f32,
    /// A uniform veil of flare, levels.
    veil: f32,
    /// The cloud field's threshold (clouds where the noise is above it),
    /// `None` with no partial cloud.
    cloud_threshold: Option<f32>,
    /// What a cloud's shadow lets through of the direct light.
    cloud_transmission: f32,
    /// Where the drifting cloud field stands, metres.
    cloud_offset: (f64, f64),
    /// The sun's strength for glints, 0 to 1.
    glint: f32,
    /// The grass is wet.
    wet: bool,
    /// The chance that a blemish cell holds a blemish.
    blemish_p: f32,
    /// Changes every frame: what moves on its own (water's glints).
    frame_salt: u64,
}

/// The simulated camera (see the module doc).
#[derive(Clone)]
pub struct Renderer {
    camera: CameraModel,
    rays: Vec<PixelRay>,
    rng: SmallRng,
    /// Seeds the world's texture and blemishes.
    world_salt: u64,
    /// Frames rendered so far.
    frames: u64,
    /// The auto-exposure's gain: reflectance times light to output (of 1).
    gain: f32,
    shadow: Option<ShadowMask>,
    /// The share of sunlight clouds let through on a coarse grid of
    /// pixels, this frame's.
    clouds: Vec<f32>,
    /// The sensor's noise, [`NOISE_TABLE`] samples.
    noise: Vec<i8>,
}

impl std::fmt::Debug for Renderer {
    /// The camera and the state that changes from frame to frame, not the
    /// tables.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("camera", &self.camera)
            .field("frames", &self.frames)
            .field("gain", &self.gain)
            .finish_non_exhaustive()
    }
}

impl Renderer {
    /// A renderer for `camera`: the table of its pixels' rays, the noise
    /// and the world's texture seeded by `seed`.
    pub fn new(camera: CameraModel, seed: u64) -> Result<Self, CameraError> {
        camera.check()?;
        let mut rays = Vec::with_capacity(camera.width as usize * camera.height as usize);
        for v in 0..camera.height {
            for u in 0..camera.width {
                let (pu, pv) = (f64::from(u) + 0.5, f64::from(v) + 0.5);
                let d = camera.ray(pu, pv);
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let dir = [(d[0] / n) as f32, (d[1] / n) as f32, (d[2] / n) as f32];
                let ray = match camera.ray_to_ground(pu, pv) {
                    Some((x, y)) => {
                        let over = (x.hypot(y) - camera.max_range_m).max(0.0);
                        PixelRay {
                            x: x as f32,
                            y: y as f32,
                            haze: (over / 6.0).min(0.85) as f32,
                            sharpness: (1.0 / footprint(&camera, pu, pv)) as f32,
                            dir,
                        }
                    }
                    None => PixelRay {
                        x: f32::NAN,
                        y: f32::NAN,
                        haze: 1.0,
                        sharpness: 1.0,
                        dir,
                    },
                };
                rays.push(ray);
            }
        }
        let mut rng = SmallRng::seed_from_u64(seed);
        let world_salt = rng.next_u64();
        let noise = noise_table(&mut rng);
        Ok(Self {
            camera,
            rays,
            rng,
            world_salt,
            frames: 0,
            gain: 0.0,
            shadow: None,
            clouds: Vec::new(),
            noise,
        })
    }

    /// The camera it renders for.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Renders what the camera sees of `ground` from `pose` (`x`, `y`,
    /// yaw: the wheel axle's centre in the world, metres and radians) under
    /// `conditions` into `out`: RGB24, row-major, top row first, exactly
    /// [`CameraModel::frame_len`] bytes, else [`FrameError`] and `out` is
    /// left alone.
    pub fn render(
        &mut self,
        ground: &GroundRaster,
        pose: (f64, f64, f64),
        conditions: &Conditions,
        out: &mut [u8],
    ) -> Result<(), FrameError> {
        self.camera.check_frame(out.len())?;
        let conditions = sane(conditions);
        if self.frames == 0 {
            // Before its first frame the camera meters the scene, as a
            // camera settles its exposure before it delivers frames.
            self.gain = 1.0;
            let total = self.draw(ground, pose, &conditions, out);
            let mean = (total as f64 / out.len() as f64 / 255.0) as f32;
            self.gain = (EXPOSURE_TARGET / mean.max(1e-3)).clamp(MIN_GAIN, MAX_GAIN);
        }
        let total = self.draw(ground, pose, &conditions, out);
        self.expose(total, out.len());
        self.frames += 1;
        Ok(())
    }

    /// Draws one frame into `out` at the current exposure (the rest of
    /// [`Renderer::render`]), and sums its bytes.
    fn draw(
        &mut self,
        ground: &GroundRaster,
        pose: (f64, f64, f64),
        conditions: &Conditions,
        out: &mut [u8],
    ) -> u64 {
        let mut light = self.light(conditions, pose.2);
        let elevation = conditions.sun_elevation_deg.to_radians();
        let casting = light.direct.iter().any(|&d| d > 0.0) && elevation > 0.0;
        if casting {
            self.cast_shadows(ground, conditions);
        }
        let shaded: Option<&[u8]> = match &self.shadow {
            Some(mask) if casting => Some(&mask.shaded),
            _ => None,
        };
        // A lens in a wall's shadow does not see the sun: no glare.
        let (s, c) = pose.2.sin_cos();
        let lens = (
            pose.0 + c * self.camera.forward_m,
            pose.1 + s * self.camera.forward_m,
        );
        if let (Some(mask), Some(i)) = (shaded, ground.index_at(lens.0, lens.1)) {
            if mask[i] != 0 {
                light.glare = 0.0;
                light.veil = 0.0;
            }
        }
        let world = World {
            ground,
            shaded,
            salt: self.world_salt,
            light: &light,
        };
        let to_world = |ray: &PixelRay| {
            let (x, y) = (f64::from(ray.x), f64::from(ray.y));
            (pose.0 + c * x - s * y, pose.1 + s * x + c * y)
        };
        // Clouds' shadows change over metres: worked out on a coarse grid
        // of pixels and interpolated.
        let width = self.camera.width as usize;
        let (grid_w, grid_h) = (
            width / CLOUD_STEP + 2,
            self.camera.height as usize / CLOUD_STEP + 2,
        );
        self.clouds.clear();
        if let Some(threshold) = light.cloud_threshold {
            for gv in 0..grid_h {
                for gu in 0..grid_w {
                    let (u, v) = (
                        (gu * CLOUD_STEP).min(width - 1),
                        (gv * CLOUD_STEP).min(self.camera.height as usize - 1),
                    );
                    let ray = &self.rays[v * width + u];
                    let lit = if ray.x.is_nan() {
                        1.0
                    } else {
                        let (x, y) = to_world(ray);
                        let n = cloud_noise(
                            x + light.cloud_offset.0,
                            y + light.cloud_offset.1,
                            self.world_salt,
                        );
                        1.0 - smoothstep(threshold - 0.12, threshold + 0.12, n)
                            * (1.0 - light.cloud_transmission)
                    };
                    self.clouds.push(lit);
                }
            }
        }
        let clouds = &self.clouds;
        let noise = &self.noise;
        let mut next_noise = self.rng.next_u64() as usize;
        let scale = self.gain * 255.0;
        let mut total: u64 = 0;
        let rows = self
            .rays
            .chunks_exact(width)
            .zip(out.chunks_exact_mut(width * 3));
        for (v, (rays, line)) in rows.enumerate() {
            // This row's two rows of the cloud grid, and how far between.
            let (gv, fv) = (v / CLOUD_STEP, (v % CLOUD_STEP) as f32 / CLOUD_STEP as f32);
            let cloud_rows = (!clouds.is_empty()).then(|| {
                (
                    &clouds[gv * grid_w..(gv + 1) * grid_w],
                    &clouds[(gv + 1) * grid_w..(gv + 2) * grid_w],
                )
            });
            for (u, (ray, rgb)) in rays.iter().zip(line.chunks_exact_mut(3)).enumerate() {
                let mut colour = if ray.x.is_nan() {
                    light.sky
                } else {
                    let cloud_lit = match cloud_rows {
                        None => 1.0,
                        Some((top, bottom)) => {
                            let (gu, fu) =
                                (u / CLOUD_STEP, (u % CLOUD_STEP) as f32 / CLOUD_STEP as f32);
                            let t = top[gu] + (top[gu + 1] - top[gu]) * fu;
                            let b = bottom[gu] + (bottom[gu + 1] - bottom[gu]) * fu;
                            t + (b - t) * fv
                        }
                    };
                    let (x, y) = to_world(ray);
                    world.shade(x, y, ray.sharpness, cloud_lit)
                };
                if ray.haze > 0.0 {
                    for (k, ch) in colour.iter_mut().enumerate() {
                        *ch += (light.sky[k] - *ch) * ray.haze;
                    }
                }
                let toward = ray.dir[0] * light.sun[0]
                    + ray.dir[1] * light.sun[1]
                    + ray.dir[2] * light.sun[2];
                let glare = if light.glare > 0.0 && toward > 0.0 {
                    light.glare * toward.powi(10)
                } else {
                    0.0
                } + light.veil;
                for k in 0..3 {
                    next_noise = (next_noise + 1) & (NOISE_TABLE - 1);
                    let n = f32::from(noise[next_noise]);
                    // + 0.5: rounded, not truncated.
                    let value = (colour[k] * scale + glare + n + 0.5).clamp(0.0, 255.0);
                    let byte = value as u8;
                    rgb[k] = byte;
                    total += u64::from(byte);
                }
            }
        }
        total
    }

    /// The auto-exposure, after a frame whose bytes summed to `total`: the
    /// gain moves part of the way towards the one that would have given the
    /// target brightness, and drifts a little.
    fn expose(&mut self, total: u64, len: usize) {
        let mean = (total as f64 / len.max(1) as f64 / 255.0).max(1e-3) as f32;
        let ratio = (EXPOSURE_TARGET / mean).clamp(0.5, 2.0);
        let drift: f32 = self.rng.sample::<f32, _>(StandardNormal) * 0.015;
        self.gain = (self.gain * ratio.powf(0.7) * drift.exp()).clamp(MIN_GAIN, MAX_GAIN);
    }

    /// The frame's light from `c`, turned into the robot's frame at `yaw`.
    fn light(&self, c: &Conditions, yaw: f64) -> Light {
        let elevation = c.sun_elevation_deg.to_radians();
        let cloud = c.cloud as f32;
        let elevation_deg = c.sun_elevation_deg as f32;
        // The sky's light from full day (the sun 10 degrees up) down to
        // the end of civil twilight (6 degrees below), and night.
        let day = ((elevation_deg + 6.0) / 16.0)
            .clamp(0.0, 1.0)
            .powi(2)
            .max(0.0005);
        // The clear sky is blue, an overcast one grey.
        let sky_tint = [
            0.85 + 0.15 * cloud,
            0.95 + 0.05 * cloud,
            1.15 - 0.15 * cloud,
        ];
        let ambient_level = (0.30 + 0.25 * cloud) * day;
        let sun_up = elevation.sin().max(0.0) as f32;
        let warmth = ((20.0 - elevation_deg) / 15.0).clamp(0.0, 1.0);
        let direct_level = if sun_up > 0.0 {
            1.05 * sun_up.powf(0.55)
        } else {
            0.0
        };
        // A full overcast lets no direct light through; partial cloud lets
        // it through between the clouds.
        let (cloud_threshold, cloud_transmission, clear_share) = if cloud >= 0.999 {
            (None, 0.0, 0.0)
        } else if cloud <= 0.001 {
            (None, 1.0, 1.0)
        } else {
            (Some(0.95 - 0.9 * cloud), 0.15, 1.0)
        };
        let direct = [
            direct_level * clear_share,
            direct_level * clear_share * (1.0 - 0.22 * warmth),
            direct_level * clear_share * (1.0 - 0.48 * warmth),
        ];
        let relative = c.sun_azimuth_deg.to_radians() - yaw;
        let (sa, ca) = relative.sin_cos();
        let (se, ce) = elevation.sin_cos();
        let sun = [(ce * ca) as f32, (ce * sa) as f32, se as f32];
        let low = ((25.0 - elevation_deg) / 20.0).clamp(0.0, 1.0)
            * (1.0 - cloud)
            * f32::from(sun_up > 0.0);
        let drift = self.frames as f64;
        let frame_salt = mix(self.frames.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ self.world_salt);
        Light {
            ambient: sky_tint.map(|t| t * ambient_level),
            direct,
            sky: sky_tint.map(|t| t * (ambient_level + direct_level * 0.4) * 0.9),
            sun,
            glare: 130.0 * low,
            veil: 14.0 * low * sun[0].max(0.0),
            cloud_threshold,
            cloud_transmission,
            cloud_offset: (drift * 0.04, drift * 0.015),
            glint: sun_up.min(1.0) * (1.0 - cloud),
            wet: c.wet,
            blemish_p: blemish_probability(c.blemish_fraction as f32),
            frame_salt,
        }
    }

    /// Works out (or keeps) the shadows walls and obstacles cast on
    /// `ground` under the sun of `c`.
    fn cast_shadows(&mut self, ground: &GroundRaster, c: &Conditions) {
        let sun = (
            (c.sun_elevation_deg * 10.0).round() as i64,
            (c.sun_azimuth_deg * 10.0).round() as i64,
        );
        let rims = match self.shadow.take() {
            Some(mask) if mask.raster == ground.id() => {
                if mask.sun == sun {
                    self.shadow = Some(mask);
                    return;
                }
                mask.rims
            }
            _ => rims(ground),
        };
        let elevation = (sun.0 as f64 / 10.0).to_radians();
        let azimuth = (sun.1 as f64 / 10.0).to_radians();
        self.shadow = Some(ShadowMask {
            raster: ground.id(),
            sun,
            shaded: shadow_mask(ground, &rims, elevation, azimuth),
            rims,
        });
    }
}

/// The side of the ground pixel `(u, v)` covers (the square root of its
/// area), metres; a metre where its edges see no ground.
fn footprint(camera: &CameraModel, u: f64, v: f64) -> f64 {
    let at = |u, v| camera.ray_to_ground(u, v);
    match (
        at(u, v - 0.5),
        at(u, v + 0.5),
        at(u - 0.5, v),
        at(u + 0.5, v),
    ) {
        (Some(far), Some(near), Some(left), Some(right)) => {
            let along = (far.0 - near.0).hypot(far.1 - near.1);
            let across = (left.0 - right.0).hypot(left.1 - right.1);
            (along * across).sqrt().min(1.0)
        }
        _ => 1.0,
    }
}

/// How much of a texture of cells `cell` metres across still shows in a
/// pixel covering `1 / inv_fp` metres: averaged over `(1 / (inv_fp cell))^2`
/// cells, its spread shrinks as `inv_fp cell`.
#[inline]
fn detail(cell: f32, inv_fp: f32) -> f32 {
    (cell * inv_fp).min(1.0)
}

/// `mean` plus `amount` of the way to `value`, per channel.
#[inline]
fn towards(mean: [f32; 3], value: [f32; 3], amount: f32) -> [f32; 3] {
    [
        mean[0] + (value[0] - mean[0]) * amount,
        mean[1] + (value[1] - mean[1]) * amount,
        mean[2] + (value[2] - mean[2]) * amount,
    ]
}

/// The conditions with every number made one the renderer can use.
fn sane(c: &Conditions) -> Conditions {
    let or = |v: f64, d: f64| if v.is_finite() { v } else { d };
    Conditions {
        sun_elevation_deg: or(c.sun_elevation_deg, 60.0).clamp(-90.0, 90.0),
        sun_azimuth_deg: or(c.sun_azimuth_deg, -90.0),
        wet: c.wet,
        cloud: or(c.cloud, 0.0).clamp(0.0, 1.0),
        blemish_fraction: or(c.blemish_fraction, DEFAULT_BLEMISH_FRACTION).clamp(0.0, 1.0),
    }
}

/// The solid cells of `ground` (walls, obstacles) with a side that is not:
/// only a solid's rim casts a shadow, its inside's falls on itself.
fn rims(ground: &GroundRaster) -> Vec<usize> {
    let (w, h) = (ground.width(), ground.height());
    let cells = ground.cells();
    let wall = Ground::Wall.code();
    let mut rims = Vec::new();
    for cy in 0..h {
        for cx in 0..w {
            let i = cy * w + cx;
            if cells[i] != wall {
                continue;
            }
            let open = cx == 0
                || cy == 0
                || cx + 1 == w
                || cy + 1 == h
                || cells[i - 1] != wall
                || cells[i + 1] != wall
                || cells[i - w] != wall
                || cells[i + w] != wall;
            if open {
                rims.push(i);
            }
        }
    }
    rims
}

/// The cells of `ground` in the shadow of a wall or an obstacle under the
/// sun at `elevation` and `azimuth` (radians): marched from each solid
/// cell of `rims` away from the sun, as far as a wall [`WALL_HEIGHT_M`]
/// tall throws its shadow.
fn shadow_mask(ground: &GroundRaster, rims: &[usize], elevation: f64, azimuth: f64) -> Vec<u8> {
    let cells = ground.cells();
    let mut shaded = vec![0u8; cells.len()];
    if elevation <= 0.0 {
        return shaded;
    }
    let w = ground.width();
    let wall = Ground::Wall.code();
    let res = ground.resolution();
    let (ox, oy) = ground.origin();
    let length = (WALL_HEIGHT_M / elevation.tan()).min(MAX_SHADOW_M);
    let (dx, dy) = (-azimuth.cos(), -azimuth.sin());
    let step = res * 0.5;
    let steps = (length / step).ceil() as usize;
    for &i in rims {
        let (cx, cy) = (i % w, i / w);
        let (x0, y0) = (ox + (cx as f64 + 0.5) * res, oy + (cy as f64 + 0.5) * res);
        // Three lines across the cell, so that no cell between two rims'
        // lines is missed.
        for side in [-0.33, 0.0, 0.33] {
            let (sx, sy) = (x0 - dy * side * res, y0 + dx * side * res);
            for k in 1..=steps {
                let t = k as f64 * step;
                if let Some(j) = ground.index_at(sx + dx * t, sy + dy * t) {
                    if cells[j] != wall {
                        shaded[j] = 1;
                    }
                }
            }
        }
    }
    shaded
}

/// Edge of the square cells blemishes are placed in, metres: a cell holds
/// at most one, a disk within it.
const BLEMISH_CELL_M: f64 = 0.40;
/// Blemish radii, metres.
const BLEMISH_RADIUS_M: (f64, f64) = (0.05, 0.12);

/// The chance a blemish cell holds one, for blemishes to cover `fraction`
/// of the ground.
fn blemish_probability(fraction: f32) -> f32 {
    let (a, b) = BLEMISH_RADIUS_M;
    // The mean disk area for a radius uniform in [a, b].
    let mean_r2 = (b * b * b - a * a * a) / (3.0 * (b - a));
    let mean_area = std::f64::consts::PI * mean_r2;
    (f64::from(fraction) * BLEMISH_CELL_M * BLEMISH_CELL_M / mean_area).clamp(0.0, 1.0) as f32
}

/// What stands on the lawn (or off it) where a blemish is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Blemish {
    /// White flowers among the grass.
    Daisies,
    /// Brown and yellow leaves.
    Leaves,
    /// Bare soil.
    Soil,
    /// Grass where there should be none: weeds in a bed or on the verge.
    Weeds,
}

/// One frame's view of the world: the ground, its shadows, the light.
struct World<'a> {
    ground: &'a GroundRaster,
    shaded: Option<&'a [u8]>,
    salt: u64,
    light: &'a Light,
}

// Salts of the world's hashes, one per kind of texture.
const RAGGED: u64 = 0x1F0D_3A5C_8E21_7B49;
const GRASS: u64 = 0x2C4B_9D1E_6F83_A507;
const PAVING: u64 = 0x3A61_C7E2_5D94_B816;
const SOIL: u64 = 0x4E82_17F3_A6C5_D928;
const PLANTS: u64 = 0x5B93_284A_C7D6_E139;
const GRAVEL: u64 = 0x6CA4_395B_D8E7_F24A;
const BLEMISHES: u64 = 0x7DB5_4A6C_E9F8_035B;
const CLOUDS: u64 = 0x8EC6_5B7D_FA09_146C;
const WATER: u64 = 0x9FD7_6C8E_0B1A_257D;
const DETAIL: u64 = 0xA0E8_7D9F_1C2B_368E;

impl World<'_> {
    /// The light coming back from world point `(x, y)` seen by a pixel
    /// covering `1 / inv_fp` metres of ground, where the clouds let
    /// `cloud_lit` of the sun through: reflectance times light, plus
    /// glints.
    #[inline]
    fn shade(&self, x: f64, y: f64, inv_fp: f32, cloud_lit: f32) -> [f32; 3] {
        let light = self.light;
        let mut index = self.ground.index_at(x, y);
        if let Some(i) = index {
            // Edges are ragged by a centimetre: grass overhangs, gravel
            // strays.
            if self.ground.near_border(i) {
                let j = hash2(cell(x, 0.02), cell(y, 0.02), self.salt ^ RAGGED);
                let reach = 2.0 * RAGGEDNESS_M;
                let (jx, jy) = (
                    f64::from(unit(j) - 0.5) * reach,
                    f64::from(unit(j >> 24) - 0.5) * reach,
                );
                index = self.ground.index_at(x + jx, y + jy);
            }
        }
        let kind = index
            .and_then(|i| Ground::from_code(self.ground.cells()[i]))
            .unwrap_or(Ground::Verge);
        let (albedo, glint) = match self
            .blemish(x, y, kind)
            .and_then(|b| self.blemish_albedo(b, x, y, inv_fp))
        {
            Some(albedo) => (albedo, 0.0),
            None => self.albedo(kind, x, y, inv_fp),
        };
        let mut sunlit = 1.0;
        if let (Some(mask), Some(i)) = (self.shaded, index) {
            if mask[i] != 0 {
                sunlit = 0.0;
            }
        }
        sunlit *= cloud_lit;
        let spark = glint * (0.35 + 0.65 * sunlit);
        [
            albedo[0] * (light.ambient[0] + light.direct[0] * sunlit) + spark,
            albedo[1] * (light.ambient[1] + light.direct[1] * sunlit) + spark,
            albedo[2] * (light.ambient[2] + light.direct[2] * sunlit) + spark,
        ]
    }

    /// The blemish at `(x, y)` on ground `kind`, if one is there.
    #[inline]
    fn blemish(&self, x: f64, y: f64, kind: Ground) -> Option<Blemish> {
        if !matches!(kind, Ground::Lawn | Ground::Bed | Ground::Verge) {
            return None;
        }
        let (cx, cy) = (cell(x, BLEMISH_CELL_M), cell(y, BLEMISH_CELL_M));
        let h = hash2(cx, cy, self.salt ^ BLEMISHES);
        if unit(h) >= self.light.blemish_p {
            return None;
        }
        let h2 = mix(h ^ BLEMISHES);
        let (a, b) = BLEMISH_RADIUS_M;
        let r = a + (b - a) * f64::from(unit(h2));
        let span = BLEMISH_CELL_M - 2.0 * r;
        let centre = (
            (cx as f64) * BLEMISH_CELL_M + r + span * f64::from(unit(h2 >> 24)),
            (cy as f64) * BLEMISH_CELL_M + r + span * f64::from(unit(h >> 24)),
        );
        // A ragged outline: each few centimetres' reach differs.
        let edge = hash2(cell(x, 0.03), cell(y, 0.03), self.salt ^ BLEMISHES);
        let reach = r * (0.8 + 0.35 * f64::from(unit(edge)));
        let (dx, dy) = (x - centre.0, y - centre.1);
        if dx * dx + dy * dy > reach * reach {
            return None;
        }
        Some(match kind {
            Ground::Lawn => match (h2 >> 56) % 20 {
                0..=8 => Blemish::Daisies,
                9..=15 => Blemish::Leaves,
                _ => Blemish::Soil,
            },
            _ => Blemish::Weeds,
        })
    }

    /// A blemish's reflectance at `(x, y)`; `None` between its flowers,
    /// leaves or tufts, where the ground shows through.
    #[inline]
    fn blemish_albedo(&self, blemish: Blemish, x: f64, y: f64, inv_fp: f32) -> Option<[f32; 3]> {
        match blemish {
            Blemish::Daisies => {
                // A flower every couple of centimetres or so: white petals
                // round a yellow heart.
                let (d, h) = self.dot(x, y, 0.016, 0.007)?;
                Some(if d < 0.25 {
                    [0.80, 0.70, 0.15]
                } else {
                    let m = 0.9 + 0.15 * unit(h >> 32);
                    [0.82 * m, 0.82 * m, 0.78 * m]
                })
            }
            Blemish::Leaves => {
                let (_, h) = self.dot(x, y, 0.04, 0.018)?;
                let m = 0.8 + 0.4 * unit(h >> 32);
                Some(match (h >> 8) % 3 {
                    0 => [0.50 * m, 0.28 * m, 0.10 * m],
                    1 => [0.40 * m, 0.21 * m, 0.08 * m],
                    _ => [0.55 * m, 0.43 * m, 0.16 * m],
                })
            }
            Blemish::Soil => Some(self.soil(x, y, inv_fp)),
            Blemish::Weeds => {
                self.dot(x, y, 0.03, 0.014)?;
                let (g, _) = self.grass(x, y, inv_fp);
                Some([g[0] * 0.9, g[1] * 0.95, g[2] * 0.9])
            }
        }
    }

    /// Small things scattered on a lattice of `pitch` metres, two cells in
    /// three holding one of radius `radius` round a jittered centre:
    /// where `(x, y)` falls on one, its distance from the centre over the
    /// radius and the thing's hash.
    #[inline]
    fn dot(&self, x: f64, y: f64, pitch: f64, radius: f64) -> Option<(f64, u64)> {
        let (cx, cy) = (cell(x, pitch), cell(y, pitch));
        let h = hash2(cx, cy, self.salt ^ DETAIL);
        if h % 100 >= 65 {
            return None;
        }
        let room = (pitch / 2.0 - radius).max(0.0);
        let centre = (
            (cx as f64 + 0.5) * pitch + room * (2.0 * f64::from(unit(h >> 16)) - 1.0),
            (cy as f64 + 0.5) * pitch + room * (2.0 * f64::from(unit(h >> 40)) - 1.0),
        );
        let d = (x - centre.0).hypot(y - centre.1) / radius;
        (d < 1.0).then_some((d, h))
    }

    /// The reflectance of ground `kind` at `(x, y)`, and the glint added to
    /// it (dew, ripples).
    #[inline]
    fn albedo(&self, kind: Ground, x: f64, y: f64, inv_fp: f32) -> ([f32; 3], f32) {
        let wet = if self.light.wet { 0.68 } else { 1.0 };
        match kind {
            Ground::Lawn => self.grass(x, y, inv_fp),
            Ground::Paving => (self.paving(x, y, inv_fp).map(|c| c * wet), 0.0),
            Ground::Bed => (self.bed(x, y, inv_fp).map(|c| c * wet), 0.0),
            Ground::Water => self.water(x, y),
            Ground::Wall => {
                let h = hash2(cell(x, 0.05), cell(y, 0.05), self.salt ^ DETAIL);
                let m = 0.9 + 0.2 * unit(h);
                ([0.18 * m, 0.17 * m, 0.16 * m], 0.0)
            }
            Ground::Verge => (self.verge(x, y, inv_fp).map(|c| c * wet), 0.0),
        }
    }

    /// Grass: blades a few millimetres wide in tufts of a centimetre or
    /// so (two octaves of brightness), some dry tips, dark gaps between,
    /// averaging out where a pixel covers more than a blade; wet, darker
    /// and more saturated, with dew glinting.
    #[inline]
    fn grass(&self, x: f64, y: f64, inv_fp: f32) -> ([f32; 3], f32) {
        const MEAN: [f32; 3] = [0.235, 0.367, 0.131];
        let tuft = hash2(cell(x, 0.012), cell(y, 0.012), self.salt ^ GRASS);
        let blade = hash2(cell(x, 0.004), cell(y, 0.004), self.salt ^ GRASS ^ 1);
        let fine = detail(0.004, inv_fp);
        let m = 0.925
            + 0.4 * (unit(tuft) - 0.5) * detail(0.012, inv_fp)
            + 0.45 * (unit(blade) - 0.5) * fine;
        let kind = match (blade >> 32) & 0xff {
            0..=29 => [0.36, 0.41, 0.17],
            30..=49 => [0.10, 0.19, 0.07],
            _ => [0.23, 0.38, 0.13],
        };
        let base = towards(MEAN, kind, fine);
        if self.light.wet {
            let glint = if (blade >> 56) < 4 {
                (0.55 * self.light.glint + 0.1) * fine
            } else {
                0.0
            };
            (
                [base[0] * m * 0.68, base[1] * m * 0.8, base[2] * m * 0.6],
                glint,
            )
        } else {
            (base.map(|c| c * m), 0.0)
        }
    }

    /// Paving slabs 0.6 m x 0.4 m in stretcher bond, 1.2 cm joints, each
    /// slab a little different, speckled.
    #[inline]
    fn paving(&self, x: f64, y: f64, inv_fp: f32) -> [f32; 3] {
        let row = cell(y, 0.4);
        let shift = if row % 2 == 0 { 0.0 } else { 0.3 };
        let col = cell(x + shift, 0.6);
        let fx = x + shift - col as f64 * 0.6;
        let fy = y - row as f64 * 0.4;
        if fx < 0.012 || fy < 0.012 {
            return [0.22, 0.21, 0.20];
        }
        let slab = 0.9 + 0.2 * unit(hash2(col, row, self.salt ^ PAVING));
        let speck = unit(hash2(cell(x, 0.008), cell(y, 0.008), self.salt ^ DETAIL)) - 0.5;
        let m = slab * (1.0 + 0.14 * speck * detail(0.008, inv_fp));
        [0.50 * m, 0.49 * m, 0.47 * m]
    }

    /// Bare soil: clods of a centimetre.
    #[inline]
    fn soil(&self, x: f64, y: f64, inv_fp: f32) -> [f32; 3] {
        let clod = unit(hash2(cell(x, 0.01), cell(y, 0.01), self.salt ^ SOIL)) - 0.5;
        let m = 0.95 + 0.5 * clod * detail(0.01, inv_fp);
        [0.34 * m, 0.24 * m, 0.15 * m]
    }

    /// A bed: soil, and a third of it plants of broad, smooth leaves,
    /// most green, some purple.
    #[inline]
    fn bed(&self, x: f64, y: f64, inv_fp: f32) -> [f32; 3] {
        const CELL: f64 = 0.3;
        let (cx, cy) = (cell(x, CELL), cell(y, CELL));
        let h = hash2(cx, cy, self.salt ^ PLANTS);
        if unit(h) < 0.6 {
            let r = 0.09 + 0.06 * f64::from(unit(h >> 24));
            let centre = ((cx as f64 + 0.5) * CELL, (cy as f64 + 0.5) * CELL);
            let (dx, dy) = (x - centre.0, y - centre.1);
            if dx * dx + dy * dy < r * r {
                let leaf = unit(hash2(cell(x, 0.03), cell(y, 0.03), self.salt ^ PLANTS)) - 0.5;
                let m = 1.0 + 0.18 * leaf * detail(0.03, inv_fp);
                let colour = if (h >> 48) % 10 < 7 {
                    [0.14, 0.26, 0.11]
                } else {
                    [0.22, 0.12, 0.18]
                };
                return colour.map(|c| c * m);
            }
        }
        self.soil(x, y, inv_fp)
    }

    /// The verge: gravel in most places, dark soil or bark in others,
    /// changing every couple of metres.
    #[inline]
    fn verge(&self, x: f64, y: f64, inv_fp: f32) -> [f32; 3] {
        const GRAVEL_MEAN: [f32; 3] = [0.4925, 0.46, 0.4025];
        let region = hash2(cell(x, 2.0), cell(y, 2.0), self.salt ^ GRAVEL);
        let h = hash2(cell(x, 0.015), cell(y, 0.015), self.salt ^ GRAVEL);
        let (stones, grains) = (detail(0.015, inv_fp), detail(0.004, inv_fp));
        if region % 10 < 3 {
            let m = 1.0 + 0.5 * (unit(h) - 0.5) * stones;
            return [0.30 * m, 0.21 * m, 0.13 * m];
        }
        let grain = hash2(cell(x, 0.004), cell(y, 0.004), self.salt ^ GRAVEL ^ 1);
        let m = 1.0 + 0.2 * (unit(h >> 32) - 0.5) * stones + 0.2 * (unit(grain) - 0.5) * grains;
        let stone = match h % 4 {
            0 => [0.56, 0.51, 0.42],
            1 => [0.46, 0.45, 0.43],
            2 => [0.33, 0.30, 0.26],
            _ => [0.62, 0.58, 0.50],
        };
        towards(GRAVEL_MEAN, stone, stones).map(|c| c * m)
    }

    /// Water: dark blue-grey, the sky's reflection, ripples' glints that
    /// change every frame.
    #[inline]
    fn water(&self, x: f64, y: f64) -> ([f32; 3], f32) {
        let h = hash2(
            cell(x, 0.01),
            cell(y, 0.01),
            self.salt ^ WATER ^ self.light.frame_salt,
        );
        let glint = if h % 1000 < 15 {
            0.9 * self.light.glint
        } else {
            0.0
        };
        let m = 0.92 + 0.16 * unit(h >> 32);
        ([0.10 * m, 0.13 * m, 0.16 * m], glint)
    }
}

/// The index of the cell of size `size` holding coordinate `v`.
#[inline]
fn cell(v: f64, size: f64) -> i64 {
    floor(v * (1.0 / size))
}

/// `v` rounded down, as an integer (saturating; NaN gives 0): without
/// SSE4.1 `f64::floor` is a library call, and a pixel takes a dozen.
#[inline]
fn floor(v: f64) -> i64 {
    let i = v as i64;
    i - i64::from((i as f64) > v)
}

/// A hash of a cell and a salt, mixed well enough for texture: three
/// multiplications, the high bits the best.
#[inline]
fn hash2(x: i64, y: i64, salt: u64) -> u64 {
    let h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ salt;
    let h = (h ^ (h >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^ (h >> 29)
}

/// The finaliser of SplitMix64.
#[inline]
fn mix(mut h: u64) -> u64 {
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// The low 24 bits of `h` as a number in [0, 1).
#[inline]
fn unit(h: u64) -> f32 {
    // Through u32: a 64-bit unsigned integer takes several instructions
    // to become a float.
    ((h & 0xff_ffff) as u32) as f32 * (1.0 / 16_777_216.0)
}

/// `0` below `a`, `1` above `b`, smooth between.
#[inline]
fn smoothstep(a: f32, b: f32, v: f32) -> f32 {
    let t = ((v - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Value noise for the clouds' shadows, about 0 to 1: blobs some 7 m
/// across with a finer octave on top.
#[inline]
fn cloud_noise(x: f64, y: f64, salt: u64) -> f32 {
    0.7 * value_noise(x / 7.0, y / 7.0, salt ^ CLOUDS)
        + 0.3 * value_noise(x / 2.3, y / 2.3, salt ^ CLOUDS ^ 0x55)
}

/// Bilinear value noise on the unit lattice, 0 to 1.
#[inline]
fn value_noise(x: f64, y: f64, salt: u64) -> f32 {
    let (ix, iy) = (floor(x), floor(y));
    let (tx, ty) = ((x - ix as f64) as f32, (y - iy as f64) as f32);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let v00 = unit(hash2(ix, iy, salt));
    let v10 = unit(hash2(ix + 1, iy, salt));
    let v01 = unit(hash2(ix, iy + 1, salt));
    let v11 = unit(hash2(ix + 1, iy + 1, salt));
    let a = v00 + (v10 - v00) * sx;
    let b = v01 + (v11 - v01) * sx;
    a + (b - a) * sy
}

/// A table of [`NOISE_TABLE`] Gaussian samples of [`NOISE_SIGMA`] levels,
/// rounded to whole levels.
fn noise_table(rng: &mut SmallRng) -> Vec<i8> {
    (0..NOISE_TABLE)
        .map(|_| {
            let [n, _, _] = gaussian3(rng);
            n.round().clamp(-127.0, 127.0) as i8
        })
        .collect()
}

/// Three Gaussian samples of [`NOISE_SIGMA`] levels: each the sum of four
/// uniform bytes (Irwin-Hall, close enough to a Gaussian for a sensor).
#[inline]
fn gaussian3(rng: &mut SmallRng) -> [f32; 3] {
    let (a, b) = (rng.next_u64(), rng.next_u64());
    let sum4 = |v: u64| -> f32 {
        let s = (v & 0xff) + ((v >> 8) & 0xff) + ((v >> 16) & 0xff) + ((v >> 24) & 0xff);
        s as f32
    };
    // Four bytes: mean 510, standard deviation about 147.8.
    const SCALE: f32 = NOISE_SIGMA / 147.8;
    [
        (sum4(a) - 510.0) * SCALE,
        (sum4(a >> 32) - 510.0) * SCALE,
        (sum4(b) - 510.0) * SCALE,
    ]
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;

    #[test]
    fn the_day_arc_rises_east_and_sets_west() {
        let dawn = Conditions::at_time_of_day(6.0, false);
        let noon = Conditions::at_time_of_day(12.0, false);
        let dusk = Conditions::at_time_of_day(18.0, true);
        assert!(dawn.sun_elevation_deg.abs() < 1e-9 && dusk.sun_elevation_deg.abs() < 1e-9);
        assert!((noon.sun_elevation_deg - 60.0).abs() < 1e-9);
        assert!(dawn.sun_azimuth_deg.abs() < 1e-9, "east");
        assert!((noon.sun_azimuth_deg + 90.0).abs() < 1e-9, "south");
        assert!((dusk.sun_azimuth_deg + 180.0).abs() < 1e-9, "west");
        assert!(dusk.wet && !noon.wet);
        assert!(
            Conditions::at_time_of_day(0.0, false).sun_elevation_deg < 0.0,
            "night"
        );
        assert_eq!(Conditions::at_time_of_day(36.0, false), noon);
    }

    #[test]
    fn walls_shade_the_ground_away_from_the_sun() {
        let text = r#"{"type": "FeatureCollection", "features": [
          {"type": "Feature", "properties": {"kind": "zone", "name": "lawn"},
           "geometry": {"type": "Polygon", "coordinates": [[[0,0],[10,0],[10,10],[0,10],[0,0]]]}},
          {"type": "Feature", "properties": {"kind": "wall", "name": "fence"},
           "geometry": {"type": "LineString", "coordinates": [[-1,-1],[-1,11]]}}
        ]}"#;
        let garden = tankerino_garden::Garden::from_geojson(text.as_bytes()).expect("garden");
        let ground = GroundRaster::from_garden(&garden, 0.05).expect("raster");
        let rims = rims(&ground);
        let shaded_at =
            |mask: &[u8], x: f64, y: f64| ground.index_at(x, y).is_some_and(|i| mask[i] != 0);
        // The sun in the west, 20 degrees up: the shadow falls east, about
        // 1.5 / tan(20) = 4.1 m long.
        let west = shadow_mask(&ground, &rims, 20f64.to_radians(), PI);
        assert!(shaded_at(&west, -0.8, 5.0) && shaded_at(&west, 2.9, 5.0));
        assert!(!shaded_at(&west, 3.3, 5.0), "beyond the shadow's length");
        assert!(!shaded_at(&west, -1.2, 5.0), "the sunny side");
        assert!(!shaded_at(&west, -1.0, 5.0), "the wall itself");
        // At noon in the south a north-south fence shades only a sliver.
        let noon = shadow_mask(&ground, &rims, 60f64.to_radians(), -PI / 2.0);
        assert!(!shaded_at(&noon, -0.7, 5.0) && !shaded_at(&noon, -1.3, 5.0));
        // No gaps: every cell of the shadow's core is shaded.
        let core = (0..60).flat_map(|i| {
            (0..60).map(move |j| (-0.9 + 0.06 * f64::from(i), 0.5 + 0.15 * f64::from(j)))
        });
        assert!(core.clone().all(|(x, y)| shaded_at(&west, x, y)));
    }

    #[test]
    fn blemishes_cover_their_share() {
        // The chance per cell times the mean disk is the share asked for.
        let p = f64::from(blemish_probability(0.03));
        let (a, b) = BLEMISH_RADIUS_M;
        let mean_area = std::f64::consts::PI * (b * b * b - a * a * a) / (3.0 * (b - a));
        let share = p * mean_area / (BLEMISH_CELL_M * BLEMISH_CELL_M);
        assert!((share - 0.03).abs() < 1e-6, "{share}");
        assert_eq!(blemish_probability(0.0), 0.0);
        assert_eq!(blemish_probability(1.0), 1.0);
    }

    #[test]
    fn the_noise_has_its_sigma() {
        let mut rng = SmallRng::seed_from_u64(7);
        let table = noise_table(&mut rng);
        let (mut sum, mut sq) = (0.0f64, 0.0f64);
        for &v in &table {
            sum += f64::from(v);
            sq += f64::from(v) * f64::from(v);
        }
        let count = table.len() as f64;
        let mean = sum / count;
        let sigma = (sq / count - mean * mean).sqrt();
        assert!(mean.abs() < 0.1, "{mean}");
        assert!((sigma - f64::from(NOISE_SIGMA)).abs() < 0.1, "{sigma}");
    }
}
