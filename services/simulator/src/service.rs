//! The simulator's process shell: paces simulated time against the wall
//! clock, moves bytes between the pty and the firmware core, steps the
//! physics, and publishes the ground truth.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::iter::Peekable;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use tankerino_config::day::{read_saved_schedule, SCHEDULE_FILE};
use tankerino_config::{MissionClock, MissionConfig, BODY_RADIUS_M};
use tankerino_firmware::device::{Device, DeviceConfig, DeviceStats};
use tankerino_firmware::link::MAX_FRAME;
use tankerino_ipc_types::channel::{Receiver, Sender, SliceSender};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Guard, Waits};
use tankerino_ipc_types::{
    frame_format, BodyTruth, FrameHeader, GroundTruth, OperatorAction, OperatorCommand, Pose,
    ZoneTruth, MAX_ZONES,
};

// Every zone of a garden has its place in the ground truth.
const _: () = assert!(tankerino_garden::MAX_ZONES <= MAX_ZONES);
use tankerino_map::{encode_png, GridMap};
use tankerino_model::sensors::ULTRASONIC_RADIUS_M;

use crate::board::SimBoard;
use crate::body::Body;
use crate::camera::SimCamera;
use crate::faults::{FaultSpec, FaultyLine, BAUD};
use crate::garden_truth::GardenTruth;
use crate::gnss::SimGnss;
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
/// The true path, one `sim_ms,x,y,theta,blade` line per ground-truth
/// period (blade 1 while the cutting disk turns), in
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

/// Runs the simulator until SIGTERM or SIGINT. SIGUSR1 cuts the robot's
/// power: the board boots again where the mower stands (the supervisor's
/// power cut, which kills the brain's processes at the same moment).
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let map = cfg
        .load_map()
        .with_context(|| format!("loading map {}", cfg.map))?;
    let start = cfg.start_pose(&map)?;
    let world = World::new(map.clone());
    let robot = Robot::new(cfg, &world, map, start)?;
    let pty = open_pty(cfg, robot.device.epoch())?;
    let gnss = open_gnss(cfg, robot.physics.world.map())?;
    let iox = cfg.iox_config()?;
    let node = create_node("simulator", &iox)?;
    let ports = Ports::new(&node);
    let (mut sim, poses) = Simulator::open(cfg, robot, &ports)?;
    sim.gnss = gnss;
    // Simulated time advances one control period at a time, paced by the
    // mission's clock (`speed` times the wall clock); between periods the loop sleeps, and
    // wakes for poses (the localization error against the truth) and for
    // its heartbeat, which is in wall time whatever the speed.
    let waits = waitset()?;
    let wakeups = Wakeups::attach(&waits, &poses)?;
    // iceoryx2 takes the signals it watches, SIGUSR1 among them, when a
    // WaitSet first waits: one wait that does not sleep, then
    // signal-hook's handler over iceoryx2's (it hands the signal on).
    if wakeups.wait(Duration::ZERO)?.is_none() {
        return sim.shutdown(cfg);
    }
    let power_cut = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&power_cut))
        .context("handling SIGUSR1, the power cut")?;
    sim.beats.beat()?;
    while sim.next_period(&wakeups, &poses)? {
        if power_cut.swap(false, Ordering::Relaxed) {
            sim.robot.power_cut(sim.sim_ms);
        }
        sim.robot.reset_if_due(sim.sim_ms);
        sim.step_device(&pty);
        sim.step_physics();
        sim.log_executions()?;
        sim.transmit(&pty);
        sim.take_frame()?;
        sim.write_gnss();
        sim.take_poses(&poses);
        sim.take_operator()?;
        sim.publish_truth()?;
    }
    sim.shutdown(cfg)
}

