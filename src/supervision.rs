//! The supervisor's iceoryx2 side: heartbeats in (deadlines and recovery
//! times), the command ledger (replay after a gateway restart), the safe
//! stop when a service fails for good, and the service table out.

use std::time::{Duration, Instant};

use std::os::unix::net::UnixStream;

use anyhow::Context;
use tankerino_ipc_types::channel::{Receiver, Sender};
use tankerino_ipc_types::open::Ports;
use tankerino_ipc_types::wake::Readable;
use tankerino_ipc_types::{
    CommandKind, CommandRequest, CommandStatus, Heartbeat, OperatorAction, OperatorCommand,
    ServiceTable, SERVICE_NAMES,
};
use tankerino_supervisor::ledger::Ledger;
use tankerino_supervisor::{Supervisor, SupervisorEvent};

/// The service table is published when a service started, died or came
/// back, and otherwise this often (its uptimes).
const TABLE_EVERY: Duration = Duration::from_secs(1);
/// IDs of the supervisor's own stop commands: above every planner ID's
/// range, unique by the wall clock (a stop is never stale, so its ID need
/// not be the newest).
const STOP_ID_BASE: u64 = 1 << 62;

/// Which of [`Supervision::wake_sources`] fired in one wait, by their
/// position in that list. A round clears and reads only what fired (the
/// heartbeats are read in any case, before deadlines are judged): each
/// listener cleared for nothing is a system call.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Woken(u8);

impl Woken {
    /// Notes that source `i` fired.
    pub fn fired(&mut self, i: usize) {
        self.0 |= 1 << i;
    }

    /// Notes the sources among `guards` (attached in the order of
    /// [`Supervision::wake_sources`]) for which `fired` holds.
    pub fn note<G>(&mut self, guards: &[G], fired: impl Fn(&G) -> bool) {
        for (i, g) in guards.iter().enumerate() {
            if fired(g) {
                self.fired(i);
            }
        }
    }

    fn has(self, i: usize) -> bool {
        self.0 & (1 << i) != 0
    }
}

/// Positions in [`Supervision::wake_sources`].
const HEARTBEATS: usize = 0;
const REQUESTS: usize = 1;
const STATUS: usize = 2;
const OPERATOR: usize = 3;
const CHILD_EXITS: usize = 4;

/// Counters of supervision for the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SupervisionStats {
    /// Commands sent again after a gateway restart.
    pub replayed: u64,
    /// Services killed for missing their heartbeat deadline.
    pub hung_killed: u64,
    /// Whether the robot was stopped safely.
    pub safe_stopped: bool,
}

/// The supervisor's ports and the state behind them.
pub struct Supervision {
    heartbeats: Receiver<Heartbeat>,
    requests_sub: Receiver<CommandRequest>,
    status_sub: Receiver<CommandStatus>,
    operator_sub: Receiver<OperatorCommand>,
    requests_pub: Sender<CommandRequest>,
    operator_pub: Sender<OperatorCommand>,
    table_pub: Sender<ServiceTable>,
    /// Readable when a child exited (SIGCHLD, through signal-hook's pipe).
    child_exits: UnixStream,
    child_exits_fd: Readable,
    ledger: Ledger,
    start: Instant,
    last_table: Option<Instant>,
    /// The safe stop as the last table said it.
    table_safe_stopped: bool,
    gateway_restarted: bool,
    stats: SupervisionStats,
}

impl Supervision {
    /// Opens the ports through `ports`.
    pub fn new(ports: &Ports) -> anyhow::Result<Self> {
        let (exits_tx, child_exits) = UnixStream::pair().context("creating the SIGCHLD pipe")?;
        child_exits
            .set_nonblocking(true)
            .context("creating the SIGCHLD pipe")?;
        signal_hook::low_level::pipe::register(signal_hook::consts::SIGCHLD, exits_tx)
            .context("watching for SIGCHLD")?;
        let child_exits_fd = Readable::of(&child_exits)?;
        Ok(Self {
            heartbeats: ports.heartbeats()?.receiver()?,
            requests_sub: ports.command_requests()?.receiver()?,
            status_sub: ports.command_status()?.receiver()?,
            operator_sub: ports.operator_commands()?.receiver()?,
            requests_pub: ports.command_requests()?.sender()?,
            operator_pub: ports.operator_commands()?.sender()?,
            table_pub: ports.service_table()?.sender()?,
            child_exits,
            child_exits_fd,
            ledger: Ledger::new(),
            start: Instant::now(),
            last_table: None,
            table_safe_stopped: false,
            gateway_restarted: false,
            stats: SupervisionStats::default(),
        })
    }

    /// The power was cut: the supervisor that comes up with it knows no
    /// command of the one before (nothing to replay) and no gateway to
    /// replay to.
    pub fn power_cut(&mut self) {
        self.ledger = Ledger::new();
        self.gateway_restarted = false;
    }

    /// Counters so far.
    pub fn stats(&self) -> SupervisionStats {
        self.stats.clone()
    }

