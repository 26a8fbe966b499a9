//! The serial gateway's process shell: the serial port on one side,
//! iceoryx2 on the other, the [`HostLink`] core in between.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use tankerino_config::in_place::InPlace;
use tankerino_config::MissionConfig;
use tankerino_firmware::hal::RobotParams;
use tankerino_firmware::link::{
    encode_frame, Command, DeviceFrame, FrameDecoder, Outcome, MAX_FRAME,
};
use tankerino_ipc_types::channel::{Receiver, Sender};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Guard, Readable, Waits};
use tankerino_ipc_types::{
    CommandKind, CommandRequest, CommandState, CommandStatus, LinkStats, RefusalReason, ReportTime,
    SensorReport,
};

use crate::codes;
use crate::host::{HostConfig, HostEvent, HostLink, Resolution, SentRecord};

/// The record of the commands sent (state directory), see
/// [`HostLink::sent_record`].
pub const SENT_FILE: &str = "serial-gateway-sent.json";
/// The record's fixed length.
const SENT_RECORD_LEN: usize = 128;
/// How often opening a serial device that is not there is tried again.
const OPEN_RETRY: Duration = Duration::from_millis(50);
/// Baud rate of the Arduino's USB serial port.
pub const BAUD: u32 = 115_200;

/// Why a command request has no wire command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadRequest {
    /// The request's kind is no [`CommandKind`].
    UnknownKind(u8),
    /// A blade request's value is neither 1 (on) nor 0 (off).
    BladeValue(u32),
}

impl std::fmt::Display for BadRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownKind(kind) => write!(f, "unknown command kind {kind}"),
            Self::BladeValue(value) => {
                write!(f, "blade value {value} is neither 1 (on) nor 0 (off)")
            }
        }
    }
}

impl std::error::Error for BadRequest {}

/// The wire command for a request, or why there is none.
pub fn wire_command(req: &CommandRequest, params: &RobotParams) -> Result<Command, BadRequest> {
    let kind = CommandKind::from_u8(req.kind).ok_or(BadRequest::UnknownKind(req.kind))?;
    Ok(match kind {
        CommandKind::Forward => Command::Forward {
            ticks: params.distance_ticks(req.value),
        },
        CommandKind::Backward => Command::Backward {
            ticks: params.distance_ticks(req.value),
        },
        CommandKind::TurnLeft => Command::Turn {
            left: true,
            mdeg: req.value,
        },
        CommandKind::TurnRight => Command::Turn {
            left: false,
            mdeg: req.value,
        },
        CommandKind::Stop => Command::Stop,
        CommandKind::Scan => Command::Scan,
        CommandKind::Blade => match req.value {
            0 => Command::Blade { on: false },
            1 => Command::Blade { on: true },
            v => return Err(BadRequest::BladeValue(v)),
        },
    })
}

/// The status of command `id` resolved as `r`, `last_report` the last
/// sensor report published before it.
fn status_of(id: u64, r: Resolution, last_report: ReportTime) -> CommandStatus {
    let (state, reason, ticks_left, ticks_right) = match r {
        Resolution::Accepted => (CommandState::Accepted, 0, 0, 0),
        Resolution::Done {
            outcome,
            ticks_left,
            ticks_right,
        } => (
            CommandState::Done,
            codes::outcome(outcome) as u8,
            ticks_left,
            ticks_right,
        ),
        Resolution::Refused(reason) => (CommandState::Refused, codes::refusal(reason) as u8, 0, 0),
        Resolution::Indeterminate {
            ticks_left,
            ticks_right,
        } => (CommandState::Indeterminate, 0, ticks_left, ticks_right),
        Resolution::Undelivered => (CommandState::Undelivered, 0, 0, 0),
    };
    CommandStatus {
        id,
        state: state as u8,
        reason,
        ticks_left,
        ticks_right,
        report_epoch: last_report.epoch,
        report_time_ms: last_report.device_time_ms,
    }
}

fn open_port(cfg: &MissionConfig) -> anyhow::Result<serialport::TTYPort> {
    serialport::new(cfg.serial_device.to_string_lossy(), BAUD)
        .timeout(Duration::from_millis(1))
        .open_native()
        .with_context(|| format!("opening serial device {}", cfg.serial_device.display()))
}

