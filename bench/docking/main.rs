//! The docking benchmark: the mission's way home and into the dock, tried
//! from many places of an owner's garden, in one process without pacing
//! or IPC. The simulated robot (world, physics, noise, the body with its
//! dock) runs the whole firmware core (`Device`: the frames, the dead-man
//! switch, the contacts ending the run in); the real localizer (MCL on the
//! garden's world) and the real mission (`go_home`: the garden's transit
//! ways, the turn in, the run in, backing out and trying again) drive it,
//! with the values the services exchange over iceoryx2.
//!
//! ```text
//! cargo run --release --example docking-bench -- [--trials 100] [--seeds 1,2,3] \
//!     [--noise realistic|ideal] GARDEN.geojson...
//! ```
//!
//! Each trial puts the mower at a random clear place of the drivable
//! ground at least 2 m from the dock, heading anywhere, and sends it home.
//! Prints one line per garden and seed: dockings made of tried trials,
//! made at the first run in, runs in per docking, the time home, and how
//! far the docked mower stood from the dock's centre line.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use tankerino_config::day::DockPose;
use tankerino_config::BODY_RADIUS_M;
use tankerino_coverage::mission_planner_by_name;
use tankerino_coverage::zoned::drive_map;
use tankerino_firmware::device::{Device, DeviceConfig};
use tankerino_firmware::link::{decode_frame, DeviceFrame, DeviceMsg, HostFrame, MAX_FRAME};
use tankerino_garden::Garden;
use tankerino_ipc_types::{CommandState, CommandStatus};
use tankerino_localizer::estimator::{Localizer, Measurement};
use tankerino_localizer::field::DistanceField;
use tankerino_localizer::odometry::Estimate;
use tankerino_map::reach::clearance_mask;
use tankerino_planner::mission::{Errand, ErrandEvent, IdSource, Mission, Output, Plan};
use tankerino_serial_gateway::service::wire_command;
use tankerino_simulator::board::SimBoard;
use tankerino_simulator::body::Body;
use tankerino_simulator::noise::{NoiseModel, NoiseSource};
use tankerino_simulator::robot::{Chassis, Physics, RobotState};
use tankerino_simulator::world::World;

/// Control period of the firmware, ms.
const STEP_MS: u64 = 10;
/// The host's heartbeat to the dead-man switch, ms.
const HEARTBEAT_MS: u64 = 100;
/// A trial that has not docked after this long has failed, simulated ms.
const TRIAL_MS: u64 = 10 * 60_000;
/// Starts at least this far from the dock, metres.
const MIN_START_M: f64 = 2.0;

struct Ids(u64);

impl IdSource for Ids {
    fn next_id(&mut self) -> u64 {
        self.0 += 1;
        self.0
    }
}

/// What the trials of one garden and seed came to.
#[derive(Default)]
struct Tally {
    trials: u32,
    made: u32,
    first_run: u32,
    runs: u32,
    home_s: Vec<f64>,
    lateral_m: Vec<f64>,
}

