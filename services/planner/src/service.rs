//! The planner's process shell: map tiles, poses, command outcomes and
//! operator commands in; command requests, the plan and the mission status
//! out; the plan, its progress and the command IDs persisted.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use tankerino_config::day::{read_saved_schedule, schedule_in_force, SCHEDULE_FILE};
use tankerino_config::{write_atomic, MissionClock, MissionConfig};
use tankerino_coverage::mission_planner_by_name;
use tankerino_coverage::zoned::drive_map;
use tankerino_ipc_types::channel::{Receiver, Sender, SliceReceiver, SliceSender};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, wake_pair, Guard, Waits, WakeUp, Waker};
use tankerino_ipc_types::{
    CommandRequest, CommandStatus, FixedText, MissionState, MissionStatus, MowerActivity,
    OperatorAction, OperatorCommand, PathHeader, PathPoint, Pose, ReportTime, SensorReport,
    ServiceTable, TileHeader, MAX_PATH_POINTS,
};
use tankerino_map::safety::SafetyPolicy;
use tankerino_map::tiles::{GridAssembler, MapGeometry, TileRect};
use tankerino_map::GridMap;

use crate::day::{Day, DayCounts, DayPolicy, Order};
use crate::mission::{IdSource, Mission, Output, Phase, Plan, PlanResult};

/// The mission status is published when it changes, and again this often
/// (wall time).
const STATUS_EVERY: Duration = Duration::from_secs(1);
/// Unanswered requests are published again this often (wall time).
const UNANSWERED_REASK: Duration = Duration::from_secs(5);
/// IDs are reserved from the persisted counter in blocks of this size.
const ID_BLOCK: u64 = 1_000;

/// Command IDs that are never reused across restarts: a block is reserved
/// (the counter persisted) before any ID of it is used.
pub struct PersistentIds {
    path: PathBuf,
    next: u64,
    end: u64,
}

impl PersistentIds {
    /// IDs backed by the counter file at `path`.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let start = match std::fs::read_to_string(path) {
            Ok(s) => s
                .trim()
                .parse::<u64>()
                .with_context(|| format!("{} is not a number", path.display()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 1,
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        Ok(Self {
            path: path.to_path_buf(),
            next: start,
            end: start,
        })
    }
}

impl IdSource for PersistentIds {
    fn next_id(&mut self) -> u64 {
        if self.next >= self.end {
            self.end = self.next + ID_BLOCK;
            // If this write fails the IDs could repeat after a restart:
            // that is not survivable, so stop here and let the supervisor
            // restart the service.
            if let Err(e) = write_atomic(&self.path, self.end.to_string().as_bytes()) {
                panic!("cannot reserve command IDs in {}: {e}", self.path.display());
            }
        }
        let id = self.next;
        self.next += 1;
        id
    }
}

/// The plan and its progress, as persisted.
#[derive(Serialize, Deserialize)]
struct SavedPlan {
    planner: String,
    waypoints: Vec<(f64, f64)>,
    /// Whether the blade turns on the way to each waypoint (a plan saved
    /// without it was cut all along).
    #[serde(default)]
    blade: Vec<bool>,
    /// The zone of each waypoint, its index in the garden plus one.
    #[serde(default)]
    zone: Vec<u8>,
    next: usize,
}

/// Assembles the mapper's tiles into the map the mission plans on, with
/// the rules every tile receiver applies ([`GridAssembler`]: one size limit,
/// tiles checked against the map, ready once every tile was seen).
struct MapAssembler(GridAssembler);

impl MapAssembler {
    fn new() -> Self {
        Self(GridAssembler::new(tankerino_ipc_types::TILE_SIZE))
    }

    fn add(&mut self, h: &tankerino_ipc_types::TileHeader, bytes: &[u8]) {
        let geometry = MapGeometry {
            width: h.map_width,
            height: h.map_height,
            resolution: h.resolution,
            origin_x: h.origin_x,
            origin_y: h.origin_y,
        };
        let tile = TileRect {
            x0: h.x0,
            y0: h.y0,
            width: h.width,
            height: h.height,
        };
        if let Err(e) = self.0.add(geometry, tile, bytes) {
            tracing::debug!("map tile refused: {e}");
        }
    }

