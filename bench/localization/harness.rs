//! A whole mission in one process, without pacing or IPC: the simulated
//! robot (world, physics, noise, ground truth) runs the real firmware
//! controller; the real localizer, mapper layers and mission executor
//! drive it, exchanging the same values the services exchange over
//! iceoryx2. It runs as fast as the CPU allows, so a two-hour mission takes
//! seconds, and it times every localizer update.
//!
//! Shared by the root package's closed-loop test (`tests/closed_loop.rs`)
//! and by its benchmark example `localization-bench`
//! (`bench/localization/main.rs`).
//!
//! For diagnosis, environment variables: `HARNESS_TRACE=FILE` writes one
//! CSV line per report (time, true pose, estimate, deviations, duties,
//! ticks, readings); `HARNESS_DEBUG=1` prints each new contact and the
//! mapper's false obstacles at the end; `HARNESS_MASK=u0u2lidar` hides
//! readings from the localizer; `MCL_PARAMS=name=value,...` overrides the
//! filter's parameters.

#![allow(dead_code)]

use std::sync::Arc;
use std::time::Instant;

use tankerino_config::start_pose;
use tankerino_coverage::mission_planner_by_name;
use tankerino_firmware::control::Controller;
use tankerino_firmware::hal::{Blade, Compass, Encoders, Lidar, RobotParams, Ultrasonic};
use tankerino_firmware::link::Command;
use tankerino_garden::Garden;
use tankerino_ipc_types::{CommandKind, CommandState, CommandStatus, OperatorAction};
use tankerino_localizer::estimator::{Localizer, Measurement};
use tankerino_localizer::field::DistanceField;
use tankerino_localizer::odometry::Estimate;
use tankerino_localizer::sensors::rays;
use tankerino_localizer::service::thread_cpu_time;
use tankerino_localizer::timing::{Histogram, TimingSummary};
use tankerino_map::GridMap;
use tankerino_mapper::grid::Layers;
use tankerino_planner::mission::{IdSource, Mission, Output, Phase};
use tankerino_serial_gateway::service::wire_command;
use tankerino_simulator::board::SimBoard;
use tankerino_simulator::gnss::SimGnss;
use tankerino_simulator::noise::{NoiseModel, NoiseSource};
use tankerino_simulator::robot::{Chassis, Physics, RobotState};
use tankerino_simulator::truth::Truth;
use tankerino_simulator::world::World;

/// What to run.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The world's grid: a raster garden, or an owner's garden's world
    /// ([`Garden::world_map`]: only its solids are solid).
    pub map: GridMap,
    /// The owner's garden `map` is the world of, if any: the mission plans
    /// it zone by zone and drives on its drivable ground (as the planner
    /// service does), and the truth scores its no-go areas, off-limits
    /// ground and zones.
    pub garden: Option<Arc<Garden>>,
    /// Simulator noise.
    pub noise: NoiseModel,
    /// Seed of the noise and of the filter.
    pub seed: u64,
    /// Localizer name.
    pub localizer: String,
    /// Planner name.
    pub planner: String,
    /// Simulated time limit, seconds.
    pub max_sim_s: f64,
    /// Cutting width, metres.
    pub cut_width: f64,
    /// Check each straight move with the safety rule, as the planner
    /// service does (`tankerino_planner::guard`; always on a garden):
    /// while the pose is too uncertain near the edge, stop and re-localize
    /// with the blade off, then creep on in short moves.
    pub guard: bool,
    /// An RTK receiver is fitted: simulated ([`tankerino_gnss::SimReceiver`],
    /// the garden's obstacles hiding the sky near them), its NMEA read back
    /// ([`tankerino_gnss::NmeaReader`]) and every fix weighed in by the
    /// localizer, 5 times a second.
    pub gnss: bool,
    /// The camera is fitted (a garden only): the ground it sees from the
    /// true pose rendered ([`tankerino_vision::Renderer`]) 4 times a
    /// second, its lawn edges found by the detector
    /// ([`tankerino_vision::EdgeDetector`]) and weighed by the localizer
    /// against the zones' lawn. The light is the seed's: seed 1 the
    /// morning's low sun on wet grass, 2 noon, 3 the evening, others
    /// overcast.
    pub camera: bool,
    /// The robot is carried: lifted at `at_s` (simulated seconds), set
    /// down at `pose` `lift_s` later. While it is off the ground the
    /// reports say so (the lift sensor), wheels and blade stand and moves
    /// are not taken, as the firmware does.
    pub kidnap: Option<Kidnap>,
}

