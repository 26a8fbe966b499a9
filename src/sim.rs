//! `tankerino sim`: a whole mission in simulation.
//!
//! This process is the supervisor: it writes the mission configuration,
//! starts every service as its own process (`tankerino service NAME`),
//! restarts one that dies, injects `--kill` faults, publishes the service
//! table, and at the end writes `report.json` from the ground truth, the
//! link counters and the history check.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant, SystemTime};

use anyhow::Context;
use nix::sys::signal::Signal;
use tankerino_config::clock::unix_ms;
use tankerino_config::{MissionConfig, MqttConfig, NoiseLevel, BUILTIN_MAP, CUT_WIDTH_M};
use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_ipc_types::{
    CommandState, GroundTruth, LinkStats, MissionState, MissionStatus, SERVICE_NAMES,
};
use tankerino_map::{load_map, LoadLimits};
use tankerino_report::{
    Coverage, Link, Localization, PathStats, Report, ReportData, Safety, SupervisorStats,
    Throughput, ZoneSummary, REPORT_FILE,
};
use tankerino_supervisor::{
    ChildSpec, Deadlines, RestartPolicy, RestartType, Strategy, Supervisor,
};

use crate::cli::{Executor, LinkTiming, Noise, SimArgs};
use crate::history;
use crate::kill::{KillSchedule, KillSpec, POWER};
use crate::mower_day::{self, DayLog};
use crate::power_cut::PowerCuts;
use crate::power_off::PowerWatch;
use crate::report::summary;
use crate::supervision::{Supervision, Woken};
use crate::UsageError;
use tankerino_model::link::LinkCounters;
use tankerino_model::stats::percentile;

/// Wall time the children get to stop after SIGTERM.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// Wall time between the mission's completion and the shutdown, so the last
/// command's outcome is logged.
const COMPLETION_GRACE: Duration = Duration::from_millis(1500);

/// The default data directory: `$XDG_DATA_HOME/tankerino`, else
/// `~/.local/share/tankerino`, else `./tankerino-data`.
pub fn default_data_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("XDG_DATA_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("tankerino");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|h| !h.is_empty()) {
        return PathBuf::from(h).join(".local/share/tankerino");
    }
    PathBuf::from("tankerino-data")
}

fn validate(args: &SimArgs) -> Result<(), UsageError> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 1000.0) {
        return Err(UsageError(format!(
            "--speed {}: must be in (0, 1000]",
            args.speed
        )));
    }
    if !(args.max_sim_minutes.is_finite() && args.max_sim_minutes > 0.0) {
        return Err(UsageError(format!(
            "--max-sim-minutes {}: must be positive",
            args.max_sim_minutes
        )));
    }
    if args.listen.parse::<std::net::SocketAddr>().is_err() {
        return Err(UsageError(format!(
            "--listen `{}`: expected HOST:PORT",
            args.listen
        )));
    }
    if let Some(url) = &args.mqtt {
        tankerino_mqtt_gateway::Settings::parse(url, &args.mower_id, args.mqtt_ca.clone())
            .map_err(|e| UsageError(format!("--mqtt: {e}")))?;
    } else if args.mqtt_ca.is_some() {
        return Err(UsageError("--mqtt-ca needs --mqtt".into()));
    }
    if let Some(p) = &args.planner {
        if tankerino_planner::planner_by_name(p).is_none() {
            return Err(UsageError(format!(
                "unknown planner `{p}`; one of: {}",
                tankerino_planner::PLANNER_NAMES.join(", ")
            )));
        }
    }
    if let Some(c) = args.cut_width {
        if !(c.is_finite() && c > 0.05 && c < 2.0) {
            return Err(UsageError(format!(
                "--cut-width {c}: must be between 0.05 and 2 metres"
            )));
        }
    }
    tankerino_simulator::faults::FaultSpec::parse(&args.faults)
        .map_err(|e| UsageError(format!("--faults: {e}")))?;
    tankerino_ipc_types::config_for_instance(args.instance.as_deref())
        .map_err(|e| UsageError(e.to_string()))?;
    Ok(())
}

