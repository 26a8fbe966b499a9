//! The iceoryx2 side of the gateway, and its bridge to tokio.
//!
//! One dedicated thread owns the gateway's iceoryx2 node and every port
//! (they are not `Send`), sleeps in its WaitSet until a sample comes, the
//! web side hands it an operator command (a [`Waker`] beside the channel),
//! or its heartbeat is due; publishes the heartbeat and the operator
//! commands, and hands the web side a [`Snapshot`] of the [`mirror`]ed
//! state through a `watch` channel, at most every [`SNAPSHOT_EVERY`].
//!
//! The WaitSet notices SIGINT and SIGTERM (iceoryx2's signal handling);
//! the thread then ends and the web side sees [`Bridge::ended`].

pub mod mirror;

use std::fmt::Debug;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::config::Config;
use iceoryx2::port::ReceiveError;
use iceoryx2::prelude::*;
use tankerino_ipc_types::channel::{Receiver, Sender, SliceReceiver};
use tankerino_ipc_types::open::{create_node, IpcError, IpcNode, Ports};
use tankerino_ipc_types::wake::{wait, waitset, wake_pair, Readable, WakeUp, Waker};
use tankerino_ipc_types::{
    names, CommandRequest, GroundTruth, Heartbeat, LinkStats, MissionStatus, OperatorAction,
    OperatorCommand, PathHeader, PathPoint, Pose, SensorReport, ServiceTable, TileHeader,
    SERVICE_NAMES,
};
use tokio::sync::{mpsc, oneshot, watch};

use crate::record::CommandCounts;
use mirror::{Mirror, SentCommand, Snapshot};

/// The node's name, which is also this service's name in [`SERVICE_NAMES`].
pub const NODE_NAME: &str = "web-gateway";
/// Snapshots for the web side are made at most this often.
pub const SNAPSHOT_EVERY: Duration = Duration::from_millis(20);
pub use tankerino_ipc_types::open::HEARTBEAT_PERIOD;
/// Operator commands waiting for the thread at most.
const COMMAND_QUEUE: usize = 64;
/// Samples taken from one subscriber per wake-up at most.
const MAX_DRAIN: usize = 1024;
/// The topics the bridge subscribes to (see `Endpoints::wake_sources`).
const TOPICS: usize = 9;

/// Why the IPC side could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The node or a service could not be opened.
    #[error(transparent)]
    Open(#[from] IpcError),
    /// The thread could not be spawned, or its wake-up not created.
    #[error("cannot start the IPC thread: {0}")]
    Thread(io::Error),
    /// The thread ended before it reported that it was ready.
    #[error("the IPC thread ended during its start")]
    Vanished,
}

/// Why an operator command was not published.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PublishError {
    /// iceoryx2 refused to send it.
    #[error("iceoryx2 could not send the operator command: {0}")]
    Send(String),
    /// The IPC thread is not running.
    #[error("the IPC thread is not running")]
    Stopped,
    /// Too many commands are waiting.
    #[error("too many operator commands are waiting")]
    Busy,
}

/// Why the IPC thread ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BridgeExit {
    /// The web side asked it to stop.
    Stopped,
    /// SIGINT or SIGTERM was received.
    Signal,
}

/// An operator command for the thread to publish, with where to answer.
struct CommandJob {
    action: OperatorAction,
    reply: oneshot::Sender<Result<SentCommand, PublishError>>,
}

/// The web side's handle on the IPC thread.
#[derive(Debug)]
pub struct Bridge {
    commands: mpsc::Sender<CommandJob>,
    waker: Waker,
    snapshots: watch::Receiver<Arc<Snapshot>>,
    ended: watch::Receiver<bool>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<BridgeExit>>,
}

impl Debug for CommandJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CommandJob")
            .field("action", &self.action)
            .finish()
    }
}