/// A kidnapping: see [`Setup::kidnap`].
#[derive(Clone, Copy, Debug)]
pub struct Kidnap {
    /// When the robot is lifted, simulated seconds.
    pub at_s: f64,
    /// How long it is off the ground, seconds.
    pub lift_s: f64,
    /// Where it is set down (x, y, theta).
    pub pose: (f64, f64, f64),
}

/// What happened, from ground truth.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    /// Simulated seconds run.
    pub sim_s: f64,
    /// Whether the mission completed.
    pub completed: bool,
    /// Mowed per reachable cells, percent.
    pub coverage_pct: f64,
    /// Contacts with obstacles.
    pub collisions: u32,
    /// Non-lawn cells the centre was over.
    pub outside_cells: u32,
    /// Sim time of the first contact, seconds.
    pub first_collision_s: Option<f64>,
    /// Sim time the centre was first over a non-lawn cell, seconds.
    pub first_outside_s: Option<f64>,
    /// RMS position error of the estimate, metres.
    pub rms_m: f64,
    /// Largest position error, metres.
    pub max_m: f64,
    /// On a garden: path length with part of the disk over a no-go area,
    /// metres.
    pub no_go_m: f64,
    /// On a garden: path length with part of the disk off limits, metres.
    pub off_limits_m: f64,
    /// On a garden: each zone's name and the share of its lawn cut,
    /// percent.
    pub zones: Vec<(String, f64)>,
    /// Largest heading error, radians.
    pub max_heading_rad: f64,
    /// Sim time the position error first exceeded 0.25 m, seconds.
    pub first_error_over_s: Option<f64>,
    /// Of the reports, the share whose true position lay inside the
    /// estimate's 2-sigma ellipse, percent.
    pub inside_2sigma_pct: f64,
    /// GNSS fixes weighed in (with `gnss`).
    pub gnss_fixes: u64,
    /// NMEA lines the reader refused (with `gnss`).
    pub gnss_refused: u64,
    /// Camera frames whose sightings the localizer weighed (with `camera`).
    pub camera_frames: u64,
    /// After a kidnapping: seconds from the set-down until the mission
    /// mowed on (its search over), if it did.
    pub found_after_s: Option<f64>,
    /// The position error when the mission mowed on, metres.
    pub found_error_m: Option<f64>,
    /// Metres driven with the blade on while the position error was over
    /// 0.25 m after a kidnapping: mowing blind.
    pub blind_mowing_m: f64,
    /// Localizer update times (wall clock of this process).
    pub update: TimingSummary,
    /// Localizer update times (CPU time of this thread).
    pub update_cpu: TimingSummary,
    /// Mapper: explored and visited percentages at the end.
    pub explored_pct: f64,
    /// See `explored_pct`.
    pub visited_pct: f64,
    /// Commands the mission requested.
    pub commands: u32,
    /// Cells the mapper believes occupied that are free lawn.
    pub false_occupied: usize,
    /// Lawn cells not mowed, of those the mapper believes free.
    pub missed_free: usize,
}

struct Ids(u64);

impl IdSource for Ids {
    fn next_id(&mut self) -> u64 {
        self.0 += 1;
        self.0
    }
}

// The position error the targets allow at most: the one the simulator's
// ground truth logs.
use tankerino_simulator::truth::ERROR_BOUND_M;