    fn now_ms(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    /// What wakes supervision, to attach to the loop's WaitSet:
    /// heartbeats, command requests and outcomes (the ledger), operator
    /// commands, and a child's exit. They borrow nothing: `self` must
    /// outlive their attachments.
    pub fn wake_sources(&self) -> Vec<Readable> {
        // In the order of HEARTBEATS, REQUESTS, STATUS, OPERATOR, CHILD_EXITS.
        vec![
            Readable::behind(&self.heartbeats),
            Readable::behind(&self.requests_sub),
            Readable::behind(&self.status_sub),
            Readable::behind(&self.operator_sub),
            Readable::behind(&self.child_exits_fd),
        ]
    }

    /// When [`Supervision::step`] is next due by itself: the supervisor's
    /// next deadline or the next service table, whichever comes first.
    pub fn next_deadline(&self, supervisor: &Supervisor) -> Instant {
        let table = self
            .last_table
            .map_or_else(Instant::now, |t| t + TABLE_EVERY);
        supervisor.next_deadline().map_or(table, |d| d.min(table))
    }

    /// One round: the supervisor's events, heartbeats, the ledger, the
    /// safe stop, the table. `woken` says which sources fired; what came
    /// on the others since wakes the next round.
    pub fn step(&mut self, supervisor: &mut Supervisor, woken: Woken) -> anyhow::Result<()> {
        let now = self.now_ms();
        let at = Instant::now();
        self.clear_wakeups(woken);
        // Beats that came count before deadlines are judged: a supervisor
        // woken late must not kill a child whose beat is waiting for it.
        let mut events = Vec::new();
        while let Some(b) = self.heartbeats.receive().context("receiving heartbeats")? {
            if let Some(name) = SERVICE_NAMES.get(b.service as usize) {
                events.extend(supervisor.heartbeat(name, b.pid, at));
            }
        }
        events.extend(supervisor.poll(at));
        while woken.has(REQUESTS) {
            let Some(r) = self
                .requests_sub
                .receive()
                .context("receiving command requests")?
            else {
                break;
            };
            self.ledger.requested(*r, now);
        }
        while woken.has(STATUS) {
            let Some(s) = self
                .status_sub
                .receive()
                .context("receiving command status")?
            else {
                break;
            };
            self.ledger.status(&s);
        }
        while woken.has(OPERATOR) {
            let Some(op) = self
                .operator_sub
                .receive()
                .context("receiving operator commands")?
            else {
                break;
            };
            // The operator switching the autopilot on again ends a safe
            // stop once nothing is failing any more.
            if OperatorAction::from_u8(op.action) == Some(OperatorAction::AutopilotOn)
                && self.stats.safe_stopped
                && !supervisor.any_failing()
            {
                tracing::info!("safe stop cleared by the operator");
                self.stats.safe_stopped = false;
            }
        }
        let changed = !events.is_empty();
        for ev in events {
            match ev {
                SupervisorEvent::Started { name, pid, restart } => {
                    tracing::info!(service = %name, pid, restart, "started");
                    if restart && name == "serial-gateway" {
                        self.gateway_restarted = true;
                    }
                }
                SupervisorEvent::Exited { name, how } => tracing::warn!(service = %name, "{how}"),
                SupervisorEvent::Hung { name } => {
                    self.stats.hung_killed += 1;
                    tracing::error!(service = %name, "missed its heartbeat deadline; killed");
                }
                SupervisorEvent::Failing { name } => {
                    tracing::error!(service = %name, "restarting too often: stopping the robot safely");
                }
                SupervisorEvent::Recovered { name, after } => {
                    tracing::info!(service = %name, after_ms = after.as_millis() as u64, "back");
                    if name == "serial-gateway" && std::mem::take(&mut self.gateway_restarted) {
                        for r in self.ledger.replay(now) {
                            tracing::info!(
                                id = r.id,
                                "replaying a command the dead gateway had not acknowledged"
                            );
                            self.requests_pub
                                .send_copy(r)
                                .context("replaying a command")?;
                        }
                    }
                }
                SupervisorEvent::SpawnFailed { name, error } => {
                    tracing::error!(service = %name, "cannot start: {error}");
                }
            }
        }
        self.stats.replayed = self.ledger.replayed();
        if supervisor.any_failing() && !self.stats.safe_stopped {
            self.safe_stop()?;
        }
        if changed
            || self.stats.safe_stopped != self.table_safe_stopped
            || self.last_table.is_none_or(|t| t.elapsed() >= TABLE_EVERY)
        {
            self.table_safe_stopped = self.stats.safe_stopped;
            self.last_table = Some(Instant::now());
            self.table_pub
                .send_copy(supervisor.table(self.stats.safe_stopped))
                .context("publishing the service table")?;
        }
        Ok(())
    }

    fn clear_wakeups(&self, woken: Woken) {
        if woken.has(HEARTBEATS) {
            self.heartbeats.clear_wakeups();
        }
        if woken.has(REQUESTS) {
            self.requests_sub.clear_wakeups();
        }
        if woken.has(STATUS) {
            self.status_sub.clear_wakeups();
        }
        if woken.has(OPERATOR) {
            self.operator_sub.clear_wakeups();
        }
        if woken.has(CHILD_EXITS) {
            let mut buf = [0u8; 64];
            while matches!(std::io::Read::read(&mut &self.child_exits, &mut buf), Ok(n) if n > 0) {}
        }
    }

    /// Stops the robot and switches the autopilot off; the table tells the
    /// browser.
    fn safe_stop(&mut self) -> anyhow::Result<()> {
        self.stats.safe_stopped = true;
        let unix_ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        let stop = CommandRequest {
            id: STOP_ID_BASE | (unix_ms << 8),
            kind: CommandKind::Stop as u8,
            value: 0,
        };
        self.requests_pub
            .send_copy(stop)
            .context("sending the safe stop")?;
        self.operator_pub
            .send_copy(OperatorCommand {
                action: OperatorAction::AutopilotOff as u8,
                seq: unix_ms,
            })
            .context("switching the autopilot off")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn woken_names_the_sources_that_fired_by_position() {
        let mut woken = Woken::default();
        woken.note(&["heartbeats", "requests", "status"], |g| *g == "status");
        woken.fired(CHILD_EXITS);
        assert!(woken.has(STATUS) && woken.has(CHILD_EXITS));
        assert!(!woken.has(HEARTBEATS) && !woken.has(REQUESTS) && !woken.has(OPERATOR));
    }
}
