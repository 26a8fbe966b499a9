//! `tankerino run`, the mission on the real robot as systemd runs it: the
//! notification protocol (READY, WATCHDOG, STOPPING) over a real datagram
//! socket, the services up while the Arduino is not plugged in yet, and a
//! clean stop on SIGTERM. A bad configuration is refused with exit code 2.

mod common;

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use common::{bin, shared, Scratch};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

fn write_config(s: &Scratch, extra: &str) -> std::path::PathBuf {
    let map = shared().join("maps/gardens/backyard_20x12.yaml");
    let path = s.dir.join("tankerino.toml");
    let text = format!(
        "[robot]\nserial_device = \"{}\"\n\n[mission]\ndata_dir = \"{}\"\nmap = \"{}\"\nlisten = \"127.0.0.1:0\"\n{extra}",
        s.dir.join("no-arduino-yet").display(),
        s.dir.join("data").display(),
        map.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn runs_under_systemd_notification_and_stops_cleanly() {
    let s = Scratch::new("r");
    let config = write_config(&s, "");
    let sock_path = s.dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut child = std::process::Command::new(bin())
        .args(["run", "--instance", &s.instance])
        .arg("--config")
        .arg(&config)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "1000000")
        .env("TANKERINO_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut buf = [0u8; 256];
    while Instant::now() < deadline
        && !(got.iter().any(|m: &String| m.starts_with("READY=1"))
            && got.iter().any(|m| m == "WATCHDOG=1"))
    {
        if let Ok(n) = sock.recv(&mut buf) {
            got.push(String::from_utf8_lossy(&buf[..n]).to_string());
        }
    }
    assert!(got.iter().any(|m| m.starts_with("READY=1")), "{got:?}");
    assert!(got.iter().any(|m| m == "WATCHDOG=1"), "{got:?}");
    // No simulator on the robot; the gateway waits for the Arduino.
    let out = std::process::Command::new(bin())
        .args(["status", "--json", "--instance", &s.instance])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["services"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "serial-gateway",
            "localizer",
            "mapper",
            "planner",
            "web-gateway"
        ]
    );
    for e in v["services"].as_array().unwrap() {
        assert_eq!(e["state"], "running", "{v}");
    }
    kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let mut stopping = false;
    while let Ok(n) = sock.recv(&mut buf) {
        stopping |= &buf[..n] == b"STOPPING=1";
    }
    assert!(stopping, "no STOPPING=1");
    // The mission state stays for the next start.
    assert!(s.dir.join("data/mission.json").exists());
    s.assert_nothing_left();
}

/// `tankerino run --config CONFIG` of a configuration it must refuse: exit
/// code 2; returns what it said on stderr.
fn refused(config: &std::path::Path) -> String {
    let out = std::process::Command::new(bin())
        .arg("run")
        .arg("--config")
        .arg(config)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_bad_configuration_is_refused() {
    let s = Scratch::new("rb");
    let config = write_config(
        &s,
        "\n[supervisor]\nmax_backoff_ms = 1\nbase_backoff_ms = 100\n",
    );
    let err = refused(&config);
    assert!(err.contains("base_backoff_ms"), "{err}");
    // A broker URL that cannot work is refused before anything starts.
    let config = write_config(&s, "\n[mqtt]\nurl = \"http://broker:1883\"\n");
    let err = refused(&config);
    assert!(err.contains("[mqtt]") && err.contains("scheme"), "{err}");
    // A mowing window that closes before it opens, a pack of no energy.
    let config = write_config(
        &s,
        "\n[day]\nbattery_wh = 50\nschedule = \"mon-fri 12:00-09:00\"\n",
    );
    let err = refused(&config);
    assert!(err.contains("closes before it opens"), "{err}");
    let config = write_config(
        &s,
        "\n[day]\nbattery_wh = 0\nschedule = \"mon-fri 09:00-12:00\"\n",
    );
    let err = refused(&config);
    assert!(err.contains("[day]") && err.contains("battery"), "{err}");
    std::fs::write(&config, "[robot]\nserial_device = 3\n").unwrap();
    refused(&config);
    assert!(!s.dir.join("data").exists());
}
