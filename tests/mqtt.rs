//! The MQTT gateway against a real broker: Debian's mosquitto on a free
//! loopback port with a password file and an ACL, whole missions of the
//! real processes, and an MQTT client on the outside in Home Assistant's
//! place.

mod common;

use std::collections::HashMap;
use std::process::Child;
use std::time::{Duration, Instant};

use common::broker::{json, text, Broker, Listener, HA_PASSWORD, HA_USER};
use common::Scratch;
use serde_json::Value;

/// Long enough for a debug build's mission to start on a loaded machine.
const START: Duration = Duration::from_secs(90);
/// Long enough for a state change to cross the processes and the broker.
const SOON: Duration = Duration::from_secs(30);

/// A manual-mode mission whose MQTT gateway talks to `broker` as `mower`.
fn mission(broker: &Broker, mower: &str) -> (Scratch, Child) {
    let s = Scratch::new(&format!("mqtt{mower}"));
    let url = broker.url(mower);
    let child = s.spawn_sim(&[
        "--manual",
        "--speed",
        "5",
        "--max-sim-minutes",
        "120",
        "--mqtt",
        &url,
        "--mower-id",
        mower,
    ]);
    (s, child)
}

/// Stops a mission with SIGTERM and checks that nothing of it is left.
fn stop(s: &Scratch, mut child: Child) {
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    );
    let _ = child.wait();
    s.assert_nothing_left();
}

/// The discovery configs of `mower`, once all ten are there.
fn discovery(ha: &Listener, mower: &str) -> Vec<(String, Value)> {
    ha.wait_for("the discovery configs", START, |latest| {
        let configs: Vec<(String, Value)> = latest
            .iter()
            .filter(|(t, _)| t.starts_with("homeassistant/") && t.split('/').nth(2) == Some(mower))
            .filter_map(|(t, p)| Some((t.clone(), serde_json::from_slice(p).ok()?)))
            .collect();
        (configs.len() == 10).then_some(configs)
    })
}

/// The gateway's counters of `mower`, once `f` holds for them.
fn counters(ha: &Listener, mower: &str, what: &str, f: impl Fn(&Value) -> bool) -> Value {
    let topic = format!("tankerino/{mower}/gateway");
    ha.wait_for(what, SOON, |latest| json(latest, &topic).filter(|c| f(c)))
}

/// The latest pose of `mower`.
fn pose(latest: &HashMap<String, Vec<u8>>, mower: &str) -> Option<(f64, f64)> {
    let p = json(latest, &format!("tankerino/{mower}/pose"))?;
    Some((p["x"].as_f64()?, p["y"].as_f64()?))
}