    fn take_if_changed(&mut self) -> Option<GridMap> {
        self.0.take_if_changed()
    }
}

/// Appends one whole line to the command log in a single write, so that a
/// kill leaves no line half written.
fn log_line(log: &mut std::fs::File, line: &str) -> anyhow::Result<()> {
    log.write_all(line.as_bytes())
        .context("writing the command log")
}

/// Runs the planner until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let loaded = load(cfg)?;
    let iox = cfg.iox_config()?;
    let node = create_node("planner", &iox)?;
    let ports = Ports::new(&node);
    let inputs = Inputs::open(&ports, loaded.day.is_some())?;
    let (mut planner, plan_ready) = Planner::open(cfg, loaded, &ports)?;
    planner.ask_again_after_restart()?;
    // The loop sleeps until an input comes, the plan is ready, or a timer
    // (its own or the mission's) is due.
    let waits = waitset()?;
    let wakeups = Wakeups::attach(&waits, &inputs, &plan_ready)?;
    planner.beats.beat()?;
    let mut first = true;
    loop {
        let Some(mut due) = wakeups.wait(planner.timeout())? else {
            break;
        };
        // The status goes out in the first round whatever fired.
        due.status |= std::mem::take(&mut first);
        inputs.clear_wakeups();
        plan_ready.clear();
        let now = planner.clock();
        let mut outputs = planner.take_inputs(&inputs, now)?;
        planner.apply_autostart(now, &mut outputs);
        if due.reask {
            planner.ask_again()?;
        }
        planner.take_plans(&mut outputs);
        planner.step_day(now, &mut outputs);
        outputs.extend(planner.mission.poll(now, &mut planner.ids));
        planner.carry_out(outputs)?;
        planner.save_day(due.status)?;
        planner.save_autopilot()?;
        planner.save_and_publish_plan()?;
        planner.publish_status(due.status)?;
        if due.beat {
            planner.beats.beat()?;
        }
    }
    Ok(())
}

/// The plan and its progress, in the state directory.
const PLAN_FILE: &str = "plan.json";
/// How far the drivable ground of a garden is grown for the mission's
/// clearance checks, metres (see [`drive_map`]).
const DRIVE_MARGIN_M: f64 = 0.03;
/// The requests not answered yet, in the state directory.
const UNRESOLVED_FILE: &str = "unresolved.json";
/// What the mower's day counted, in the state directory.
const DAY_FILE: &str = "day.json";

/// What the planner starts from: the mission (with the saved plan, if it
/// is the same planner's) and what earlier runs left.
struct Loaded {
    mission: Mission,
    /// The mission's map is the garden's, not the mapper's.
    fixed_map: bool,
    /// 1 when the mission resumed a saved plan, else 0.
    resumes: u32,
    ids: PersistentIds,
    /// Requests whose outcome this planner has not heard yet.
    unresolved: BTreeMap<u64, CommandRequest>,
    /// The command log, opened to append.
    log: std::fs::File,
    /// The mower's day, when the mission has one with a dock.
    day: Option<Day>,
}

