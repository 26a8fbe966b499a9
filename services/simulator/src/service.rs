//! The simulator's process shell: paces simulated time against the wall
//! clock, moves bytes between the pty and the firmware core, steps the
//! physics, and publishes the ground truth.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use tankerino_config::{start_pose, MissionConfig, BODY_RADIUS_M};
use tankerino_firmware::device::{Device, DeviceConfig, DeviceStats};
use tankerino_firmware::link::MAX_FRAME;
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_ipc_types::GroundTruth;
use tankerino_map::encode_png;
use tankerino_model::sensors::ULTRASONIC_RADIUS_M;

use crate::board::SimBoard;
use crate::faults::{FaultSpec, FaultyLine, BAUD};
use crate::noise::{NoiseModel, NoiseSource};
use crate::pty::Pty;
use crate::robot::{Chassis, Physics, RobotState};
use crate::truth::Truth;
use crate::world::World;

/// Simulated control period, milliseconds (the firmware's loop rate).
pub const CONTROL_PERIOD_MS: u64 = 10;
/// Ground truth is taken this often, simulated milliseconds, and published
/// when it changed.
const TRUTH_PERIOD_MS: u64 = 100;
/// Unchanged ground truth (a robot standing) is published again this
/// often, simulated milliseconds: its clock is all that moved.
const TRUTH_REPEAT_MS: u64 = 1_000;

/// Whether `now` differs from `last` in more than its time.
fn truth_changed(last: &GroundTruth, now: &GroundTruth) -> bool {
    GroundTruth {
        sim_time_ms: now.sim_time_ms,
        ..*last
    } != *now
}
/// The ground truth's mowed map, written in the state directory at the end.
pub const MOWED_FILE: &str = "mowed.png";
/// The true path, one `sim_ms,x,y,theta` line per ground-truth period, in
/// the state directory.
pub const TRUTH_PATH_FILE: &str = "truth-path.csv";

/// A fresh boot epoch: the clock's nanoseconds mixed with the pid, never 0.
fn new_epoch() -> u32 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mixed = t ^ u64::from(std::process::id()).rotate_left(32);
    ((mixed ^ (mixed >> 32)) as u32).max(1)
}

