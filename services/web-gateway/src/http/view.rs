//! The JSON the API and the WebSocket send: views of a [`Snapshot`] with
//! names and units for people and scripts (`_m`, `_s`, `_ms`, `_pct`,
//! `_deg`), built fresh for every answer.
//!
//! Sections the robot has not published yet are `null` (`link`, `truth`,
//! `sensors`, `map`, `coverage`), except `pose` and `mission`, which are
//! always objects; their `age_ms` is `null` until a value arrived.

use std::time::Instant;

use serde::Serialize;
use tankerino_ipc_types::{
    report_flags, CommandKind, GroundTruth, HomeReason, LinkStats, MissionState, MowerActivity,
    OperatorAction, PathPoint, SensorReport, ServiceRunState,
};
use tankerino_model::link::LinkCounters;

use crate::bridge::mirror::{PlanPath, Snapshot, Stamped};
use crate::garden::MissionGarden;
use crate::record::{CommandCounts, Record};

/// Facts about this gateway that go into every state.
#[derive(Debug, Clone)]
pub struct ServerInfo {
    /// The dashboard's address, without the token.
    pub address: String,
    /// "simulation" or "arduino".
    pub run_mode: String,
    /// The map the mission runs on.
    pub map_name: String,
    /// The mission's garden, when its map is one.
    pub garden: MissionGarden,
    /// When the gateway started.
    pub started: Instant,
}

/// `GET /api/state` and every WebSocket message.
#[derive(Debug, Serialize)]
pub struct StateView<'a> {
    /// The serial link to the robot is up (as the serial gateway says).
    pub connected: bool,
    /// Always "running" while the gateway answers.
    pub server_status: &'static str,
    /// The dashboard's address.
    pub address: &'a str,
    /// "simulation" or "arduino".
    pub run_mode: &'a str,
    /// The map's name.
    pub map_name: &'a str,
    /// Seconds since the gateway started.
    pub uptime_s: f64,
    /// "automatic" when the autopilot drives, else "manual".
    pub mode: &'static str,
    /// Whether the autopilot drives.
    pub autopilot: bool,
    /// The estimated pose.
    pub pose: PoseView,
    /// Mission progress.
    pub mission: MissionView,
    /// Coverage counted on the map.
    pub coverage: Option<CoverageView>,
    /// Serial link counters.
    pub link: Option<LinkView>,
    /// The supervisor's service table.
    pub services: Vec<ServiceView>,
    /// The supervisor stopped the robot safely.
    pub safe_stopped: bool,
    /// The simulator's ground truth.
    pub truth: Option<TruthView>,
    /// On a garden, each zone's progress from the ground truth, in the
    /// garden's order; empty on a raster map or before the first truth.
    pub zones: Vec<ZoneView>,
    /// The last sensor report.
    pub sensors: Option<SensorView>,
    /// What this gateway sent.
    pub operator: OperatorView,
    /// The map's geometry.
    pub map: Option<MapInfoView>,
    /// The planned path's summary (the points are at `/api/path`).
    pub path: PathInfoView,
    /// The planner's command requests, counted by kind.
    pub commands: CommandCounts,
    /// The mission record's summary (null in views built without it).
    pub record: Option<RecordInfo>,
}

/// What the mission record holds, so clients know when to fetch more.
#[derive(Debug, Clone, Serialize)]
pub struct RecordInfo {
    /// Mission time, seconds (the simulator's, else the gateway's clock).
    pub mission_time_s: f64,
    /// Samples of the cell counts.
    pub samples: usize,
    /// Trajectory points kept (`/api/trajectory`).
    pub track_points: usize,
    /// Changes when the trajectory was thinned.
    pub track_generation: u64,
    /// Map snapshots (`/api/history`).
    pub snapshots: usize,
    /// The newest snapshot's ID, null before the first.
    pub last_snapshot: Option<u64>,
}

impl RecordInfo {
    /// The summary of `record` at mission time `t_s`.
    pub fn of(record: &Record, t_s: f64) -> Self {
        Self {
            mission_time_s: t_s,
            samples: record.samples.len(),
            track_points: record.track.len(),
            track_generation: record.track_generation,
            snapshots: record.snapshots.len(),
            last_snapshot: record.snapshots.last().map(|s| s.id),
        }
    }
}

