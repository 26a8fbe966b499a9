//! Opening nodes and services with one set of quality-of-service settings,
//! so that every process that speaks a service opens it the same way.

use core::fmt::Debug;

use iceoryx2::prelude::*;

use crate::channel::{Channel, Sender, SliceChannel};
use crate::*;

/// A node of this project (inter-process).
pub type IpcNode = Node<ipc::Service>;
/// A topic of fixed-size payloads.
pub type Topic<T> = Channel<T>;
/// A topic of slices with a header.
pub type SliceTopic<T, H> = SliceChannel<T, H>;

/// Why a node or service could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The instance name cannot be part of a file name.
    #[error("instance name `{0}` must be 1 to 32 letters, digits, '-' or '_'")]
    BadInstance(String),
    /// The node could not be created.
    #[error("cannot create iceoryx2 node `{name}`: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A service could not be opened or created.
    #[error("cannot open iceoryx2 service `{name}`: {reason}")]
    Service {
        /// Service name.
        name: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// A port of a topic could not be created, or failed.
    #[error("{kind} of `{name}`: {reason}")]
    Port {
        /// The topic's name.
        name: &'static str,
        /// "publisher", "subscriber", "notifier" or "listener".
        kind: &'static str,
        /// What iceoryx2 said.
        reason: String,
    },
    /// The WaitSet could not be created, attached to, or waited on.
    #[error("waiting for events: {0}")]
    Wait(String),
}

/// The iceoryx2 configuration of a mission: with an instance name, its own
/// file prefix (`iox2_tk_NAME_`), so missions on one machine never share
/// services; without one, the standard configuration that `iox2` sees.
pub fn config_for_instance(instance: Option<&str>) -> Result<Config, IpcError> {
    let mut config = Config::global_config().clone();
    if let Some(name) = instance {
        let ok = !name.is_empty()
            && name.len() <= 32
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if !ok {
            return Err(IpcError::BadInstance(name.into()));
        }
        let prefix = format!("iox2_tk_{name}_");
        config.global.prefix =
            FileName::new(prefix.as_bytes()).map_err(|_| IpcError::BadInstance(name.into()))?;
    }
    Ok(config)
}

/// Creates the node of a service (named after it) under `config`.
pub fn create_node(name: &str, config: &Config) -> Result<IpcNode, IpcError> {
    let err = |reason: String| IpcError::Node {
        name: name.into(),
        reason,
    };
    let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .create::<ipc::Service>()
        .map_err(|e| err(e.to_string()))
}

/// Quality of service of one topic.
#[derive(Clone, Copy, Debug)]
struct Qos {
    history: usize,
    buffer: usize,
}

const MAX_PUBLISHERS: usize = 8;
const MAX_SUBSCRIBERS: usize = 16;
const MAX_NODES: usize = 32;

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::Service {
        name: name.into(),
        reason: format!("{e:?}"),
    })
}

fn event(node: &IpcNode, name: &str) -> Result<EventFactory, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            name: name.into(),
            reason: e.to_string(),
        })
}

type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn topic<T: Debug + ZeroCopySend>(
    node: &IpcNode,
    name: &'static str,
    qos: Qos,
) -> Result<Topic<T>, IpcError> {
    let pubsub = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.buffer)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            name: name.into(),
            reason: e.to_string(),
        })?;
    Ok(Channel {
        name,
        pubsub,
        event: event(node, name)?,
    })
}

fn slice_topic<T: Debug + ZeroCopySend, H: Debug + ZeroCopySend>(
    node: &IpcNode,
    name: &'static str,
    qos: Qos,
) -> Result<SliceTopic<T, H>, IpcError> {
    let pubsub = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<[T]>()
        .user_header::<H>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.buffer)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            name: name.into(),
            reason: e.to_string(),
        })?;
    Ok(SliceChannel {
        name,
        pubsub,
        event: event(node, name)?,
    })
}

/// Opens the services of this project from one node.
pub struct Ports<'a> {
    node: &'a IpcNode,
}

impl<'a> Ports<'a> {
    /// Ports opened through `node`.
    pub fn new(node: &'a IpcNode) -> Self {
        Self { node }
    }

    /// Sensor reports: a burst buffer, no history (stale readings are useless).
    pub fn sensor_reports(&self) -> Result<Topic<SensorReport>, IpcError> {
        topic(
            self.node,
            names::SENSOR_REPORTS,
            Qos {
                history: 0,
                buffer: 256,
            },
        )
    }

    /// Command requests: several publishers (planner, replay), deep buffer.
    pub fn command_requests(&self) -> Result<Topic<CommandRequest>, IpcError> {
        topic(
            self.node,
            names::COMMAND_REQUESTS,
            Qos {
                history: 0,
                buffer: 64,
            },
        )
    }