/// Link counters with news are published at most this often (mission ms).
const STATS_MIN_GAP_MS: u64 = 200;
/// Link counters without news are published again this often (mission
/// ms), for the routine traffic and for subscribers that came late.
const STATS_REPEAT_MS: u64 = 1_000;

/// The link's counters as they would be published at `now`.
fn current_stats(link: &HostLink, now: u64) -> LinkStats {
    link.stats()
        .to_stats(link.is_connected(now), link.epoch().unwrap_or(0))
}

/// Whether `now` tells more than `last` did: anything but the routine
/// traffic (frames sent and received, reports) changed. The heartbeats and
/// reports of a robot at rest are no news; a command, an answer, a NAK, a
/// retransmission, a bad frame, a lost connection or a reset are.
fn has_news(last: &LinkStats, now: &LinkStats) -> bool {
    let without_traffic = |s: &LinkStats| LinkStats {
        sent: 0,
        received: 0,
        reports: 0,
        keep_alives: 0,
        ..*s
    };
    without_traffic(last) != without_traffic(now)
}

/// When the link counters are next due: at once before the first, then
/// [`STATS_MIN_GAP_MS`] after the last when they have news since, else
/// [`STATS_REPEAT_MS`] after it.
fn next_stats_at(sent: Option<(u64, LinkStats)>, now_stats: LinkStats) -> u64 {
    match sent {
        None => 0,
        Some((at, last)) if has_news(&last, &now_stats) => at + STATS_MIN_GAP_MS,
        Some((at, _)) => at + STATS_REPEAT_MS,
    }
}

/// Runs the gateway until SIGTERM or SIGINT.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let iox = cfg.iox_config()?;
    let node = create_node("serial-gateway", &iox)?;
    let ports = Ports::new(&node);
    let requests = ports.command_requests()?.receiver()?;
    let mut out = Outputs::open(&ports)?;
    let Some(port) = wait_for_port(cfg, &mut out.beats)? else {
        return Ok(());
    };
    tracing::info!(device = %cfg.serial_device.display(), "serial port open");
    let mut gateway = Gateway::open(cfg, port, out)?;
    // The loop sleeps until bytes come on the line, a request comes, or
    // the link's next timer (mission time) or the heartbeat (wall time)
    // is due.
    let waits = waitset()?;
    let line = Readable::of(&gateway.port)?;
    let wakeups = Wakeups::attach(&waits, &line, &requests)?;
    loop {
        let Some(due) = wakeups.wait(gateway.timeout())? else {
            break;
        };
        let now = gateway.clock();
        gateway.take_requests(&requests, now)?;
        if due.bytes {
            gateway.take_bytes(now)?;
        }
        gateway.link.poll(now);
        gateway.transmit()?;
        gateway.publish_events()?;
        gateway.publish_stats(now)?;
        if due.beat {
            gateway.out.beats.beat()?;
        }
    }
    Ok(())
}

/// What the gateway's loop sleeps on: the serial line, the command
/// requests and the heartbeat's interval, attached to one WaitSet.
struct Wakeups<'w, 'a> {
    waits: &'w Waits,
    line: Guard<'w, 'a>,
    _requests: Guard<'w, 'a>,
    beat: Guard<'w, 'static>,
}

/// What fired in one wake-up of the gateway's loop.
struct Due {
    /// The heartbeat's interval.
    beat: bool,
    /// Bytes came on the line.
    bytes: bool,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    /// Attaches the line, the requests and the heartbeat to `waits`.
    fn attach(
        waits: &'w Waits,
        line: &'a Readable,
        requests: &'a Receiver<CommandRequest>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            waits,
            line: waits.attach_notification(line)?,
            _requests: waits.attach_notification(requests)?,
            beat: waits.attach_interval(HEARTBEAT_PERIOD)?,
        })
    }

    /// Sleeps until something fires, at most `timeout`, and says what
    /// fired; `None` when SIGTERM or SIGINT came.
    fn wait(&self, timeout: Duration) -> anyhow::Result<Option<Due>> {
        let (mut beat, mut bytes) = (false, false);
        if !wait(self.waits, Some(timeout), |id| {
            beat |= id.has_event_from(&self.beat);
            bytes |= id.has_event_from(&self.line);
        })? {
            return Ok(None);
        }
        Ok(Some(Due { beat, bytes }))
    }
}