#[test]
fn home_assistant_discovers_commands_and_sees_the_mower_go_offline() {
    let broker = Broker::start(&["a", "b"]);
    let (s, sim) = mission(&broker, "a");
    let ha = broker.client(HA_USER, HA_PASSWORD, &["homeassistant/#", "tankerino/#"]);

    // Discovery: every config carries what Home Assistant needs of its kind.
    let configs = discovery(&ha, "a");
    let topics: Vec<&str> = configs.iter().map(|(t, _)| t.as_str()).collect();
    assert!(
        topics.contains(&"homeassistant/lawn_mower/a/config"),
        "{topics:?}"
    );
    for (topic, c) in &configs {
        assert_eq!(
            c["availability_topic"], "tankerino/a/availability",
            "{topic}"
        );
        assert_eq!(c["payload_available"], "online");
        assert_eq!(c["payload_not_available"], "offline");
        assert_eq!(c["device"]["identifiers"][0], "tankerino_a", "{topic}");
        assert!(c["unique_id"]
            .as_str()
            .is_some_and(|u| u.starts_with("tankerino_a_")));
        let required: &[&str] = match topic.split('/').nth(1).unwrap() {
            "lawn_mower" => &[
                "activity_state_topic",
                "start_mowing_command_topic",
                "pause_command_topic",
                "dock_command_topic",
            ],
            "sensor" | "binary_sensor" => &["state_topic", "value_template"],
            "image" => &["image_topic", "content_type"],
            other => panic!("unexpected component {other} at {topic}"),
        };
        for key in required {
            assert!(c[*key].is_string(), "{topic} lacks {key}");
        }
    }
    ha.wait_payload("tankerino/a/availability", "online", SOON);
    ha.wait_payload("tankerino/a/activity", "paused", SOON);
    let state = ha.wait_for("the state", SOON, |l| json(l, "tankerino/a/state"));
    assert_eq!(state["mode"], "manual");
    assert_eq!(state["safe_stopped"], false);
    // The map arrives as a PNG.
    ha.wait_for("the map image", SOON, |l| {
        l.get("tankerino/a/map")
            .filter(|p| p.starts_with(b"\x89PNG\r\n\x1a\n"))
            .map(|_| ())
    });

    // Anonymous clients are refused.
    let anonymous = Listener::connect(broker.port, None, &[]);
    let reason = anonymous.wait_refused(SOON);
    assert!(
        reason.contains("NotAuthorized") || reason.contains("BadUserNamePassword"),
        "{reason}"
    );

    // Mower b may not write a's topics: its command never reaches a. It
    // publishes to its own topic after, which Home Assistant hears once
    // the broker has handled both, in order.
    let b = broker.client("b", &common::broker::password("b"), &[]);
    b.publish("tankerino/a/command", "start_mowing");
    b.publish("tankerino/b/probe", "after");
    ha.wait_payload("tankerino/b/probe", "after", SOON);

    // Malformed and unknown payloads are counted and change nothing.
    ha.publish("tankerino/a/drive", "forward");
    ha.publish("tankerino/a/drive", r#"{"command":"jump"}"#);
    ha.publish("tankerino/a/command", "mow_faster");
    let c = counters(&ha, "a", "three bad messages counted", |c| {
        c["received"] == 3
    });
    assert_eq!(c["malformed"], 1, "{c}");
    assert_eq!(c["unknown"], 2, "{c}");
    assert_eq!(c["executed"], 0, "b's command reached mower a: {c}");
    let before = ha.wait_for("a pose", SOON, |l| pose(l, "a"));

    // Manual drive in manual mode moves the mower.
    ha.publish("tankerino/a/drive", r#"{"command":"forward"}"#);
    ha.wait_for("the mower moved forward", SOON, |l| {
        let (x, y) = pose(l, "a")?;
        ((x - before.0).hypot(y - before.1) > 0.1).then_some(())
    });

    // A start delivered twice acts once.
    ha.publish("tankerino/a/command", "start_mowing");
    ha.publish("tankerino/a/command", "start_mowing");
    ha.wait_payload("tankerino/a/activity", "mowing", SOON);
    let c = counters(&ha, "a", "the starts counted", |c| c["received"] == 6);
    assert_eq!(c["executed"], 2, "{c}");
    assert_eq!(c["duplicates"], 1, "{c}");
    // Manual drive is refused while the autopilot mows; pause works.
    ha.publish("tankerino/a/drive", r#"{"command":"forward"}"#);
    ha.publish("tankerino/a/command", "pause");
    ha.wait_payload("tankerino/a/activity", "paused", SOON);
    let c = counters(&ha, "a", "the refusal counted", |c| c["received"] == 8);
    assert_eq!(c["refused"], 1, "{c}");
    assert_eq!(c["executed"], 3, "{c}");

    // SIGKILL of the gateway: the broker's last will marks the mower
    // offline; the supervisor restarts the gateway, which is online again
    // and announces itself anew.
    let pid = s
        .service_pid("mqtt-gateway")
        .expect("the MQTT gateway runs");
    let killed = Instant::now();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let offline = ha.wait_payload("tankerino/a/availability", "offline", SOON);
    eprintln!(
        "offline {} ms after SIGKILL",
        (offline - killed).as_millis()
    );
    ha.wait_payload("tankerino/a/availability", "online", START);
    ha.wait_heard_after("homeassistant/lawn_mower/a/config", offline, SOON);
    assert_ne!(s.service_pid("mqtt-gateway"), Some(pid));

    // A clean stop says offline.
    stop(&s, sim);
    ha.wait_payload("tankerino/a/availability", "offline", SOON);
}

#[test]
fn two_mowers_share_a_broker_that_restarts() {
    let mut broker = Broker::start(&["front", "back"]);
    let (sa, sim_a) = mission(&broker, "front");
    let (sb, sim_b) = mission(&broker, "back");
    let ha = broker.client(HA_USER, HA_PASSWORD, &["homeassistant/#", "tankerino/#"]);
    for mower in ["front", "back"] {
        discovery(&ha, mower);
        ha.wait_payload(&format!("tankerino/{mower}/activity"), "paused", SOON);
    }

    // The broker dies and comes back empty: the gateways connect again
    // and publish their retained discovery and state anew.
    broker.restart();
    let restarted = Instant::now();
    let ha = broker.client(HA_USER, HA_PASSWORD, &["homeassistant/#", "tankerino/#"]);
    for mower in ["front", "back"] {
        discovery(&ha, mower);
        ha.wait_payload(&format!("tankerino/{mower}/availability"), "online", START);
        ha.wait_payload(&format!("tankerino/{mower}/activity"), "paused", SOON);
    }
    eprintln!(
        "both mowers announced again {} ms after the broker restarted",
        restarted.elapsed().as_millis()
    );
    let back_before = ha.wait_for("back's pose", SOON, |l| pose(l, "back"));
    let front_before = ha.wait_for("front's pose", SOON, |l| pose(l, "front"));

    // A start for front, delivered twice, acts once, and moves front only.
    ha.publish("tankerino/front/command", "start_mowing");
    ha.publish("tankerino/front/command", "start_mowing");
    ha.wait_payload("tankerino/front/activity", "mowing", SOON);
    let c = counters(&ha, "front", "front's starts counted", |c| {
        c["received"] == 2
    });
    assert_eq!(
        (c["executed"].as_u64(), c["duplicates"].as_u64()),
        (Some(1), Some(1)),
        "{c}"
    );
    ha.wait_for("front mowing after the restart", START, |l| {
        let (x, y) = pose(l, "front")?;
        ((x - front_before.0).hypot(y - front_before.1) > 0.5).then_some(())
    });
    let latest = ha.wait_for("back's state", SOON, |l| {
        Some((pose(l, "back")?, text(l, "tankerino/back/activity")?))
    });
    let ((x, y), activity) = latest;
    assert_eq!(activity, "paused");
    assert!(
        (x - back_before.0).hypot(y - back_before.1) < 0.01,
        "back moved from {back_before:?} to {:?}",
        (x, y)
    );
    let c = counters(&ha, "back", "back's counters", |_| true);
    assert_eq!(c["received"], 0, "a command for front reached back: {c}");

    stop(&sa, sim_a);
    stop(&sb, sim_b);
}

#[test]
fn bad_mqtt_settings_are_refused_before_the_mission_starts() {
    let s = Scratch::new("mqttbad");
    let cases: [(&[&str], &str); 5] = [
        (&["--mqtt", "http://broker:1883"], "scheme"),
        (&["--mqtt", "mqtt://user@broker"], "user and a password"),
        (
            &["--mqtt", "mqtt://broker", "--mower-id", "front/lawn"],
            "mower ID",
        ),
        (&["--mqtt-ca", "ca.pem"], "--mqtt-ca needs --mqtt"),
        (
            &["--kill", "mqtt-gateway@5s"],
            "does not run in this mission",
        ),
    ];
    for (args, says) in cases {
        let out = s.sim(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(
            !s.dir.join("mission.json").exists(),
            "{args:?} wrote the mission"
        );
    }
}

#[test]
fn the_gateway_connects_over_tls_trusting_the_owners_ca() {
    let broker = Broker::start_with_tls(&["tls"]);
    let s = Scratch::new("mqtttls");
    let ca = broker.ca_file();
    let url = broker.tls_url("tls");
    let sim = s.spawn_sim(&[
        "--manual",
        "--max-sim-minutes",
        "120",
        "--mqtt",
        &url,
        "--mqtt-ca",
        ca.to_str().unwrap(),
        "--mower-id",
        "tls",
    ]);
    // Home Assistant listens on the plain listener of the same broker.
    let ha = broker.client(HA_USER, HA_PASSWORD, &["homeassistant/#", "tankerino/#"]);
    discovery(&ha, "tls");
    ha.wait_payload("tankerino/tls/availability", "online", SOON);
    ha.wait_payload("tankerino/tls/activity", "paused", SOON);
    stop(&s, sim);
}
