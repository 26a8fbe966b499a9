//! Benchmark: the pose from the mower to an MQTT subscriber, through a
//! real mosquitto on loopback, at one mower and at many.
//!
//! 1. One real mission (`tankerino sim --speed 1 --mqtt ...`, mowing the
//!    built-in garden): the latency of each pose, from the moment the
//!    gateway took it from iceoryx2 (the `t_us` it carries) to its arrival
//!    at a subscriber (5 poses a second at most, so a pose may wait up to
//!    a held pose waits for its turn: that wait is counted); then the gateway is
//!    killed (SIGKILL): the time until the subscriber sees `offline`, and
//!    until the restarted gateway says `online`.
//! 2. Virtual mowers in this process, each the gateway's own core
//!    (`Relay`) and MQTT client on a connection of its own, fed a pose and
//!    a mission status once a second (staggered), side by side at 1 and at
//!    N mowers: latency p50 and p99, and the message rate into the broker
//!    and out to the subscriber.
//!
//!   cargo build --release && cargo run --release --example mqtt_latency [SECONDS] [MOWERS]

#[path = "../tests/common/broker.rs"]
mod broker;
#[path = "common/mission.rs"]
mod mission;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use broker::{Broker, Listener, HA_PASSWORD, HA_USER};
use mission::Mission;
use tankerino_ipc_types::wake::wake_pair;
use tankerino_ipc_types::{MissionState, MissionStatus, Pose};
use tankerino_model::stats::percentile;
use tankerino_mqtt_gateway::client::{ClientEvent, MqttClient};
use tankerino_mqtt_gateway::relay::Relay;
use tankerino_mqtt_gateway::topics::Topics;
use tankerino_mqtt_gateway::Settings;

fn unix_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Latencies (us) of the poses heard since `since`, from their `t_us`.
fn latencies(listener: &Listener, since: Instant) -> Vec<u64> {
    listener
        .heard()
        .iter()
        .filter(|h| h.at >= since && h.topic.ends_with("/pose") && !h.retain)
        .filter_map(|h| {
            let v: serde_json::Value = serde_json::from_slice(&h.payload).ok()?;
            let sent = v["t_us"].as_u64()?;
            // The arrival on the same clock: now minus how long ago it came.
            let arrived = unix_us().checked_sub(h.at.elapsed().as_micros() as u64)?;
            Some(arrived.saturating_sub(sent))
        })
        .collect()
}

fn line(label: &str, mut us: Vec<u64>) {
    us.sort_unstable();
    let ms = |v: u64| v as f64 / 1000.0;
    if us.is_empty() {
        println!("{label:<34} no pose heard");
        return;
    }
    println!(
        "{label:<34} {:>6} poses  p50 {:>7.2} ms  p99 {:>7.2} ms  max {:>7.2} ms",
        us.len(),
        ms(percentile(&us, 50)),
        ms(percentile(&us, 99)),
        ms(us[us.len() - 1])
    );
}

fn real_mission(broker: &Broker, seconds: u64) -> Result<(), Box<dyn std::error::Error>> {
    let url = broker.url("real");
    let mission = Mission::start("mqb", &["--mower-id", "real", "--mqtt", &url])?;
    let ha = broker.client(HA_USER, HA_PASSWORD, &["tankerino/real/#"]);
    ha.wait_payload(
        "tankerino/real/activity",
        "mowing",
        Duration::from_secs(120),
    );
    let since = Instant::now();
    std::thread::sleep(Duration::from_secs(seconds));
    line("real mission, 1 mower", latencies(&ha, since));
    let pid = mission
        .service_pid("mqtt-gateway")
        .ok_or("the MQTT gateway is not running")?;
    let killed = Instant::now();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGKILL,
    )?;
    let offline = ha.wait_payload(
        "tankerino/real/availability",
        "offline",
        Duration::from_secs(30),
    );
    let online = ha.wait_payload(
        "tankerino/real/availability",
        "online",
        Duration::from_secs(60),
    );
    println!(
        "SIGKILL of the gateway: offline after {} ms (keep-alive {} s), online again after {} ms",
        (offline - killed).as_millis(),
        tankerino_mqtt_gateway::client::KEEP_ALIVE.as_secs(),
        (online - killed).as_millis()
    );
    mission.stop()?;
    Ok(())
}