impl Bridge {
    /// Starts the IPC thread under `config` and waits until its ports are
    /// open; the command counts continue from `counts`.
    pub async fn start(config: Config, counts: CommandCounts) -> Result<Self, BridgeError> {
        let (ready_tx, ready_rx) = oneshot::channel();
        // The first snapshot already carries the counts the mirror continues.
        let first = Snapshot {
            commands: counts,
            ..Snapshot::default()
        };
        let (snap_tx, snapshots) = watch::channel(Arc::new(first));
        let (ended_tx, ended) = watch::channel(false);
        let (commands, command_rx) = mpsc::channel(COMMAND_QUEUE);
        let (waker, wakeup) = wake_pair().map_err(BridgeError::Thread)?;
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("iox-bridge".into())
            .spawn(move || {
                let _ended = EndedGuard(ended_tx);
                let endpoints = match Endpoints::open(&config) {
                    Ok(e) => e,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return BridgeExit::Stopped;
                    }
                };
                let _ = ready_tx.send(Ok(()));
                endpoints.run(&thread_stop, &wakeup, snap_tx, command_rx, counts)
            })
            .map_err(BridgeError::Thread)?;
        let mut bridge = Self {
            commands,
            waker,
            snapshots,
            ended,
            stop,
            thread: Some(thread),
        };
        match ready_rx.await {
            Ok(Ok(())) => Ok(bridge),
            Ok(Err(e)) => {
                bridge.stop().await;
                Err(e)
            }
            Err(_) => {
                bridge.stop().await;
                Err(BridgeError::Vanished)
            }
        }
    }

    /// The latest snapshot, and changes to it.
    pub fn snapshots(&self) -> watch::Receiver<Arc<Snapshot>> {
        self.snapshots.clone()
    }

    /// A handle for publishing operator commands.
    pub fn commander(&self) -> Commander {
        Commander(self.commands.clone(), self.waker.clone())
    }

    /// Resolves when the thread has ended (a signal, or [`Bridge::stop`]).
    pub fn ended(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        let mut ended = self.ended.clone();
        async move {
            let _ = ended.wait_for(|e| *e).await;
        }
    }

    /// Stops the thread and waits for it; returns why it ended.
    pub async fn stop(&mut self) -> Option<BridgeExit> {
        self.stop.store(true, Ordering::Release);
        self.waker.wake();
        let thread = self.thread.take()?;
        tokio::task::spawn_blocking(move || thread.join().ok())
            .await
            .ok()
            .flatten()
    }
}

impl Drop for Bridge {
    /// A bridge dropped without [`Bridge::stop`] still ends its thread.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        self.waker.wake();
    }
}

/// Sends operator commands to the IPC thread; cheap to clone.
#[derive(Debug, Clone)]
pub struct Commander(mpsc::Sender<CommandJob>, Waker);

impl Commander {
    /// Publishes `action`; answers once iceoryx2 has sent it.
    pub async fn publish(&self, action: OperatorAction) -> Result<SentCommand, PublishError> {
        let (reply, answer) = oneshot::channel();
        self.0
            .try_send(CommandJob { action, reply })
            .map_err(|e| match e {
                mpsc::error::TrySendError::Full(_) => PublishError::Busy,
                mpsc::error::TrySendError::Closed(_) => PublishError::Stopped,
            })?;
        self.1.wake();
        answer.await.unwrap_or(Err(PublishError::Stopped))
    }
}

/// Marks the thread as ended when dropped, even by a panic.
struct EndedGuard(watch::Sender<bool>);

impl Drop for EndedGuard {
    fn drop(&mut self) {
        self.0.send_replace(true);
    }
}

/// Logs a topic's receive errors when they start and when they stop, not
/// on every poll.
#[derive(Debug, Default)]
struct Health {
    failing: bool,
}

impl Health {
    fn ok(&mut self, topic: &str) {
        if std::mem::take(&mut self.failing) {
            tracing::info!(topic, "receiving again");
        }
    }

    fn failed(&mut self, topic: &str, error: &dyn std::fmt::Display) {
        if !std::mem::replace(&mut self.failing, true) {
            tracing::warn!(topic, %error, "cannot receive");
        }
    }
}

type Sub<T> = Receiver<T>;
type SliceSub<T, H> = SliceReceiver<T, H>;
type Pub<T> = Sender<T>;

/// The node and its ports; lives on the IPC thread only.
struct Endpoints {
    /// Kept for the ports' lifetime.
    _node: IpcNode,
    pose: Sub<Pose>,
    mission: Sub<MissionStatus>,
    link: Sub<LinkStats>,
    services: Sub<ServiceTable>,
    truth: Sub<GroundTruth>,
    sensors: Sub<SensorReport>,
    requests: Sub<CommandRequest>,
    path: SliceSub<PathPoint, PathHeader>,
    tiles: SliceSub<u8, TileHeader>,
    heartbeat: Pub<Heartbeat>,
    commands: Pub<OperatorCommand>,
}

macro_rules! subscriber {
    ($ports:expr, $open:ident) => {
        $ports.$open()?.receiver()?
    };
}

macro_rules! publisher {
    ($ports:expr, $open:ident) => {
        $ports.$open()?.sender()?
    };
}