    /// Command outcomes.
    pub fn command_status(&self) -> Result<Topic<CommandStatus>, IpcError> {
        topic(
            self.node,
            names::COMMAND_STATUS,
            Qos {
                history: 0,
                buffer: 64,
            },
        )
    }

    /// Link counters: the latest value matters.
    pub fn link_stats(&self) -> Result<Topic<LinkStats>, IpcError> {
        topic(
            self.node,
            names::LINK_STATS,
            Qos {
                history: 1,
                buffer: 4,
            },
        )
    }

    /// The pose: a late joiner (or a restarted localizer) gets the last one.
    pub fn pose(&self) -> Result<Topic<Pose>, IpcError> {
        topic(
            self.node,
            names::POSE,
            Qos {
                history: 1,
                buffer: 64,
            },
        )
    }

    /// Map tiles: slices of cell bytes.
    pub fn map_tiles(&self) -> Result<SliceTopic<u8, TileHeader>, IpcError> {
        slice_topic(
            self.node,
            names::MAP_TILES,
            Qos {
                history: 0,
                buffer: 256,
            },
        )
    }

    /// The planned path: the latest plan matters.
    pub fn plan_path(&self) -> Result<SliceTopic<PathPoint, PathHeader>, IpcError> {
        slice_topic(
            self.node,
            names::PLAN_PATH,
            Qos {
                history: 1,
                buffer: 4,
            },
        )
    }

    /// Mission status: the latest value matters.
    pub fn mission_status(&self) -> Result<Topic<MissionStatus>, IpcError> {
        topic(
            self.node,
            names::MISSION_STATUS,
            Qos {
                history: 1,
                buffer: 8,
            },
        )
    }

    /// Operator commands from the browser.
    pub fn operator_commands(&self) -> Result<Topic<OperatorCommand>, IpcError> {
        topic(
            self.node,
            names::OPERATOR_COMMANDS,
            Qos {
                history: 0,
                buffer: 32,
            },
        )
    }

    /// Heartbeats of all services.
    pub fn heartbeats(&self) -> Result<Topic<Heartbeat>, IpcError> {
        topic(
            self.node,
            names::HEARTBEATS,
            Qos {
                history: 0,
                buffer: 64,
            },
        )
    }

    /// The supervisor's service table.
    pub fn service_table(&self) -> Result<Topic<ServiceTable>, IpcError> {
        topic(
            self.node,
            names::SERVICE_TABLE,
            Qos {
                history: 1,
                buffer: 4,
            },
        )
    }

    /// Camera frames: only the newest matter, and a slow subscriber keeps
    /// at most two (a frame is 230 kB at 320 x 240).
    pub fn camera_frames(&self) -> Result<SliceTopic<u8, FrameHeader>, IpcError> {
        slice_topic(
            self.node,
            names::CAMERA_FRAMES,
            Qos {
                history: 0,
                buffer: 2,
            },
        )
    }

    /// The lawn-edge detector's readings of the frames.
    pub fn lawn_edges(&self) -> Result<Topic<LawnEdges>, IpcError> {
        topic(
            self.node,
            names::LAWN_EDGES,
            Qos {
                history: 1,
                buffer: 8,
            },
        )
    }

    /// The simulator's ground truth.
    pub fn ground_truth(&self) -> Result<Topic<GroundTruth>, IpcError> {
        topic(
            self.node,
            names::GROUND_TRUTH,
            Qos {
                history: 1,
                buffer: 8,
            },
        )
    }
}

/// How often a service sends its heartbeat: three beats within the
/// supervisor's 1.5 s deadline (so one late or lost beat kills nothing),
/// and few wake-ups of the supervisor and of the services at rest.
pub const HEARTBEAT_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// A service's heartbeats to the supervisor: the first as soon as the
/// service is ready (the supervisor times a restart by it), then one on
/// every tick of a [`HEARTBEAT_PERIOD`] interval of the service's WaitSet.
pub struct Heartbeats {
    sender: Sender<Heartbeat>,
    service: u8,
    seq: u64,
}

impl Heartbeats {
    /// Heartbeats of the service `name` (one of [`SERVICE_NAMES`]).
    pub fn open(ports: &Ports, name: &str) -> Result<Self, IpcError> {
        let service = service_index(name).ok_or_else(|| IpcError::Node {
            name: name.into(),
            reason: "not a service of a mission".into(),
        })?;
        Ok(Self {
            sender: ports.heartbeats()?.sender()?,
            service,
            seq: 0,
        })
    }

    /// Sends a heartbeat now.
    pub fn beat(&mut self) -> Result<(), IpcError> {
        self.seq += 1;
        self.sender.send_copy(Heartbeat {
            service: self.service,
            pid: std::process::id(),
            seq: self.seq,
        })
    }
}
