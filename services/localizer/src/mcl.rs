//! Monte Carlo localization (Thrun et al., Probabilistic Robotics, 8.3):
//! a particle filter over the pose that fuses the wheel encoders, the five
//! ultrasonic cones and the lidar beam against the garden's map, and the
//! magnetometer. Sans-IO: reports in, estimates out, the random source
//! seeded by the caller.
//!
//! # Motion
//!
//! Each report's tick differences move every particle. The thesis measured
//! that the ground falls short of the wheels by a few percent, differently
//! in every move, and the same holds for turns on the spot: the errors of
//! one move are correlated, not independent per report. So each particle
//! draws its own scale (and, on straight runs, a heading drift) when a new
//! move starts and keeps it for the whole move; resampling keeps the
//! particles whose scale agrees with the sensors, which is how the filter
//! tracks each move's slip. A little white noise per report comes on top.
//!
//! # Measurement
//!
//! After the robot moved at least [`MclParams::update_min_m`] or turned
//! [`MclParams::update_min_rad`] (or the lidar points somewhere new, as in
//! a scan), each particle is weighed by:
//!
//! - every echo: the signed distance field at the beam's end point, the
//!   nearest of several directions across an ultrasonic cone, under a
//!   Gaussian with an outlier floor (the likelihood field model);
//! - every missing echo: unlikely when the map puts a surface well within
//!   range along the beam (found by sphere tracing the field);
//! - the magnetometer, corrected by its learned calibration
//!   ([`crate::compass`]), Gaussian with an outlier floor;
//! - the body: a particle whose centre lies inside solid ground is all but
//!   impossible.
//!
//! Range terms are tempered ([`MclParams::range_weight`]) because the
//! readings of successive updates are not independent. Resampling is
//! systematic and happens when the effective sample size falls below half,
//! with a slight roughening. When the readings fit the particles much
//! worse than they used to, a few particles are injected around the
//! estimate (augmented MCL, 8.3.5), so the filter recovers from a bump.
//!
//! The published estimate is the particles' weighted mean, with their
//! weighted covariance.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use tankerino_ipc_types::report_flags;
use tankerino_model::angle::wrap;
use tankerino_model::robot::{TICKS_PER_M, WHEEL_BASE_M};
use tankerino_model::sensors::{beams, Beam};

use crate::compass::CompassCalibration;
use crate::estimator::Measurement;
use crate::field::DistanceField;
use crate::lawn::{LawnField, LawnModel, LawnSighting};
use crate::odometry::Estimate;

/// Parameters of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MclParams {
    /// Number of particles.
    pub particles: usize,
    /// Encoder ticks per metre of wheel travel.
    pub ticks_per_m: f64,
    /// Wheel base, metres.
    pub wheel_base_m: f64,
    /// Mean of a straight run's slip, the fraction by which the ground
    /// falls short of the wheels once the run is under way (the thesis'
    /// measures: see the simulator's noise model for the calibration).
    pub straight_slip: f64,
    /// Deviation of that slip from run to run.
    pub straight_slip_sigma: f64,
    /// Wheel travel over which a run's slip builds up, metres.
    pub straight_slip_ramp_m: f64,
    /// Deviation of a straight run's heading drift, radians per metre.
    pub straight_drift_sigma: f64,
    /// Initial deviation of the persistent odometry scale error (the
    /// calibration's own error, learned by the filter).
    pub scale_bias_sigma: f64,
    /// Random walk of that error per move.
    pub scale_bias_walk: f64,
    /// Mean body rotation per wheel rotation in spins on the spot.
    pub spin_scale: f64,
    /// Deviation of that scale from turn to turn.
    pub spin_scale_sigma: f64,
    /// White translation noise, fraction of each report's travel.
    pub white_trans: f64,
    /// White rotation noise, radians per metre of each report's travel.
    pub white_rot_per_m: f64,
    /// White rotation noise, fraction of each report's turn.
    pub white_rot: f64,
    /// Centre wander while spinning, metres per radian turned.
    pub spin_wander: f64,
    /// Exponent of the range likelihood (tempering, 0 to 1).
    pub range_weight: f64,
    /// Floor of a beam's likelihood, for outliers and unmapped things.
    pub range_outlier: f64,
    /// Likelihood of "no echo" where the map says there should be one.
    pub missing_echo: f64,
    /// Exponent of the magnetometer likelihood.
    pub compass_weight: f64,
    /// Magnetometer deviation before its calibration is learned, radians.
    pub compass_sigma: f64,
    /// Magnetometer deviation once calibrated, radians.
    pub compass_sigma_calibrated: f64,
    /// Floor of the magnetometer likelihood (spikes).
    pub compass_outlier: f64,
    /// The calibration learns while the heading deviation is under this, radians.
    pub compass_learn_below: f64,
    /// The magnetometer is weighed once per this much travel, metres (0:
    /// at every update, as on a walled lawn, where the walls in range hold
    /// the heading and the magnetometer smooths it between them).
    pub compass_every_m: f64,
    /// See [`MclParams::compass_every_m`]: once per this much turn, radians.
    pub compass_every_rad: f64,
    /// [`MclParams::compass_every_m`] while the camera's lawn edges are
    /// weighed ([`Mcl::set_lawn`]) and no position fix came (no GNSS). The magnetometer's error is a bias that
    /// changes slowly with the heading, not noise that averages out:
    /// weighed a hundred times a metre, it pins the heading to its bias
    /// against the edges that show the true one, and the published heading
    /// deviation claims a certainty the bias does not have. On a 16 m lawn
    /// with open edges a degree and a half of it walked the estimate two
    /// metres across the lanes while its deviation said 6 cm; weighed every
    /// 25 cm, the lawn's edges at the lanes' ends keep the heading true.
    pub lawn_compass_every_m: f64,
    /// See [`MclParams::lawn_compass_every_m`], radians of turn.
    pub lawn_compass_every_rad: f64,
    /// Resample when the effective number of particles falls under this
    /// fraction of them (rarer resampling keeps the odometry errors the
    /// particles carry from drifting by chance).
    pub resample_below: f64,
    /// Travel between measurement updates, metres.
    pub update_min_m: f64,
    /// Turning between measurement updates, radians.
    pub update_min_rad: f64,
    /// Roughening after resampling: position and heading deviation.
    pub roughen_m: f64,
    /// See `roughen_m`, radians.
    pub roughen_rad: f64,
    /// Largest fraction of particles injected at once in a recovery.
    pub max_injection: f64,
    /// Spread of injected particles around the estimate, metres.
    pub injection_m: f64,
    /// See `injection_m`, radians.
    pub injection_rad: f64,
    /// Smallest spread of the particles drawn from a saved estimate, metres.
    pub initial_m: f64,
    /// See `initial_m`, radians.
    pub initial_rad: f64,
    /// The least one-sigma error a position fix (GNSS) is weighed with,
    /// metres: the particles lie centimetres apart, and a 2 cm RTK fix
    /// weighed at 2 cm would leave only a handful of them.
    pub position_floor_m: f64,
    /// The likelihood floor of a position fix (an outlier, multipath).
    pub position_outlier: f64,
    /// A fix farther than this many sigmas from every particle moves a
    /// share of them ([`MclParams::max_injection`]) to it: the estimate
    /// had drifted off, or the robot was carried.
    pub position_inject_sigmas: f64,
    /// The position error the particles' spread does not show, metres:
    /// what their finite number and the models' approximations leave out
    /// (a cloud of a few hundred particles that agrees with the readings
    /// is a few centimetres narrower than the error it carries). Added in
    /// quadrature to the published covariance's position, so that the
    /// 2-sigma ellipse holds the true position as often as it should; the
    /// localization benchmark measures how often.
    pub unseen_error_m: f64,
    /// Particles spread over the garden when the robot was carried (lifted
    /// and set down again, anywhere): the search for where it is.
    pub global_particles: usize,
    /// The search is over, and the particles back to
    /// [`MclParams::particles`], once the position deviation is under
    /// this, metres.
    pub global_found_m: f64,
}