/// The camera of a mission whose robot carries one, with the publisher of
/// its frames; `None` without a camera, or on a raster map (the camera's
/// ground is an owner's garden's).
fn open_camera(
    cfg: &MissionConfig,
    ports: &Ports,
) -> anyhow::Result<Option<(SimCamera, SliceSender<u8, FrameHeader>)>> {
    if !cfg.camera {
        return Ok(None);
    }
    let Some(garden) = cfg.load_garden()? else {
        tracing::warn!("the camera sees only an owner's garden: no frames on a raster map");
        return Ok(None);
    };
    // The day's hour at the mission's start; without a day, mid-morning.
    let start_hour = cfg
        .day
        .as_ref()
        .map_or(10.0, |d| f64::from(d.start_minute % 1440) / 60.0);
    let camera = SimCamera::new(&garden, start_hour, cfg.seed ^ 0x6361_6d65)
        .with_context(|| format!("fitting the camera on {}", cfg.map))?;
    let frames = ports.camera_frames()?.sender(camera.model().frame_len())?;
    tracing::info!(
        width = camera.model().width,
        height = camera.model().height,
        period_ms = crate::camera::FRAME_PERIOD_MS,
        "camera fitted"
    );
    Ok(Some((camera, frames)))
}

/// The RTK receiver of a mission that has one, on a pseudo-terminal of its
/// own at the configured device (the localizer reads it there).
fn open_gnss(cfg: &MissionConfig, world: &GridMap) -> anyhow::Result<Option<(SimGnss, Pty)>> {
    let Some(g) = &cfg.gnss else {
        return Ok(None);
    };
    let datum =
        tankerino_gnss::Datum::new(g.datum_lat_deg, g.datum_lon_deg).with_context(|| {
            format!(
                "the receiver's datum {} {}",
                g.datum_lat_deg, g.datum_lon_deg
            )
        })?;
    let pty = Pty::open(&g.device)
        .with_context(|| format!("opening a pseudo-terminal at {}", g.device.display()))?;
    tracing::info!(terminal = %pty.terminal().display(), link = %g.device.display(), "RTK receiver simulated behind a pty");
    Ok(Some((
        SimGnss::new(world, datum, cfg.seed ^ 0x676e_7373),
        pty,
    )))
}

/// Opens the pseudo-terminal the serial gateway talks to, at the mission's
/// serial device, and says so.
fn open_pty(cfg: &MissionConfig, epoch: u32) -> anyhow::Result<Pty> {
    let pty = Pty::open(&cfg.serial_device).with_context(|| {
        format!(
            "opening a pseudo-terminal at {}",
            cfg.serial_device.display()
        )
    })?;
    tracing::info!(terminal = %pty.terminal().display(), link = %cfg.serial_device.display(), epoch, "robot simulated behind a pty");
    Ok(pty)
}

/// What the simulator's loop sleeps on between control periods: the poses
/// and the heartbeat's interval, attached to one WaitSet.
struct Wakeups<'w, 'a> {
    waits: &'w Waits,
    poses: Guard<'w, 'a>,
    beat: Guard<'w, 'static>,
}

/// What fired in one wake-up of the simulator's loop.
struct Due {
    /// The heartbeat's interval.
    beat: bool,
    /// Poses came.
    poses: bool,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    /// Attaches the poses and the heartbeat to `waits`.
    fn attach(waits: &'w Waits, poses: &'a Receiver<Pose>) -> anyhow::Result<Self> {
        Ok(Self {
            waits,
            poses: waits.attach_notification(poses)?,
            beat: waits.attach_interval(HEARTBEAT_PERIOD)?,
        })
    }

    /// Sleeps until something fires, at most `timeout`, and says what
    /// fired; `None` when SIGTERM or SIGINT came.
    fn wait(&self, timeout: Duration) -> anyhow::Result<Option<Due>> {
        let (mut beat, mut poses) = (false, false);
        if !wait(self.waits, Some(timeout), |id| {
            beat |= id.has_event_from(&self.beat);
            poses |= id.has_event_from(&self.poses);
        })? {
            return Ok(None);
        }
        Ok(Some(Due { beat, poses }))
    }
}

