//! The planner's process shell: map tiles, poses, command outcomes and
//! operator commands in; command requests, the plan and the mission status
//! out; the plan, its progress and the command IDs persisted.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use tankerino_config::{write_atomic, MissionConfig};
use tankerino_coverage::mission_planner_by_name;
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, wake_pair};
use tankerino_ipc_types::{
    CommandRequest, FixedText, MissionState, MissionStatus, OperatorAction, PathHeader, PathPoint,
    MAX_PATH_POINTS,
};
use tankerino_map::safety::SafetyPolicy;
use tankerino_map::tiles::{GridAssembler, MapGeometry, TileRect};
use tankerino_map::GridMap;

use crate::mission::{IdSource, Mission, Output, Phase};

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
    let planner = mission_planner_by_name(&cfg.planner)
        .with_context(|| format!("unknown planner `{}`", cfg.planner))?;
    let mut mission = Mission::new(planner, cfg.cut_width_m);
    mission.set_safety(
        cfg.safety_guard.then(|| {
            SafetyPolicy::for_mower(cfg.cut_width_m, tankerino_config::CONTACT_TOLERANCE_M)
        }),
    );
    let plan_path = cfg.state_file("plan.json");
    let mut resumes = 0;
    match std::fs::read(&plan_path) {
        Ok(bytes) => match serde_json::from_slice::<SavedPlan>(&bytes) {
            Ok(saved) if saved.planner == cfg.planner => {
                tracing::info!(
                    next = saved.next,
                    total = saved.waypoints.len(),
                    "resuming the saved plan"
                );
                mission.resume(saved.waypoints, saved.next);
                resumes = 1;
            }
            Ok(_) => tracing::warn!("saved plan is from another planner; planning anew"),
            Err(e) => tracing::warn!("ignoring unreadable saved plan: {e}"),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", plan_path.display())),
    }
    let mut ids = PersistentIds::open(&cfg.state_file("command-ids"))?;
    // Requests whose outcome this planner has not heard yet, persisted
    // before each is published: a restarted planner asks again for them
    // (same IDs, so nothing runs twice) and hears how they ended.
    let unresolved_path = cfg.state_file("unresolved.json");
    let mut unresolved: BTreeMap<u64, CommandRequest> = match std::fs::read(&unresolved_path) {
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
    let save_unresolved = |u: &BTreeMap<u64, CommandRequest>| -> anyhow::Result<()> {
        let v: Vec<(u64, u8, u32)> = u.values().map(|r| (r.id, r.kind, r.value)).collect();
        write_atomic(
            &unresolved_path,
            &serde_json::to_vec(&v).expect("requests serialise"),
        )
        .with_context(|| format!("saving {}", unresolved_path.display()))
    };
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(cfg.state_file("commands.log"))
        .context("opening the command log")?;

    let iox = cfg.iox_config()?;
    let node = create_node("planner", &iox)?;
    let ports = Ports::new(&node);
    let tiles = ports.map_tiles()?.receiver()?;
    let poses = ports.pose()?.receiver()?;
    let statuses = ports.command_status()?.receiver()?;
    let operator = ports.operator_commands()?.receiver()?;
    let table = ports.service_table()?.receiver()?;
    let mut safe_stopped = false;
    let requests = ports.command_requests()?.sender()?;
    let mission_pub = ports.mission_status()?.sender()?;
    let path_pub = ports.plan_path()?.sender(MAX_PATH_POINTS)?;
    let mut beats = Heartbeats::open(&ports, "planner")?;

    let speed = cfg.speed.max(0.01);
    let start = Instant::now();
    let clock = || (start.elapsed().as_secs_f64() * 1000.0 * speed) as u64;
    let mut assembler = MapAssembler::new();
    // The autopilot's state survives a restart of the planner: a planner
    // that dies while mowing goes on mowing when it is back.
    let autopilot_path = cfg.state_file("autopilot");
    let mut autostart = match std::fs::read_to_string(&autopilot_path) {
        Ok(s) => s.trim() == "on",
        Err(_) => cfg.autostart,
    };
    let mut autopilot_saved: Option<bool> = None;
    let mut plan_revision = 0u64;
    let mut publish_plan = !mission.plan().0.is_empty();
    let mut save_plan = false;
    let (plan_tx, plan_rx) = std::sync::mpsc::channel();
    // The planning thread wakes the loop when its plan is ready.
    let (plan_waker, plan_ready) = wake_pair().context("creating the planner's wake-up")?;
    for r in unresolved.values() {
        tracing::info!(
            id = r.id,
            "asking again for a request made before the restart"
        );
        requests
            .send_copy(*r)
            .context("publishing a command request")?;
    }
    // The loop sleeps until an input comes, the plan is ready, or a timer
    // (its own or the mission's) is due.
    let waits = waitset()?;
    let _inputs = [
        waits.attach_notification(&tiles)?,
        waits.attach_notification(&poses)?,
        waits.attach_notification(&statuses)?,
        waits.attach_notification(&operator)?,
        waits.attach_notification(&table)?,
        waits.attach_notification(&plan_ready)?,
    ];
    let beat_tick = waits.attach_interval(HEARTBEAT_PERIOD)?;
    let status_tick = waits.attach_interval(STATUS_EVERY)?;
    // Requests still unanswered after a while are asked for again (same ID:
    // the gateway or the firmware answers from what it knows).
    let reask_tick = waits.attach_interval(UNANSWERED_REASK)?;
    beats.beat()?;
    let mut first = true;
    let mut last_status: Option<MissionStatus> = None;
    loop {
        let (mut beat, mut status_due, mut reask) = (false, std::mem::take(&mut first), false);
        // Mission time runs `speed` times the wall clock.
        let timeout = mission
            .poll_timeout()
            .map(|t| Duration::from_secs_f64(t.saturating_sub(clock()) as f64 / 1000.0 / speed));
        let go_on = wait(&waits, timeout, |id| {
            beat |= id.has_event_from(&beat_tick);
            status_due |= id.has_event_from(&status_tick);
            reask |= id.has_event_from(&reask_tick);
        })?;
        if !go_on {
            break;
        }
        tiles.clear_wakeups();
        poses.clear_wakeups();
        statuses.clear_wakeups();
        operator.clear_wakeups();
        table.clear_wakeups();
        plan_ready.clear();
        let now = clock();
        let mut outputs = Vec::new();
        while let Some(t) = tiles.receive().context("receiving map tiles")? {
            assembler.add(t.user_header(), t.payload());
        }
        if let Some(map) = assembler.take_if_changed() {
            mission.set_map(map);
        }
        while let Some(p) = poses.receive().context("receiving poses")? {
            mission.set_pose(p.x, p.y, p.theta);
            mission.set_covariance(p.covariance);
        }
        while let Some(s) = statuses.receive().context("receiving command status")? {
            outputs.extend(mission.status(&s));
        }
        while let Some(op) = operator.receive().context("receiving operator commands")? {
            match OperatorAction::from_u8(op.action) {
                Some(a) => outputs.extend(mission.operator(a, now, &mut ids)),
                None => tracing::warn!(action = op.action, "ignoring an unknown operator command"),
            }
        }
        while let Some(t) = table.receive().context("receiving the service table")? {
            if t.safe_stopped && !safe_stopped {
                tracing::warn!("the supervisor stopped the robot safely: autopilot off");
                outputs.extend(mission.operator(OperatorAction::AutopilotOff, now, &mut ids));
            }
            safe_stopped = t.safe_stopped;
        }
        if safe_stopped {
            autostart = false;
        }
        if autostart && mission.phase() == Phase::Manual {
            autostart = false;
            outputs.extend(mission.operator(OperatorAction::AutopilotOn, now, &mut ids));
        }
        if reask {
            for r in unresolved.values() {
                requests
                    .send_copy(*r)
                    .context("publishing a command request")?;
            }
        }
        while let Ok(result) = plan_rx.try_recv() {
            if let Err(e) = &result {
                tracing::warn!("cannot plan: {e}");
            }
            outputs.extend(mission.plan_done(result));
        }
        outputs.extend(mission.poll(now, &mut ids));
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
                        unresolved.insert(request.id, request);
                        save_unresolved(&unresolved)?;
                        log_line(
                            &mut log,
                            &format!("req {} {} {}\n", request.id, request.kind, request.value),
                        )?;
                    }
                    requests
                        .send_copy(request)
                        .context("publishing a command request")?;
                }
                Output::Final { id, state } => {
                    let _command = tracing::info_span!("command", id).entered();
                    tracing::debug!(?state, "ended");
                    // Logged before it is forgotten: a kill in between
                    // means asking again and logging it twice, not losing it.
                    log_line(&mut log, &format!("fin {} {}\n", id, state as u8))?;
                    if unresolved.remove(&id).is_some() {
                        save_unresolved(&unresolved)?;
                    }
                }
                Output::NewPlan => {
                    publish_plan = true;
                    save_plan = true;
                }
                Output::Progress => save_plan = true,
                Output::Plan(job) => {
                    // Off the loop: heartbeats and commands go on while a
                    // large lawn is planned.
                    let tx = plan_tx.clone();
                    let waker = plan_waker.clone();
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
            }
        }
        let autopilot = mission.phase() != Phase::Manual;
        if autopilot_saved != Some(autopilot) && !autostart {
            autopilot_saved = Some(autopilot);
            write_atomic(&autopilot_path, if autopilot { b"on" } else { b"off" })
                .with_context(|| format!("saving {}", autopilot_path.display()))?;
        }
        let (plan, next) = mission.plan();
        if std::mem::take(&mut save_plan) && !plan.is_empty() {
            let saved = SavedPlan {
                planner: cfg.planner.clone(),
                waypoints: plan.to_vec(),
                next,
            };
            let bytes = serde_json::to_vec(&saved).expect("plan serialises");
            write_atomic(&plan_path, &bytes)
                .with_context(|| format!("saving {}", plan_path.display()))?;
        }
        if publish_plan {
            publish_plan = false;
            plan_revision += 1;
            let pts: Vec<PathPoint> = plan
                .iter()
                .take(MAX_PATH_POINTS)
                .map(|&(x, y)| PathPoint {
                    x: x as f32,
                    y: y as f32,
                })
                .collect();
            let header = PathHeader {
                revision: plan_revision,
                next: next as u32,
            };
            path_pub.send(header, &pts).context("publishing the path")?;
        }
        // The status goes out when it changed, and again every
        // STATUS_EVERY for late joiners that missed nothing else.
        let state = match mission.phase() {
            Phase::Completed => MissionState::Completed,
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
            resumes,
        };
        if status_due || last_status != Some(status) {
            last_status = Some(status);
            mission_pub.send_copy(status)?;
        }
        if beat {
            beats.beat()?;
        }
    }
    Ok(())
}