impl Default for MclParams {
    fn default() -> Self {
        Self {
            position_floor_m: 0.05,
            position_outlier: 0.01,
            position_inject_sigmas: 4.0,
            unseen_error_m: 0.05,
            global_particles: 4000,
            global_found_m: 0.15,
            particles: 400,
            ticks_per_m: f64::from(TICKS_PER_M),
            wheel_base_m: f64::from(WHEEL_BASE_M),
            straight_slip: 0.06,
            straight_slip_sigma: 0.03,
            straight_slip_ramp_m: 0.2,
            straight_drift_sigma: 0.04,
            scale_bias_sigma: 0.04,
            scale_bias_walk: 0.002,
            spin_scale: 0.98,
            spin_scale_sigma: 0.02,
            white_trans: 0.02,
            white_rot_per_m: 0.02,
            white_rot: 0.01,
            spin_wander: 0.01,
            range_weight: 0.5,
            range_outlier: 0.1,
            missing_echo: 0.15,
            compass_weight: 0.25,
            compass_sigma: 0.09,
            compass_sigma_calibrated: 0.04,
            compass_outlier: 0.05,
            compass_learn_below: 0.02,
            compass_every_m: 0.0,
            compass_every_rad: 0.0,
            lawn_compass_every_m: 0.25,
            lawn_compass_every_rad: 0.2,
            resample_below: 0.2,
            update_min_m: 0.01,
            update_min_rad: 0.02,
            roughen_m: 0.002,
            roughen_rad: 0.002,
            max_injection: 0.05,
            injection_m: 0.15,
            injection_rad: 0.12,
            initial_m: 0.01,
            initial_rad: 0.01,
        }
    }
}

/// Roughening of a resampled particle's move slip and persistent scale error.
const ROUGHEN_SCALE: f64 = 0.003;
/// See [`ROUGHEN_SCALE`].
const ROUGHEN_BIAS: f64 = 0.0005;

/// Recovery starts when the readings' recent likelihood falls under this
/// fraction of its long-term mean.
const RECOVERY_RATIO: f64 = 0.3;

/// Most directions sampled across an ultrasonic cone.
const MAX_CONE_SAMPLES: usize = 17;
/// Directions across a cone are sampled at most this far apart at the
/// echo's range, metres.
const CONE_SPACING_M: f64 = 0.05;

/// Directions of one beam in the robot frame: (cos, sin) of each sample.
#[derive(Clone, Copy, Debug)]
struct Directions {
    n: usize,
    dir: [(f64, f64); MAX_CONE_SAMPLES],
}