/// The pose.
#[derive(Debug, Serialize)]
pub struct PoseView {
    /// Metres east.
    pub x: f64,
    /// Metres north.
    pub y: f64,
    /// Radians counter-clockwise from east.
    pub theta: f64,
    /// The same in degrees.
    pub theta_deg: f64,
    /// Standard deviation of x, metres.
    pub std_x_m: f64,
    /// Standard deviation of y, metres.
    pub std_y_m: f64,
    /// Standard deviation of the heading, degrees.
    pub std_theta_deg: f64,
    /// The localizer's sequence number.
    pub seq: u32,
    /// Age of the pose, or null before the first.
    pub age_ms: Option<u64>,
}

/// The last command the planner requested.
#[derive(Debug, Serialize)]
pub struct CommandView {
    /// Command ID.
    pub id: u64,
    /// "forward", "backward", "left", "right", "stop", "scan", "blade" or
    /// "unknown".
    pub kind: &'static str,
    /// Millimetres or millidegrees.
    pub value: u32,
}

/// Mission progress.
#[derive(Debug, Serialize)]
pub struct MissionView {
    /// "idle", "running", "completed" or "safe-stopped".
    pub state: &'static str,
    /// The planner (plan strategy).
    pub planner: String,
    /// Waypoints reached.
    pub waypoints_done: u32,
    /// Waypoints planned.
    pub waypoints_total: u32,
    /// Waypoints reached, percent.
    pub progress_pct: f64,
    /// The planner's last command, null before the first.
    pub last_command: Option<CommandView>,
    /// Commands requested in the mission.
    pub commands_requested: u32,
    /// Planner restarts resumed from.
    pub resumes: u32,
    /// The manual drive's forward and backward step, mm (0 before the
    /// planner's first status).
    pub manual_step_mm: u32,
    /// The manual drive's turn step, degrees.
    pub manual_turn_deg: f64,
    /// On a garden: the zone being mowed or driven to, its index in the
    /// garden (as in `zones`); null on a raster map.
    pub zone: Option<u32>,
    /// Of that zone's waypoints, those reached.
    pub zone_waypoints_done: u32,
    /// That zone's waypoints.
    pub zone_waypoints_total: u32,
    /// The mower's day; null for a mission without one.
    pub day: Option<DayView>,
    /// Age of the status, null before the first.
    pub age_ms: Option<u64>,
}

/// The mower's day: what it does, its battery, the schedule.
#[derive(Debug, Serialize)]
pub struct DayView {
    /// "docked", "charging", "leaving", "mowing", "returning", "docking",
    /// "paused" or "error".
    pub activity: &'static str,
    /// The same in Home Assistant's terms: "mowing", "paused", "docked",
    /// "returning" or "error".
    pub home_assistant: &'static str,
    /// Why it last went home ("battery", "rain", "schedule", "done",
    /// "operator"), null before the first time.
    pub home_reason: Option<&'static str>,
    /// The battery's state of charge, %.
    pub battery_pct: f64,
    /// Minutes until the next mowing window opens, 0 while one is open,
    /// null for a schedule without one.
    pub minutes_to_window: Option<u32>,
    /// Runs into the dock begun and made.
    pub dockings_tried: u32,
    /// See `dockings_tried`.
    pub dockings_made: u32,
    /// Times the mower went back out to where it stopped.
    pub resumes: u32,
}

/// Coverage counted on the mirrored map.
#[derive(Debug, Serialize)]
pub struct CoverageView {
    /// Free cells.
    pub free_cells: u64,
    /// Free cells mowed.
    pub visited_cells: u64,
    /// Obstacle cells.
    pub occupied_cells: u64,
    /// Cells of unknown occupancy.
    pub unknown_cells: u64,
    /// Mowed share of the free cells, percent.
    pub visited_pct: f64,
    /// Share of all cells seen by a range sensor, percent.
    pub explored_pct: f64,
}

/// Serial link counters.
#[derive(Debug, Serialize)]
pub struct LinkView {
    /// Frames arrive from the robot.
    pub connected: bool,
    /// The robot's boot epoch.
    pub epoch: u32,
    /// The counters, as fields of this object.
    #[serde(flatten)]
    pub counters: LinkCounters,
    /// Age of the counters.
    pub age_ms: u64,
}