/// Control period of the firmware, ms.
const STEP_MS: u64 = 10;
/// Report period of the firmware, ms.
const REPORT_MS: u64 = 50;
/// The mapper's layers reach the planner this often, ms.
const MAP_MS: u64 = 1000;

/// How far a garden's drivable ground is grown for the mission's
/// clearance checks, metres: the planner service's margin.
const DRIVE_MARGIN_M: f64 = 0.03;

/// The camera of a harness run: the ground it sees, the renderer, the
/// detector and the light.
struct Camera {
    ground: tankerino_vision::GroundRaster,
    renderer: tankerino_vision::Renderer,
    detector: tankerino_vision::EdgeDetector,
    start_hour: f64,
    frame: Vec<u8>,
    frames: u64,
}

impl Camera {
    /// The camera on `garden`, its lawn given to `localizer`, with the
    /// light of `seed` (see [`Setup::camera`]).
    fn fit(garden: &Garden, localizer: &mut Localizer, seed: u64) -> Self {
        let model = tankerino_vision::CameraModel::PI_CAMERA;
        // The ground it renders: the lawn's raster (the simulator's camera
        // renders a finer one, `tankerino_simulator::camera`).
        let ground = tankerino_vision::GroundRaster::from_garden(
            garden,
            tankerino_localizer::lawn::LAWN_RESOLUTION_M,
        )
        .expect("the garden's ground");
        localizer.set_lawn(
            tankerino_localizer::lawn::lawn_field(garden).expect("the lawn's field"),
            tankerino_localizer::lawn::LawnModel::default(),
        );
        // Seed 1 starts in the morning's dew.
        let start_hour = match seed {
            1 => 7.5,
            2 => 12.0,
            3 => 17.0,
            _ => 10.0,
        };
        Self {
            ground,
            renderer: tankerino_vision::Renderer::new(model, seed).expect("the camera"),
            detector: tankerino_vision::EdgeDetector::new(
                model,
                tankerino_vision::DetectorParams::default(),
            )
            .expect("the detector"),
            start_hour,
            frame: vec![0; model.frame_len()],
            frames: 0,
        }
    }

    /// What the camera sees at `now` from the true pose, as the
    /// localizer's sightings.
    fn look(
        &mut self,
        now: u64,
        pose: (f64, f64, f64),
    ) -> Vec<tankerino_localizer::lawn::LawnSighting> {
        let light = tankerino_simulator::camera::light_at(self.start_hour, now, false);
        self.renderer
            .render(&self.ground, pose, &light, &mut self.frame)
            .expect("a frame of the camera's size");
        let seen = self
            .detector
            .detect(&self.frame)
            .expect("a frame of the camera's size");
        self.frames += 1;
        let msg = tankerino_localizer::lawn::edges_message(&seen, self.frames, 1, now);
        tankerino_localizer::lawn::sightings(&msg)
    }
}

/// The simulated receiver over `map` (the simulator's, the sky hidden
/// near every obstacle) and its reader, the datum the simulator's.
fn receiver(map: &GridMap, seed: u64) -> (SimGnss, tankerino_gnss::NmeaReader) {
    let (lat, lon) = tankerino_config::SIM_GNSS_DATUM;
    let datum = tankerino_gnss::Datum::new(lat, lon).expect("a datum");
    (
        SimGnss::new(map, datum, seed),
        tankerino_gnss::NmeaReader::new(datum),
    )
}