/// Runs the simulator until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let map = cfg
        .load_map()
        .with_context(|| format!("loading map {}", cfg.map))?;
    let (sx, sy, stheta) =
        start_pose(&map, cfg.cut_width_m).context("the map has no place where the mower fits")?;
    let world = World::new(map.clone());
    let mut truth = Truth::new(map, cfg.cut_width_m, (sx, sy));
    let noise = NoiseModel::for_level(cfg.noise);
    let physics = Physics {
        chassis: Chassis::thesis(BODY_RADIUS_M),
        noise,
        world: &world,
    };
    let faults = FaultSpec::parse(&cfg.faults).map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
    let mut to_robot = FaultyLine::new(faults.to_robot, cfg.seed ^ 0x7472).with_baud(BAUD);
    let mut to_host = FaultyLine::new(faults.to_host, cfg.seed ^ 0x6873).with_baud(BAUD);
    let mut resets = faults.resets_ms.iter().copied().peekable();
    let device_cfg = DeviceConfig::new(new_epoch());
    let mut device = Device::new(device_cfg);
    // The device's clock counts from its boot; the simulator's from its start.
    let mut boot_ms = 0u64;
    let mut reset_count = 0u32;
    // Counters of earlier boots (a reset clears the device's own).
    let mut earlier = DeviceStats::default();
    let mut deadman_trips_seen = 0u32;
    let mut deadman_latency_max_ms = 0u64;
    let mut board = SimBoard {
        state: RobotState {
            x: sx,
            y: sy,
            theta: stheta,
            ..Default::default()
        },
        duty: (0, 0),
        world: &world,
        noise,
        rng: NoiseSource::new(cfg.seed),
        ticks_per_m: f64::from(device_cfg.params.ticks_per_m),
        sensor_radius: ULTRASONIC_RADIUS_M,
        lidar_angle_mdeg: 0,
        ultrasonic_cache: None,
    };

    let pty = Pty::open(&cfg.serial_device).with_context(|| {
        format!(
            "opening a pseudo-terminal at {}",
            cfg.serial_device.display()
        )
    })?;
    tracing::info!(terminal = %pty.terminal().display(), link = %cfg.serial_device.display(), epoch = device.epoch(), "robot simulated behind a pty");

    let iox = cfg.iox_config()?;
    let node = create_node("simulator", &iox)?;
    let ports = Ports::new(&node);
    let truth_pub = ports.ground_truth()?.sender()?;
    let pose_sub = ports.pose()?.receiver()?;
    let mut beats = Heartbeats::open(&ports, "simulator")?;
    let mut exec_log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(cfg.state_file("executions.log"))
        .context("opening the execution log")?;

    let mut truth_path = std::io::BufWriter::new(
        std::fs::File::create(cfg.state_file(TRUTH_PATH_FILE))
            .context("creating the true path file")?,
    );
    writeln!(truth_path, "sim_ms,x,y,theta").context("writing the true path")?;
    let speed = cfg.speed.max(0.01);
    let wall_start = Instant::now();
    let mut sim_ms: u64 = 0;
    let mut in_contact = false;
    let mut rx = [0u8; 4096];
    let mut tx = [0u8; MAX_FRAME];
    let mut next_truth_ms = 0;
    let mut truth_sent: Option<GroundTruth> = None;
    let dt = CONTROL_PERIOD_MS as f64 / 1000.0;
    // Simulated time advances one control period at a time, paced at
    // `speed` times the wall clock; between periods the loop sleeps, and
    // wakes for poses (the localization error against the truth) and for
    // its heartbeat, which is in wall time whatever the speed.
    let waits = waitset()?;
    let poses_ready = waits.attach_notification(&pose_sub)?;
    let beat_tick = waits.attach_interval(HEARTBEAT_PERIOD)?;
    beats.beat()?;
    'mission: loop {
        sim_ms += CONTROL_PERIOD_MS;
        let due = wall_start + Duration::from_secs_f64(sim_ms as f64 / 1000.0 / speed);
        loop {
            let left = due.saturating_duration_since(Instant::now());
            let (mut beat, mut poses) = (false, false);
            if !wait(&waits, Some(left), |id| {
                beat |= id.has_event_from(&beat_tick);
                poses |= id.has_event_from(&poses_ready);
            })? {
                break 'mission;
            }
            if beat {
                beats.beat().context("publishing heartbeat")?;
            }
            if poses {
                pose_sub.clear_wakeups();
            }
            if left.is_zero() || Instant::now() >= due {
                break;
            }
        }
        if resets.peek().is_some_and(|&t| sim_ms >= t) {
            resets.next();
            // The board resets: the motors stop, the firmware forgets
            // everything, the encoders count from zero, a new epoch.
            let s = device.stats();
            earlier.duplicates += s.duplicates;
            earlier.deadman_trips += s.deadman_trips;
            device = Device::new(DeviceConfig::new(new_epoch()));
            boot_ms = sim_ms;
            deadman_trips_seen = 0;
            board.duty = (0, 0);
            board.state.wheel_left = 0.0;
            board.state.wheel_right = 0.0;
            board.lidar_angle_mdeg = 0;
            reset_count += 1;
            tracing::warn!(
                sim_s = sim_ms / 1000,
                epoch = device.epoch(),
                "board reset injected"
            );
        }
        let device_ms = sim_ms - boot_ms;
        let n = pty.read_available(&mut rx);
        to_robot.push(&rx[..n], sim_ms);
        let bytes = to_robot.pull(sim_ms);
        device.handle_bytes(&bytes, device_ms, &mut board);
        device.tick(device_ms, &mut board);
        let trips = device.stats().deadman_trips;
        if trips > deadman_trips_seen {
            deadman_trips_seen = trips;
            deadman_latency_max_ms =
                deadman_latency_max_ms.max(device_ms - device.last_host_frame_ms());
        }
        let step = physics.step(&mut board.state, board.duty, dt, &mut board.rng, in_contact);
        in_contact = step.in_contact;
        truth.observe(sim_ms, &board.state, step.moved, step.new_contact);
        while let Some(id) = device.poll_executed() {
            truth.executed(id);
            // One write per line: a kill leaves no line half written.
            let line = format!("{} {} {}\n", device.epoch(), id, sim_ms);
            exec_log
                .write_all(line.as_bytes())
                .context("writing the execution log")?;
        }
        while let Some(len) = device.poll_transmit(&mut tx) {
            to_host.push(&tx[..len], sim_ms);
        }
        let out = to_host.pull(sim_ms);
        if !out.is_empty() {
            pty.write_frame(&out);
        }
        while let Ok(Some(pose)) = pose_sub.receive() {
            if pose.epoch == device.epoch() {
                truth.estimate(pose.device_time_ms + boot_ms, pose.x, pose.y);
            }
        }
        if sim_ms >= next_truth_ms {
            next_truth_ms = sim_ms + TRUTH_PERIOD_MS;
            let (rms, max) = truth.pose_errors();
            let (executions, twice) = truth.executions();
            let gt = GroundTruth {
                sim_time_ms: sim_ms,
                x: board.state.x,
                y: board.state.y,
                theta: board.state.theta,
                reachable_cells: truth.reachable_count(),
                mowed_cells: truth.mowed_count(),
                collisions: truth.collisions,
                outside_area_cells: truth.outside_count(),
                path_length_m: truth.path_length_m,
                turns: truth.turns.turns(),
                executions,
                executed_twice: twice,
                pose_rms_error_m: rms,
                pose_max_error_m: max,
                resets: reset_count,
                duplicates_suppressed: earlier.duplicates + device.stats().duplicates,
                deadman_trips: earlier.deadman_trips + device.stats().deadman_trips,
                deadman_latency_max_ms,
                faults_injected: [to_robot.stats(), to_host.stats()]
                    .iter()
                    .map(|s| s.dropped + s.corrupted + s.duplicated + s.reordered + s.split)
                    .sum(),
            };
            let due = truth_sent.is_none_or(|last| {
                truth_changed(&last, &gt) || sim_ms >= last.sim_time_ms + TRUTH_REPEAT_MS
            });
            if due {
                truth_sent = Some(gt);
                truth_pub.send_copy(gt).context("publishing ground truth")?;
            }
            writeln!(
                truth_path,
                "{sim_ms},{:.4},{:.4},{:.4}",
                board.state.x, board.state.y, board.state.theta
            )
            .context("writing the true path")?;
        }
    }
    tracing::info!(sim_s = sim_ms / 1000, "simulator stopping");
    truth_path.flush().context("writing the true path")?;
    let mowed = cfg.state_file(MOWED_FILE);
    if let Err(e) = std::fs::write(&mowed, encode_png(&truth.mowed_map())) {
        tracing::warn!(file = %mowed.display(), "cannot write the mowed map: {e}");
    }
    Ok(())
}
