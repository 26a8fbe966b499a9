//! `tankerino run`: the mission on the real robot, as systemd runs it.
//!
//! Like `sim` without the simulator: the supervisor starts the serial
//! gateway (on the Arduino's real port), the localizer, the mapper, the
//! planner and the web gateway, restarts them under the configured policy,
//! and tells systemd it is ready and alive (sd_notify). The mission state
//! in the data directory is kept across restarts: a restarted robot resumes
//! its mission. The autopilot starts off; the owner switches it on from the
//! dashboard.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Deserialize;
use tankerino_config::{DayConfig, MissionConfig, MqttConfig, NoiseLevel, CUT_WIDTH_M};
use tankerino_ipc_types::open::{create_node, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_supervisor::{Deadlines, RestartPolicy, Strategy, Supervisor};

use crate::cli::RunArgs;
use crate::sdnotify::Notifier;
use crate::sim::child_specs;
use crate::supervision::{Supervision, Woken};
use crate::UsageError;

/// The services of the brain on the robot, in start order.
pub const ROBOT_SERVICES: [&str; 5] = [
    "serial-gateway",
    "localizer",
    "mapper",
    "planner",
    "web-gateway",
];

/// The services on the robot: [`ROBOT_SERVICES`], the MQTT gateway when
/// the configuration names a broker, and the camera service when it names
/// a camera.
fn robot_services(mqtt: bool, camera: bool) -> Vec<&'static str> {
    let mut names = ROBOT_SERVICES.to_vec();
    if mqtt {
        names.push(tankerino_mqtt_gateway::NODE_NAME);
    }
    if camera {
        names.push(tankerino_camera::NODE_NAME);
    }
    names
}

/// `tankerino.toml`, the robot's configuration (see `deploy/tankerino.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// The robot.
    pub robot: RobotSection,
    /// The mission.
    pub mission: MissionSection,
    /// The supervisor's policy.
    #[serde(default)]
    pub supervisor: SupervisorSection,
    /// `[mqtt]`: the MQTT broker, for Home Assistant; no MQTT gateway runs
    /// without it.
    #[serde(default)]
    pub mqtt: Option<MqttConfig>,
    /// `[day]`: the mower's day (battery, schedule, dock where the garden
    /// has none); without it the robot mows when the owner says so.
    #[serde(default)]
    pub day: Option<DayConfig>,
    /// `[gnss]`: an RTK receiver, where one is fitted (its serial device
    /// and the garden's datum); the thesis robot has none.
    #[serde(default)]
    pub gnss: Option<tankerino_config::GnssConfig>,
    /// `[camera]`: the camera's V4L2 device; with it the camera service
    /// captures frames, and the localizer's particle filter weighs the
    /// lawn's edges it sees in them (on a garden map).
    #[serde(default)]
    pub camera: Option<tankerino_config::CameraConfig>,
}

/// `[robot]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// The Arduino's serial device, e.g. `/dev/tankerino-arduino`.
    pub serial_device: PathBuf,
    /// Cutting width, metres.
    #[serde(default = "default_cut")]
    pub cut_width_m: f64,
}

fn default_cut() -> f64 {
    CUT_WIDTH_M
}

/// `[mission]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    /// Where maps, state and the token live.
    pub data_dir: PathBuf,
    /// The lawn's map.
    pub map: PathBuf,
    /// Coverage planner.
    #[serde(default)]
    pub planner: Option<String>,
    /// Localizer.
    #[serde(default)]
    pub localizer: Option<String>,
    /// Web gateway address.
    #[serde(default = "default_listen")]
    pub listen: String,
}

fn default_listen() -> String {
    "0.0.0.0:8080".into()
}

/// `[supervisor]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSection {
    /// First restart delay, ms.
    pub base_backoff_ms: u64,
    /// Largest restart delay, ms.
    pub max_backoff_ms: u64,
    /// Restarts allowed within `window_s` before a service counts as failing.
    pub max_restarts: u32,
    /// The intensity window, seconds.
    pub window_s: u64,
    /// A service silent for this long is hung, ms.
    pub heartbeat_deadline_ms: u64,
}