/// One row of the service table.
#[derive(Debug, Serialize)]
pub struct ServiceView {
    /// Service name.
    pub name: String,
    /// "stopped", "running", "restarting" or "failed".
    pub state: &'static str,
    /// Process ID, 0 when not running.
    pub pid: u32,
    /// Seconds since the process started.
    pub uptime_s: f64,
    /// Restarts so far.
    pub restarts: u32,
    /// How the last process ended.
    pub last_exit: String,
}

/// The simulator's ground truth.
#[derive(Debug, Serialize)]
pub struct TruthView {
    /// Simulated time, seconds.
    pub sim_time_s: f64,
    /// True x, metres.
    pub x: f64,
    /// True y, metres.
    pub y: f64,
    /// True heading, radians.
    pub theta: f64,
    /// Cells a mower can reach.
    pub reachable_cells: u32,
    /// Reachable cells mowed.
    pub mowed_cells: u32,
    /// Mowed share of the reachable cells, percent.
    pub coverage_pct: f64,
    /// Collisions.
    pub collisions: u32,
    /// Cells outside the lawn visited.
    pub outside_area_cells: u32,
    /// Distance travelled, metres.
    pub path_length_m: f64,
    /// Heading changes over 30 degrees.
    pub turns: u32,
    /// Commands executed by the firmware.
    pub executions: u32,
    /// Command IDs executed more than once.
    pub executed_twice: u32,
    /// RMS pose error, metres.
    pub pose_rms_error_m: f64,
    /// Largest pose error, metres.
    pub pose_max_error_m: f64,
    /// Board resets injected.
    pub resets: u32,
}

/// One zone's progress, from the simulator's ground truth.
#[derive(Debug, Serialize)]
pub struct ZoneView {
    /// The zone's name, from the garden.
    pub name: String,
    /// Share of its reachable lawn cut, percent.
    pub coverage_pct: f64,
    /// Share of its edge strip (within 0.30 m of its outline) cut, percent.
    pub edge_coverage_pct: f64,
    /// Path length driven with the blade on in it, metres.
    pub length_m: f64,
}

/// The last sensor report.
#[derive(Debug, Serialize)]
pub struct SensorView {
    /// Ultrasonic ranges (right, front-right, front, front-left, left), mm, 0 no echo.
    pub ultrasonic_mm: [u16; 5],
    /// Lidar range, mm, 0 no return.
    pub lidar_mm: u16,
    /// Lidar angle relative to the heading, degrees.
    pub lidar_angle_deg: f64,
    /// Magnetometer heading, degrees.
    pub heading_deg: f64,
    /// Command being executed, 0 when idle.
    pub active_command: u64,
    /// Dead-man switch armed.
    pub armed: bool,
    /// Motors running.
    pub moving: bool,
    /// Last motion stopped by an obstacle.
    pub obstacle_stop: bool,
    /// The cutting motor is on.
    pub blade: bool,
    /// The battery pack's voltage, volts.
    pub battery_v: f64,
    /// The charging contacts touch the dock.
    pub docked: bool,
    /// The dock charges the pack.
    pub charging: bool,
    /// The rain sensor is wet.
    pub rain: bool,
    /// Lifted off its wheels or tilted past the firmware's limit.
    pub lifted: bool,
    /// Age of the report.
    pub age_ms: u64,
}

/// An operator command this gateway published.
#[derive(Debug, Serialize)]
pub struct SentView {
    /// "autopilot-on", "autopilot-off", "forward", "backward", "left", "right", "stop" or "scan".
    pub action: &'static str,
    /// Its sequence number.
    pub seq: u64,
}

/// What this gateway sent.
#[derive(Debug, Serialize)]
pub struct OperatorView {
    /// The last command, null before the first.
    pub last_command: Option<SentView>,
    /// Commands published since the start.
    pub commands_sent: u64,
}

/// The map's geometry.
#[derive(Debug, Serialize)]
pub struct MapInfoView {
    /// Width in cells (PNG pixels).
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution_m: f64,
    /// World x of the lower-left corner, metres.
    pub origin_x: f64,
    /// World y of the lower-left corner, metres.
    pub origin_y: f64,
    /// The mapper's revision.
    pub revision: u64,
    /// Changes whenever the map does: reload `/api/map` when it changes.
    pub version: u64,
}