/// The services of a simulated mission, in start order: every one of
/// [`SERVICE_NAMES`], but the MQTT gateway only with a broker to talk to,
/// and never the camera service (the simulator renders the frames).
pub fn mission_services(mqtt: bool) -> Vec<&'static str> {
    SERVICE_NAMES
        .iter()
        .copied()
        .filter(|n| mqtt || *n != tankerino_mqtt_gateway::NODE_NAME)
        .filter(|n| *n != tankerino_camera::NODE_NAME)
        .collect()
}

/// The children of a mission: `tankerino service NAME --data-dir DATA` for
/// each of `names`, in start order, under `policy`.
pub fn child_specs(
    exe: &Path,
    data_dir: &Path,
    names: &[&'static str],
    policy: RestartPolicy,
) -> Vec<ChildSpec> {
    names
        .iter()
        .map(|&name| {
            let exe = exe.to_path_buf();
            let data_dir = data_dir.to_path_buf();
            ChildSpec {
                name: name.to_string(),
                command: Box::new(move || {
                    let mut c = Command::new(&exe);
                    c.arg("service").arg(name).arg("--data-dir").arg(&data_dir);
                    c
                }),
                policy,
                restart: RestartType::Permanent,
                // The gateway's serial device is the simulator's pty: a
                // new simulator means a new device (rest_for_one).
                depends_on_previous: name == "serial-gateway",
            }
        })
        .collect()
}

/// What the supervisor heard of the mission.
#[derive(Default)]
struct Observed {
    mission: Option<MissionStatus>,
    truth: Option<GroundTruth>,
    link: Option<LinkStats>,
    /// Counters of gateway processes that are gone (a restarted gateway
    /// counts from zero).
    link_before: LinkCounters,
    last_link: LinkCounters,
}

impl Observed {
    /// Adds a gateway's counters; a drop in them means a new gateway.
    fn add_link(&mut self, s: LinkStats) {
        let now = LinkCounters::from(&s);
        if now.sent < self.last_link.sent || now.received < self.last_link.received {
            self.link_before = self.link_before + self.last_link;
        }
        self.last_link = now;
        self.link = Some((self.link_before + now).to_stats(s.connected, s.epoch));
    }
}

/// Runs a mission.
pub fn run(args: SimArgs) -> anyhow::Result<ExitCode> {
    validate(&args)?;
    let wall_start = Instant::now();
    // Refuse a bad map before anything is written.
    if !args.zones.is_empty()
        && !args
            .map
            .as_deref()
            .is_some_and(tankerino_config::is_garden_file)
    {
        return Err(UsageError("--zones needs a .geojson garden".into()).into());
    }
    let map_name = match &args.map {
        Some(p) if tankerino_config::is_garden_file(p) => {
            let garden = tankerino_config::read_garden(p).map_err(|e| UsageError(e.to_string()))?;
            if let Some(unknown) = args.zones.iter().find(|z| garden.zone(z).is_none()) {
                return Err(UsageError(format!(
                    "--zones: {}: the garden has no zone `{unknown}`",
                    p.display()
                ))
                .into());
            }
            std::fs::canonicalize(p)
                .with_context(|| format!("resolving {}", p.display()))?
                .display()
                .to_string()
        }
        Some(p) => {
            load_map(p, 0.1, &LoadLimits::default())
                .map_err(|e| UsageError(format!("{}: {e}", p.display())))?;
            std::fs::canonicalize(p)
                .with_context(|| format!("resolving {}", p.display()))?
                .display()
                .to_string()
        }
        None => BUILTIN_MAP.to_string(),
    };
    let data_dir = args.data_dir.clone().unwrap_or_else(default_data_dir);
    std::fs::create_dir_all(&data_dir)
        .with_context(|| format!("creating {}", data_dir.display()))?;
    let data_dir = std::fs::canonicalize(&data_dir)
        .with_context(|| format!("resolving {}", data_dir.display()))?;
    let planner = args
        .planner
        .clone()
        .unwrap_or_else(|| tankerino_planner::DEFAULT_PLANNER.to_string());
    let mut cfg = MissionConfig {
        instance: args.instance.clone(),
        data_dir: data_dir.clone(),
        map: map_name.clone(),
        planner: planner.clone(),
        localizer: args
            .localizer
            .clone()
            .unwrap_or_else(|| tankerino_config::DEFAULT_LOCALIZER.to_string()),
        speed: args.speed,
        seed: args.seed,
        noise: match args.noise {
            Noise::Ideal => NoiseLevel::Ideal,
            Noise::Realistic => NoiseLevel::Realistic,
        },
        faults: args.faults.clone(),
        cut_width_m: args.cut_width.unwrap_or(CUT_WIDTH_M),
        listen: args.listen.clone(),
        serial_device: data_dir.join("robot.tty"),
        autostart: !args.manual,
        mode: "simulation".into(),
        safety_guard: args.safety_guard,
        camera: args.camera,
        camera_device: None,
        gnss: args.gnss.then(|| tankerino_config::GnssConfig {
            device: data_dir.join("gnss.tty"),
            datum_lat_deg: tankerino_config::SIM_GNSS_DATUM.0,
            datum_lon_deg: tankerino_config::SIM_GNSS_DATUM.1,
        }),
        zones: args.zones.clone(),
        fixed_link_timing: args.link_timing == LinkTiming::Fixed,
        one_move_at_a_time: args.executor == Executor::OneMove,
        mqtt: args.mqtt.as_ref().map(|url| MqttConfig {
            url: url.clone(),
            mower_id: args.mower_id.clone(),
            ca_file: args.mqtt_ca.clone(),
        }),
        day: mower_day::from_args(&args)?,
        epoch_unix_ms: None,
    };
    mower_day::check_ground(&cfg)?;
    let kill = args
        .kill
        .as_deref()
        .map(KillSpec::parse)
        .transpose()
        .map_err(|e| UsageError(format!("--kill: {e}")))?;
    let services = mission_services(cfg.mqtt.is_some());
    if let Some(KillSpec::At(at)) = &kill {
        if let Some((name, _)) = at
            .iter()
            .find(|(n, _)| n != POWER && !services.contains(&n.as_str()))
        {
            return Err(
                UsageError(format!("--kill: `{name}` does not run in this mission")).into(),
            );
        }
    }
    // A new mission starts from a clean state.
    let state_dir = cfg.state_dir();
    match std::fs::remove_dir_all(&state_dir) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("clearing {}", state_dir.display()))
        }
        _ => {}
    }
    std::fs::create_dir_all(&state_dir)
        .with_context(|| format!("creating {}", state_dir.display()))?;
    // Mission time starts now, in every process the supervisor starts.
    cfg.epoch_unix_ms = Some(unix_ms(SystemTime::now()));
    cfg.save()?;
    let iox = cfg.iox_config()?;
    let exe = std::env::current_exe().context("finding the tankerino binary")?;

    let node = create_node("supervisor", &iox)?;
    let ports = Ports::new(&node);
    let mission_sub = ports.mission_status()?.receiver()?;
    let truth_sub = ports.ground_truth()?.receiver()?;
    let link_sub = ports.link_stats()?.receiver()?;

    let report_dir = args.report_dir.clone().unwrap_or_else(|| data_dir.clone());
    let mut supervisor = Supervisor::new(
        child_specs(&exe, &data_dir, &services, RestartPolicy::default()),
        Strategy::RestForOne,
        Deadlines::default(),
        iox.clone(),
    );
    let mut supervision = Supervision::new(&ports)?;
    let mut schedule = kill.map(|k| KillSchedule::new(k, args.seed));
    let mut kills_injected = 0u64;
    let mut power_cuts = PowerCuts::default();
    // Only a mission with power cuts watches what the brain takes in.
    let mut power_watch = schedule
        .as_ref()
        .is_some_and(KillSchedule::cuts_power)
        .then(|| PowerWatch::open(&ports))
        .transpose()?;
    // A run of the mower's day lasts its days.
    let max_sim_ms = cfg
        .day
        .as_ref()
        .and_then(mower_day::run_ms)
        .unwrap_or((args.max_sim_minutes * 60_000.0) as u64);
    let mut day_log = cfg.day.as_ref().map(DayLog::new).unwrap_or_default();
    let mut seen = Observed::default();
    let mut completed_at: Option<Instant> = None;
    let mut reported_completion = false;
    eprintln!(
        "tankerino: mission on {} with planner {}; data in {}",
        map_name,
        planner,
        data_dir.display()
    );
    // The loop sleeps until a child exits, a heartbeat, a command or a
    // status comes, or the next deadline of supervision, of the kill
    // schedule or of the completion is due.
    let waits = waitset()?;
    let sources = supervision.wake_sources();
    let woken_by = sources
        .iter()
        .map(|s| waits.attach_notification(s))
        .collect::<Result<Vec<_>, _>>()?;
    // The ground truth only feeds the progress line and the report: it is
    // read at every round, without waking one of its own.
    let inputs_ready = [
        waits.attach_notification(&mission_sub)?,
        waits.attach_notification(&link_sub)?,
    ];
    let progress = Progress::new();
    let interrupted = loop {
        let mut next = supervision.next_deadline(&supervisor);
        if let Some(at) = schedule.as_ref().and_then(KillSchedule::next_at) {
            next = next.min(wall_start + Duration::from_millis(at));
        }
        if let (Some(t), false) = (completed_at, reported_completion) {
            next = next.min(t + COMPLETION_GRACE);
        }
        let (mut woken, mut mission_came, mut link_came) = (Woken::default(), false, false);
        if !wait(
            &waits,
            Some(next.saturating_duration_since(Instant::now())),
            |id| {
                woken.note(&woken_by, |g| id.has_event_from(g));
                mission_came |= id.has_event_from(&inputs_ready[0]);
                link_came |= id.has_event_from(&inputs_ready[1]);
            },
        )? {
            break true;
        }
        supervision.step(&mut supervisor, woken)?;
        // What fired is cleared and read; the truth, which wakes nobody,
        // is read at every round.
        truth_sub.clear_wakeups();
        while let Some(s) = truth_sub.receive().context("receiving ground truth")? {
            seen.truth = Some(*s);
        }
        if let Some(w) = power_watch.as_mut() {
            w.take()?;
        }
        if mission_came {
            mission_sub.clear_wakeups();
            while let Some(s) = mission_sub.receive().context("receiving mission status")? {
                seen.mission = Some(*s);
                power_cuts.observe(&s, seen.truth.map_or(0, |t| t.sim_time_ms));
            }
        }
        if link_came {
            link_sub.clear_wakeups();
            while let Some(s) = link_sub.receive().context("receiving link stats")? {
                seen.add_link(*s);
            }
        }
        let sim_ms = seen.truth.map_or(0, |t| t.sim_time_ms);
        if let (Some(t), Some(m)) = (&seen.truth, &seen.mission) {
            day_log.observe(t, &m.day);
        }
        if let (Some(t), false) = (&seen.truth, reported_completion) {
            progress.show(t);
        }
        if let Some(s) = schedule.as_mut() {
            // Kill times are wall-clock: processes die in real time, and the
            // restart intensity is counted in real time too.
            for name in s.due(wall_start.elapsed().as_millis() as u64) {
                if let (true, Some(watch)) = (name == POWER, power_watch.as_mut()) {
                    // The board's power goes, every process of the brain
                    // dies, the board boots again where the mower stands,
                    // and this supervisor forgets what a new one would not
                    // know.
                    let brain: Vec<&str> = services
                        .iter()
                        .copied()
                        .filter(|s| *s != "simulator")
                        .collect();
                    let caught_up = watch.cut(&supervisor, &brain)?;
                    supervision.power_cut();
                    // What the dead planner said last is queued now;
                    // whatever comes after is its successor's.
                    while let Some(m) = mission_sub.receive().context("receiving mission status")? {
                        seen.mission = Some(*m);
                    }
                    power_cuts.cut(sim_ms, seen.mission.as_ref(), seen.truth.as_ref());
                    tracing::warn!(
                        sim_s = sim_ms / 1000,
                        brain_caught_up = caught_up,
                        "injected a power cut"
                    );
                    continue;
                }
                if supervisor.signal(&name, Signal::SIGKILL) {
                    kills_injected += 1;
                    tracing::warn!(service = %name, sim_s = sim_ms / 1000, "injected SIGKILL");
                }
            }
        }
        let completed = seen
            .mission
            .is_some_and(|m| MissionState::from_u8(m.state) == MissionState::Completed);
        if completed && completed_at.is_none() {
            completed_at = Some(Instant::now());
        }
        if completed_at.is_some_and(|t| t.elapsed() >= COMPLETION_GRACE) && !reported_completion {
            reported_completion = true;
            progress.finish();
            eprintln!(
                "tankerino: mission completed after {:.0} simulated seconds",
                sim_ms as f64 / 1000.0
            );
            if args.until_done {
                break false;
            }
            // Report now, while the dashboard stays up; the report is
            // written again, final, when the mission ends.
            let report = build_report(
                &cfg,
                &args,
                true,
                &seen,
                &day_log,
                &supervision_section(
                    &supervisor,
                    &supervision,
                    kills_injected,
                    &power_cuts,
                    seen.truth.as_ref(),
                ),
                wall_start.elapsed(),
            );
            let path = write_report(&report_dir, &data_dir, &report)?;
            println!("{}", summary(&report));
            println!("report: {}", path.display());
            eprintln!("tankerino: the dashboard stays up; Ctrl-C ends the mission");
        }
        if sim_ms >= max_sim_ms && !reported_completion {
            eprintln!(
                "tankerino: time is up after {:.0} simulated minutes",
                max_sim_ms as f64 / 60_000.0
            );
            break false;
        }
    };
    progress.finish();
    if interrupted {
        eprintln!("tankerino: stopping");
    }
    let killed = supervisor.shutdown(STOP_GRACE);
    if !killed.is_empty() {
        tracing::warn!(?killed, "services did not stop in time and were killed");
    }
    let supervisor_section = supervision_section(
        &supervisor,
        &supervision,
        kills_injected,
        &power_cuts,
        seen.truth.as_ref(),
    );
    drop(woken_by);
    drop(inputs_ready);
    drop(supervision);
    drop(link_sub);
    drop(truth_sub);
    drop(mission_sub);
    drop(power_watch);
    drop(node);
    if cfg.instance.is_some() {
        tankerino_supervisor::process::remove_instance_files(&iox);
    }

    let completed = seen
        .mission
        .is_some_and(|m| MissionState::from_u8(m.state) == MissionState::Completed);
    let report = build_report(
        &cfg,
        &args,
        completed,
        &seen,
        &day_log,
        &supervisor_section,
        wall_start.elapsed(),
    );
    let report_path = write_report(&report_dir, &data_dir, &report)?;
    println!("{}", summary(&report));
    println!("report: {}", report_path.display());
    Ok(if completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Restarts per service of the brain (the simulator is the robot's body).
fn restarts_of(supervisor: &Supervisor) -> BTreeMap<String, u64> {
    supervisor
        .restarts()
        .into_iter()
        .filter(|(n, _)| n != "simulator")
        .map(|(n, r)| (n, u64::from(r)))
        .collect()
}

/// Writes `dir/report.json`, and beside it the self-contained
/// `report.html` (readable offline), atomically; returns the JSON's path.
fn write_report(dir: &Path, data_dir: &Path, report: &Report) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(REPORT_FILE);
    tankerino_config::write_atomic(&path, report.to_json().as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    let html = tankerino_report::report_html(report, &ReportData::load(data_dir));
    let html_path = dir.join("report.html");
    tankerino_config::write_atomic(&html_path, html.as_bytes())
        .with_context(|| format!("writing {}", html_path.display()))?;
    Ok(path)
}

/// The report's supervisor section as things stand.
fn supervision_section(
    supervisor: &Supervisor,
    supervision: &Supervision,
    kills_injected: u64,
    power_cuts: &PowerCuts,
    truth: Option<&GroundTruth>,
) -> SupervisorStats {
    let mut recoveries: Vec<u64> = supervisor
        .recoveries()
        .iter()
        .map(|d| d.as_millis() as u64)
        .collect();
    recoveries.sort_unstable();
    let stats = supervision.stats();
    SupervisorStats {
        kills_injected,
        power_cuts: power_cuts.figures(truth),
        restarts: restarts_of(supervisor),
        recovery_ms_p50: percentile(&recoveries, 50),
        recovery_ms_p99: percentile(&recoveries, 99),
        recovery_ms_max: recoveries.last().copied().unwrap_or(0),
        recoveries: recoveries.len() as u64,
        replayed: stats.replayed,
        hung_killed: stats.hung_killed,
        safe_stopped: stats.safe_stopped,
    }
}

fn build_report(
    cfg: &MissionConfig,
    args: &SimArgs,
    completed: bool,
    seen: &Observed,
    day_log: &DayLog,
    supervisor: &SupervisorStats,
    wall: Duration,
) -> Report {
    let truth = seen.truth.unwrap_or_default();
    let (day, days) = match (&cfg.day, &seen.mission) {
        (Some(_), Some(m)) => {
            let (total, days) = day_log.figures(&truth, &m.day);
            (Some(total), days)
        }
        _ => (None, Vec::new()),
    };
    let link = seen.link.unwrap_or_default();
    let read = |name: &str| std::fs::read_to_string(cfg.state_file(name)).unwrap_or_default();
    let h = history::check(
        &read("commands.log"),
        &read("executions.log"),
        CommandState::Done as u8,
        CommandState::Indeterminate as u8,
    );
    let explored_pct =
        tankerino_mapper::persist::load(&cfg.state_file(tankerino_mapper::service::STATE_FILE))
            .map_or(0.0, |l| l.percentages().0);
    let pct = |a: u32, b: u32| {
        if b == 0 {
            0.0
        } else {
            100.0 * f64::from(a) / f64::from(b)
        }
    };
    // A garden's zones are named in its file, their figures in the truth.
    let garden = match cfg.load_garden() {
        Ok(g) => g,
        Err(e) => {
            tracing::warn!("cannot name the zones of the report: {e}");
            None
        }
    };
    let on_garden = |v: f64| garden.is_some().then_some(v);
    let zones = garden.as_ref().map_or_else(Vec::new, |g| {
        let count = (truth.zone_count as usize).min(truth.zones.len());
        g.zones
            .iter()
            .zip(&truth.zones[..count])
            .map(|(z, t)| ZoneSummary {
                name: z.name.clone(),
                coverage_pct: t.coverage_pct(),
                edge_coverage_pct: t.edge_coverage_pct(),
                length_m: (t.length_m * 100.0).round() / 100.0,
            })
            .collect()
    });
    let sim_time_s = truth.sim_time_ms as f64 / 1000.0;
    Report {
        map: cfg.map.clone(),
        planner: cfg.planner.clone(),
        noise: cfg.noise.name().into(),
        seed: args.seed,
        completed,
        sim_time_s: truth.sim_time_ms as f64 / 1000.0,
        wall_time_s: wall.as_secs_f64(),
        coverage: Coverage {
            reachable_cells: u64::from(truth.reachable_cells),
            mowed_cells: u64::from(truth.mowed_cells),
            coverage_pct: pct(truth.mowed_cells, truth.reachable_cells),
            explored_pct,
        },
        path: PathStats {
            length_m: truth.path_length_m,
            turns: u64::from(truth.turns),
        },
        safety: Safety {
            collisions: u64::from(truth.collisions),
            outside_area_cells: u64::from(truth.outside_area_cells),
            no_go_violation_m: on_garden(truth.no_go_violation_m),
            outside_m: on_garden(truth.outside_m),
            blade_on_outside_zone_m: on_garden(truth.blade_on_outside_zone_m),
        },
        localization: Localization {
            rms_error_m: truth.pose_rms_error_m,
            max_error_m: truth.pose_max_error_m,
        },
        link: Link {
            commands: h.requested,
            sent: link.sent,
            received: link.received,
            acks: link.acks,
            naks: link.naks,
            retransmits: link.retransmits,
            duplicates_suppressed: u64::from(truth.duplicates_suppressed),
            lost: h.lost,
            in_flight_at_end: h.in_flight_at_end,
            indeterminate: h.indeterminate,
            executed_twice: h.executed_twice,
            done_not_executed: h.done_not_executed,
            bad_frames: link.bad_frames,
            undelivered: link.undelivered,
            faults_injected: truth.faults_injected,
            keep_alives: link.keep_alives,
            board_resets: u64::from(truth.resets),
            deadman_trips: u64::from(truth.deadman_trips),
            deadman_latency_max_ms: truth.deadman_latency_max_ms,
        },
        supervisor: supervisor.clone(),
        throughput: throughput(sim_time_s, truth.path_length_m, truth.mowed_m2),
        zones,
        day,
        days,
    }
}

/// The mission's pace against the simulated robot's cruise speed (a
/// straight at the firmware's cruise duty), and the area it mowed an hour.
fn throughput(sim_time_s: f64, path_length_m: f64, mowed_m2: f64) -> Throughput {
    let cruise_mps = tankerino_simulator::robot::Chassis::thesis(0.0)
        .cruise_mps(&tankerino_firmware::hal::RobotParams::THESIS);
    let round = |v: f64, f: f64| (v * f).round() / f;
    let time_ratio = if path_length_m > 0.0 {
        sim_time_s / (path_length_m / cruise_mps)
    } else {
        0.0
    };
    let area_m2_per_h = if sim_time_s > 0.0 {
        mowed_m2 / (sim_time_s / 3600.0)
    } else {
        0.0
    };
    Throughput {
        cruise_mps: round(cruise_mps, 1e4),
        time_ratio: round(time_ratio, 1e3),
        area_m2_per_h: round(area_m2_per_h, 10.0),
    }
}

/// The mission's progress line on a terminal (nothing when standard error
/// is not one): the share of the lawn mowed by the ground truth, the
/// simulated time, and the time left at the pace so far.
struct Progress(indicatif::ProgressBar);

impl Progress {
    fn new() -> Self {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(1000),
            indicatif::ProgressDrawTarget::stderr_with_hz(4),
        );
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "mowing [{bar:30}] {msg}, {elapsed} so far, about {eta} left",
            )
            .expect("the template is valid")
            .progress_chars("=> "),
        );
        Self(bar)
    }

    fn show(&self, truth: &GroundTruth) {
        let reachable = f64::from(truth.reachable_cells.max(1));
        let share = f64::from(truth.mowed_cells) / reachable;
        self.0.set_position((share * 1000.0).round() as u64);
        self.0.set_message(format!(
            "{:.1} % mowed, {:.0} simulated minutes",
            share * 100.0,
            truth.sim_time_ms as f64 / 60_000.0
        ));
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_simulated_mission_never_starts_the_camera_service() {
        for mqtt in [false, true] {
            let names = mission_services(mqtt);
            assert!(!names.contains(&tankerino_camera::NODE_NAME), "{names:?}");
            assert_eq!(names.contains(&"mqtt-gateway"), mqtt);
            assert_eq!(names[0], "simulator");
        }
    }

    #[test]
    fn the_written_report_reads_back_with_the_report_crate() {
        let dir = tempfile::tempdir().unwrap();
        let data = tempfile::tempdir().unwrap();
        let report = Report {
            map: BUILTIN_MAP.into(),
            planner: "grid".into(),
            noise: "realistic".into(),
            seed: 11,
            completed: true,
            sim_time_s: 90.5,
            wall_time_s: 4.25,
            coverage: Coverage {
                reachable_cells: 100,
                mowed_cells: 90,
                coverage_pct: 90.0,
                explored_pct: 75.5,
            },
            link: Link {
                commands: 30,
                deadman_trips: 1,
                ..Link::default()
            },
            supervisor: SupervisorStats {
                kills_injected: 1,
                restarts: [("mapper".to_string(), 1)].into_iter().collect(),
                safe_stopped: true,
                ..SupervisorStats::default()
            },
            ..Report::default()
        };
        let path = write_report(dir.path(), data.path(), &report).unwrap();
        assert_eq!(path, dir.path().join(REPORT_FILE));
        assert_eq!(Report::read(&path).unwrap(), report);
        let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
        assert!(
            html.contains("\"seed\":11"),
            "the offline page has the report"
        );
    }
}