impl Default for SupervisorSection {
    fn default() -> Self {
        let p = RestartPolicy::default();
        Self {
            base_backoff_ms: p.base_backoff_ms,
            max_backoff_ms: p.max_backoff_ms,
            max_restarts: p.max_restarts,
            window_s: p.window_ms / 1000,
            heartbeat_deadline_ms: Deadlines::default().heartbeat.as_millis() as u64,
        }
    }
}

/// The minute of the week now on the robot's local clock (0 is Monday
/// 00:00): where the schedule's windows stand when the mission starts.
fn local_minute_of_week(now: &chrono::DateTime<chrono::Local>) -> u32 {
    use chrono::{Datelike, Timelike};
    now.weekday().num_days_from_monday() * 1440 + now.hour() * 60 + now.minute()
}

/// The start of the minute of `now`, wall-clock ms since the UNIX epoch:
/// the mission's epoch, so that its clock and the local minute of the week
/// the day starts from agree.
fn minute_start_unix_ms(now: &chrono::DateTime<chrono::Local>) -> u64 {
    let ms = u64::try_from(now.timestamp_millis()).unwrap_or(0);
    ms - ms % 60_000
}

/// Reads and checks the configuration file.
pub fn load(path: &Path) -> Result<RobotConfig, UsageError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    let cfg: RobotConfig = toml::from_str(&text)
        .map_err(|e| UsageError(format!("{}: {}", path.display(), e.message())))?;
    // A deadline shorter than two heartbeat periods would kill healthy
    // services for one late beat.
    let min_deadline_ms = 2 * HEARTBEAT_PERIOD.as_millis() as u64;
    if cfg.supervisor.max_backoff_ms < cfg.supervisor.base_backoff_ms
        || cfg.supervisor.heartbeat_deadline_ms < min_deadline_ms
    {
        return Err(UsageError(format!(
            "{}: [supervisor] needs base_backoff_ms <= max_backoff_ms and heartbeat_deadline_ms >= {min_deadline_ms} (two heartbeat periods)",
            path.display()
        )));
    }
    if cfg.mission.listen.parse::<std::net::SocketAddr>().is_err() {
        return Err(UsageError(format!(
            "{}: listen `{}` is not HOST:PORT",
            path.display(),
            cfg.mission.listen
        )));
    }
    if let Some(d) = &cfg.day {
        d.check()
            .map_err(|e| UsageError(format!("{}: [day]: {e}", path.display())))?;
    }
    if let Some(m) = &cfg.mqtt {
        tankerino_mqtt_gateway::Settings::from_config(m)
            .map_err(|e| UsageError(format!("{}: [mqtt] {e}", path.display())))?;
    }
    Ok(cfg)
}