/// The planned path's summary.
#[derive(Debug, Serialize)]
pub struct PathInfoView {
    /// Plan revision (0 before the first plan).
    pub revision: u64,
    /// Index of the point the robot heads for.
    pub next: u32,
    /// Points in the plan.
    pub points: usize,
}

/// `GET /api/path`.
#[derive(Debug, Serialize)]
pub struct PathView {
    /// Plan revision (0 before the first plan).
    pub revision: u64,
    /// Index of the point the robot heads for.
    pub next: u32,
    /// The points as `[x, y]` pairs, metres in the world frame.
    pub points: Vec<[f32; 2]>,
}

/// The browser's name of an operator action.
pub fn action_name(action: OperatorAction) -> &'static str {
    match action {
        OperatorAction::AutopilotOn => "autopilot-on",
        OperatorAction::AutopilotOff => "autopilot-off",
        OperatorAction::Forward => "forward",
        OperatorAction::Backward => "backward",
        OperatorAction::Left => "left",
        OperatorAction::Right => "right",
        OperatorAction::Stop => "stop",
        OperatorAction::Scan => "scan",
        OperatorAction::IncreaseStep => "increase",
        OperatorAction::DecreaseStep => "decrease",
        OperatorAction::BladeOn => "blade_on",
        OperatorAction::BladeOff => "blade_off",
        OperatorAction::Dock => "dock",
        OperatorAction::ScheduleChanged => "schedule-changed",
    }
}

fn age_ms<T>(s: &Stamped<T>, now: Instant) -> u64 {
    now.saturating_duration_since(s.at).as_millis() as u64
}

fn pct(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

/// Standard deviation from a variance; NaN (null in JSON) when invalid.
fn std_dev(variance: f64) -> f64 {
    if variance >= 0.0 {
        variance.sqrt()
    } else {
        f64::NAN
    }
}

/// The state view of `snapshot` at `now`.
pub fn state<'a>(snapshot: &Snapshot, info: &'a ServerInfo, now: Instant) -> StateView<'a> {
    let mission = snapshot.mission.map(|m| m.value);
    let autopilot = mission.is_some_and(|m| m.autopilot);
    StateView {
        connected: snapshot.link.is_some_and(|l| l.value.connected),
        server_status: "running",
        address: &info.address,
        run_mode: &info.run_mode,
        map_name: &info.map_name,
        uptime_s: now.saturating_duration_since(info.started).as_secs_f64(),
        mode: if autopilot { "automatic" } else { "manual" },
        autopilot,
        pose: pose(snapshot, now),
        mission: mission_view(snapshot, now),
        coverage: snapshot.map.as_ref().map(|m| {
            let c = m.counts();
            let geometry = m.geometry();
            CoverageView {
                free_cells: c.free,
                visited_cells: c.visited_free,
                occupied_cells: c.occupied,
                unknown_cells: c.unknown,
                visited_pct: pct(c.visited_free, c.free),
                explored_pct: pct(
                    c.explored,
                    u64::from(geometry.width) * u64::from(geometry.height),
                ),
            }
        }),
        link: snapshot.link.map(|l| link(&l.value, age_ms(&l, now))),
        services: services(snapshot),
        safe_stopped: snapshot.services.is_some_and(|s| s.value.safe_stopped)
            || mission.is_some_and(|m| MissionState::from_u8(m.state) == MissionState::SafeStopped),
        truth: snapshot.truth.map(|t| truth(&t.value)),
        zones: snapshot
            .truth
            .map(|t| zones(&t.value, info.garden.zone_names()))
            .unwrap_or_default(),
        sensors: snapshot.sensors.map(|s| sensors(&s.value, age_ms(&s, now))),
        operator: OperatorView {
            last_command: snapshot.last_command.map(|c| SentView {
                action: action_name(c.action),
                seq: c.seq,
            }),
            commands_sent: snapshot.commands_sent,
        },
        map: snapshot.map.as_ref().map(|m| {
            let g = m.geometry();
            MapInfoView {
                width: g.width,
                height: g.height,
                resolution_m: g.resolution,
                origin_x: g.origin_x,
                origin_y: g.origin_y,
                revision: m.revision(),
                version: m.version(),
            }
        }),
        path: snapshot.path.as_deref().map_or(
            PathInfoView {
                revision: 0,
                next: 0,
                points: 0,
            },
            |p| PathInfoView {
                revision: p.revision,
                next: p.next,
                points: p.points.len(),
            },
        ),
        commands: snapshot.commands,
        record: None,
    }
}

