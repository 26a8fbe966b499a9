//! `tankerino service camera` without its camera: the real service process
//! with a device path that does not exist lives on (its heartbeats keep
//! coming, so the supervisor would not count it as failing), says in its
//! log which device is missing, and stops cleanly on SIGTERM; and under
//! `tankerino run` with `[camera]` in `tankerino.toml` the supervisor
//! starts it, the mission has its camera, and the service stays running,
//! never restarted, the robot not stopped. A capture from a real device
//! is not tested: the machines the tests run on have no `/dev/video*` and
//! no `v4l2loopback`.

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{bin, shared, Scratch};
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

/// Waits, event-driven and within 30 s, until three heartbeats of the
/// camera service (from `pid`, where given) came over at least 4 s (past
/// its first retry of the device, every 3 s), while `child` lives on.
fn camera_beats_for(iox: &iceoryx2::config::Config, pid: Option<u32>, child: &mut Child) {
    let node = create_node("camera-test", iox).unwrap();
    let beats = Ports::new(&node).heartbeats().unwrap().receiver().unwrap();
    let waits = waitset().unwrap();
    let _guard = waits.attach_notification(&beats).unwrap();
    let camera = tankerino_ipc_types::service_index("camera").unwrap();
    let mut seen = 0;
    let first = Instant::now();
    let deadline = first + Duration::from_secs(30);
    while seen < 3 || first.elapsed() < Duration::from_secs(4) {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "{seen} heartbeats from the camera service");
        assert!(wait(&waits, Some(left), |_| {}).unwrap());
        beats.clear_wakeups();
        beats
            .take_each(64, |b| {
                if b.service == camera && pid.is_none_or(|p| b.pid == p) {
                    seen += 1;
                }
            })
            .unwrap();
        assert!(child.try_wait().unwrap().is_none(), "the process ended");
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
    // for the supervisor, well past the first retry of the device.
    let iox = tankerino_ipc_types::config_for_instance(Some(&s.instance)).unwrap();
    camera_beats_for(&iox, Some(pid), &mut child.0);
    // The same reason is not said again at every retry.
    while let Ok(line) = lines.try_recv() {
        log.push(line);
    }
    assert_eq!(
        log.iter().filter(|l| says_missing(l)).count(),
        1,
        "{log:#?}"
    );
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

#[test]
fn tankerino_run_with_a_camera_section_runs_the_camera_service_and_it_is_not_failing() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let s = Scratch::new("camrun");
    let device = s.dir.join("video-not-plugged-in");
    let config = s.dir.join("tankerino.toml");
    std::fs::write(
        &config,
        format!(
            "[robot]\nserial_device = \"{}\"\n\n[mission]\ndata_dir = \"{}\"\nmap = \"{}\"\nlisten = \"127.0.0.1:0\"\n\n[camera]\ndevice = \"{}\"\n",
            s.dir.join("no-arduino-yet").display(),
            s.dir.join("data").display(),
            shared().join("maps/gardens/backyard_20x12.yaml").display(),
            device.display()
        ),
    )
    .unwrap();
    let sock_path = s.dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let mut child = Running(
        Command::new(bin())
            .args(["run", "--instance", &s.instance])
            .arg("--config")
            .arg(&config)
            .env("NOTIFY_SOCKET", &sock_path)
            .env("TANKERINO_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("tankerino starts"),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut buf = [0u8; 256];
    loop {
        assert!(Instant::now() < deadline, "no READY=1");
        if let Ok(n) = sock.recv(&mut buf) {
            if buf[..n].starts_with(b"READY=1") {
                break;
            }
        }
    }
    // The robot's mission has the camera, for the localizer too.
    let cfg = tankerino_config::MissionConfig::load(&s.dir.join("data")).unwrap();
    assert!(cfg.camera);
    assert_eq!(cfg.camera_device.as_deref(), Some(device.as_path()));
    let iox = cfg.iox_config().unwrap();
    camera_beats_for(&iox, None, &mut child.0);
    let out = Command::new(bin())
        .args(["status", "--json", "--instance", &s.instance])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let camera = v["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == "camera")
        .unwrap_or_else(|| panic!("no camera service: {v}"));
    assert_eq!(camera["state"], "running", "{v}");
    assert_eq!(camera["restarts"], 0, "{v}");
    assert_eq!(v["safe_stopped"], false, "{v}");
    kill(Pid::from_raw(child.0.id() as i32), Signal::SIGTERM).unwrap();
    let status = child.0.wait().unwrap();
    assert!(status.success(), "{status:?}");
    s.assert_nothing_left();
}