/// A small seeded generator for the trials' start poses (the noise has
/// its own).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn run(garden: &Garden, noise: NoiseModel, seed: u64, trials: u32) -> Tally {
    let d = garden.dock.expect("the garden has a dock");
    let dock = DockPose {
        x: d.position.0,
        y: d.position.1,
        heading_deg: d.heading_deg,
    };
    let world_map = garden.world_map();
    let world = World::new(world_map.clone());
    let drive = drive_map(garden, 0.03).expect("the drivable ground");
    let clear = clearance_mask(&drive, BODY_RADIUS_M + 0.1);
    let field = DistanceField::new(&world_map, 4, 4.2).ok().map(Arc::new);
    let params = DeviceConfig::new(1).params;
    let mut board = SimBoard {
        state: RobotState::default(),
        duty: (0, 0),
        world: &world,
        noise,
        rng: NoiseSource::new(seed),
        ticks_per_m: f64::from(params.ticks_per_m),
        sensor_radius: tankerino_model::sensors::ULTRASONIC_RADIUS_M,
        lidar_angle_mdeg: 0,
        ultrasonic_cache: None,
        body: Body::new(50.0, Some(dock), BODY_RADIUS_M, Vec::new(), Vec::new()).unlimited(),
    };
    let physics = Physics {
        chassis: Chassis::thesis(BODY_RADIUS_M),
        noise,
        world: &world,
    };
    let mut pick = Lcg(seed ^ 0x5eed);
    let mut tally = Tally::default();
    let mut ids = Ids(0);
    let mut now = 0u64;
    for _ in 0..trials {
        // A clear start 2 m or more from the dock, heading anywhere.
        let (sx, sy) = loop {
            let i = (pick.next() * clear.len() as f64) as usize % clear.len();
            if !clear[i] {
                continue;
            }
            let (x, y) = drive.cell_center((i % drive.width()) as i64, (i / drive.width()) as i64);
            if (x - dock.x).hypot(y - dock.y) >= MIN_START_M {
                break (x, y);
            }
        };
        let theta = (pick.next() * 2.0 - 1.0) * std::f64::consts::PI;
        board.state = RobotState {
            x: sx,
            y: sy,
            theta,
            ..RobotState::default()
        };
        board.duty = (0, 0);
        let mut device = Device::new(DeviceConfig::new(1));
        let mut localizer = Localizer::by_name(
            "mcl",
            Estimate::at(sx, sy, theta),
            || field.clone(),
            seed.wrapping_add(u64::from(tally.trials)),
        )
        .expect("MCL");
        let mut mission = Mission::new(mission_planner_by_name("swath").unwrap(), 0.25);
        mission.set_garden(Arc::new(garden.clone()), Vec::new());
        mission.set_map(drive.clone());
        mission.set_dock(dock);
        // Mowing done here: nothing left but the way home.
        mission.resume(Plan::cut_all_along(vec![(sx, sy)]), 1);
        mission.set_pose(sx, sy, theta);
        let mut out = mission.operator(
            tankerino_ipc_types::OperatorAction::AutopilotOn,
            0,
            &mut ids,
        );
        mission.go_home();
        device.handle_frame(HostFrame::Arm, 0, &mut board);
        let start = now;
        let mut runs = 0;
        let mut seq = 0;
        let mut in_contact = false;
        tally.trials += 1;
        let mut tx = [0u8; MAX_FRAME];
        let done = loop {
            out.extend(mission.poll(now - start, &mut ids));
            for o in out.drain(..) {
                match o {
                    Output::Request { request, .. } => {
                        if let Ok(command) = wire_command(&request, &params) {
                            let frame = HostFrame::Command {
                                id: request.id,
                                board: 0,
                                after: 0,
                                command,
                            };
                            device.handle_frame(frame, now - start, &mut board);
                        }
                    }
                    Output::Errand(ErrandEvent::DockTried) => runs += 1,
                    Output::Errand(ErrandEvent::DockFailed) => break,
                    _ => {}
                }
            }
            if mission.errand() == Some(Errand::Docked) {
                break true;
            }
            if now - start > TRIAL_MS {
                break false;
            }
            let t = now - start;
            if t.is_multiple_of(HEARTBEAT_MS) {
                seq += 1;
                device.handle_frame(HostFrame::Heartbeat { seq }, t, &mut board);
            }
            board.body.now_ms = now;
            device.tick(t, &mut board);
            in_contact = physics
                .step(
                    &mut board.state,
                    board.duty,
                    STEP_MS as f64 / 1000.0,
                    &mut board.rng,
                    in_contact,
                )
                .in_contact;
            let s = board.state;
            board
                .body
                .step(now, STEP_MS as f64 / 1000.0, &s, board.duty);
            while let Some(n) = device.poll_transmit(&mut tx) {
                let Ok(f) = decode_frame::<DeviceFrame>(&mut tx[..n - 1]) else {
                    continue;
                };
                match f.msg {
                    DeviceMsg::Done { id, outcome, .. } => {
                        out.extend(mission.status(&CommandStatus {
                            id,
                            state: CommandState::Done as u8,
                            reason: outcome as u8,
                            ..Default::default()
                        }));
                    }
                    DeviceMsg::Nak { id, reason } => {
                        out.extend(mission.status(&CommandStatus {
                            id,
                            state: CommandState::Refused as u8,
                            reason: reason as u8,
                            ..Default::default()
                        }));
                    }
                    DeviceMsg::Ack { id } => {
                        out.extend(mission.status(&CommandStatus {
                            id,
                            state: CommandState::Accepted as u8,
                            ..Default::default()
                        }));
                    }
                    DeviceMsg::Report(r) => {
                        let e = localizer.update(&Measurement {
                            epoch: 1,
                            device_time_ms: r.time_ms,
                            ticks_left: r.ticks_left,
                            ticks_right: r.ticks_right,
                            ultrasonic_mm: r.ultrasonic_mm,
                            lidar_mm: r.lidar_mm,
                            lidar_angle_mdeg: r.lidar_angle_mdeg,
                            heading_mdeg: r.heading_mdeg,
                            active_command: r.active_id,
                            flags: r.flags,
                        });
                        mission.set_pose(e.x, e.y, e.theta);
                        mission.set_covariance(e.covariance);
                        mission.blade_reported(
                            r.flags & tankerino_firmware::link::report_flags::BLADE != 0,
                        );
                    }
                }
            }
            now += STEP_MS;
        };
        tally.runs += runs;
        if !done && std::env::var_os("DOCKING_DEBUG").is_some() {
            let st = board.state;
            let (dx, dy, h) = dock.docked(BODY_RADIUS_M);
            let est = mission.pose().unwrap_or_default();
            eprintln!(
                "failed from ({sx:.2}, {sy:.2}) after {runs} runs, {:.0} s: true ({:.3}, {:.3}, {:.1} deg), estimate ({:.3}, {:.3}, {:.1} deg), docked pose ({dx:.3}, {dy:.3}, {:.1} deg), errand {:?}",
                (now - start) as f64 / 1000.0,
                st.x,
                st.y,
                st.theta.to_degrees(),
                est.0,
                est.1,
                est.2.to_degrees(),
                h.to_degrees(),
                mission.errand()
            );
        }
        if done {
            tally.made += 1;
            tally.first_run += u32::from(runs == 1);
            tally.home_s.push((now - start) as f64 / 1000.0);
            let (dx, dy, h) = dock.docked(BODY_RADIUS_M);
            let s = board.state;
            tally
                .lateral_m
                .push(((s.x - dx) * h.sin() - (s.y - dy) * h.cos()).abs());
        }
        // The next trial starts on a fresh board far from this one's time.
        now += 60_000;
    }
    tally
}

