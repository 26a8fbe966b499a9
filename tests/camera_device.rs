//! `tankerino service camera` without its camera: the real service process
//! with a device path that does not exist lives on (its heartbeats keep
//! coming, so the supervisor would not count it as failing), says in its
//! log which device is missing, and stops cleanly on SIGTERM. A capture
//! from a real device is not tested: the machines the tests run on have
//! no `/dev/video*` and no `v4l2loopback`.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{bin, Scratch};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::wake::{wait, waitset};

/// Writes the smallest mission configuration the service reads, naming
/// `device` as the camera.
fn write_mission(s: &Scratch, device: &std::path::Path) {
    let cfg = serde_json::json!({
        "instance": s.instance,
        "data_dir": s.dir,
        "map": tankerino_config::BUILTIN_MAP,
        "planner": "grid",
        "speed": 1.0,
        "seed": 0,
        "noise": "realistic",
        "faults": "",
        "cut_width_m": tankerino_config::CUT_WIDTH_M,
        "listen": "127.0.0.1:0",
        "serial_device": s.dir.join("no-arduino"),
        "autostart": false,
        "mode": "arduino",
        "camera": true,
        "camera_device": device,
    });
    std::fs::write(
        tankerino_config::MissionConfig::path_in(&s.dir),
        serde_json::to_vec_pretty(&cfg).unwrap(),
    )
    .unwrap();
    // The file is the one the services read.
    let read = tankerino_config::MissionConfig::load(&s.dir).unwrap();
    assert_eq!(read.camera_device.as_deref(), Some(device));
}

/// The service's process, killed if the test ends early.
struct Running(std::process::Child);

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

#[test]
fn without_its_device_the_camera_service_lives_on_says_so_and_stops_on_sigterm() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let s = Scratch::new("cam");
    let device = s.dir.join("video-not-plugged-in");
    write_mission(&s, &device);
    let mut child = Running(
        Command::new(bin())
            .args(["service", "camera", "--data-dir"])
            .arg(&s.dir)
            .env("TANKERINO_LOG", "info")
            .env_remove("RUST_LOG")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("tankerino starts"),
    );
    let pid = child.0.id();
    // Its log, line by line, read on a thread so that every wait below
    // has a deadline.
    let (tx, lines) = mpsc::channel::<String>();
    let stderr = child.0.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut log = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    let says_missing = |l: &String| {
        l.contains("ERROR") && l.contains(&*device.to_string_lossy()) && l.contains("missing")
    };
    while !log.iter().any(says_missing) {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "no error naming the device; log: {log:#?}");
        if let Ok(line) = lines.recv_timeout(left) {
            log.push(line);
        }
    }
    // Its heartbeats keep coming after the error: it is alive and well
    // for the supervisor. Three beats from its pid, well past the first
    // retry of the device (every 3 s).
    let iox = tankerino_ipc_types::config_for_instance(Some(&s.instance)).unwrap();
    let node = create_node("camera-test", &iox).unwrap();
    let beats = Ports::new(&node).heartbeats().unwrap().receiver().unwrap();
    let waits = waitset().unwrap();
    let guard = waits.attach_notification(&beats).unwrap();
    let camera = tankerino_ipc_types::service_index("camera").unwrap();
    let mut seen = 0;
    let first = Instant::now();
    let deadline = Instant::now() + Duration::from_secs(30);
    while seen < 3 || first.elapsed() < Duration::from_secs(4) {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "{seen} heartbeats from the camera service");
        assert!(wait(&waits, Some(left), |_| {}).unwrap());
        beats.clear_wakeups();
        beats
            .take_each(64, |b| {
                if b.service == camera && b.pid == pid {
                    seen += 1;
                }
            })
            .unwrap();
        assert!(child.0.try_wait().unwrap().is_none(), "the service ended");
    }
    // The same reason is not said again at every retry.
    while let Ok(line) = lines.try_recv() {
        log.push(line);
    }
    assert_eq!(
        log.iter().filter(|l| says_missing(l)).count(),
        1,
        "{log:#?}"
    );
    drop(guard);
    drop(beats);
    drop(node);
    kill(Pid::from_raw(pid as i32), Signal::SIGTERM).unwrap();
    // Its log ends when it exits: read to the end, within a deadline.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) => log.push(line),
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                panic!("no exit within 20 s of SIGTERM; log: {log:#?}");
            }
        }
    }
    reader.join().unwrap();
    let status = child.0.wait().unwrap();
    assert!(status.success(), "{status:?}; log: {log:#?}");
    assert!(
        log.iter()
            .any(|l| l.contains("camera service stopping") && l.contains("0 published")),
        "{log:#?}"
    );
    // What a supervisor does when its mission ends: the instance's
    // management segment goes once no node of it is alive (nothing is
    // removed while one is), and then nothing of the instance is left.
    tankerino_supervisor::process::remove_instance_files(&iox);
    s.assert_nothing_left();
}