/// The simulated robot: its board (the firmware's device core on the
/// simulated hardware), the physics, the faulty line both ways, the board
/// resets to inject, and the ground truth kept of it all.
struct Robot<'w> {
    truth: Truth,
    physics: Physics<'w>,
    to_robot: FaultyLine,
    to_host: FaultyLine,
    /// When the board resets, simulated ms, ascending.
    resets: Peekable<std::vec::IntoIter<u64>>,
    device: Device,
    /// The device's clock counts from its boot; the simulator's from its start.
    boot_ms: u64,
    reset_count: u32,
    /// Counters of earlier boots (a reset clears the device's own).
    earlier: DeviceStats,
    deadman_trips_seen: u32,
    deadman_latency_max_ms: u64,
    board: SimBoard<'w>,
    /// Whether the body was against an obstacle after the last physics step.
    in_contact: bool,
}

impl<'w> Robot<'w> {
    /// A robot at `start` (x, y, theta) in `world`, whose map is `map`,
    /// with the mission's noise, faults and seed.
    fn new(
        cfg: &MissionConfig,
        world: &'w World,
        map: GridMap,
        (sx, sy, stheta): (f64, f64, f64),
    ) -> anyhow::Result<Self> {
        let mut truth = Truth::new(map, cfg.cut_width_m, (sx, sy));
        if let Some(garden) = cfg.load_garden()? {
            let on_garden = GardenTruth::new(&garden, cfg.cut_width_m)
                .with_context(|| format!("scoring the zones of {}", cfg.map))?;
            truth = truth.with_garden(on_garden);
        }
        let noise = NoiseModel::for_level(cfg.noise);
        let physics = Physics {
            chassis: Chassis::thesis(BODY_RADIUS_M),
            noise,
            world,
        };
        let faults = FaultSpec::parse(&cfg.faults).map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
        let to_robot = FaultyLine::new(faults.to_robot, cfg.seed ^ 0x7472).with_baud(BAUD);
        let to_host = FaultyLine::new(faults.to_host, cfg.seed ^ 0x6873).with_baud(BAUD);
        let resets = faults.resets_ms.into_iter().peekable();
        let dock = cfg.dock()?;
        let (capacity_wh, weather) = cfg.day.as_ref().map_or(
            (tankerino_model::battery::DEFAULT_CAPACITY_WH, Vec::new()),
            |d| (d.battery_wh, d.weather.clone()),
        );
        let mut body = Body::new(capacity_wh, dock, BODY_RADIUS_M, weather, faults.lifts);
        match &cfg.day {
            Some(day) => body = body.with_schedule(day.schedule.clone(), day.start_minute),
            // No day, no dock to charge at: the pack lasts the mission.
            None => body = body.unlimited(),
        }
        // A mower that starts docked has its contacts closed from the
        // first report on.
        let at_start = RobotState {
            x: sx,
            y: sy,
            theta: stheta,
            ..Default::default()
        };
        body.step(0, 0.0, &at_start, (0, 0));
        let device_cfg = DeviceConfig::new(new_epoch());
        let device = Device::new(device_cfg);
        let board = SimBoard {
            state: RobotState {
                x: sx,
                y: sy,
                theta: stheta,
                ..Default::default()
            },
            duty: (0, 0),
            world,
            noise,
            rng: NoiseSource::new(cfg.seed),
            ticks_per_m: f64::from(device_cfg.params.ticks_per_m),
            sensor_radius: ULTRASONIC_RADIUS_M,
            lidar_angle_mdeg: 0,
            ultrasonic_cache: None,
            body,
        };
        Ok(Self {
            truth,
            physics,
            to_robot,
            to_host,
            resets,
            device,
            boot_ms: 0,
            reset_count: 0,
            earlier: DeviceStats::default(),
            deadman_trips_seen: 0,
            deadman_latency_max_ms: 0,
            board,
            in_contact: false,
        })
    }