/// Whether `truth` lies inside the 2-sigma ellipse of the estimate's
/// position covariance.
fn within_2sigma(e: &Estimate, truth: (f64, f64)) -> bool {
    let (a, b, d) = (e.covariance[0], e.covariance[1], e.covariance[4]);
    let det = a * d - b * b;
    if !(det > 0.0 && det.is_finite()) {
        return false;
    }
    let (dx, dy) = (truth.0 - e.x, truth.1 - e.y);
    // Mahalanobis distance squared, with the inverse of [[a, b], [b, d]].
    (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det <= 4.0
}

/// Runs one mission.
pub fn run(setup: &Setup) -> Outcome {
    let map = setup.map.clone();
    let (sx, sy, sth) = match &setup.garden {
        Some(g) => g.start_pose(),
        None => start_pose(&map, setup.cut_width).expect("the mower fits somewhere"),
    };
    let world = World::new(map.clone());
    let mut truth = Truth::new(map.clone(), setup.cut_width, (sx, sy));
    if let Some(g) = &setup.garden {
        truth = truth.with_garden(
            tankerino_simulator::garden_truth::GardenTruth::new(g, setup.cut_width)
                .expect("the garden's zones can be tallied"),
        );
    }
    let params = RobotParams::THESIS;
    let mut board = SimBoard {
        state: RobotState {
            x: sx,
            y: sy,
            theta: sth,
            ..Default::default()
        },
        duty: (0, 0),
        world: &world,
        noise: setup.noise,
        rng: NoiseSource::new(setup.seed),
        ticks_per_m: f64::from(params.ticks_per_m),
        sensor_radius: setup.cut_width / 2.0,
        lidar_angle_mdeg: 0,
        ultrasonic_cache: None,
        body: tankerino_simulator::body::Body::bare(setup.cut_width / 2.0),
    };
    let physics = Physics {
        chassis: Chassis::thesis(setup.cut_width / 2.0),
        noise: setup.noise,
        world: &world,
    };
    let mut controller = Controller::new(params);
    let field = || DistanceField::new(&map, 4, 4.2).ok().map(Arc::new);
    let mut localizer = match std::env::var("MCL_PARAMS") {
        Ok(spec) if setup.localizer == "mcl" => Localizer::mcl_with(
            mcl_params(&spec),
            Estimate::at(sx, sy, sth),
            field().expect("a field"),
            setup.seed,
        ),
        _ => Localizer::by_name(
            &setup.localizer,
            Estimate::at(sx, sy, sth),
            field,
            setup.seed,
        )
        .expect("a known localizer"),
    };
    let mut layers = Layers::from_map(&map);
    let planner = mission_planner_by_name(&setup.planner).expect("a known planner");
    let mut mission = Mission::new(planner, setup.cut_width);
    mission.set_safety(setup.guard.then(|| {
        tankerino_map::safety::SafetyPolicy::for_mower(
            setup.cut_width,
            tankerino_config::CONTACT_TOLERANCE_M,
        )
    }));
    let mut ids = Ids(0);
    // On a garden the mission's map is its drivable ground, as in the
    // planner service; else the mapper's.
    let fixed_map = match &setup.garden {
        Some(g) => {
            mission.set_garden(Arc::clone(g), Vec::new());
            if setup.camera {
                mission.set_edge_margin(tankerino_planner::mission::CAMERA_EDGE_MARGIN_M);
            }
            mission.set_map(
                tankerino_coverage::zoned::drive_map(g, DRIVE_MARGIN_M)
                    .expect("the garden's drivable ground"),
            );
            true
        }
        None => {
            mission.set_map(layers.occupancy());
            false
        }
    };
    let mut outputs = mission.operator(OperatorAction::AutopilotOn, 0, &mut ids);
    let mut timing = Histogram::default();
    let mut timing_cpu = Histogram::default();
    let mut active: Option<u64> = None;
    let mut in_contact = false;
    let mut max_heading: f64 = 0.0;
    let max_ms = (setup.max_sim_s * 1000.0) as u64;
    let mut now = 0u64;
    let mut next_report = 0u64;
    let mut next_map = MAP_MS;
    let radius = setup.cut_width / 2.0;
    let mut epoch_reported = false;
    let mut last_pose = (sx, sy);
    let mut last_estimate = Estimate::at(sx, sy, sth);
    let mut first_error_over: Option<f64> = None;
    let mut gnss = setup.gnss.then(|| receiver(&map, setup.seed));
    let mut camera = match (&setup.garden, setup.camera) {
        (Some(g), true) => Some(Camera::fit(g, &mut localizer, setup.seed)),
        _ => None,
    };
    let mut next_frame = 0u64;
    let kidnap = setup.kidnap.map(|k| {
        (
            (k.at_s * 1000.0) as u64,
            ((k.at_s + k.lift_s) * 1000.0) as u64,
            k.pose,
        )
    });
    let mut lifted = false;
    let mut blind_from = (sx, sy);
    let mut set_down_at: Option<u64> = None;
    let (mut found_after_s, mut found_error_m, mut blind_mowing_m) = (None, None, 0.0);
    let (mut reports, mut inside_2sigma) = (0u64, 0u64);
    let mut trace = std::env::var_os("HARNESS_TRACE")
        .and_then(|p| std::fs::File::create(p).ok())
        .map(std::io::BufWriter::new);
    while now < max_ms {
        outputs.extend(mission.poll(now, &mut ids));
        while !outputs.is_empty() {
            let o = outputs.remove(0);
            if let (Output::Skipped { waypoint, reason }, Some(_)) =
                (&o, std::env::var_os("HARNESS_DEBUG"))
            {
                let st = board.state;
                eprintln!(
                    "{:.1} s: waypoint {waypoint} skipped ({reason}) at ({:.2}, {:.2}), guard {:?}",
                    now as f64 / 1000.0,
                    st.x,
                    st.y,
                    mission.guarded()
                );
            }
            if let Output::Plan(job) = &o {
                // The service plans on a worker thread; here, at once.
                let result = job.run();
                outputs.extend(mission.plan_done(result));
                continue;
            }
            if let Output::Request { request, .. } = o {
                match CommandKind::from_u8(request.kind) {
                    Some(CommandKind::Stop) => {
                        // The whole mower stops: the blade too.
                        board.set_blade(false);
                        if let Some(f) =
                            controller.stop(tankerino_firmware::link::Outcome::Stopped, &mut board)
                        {
                            active = None;
                            outputs_status(&mut mission, f.id, f.outcome as u8);
                        }
                    }
                    // The blade runs at once, beside a motion, as the
                    // firmware runs it.
                    // Off the ground the firmware refuses the blade too.
                    Some(CommandKind::Blade) if lifted => {}
                    Some(CommandKind::Blade) => {
                        if let Ok(Command::Blade { on }) = wire_command(&request, &params) {
                            board.set_blade(on);
                            outputs_status(
                                &mut mission,
                                request.id,
                                tankerino_firmware::link::Outcome::Completed as u8,
                            );
                        }
                    }
                    // Off the ground the firmware refuses every move.
                    Some(_) if lifted => {}
                    Some(_) if active.is_none() => {
                        if let Ok(cmd) = wire_command(&request, &params) {
                            if !matches!(cmd, Command::Stop)
                                && controller.start(request.id, cmd, now, &mut board).is_ok()
                            {
                                active = Some(request.id);
                            }
                        }
                    }
                    // A repeat of the running command: the firmware's dedupe.
                    _ => {}
                }
            }
        }
        if let Some((up, down, pose)) = kidnap {
            if now == up {
                lifted = true;
                board.set_blade(false);
                if let Some(f) =
                    controller.stop(tankerino_firmware::link::Outcome::Lifted, &mut board)
                {
                    active = None;
                    outputs_status(&mut mission, f.id, f.outcome as u8);
                }
            }
            if now == down {
                lifted = false;
                board.state.x = pose.0;
                board.state.y = pose.1;
                board.state.theta = pose.2;
                set_down_at = Some(now);
            }
        }
        let out = controller.step(now, &mut board);
        if let Some(f) = out.finished {
            active = None;
            outputs_status(&mut mission, f.id, f.outcome as u8);
        }
        let step = physics.step(
            &mut board.state,
            board.duty,
            STEP_MS as f64 / 1000.0,
            &mut board.rng,
            in_contact,
        );
        in_contact = step.in_contact;
        truth.observe(now, &board.state, step.moved, step.new_contact);
        if step.new_contact && std::env::var_os("HARNESS_DEBUG").is_some() {
            let st = board.state;
            let e = last_estimate;
            eprintln!(
                "contact at {:.1} s: true ({:.3}, {:.3}, {:.1} deg) estimate error {:.3} m, {:.1} deg, sigma {:.3} m",
                now as f64 / 1000.0,
                st.x,
                st.y,
                st.theta.to_degrees(),
                (e.x - st.x).hypot(e.y - st.y),
                tankerino_localizer::sensors::wrap(e.theta - st.theta).to_degrees(),
                e.covariance[0].max(e.covariance[4]).sqrt()
            );
        }
        if now >= next_report || out.scan_reading.is_some() {
            next_report = now + REPORT_MS;
            let (ticks_left, ticks_right) = board.ticks();
            let (lidar_angle_mdeg, lidar_mm) = match out.scan_reading {
                Some(r) => r,
                None => (board.angle_mdeg(), board.range_mm()),
            };
            let m = Measurement {
                epoch: 1,
                device_time_ms: now,
                ticks_left,
                ticks_right,
                ultrasonic_mm: board.ranges_mm(),
                lidar_mm,
                lidar_angle_mdeg,
                heading_mdeg: board.heading_mdeg(),
                active_command: controller.active_id().unwrap_or(0),
                flags: (if board.state.blade_on {
                    tankerino_ipc_types::report_flags::BLADE
                } else {
                    0
                }) | (if lifted {
                    tankerino_ipc_types::report_flags::LIFTED
                } else {
                    0
                }),
            };
            let mut m = m;
            if let Ok(mask) = std::env::var("HARNESS_MASK") {
                // Debugging: hide readings from the localizer (u0..u4, lidar).
                for k in 0..5 {
                    if mask.contains(&format!("u{k}")) {
                        m.ultrasonic_mm[k] = 0;
                    }
                }
                if mask.contains("lidar") {
                    m.lidar_mm = 0;
                }
            }
            let t0 = Instant::now();
            let c0 = thread_cpu_time();
            let mut e = localizer.update(&m);
            if epoch_reported {
                timing.record(t0.elapsed().as_micros() as u64);
                timing_cpu.record((thread_cpu_time().saturating_sub(c0)).as_micros() as u64);
            }
            epoch_reported = true;
            if let Some((rx, reader)) = gnss.as_mut() {
                if let Some(line) = rx.epoch(now, (board.state.x, board.state.y)) {
                    for r in reader.push(line.as_bytes()) {
                        if let tankerino_gnss::Reading::Fix(f) = r {
                            e = localizer.update_position(f.east_m, f.north_m, f.sigma_m);
                        }
                    }
                }
            }
            if let Some(cam) = camera.as_mut() {
                if now >= next_frame {
                    next_frame = now + tankerino_simulator::camera::FRAME_PERIOD_MS;
                    let st = board.state;
                    let seen = cam.look(now, (st.x, st.y, st.theta));
                    e = localizer.update_lawn(&seen);
                }
            }
            reports += 1;
            if within_2sigma(&e, (board.state.x, board.state.y)) {
                inside_2sigma += 1;
            }
            truth.estimate(now, e.x, e.y);
            last_estimate = e;
            if first_error_over.is_none()
                && (e.x - board.state.x).hypot(e.y - board.state.y) > ERROR_BOUND_M
            {
                first_error_over = Some(now as f64 / 1000.0);
            }
            if let Some(t) = trace.as_mut() {
                use std::io::Write;
                let st = board.state;
                let _ = writeln!(
                    t,
                    "{now},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{},{},{:?},{:?},{}",
                    st.x,
                    st.y,
                    st.theta,
                    e.x,
                    e.y,
                    e.theta,
                    e.covariance[0].sqrt(),
                    e.covariance[4].sqrt(),
                    e.covariance[8].sqrt(),
                    board.duty.0,
                    board.duty.1,
                    m.ticks_left,
                    m.ticks_right,
                    m.ultrasonic_mm,
                    m.lidar_mm,
                    m.heading_mdeg
                );
            }
            max_heading = max_heading
                .max(tankerino_localizer::sensors::wrap(e.theta - board.state.theta).abs());
            mission.set_pose(e.x, e.y, e.theta);
            mission.set_covariance(e.covariance);
            mission.blade_reported(m.flags & tankerino_ipc_types::report_flags::BLADE != 0);
            mission.lifted_reported(lifted);
            if let Some(t) = set_down_at {
                let error = (e.x - board.state.x).hypot(e.y - board.state.y);
                if found_after_s.is_none() && now > t + REPORT_MS && !mission.searching() {
                    found_after_s = Some((now - t) as f64 / 1000.0);
                    found_error_m = Some(error);
                }
                if error > ERROR_BOUND_M && board.state.blade_on {
                    blind_mowing_m +=
                        (board.state.x - blind_from.0).hypot(board.state.y - blind_from.1);
                }
                blind_from = (board.state.x, board.state.y);
            }
            let sigma_m = e.covariance[0].max(e.covariance[4]).max(0.0).sqrt();
            let sigma_rad = e.covariance[8].max(0.0).sqrt();
            layers.mow_segment(last_pose, (e.x, e.y), radius, 0.5);
            last_pose = (e.x, e.y);
            for ray in rays(
                e.x,
                e.y,
                e.theta,
                &m.ultrasonic_mm,
                m.lidar_mm,
                m.lidar_angle_mdeg,
            ) {
                layers.integrate_uncertain(&ray, sigma_m, sigma_rad);
            }
        }
        if now >= next_map {
            next_map = now + MAP_MS;
            if !fixed_map {
                mission.set_map(layers.occupancy());
            }
            layers.record_progress(now, 10_000);
        }
        if mission.phase() == Phase::Completed && active.is_none() {
            break;
        }
        now += STEP_MS;
    }
    let (rms_m, max_m) = truth.pose_errors();
    let (explored_pct, visited_pct) = layers.percentages();
    let believed = layers.occupancy();
    let false_occupied = map
        .cells()
        .iter()
        .zip(believed.cells())
        .filter(|(t, b)| **t == tankerino_map::Cell::Free && **b == tankerino_map::Cell::Occupied)
        .count();
    if std::env::var_os("HARNESS_DEBUG").is_some() {
        let d = tankerino_map::distance_to_blocked(&map, |c| c != tankerino_map::Cell::Free);
        let mut hist = [0usize; 8];
        for (i, (t, b)) in map.cells().iter().zip(believed.cells()).enumerate() {
            if *t == tankerino_map::Cell::Free && *b == tankerino_map::Cell::Occupied {
                hist[((d[i] / map.resolution()).round() as usize).min(7)] += 1;
            }
        }
        eprintln!("false obstacles by distance to a true one (cells): {hist:?}");
        let eroded = map
            .cells()
            .iter()
            .zip(believed.cells())
            .filter(|(t, b)| {
                **t != tankerino_map::Cell::Free && **b != tankerino_map::Cell::Occupied
            })
            .count();
        eprintln!("true obstacle cells believed free: {eroded}");
        eprintln!(
            "plan error: {:?}, phase {:?}, plan {} waypoints",
            mission.plan_error(),
            mission.phase(),
            mission.plan().0.len()
        );
        for (i, (t, b)) in map.cells().iter().zip(believed.cells()).enumerate() {
            if *t == tankerino_map::Cell::Free && *b == tankerino_map::Cell::Occupied {
                eprintln!(
                    "  false obstacle at cell ({}, {})",
                    i % map.width(),
                    i / map.width()
                );
            }
        }
    }
    let missed_free = map
        .cells()
        .iter()
        .zip(layers.visited())
        .filter(|(t, v)| **t == tankerino_map::Cell::Free && !**v)
        .count();
    let (no_go_m, off_limits_m, zones) = match (truth.garden(), &setup.garden) {
        (Some(t), Some(g)) => (
            t.no_go_violation_m,
            t.outside_m,
            g.zones
                .iter()
                .zip(t.zone_counts())
                .map(|(z, ((reach, cut), _))| {
                    (z.name.clone(), 100.0 * cut as f64 / reach.max(1) as f64)
                })
                .collect(),
        ),
        _ => (0.0, 0.0, Vec::new()),
    };
    Outcome {
        sim_s: now as f64 / 1000.0,
        no_go_m,
        off_limits_m,
        zones,
        completed: mission.phase() == Phase::Completed,
        coverage_pct: 100.0 * f64::from(truth.mowed_count())
            / f64::from(truth.reachable_count().max(1)),
        collisions: truth.collisions,
        outside_cells: truth.outside_count(),
        first_collision_s: truth.first_collision_ms.map(|t| t as f64 / 1000.0),
        first_outside_s: truth.first_outside_ms.map(|t| t as f64 / 1000.0),
        rms_m,
        max_m,
        max_heading_rad: max_heading,
        first_error_over_s: first_error_over,
        inside_2sigma_pct: 100.0 * inside_2sigma as f64 / reports.max(1) as f64,
        gnss_fixes: gnss.as_ref().map_or(0, |(_, r)| r.stats().fixes),
        gnss_refused: gnss.as_ref().map_or(0, |(_, r)| r.stats().refused()),
        camera_frames: camera.as_ref().map_or(0, |c| c.frames),
        found_after_s,
        found_error_m,
        blind_mowing_m,
        update: timing.summary(),
        update_cpu: timing_cpu.summary(),
        explored_pct,
        visited_pct,
        commands: mission.requested(),
        false_occupied,
        missed_free,
    }
}

fn outputs_status(mission: &mut Mission, id: u64, outcome: u8) {
    let _ = mission.status(&CommandStatus {
        id,
        state: CommandState::Done as u8,
        reason: outcome,
        ..Default::default()
    });
}

/// Filter parameters from `name=value,...` over the defaults (for tuning).
fn mcl_params(spec: &str) -> tankerino_localizer::mcl::MclParams {
    let mut p = tankerino_localizer::mcl::MclParams::default();
    for kv in spec.split(',').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').expect("name=value");
        let v: f64 = v.parse().expect("a number");
        match k {
            "particles" => p.particles = v as usize,
            "range_weight" => p.range_weight = v,
            "range_outlier" => p.range_outlier = v,
            "missing_echo" => p.missing_echo = v,
            "compass_weight" => p.compass_weight = v,
            "compass_sigma" => p.compass_sigma = v,
            "max_injection" => p.max_injection = v,
            "straight_slip_sigma" => p.straight_slip_sigma = v,
            "white_trans" => p.white_trans = v,
            "update_min_m" => p.update_min_m = v,
            "scale_bias_sigma" => p.scale_bias_sigma = v,
            "injection_m" => p.injection_m = v,
            "resample_below" => p.resample_below = v,
            "unseen_error_m" => p.unseen_error_m = v,
            "compass_every_m" => p.compass_every_m = v,
            "compass_every_rad" => p.compass_every_rad = v,
            "lawn_compass_every_m" => p.lawn_compass_every_m = v,
            "lawn_compass_every_rad" => p.lawn_compass_every_rad = v,
            other => panic!("unknown parameter {other}"),
        }
    }
    p
}