fn pose(snapshot: &Snapshot, now: Instant) -> PoseView {
    let p = snapshot.pose.map(|p| p.value).unwrap_or_default();
    PoseView {
        x: p.x,
        y: p.y,
        theta: p.theta,
        theta_deg: p.theta.to_degrees(),
        std_x_m: std_dev(p.covariance[0]),
        std_y_m: std_dev(p.covariance[4]),
        std_theta_deg: std_dev(p.covariance[8]).to_degrees(),
        seq: p.seq,
        age_ms: snapshot.pose.map(|s| age_ms(&s, now)),
    }
}

fn mission_view(snapshot: &Snapshot, now: Instant) -> MissionView {
    let m = snapshot.mission.map(|m| m.value).unwrap_or_default();
    MissionView {
        state: MissionState::from_u8(m.state).name(),
        planner: m.planner.as_str().to_owned(),
        waypoints_done: m.waypoints_done,
        waypoints_total: m.waypoints_total,
        progress_pct: pct(u64::from(m.waypoints_done), u64::from(m.waypoints_total)).min(100.0),
        last_command: (m.last_command_id != 0).then(|| CommandView {
            id: m.last_command_id,
            kind: CommandKind::from_u8(m.last_command_kind).map_or("unknown", CommandKind::name),
            value: m.last_command_value,
        }),
        commands_requested: m.commands_requested,
        resumes: m.resumes,
        manual_step_mm: m.manual_step_mm,
        manual_turn_deg: f64::from(m.manual_turn_mdeg) / 1000.0,
        zone: m.zone.checked_sub(1),
        zone_waypoints_done: m.zone_waypoints_done,
        zone_waypoints_total: m.zone_waypoints_total,
        day: day_view(&m.day),
        age_ms: snapshot.mission.map(|s| age_ms(&s, now)),
    }
}

fn day_view(d: &tankerino_ipc_types::DayStatus) -> Option<DayView> {
    let activity = MowerActivity::from_u8(d.activity)?;
    Some(DayView {
        activity: activity.name(),
        home_assistant: activity.home_assistant(),
        home_reason: HomeReason::from_u8(d.home_reason).map(HomeReason::name),
        battery_pct: (f64::from(d.battery_pct) * 10.0).round() / 10.0,
        minutes_to_window: (d.minutes_to_window != u32::MAX).then_some(d.minutes_to_window),
        dockings_tried: d.dockings_tried,
        dockings_made: d.dockings_made,
        resumes: d.resumes,
    })
}

fn link(l: &LinkStats, age_ms: u64) -> LinkView {
    LinkView {
        connected: l.connected,
        epoch: l.epoch,
        counters: LinkCounters::from(l),
        age_ms,
    }
}

fn services(snapshot: &Snapshot) -> Vec<ServiceView> {
    let Some(table) = snapshot.services.map(|s| s.value) else {
        return Vec::new();
    };
    let count = (table.count as usize).min(table.entries.len());
    table.entries[..count]
        .iter()
        .map(|e| ServiceView {
            name: e.name.as_str().to_owned(),
            state: ServiceRunState::from_u8(e.state).name(),
            pid: e.pid,
            uptime_s: e.uptime_ms as f64 / 1000.0,
            restarts: e.restarts,
            last_exit: e.last_exit.as_str().to_owned(),
        })
        .collect()
}

fn truth(t: &GroundTruth) -> TruthView {
    TruthView {
        sim_time_s: t.sim_time_ms as f64 / 1000.0,
        x: t.x,
        y: t.y,
        theta: t.theta,
        reachable_cells: t.reachable_cells,
        mowed_cells: t.mowed_cells,
        coverage_pct: pct(u64::from(t.mowed_cells), u64::from(t.reachable_cells)),
        collisions: t.collisions,
        outside_area_cells: t.outside_area_cells,
        path_length_m: t.path_length_m,
        turns: t.turns,
        executions: t.executions,
        executed_twice: t.executed_twice,
        pose_rms_error_m: t.pose_rms_error_m,
        pose_max_error_m: t.pose_max_error_m,
        resets: t.resets,
    }
}

