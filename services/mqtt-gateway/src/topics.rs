//! The topics of one mower on the broker, all named by its mower ID.
//!
//! ```text
//! tankerino/ID/availability     online | offline (retained; the last will)
//! tankerino/ID/activity         mowing | paused | error (retained)
//! tankerino/ID/state            the mission as JSON (retained)
//! tankerino/ID/pose             x, y, theta, seq, t_us as JSON (retained)
//! tankerino/ID/map              the live map, PNG (retained)
//! tankerino/ID/gateway          the gateway's command counters, JSON (retained)
//! tankerino/ID/command          in: start_mowing | pause | dock
//! tankerino/ID/drive            in: {"command": "forward" | ...}, manual mode
//! homeassistant/lawn_mower/ID/config, homeassistant/KIND/ID/OBJECT/config
//! ```

/// The first level of every topic of a mower but the discovery ones.
pub const ROOT: &str = "tankerino";
/// Home Assistant's discovery prefix.
pub const DISCOVERY_PREFIX: &str = "homeassistant";
/// The availability payloads.
pub const ONLINE: &str = "online";
/// See [`ONLINE`].
pub const OFFLINE: &str = "offline";

/// The topics of the mower `id`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    id: String,
    /// Availability: [`ONLINE`] or [`OFFLINE`], retained; the broker
    /// publishes the last will [`OFFLINE`] when the gateway vanishes.
    pub availability: String,
    /// The lawn mower entity's activity.
    pub activity: String,
    /// The mission's state as JSON.
    pub state: String,
    /// The estimated pose as JSON.
    pub pose: String,
    /// The live map as a PNG image.
    pub map: String,
    /// The gateway's own counters as JSON.
    pub gateway: String,
    /// Commands of the lawn mower entity (`start_mowing`, `pause`, `dock`).
    pub command: String,
    /// Manual drive, as the web API's `POST /api/drive`.
    pub drive: String,
}

impl Topics {
    /// The topics of the mower `id` (checked by `settings::check_mower_id`).
    pub fn new(id: &str) -> Self {
        let at = |leaf: &str| format!("{ROOT}/{id}/{leaf}");
        Self {
            id: id.to_string(),
            availability: at("availability"),
            activity: at("activity"),
            state: at("state"),
            pose: at("pose"),
            map: at("map"),
            gateway: at("gateway"),
            command: at("command"),
            drive: at("drive"),
        }
    }

    /// The mower's ID.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The topics the gateway subscribes to.
    pub fn inbound(&self) -> [&str; 2] {
        [&self.command, &self.drive]
    }

    /// The discovery topic of the entity `object` of the Home Assistant
    /// component `kind`; the lawn mower itself (`object` None) is at
    /// `homeassistant/lawn_mower/ID/config`.
    pub fn discovery(&self, kind: &str, object: Option<&str>) -> String {
        match object {
            Some(object) => format!("{DISCOVERY_PREFIX}/{kind}/{}/{object}/config", self.id),
            None => format!("{DISCOVERY_PREFIX}/{kind}/{}/config", self.id),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_named_by_the_mower() {
        let t = Topics::new("front");
        assert_eq!(t.availability, "tankerino/front/availability");
        assert_eq!(
            t.inbound(),
            ["tankerino/front/command", "tankerino/front/drive"]
        );
        assert_eq!(
            t.discovery("lawn_mower", None),
            "homeassistant/lawn_mower/front/config"
        );
        assert_eq!(
            t.discovery("sensor", Some("progress")),
            "homeassistant/sensor/front/progress/config"
        );
    }
}