impl Directions {
    /// The axis only, or samples across the cone dense enough for range `r`.
    fn of(b: &Beam) -> Self {
        let h = b.kind.half_cone();
        let n = match b.range {
            Some(r) if h > 0.0 => {
                (((2.0 * h * r) / CONE_SPACING_M).ceil() as usize + 1).clamp(3, MAX_CONE_SAMPLES)
            }
            _ => 1,
        };
        let mut dir = [(1.0, 0.0); MAX_CONE_SAMPLES];
        for (k, d) in dir.iter_mut().take(n).enumerate() {
            let off = if n == 1 {
                0.0
            } else {
                -h + 2.0 * h * k as f64 / (n - 1) as f64
            };
            let (s, c) = (b.angle + off).sin_cos();
            *d = (c, s);
        }
        Self { n, dir }
    }
}
/// Where a carried robot may have been set down, without the zones' lawn:
/// this far from every surface of the map, metres (the body's radius and
/// a little).
const SEARCH_CLEARANCE_M: f32 = 0.15;
/// A particle whose centre lies inside solid ground gets this likelihood.
const INSIDE_SOLID: f64 = 1e-3;
/// A missing echo counts only where the map's surface is this much nearer
/// than the sensor's maximum, metres.
const MISSING_MARGIN_M: f64 = 0.15;
/// Echoes nearer than this tell nothing (an ultrasonic sensor cannot
/// measure under about 2 cm; a sensor pressed against something reads
/// noise), metres.
const MIN_RANGE_M: f64 = 0.03;

#[derive(Clone, Copy, Debug, PartialEq)]
struct Particle {
    x: f64,
    y: f64,
    theta: f64,
    log_w: f64,
    /// This run's slip (straight) or rotation scale (spin).
    scale: f64,
    /// This straight run's heading drift, radians per metre.
    drift: f64,
    /// Persistent error of the odometry's scale, shared by all moves.
    bias: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Motion {
    Still,
    Straight,
    Spin,
}

/// Counters of what the filter did, for diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MclStats {
    /// Reports applied.
    pub reports: u64,
    /// Measurement updates.
    pub updates: u64,
    /// Resamplings.
    pub resamples: u64,
    /// Particles injected in recoveries.
    pub injected: u64,
    /// Position fixes weighed in.
    pub position_fixes: u64,
    /// Camera frames' lawn sightings weighed in.
    pub lawn_frames: u64,
    /// Times the robot was carried and searched for over the whole garden.
    pub relocalizations: u64,
}

/// The particle filter.
#[derive(Clone, Debug)]
pub struct Mcl {
    params: MclParams,
    field: Arc<DistanceField>,
    particles: Vec<Particle>,
    scratch: Vec<Particle>,
    rng: SmallRng,
    est: Estimate,
    motion: Motion,
    /// Wheel travel since the current move began, metres.
    run_m: f64,
    /// The command the current move belongs to (0: none seen).
    move_command: u64,
    since_update_m: f64,
    since_update_rad: f64,
    since_compass_m: f64,
    since_compass_rad: f64,
    last_lidar_angle: Option<i32>,
    compass: CompassCalibration,
    w_slow: f64,
    w_fast: f64,
    stats: MclStats,
    lls: Vec<f64>,
    /// The zones' lawn, where a camera's sightings are weighed against it.
    lawn: Option<(LawnField, LawnModel)>,
    /// The last report said the robot is off the ground (lifted or
    /// tilted): once it stands again, it may stand anywhere.
    carried: bool,
    /// Searching over the whole garden after the robot was carried.
    searching: bool,
}