    /// Resets the board when the next injected reset is due at `sim_ms`.
    fn reset_if_due(&mut self, sim_ms: u64) {
        if self.resets.peek().is_some_and(|&t| sim_ms >= t) {
            self.resets.next();
            self.reset_board(sim_ms);
            tracing::warn!(
                sim_s = sim_ms / 1000,
                epoch = self.device.epoch(),
                "board reset injected"
            );
        }
    }

    /// The power is cut at `sim_ms` and comes back: the board boots again
    /// and the mower stands where it stopped, blade off; the blade's next
    /// turning is a resume.
    fn power_cut(&mut self, sim_ms: u64) {
        self.reset_board(sim_ms);
        self.board.state.blade_on = false;
        self.truth.bout_ended();
        tracing::warn!(
            sim_s = sim_ms / 1000,
            epoch = self.device.epoch(),
            "power cut: the board boots again"
        );
    }

    /// The board resets: the motors stop, the firmware forgets
    /// everything, the encoders count from zero, a new epoch.
    fn reset_board(&mut self, sim_ms: u64) {
        let s = self.device.stats();
        self.earlier.duplicates += s.duplicates;
        self.earlier.deadman_trips += s.deadman_trips;
        self.device = Device::new(DeviceConfig::new(new_epoch()));
        self.boot_ms = sim_ms;
        self.deadman_trips_seen = 0;
        self.board.duty = (0, 0);
        self.board.state.wheel_left = 0.0;
        self.board.state.wheel_right = 0.0;
        self.board.lidar_angle_mdeg = 0;
        self.reset_count += 1;
    }

    /// The ground truth at `sim_ms`.
    fn ground_truth(&self, sim_ms: u64) -> GroundTruth {
        let truth = &self.truth;
        let (rms, max) = truth.pose_errors();
        let (executions, twice) = truth.executions();
        GroundTruth {
            sim_time_ms: sim_ms,
            x: self.board.state.x,
            y: self.board.state.y,
            theta: self.board.state.theta,
            reachable_cells: truth.reachable_count(),
            mowed_cells: truth.mowed_count(),
            mowed_m2: truth.mowed_m2(),
            collisions: truth.collisions,
            outside_area_cells: truth.outside_count(),
            path_length_m: truth.path_length_m,
            turns: truth.turns.turns(),
            executions,
            executed_twice: twice,
            pose_rms_error_m: rms,
            pose_max_error_m: max,
            resets: self.reset_count,
            duplicates_suppressed: self.earlier.duplicates + self.device.stats().duplicates,
            deadman_trips: self.earlier.deadman_trips + self.device.stats().deadman_trips,
            deadman_latency_max_ms: self.deadman_latency_max_ms,
            faults_injected: [self.to_robot.stats(), self.to_host.stats()]
                .iter()
                .map(|s| s.dropped + s.corrupted + s.duplicated + s.reordered + s.split)
                .sum(),
            body: self.body_truth(),
            ..self.garden_truth()
        }
    }

    /// The body's part of the ground truth.
    fn body_truth(&self) -> BodyTruth {
        let b = &self.board.body;
        BodyTruth {
            soc: b.soc(),
            energy_used_wh: b.energy_used_wh,
            charges: b.charges,
            dockings_made: b.contacts_made,
            charging_ms: b.charging_ms,
            stranded: b.stranded,
            lift_stops: b.lift_stops,
            lift_stop_ms_max: b.lift_stop_ms_max,
            blade_outside_window_ms: b.blade_outside_window_ms,
            on_contacts: b.on_contacts,
            raining: b.wet(),
            double_mowed_m2: self.truth.double_mowed_m2(),
            resumes: self.truth.resumes(),
        }
    }