/// The zones of the ground truth `t`, named by `names` (the garden's, in
/// its order): as many as both have.
fn zones(t: &GroundTruth, names: &[String]) -> Vec<ZoneView> {
    let count = (t.zone_count as usize).min(t.zones.len());
    names
        .iter()
        .zip(&t.zones[..count])
        .map(|(name, z)| ZoneView {
            name: name.clone(),
            coverage_pct: z.coverage_pct(),
            edge_coverage_pct: z.edge_coverage_pct(),
            length_m: z.length_m,
        })
        .collect()
}

fn sensors(s: &SensorReport, age_ms: u64) -> SensorView {
    SensorView {
        ultrasonic_mm: s.ultrasonic_mm,
        lidar_mm: s.lidar_mm,
        lidar_angle_deg: f64::from(s.lidar_angle_mdeg) / 1000.0,
        heading_deg: f64::from(s.heading_mdeg) / 1000.0,
        active_command: s.active_command,
        armed: s.flags & report_flags::ARMED != 0,
        moving: s.flags & report_flags::MOVING != 0,
        obstacle_stop: s.flags & report_flags::OBSTACLE_STOP != 0,
        blade: s.flags & report_flags::BLADE != 0,
        battery_v: f64::from(s.battery_mv) / 1000.0,
        docked: s.flags & report_flags::DOCKED != 0,
        charging: s.flags & report_flags::CHARGING != 0,
        rain: s.flags & report_flags::RAIN != 0,
        lifted: s.flags & (report_flags::LIFTED | report_flags::TILTED) != 0,
        age_ms,
    }
}