/// The mower's day of `cfg`, going on from what an earlier run counted;
/// `None` for a mission without a day or without a dock.
fn load_day(cfg: &MissionConfig, mission: &mut Mission) -> anyhow::Result<Option<Day>> {
    let (Some(day), Some(dock)) = (&cfg.day, cfg.dock()?) else {
        return Ok(None);
    };
    mission.set_dock(dock);
    let path = cfg.state_file(DAY_FILE);
    let counts = match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            tracing::warn!("ignoring an unreadable {}: {e}", path.display());
            DayCounts::default()
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => DayCounts::default(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    // The windows the owner saved from the dashboard, else the
    // configuration's.
    let (schedule, passed_over) = schedule_in_force(&cfg.state_file(SCHEDULE_FILE), &day.schedule);
    if let Some(e) = passed_over {
        tracing::warn!("the configuration's windows: {e}");
    }
    let policy = DayPolicy {
        schedule,
        capacity_wh: day.battery_wh,
        dry_ms: (day.dry_min * 60_000.0) as u64,
        start_minute: day.start_minute,
        cruise: crate::day::cruise(),
    };
    Ok(Some(Day::new(policy, counts)))
}

/// Loads what the planner starts from (see [`Loaded`]).
fn load(cfg: &MissionConfig) -> anyhow::Result<Loaded> {
    let planner = mission_planner_by_name(&cfg.planner)
        .with_context(|| format!("unknown planner `{}`", cfg.planner))?;
    let mut mission = Mission::new(planner, cfg.cut_width_m);
    mission.set_queued(!cfg.one_move_at_a_time);
    // On an owner's garden the safety rule always runs: no-go areas and
    // off-limits ground have no wall to stop the mower.
    let garden = cfg.load_garden()?;
    mission.set_safety(
        (cfg.safety_guard || garden.is_some()).then(|| {
            SafetyPolicy::for_mower(cfg.cut_width_m, tankerino_config::CONTACT_TOLERANCE_M)
        }),
    );
    // An owner's garden is known: its plan is the zoned planner's, and its
    // moves are checked on its drivable ground, not on the mapper's map.
    let fixed_map = match garden {
        Some(garden) => {
            if let Some(unknown) = cfg.zones.iter().find(|z| garden.zone(z).is_none()) {
                anyhow::bail!("the garden has no zone `{unknown}`");
            }
            let drive = drive_map(&garden, DRIVE_MARGIN_M)
                .with_context(|| format!("the drivable ground of {}", cfg.map))?;
            mission.set_garden(std::sync::Arc::new(garden), cfg.zones.clone());
            if cfg.camera {
                mission.set_edge_margin(crate::mission::CAMERA_EDGE_MARGIN_M);
            }
            mission.set_map(drive);
            true
        }
        None => false,
    };
    let plan_path = cfg.state_file(PLAN_FILE);
    let mut resumes = 0;
    match std::fs::read(&plan_path) {
        Ok(bytes) => match serde_json::from_slice::<SavedPlan>(&bytes) {
            Ok(saved) if saved.planner == cfg.planner => {
                tracing::info!(
                    next = saved.next,
                    total = saved.waypoints.len(),
                    "resuming the saved plan"
                );
                let blade = if saved.blade.len() == saved.waypoints.len() {
                    saved.blade
                } else {
                    vec![true; saved.waypoints.len()]
                };
                let zone = if saved.zone.len() == saved.waypoints.len() {
                    saved.zone
                } else {
                    vec![0; saved.waypoints.len()]
                };
                let plan = Plan {
                    points: saved.waypoints,
                    blade,
                    zone,
                };
                mission.resume(plan, saved.next);
                resumes = 1;
            }
            Ok(_) => tracing::warn!("saved plan is from another planner; planning anew"),
            Err(e) => tracing::warn!("ignoring unreadable saved plan: {e}"),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", plan_path.display())),
    }
    let ids = PersistentIds::open(&cfg.state_file("command-ids"))?;
    // Requests whose outcome this planner has not heard yet, persisted
    // before each is published: a restarted planner asks again for them
    // (same IDs, so nothing runs twice) and hears how they ended.
    let unresolved_path = cfg.state_file(UNRESOLVED_FILE);
    let unresolved: BTreeMap<u64, CommandRequest> = match std::fs::read(&unresolved_path) {
        Ok(bytes) => match serde_json::from_slice::<Vec<(u64, u8, u32)>>(&bytes) {
            Ok(v) => v
                .into_iter()
                .map(|(id, kind, value)| (id, CommandRequest { id, kind, value }))
                .collect(),
            Err(e) => {
                tracing::warn!("ignoring unreadable unresolved requests: {e}");
                BTreeMap::new()
            }
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", unresolved_path.display())),
    };
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(cfg.state_file("commands.log"))
        .context("opening the command log")?;
    let day = load_day(cfg, &mut mission)?;
    Ok(Loaded {
        mission,
        fixed_map,
        resumes,
        ids,
        unresolved,
        log,
        day,
    })
}

/// What the planner's loop receives: the map tiles, the poses, the
/// commands' status, the operator's commands and the service table. Kept
/// apart from [`Planner`], since the WaitSet's guards borrow them while the
/// loop changes the planner.
struct Inputs {
    tiles: SliceReceiver<u8, TileHeader>,
    poses: Receiver<Pose>,
    statuses: Receiver<CommandStatus>,
    operator: Receiver<OperatorCommand>,
    table: Receiver<ServiceTable>,
    /// The sensor reports, for the mower's day (the pack, the dock's
    /// contacts, rain, lifts); only a mission with a day takes them.
    reports: Option<Receiver<SensorReport>>,
}

impl Inputs {
    /// Opens the planner's subscriptions; the sensor reports' with a day.
    fn open(ports: &Ports, day: bool) -> anyhow::Result<Self> {
        Ok(Self {
            tiles: ports.map_tiles()?.receiver()?,
            poses: ports.pose()?.receiver()?,
            statuses: ports.command_status()?.receiver()?,
            operator: ports.operator_commands()?.receiver()?,
            table: ports.service_table()?.receiver()?,
            reports: if day {
                Some(ports.sensor_reports()?.receiver()?)
            } else {
                None
            },
        })
    }

    /// Consumes the wake-ups of every input (before their samples are
    /// taken).
    fn clear_wakeups(&self) {
        self.tiles.clear_wakeups();
        self.poses.clear_wakeups();
        self.statuses.clear_wakeups();
        self.operator.clear_wakeups();
        self.table.clear_wakeups();
        if let Some(r) = &self.reports {
            r.clear_wakeups();
        }
    }
}

/// What the planner's loop sleeps on: its inputs, the planning thread's
/// wake-up and its interval timers, attached to one WaitSet.
struct Wakeups<'w, 'a> {
    waits: &'w Waits,
    _inputs: Vec<Guard<'w, 'a>>,
    beat: Guard<'w, 'static>,
    status: Guard<'w, 'static>,
    /// Requests still unanswered after a while are asked for again (same
    /// ID: the gateway or the firmware answers from what it knows).
    reask: Guard<'w, 'static>,
}

/// The timers of the planner's loop that fired in one wake-up.
struct Due {
    beat: bool,
    status: bool,
    reask: bool,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    /// Attaches the inputs, the plan's wake-up and the timers to `waits`.
    fn attach(
        waits: &'w Waits,
        inputs: &'a Inputs,
        plan_ready: &'a WakeUp,
    ) -> anyhow::Result<Self> {
        let mut guards = vec![
            waits.attach_notification(&inputs.tiles)?,
            waits.attach_notification(&inputs.poses)?,
            waits.attach_notification(&inputs.statuses)?,
            waits.attach_notification(&inputs.operator)?,
            waits.attach_notification(&inputs.table)?,
            waits.attach_notification(plan_ready)?,
        ];
        if let Some(r) = &inputs.reports {
            guards.push(waits.attach_notification(r)?);
        }
        Ok(Self {
            waits,
            _inputs: guards,
            beat: waits.attach_interval(HEARTBEAT_PERIOD)?,
            status: waits.attach_interval(STATUS_EVERY)?,
            reask: waits.attach_interval(UNANSWERED_REASK)?,
        })
    }

    /// Sleeps until something fires, at most `timeout`, and says which
    /// timers fired; `None` when SIGTERM or SIGINT came.
    fn wait(&self, timeout: Option<Duration>) -> anyhow::Result<Option<Due>> {
        let (mut beat, mut status, mut reask) = (false, false, false);
        let go_on = wait(self.waits, timeout, |id| {
            beat |= id.has_event_from(&self.beat);
            status |= id.has_event_from(&self.status);
            reask |= id.has_event_from(&self.reask);
        })?;
        Ok(go_on.then_some(Due {
            beat,
            status,
            reask,
        }))
    }
}

/// The planner's state between wake-ups, its files and the ports it
/// sends on.
struct Planner {
    mission: Mission,
    /// The mission's map is the garden's: the mapper's tiles do not
    /// replace it.
    fixed_map: bool,
    resumes: u32,
    ids: PersistentIds,
    unresolved: BTreeMap<u64, CommandRequest>,
    unresolved_path: PathBuf,
    log: std::fs::File,
    plan_path: PathBuf,
    planner_name: String,
    /// Whether the supervisor stopped the robot safely, as the service
    /// table last said.
    safe_stopped: bool,
    requests: Sender<CommandRequest>,
    mission_pub: Sender<MissionStatus>,
    path_pub: SliceSender<PathPoint, PathHeader>,
    beats: Heartbeats,
    /// The mission's clock: the simulator's time, and the same across a
    /// restart of the planner (the day's windows stay where they are).
    clock: MissionClock,
    assembler: MapAssembler,
    autopilot_path: PathBuf,
    /// Whether the autopilot is still to be switched on.
    autostart: bool,
    /// What the autopilot file holds.
    autopilot_saved: Option<bool>,
    plan_revision: u64,
    publish_plan: bool,
    save_plan: bool,
    plan_tx: std::sync::mpsc::Sender<PlanResult>,
    plan_rx: std::sync::mpsc::Receiver<PlanResult>,
    /// The planning thread wakes the loop when its plan is ready.
    plan_waker: Waker,
    last_status: Option<MissionStatus>,
    /// The mower's day, when the mission has one.
    day: Option<Day>,
    day_path: PathBuf,
    /// Where the owner's windows are saved (`ScheduleChanged`).
    schedule_path: PathBuf,
    /// A report was taken: the first one tells whether the mower starts
    /// in its dock.
    reported: bool,
}

impl Planner {
    /// Opens the ports the planner sends on, with what it `loaded`, and
    /// reads the autopilot's state. The wake-up of the planning thread is
    /// returned apart, since the WaitSet's guard borrows it.
    fn open(cfg: &MissionConfig, loaded: Loaded, ports: &Ports) -> anyhow::Result<(Self, WakeUp)> {
        let Loaded {
            mission,
            fixed_map,
            resumes,
            ids,
            unresolved,
            log,
            day,
        } = loaded;
        let requests = ports.command_requests()?.sender()?;
        let mission_pub = ports.mission_status()?.sender()?;
        let path_pub = ports.plan_path()?.sender(MAX_PATH_POINTS)?;
        let beats = Heartbeats::open(ports, "planner")?;
        let clock = cfg.clock();
        let assembler = MapAssembler::new();
        // The autopilot's state survives a restart of the planner: a planner
        // that dies while mowing goes on mowing when it is back.
        let autopilot_path = cfg.state_file("autopilot");
        let autostart = match std::fs::read_to_string(&autopilot_path) {
            Ok(s) => s.trim() == "on",
            Err(_) => cfg.autostart,
        };
        let publish_plan = !mission.plan().0.is_empty();
        let (plan_tx, plan_rx) = std::sync::mpsc::channel();
        let (plan_waker, plan_ready) = wake_pair().context("creating the planner's wake-up")?;
        let planner = Self {
            mission,
            fixed_map,
            resumes,
            ids,
            unresolved,
            unresolved_path: cfg.state_file(UNRESOLVED_FILE),
            log,
            plan_path: cfg.state_file(PLAN_FILE),
            planner_name: cfg.planner.clone(),
            safe_stopped: false,
            requests,
            mission_pub,
            path_pub,
            beats,
            clock,
            assembler,
            autopilot_path,
            autostart,
            autopilot_saved: None,
            plan_revision: 0,
            publish_plan,
            save_plan: false,
            plan_tx,
            plan_rx,
            plan_waker,
            last_status: None,
            day,
            day_path: cfg.state_file(DAY_FILE),
            schedule_path: cfg.state_file(SCHEDULE_FILE),
            reported: false,
        };
        Ok((planner, plan_ready))
    }

    /// Mission time now, milliseconds.
    fn clock(&self) -> u64 {
        self.clock.now_ms()
    }

    /// How long the loop may sleep: until the mission's next timer, in
    /// wall time (mission time runs `speed` times the wall clock).
    fn timeout(&self) -> Option<Duration> {
        self.mission
            .poll_timeout()
            .map(|t| self.clock.wall_until(t))
    }

    /// Publishes again the requests made before the restart.
    fn ask_again_after_restart(&self) -> anyhow::Result<()> {
        for r in self.unresolved.values() {
            tracing::info!(
                id = r.id,
                "asking again for a request made before the restart"
            );
            self.requests
                .send_copy(*r)
                .context("publishing a command request")?;
        }
        Ok(())
    }

    /// Publishes again the requests still unanswered.
    fn ask_again(&self) -> anyhow::Result<()> {
        for r in self.unresolved.values() {
            self.requests
                .send_copy(*r)
                .context("publishing a command request")?;
        }
        Ok(())
    }

    /// Takes what is waiting at `now`: the tiles make the mission's map,
    /// the poses its pose, the commands' status, the operator's commands
    /// and a safe stop by the supervisor go to the mission. Returns what
    /// the mission has to do.
    fn take_inputs(&mut self, inputs: &Inputs, now: u64) -> anyhow::Result<Vec<Output>> {
        let mut outputs = Vec::new();
        while let Some(t) = inputs.tiles.receive().context("receiving map tiles")? {
            self.assembler.add(t.user_header(), t.payload());
        }
        if let Some(map) = self.assembler.take_if_changed() {
            if !self.fixed_map {
                self.mission.set_map(map);
            }
        }
        while let Some(p) = inputs.poses.receive().context("receiving poses")? {
            self.mission.set_report_time(ReportTime::of_pose(&p));
            self.mission.set_pose(p.x, p.y, p.theta);
            self.mission.set_covariance(p.covariance);
            self.mission
                .blade_reported(p.flags & tankerino_ipc_types::report_flags::BLADE != 0);
            self.mission
                .lifted_reported(p.flags & tankerino_ipc_types::report_flags::OFF_GROUND != 0);
        }
        while let Some(s) = inputs
            .statuses
            .receive()
            .context("receiving command status")?
        {
            outputs.extend(self.mission.status(&s));
        }
        while let Some(op) = inputs
            .operator
            .receive()
            .context("receiving operator commands")?
        {
            match OperatorAction::from_u8(op.action) {
                Some(a) => {
                    if let Some(day) = &mut self.day {
                        match a {
                            OperatorAction::AutopilotOn if !day.owner_start() => {
                                tracing::warn!("not started: the mower is lifted or tilted");
                            }
                            OperatorAction::Dock => day.owner_dock(),
                            OperatorAction::ScheduleChanged => {
                                match read_saved_schedule(&self.schedule_path) {
                                    Ok(Some(s)) => {
                                        tracing::info!(schedule = %s.to_text(), "the owner's new windows");
                                        day.set_schedule(s);
                                    }
                                    Ok(None) => {}
                                    Err(e) => tracing::warn!("keeping the windows: {e}"),
                                }
                            }
                            _ => {}
                        }
                    }
                    outputs.extend(self.mission.operator(a, now, &mut self.ids));
                }
                None => tracing::warn!(action = op.action, "ignoring an unknown operator command"),
            }
        }
        if let (Some(reports), Some(day)) = (&inputs.reports, &mut self.day) {
            while let Some(r) = reports.receive().context("receiving sensor reports")? {
                day.report(&r, now);
                if !std::mem::replace(&mut self.reported, true)
                    && day.on_contacts()
                    && self.mission.errand().is_none()
                {
                    tracing::info!("the mower stands in its dock");
                    self.mission.assume_docked();
                }
            }
        }
        while let Some(t) = inputs
            .table
            .receive()
            .context("receiving the service table")?
        {
            if t.safe_stopped && !self.safe_stopped {
                tracing::warn!("the supervisor stopped the robot safely: autopilot off");
                outputs.extend(self.mission.operator(
                    OperatorAction::AutopilotOff,
                    now,
                    &mut self.ids,
                ));
            }
            self.safe_stopped = t.safe_stopped;
        }
        Ok(outputs)
    }

    /// Switches the autopilot on once the mission is ready for it, unless
    /// the supervisor stopped the robot safely.
    fn apply_autostart(&mut self, now: u64, outputs: &mut Vec<Output>) {
        if self.safe_stopped {
            self.autostart = false;
        }
        if self.autostart && self.mission.phase() == Phase::Manual {
            self.autostart = false;
            outputs.extend(
                self.mission
                    .operator(OperatorAction::AutopilotOn, now, &mut self.ids),
            );
        }
    }

    /// Steps the mower's day at `now`: the way home reckoned again when
    /// due, the mission held while a fault holds, sent home or out of the
    /// dock as the day orders.
    fn step_day(&mut self, now: u64, outputs: &mut Vec<Output>) {
        let Some(day) = &mut self.day else {
            return;
        };
        if day.wants_way_home(now) {
            if let Some(pose) = self.mission.pose() {
                day.set_way_home(self.mission.way_home_m(pose), now);
            }
        }
        let was_held = day.fault().is_some();
        let order = day.step(now, self.mission.phase(), self.mission.errand());
        let held = day.fault().is_some();
        if held && !was_held {
            tracing::warn!(fault = ?day.fault(), "the mower stops: a fault holds it");
            outputs.extend(
                self.mission
                    .operator(OperatorAction::Stop, now, &mut self.ids),
            );
        }
        self.mission.hold(held);
        match order {
            Order::Carry => {}
            Order::GoHome => {
                if self.mission.go_home() && self.mission.errand().is_some() {
                    tracing::debug!(reason = ?day.home_reason(), "going home");
                }
            }
            Order::Leave => {
                if self.mission.leave_dock() {
                    tracing::info!("leaving the dock");
                }
            }
        }
    }

    /// Saves what the day counted when an event changed it, or on the
    /// status timer (`due`) while time is being counted.
    fn save_day(&mut self, due: bool) -> anyhow::Result<()> {
        let Some(day) = &mut self.day else {
            return Ok(());
        };
        if day.take_changed() || due {
            let bytes = serde_json::to_vec(&day.counts()).expect("the day's counts serialise");
            write_atomic(&self.day_path, &bytes)
                .with_context(|| format!("saving {}", self.day_path.display()))?;
        }
        Ok(())
    }

    /// Hands the plans the planning thread made to the mission.
    fn take_plans(&mut self, outputs: &mut Vec<Output>) {
        while let Ok(result) = self.plan_rx.try_recv() {
            if let Err(e) = &result {
                tracing::warn!("cannot plan: {e}");
            }
            outputs.extend(self.mission.plan_done(result));
        }
    }

    /// Does what the mission asked for: publishes and records requests,
    /// logs final states, notes a plan to publish or save, starts planning.
    fn carry_out(&mut self, outputs: Vec<Output>) -> anyhow::Result<()> {
        for o in outputs {
            match o {
                Output::Request { request, first } => {
                    let _command = tracing::info_span!("command", id = request.id).entered();
                    tracing::debug!(
                        kind = request.kind,
                        value = request.value,
                        first,
                        "requested"
                    );
                    if first {
                        self.unresolved.insert(request.id, request);
                        self.save_unresolved()?;
                        log_line(
                            &mut self.log,
                            &format!("req {} {} {}\n", request.id, request.kind, request.value),
                        )?;
                    }
                    self.requests
                        .send_copy(request)
                        .context("publishing a command request")?;
                }
                Output::Final { id, state } => {
                    let _command = tracing::info_span!("command", id).entered();
                    tracing::debug!(?state, "ended");
                    // Logged before it is forgotten: a kill in between
                    // means asking again and logging it twice, not losing it.
                    log_line(&mut self.log, &format!("fin {} {}\n", id, state as u8))?;
                    if self.unresolved.remove(&id).is_some() {
                        self.save_unresolved()?;
                    }
                }
                Output::NewPlan => {
                    self.publish_plan = true;
                    self.save_plan = true;
                }
                Output::Progress => self.save_plan = true,
                Output::Plan(job) => {
                    // Off the loop: heartbeats and commands go on while a
                    // large lawn is planned.
                    let tx = self.plan_tx.clone();
                    let waker = self.plan_waker.clone();
                    std::thread::Builder::new()
                        .name("plan".into())
                        .spawn(move || {
                            let _ = tx.send(job.run());
                            waker.wake();
                        })
                        .context("starting the planning thread")?;
                }
                Output::Skipped { waypoint, reason } => {
                    tracing::info!(waypoint, reason, "waypoint skipped");
                }
                Output::Errand(e) => {
                    tracing::info!(event = ?e, "errand");
                    let now = self.clock();
                    if let Some(day) = &mut self.day {
                        day.errand(e, now);
                    }
                }
            }
        }
        Ok(())
    }

    /// Writes the unresolved requests to [`UNRESOLVED_FILE`].
    fn save_unresolved(&self) -> anyhow::Result<()> {
        let v: Vec<(u64, u8, u32)> = self
            .unresolved
            .values()
            .map(|r| (r.id, r.kind, r.value))
            .collect();
        write_atomic(
            &self.unresolved_path,
            &serde_json::to_vec(&v).expect("requests serialise"),
        )
        .with_context(|| format!("saving {}", self.unresolved_path.display()))
    }

    /// Writes whether the autopilot is on when that changed, once the
    /// autostart is behind.
    fn save_autopilot(&mut self) -> anyhow::Result<()> {
        let autopilot = self.mission.phase() != Phase::Manual;
        if self.autopilot_saved != Some(autopilot) && !self.autostart {
            self.autopilot_saved = Some(autopilot);
            write_atomic(&self.autopilot_path, if autopilot { b"on" } else { b"off" })
                .with_context(|| format!("saving {}", self.autopilot_path.display()))?;
        }
        Ok(())
    }

    /// Saves the plan and its progress when they changed, and publishes a
    /// new plan.
    fn save_and_publish_plan(&mut self) -> anyhow::Result<()> {
        let (plan, next) = self.mission.plan();
        if std::mem::take(&mut self.save_plan) && !plan.is_empty() {
            let saved = SavedPlan {
                planner: self.planner_name.clone(),
                waypoints: plan.to_vec(),
                blade: self.mission.blade_plan().to_vec(),
                zone: self.mission.zone_plan().to_vec(),
                next,
            };
            let bytes = serde_json::to_vec(&saved).expect("plan serialises");
            write_atomic(&self.plan_path, &bytes)
                .with_context(|| format!("saving {}", self.plan_path.display()))?;
        }
        if self.publish_plan {
            self.publish_plan = false;
            self.plan_revision += 1;
            let pts: Vec<PathPoint> = plan
                .iter()
                .take(MAX_PATH_POINTS)
                .map(|&(x, y)| PathPoint {
                    x: x as f32,
                    y: y as f32,
                })
                .collect();
            let header = PathHeader {
                revision: self.plan_revision,
                next: next as u32,
            };
            self.path_pub
                .send(header, &pts)
                .context("publishing the path")?;
        }
        Ok(())
    }

    /// Publishes the mission status when it changed, or when the status
    /// timer fired (`due`).
    fn publish_status(&mut self, due: bool) -> anyhow::Result<()> {
        // The status goes out when it changed, and again every
        // STATUS_EVERY for late joiners that missed nothing else.
        let mission = &self.mission;
        let (plan, next) = mission.plan();
        let home = self.day.as_ref().is_none_or(|d| {
            matches!(
                d.activity(),
                MowerActivity::Docked | MowerActivity::Charging
            )
        });
        let state = match mission.phase() {
            Phase::Completed if home => MissionState::Completed,
            Phase::Completed => MissionState::Running,
            Phase::Manual => MissionState::Idle,
            Phase::Planning | Phase::Driving => MissionState::Running,
        };
        let last = mission.last_request().unwrap_or_default();
        let status = MissionStatus {
            state: state as u8,
            autopilot: !matches!(mission.phase(), Phase::Manual),
            planner: FixedText::new(mission.planner_name()),
            waypoints_done: next as u32,
            waypoints_total: plan.len() as u32,
            last_command_id: last.id,
            last_command_kind: last.kind,
            last_command_value: last.value,
            commands_requested: mission.requested(),
            resumes: self.resumes,
            manual_step_mm: mission.manual_step().step_mm,
            manual_turn_mdeg: mission.manual_step().turn_mdeg,
            day: self
                .day
                .as_ref()
                .map(|d| d.status(self.clock()))
                .unwrap_or_default(),
            ..zone_status(mission.zone_progress())
        };
        if due || self.last_status != Some(status) {
            self.last_status = Some(status);
            self.mission_pub.send_copy(status)?;
        }
        Ok(())
    }
}

/// The zone part of the mission status (nothing on a raster map).
fn zone_status(progress: Option<(u8, usize, usize)>) -> MissionStatus {
    let Some((zone, done, total)) = progress else {
        return MissionStatus::default();
    };
    MissionStatus {
        zone: u32::from(zone),
        zone_waypoints_done: done as u32,
        zone_waypoints_total: total as u32,
        ..MissionStatus::default()
    }
}