    /// The garden's part of the ground truth (nothing on a raster map).
    fn garden_truth(&self) -> GroundTruth {
        let Some(g) = self.truth.garden() else {
            return GroundTruth::default();
        };
        let mut zones = [ZoneTruth::default(); MAX_ZONES];
        let figures = g.zones();
        for ((slot, ((reach, cut), (edge, cut_edge))), f) in
            zones.iter_mut().zip(g.zone_counts()).zip(&figures)
        {
            let n = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
            *slot = ZoneTruth {
                reachable_cells: n(reach),
                cut_cells: n(cut),
                edge_cells: n(edge),
                cut_edge_cells: n(cut_edge),
                length_m: f.length_m,
            };
        }
        GroundTruth {
            no_go_violation_m: g.no_go_violation_m,
            outside_m: g.outside_m,
            blade_on_outside_zone_m: g.blade_on_outside_zone_m,
            zone_count: figures.len().min(MAX_ZONES) as u32,
            zones,
            ..GroundTruth::default()
        }
    }
}

/// The simulator's shell around the [`Robot`]: the ports it sends on, its
/// files, and simulated time paced against the wall clock. The pty is
/// `run`'s: dropping it removes its link, the last thing the simulator
/// does, after its node is gone.
struct Simulator<'w> {
    robot: Robot<'w>,
    truth_pub: Sender<GroundTruth>,
    beats: Heartbeats,
    /// One `epoch id sim_ms` line per command the board executed.
    exec_log: File,
    /// [`TRUTH_PATH_FILE`].
    truth_path: BufWriter<File>,
    /// The mission's clock, which simulated time keeps to: the other
    /// processes read the mission time from it (a simulator that starts
    /// late makes up the time first).
    clock: MissionClock,
    /// Simulated time, ms.
    sim_ms: u64,
    rx: [u8; 4096],
    tx: [u8; MAX_FRAME],
    /// When the ground truth is next taken, simulated ms.
    next_truth_ms: u64,
    /// The ground truth last published.
    truth_sent: Option<GroundTruth>,
    /// The operator's commands: new mowing windows.
    operator: Receiver<OperatorCommand>,
    /// Where the owner's windows are saved.
    schedule_path: PathBuf,
    /// The camera, when the robot carries one, and its frames' topic.
    camera: Option<(SimCamera, SliceSender<u8, FrameHeader>)>,
    /// The RTK receiver, when one is fitted, and its pseudo-terminal.
    gnss: Option<(SimGnss, Pty)>,
}

impl<'w> Simulator<'w> {
    /// Opens the ports, the execution log and the true path file around
    /// `robot`. The subscription to the poses is returned apart, since the
    /// WaitSet's guard borrows it.
    fn open(
        cfg: &MissionConfig,
        robot: Robot<'w>,
        ports: &Ports,
    ) -> anyhow::Result<(Self, Receiver<Pose>)> {
        let truth_pub = ports.ground_truth()?.sender()?;
        let pose_sub = ports.pose()?.receiver()?;
        let beats = Heartbeats::open(ports, "simulator")?;
        let exec_log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(cfg.state_file("executions.log"))
            .context("opening the execution log")?;

        let mut truth_path = std::io::BufWriter::new(
            std::fs::File::create(cfg.state_file(TRUTH_PATH_FILE))
                .context("creating the true path file")?,
        );
        writeln!(truth_path, "sim_ms,x,y,theta,blade").context("writing the true path")?;
        let sim = Self {
            robot,
            truth_pub,
            beats,
            exec_log,
            truth_path,
            clock: cfg.clock(),
            sim_ms: 0,
            rx: [0u8; 4096],
            tx: [0u8; MAX_FRAME],
            next_truth_ms: 0,
            truth_sent: None,
            operator: ports.operator_commands()?.receiver()?,
            schedule_path: cfg.state_file(SCHEDULE_FILE),
            camera: open_camera(cfg, ports)?,
            gnss: None,
        };
        Ok((sim, pose_sub))
    }