fn main() -> ExitCode {
    let mut trials = 100;
    let mut seeds = vec![1u64];
    let mut noise = NoiseModel::REALISTIC;
    let mut gardens = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| {
            args.next().unwrap_or_else(|| {
                eprintln!("{name} needs a value");
                std::process::exit(2)
            })
        };
        match a.as_str() {
            "--trials" => trials = value("--trials").parse().unwrap_or(100),
            "--seeds" => {
                seeds = value("--seeds")
                    .split(',')
                    .filter_map(|s| s.trim().parse().ok())
                    .collect();
            }
            "--noise" => {
                noise = match value("--noise").as_str() {
                    "ideal" => NoiseModel::IDEAL,
                    _ => NoiseModel::REALISTIC,
                }
            }
            g => gardens.push(g.to_string()),
        }
    }
    if gardens.is_empty() {
        eprintln!("usage: docking-bench [--trials N] [--seeds 1,2,3] [--noise realistic|ideal] GARDEN.geojson...");
        return ExitCode::from(2);
    }
    println!("| garden | seed | docked / trials | at the first run in | runs in per docking | time home p50 / max | off the centre line max |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let (mut all_made, mut all_trials) = (0, 0);
    for g in &gardens {
        let garden = match tankerino_config::read_garden(Path::new(g)) {
            Ok(garden) if garden.dock.is_some() => garden,
            Ok(_) => {
                eprintln!("{g}: the garden has no dock");
                return ExitCode::from(2);
            }
            Err(e) => {
                eprintln!("{g}: {e}");
                return ExitCode::from(2);
            }
        };
        for &seed in &seeds {
            let mut t = run(&garden, noise, seed, trials);
            t.home_s.sort_by(f64::total_cmp);
            let p50 = t.home_s.get(t.home_s.len() / 2).copied().unwrap_or(0.0);
            let max = t.home_s.last().copied().unwrap_or(0.0);
            let lateral = t.lateral_m.iter().copied().fold(0.0, f64::max);
            let name = Path::new(g)
                .file_stem()
                .unwrap_or_default()
                .to_string_lossy();
            println!(
                "| {name} | {seed} | {} / {} | {} | {:.2} | {p50:.0} s / {max:.0} s | {:.3} m |",
                t.made,
                t.trials,
                t.first_run,
                f64::from(t.runs) / f64::from(t.made.max(1)),
                lateral
            );
            all_made += t.made;
            all_trials += t.trials;
        }
    }
    println!("all: {all_made} of {all_trials} dockings made");
    ExitCode::SUCCESS
}