/// What the gateway publishes: the commands' status, the sensor reports,
/// the link counters, and its heartbeats.
struct Outputs {
    status: Sender<CommandStatus>,
    reports: Sender<SensorReport>,
    stats: Sender<LinkStats>,
    beats: Heartbeats,
}

impl Outputs {
    /// Opens the gateway's publishers.
    fn open(ports: &Ports) -> anyhow::Result<Self> {
        Ok(Self {
            status: ports.command_status()?.sender()?,
            reports: ports.sensor_reports()?.sender()?,
            stats: ports.link_stats()?.sender()?,
            beats: Heartbeats::open(ports, "serial-gateway")?,
        })
    }
}

/// The gateway's state between wake-ups: the serial port, the link core
/// and what it knows of its publications.
struct Gateway {
    port: serialport::TTYPort,
    out: Outputs,
    params: RobotParams,
    link: HostLink,
    sent_path: PathBuf,
    /// The record of the commands sent, see [`HostLink::sent_record`].
    sent_file: InPlace,
    /// What the record holds.
    sent_saved: Option<SentRecord>,
    decoder: FrameDecoder,
    /// Mission time runs this many times the wall clock.
    speed: f64,
    /// Where mission time starts, wall clock.
    start: Instant,
    rx: [u8; 1024],
    tx: [u8; MAX_FRAME],
    /// The link counters as last published, and when (mission time).
    stats_sent: Option<(u64, LinkStats)>,
    /// The last sensor report published, stamped on the commands'
    /// statuses (zero before any).
    last_report: ReportTime,
    /// When they are next due, as the end of the last round found them.
    stats_due: u64,
}

impl Gateway {
    /// The link on the open `port`, told what an earlier gateway sent, and
    /// its record opened.
    fn open(cfg: &MissionConfig, port: serialport::TTYPort, out: Outputs) -> anyhow::Result<Self> {
        let params = RobotParams::THESIS;
        let mut link = HostLink::new(HostConfig {
            measured: !cfg.fixed_link_timing,
            ..HostConfig::default()
        });
        // What an earlier gateway sent, and where: it is never sent to a board
        // that has reset since (see `HostLink::remember`).
        let sent_path = cfg.state_file(SENT_FILE);
        if let Some(before) = InPlace::read::<SentRecord>(&sent_path) {
            tracing::info!(
                epoch = before.epoch,
                last_id = before.last_id,
                "commands sent before the restart"
            );
            link.remember(before);
        }
        let sent_file = InPlace::open(&sent_path, SENT_RECORD_LEN)
            .with_context(|| format!("opening {}", sent_path.display()))?;
        let sent_saved = link.sent_record();
        Ok(Self {
            port,
            out,
            params,
            link,
            sent_path,
            sent_file,
            sent_saved,
            decoder: FrameDecoder::new(),
            speed: cfg.speed.max(0.01),
            start: Instant::now(),
            rx: [0u8; 1024],
            tx: [0u8; MAX_FRAME],
            stats_sent: None,
            stats_due: 0,
            last_report: ReportTime::default(),
        })
    }

    /// Mission time now, milliseconds.
    fn clock(&self) -> u64 {
        (self.start.elapsed().as_secs_f64() * 1000.0 * self.speed) as u64
    }

    /// How long the loop may sleep: until the link's next timer or the
    /// link counters are due, in wall time.
    fn timeout(&self) -> Duration {
        let now = self.clock();
        let next = self.link.poll_timeout().min(self.stats_due);
        Duration::from_secs_f64(next.saturating_sub(now) as f64 / 1000.0 / self.speed)
    }