    /// Advances simulated time by one control period and sleeps until its
    /// time has come on the wall clock, beating and clearing the poses'
    /// wake-ups meanwhile. `false` when SIGTERM or SIGINT came.
    fn next_period(&mut self, wakeups: &Wakeups, poses: &Receiver<Pose>) -> anyhow::Result<bool> {
        self.sim_ms += CONTROL_PERIOD_MS;
        loop {
            let left = self.clock.wall_until(self.sim_ms);
            let Some(fired) = wakeups.wait(left)? else {
                return Ok(false);
            };
            if fired.beat {
                self.beats.beat().context("publishing heartbeat")?;
            }
            if fired.poses {
                poses.clear_wakeups();
            }
            if left.is_zero() || self.clock.wall_until(self.sim_ms).is_zero() {
                return Ok(true);
            }
        }
    }

    /// Passes the bytes from the pty through the line to the device, runs
    /// the firmware's control step, and notes a deadman trip's latency.
    fn step_device(&mut self, pty: &Pty) {
        let r = &mut self.robot;
        let sim_ms = self.sim_ms;
        let device_ms = sim_ms - r.boot_ms;
        // The rain and the lift sensor read at this period's time.
        r.board.body.now_ms = sim_ms;
        let n = pty.read_available(&mut self.rx);
        r.to_robot.push(&self.rx[..n], sim_ms);
        let bytes = r.to_robot.pull(sim_ms);
        r.device.handle_bytes(&bytes, device_ms, &mut r.board);
        r.device.tick(device_ms, &mut r.board);
        let (duty, blade) = (r.board.duty, r.board.state.blade_on);
        r.board.body.observe_lift(duty, blade);
        let trips = r.device.stats().deadman_trips;
        if trips > r.deadman_trips_seen {
            r.deadman_trips_seen = trips;
            r.deadman_latency_max_ms = r
                .deadman_latency_max_ms
                .max(device_ms - r.device.last_host_frame_ms());
        }
    }

    /// Moves the robot one control period under the duties the firmware
    /// set (none from a flat pack, none in the air), steps the body, and
    /// shows the truth where it went.
    fn step_physics(&mut self) {
        let r = &mut self.robot;
        let dt = CONTROL_PERIOD_MS as f64 / 1000.0;
        let body = &r.board.body;
        let duty = if body.flat || body.lifted() {
            (0, 0)
        } else {
            r.board.duty
        };
        if r.board.body.flat {
            r.board.state.blade_on = false;
        }
        let step = r
            .physics
            .step(&mut r.board.state, duty, dt, &mut r.board.rng, r.in_contact);
        let state = r.board.state;
        let was_docked = r.board.body.on_contacts;
        r.board.body.step(self.sim_ms, dt, &state, duty);
        if was_docked && !r.board.body.on_contacts {
            r.truth.bout_ended();
        }
        r.in_contact = step.in_contact;
        r.truth
            .observe(self.sim_ms, &r.board.state, step.moved, step.new_contact);
    }

    /// Tells the truth the commands the board executed, and logs them.
    fn log_executions(&mut self) -> anyhow::Result<()> {
        let r = &mut self.robot;
        while let Some(id) = r.device.poll_executed() {
            r.truth.executed(id);
            // One write per line: a kill leaves no line half written.
            let line = format!("{} {} {}\n", r.device.epoch(), id, self.sim_ms);
            self.exec_log
                .write_all(line.as_bytes())
                .context("writing the execution log")?;
        }
        Ok(())
    }

    /// Passes the frames the device sends through the line to the pty.
    fn transmit(&mut self, pty: &Pty) {
        let r = &mut self.robot;
        while let Some(len) = r.device.poll_transmit(&mut self.tx) {
            r.to_host.push(&self.tx[..len], self.sim_ms);
        }
        let out = r.to_host.pull(self.sim_ms);
        if !out.is_empty() {
            pty.write_frame(&out);
        }
    }

