//! Tankerino's MQTT gateway: the mower on an MQTT broker, as Home
//! Assistant and other home automation expect it.
//!
//! It follows the robot's state on iceoryx2 (the mission status, the pose,
//! the link counters, the supervisor's service table, the map tiles),
//! announces the mower to Home Assistant by MQTT discovery (one device: a
//! `lawn_mower` entity, sensors, a binary sensor and the live map as an
//! image), publishes the state retained under `tankerino/ID/`, and turns
//! the commands it receives there into the operator's commands for the
//! planner, under the rules the web API keeps. The broker's last will
//! marks the mower offline when the gateway vanishes.
//!
//! # Layout
//!
//! - `settings`: the broker URL and the mower ID, checked.
//! - `topics`: the mower's topic names.
//! - `discovery`: Home Assistant's discovery configs.
//! - `relay`: the core (sans-IO): state in, publications out; messages in,
//!   operator actions out, with every drop counted.
//! - `client`: the MQTT client (rumqttc) on a thread of its own, with
//!   reconnection and backoff, bridged to the loop by channels and a
//!   [`Waker`](tankerino_ipc_types::wake::Waker).
//! - `service`: the process's loop, asleep in its WaitSet until a sample,
//!   a message from the broker, a heartbeat or the relay's next deadline.

pub mod client;
pub mod discovery;
pub mod relay;
pub mod service;
pub mod settings;
pub mod topics;

use rumqttc::QoS;

pub use service::{run, NODE_NAME};
pub use settings::{Settings, SettingsError};

/// One message for the broker.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Publication {
    /// Its topic.
    pub topic: String,
    /// Its payload.
    pub payload: Vec<u8>,
    /// Whether the broker keeps it for later subscribers.
    pub retain: bool,
    /// Its quality of service.
    pub qos: QoS,
}

impl Publication {
    /// A retained message, delivered at least once.
    pub fn retained(topic: String, payload: Vec<u8>) -> Self {
        Self {
            topic,
            payload,
            retain: true,
            qos: QoS::AtLeastOnce,
        }
    }
}
