//! The serial gateway's process shell: the serial port on one side,
//! iceoryx2 on the other, the [`HostLink`] core in between.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use anyhow::Context;
use tankerino_config::in_place::InPlace;
use tankerino_config::MissionConfig;
use tankerino_firmware::hal::RobotParams;
use tankerino_firmware::link::{
    encode_frame, Command, DeviceFrame, FrameDecoder, Outcome, MAX_FRAME,
};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, Readable};
use tankerino_ipc_types::{
    CommandKind, CommandRequest, CommandState, CommandStatus, LinkStats, RefusalReason,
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

/// The wire command for a request, or `None` for an unknown kind.
pub fn wire_command(req: &CommandRequest, params: &RobotParams) -> Option<Command> {
    Some(match CommandKind::from_u8(req.kind)? {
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
    })
}

fn status_of(id: u64, r: Resolution) -> CommandStatus {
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
    let status_pub = ports.command_status()?.sender()?;
    let report_pub = ports.sensor_reports()?.sender()?;
    let stats_pub = ports.link_stats()?.sender()?;
    let mut beats = Heartbeats::open(&ports, "serial-gateway")?;
    let Some(mut port) = wait_for_port(cfg, &mut beats)? else {
        return Ok(());
    };
    tracing::info!(device = %cfg.serial_device.display(), "serial port open");

    let params = RobotParams::THESIS;
    let mut link = HostLink::new(HostConfig::default());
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
    let mut sent_saved = link.sent_record();
    let mut decoder = FrameDecoder::new();
    let speed = cfg.speed.max(0.01);
    let start = Instant::now();
    let clock = || (start.elapsed().as_secs_f64() * 1000.0 * speed) as u64;
    let mut rx = [0u8; 1024];
    let mut tx = [0u8; MAX_FRAME];
    // The link counters as last published, and when (mission time).
    let mut stats_sent: Option<(u64, LinkStats)> = None;
    // When they are next due, as the end of the last round found them.
    let mut stats_due = 0u64;
    // The loop sleeps until bytes come on the line, a request comes, or
    // the link's next timer (mission time) or the heartbeat (wall time)
    // is due.
    let waits = waitset()?;
    let line = Readable::of(&port)?;
    let line_ready = waits.attach_notification(&line)?;
    let _requests_ready = waits.attach_notification(&requests)?;
    let beat_tick = waits.attach_interval(HEARTBEAT_PERIOD)?;
    loop {
        let now = clock();
        let next = link.poll_timeout().min(stats_due);
        let timeout = Duration::from_secs_f64(next.saturating_sub(now) as f64 / 1000.0 / speed);
        let (mut beat, mut bytes) = (false, false);
        if !wait(&waits, Some(timeout), |id| {
            beat |= id.has_event_from(&beat_tick);
            bytes |= id.has_event_from(&line_ready);
        })? {
            break;
        }
        let now = clock();
        requests.clear_wakeups();
        // Requests from the planner (and replays).
        while let Some(req) = requests.receive().context("receiving command requests")? {
            let _command = tracing::info_span!("command", id = req.id).entered();
            match wire_command(&req, &params) {
                Some(cmd) => {
                    tracing::debug!(?cmd, "submitted to the link");
                    link.submit(req.id, cmd, now);
                }
                None => {
                    tracing::warn!(
                        id = req.id,
                        kind = req.kind,
                        "refusing a request of unknown kind"
                    );
                    status_pub.send_copy(CommandStatus {
                        id: req.id,
                        state: CommandState::Refused as u8,
                        reason: RefusalReason::UnknownCommand as u8,
                        ..Default::default()
                    })?;
                }
            }
        }
        if bytes {
            read_line(&mut port, &mut rx, &mut decoder, &mut link, now)?;
        }
        link.poll(now);
        // What goes out is on record before it is on the line.
        if link.sent_record() != sent_saved {
            sent_saved = link.sent_record();
            sent_file
                .write(&sent_saved)
                .with_context(|| format!("writing {}", sent_path.display()))?;
        }
        while let Some(f) = link.poll_transmit() {
            if let Some(n) = encode_frame(&f, &mut tx) {
                port.write_all(&tx[..n])
                    .context("writing the serial port")?;
            }
        }
        while let Some(ev) = link.poll_event() {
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
                    status_pub.send_copy(status_of(id, resolution))?;
                }
                HostEvent::Report { epoch, report } => {
                    report_pub.send_copy(SensorReport {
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
                        flags: report.flags,
                    })?;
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
        let stats = current_stats(&link, now);
        if now >= next_stats_at(stats_sent, stats) {
            stats_sent = Some((now, stats));
            stats_pub.send_copy(stats)?;
        }
        stats_due = next_stats_at(stats_sent, stats);
        if beat {
            beats.beat()?;
        }
    }
    Ok(())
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