fn normal(rng: &mut SmallRng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

impl Mcl {
    /// A filter around `initial` (its covariance, no less than the
    /// parameters' initial spread), on the map of `field`.
    pub fn new(params: MclParams, field: Arc<DistanceField>, initial: Estimate, seed: u64) -> Self {
        let n = params.particles.max(1);
        let mut f = Self {
            params: MclParams {
                particles: n,
                ..params
            },
            field,
            particles: Vec::with_capacity(n),
            scratch: Vec::with_capacity(n),
            rng: SmallRng::seed_from_u64(seed),
            est: initial,
            motion: Motion::Still,
            run_m: 0.0,
            move_command: 0,
            since_update_m: 0.0,
            since_update_rad: 0.0,
            since_compass_m: f64::INFINITY,
            since_compass_rad: 0.0,
            last_lidar_angle: None,
            compass: CompassCalibration::default(),
            w_slow: 0.0,
            w_fast: 0.0,
            stats: MclStats::default(),
            lls: Vec::with_capacity(n),
            lawn: None,
            carried: false,
            searching: false,
        };
        f.scatter(initial);
        f.summarize();
        f
    }

    /// Draws every particle from a Gaussian around `e`.
    fn scatter(&mut self, e: Estimate) {
        let p = &self.params;
        let c = &e.covariance;
        let finite = |v: f64| if v.is_finite() { v.max(0.0) } else { 0.0 };
        let sx = finite(c[0]).sqrt().max(p.initial_m);
        let sy = finite(c[4]).sqrt().max(p.initial_m);
        let st = finite(c[8]).sqrt().max(p.initial_rad);
        self.particles.clear();
        for _ in 0..p.particles {
            let (a, b, t) = (
                normal(&mut self.rng),
                normal(&mut self.rng),
                normal(&mut self.rng),
            );
            self.particles.push(Particle {
                x: e.x + sx * a,
                y: e.y + sy * b,
                theta: wrap(e.theta + st * t),
                log_w: 0.0,
                scale: 1.0,
                drift: 0.0,
                bias: p.scale_bias_sigma * normal(&mut self.rng),
            });
        }
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.est
    }

    /// What the filter did so far.
    pub fn stats(&self) -> MclStats {
        self.stats
    }

    /// The learned magnetometer calibration.
    pub fn compass(&self) -> &CompassCalibration {
        &self.compass
    }

    /// Replaces the magnetometer calibration (a saved one); an invalid one is ignored.
    pub fn set_compass(&mut self, c: CompassCalibration) {
        if c.is_valid() {
            self.compass = c;
        }
    }

    /// Applies one report: motion from the ticks, then, when due, the
    /// range sensors and the magnetometer.
    pub fn update(&mut self, m: &Measurement) -> &Estimate {
        self.apply(m, true)
    }

    /// Weighs the particles by a position fix (a GNSS receiver's) at `x`,
    /// `y` in the map's frame with one-sigma horizontal error `sigma_m`:
    /// Gaussian in the distance, at least [`MclParams::position_floor_m`]
    /// wide, with an outlier floor. A fix farther than
    /// [`MclParams::position_inject_sigmas`] from every particle moves the
    /// least likely share of them around it, keeping their headings. A fix
    /// that is not finite, or has no positive error, changes nothing.
    pub fn update_position(&mut self, x: f64, y: f64, sigma_m: f64) -> &Estimate {
        if !(x.is_finite() && y.is_finite() && sigma_m.is_finite() && sigma_m > 0.0) {
            return &self.est;
        }
        let p = self.params;
        let s = sigma_m.hypot(p.position_floor_m);
        let eps = p.position_outlier.clamp(1e-12, 1.0);
        let mut nearest = f64::INFINITY;
        for q in &mut self.particles {
            let d2 = (q.x - x).powi(2) + (q.y - y).powi(2);
            nearest = nearest.min(d2);
            q.log_w += ((1.0 - eps) * (-d2 / (2.0 * s * s)).exp() + eps).ln();
        }
        self.stats.position_fixes += 1;
        self.normalize();
        if nearest.sqrt() > p.position_inject_sigmas * s {
            // Every particle is far off: move the least likely share to the
            // fix (the weights say nothing here; the lightest go).
            let n = self.particles.len();
            let k = ((n as f64 * p.max_injection).ceil() as usize).clamp(1, n);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| self.particles[a].log_w.total_cmp(&self.particles[b].log_w));
            let w = (1.0 / n as f64).ln();
            for &i in order.iter().take(k) {
                let (dx, dy) = (normal(&mut self.rng) * s, normal(&mut self.rng) * s);
                let q = &mut self.particles[i];
                q.x = x + dx;
                q.y = y + dy;
                q.log_w = w;
            }
            self.stats.injected += k as u64;
            self.normalize();
        }
        self.resample_when_degenerate();
        self.summarize();
        &self.est
    }

    /// Weighs the camera's sightings against the lawn of
    /// [`Mcl::set_lawn`] ([`crate::lawn`]); without a lawn, or without a
    /// sighting, nothing changes.
    pub fn update_lawn(&mut self, sightings: &[LawnSighting]) -> &Estimate {
        let Some((field, model)) = self.lawn.clone() else {
            return &self.est;
        };
        if sightings.is_empty() {
            return &self.est;
        }
        for q in &mut self.particles {
            q.log_w += model.weight * model.log_likelihood(&field, (q.x, q.y, q.theta), sightings);
        }
        self.stats.lawn_frames += 1;
        self.normalize();
        self.resample_when_degenerate();
        self.summarize();
        &self.est
    }

    /// The zones' lawn as a signed distance field (positive on the lawn),
    /// and how the camera's sightings are weighed against it.
    pub fn set_lawn(&mut self, field: LawnField, model: LawnModel) {
        self.lawn = Some((field, model));
    }

    /// Whether the filter is searching for the robot over the whole garden
    /// (it was carried), not yet found.
    pub fn searching(&self) -> bool {
        self.searching
    }

    /// The robot was carried and set down: spreads
    /// [`MclParams::global_particles`] over the ground it can stand on (the
    /// zones' lawn when the filter has it, else the free ground of the
    /// map, a body's radius from every surface), headed as the
    /// magnetometer says (wider while it is not calibrated). The readings
    /// of the following updates, as the robot turns to look, keep the
    /// particles that agree; once they agree to
    /// [`MclParams::global_found_m`] their number is cut back.
    fn search_globally(&mut self, m: &Measurement) {
        let p = self.params;
        let ((x0, y0), (x1, y1)) = match &self.lawn {
            Some((lawn, _)) => lawn.bounds(),
            None => self.field.bounds(),
        };
        let (offset, calibrated) = self.compass.offset_at(self.est.theta);
        let heading = (f64::from(m.heading_mdeg) / 1000.0).to_radians() - offset;
        let heading_sigma = 2.0
            * if calibrated {
                p.compass_sigma_calibrated
            } else {
                p.compass_sigma
            };
        let n = p.global_particles.max(p.particles);
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let like = self.particles[0];
        let lw = -(n as f64).ln();
        let mut tries = 0usize;
        while out.len() < n && tries < n * 200 {
            tries += 1;
            let x = x0 + (x1 - x0) * self.rng.random::<f64>();
            let y = y0 + (y1 - y0) * self.rng.random::<f64>();
            let stands = match &self.lawn {
                Some((lawn, _)) => lawn.distance(x, y) > 0.05,
                None => self.field.distance(x, y) > SEARCH_CLEARANCE_M,
            };
            if !stands || self.field.distance(x, y) < 0.0 {
                continue;
            }
            out.push(Particle {
                x,
                y,
                theta: wrap(heading + heading_sigma * normal(&mut self.rng)),
                log_w: lw,
                scale: 1.0,
                drift: 0.0,
                ..like
            });
        }
        if out.is_empty() {
            // Nowhere to stand on the map: keep the particles as they are.
            self.scratch = out;
            return;
        }
        self.scratch = std::mem::replace(&mut self.particles, out);
        self.normalize();
        self.searching = true;
        self.motion = Motion::Still;
        self.w_slow = 0.0;
        self.w_fast = 0.0;
        self.stats.relocalizations += 1;
    }

    /// Applies only the motion of a report, not its readings: for a shell
    /// that fell behind and catches up with the backlog (the motion must
    /// not be lost; the readings of the newest report are as good).
    pub fn update_motion(&mut self, m: &Measurement) -> &Estimate {
        self.apply(m, false)
    }

    fn apply(&mut self, m: &Measurement, readings: bool) -> &Estimate {
        self.stats.reports += 1;
        let off_ground = m.flags & report_flags::OFF_GROUND != 0;
        if off_ground {
            self.carried = true;
        } else if std::mem::take(&mut self.carried) {
            // Set down again: wherever that is.
            self.search_globally(m);
        }
        if m.epoch != self.est.epoch {
            // A new board epoch counts from zero: only a new baseline.
            self.est.epoch = m.epoch;
            self.est.ticks_left = m.ticks_left;
            self.est.ticks_right = m.ticks_right;
            self.est.device_time_ms = m.device_time_ms;
            self.motion = Motion::Still;
            return &self.est;
        }
        let k = self.params.ticks_per_m;
        let dl = (m.ticks_left - self.est.ticks_left) as f64 / k;
        let dr = (m.ticks_right - self.est.ticks_right) as f64 / k;
        self.est.ticks_left = m.ticks_left;
        self.est.ticks_right = m.ticks_right;
        self.est.device_time_ms = m.device_time_ms;
        self.predict(dl, dr, m.active_command);
        let lidar_moved = m.lidar_mm != 0 && self.last_lidar_angle != Some(m.lidar_angle_mdeg);
        let due = readings
            && (self.since_update_m >= self.params.update_min_m
                || self.since_update_rad >= self.params.update_min_rad
                || lidar_moved);
        if due {
            self.since_update_m = 0.0;
            self.since_update_rad = 0.0;
            self.last_lidar_angle = Some(m.lidar_angle_mdeg);
            self.correct(m);
        }
        self.summarize();
        if due {
            self.learn_compass(m);
        }
        &self.est
    }

    /// Moves the particles by the wheels' travel `dl`, `dr`. A move is one
    /// command of the board (`command`, 0 while the wheels coast after it):
    /// a new command, or a new kind of motion, draws each particle's slip
    /// for the move anew.
    fn predict(&mut self, dl: f64, dr: f64, command: u64) {
        let p = self.params;
        let ds = (dl + dr) / 2.0;
        let dtheta = (dr - dl) / p.wheel_base_m;
        let motion = if dl.abs() + dr.abs() < 1e-6 {
            Motion::Still
        } else if dl * dr >= 0.0 {
            Motion::Straight
        } else {
            Motion::Spin
        };
        if motion == Motion::Still {
            // Wheels at rest end the move; the next one draws anew.
            self.motion = Motion::Still;
            return;
        }
        let new_command = command != 0 && command != self.move_command;
        if command != 0 {
            self.move_command = command;
        }
        let new_move = motion != self.motion || new_command;
        self.motion = motion;
        if new_move {
            self.run_m = 0.0;
        }
        self.run_m += ds.abs();
        let ramp = (self.run_m / p.straight_slip_ramp_m.max(1e-9)).min(1.0);
        self.since_update_m += ds.abs();
        self.since_update_rad += dtheta.abs();
        self.since_compass_m += ds.abs();
        self.since_compass_rad += dtheta.abs();
        let rng = &mut self.rng;
        for q in &mut self.particles {
            if new_move {
                q.bias += p.scale_bias_walk * normal(rng);
                match motion {
                    Motion::Straight => {
                        q.scale = p.straight_slip + p.straight_slip_sigma * normal(rng);
                        q.drift = p.straight_drift_sigma * normal(rng);
                    }
                    _ => {
                        q.scale = p.spin_scale + p.spin_scale_sigma * normal(rng);
                        q.drift = 0.0;
                    }
                }
            }
            let (ds_i, dth_i) = match motion {
                Motion::Straight => (
                    ds * (1.0 - q.scale * ramp + q.bias + p.white_trans * normal(rng)),
                    dtheta + ds.abs() * (q.drift + p.white_rot_per_m * normal(rng)) * ds.signum(),
                ),
                _ => (
                    p.spin_wander * dtheta.abs() * normal(rng),
                    dtheta * (q.scale + p.white_rot * normal(rng)),
                ),
            };
            let mid = q.theta + dth_i / 2.0;
            let (s, c) = mid.sin_cos();
            q.x += ds_i * c;
            q.y += ds_i * s;
            q.theta = wrap(q.theta + dth_i);
        }
    }

    fn correct(&mut self, m: &Measurement) {
        let beams = beams(&m.ultrasonic_mm, m.lidar_mm, m.lidar_angle_mdeg);
        // The calibration changes slowly with the heading: look it up once,
        // at the estimate's heading.
        let (offset, calibrated) = self.compass.offset_at(self.est.theta);
        let sigma = if calibrated {
            self.params.compass_sigma_calibrated
        } else {
            self.params.compass_sigma
        };
        // Searching over the whole lawn the heading is the one thing the
        // particles agree on, and with a receiver's fixes the position
        // holds against the bias while the magnetometer carries the heading
        // through the receiver's shadows: in both it is weighed at every
        // update.
        let camera_only = self.lawn.is_some() && self.stats.position_fixes == 0;
        let (every_m, every_rad) = if camera_only && !self.searching {
            (
                self.params.lawn_compass_every_m,
                self.params.lawn_compass_every_rad,
            )
        } else {
            (self.params.compass_every_m, self.params.compass_every_rad)
        };
        let due = self.since_compass_m >= every_m || self.since_compass_rad >= every_rad;
        let compass = due.then(|| {
            self.since_compass_m = 0.0;
            self.since_compass_rad = 0.0;
            (
                (f64::from(m.heading_mdeg) / 1000.0).to_radians() - offset,
                sigma,
            )
        });
        // Beam directions in the robot frame, once per report.
        let dirs = beams.map(|b| Directions::of(&b));
        let mut lls = std::mem::take(&mut self.lls);
        lls.clear();
        let mut terms = 0u32;
        for q in &self.particles {
            let (ll, n) = self.log_likelihood(q, &beams, &dirs, compass);
            terms = terms.max(n);
            lls.push(ll);
        }
        let best = lls.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if best.is_finite() {
            // Mean likelihood of the readings per term, for recovery.
            let mean_l = lls.iter().map(|l| (l - best).exp()).sum::<f64>() / lls.len() as f64;
            let per_term = ((mean_l.ln() + best) / f64::from(terms.max(1))).exp();
            for (q, l) in self.particles.iter_mut().zip(&lls) {
                q.log_w += l;
            }
            self.stats.updates += 1;
            if self.w_slow == 0.0 {
                self.w_slow = per_term;
                self.w_fast = per_term;
            } else {
                self.w_slow += 0.01 * (per_term - self.w_slow);
                self.w_fast += 0.1 * (per_term - self.w_fast);
            }
            self.normalize();
            self.resample_when_degenerate();
        }
        self.lls = lls;
    }

    /// Log-likelihood of the readings for particle `q`, and how many terms
    /// it has. `compass` is the magnetometer reading already corrected by
    /// its calibration, with the deviation to weigh it by; `None` when it
    /// is not weighed this time ([`MclParams::compass_every_m`]).
    fn log_likelihood(
        &self,
        q: &Particle,
        beams: &[Beam; 6],
        dirs: &[Directions; 6],
        compass: Option<(f64, f64)>,
    ) -> (f64, u32) {
        let p = &self.params;
        let field = &*self.field;
        let (s, c) = q.theta.sin_cos();
        // The product of the range terms, and how many "no echo where the
        // map has a surface" there are: one logarithm at the end.
        let mut range_l = 1.0;
        let mut missing = 0;
        let mut terms = 0;
        for (b, d) in beams.iter().zip(dirs) {
            let ox = q.x + c * b.origin_forward - s * b.origin_left;
            let oy = q.y + s * b.origin_forward + c * b.origin_left;
            match b.range {
                Some(r) if r < MIN_RANGE_M => {}
                Some(r) => {
                    let mut best = f32::INFINITY;
                    for &(dc, ds) in &d.dir[..d.n] {
                        let (wx, wy) = (c * dc - s * ds, s * dc + c * ds);
                        best = best.min(field.distance(ox + r * wx, oy + r * wy).abs());
                    }
                    let z = f64::from(best) / b.kind.sigma_at(r);
                    range_l *= (1.0 - p.range_outlier) * (-0.5 * z * z).exp() + p.range_outlier;
                    terms += 1;
                }
                None => {
                    let (dc, ds) = d.dir[0];
                    let (wx, wy) = (c * dc - s * ds, s * dc + c * ds);
                    let max = b.kind.max_range() - MISSING_MARGIN_M;
                    missing += i32::from(field.hits_within(ox, oy, wx, wy, max));
                    terms += 1;
                }
            }
        }
        let mut ll = p.range_weight * (range_l.ln() + f64::from(missing) * p.missing_echo.ln());
        if let Some((z, sigma)) = compass {
            let nu = wrap(z - q.theta) / sigma;
            let l = (1.0 - p.compass_outlier) * (-0.5 * nu * nu).exp() + p.compass_outlier;
            ll += p.compass_weight * l.ln();
            terms += 1;
        }
        if field.distance(q.x, q.y) < 0.0 {
            ll += INSIDE_SOLID.ln();
        }
        (ll, terms)
    }

    /// Shifts the log-weights so that the weights sum to one.
    /// Resamples when the effective sample size of the (normalized)
    /// weights falls below [`MclParams::resample_below`] of the particles.
    fn resample_when_degenerate(&mut self) {
        let n_eff = 1.0
            / self
                .particles
                .iter()
                .map(|q| q.log_w.exp().powi(2))
                .sum::<f64>();
        if n_eff < self.particles.len() as f64 * self.params.resample_below {
            self.resample();
        }
    }

    fn normalize(&mut self) {
        let best = self
            .particles
            .iter()
            .map(|q| q.log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        if !best.is_finite() {
            let lw = -(self.particles.len().max(1) as f64).ln();
            for q in &mut self.particles {
                q.log_w = lw;
            }
            return;
        }
        let sum: f64 = self.particles.iter().map(|q| (q.log_w - best).exp()).sum();
        let shift = best + sum.ln();
        for q in &mut self.particles {
            q.log_w -= shift;
        }
    }

    /// Systematic resampling, with roughening and recovery injection; a
    /// search over the garden that found the robot goes back to
    /// [`MclParams::particles`] here.
    fn resample(&mut self) {
        let p = self.params;
        if self.searching {
            self.summarize();
            let c = &self.est.covariance;
            let spread = (c[0] + c[4]).max(0.0).sqrt();
            if spread
                < p.global_found_m
                    .hypot(p.unseen_error_m * std::f64::consts::SQRT_2)
            {
                self.searching = false;
                return self.resample_to(p.particles);
            }
        }
        let n = self.particles.len();
        self.resample_to(n);
    }

    /// [`Mcl::resample`] into `n_out` particles.
    fn resample_to(&mut self, n_out: usize) {
        let p = self.params;
        let n = n_out.max(1);
        self.stats.resamples += 1;
        let ratio = if self.w_slow > 0.0 {
            (self.w_fast / self.w_slow).clamp(0.0, 1.0)
        } else {
            1.0
        };
        // Only readings that fit far worse than they used to mean the
        // filter is lost; then a share of the particles searches anew.
        let lost = ((RECOVERY_RATIO - ratio) / RECOVERY_RATIO).max(0.0);
        let n_inject = (lost * p.max_injection * n as f64).floor() as usize;
        // Injected particles go around the particles' present mean.
        let centre = if n_inject > 0 {
            self.summarize();
            Some(self.est)
        } else {
            None
        };
        let keep = n - n_inject;
        let mut out = std::mem::take(&mut self.scratch);
        out.clear();
        let step = 1.0 / keep.max(1) as f64;
        let mut u = self.rng.random::<f64>() * step;
        let mut cum = 0.0;
        for q in &self.particles {
            cum += q.log_w.exp();
            while u < cum && out.len() < keep {
                out.push(*q);
                u += step;
            }
        }
        while out.len() < keep {
            // Rounding left the last slots empty: fill them with the last particle.
            out.push(self.particles[self.particles.len() - 1]);
        }
        let lw = -(n as f64).ln();
        let rng = &mut self.rng;
        for q in &mut out {
            q.x += p.roughen_m * normal(rng);
            q.y += p.roughen_m * normal(rng);
            q.theta = wrap(q.theta + p.roughen_rad * normal(rng));
            // Copies keep some spread in the odometry error they carry too.
            q.scale += ROUGHEN_SCALE * normal(rng);
            q.bias += ROUGHEN_BIAS * normal(rng);
            q.log_w = lw;
        }
        if let Some(e) = centre {
            // The worse the readings fit, the wider the search.
            let widen = 1.0 + 2.0 * lost;
            for k in 0..n_inject {
                // The motion state (this move's slip) of a surviving particle.
                let like = out[k % keep.max(1)];
                out.push(Particle {
                    x: e.x + p.injection_m * widen * normal(rng),
                    y: e.y + p.injection_m * widen * normal(rng),
                    theta: wrap(e.theta + p.injection_rad * widen * normal(rng)),
                    log_w: lw,
                    ..like
                });
            }
            self.stats.injected += n_inject as u64;
            // Start the recovery afresh rather than inject again at once.
            self.w_fast = self.w_slow;
        }
        self.scratch = std::mem::replace(&mut self.particles, out);
    }

    /// Sets the estimate to the particles' weighted mean and covariance.
    fn summarize(&mut self) {
        let (mut sw, mut mx, mut my, mut ms, mut mc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for q in &self.particles {
            let w = q.log_w.exp();
            sw += w;
            mx += w * q.x;
            my += w * q.y;
            ms += w * q.theta.sin();
            mc += w * q.theta.cos();
        }
        if !(sw > 0.0 && sw.is_finite()) {
            return;
        }
        let (mx, my, mt) = (mx / sw, my / sw, ms.atan2(mc));
        let mut cov = Matrix3::zeros();
        for q in &self.particles {
            let w = q.log_w.exp() / sw;
            let d = Vector3::new(q.x - mx, q.y - my, wrap(q.theta - mt));
            cov += w * d * d.transpose();
        }
        let floor = self.params.unseen_error_m.powi(2);
        cov[(0, 0)] += floor;
        cov[(1, 1)] += floor;
        self.est.x = mx;
        self.est.y = my;
        self.est.theta = mt;
        self.est.set_covariance(&cov);
    }

    fn learn_compass(&mut self, m: &Measurement) {
        if self.est.covariance[8].sqrt() < self.params.compass_learn_below {
            let z = (f64::from(m.heading_mdeg) / 1000.0).to_radians();
            let (offset, _) = self.compass.offset_at(self.est.theta);
            // Spikes teach nothing.
            if wrap(z - self.est.theta - offset).abs() < 0.15 {
                self.compass.learn(self.est.theta, z);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::{Cell, GridMap};

    /// A 4 m x 3 m lawn with a fence and a post.
    fn garden() -> Arc<DistanceField> {
        let mut m = GridMap::new(40, 30, 0.1, (0.0, 0.0), Cell::Free);
        for y in 14..17 {
            for x in 24..27 {
                m.set(x, y, Cell::Occupied);
            }
        }
        Arc::new(DistanceField::new(&m, 4, 4.2).unwrap())
    }

    /// Perfect readings at true pose `(x, y, th)` on `field`.
    fn readings(
        field: &DistanceField,
        x: f64,
        y: f64,
        th: f64,
        lidar_mdeg: i32,
    ) -> ([u16; 5], u16) {
        let rays = tankerino_model::sensors::rays(x, y, th, &[1; 5], 1, lidar_mdeg);
        let mut us = [0u16; 5];
        for (u, r) in us.iter_mut().zip(&rays) {
            // The nearest echo across the cone.
            let d = (0..=20)
                .filter_map(|k| {
                    let a = r.angle + r.half_cone * (f64::from(k) / 10.0 - 1.0);
                    field.raycast(r.x, r.y, a, r.max)
                })
                .fold(f64::INFINITY, f64::min);
            *u = if d.is_finite() {
                (d * 1000.0) as u16
            } else {
                0
            };
        }
        let l = field
            .raycast(rays[5].x, rays[5].y, rays[5].angle, rays[5].max)
            .map_or(0, |d| (d * 1000.0) as u16);
        (us, l)
    }

    #[test]
    fn range_readings_pull_a_wrong_start_back_to_the_truth() {
        let field = garden();
        // The filter believes it is 12 cm and 6 degrees off.
        let mut start = Estimate::at(1.12, 1.42, 0.1);
        start.covariance = [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01];
        let mut f = Mcl::new(MclParams::default(), Arc::clone(&field), start, 7);
        let (tx, ty, tth) = (1.0, 1.5, 0.0);
        let mut ticks = 0i64;
        let mut m = Measurement {
            epoch: 1,
            ..Default::default()
        };
        f.update(&m);
        // Drive east 1 m in 1 cm reports with perfect wheels and sensors.
        for i in 1..=100 {
            ticks += 680;
            let x = tx + i as f64 * 0.01;
            let (us, l) = readings(&field, x, ty, tth, 0);
            m = Measurement {
                epoch: 1,
                device_time_ms: i * 50,
                ticks_left: ticks,
                ticks_right: ticks,
                ultrasonic_mm: us,
                lidar_mm: l,
                lidar_angle_mdeg: 0,
                heading_mdeg: 0,
                active_command: 1,
                flags: 0,
            };
            f.update(&m);
        }
        let e = f.estimate();
        // The robot believes the wheels' travel shrinks by the mean slip, so
        // the estimate relies on the readings for distance.
        let err = (e.x - 2.0).hypot(e.y - ty);
        assert!(err < 0.04, "error {err}: {e:?}");
        assert!(wrap(e.theta - tth).abs() < 0.03, "{e:?}");
        assert!(e.covariance[0] < 0.01 && e.covariance[4] < 0.01);
        assert!(f.stats().updates > 50 && f.stats().resamples > 0);
    }

    #[test]
    fn a_scan_on_the_spot_updates_and_a_still_robot_does_not() {
        let field = garden();
        let mut f = Mcl::new(
            MclParams::default(),
            Arc::clone(&field),
            Estimate::at(1.0, 1.5, 0.0),
            3,
        );
        let base = Measurement {
            epoch: 2,
            ..Default::default()
        };
        f.update(&base);
        let (us, l) = readings(&field, 1.0, 1.5, 0.0, 0);
        for _ in 0..5 {
            f.update(&Measurement {
                ultrasonic_mm: us,
                lidar_mm: l,
                ..base
            });
        }
        assert_eq!(f.stats().updates, 1, "one update for one lidar angle");
        for a in (-90_000..=90_000).step_by(15_000) {
            let (us, l) = readings(&field, 1.0, 1.5, 0.0, a);
            f.update(&Measurement {
                ultrasonic_mm: us,
                lidar_mm: l,
                lidar_angle_mdeg: a,
                ..base
            });
        }
        assert!(f.stats().updates >= 13);
        let e = f.estimate();
        assert!((e.x - 1.0).hypot(e.y - 1.5) < 0.03, "{e:?}");
    }

    #[test]
    fn position_fixes_pull_the_estimate_in_and_a_far_one_moves_particles_to_it() {
        let field = garden();
        let mut start = Estimate::at(1.1, 1.5, 0.0);
        start.covariance = [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01];
        let mut f = Mcl::new(MclParams::default(), Arc::clone(&field), start, 5);
        // RTK fixes at (1.0, 1.5): the estimate comes within 2 cm, and its
        // deviation shrinks to a few centimetres.
        for _ in 0..20 {
            f.update_position(1.0, 1.5, 0.02);
        }
        let e = *f.estimate();
        assert!(
            (e.x - 1.0).abs() < 0.02 && (e.y - 1.5).abs() < 0.02,
            "{e:?}"
        );
        assert!(e.covariance[0].sqrt() < 0.06, "{e:?}");
        assert_eq!(f.stats().position_fixes, 20);
        assert_eq!(f.stats().injected, 0);
        // Carried 1.5 m away: the fixes are far from every particle, so a
        // share of them is moved there and the estimate follows.
        for _ in 0..30 {
            f.update_position(2.5, 1.5, 0.02);
        }
        let e = *f.estimate();
        assert!(
            (e.x - 2.5).abs() < 0.05 && (e.y - 1.5).abs() < 0.05,
            "{e:?}"
        );
        assert!(f.stats().injected > 0);
        // Nonsense changes nothing.
        let before = *f.estimate();
        f.update_position(f64::NAN, 1.0, 0.02);
        f.update_position(1.0, 1.0, 0.0);
        assert_eq!(*f.estimate(), before);
        assert_eq!(f.stats().position_fixes, 50);
    }

    #[test]
    fn a_new_epoch_only_resets_the_tick_baseline() {
        let field = garden();
        let mut f = Mcl::new(MclParams::default(), field, Estimate::at(1.0, 1.5, 0.0), 3);
        f.update(&Measurement {
            epoch: 1,
            ticks_left: 500_000,
            ticks_right: 500_000,
            ..Default::default()
        });
        let e = *f.update(&Measurement {
            epoch: 2,
            ticks_left: 10,
            ticks_right: 10,
            ..Default::default()
        });
        assert!((e.x - 1.0).abs() < 0.05 && e.epoch == 2 && e.ticks_left == 10);
    }

    #[test]
    fn the_compass_alone_corrects_the_heading_in_open_lawn() {
        // A big empty lawn: the ranges see nothing, only the compass helps.
        let m = GridMap::new(200, 200, 0.1, (0.0, 0.0), Cell::Free);
        let field = Arc::new(DistanceField::new(&m, 2, 4.2).unwrap());
        // The filter believes 0.15 rad, within its uncertainty; the truth is 0.
        let mut start = Estimate::at(10.0, 10.0, 0.15);
        start.covariance[8] = 0.1 * 0.1;
        let mut f = Mcl::new(MclParams::default(), field, start, 5);
        let mut m = Measurement {
            epoch: 1,
            ..Default::default()
        };
        f.update(&m);
        for i in 1..=100 {
            m.ticks_left += 680;
            m.ticks_right += 680;
            m.device_time_ms = i * 50;
            f.update(&m);
        }
        let e = f.estimate();
        assert!(e.theta.abs() < 0.05, "heading {}", e.theta);
        assert!(e.covariance[8].sqrt() < 0.08, "{e:?}");
    }
}