/// Runs until SIGTERM or SIGINT.
pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let robot = load(&args.config)?;
    tankerino_map::load_map(
        &robot.mission.map,
        0.1,
        &tankerino_map::LoadLimits::default(),
    )
    .map_err(|e| UsageError(format!("{}: {e}", robot.mission.map.display())))?;
    let data_dir = &robot.mission.data_dir;
    std::fs::create_dir_all(data_dir)
        .with_context(|| format!("creating {}", data_dir.display()))?;
    let started = chrono::Local::now();
    let cfg = MissionConfig {
        instance: args.instance.clone(),
        data_dir: data_dir.clone(),
        map: robot.mission.map.display().to_string(),
        planner: robot
            .mission
            .planner
            .clone()
            .unwrap_or_else(|| tankerino_coverage::DEFAULT_PLANNER.to_string()),
        localizer: robot
            .mission
            .localizer
            .clone()
            .unwrap_or_else(|| tankerino_config::DEFAULT_LOCALIZER.to_string()),
        speed: 1.0,
        seed: 0,
        noise: NoiseLevel::Realistic,
        faults: String::new(),
        cut_width_m: robot.robot.cut_width_m,
        listen: robot.mission.listen.clone(),
        serial_device: robot.robot.serial_device.clone(),
        autostart: false,
        mode: "arduino".into(),
        safety_guard: false,
        camera: robot.camera.is_some(),
        camera_device: robot.camera.as_ref().map(|c| c.device.clone()),
        gnss: robot.gnss.clone(),
        zones: Vec::new(),
        day: robot.day.clone().map(|d| DayConfig {
            start_minute: local_minute_of_week(&started),
            ..d
        }),
        fixed_link_timing: false,
        one_move_at_a_time: false,
        mqtt: robot.mqtt.clone(),
        // The start of the minute `start_minute` names, so that the day's
        // minute of the week is the local clock's.
        epoch_unix_ms: Some(minute_start_unix_ms(&started)),
    };
    std::fs::create_dir_all(cfg.state_dir())
        .with_context(|| format!("creating {}", cfg.state_dir().display()))?;
    cfg.save()?;
    let iox = cfg.iox_config()?;
    let exe = std::env::current_exe().context("finding the tankerino binary")?;
    let s = &robot.supervisor;
    let policy = RestartPolicy {
        base_backoff_ms: s.base_backoff_ms,
        max_backoff_ms: s.max_backoff_ms,
        max_restarts: s.max_restarts,
        window_ms: s.window_s * 1000,
        ..RestartPolicy::default()
    };
    let deadlines = Deadlines {
        heartbeat: Duration::from_millis(s.heartbeat_deadline_ms),
        ..Deadlines::default()
    };
    let node = create_node("supervisor", &iox)?;
    let ports = Ports::new(&node);
    let mut supervision = Supervision::new(&ports)?;
    let services = robot_services(cfg.mqtt.is_some(), cfg.camera);
    let mut supervisor = Supervisor::new(
        child_specs(&exe, data_dir, &services, policy),
        Strategy::OneForOne,
        deadlines,
        iox.clone(),
    );
    let notifier = Notifier::from_env();
    let mut ready = false;
    let mut last_watchdog = Instant::now();
    tracing::info!(device = %cfg.serial_device.display(), data = %data_dir.display(), "robot mission starting");
    // The loop sleeps until a child exits, a heartbeat or a command comes,
    // or the next deadline of supervision or of the watchdog is due.
    let waits = waitset()?;
    let sources = supervision.wake_sources();
    let woken_by = sources
        .iter()
        .map(|s| waits.attach_notification(s))
        .collect::<Result<Vec<_>, _>>()?;
    loop {
        let mut next = supervision.next_deadline(&supervisor);
        if let Some(every) = notifier.watchdog_interval() {
            next = next.min(last_watchdog + every);
        }
        let mut woken = Woken::default();
        if !wait(
            &waits,
            Some(next.saturating_duration_since(Instant::now())),
            |id| woken.note(&woken_by, |g| id.has_event_from(g)),
        )? {
            break;
        }
        supervision.step(&mut supervisor, woken)?;
        if !ready
            && ROBOT_SERVICES
                .iter()
                .all(|n| supervisor.pid_of(n).is_some())
        {
            ready = true;
            notifier.notify("READY=1\nSTATUS=all services running");
        }
        if let Some(every) = notifier.watchdog_interval() {
            if last_watchdog.elapsed() >= every {
                last_watchdog = Instant::now();
                notifier.notify("WATCHDOG=1");
            }
        }
    }
    notifier.notify("STOPPING=1");
    tracing::info!("stopping");
    drop(woken_by);
    drop(supervision);
    supervisor.shutdown(Duration::from_secs(5));
    drop(node);
    if cfg.instance.is_some() {
        tankerino_supervisor::process::remove_instance_files(&iox);
    }
    Ok(ExitCode::SUCCESS)
}