    /// Submits the waiting requests to the link at `now`; a request the
    /// gateway cannot read (see [`BadRequest`]) is refused at once.
    fn take_requests(
        &mut self,
        requests: &Receiver<CommandRequest>,
        now: u64,
    ) -> anyhow::Result<()> {
        requests.clear_wakeups();
        // Requests from the planner (and replays).
        while let Some(req) = requests.receive().context("receiving command requests")? {
            let _command = tracing::info_span!("command", id = req.id).entered();
            match wire_command(&req, &self.params) {
                Ok(cmd) => {
                    tracing::debug!(?cmd, "submitted to the link");
                    self.link.submit(req.id, cmd, now);
                }
                Err(bad) => {
                    tracing::warn!(
                        id = req.id,
                        kind = req.kind,
                        value = req.value,
                        "refusing a request: {bad}"
                    );
                    self.out.status.send_copy(CommandStatus {
                        id: req.id,
                        state: CommandState::Refused as u8,
                        reason: RefusalReason::UnknownCommand as u8,
                        ..Default::default()
                    })?;
                }
            }
        }
        Ok(())
    }

    /// Takes the bytes waiting on the line into the link.
    fn take_bytes(&mut self, now: u64) -> anyhow::Result<()> {
        read_line(
            &mut self.port,
            &mut self.rx,
            &mut self.decoder,
            &mut self.link,
            now,
        )
    }

    /// Puts the link's frames on the line, once the record of what goes
    /// out is written.
    fn transmit(&mut self) -> anyhow::Result<()> {
        // What goes out is on record before it is on the line.
        if self.link.sent_record() != self.sent_saved {
            self.sent_saved = self.link.sent_record();
            self.sent_file
                .write(&self.sent_saved)
                .with_context(|| format!("writing {}", self.sent_path.display()))?;
        }
        while let Some(f) = self.link.poll_transmit() {
            if let Some(n) = encode_frame(&f, &mut self.tx) {
                self.port
                    .write_all(&self.tx[..n])
                    .context("writing the serial port")?;
            }
        }
        Ok(())
    }

    /// Publishes what the link has to tell: the commands' outcomes, the
    /// sensor reports, and logs a board that connected or reset.
    fn publish_events(&mut self) -> anyhow::Result<()> {
        while let Some(ev) = self.link.poll_event() {
            match ev {
                HostEvent::Command { id, resolution } => {
                    // The span names the command as the planner's does, so
                    // one command can be followed through the logs.
                    let _command = tracing::info_span!("command", id).entered();
                    if let Resolution::Done { outcome, .. } = resolution {
                        if outcome != Outcome::Completed {
                            tracing::debug!(?outcome, "command ended early");
                        }
                    } else if resolution != Resolution::Accepted {
                        tracing::warn!(?resolution, "command not done");
                    }
                    self.out
                        .status
                        .send_copy(status_of(id, resolution, self.last_report))?;
                }
                HostEvent::Report { epoch, report } => {
                    let published = SensorReport {
                        epoch,
                        seq: report.seq,
                        device_time_ms: report.time_ms,
                        ticks_left: report.ticks_left,
                        ticks_right: report.ticks_right,
                        ultrasonic_mm: report.ultrasonic_mm,
                        lidar_mm: report.lidar_mm,
                        lidar_angle_mdeg: report.lidar_angle_mdeg,
                        heading_mdeg: report.heading_mdeg,
                        active_command: report.active_id,
                        flags: codes::report_flags(report.flags),
                        battery_mv: report.battery_mv,
                        charge_ma: report.charge_ma,
                        pitch_mdeg: report.pitch_mdeg,
                        roll_mdeg: report.roll_mdeg,
                    };
                    self.last_report = ReportTime::of_report(&published);
                    self.out.reports.send_copy(published)?;
                }
                HostEvent::Epoch { old, new } => {
                    if old.is_some() {
                        tracing::warn!(?old, new, "the board reset");
                    } else {
                        tracing::info!(epoch = new, "board connected");
                    }
                }
            }
        }
        Ok(())
    }

    /// Publishes the link counters when they are due at `now` (see
    /// [`next_stats_at`]), and notes when they are next due.
    fn publish_stats(&mut self, now: u64) -> anyhow::Result<()> {
        let stats = current_stats(&self.link, now);
        if now >= next_stats_at(self.stats_sent, stats) {
            self.stats_sent = Some((now, stats));
            self.out.stats.send_copy(stats)?;
        }
        self.stats_due = next_stats_at(self.stats_sent, stats);
        Ok(())
    }
}

