//! Home Assistant's MQTT discovery: one device per mower with its lawn
//! mower entity, sensors, a binary sensor and the live map as an image,
//! each config retained under `homeassistant/` and naming the mower's
//! availability topic.
//!
//! The battery sensor shows the mower's day's reading of the pack (unknown
//! for a mission without a day); the activity follows the day's when the
//! mission has one (docked, returning), the dock command sends it home.

use serde_json::{json, Value};

use crate::topics::{Topics, OFFLINE, ONLINE};
use crate::Publication;

/// The entities besides the lawn mower: (component, object ID, config).
fn entities(t: &Topics) -> Vec<(&'static str, &'static str, Value)> {
    let sensor = |name: &str, topic: &str, template: &str| json!({ "name": name, "state_topic": topic, "value_template": template });
    let mut progress = sensor("Mowing progress", &t.state, "{{ value_json.progress_pct }}");
    progress["unit_of_measurement"] = json!("%");
    progress["state_class"] = json!("measurement");
    let zone = sensor("Zone", &t.state, "{{ value_json.zone }}");
    let mut x = sensor("Position x", &t.pose, "{{ value_json.x }}");
    x["unit_of_measurement"] = json!("m");
    x["device_class"] = json!("distance");
    let mut y = sensor("Position y", &t.pose, "{{ value_json.y }}");
    y["unit_of_measurement"] = json!("m");
    y["device_class"] = json!("distance");
    let mut quality = sensor(
        "Localization uncertainty",
        &t.state,
        "{{ value_json.localization_sigma_m }}",
    );
    quality["unit_of_measurement"] = json!("m");
    quality["device_class"] = json!("distance");
    quality["entity_category"] = json!("diagnostic");
    let mut link = sensor("Link", &t.state, "{{ value_json.link }}");
    link["entity_category"] = json!("diagnostic");
    link["json_attributes_topic"] = json!(t.state);
    link["json_attributes_template"] = json!("{{ value_json.link_counters | tojson }}");
    let safe_stopped = json!({
        "name": "Safe-stopped",
        "state_topic": t.state,
        "value_template": "{{ 'ON' if value_json.safe_stopped else 'OFF' }}",
        "payload_on": "ON",
        "payload_off": "OFF",
        "device_class": "problem",
    });
    let mut battery = sensor("Battery", &t.state, "{{ value_json.battery_pct }}");
    battery["unit_of_measurement"] = json!("%");
    battery["device_class"] = json!("battery");
    battery["state_class"] = json!("measurement");
    let map = json!({
        "name": "Map",
        "image_topic": t.map,
        "content_type": "image/png",
    });
    vec![
        ("sensor", "progress", progress),
        ("sensor", "zone", zone),
        ("sensor", "x", x),
        ("sensor", "y", y),
        ("sensor", "localization", quality),
        ("sensor", "link", link),
        ("sensor", "battery", battery),
        ("binary_sensor", "safe_stopped", safe_stopped),
        ("image", "map", map),
    ]
}

/// The lawn mower entity: its activity, and the three commands on one
/// topic, told apart by their payloads.
fn lawn_mower(t: &Topics) -> Value {
    json!({
        "name": null,
        "activity_state_topic": t.activity,
        "start_mowing_command_topic": t.command,
        "start_mowing_command_template": "start_mowing",
        "pause_command_topic": t.command,
        "pause_command_template": "pause",
        "dock_command_topic": t.command,
        "dock_command_template": "dock",
    })
}

/// What every config shares: the device, the availability and a unique ID.
fn common(t: &Topics, object: &str, config: &mut Value) {
    let id = t.id();
    config["unique_id"] = json!(format!("tankerino_{id}_{object}"));
    config["object_id"] = json!(format!("tankerino_{id}_{object}"));
    config["availability_topic"] = json!(t.availability);
    config["payload_available"] = json!(ONLINE);
    config["payload_not_available"] = json!(OFFLINE);
    config["device"] = json!({
        "identifiers": [format!("tankerino_{id}")],
        "name": format!("Tankerino {id}"),
        "manufacturer": "Tankerino",
        "model": "Autonomous lawn mower",
        "sw_version": env!("CARGO_PKG_VERSION"),
    });
    config["origin"] = json!({ "name": "tankerino", "sw_version": env!("CARGO_PKG_VERSION") });
}

/// Every discovery config of the mower, retained.
pub fn configs(t: &Topics) -> Vec<Publication> {
    let mut mower = lawn_mower(t);
    common(t, "mower", &mut mower);
    let mut out = vec![Publication::retained(
        t.discovery("lawn_mower", None),
        mower.to_string().into_bytes(),
    )];
    for (kind, object, mut config) in entities(t) {
        common(t, object, &mut config);
        out.push(Publication::retained(
            t.discovery(kind, Some(object)),
            config.to_string().into_bytes(),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(p: &Publication) -> Value {
        serde_json::from_slice(&p.payload).unwrap()
    }

    #[test]
    fn every_config_names_the_availability_and_the_device() {
        let t = Topics::new("m1");
        let configs = configs(&t);
        assert_eq!(configs[0].topic, "homeassistant/lawn_mower/m1/config");
        let mut ids = std::collections::HashSet::new();
        for p in &configs {
            assert!(p.retain, "{}", p.topic);
            let c = parse(p);
            assert_eq!(c["availability_topic"], "tankerino/m1/availability");
            assert_eq!(c["device"]["identifiers"][0], "tankerino_m1");
            assert!(ids.insert(c["unique_id"].as_str().unwrap().to_string()));
            let kind = p.topic.split('/').nth(1).unwrap();
            let required: &[&str] = match kind {
                "lawn_mower" => &["activity_state_topic", "start_mowing_command_topic"],
                "sensor" | "binary_sensor" => &["state_topic"],
                "image" => &["image_topic", "content_type"],
                other => panic!("unexpected component {other}"),
            };
            for key in required {
                assert!(c.get(*key).is_some(), "{} lacks {key}", p.topic);
            }
        }
    }
}