/// `mowers` virtual mowers for `seconds`: (latencies, messages into the
/// broker, messages out to the subscriber).
fn virtual_mowers(broker: &Broker, mowers: usize, seconds: u64) -> (Vec<u64>, u64, u64) {
    let ha = broker.client(
        HA_USER,
        HA_PASSWORD,
        &["tankerino/+/pose", "tankerino/+/state"],
    );
    // The subscription is in place before the first pose.
    std::thread::sleep(Duration::from_millis(500));
    let published = Arc::new(AtomicU64::new(0));
    let names: Vec<String> = (0..mowers).map(|i| format!("v{i}")).collect();
    let mut fleet: Vec<(Relay, MqttClient)> = names
        .iter()
        .map(|id| {
            let settings = Settings::parse(&broker.url(id), id, None).expect("settings");
            let relay = Relay::new(Topics::new(id));
            // Nobody sleeps on these wake-ups: the driver looks every 5 ms.
            let (waker, _wakeup) = wake_pair().expect("wake-up");
            let inbound = relay.topics().inbound().map(str::to_string).to_vec();
            let client = MqttClient::start(&settings, relay.last_will(), inbound, waker)
                .expect("client starts");
            (relay, client)
        })
        .collect();
    let start = Instant::now();
    let since = start + Duration::from_secs(2);
    let end = since + Duration::from_secs(seconds);
    let mut next: Vec<Instant> = (0..mowers)
        .map(|i| start + Duration::from_millis((1000 * i / mowers.max(1)) as u64))
        .collect();
    let mut step = 0u32;
    while Instant::now() < end {
        let now = Instant::now();
        for (i, (relay, client)) in fleet.iter_mut().enumerate() {
            let mut out = Vec::new();
            for event in client.events() {
                if event == ClientEvent::Connected {
                    out.extend(relay.connected(now));
                }
            }
            if now >= next[i] {
                next[i] += Duration::from_secs(1);
                step += 1;
                relay.mission(MissionStatus {
                    autopilot: true,
                    state: MissionState::Running as u8,
                    waypoints_done: step % 100,
                    waypoints_total: 100,
                    ..MissionStatus::default()
                });
                let t = f64::from(step) * 0.01;
                relay.pose(
                    Pose {
                        x: t.cos(),
                        y: t.sin(),
                        seq: step,
                        ..Pose::default()
                    },
                    now,
                    unix_us(),
                );
            }
            out.extend(relay.due(now));
            if now >= since {
                published.fetch_add(out.len() as u64, Ordering::Relaxed);
            }
            client.send(out);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(500));
    let delivered = ha
        .heard()
        .iter()
        .filter(|h| h.at >= since && h.at <= end && !h.retain)
        .count() as u64;
    let lat = latencies(&ha, since);
    for (relay, client) in fleet {
        client.shutdown(relay.last_will(), Duration::from_secs(1));
    }
    (lat, published.load(Ordering::Relaxed), delivered)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: u64 = std::env::args().nth(1).map_or(Ok(30), |s| s.parse())?;
    let mowers: usize = std::env::args().nth(2).map_or(Ok(50), |s| s.parse())?;
    let mut users = vec!["real".to_string()];
    users.extend((0..mowers).map(|i| format!("v{i}")));
    let user_refs: Vec<&str> = users.iter().map(String::as_str).collect();
    let broker = Broker::start(&user_refs);
    println!(
        "mosquitto on 127.0.0.1:{}, {seconds} s per run",
        broker.port
    );
    real_mission(&broker, seconds)?;
    for n in [1, mowers] {
        let (lat, into, out) = virtual_mowers(&broker, n, seconds);
        line(&format!("virtual mowers, {n} at 1 Hz"), lat);
        println!(
            "{:<34} into the broker {:.1} msg/s, out to the subscriber {:.1} msg/s",
            "",
            into as f64 / seconds as f64,
            out as f64 / seconds as f64
        );
    }
    Ok(())
}
