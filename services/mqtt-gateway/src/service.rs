//! The MQTT gateway's process: one loop asleep in its WaitSet until a
//! sample arrives, the MQTT client reports something, the heartbeat is due
//! or the relay's next publication is; the MQTT client runs on a thread of
//! its own ([`crate::client`]).

use std::fmt::Debug;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use iceoryx2::port::ReceiveError;
use iceoryx2::prelude::ZeroCopySend;
use tankerino_config::MissionConfig;
use tankerino_ipc_types::channel::{Receiver, Sender, SliceReceiver};
use tankerino_ipc_types::open::{create_node, Heartbeats, Ports, HEARTBEAT_PERIOD};
use tankerino_ipc_types::wake::{wait, waitset, wake_pair};
use tankerino_ipc_types::{
    LinkStats, MissionStatus, OperatorCommand, Pose, ServiceTable, TileHeader,
};

use crate::client::{ClientEvent, MqttClient};
use crate::relay::{Relay, Verdict};
use crate::settings::Settings;
use crate::topics::Topics;

/// The node's name, which is also this service's name in the mission's
/// service list.
pub const NODE_NAME: &str = "mqtt-gateway";
/// Samples taken from one subscription per wake-up at most.
const MAX_DRAIN: usize = 1024;
/// How long a stopping gateway waits for its offline message to go out.
const STOP_GRACE: Duration = Duration::from_secs(2);

/// The subscriptions the loop takes samples from.
struct Inputs {
    pose: Receiver<Pose>,
    mission: Receiver<MissionStatus>,
    link: Receiver<LinkStats>,
    services: Receiver<ServiceTable>,
    tiles: SliceReceiver<u8, TileHeader>,
}

impl Inputs {
    fn open(ports: &Ports) -> anyhow::Result<Self> {
        Ok(Self {
            pose: ports.pose()?.receiver()?,
            mission: ports.mission_status()?.receiver()?,
            link: ports.link_stats()?.receiver()?,
            services: ports.service_table()?.receiver()?,
            tiles: ports.map_tiles()?.receiver()?,
        })
    }

    /// Feeds the relay what is waiting; true when a subscription still
    /// holds samples after [`MAX_DRAIN`].
    fn take(&self, relay: &mut Relay) -> bool {
        let now = Instant::now();
        let unix_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        let mut more = false;
        more |= drain(&self.pose, |p| relay.pose(p, now, unix_us));
        more |= drain(&self.mission, |m| relay.mission(m));
        more |= drain(&self.link, |l| relay.link(l));
        more |= drain(&self.services, |s| relay.services(s));
        self.tiles.clear_wakeups();
        let tiles = self.tiles.take_each(MAX_DRAIN, |header, cells| {
            if let Err(error) = relay.tile(header, cells) {
                tracing::debug!(%error, "dropped a bad map tile");
            }
        });
        more | left(tiles, self.tiles.name())
    }
}

/// Takes a subscription's waiting samples, at most [`MAX_DRAIN`]; true when
/// it left some.
fn drain<T: Debug + Copy + ZeroCopySend>(sub: &Receiver<T>, f: impl FnMut(T)) -> bool {
    sub.clear_wakeups();
    left(sub.take_each(MAX_DRAIN, f), sub.name())
}

/// Whether a batch left samples; a receive error is logged and ends it.
fn left(taken: Result<bool, ReceiveError>, topic: &str) -> bool {
    taken.unwrap_or_else(|e| {
        tracing::warn!(error = %e, topic, "cannot receive");
        false
    })
}

/// The service's main: connects to the broker the mission configures and
/// relays until SIGTERM or SIGINT, then marks the mower offline.
pub fn run(cfg: &MissionConfig) -> anyhow::Result<()> {
    let mqtt = cfg
        .mqtt
        .as_ref()
        .context("the mission configures no MQTT broker")?;
    let settings = Settings::from_config(mqtt).context("the mission's MQTT settings")?;
    let iox = cfg.iox_config()?;
    let node = create_node(NODE_NAME, &iox)?;
    let ports = Ports::new(&node);
    let inputs = Inputs::open(&ports)?;
    let commands: Sender<OperatorCommand> = ports.operator_commands()?.sender()?;
    let mut beats = Heartbeats::open(&ports, NODE_NAME)?;
    let topics = Topics::new(&settings.mower_id);
    let inbound = topics.inbound().map(str::to_string).to_vec();
    let mut relay = Relay::new(topics);
    let (waker, wakeup) = wake_pair().context("creating the MQTT client's wake-up")?;
    let mut client = MqttClient::start(&settings, relay.last_will(), inbound, waker)?;
    tracing::info!(broker = %settings.broker(), mower = %settings.mower_id, "MQTT gateway starting");

    let waits = waitset()?;
    let _guards = [
        waits.attach_notification(&inputs.pose)?,
        waits.attach_notification(&inputs.mission)?,
        waits.attach_notification(&inputs.link)?,
        waits.attach_notification(&inputs.services)?,
        waits.attach_notification(&inputs.tiles)?,
        waits.attach_notification(&wakeup)?,
    ];
    let beat_tick = waits.attach_interval(HEARTBEAT_PERIOD)?;
    beats.beat()?;
    // Operator command numbers keep increasing across restarts.
    let mut seq = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(1, |d| d.as_micros() as u64);
    // Topics with history hold samples already: take them first.
    let mut more = true;
    loop {
        let timeout = if more {
            Some(Duration::ZERO)
        } else {
            relay.next_deadline(Instant::now())
        };
        let mut beat_due = false;
        let go_on = wait(&waits, timeout, |id| {
            beat_due |= id.has_event_from(&beat_tick);
        })?;
        if !go_on {
            break;
        }
        wakeup.clear();
        more = inputs.take(&mut relay);
        let now = Instant::now();
        let mut out = Vec::new();
        for event in client.events() {
            match event {
                ClientEvent::Connected => out.extend(relay.connected(now)),
                ClientEvent::Disconnected(_) => relay.disconnected(),
                ClientEvent::Message {
                    topic,
                    payload,
                    redelivered,
                    pkid,
                } => match relay.message(&topic, &payload, redelivered, pkid, now) {
                    Verdict::Execute(action) => {
                        seq += 1;
                        match commands.send_copy(OperatorCommand {
                            action: action as u8,
                            seq,
                        }) {
                            Ok(()) => tracing::info!(?action, seq, "operator command from MQTT"),
                            Err(e) => {
                                tracing::warn!(error = %e, "cannot publish an operator command");
                            }
                        }
                    }
                    Verdict::Refused(reason) => {
                        tracing::info!(%topic, reason, "MQTT command refused");
                    }
                    other => tracing::debug!(%topic, verdict = ?other, "MQTT message dropped"),
                },
            }
        }
        out.extend(relay.due(now));
        client.send(out);
        if beat_due {
            beats.beat()?;
        }
    }
    tracing::info!("MQTT gateway stopping");
    client.shutdown(relay.last_will(), STOP_GRACE);
    Ok(())
}