impl Endpoints {
    fn open(config: &Config) -> Result<Self, BridgeError> {
        let node = create_node(NODE_NAME, config)?;
        let ports = Ports::new(&node);
        let endpoints = Self {
            pose: subscriber!(ports, pose),
            mission: subscriber!(ports, mission_status),
            link: subscriber!(ports, link_stats),
            services: subscriber!(ports, service_table),
            truth: subscriber!(ports, ground_truth),
            sensors: subscriber!(ports, sensor_reports),
            requests: subscriber!(ports, command_requests),
            path: subscriber!(ports, plan_path),
            tiles: subscriber!(ports, map_tiles),
            heartbeat: publisher!(ports, heartbeats),
            commands: publisher!(ports, operator_commands),
            _node: node,
        };
        Ok(endpoints)
    }

    /// What wakes the loop: every subscription's listener.
    fn wake_sources(&self) -> Vec<Readable> {
        vec![
            Readable::behind(&self.pose),
            Readable::behind(&self.mission),
            Readable::behind(&self.link),
            Readable::behind(&self.services),
            Readable::behind(&self.truth),
            Readable::behind(&self.sensors),
            Readable::behind(&self.requests),
            Readable::behind(&self.path),
            Readable::behind(&self.tiles),
        ]
    }

    /// The loop; returns when stopped or signalled.
    fn run(
        self,
        stop: &AtomicBool,
        wakeup: &WakeUp,
        snapshots: watch::Sender<Arc<Snapshot>>,
        mut jobs: mpsc::Receiver<CommandJob>,
        counts: CommandCounts,
    ) -> BridgeExit {
        let service = SERVICE_NAMES
            .iter()
            .position(|n| *n == NODE_NAME)
            .unwrap_or(5) as u8;
        let pid = std::process::id();
        let mut beat = Heartbeat {
            service,
            pid,
            seq: 0,
        };
        let mut last_snapshot: Option<Instant> = None;
        // Sequence numbers keep increasing across restarts of the gateway.
        let mut seq = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(1, |d| d.as_micros() as u64);
        let mut mirror = Mirror::with_commands(counts);
        let mut health: [Health; 9] = Default::default();
        let mut bad_tiles = 0u64;
        let waits = match waitset() {
            Ok(w) => w,
            Err(e) => {
                tracing::error!(error = %e, "cannot wait for events");
                return BridgeExit::Stopped;
            }
        };
        // One guard a topic, in the order of `wake_sources`, then the
        // web side's wake-up: a wake-up names the topics to take from.
        let sources = self.wake_sources();
        let attached: Result<Vec<_>, _> = sources
            .iter()
            .map(|s| waits.attach_notification(s))
            .chain([waits.attach_notification(wakeup)])
            .collect();
        let beat_tick = waits.attach_interval(HEARTBEAT_PERIOD);
        let (Ok(woken_by), Ok(beat_tick)) = (attached, beat_tick) else {
            tracing::error!("cannot attach the bridge's inputs to its WaitSet");
            return BridgeExit::Stopped;
        };
        tracing::info!("IPC bridge running");
        let mut beat_due = true;
        // Which inputs to take from: all at first (a topic's history
        // arrives without a wake-up), then those that woke the loop, and
        // those a batch left samples in.
        let mut due = [true; TOPICS + 1];
        loop {
            if stop.load(Ordering::Acquire) {
                return BridgeExit::Stopped;
            }
            let now = Instant::now();
            let mut more = [false; TOPICS];
            if due[0] {
                self.pose.clear_wakeups();
                more[0] = drain(&self.pose, names::POSE, &mut health[0], |v| {
                    mirror.pose(v, now);
                });
            }
            if due[1] {
                self.mission.clear_wakeups();
                more[1] = drain(&self.mission, names::MISSION_STATUS, &mut health[1], |v| {
                    mirror.mission(v, now);
                });
            }
            if due[2] {
                self.link.clear_wakeups();
                more[2] = drain(&self.link, names::LINK_STATS, &mut health[2], |v| {
                    mirror.link(v, now);
                });
            }
            if due[3] {
                self.services.clear_wakeups();
                more[3] = drain(&self.services, names::SERVICE_TABLE, &mut health[3], |v| {
                    mirror.services(v, now);
                });
            }
            if due[4] {
                self.truth.clear_wakeups();
                more[4] = drain(&self.truth, names::GROUND_TRUTH, &mut health[4], |v| {
                    mirror.truth(v, now);
                });
            }
            if due[5] {
                self.sensors.clear_wakeups();
                more[5] = drain(&self.sensors, names::SENSOR_REPORTS, &mut health[5], |v| {
                    mirror.sensors(v, now);
                });
            }
            if due[6] {
                self.requests.clear_wakeups();
                more[6] = drain(
                    &self.requests,
                    names::COMMAND_REQUESTS,
                    &mut health[8],
                    |v| mirror.command_request(&v),
                );
            }
            if due[7] {
                self.path.clear_wakeups();
                more[7] =
                    drain_slices(&self.path, names::PLAN_PATH, &mut health[6], |h, points| {
                        mirror.path(*h, points);
                    });
            }
            if due[8] {
                self.tiles.clear_wakeups();
                more[8] =
                    drain_slices(&self.tiles, names::MAP_TILES, &mut health[7], |h, cells| {
                        if let Err(error) = mirror.tile(h, cells) {
                            bad_tiles += 1;
                            if bad_tiles.is_power_of_two() {
                                tracing::warn!(%error, count = bad_tiles, "dropped a bad map tile");
                            }
                        }
                    });
            }
            if due[TOPICS] {
                wakeup.clear();
            }
            while let Ok(job) = jobs.try_recv() {
                seq += 1;
                let command = OperatorCommand {
                    action: job.action as u8,
                    seq,
                };
                let result = match self.commands.send_copy(command) {
                    Ok(()) => {
                        let sent = SentCommand {
                            action: job.action,
                            seq,
                        };
                        mirror.command_sent(sent);
                        tracing::info!(action = ?job.action, seq, "operator command published");
                        Ok(sent)
                    }
                    Err(e) => {
                        tracing::warn!(error = %e, "cannot publish an operator command");
                        Err(PublishError::Send(e.to_string()))
                    }
                };
                let _ = job.reply.send(result);
            }
            if std::mem::take(&mut beat_due) {
                beat.seq += 1;
                if let Err(e) = self.heartbeat.send_copy(beat) {
                    tracing::warn!(error = %e, "cannot publish the heartbeat");
                }
            }
            // Snapshots at most every SNAPSHOT_EVERY: a change sooner
            // waits for that deadline.
            let snapshot_at = |last: Option<Instant>| last.map_or(now, |t| t + SNAPSHOT_EVERY);
            if now >= snapshot_at(last_snapshot) {
                if let Some(snapshot) = mirror.take_snapshot() {
                    snapshots.send_replace(snapshot);
                    last_snapshot = Some(now);
                }
            }
            let timeout = if more.contains(&true) {
                Some(Duration::ZERO)
            } else {
                mirror
                    .has_changes()
                    .then(|| snapshot_at(last_snapshot).saturating_duration_since(Instant::now()))
            };
            due = [false; TOPICS + 1];
            due[..TOPICS].copy_from_slice(&more);
            match wait(&waits, timeout, |id| {
                beat_due |= id.has_event_from(&beat_tick);
                for (d, guard) in due.iter_mut().zip(&woken_by) {
                    *d |= id.has_event_from(guard);
                }
            }) {
                Ok(true) => {}
                Ok(false) => {
                    tracing::info!("IPC bridge ends on a signal");
                    return BridgeExit::Signal;
                }
                Err(e) => {
                    tracing::error!(error = %e, "IPC bridge cannot wait");
                    return BridgeExit::Stopped;
                }
            }
        }
    }
}

/// Takes the waiting samples of a fixed-size topic, at most
/// [`MAX_DRAIN`]; true when it left some.
fn drain<T: Debug + Copy + ZeroCopySend>(
    sub: &Sub<T>,
    topic: &str,
    health: &mut Health,
    f: impl FnMut(T),
) -> bool {
    judged(sub.take_each(MAX_DRAIN, f), topic, health)
}

/// A batch's result as the loop uses it, the topic's health updated: true
/// when samples are left.
fn judged(taken: Result<bool, ReceiveError>, topic: &str, health: &mut Health) -> bool {
    match taken {
        Ok(more) => {
            if !more {
                health.ok(topic);
            }
            more
        }
        Err(e) => {
            health.failed(topic, &e);
            false
        }
    }
}

/// Takes the waiting samples of a slice topic, at most [`MAX_DRAIN`];
/// true when it left some.
fn drain_slices<T: Debug + ZeroCopySend, H: Debug + ZeroCopySend>(
    sub: &SliceSub<T, H>,
    topic: &str,
    health: &mut Health,
    f: impl FnMut(&H, &[T]),
) -> bool {
    judged(sub.take_each(MAX_DRAIN, f), topic, health)
}