    /// Takes a camera frame when one is due: rendered from the true pose
    /// straight into the sample's shared memory, stamped with the board's
    /// clock and epoch.
    fn take_frame(&mut self) -> anyhow::Result<()> {
        let Some((camera, frames)) = self.camera.as_mut() else {
            return Ok(());
        };
        if !camera.due(self.sim_ms) {
            return Ok(());
        }
        let r = &self.robot;
        let state = r.board.state;
        let light = camera.light(self.sim_ms, r.board.body.wet());
        let model = *camera.model();
        let header = FrameHeader {
            seq: camera.seq(),
            device_time_ms: self.sim_ms - r.boot_ms,
            epoch: r.device.epoch(),
            width: model.width,
            height: model.height,
            format: frame_format::RGB24,
        };
        frames
            .send_with(header, model.frame_len(), |buf| {
                camera.render((state.x, state.y, state.theta), &light, buf);
            })
            .context("publishing a camera frame")
    }

    /// Writes the receiver's sentence when an epoch is due, from where the
    /// mower truly is (dropped while nobody reads the terminal).
    fn write_gnss(&mut self) {
        let Some((gnss, pty)) = self.gnss.as_mut() else {
            return;
        };
        let s = &self.robot.board.state;
        if let Some(line) = gnss.epoch(self.sim_ms, (s.x, s.y)) {
            pty.write_frame(line.as_bytes());
        }
    }

    /// Tells the truth the estimated poses of the board's current epoch.
    fn take_poses(&mut self, poses: &Receiver<Pose>) {
        let r = &mut self.robot;
        while let Ok(Some(pose)) = poses.receive() {
            if pose.epoch == r.device.epoch() {
                r.truth
                    .estimate(pose.device_time_ms + r.boot_ms, pose.x, pose.y);
            }
        }
    }

    /// Takes the operator's commands that came (read every period, never
    /// woken for): new mowing windows are what the truth counts the blade
    /// against from now on.
    fn take_operator(&mut self) -> anyhow::Result<()> {
        self.operator.clear_wakeups();
        while let Some(op) = self
            .operator
            .receive()
            .context("receiving operator commands")?
        {
            if OperatorAction::from_u8(op.action) != Some(OperatorAction::ScheduleChanged) {
                continue;
            }
            match read_saved_schedule(&self.schedule_path) {
                Ok(Some(s)) => self.robot.board.body.set_schedule(s),
                Ok(None) => {}
                Err(e) => tracing::warn!("the truth keeps its windows: {e}"),
            }
        }
        Ok(())
    }

    /// Every [`TRUTH_PERIOD_MS`], takes the ground truth, publishes it when
    /// it changed or [`TRUTH_REPEAT_MS`] passed, and writes the true path.
    fn publish_truth(&mut self) -> anyhow::Result<()> {
        let sim_ms = self.sim_ms;
        if sim_ms >= self.next_truth_ms {
            self.next_truth_ms = sim_ms + TRUTH_PERIOD_MS;
            let gt = self.robot.ground_truth(sim_ms);
            let due = self.truth_sent.is_none_or(|last| {
                truth_changed(&last, &gt) || sim_ms >= last.sim_time_ms + TRUTH_REPEAT_MS
            });
            if due {
                self.truth_sent = Some(gt);
                self.truth_pub
                    .send_copy(gt)
                    .context("publishing ground truth")?;
            }
            let state = &self.robot.board.state;
            writeln!(
                self.truth_path,
                "{sim_ms},{:.4},{:.4},{:.4},{}",
                state.x,
                state.y,
                state.theta,
                u8::from(state.blade_on)
            )
            .context("writing the true path")?;
        }
        Ok(())
    }

    /// Flushes the true path and writes the mowed map.
    fn shutdown(mut self, cfg: &MissionConfig) -> anyhow::Result<()> {
        tracing::info!(sim_s = self.sim_ms / 1000, "simulator stopping");
        self.truth_path.flush().context("writing the true path")?;
        let mowed = cfg.state_file(MOWED_FILE);
        if let Err(e) = std::fs::write(&mowed, encode_png(&self.robot.truth.mowed_map())) {
            tracing::warn!(file = %mowed.display(), "cannot write the mowed map: {e}");
        }
        Ok(())
    }
}
