//! The supervisor's side of `--kill power@TIME`: the board's power goes
//! first (the simulator stopped, so the wheels stand where the power left
//! them), the brain takes in the reports still on their way (see
//! [`crate::power_cut`] for why), every process of the brain is killed at
//! once, and the board boots again (SIGUSR1, then SIGCONT).

use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::Signal;
use tankerino_ipc_types::channel::Receiver;
use tankerino_ipc_types::open::Ports;
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_ipc_types::{Pose, ReportTime, SensorReport};
use tankerino_supervisor::Supervisor;

use crate::power_cut::Catchup;

/// How long the brain's intake stays quiet before it counts as done.
const QUIET: Duration = Duration::from_millis(50);
/// The longest the brain is given to take in the reports: short of the
/// simulator's heartbeat deadline, which it does not beat while stopped.
const AT_MOST: Duration = Duration::from_secs(1);

/// What the supervisor watches of the brain's intake: the reports the
/// serial gateway publishes and the poses the localizer makes of them.
pub struct PowerWatch {
    reports: Receiver<SensorReport>,
    poses: Receiver<Pose>,
    catchup: Catchup,
}

impl PowerWatch {
    /// Subscribes to the reports and the poses.
    pub fn open(ports: &Ports) -> anyhow::Result<Self> {
        Ok(Self {
            reports: ports.sensor_reports()?.receiver()?,
            poses: ports.pose()?.receiver()?,
            catchup: Catchup::default(),
        })
    }

    /// Takes what came since the last look.
    pub fn take(&mut self) -> anyhow::Result<()> {
        take(&self.reports, &self.poses, &mut self.catchup).map(|_| ())
    }

    /// Cuts the power: the simulator stopped, the brain given (at most
    /// [`AT_MOST`]) until a pose of the board's last report came and its
    /// intake went quiet, every service of `brain` killed, the board booted
    /// again. Whether the brain caught up in time.
    pub fn cut(&mut self, supervisor: &Supervisor, brain: &[&str]) -> anyhow::Result<bool> {
        supervisor.signal("simulator", Signal::SIGSTOP);
        let caught_up = self.settle()?;
        if !caught_up {
            tracing::warn!(
                "the brain had not taken in the board's last reports when the power went"
            );
        }
        for service in brain {
            supervisor.signal(service, Signal::SIGKILL);
        }
        supervisor.signal("simulator", Signal::SIGUSR1);
        supervisor.signal("simulator", Signal::SIGCONT);
        Ok(caught_up)
    }

    /// Waits for the reports and poses still on their way.
    fn settle(&mut self) -> anyhow::Result<bool> {
        let Self {
            reports,
            poses,
            catchup,
        } = self;
        let waits = waitset()?;
        let _reports = waits.attach_notification(reports)?;
        let _poses = waits.attach_notification(poses)?;
        let until = Instant::now() + AT_MOST;
        take(reports, poses, catchup)?;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(false);
            }
            // Quiet for a whole QUIET, and the last pose of the last report.
            if !wait(&waits, Some(left.min(QUIET)), |_| {})? {
                return Ok(false);
            }
            if !take(reports, poses, catchup)? && catchup.caught_up() {
                return Ok(true);
            }
        }
    }
}

/// Takes the reports and poses waiting into `catchup`; whether any came.
fn take(
    reports: &Receiver<SensorReport>,
    poses: &Receiver<Pose>,
    catchup: &mut Catchup,
) -> anyhow::Result<bool> {
    let mut came = false;
    reports.clear_wakeups();
    while let Some(r) = reports.receive().context("receiving sensor reports")? {
        catchup.report(ReportTime::of_report(&r));
        came = true;
    }
    poses.clear_wakeups();
    while let Some(p) = poses.receive().context("receiving poses")? {
        catchup.pose(ReportTime::of_pose(&p));
        came = true;
    }
    Ok(came)
}