/// Takes the bytes waiting on the line into the link, frame by frame.
fn read_line(
    port: &mut serialport::TTYPort,
    buf: &mut [u8],
    decoder: &mut FrameDecoder,
    link: &mut HostLink,
    now: u64,
) -> anyhow::Result<()> {
    loop {
        match port.read(buf) {
            Ok(0) => return Ok(()),
            Ok(n) => {
                for &b in &buf[..n] {
                    match decoder.push::<DeviceFrame>(b) {
                        None => {}
                        Some(Ok(f)) => link.handle_frame(f, now),
                        Some(Err(_)) => link.handle_garbled(),
                    }
                }
                if n < buf.len() {
                    return Ok(());
                }
            }
            Err(e)
                if e.kind() == std::io::ErrorKind::TimedOut
                    || e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::Interrupted =>
            {
                return Ok(())
            }
            Err(e) => return Err(e).context("reading the serial port"),
        }
    }
}

/// Opens the serial device, which may not be there yet (the simulator
/// creates it; a real board may still be enumerating): tries again every
/// [`OPEN_RETRY`], beating meanwhile (the supervisor's deadline is for
/// hangs). `None` when SIGTERM or SIGINT came first.
fn wait_for_port(
    cfg: &MissionConfig,
    beats: &mut Heartbeats,
) -> anyhow::Result<Option<serialport::TTYPort>> {
    let waits = waitset()?;
    let _retry = waits.attach_interval(OPEN_RETRY)?;
    loop {
        beats.beat()?;
        match open_port(cfg) {
            Ok(p) => return Ok(Some(p)),
            Err(e) => tracing::debug!("{e:#}; retrying"),
        }
        if !wait(&waits, None, |_| {})? {
            return Ok(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_map_to_wire_commands_and_a_bad_blade_value_is_refused() {
        let p = RobotParams::THESIS;
        let req = |kind: CommandKind, value| CommandRequest {
            id: 1,
            kind: kind as u8,
            value,
        };
        assert_eq!(
            wire_command(&req(CommandKind::Blade, 1), &p),
            Ok(Command::Blade { on: true })
        );
        assert_eq!(
            wire_command(&req(CommandKind::Blade, 0), &p),
            Ok(Command::Blade { on: false })
        );
        for v in [2, u32::MAX] {
            assert_eq!(
                wire_command(&req(CommandKind::Blade, v), &p),
                Err(BadRequest::BladeValue(v))
            );
        }
        let seven = CommandRequest {
            id: 1,
            kind: 7,
            value: 1,
        };
        assert_eq!(wire_command(&seven, &p), Ok(Command::Blade { on: true }));
        let unknown = CommandRequest {
            id: 1,
            kind: 99,
            value: 0,
        };
        assert_eq!(wire_command(&unknown, &p), Err(BadRequest::UnknownKind(99)));
        assert_eq!(
            wire_command(&req(CommandKind::Forward, 100), &p),
            Ok(Command::Forward {
                ticks: p.distance_ticks(100)
            })
        );
        assert_eq!(
            wire_command(&req(CommandKind::Stop, 0), &p),
            Ok(Command::Stop)
        );
    }

    #[test]
    fn link_counters_go_out_when_they_have_news_and_now_and_then_when_not() {
        let a = LinkStats::default();
        let b = LinkStats { acks: 1, ..a };
        assert_eq!(next_stats_at(None, a), 0, "the first at once");
        assert_eq!(next_stats_at(Some((5_000, a)), b), 5_000 + STATS_MIN_GAP_MS);
        assert_eq!(next_stats_at(Some((5_000, a)), a), 5_000 + STATS_REPEAT_MS);
        // Heartbeats out and reports in are routine: they ride along with
        // the next publication, they do not bring it forward.
        let routine = LinkStats {
            sent: 9,
            received: 4,
            reports: 4,
            ..a
        };
        assert_eq!(
            next_stats_at(Some((5_000, a)), routine),
            5_000 + STATS_REPEAT_MS
        );
        for news in [
            LinkStats { naks: 1, ..a },
            LinkStats {
                connected: true,
                ..a
            },
            LinkStats { epoch: 3, ..a },
            LinkStats { commands: 1, ..a },
        ] {
            assert_eq!(
                next_stats_at(Some((5_000, a)), news),
                5_000 + STATS_MIN_GAP_MS,
                "{news:?}"
            );
        }
    }
}