/// The path view of `path` (empty before the first plan).
pub fn path(path: Option<&PlanPath>) -> PathView {
    path.map_or(
        PathView {
            revision: 0,
            next: 0,
            points: Vec::new(),
        },
        |p| PathView {
            revision: p.revision,
            next: p.next,
            points: p.points.iter().map(|&PathPoint { x, y }| [x, y]).collect(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_ipc_types::{
        FixedText, MissionStatus, Pose, ServiceEntry, ServiceTable, ZoneTruth,
    };

    fn info() -> ServerInfo {
        ServerInfo {
            address: "http://127.0.0.1:1/".into(),
            run_mode: "simulation".into(),
            map_name: "garden".into(),
            garden: MissionGarden::NotAGarden,
            started: Instant::now(),
        }
    }

    #[test]
    fn zones_are_named_from_the_garden_in_its_order() {
        let now = Instant::now();
        let mut t = GroundTruth {
            zone_count: 2,
            ..GroundTruth::default()
        };
        t.zones[0] = ZoneTruth {
            reachable_cells: 200,
            cut_cells: 50,
            edge_cells: 10,
            cut_edge_cells: 10,
            length_m: 12.5,
        };
        t.zones[1].reachable_cells = 100;
        // A third zone's figures with no name are not shown.
        t.zones[2].reachable_cells = 7;
        let snapshot = Snapshot {
            truth: Some(Stamped { value: t, at: now }),
            ..Snapshot::default()
        };
        let mut info = info();
        let v = serde_json::to_value(state(&snapshot, &info, now)).unwrap();
        assert_eq!(v["zones"], serde_json::json!([]), "no garden, no zones");
        info.garden = MissionGarden::Loaded {
            text: axum::body::Bytes::new(),
            zones: vec!["front".into(), "back".into(), "side".into()],
        };
        let v = serde_json::to_value(state(&snapshot, &info, now)).unwrap();
        assert_eq!(
            v["zones"],
            serde_json::json!([
                {"name": "front", "coverage_pct": 25.0, "edge_coverage_pct": 100.0, "length_m": 12.5},
                {"name": "back", "coverage_pct": 0.0, "edge_coverage_pct": 100.0, "length_m": 0.0},
            ])
        );
        let v = serde_json::to_value(state(&Snapshot::default(), &info, now)).unwrap();
        assert_eq!(v["zones"], serde_json::json!([]), "no truth yet");
    }

    #[test]
    fn empty_snapshot_has_the_contract_fields() {
        let info = info();
        let v = serde_json::to_value(state(&Snapshot::default(), &info, Instant::now())).unwrap();
        for key in [
            "pose",
            "mode",
            "autopilot",
            "mission",
            "services",
            "connected",
            "link",
            "truth",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert_eq!(v["mode"], "manual");
        assert_eq!(v["pose"]["age_ms"], serde_json::Value::Null);
        assert_eq!(v["mission"]["state"], "idle");
        assert_eq!(v["services"], serde_json::json!([]));
    }

    #[test]
    fn the_sensor_flags_say_armed_moving_obstacle_and_blade() {
        let with = |flags| {
            sensors(
                &SensorReport {
                    flags,
                    ..SensorReport::default()
                },
                0,
            )
        };
        let v = with(report_flags::ARMED | report_flags::BLADE);
        assert_eq!(
            (v.armed, v.moving, v.obstacle_stop, v.blade),
            (true, false, false, true)
        );
        let v = with(report_flags::MOVING | report_flags::OBSTACLE_STOP);
        assert_eq!(
            (v.armed, v.moving, v.obstacle_stop, v.blade),
            (false, true, true, false)
        );
    }

    #[test]
    fn values_are_converted() {
        let now = Instant::now();
        let mut table = ServiceTable {
            count: 200, // a foreign writer's nonsense must not index out of bounds
            ..ServiceTable::default()
        };
        table.entries[0] = ServiceEntry {
            name: FixedText::new("mapper"),
            state: 1,
            pid: 42,
            uptime_ms: 1500,
            restarts: 2,
            last_exit: FixedText::new("killed by SIGKILL"),
        };
        let snapshot = Snapshot {
            pose: Some(Stamped {
                value: Pose {
                    x: 1.0,
                    theta: std::f64::consts::FRAC_PI_2,
                    covariance: [0.04, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                    ..Pose::default()
                },
                at: now,
            }),
            mission: Some(Stamped {
                value: MissionStatus {
                    state: 1,
                    autopilot: true,
                    planner: FixedText::new("estar"),
                    waypoints_done: 1,
                    waypoints_total: 4,
                    last_command_id: 44,
                    last_command_kind: 1,
                    last_command_value: 18408,
                    manual_step_mm: 500,
                    manual_turn_mdeg: 30_000,
                    zone: 2,
                    zone_waypoints_done: 3,
                    zone_waypoints_total: 9,
                    day: tankerino_ipc_types::DayStatus {
                        activity: MowerActivity::Charging as u8,
                        home_reason: HomeReason::Rain as u8,
                        battery_pct: 42.5,
                        ..Default::default()
                    },
                    ..MissionStatus::default()
                },
                at: now,
            }),
            services: Some(Stamped {
                value: table,
                at: now,
            }),
            ..Snapshot::default()
        };
        let info = info();
        let v = serde_json::to_value(state(&snapshot, &info, now)).unwrap();
        assert_eq!(v["mode"], "automatic");
        assert_eq!(v["pose"]["theta_deg"], 90.0);
        assert!((v["pose"]["std_x_m"].as_f64().unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(v["pose"]["std_y_m"], serde_json::Value::Null);
        assert_eq!(v["mission"]["progress_pct"], 25.0);
        assert_eq!(v["mission"]["planner"], "estar");
        assert_eq!(v["mission"]["last_command"]["kind"], "forward");
        assert_eq!(v["mission"]["manual_step_mm"], 500);
        assert_eq!(v["mission"]["manual_turn_deg"], 30.0);
        // The second zone of the garden, 3 of its 9 waypoints reached.
        assert_eq!(v["mission"]["zone"], 1);
        assert_eq!(v["mission"]["zone_waypoints_done"], 3);
        assert_eq!(v["mission"]["zone_waypoints_total"], 9);
        assert_eq!(v["mission"]["day"]["activity"], "charging");
        assert_eq!(v["mission"]["day"]["home_assistant"], "docked");
        assert_eq!(v["mission"]["day"]["home_reason"], "rain");
        assert_eq!(v["mission"]["day"]["battery_pct"], 42.5);
        assert_eq!(v["mission"]["day"]["minutes_to_window"], 0);
        assert_eq!(v["services"].as_array().unwrap().len(), 8);
        assert_eq!(v["services"][0]["name"], "mapper");
        assert_eq!(v["services"][0]["uptime_s"], 1.5);
        assert_eq!(v["services"][0]["last_exit"], "killed by SIGKILL");
    }
}
