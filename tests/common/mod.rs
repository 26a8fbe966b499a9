//! What the end-to-end tests share: a mission's own instance and data
//! directory, running the binary, and checking that nothing is left behind;
//! `broker`: a real mosquitto for the MQTT tests and benchmark.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

use serde_json::Value;

pub mod broker;

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_tankerino")
}

/// `tests/gardens/two_lawns.geojson`: two lawns, a bed, a tree and a dock.
pub fn two_lawns() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/gardens/two_lawns.geojson")
        .display()
        .to_string()
}

/// `tankerino sim`'s options of a mission on `garden` with the ideal
/// mower and the exact odometry at 20 times the wall clock, then `extra`.
pub fn ideal_on<'a>(garden: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "--map",
        garden,
        "--noise",
        "ideal",
        "--localizer",
        "odometry",
        "--speed",
        "20",
    ];
    args.extend_from_slice(extra);
    args
}

/// Held while a long mission of the mower's day runs, so that such missions
/// of one test binary run one after another: each runs at 20 times the wall
/// clock and needs the CPU it would have alone (a simulator starved of it
/// falls behind the brain's timers, which a test must not depend on).
pub fn one_long_mission_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LONG: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding it leaves nothing to repair.
    LONG.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

pub fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

/// A mission's own instance name and data directory, removed on drop.
pub struct Scratch {
    /// The iceoryx2 instance name.
    pub instance: String,
    /// The data and report directory.
    pub dir: PathBuf,
}

impl Scratch {
    /// A fresh instance and empty directory.
    pub fn new(tag: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::SeqCst);
        let instance = format!("e2e{}{}{}", tag, std::process::id(), n);
        let dir = std::env::temp_dir().join(format!("tankerino-{instance}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self { instance, dir }
    }

    /// Runs `tankerino sim --until-done` to its end.
    pub fn sim(&self, extra: &[&str]) -> Output {
        self.sim_command(extra).output().expect("tankerino runs")
    }

    /// The `tankerino sim --until-done` command of this mission.
    pub fn sim_command(&self, extra: &[&str]) -> Command {
        let mut c = Command::new(bin());
        c.args([
            "sim",
            "--until-done",
            "--listen",
            "127.0.0.1:0",
            "--instance",
            &self.instance,
        ])
        .arg("--data-dir")
        .arg(&self.dir)
        .arg("--report-dir")
        .arg(&self.dir)
        .args(extra)
        .env("TANKERINO_LOG", "warn");
        c
    }

    /// Starts the mission in the background, its output discarded.
    pub fn spawn_sim(&self, extra: &[&str]) -> std::process::Child {
        self.sim_command(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("tankerino starts")
    }

    /// The pid of a running service of this mission.
    pub fn service_pid(&self, name: &str) -> Option<i32> {
        let needle = format!("service {name} --data-dir {}", self.dir.display());
        std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(&needle) {
                e.file_name().to_string_lossy().parse().ok()
            } else {
                None
            }
        })
    }

    /// Whether any service process of this mission is alive.
    pub fn any_service_alive(&self) -> bool {
        tankerino_ipc_types::SERVICE_NAMES
            .iter()
            .any(|n| self.service_pid(n).is_some())
    }

    /// The mission's report.json.
    pub fn report(&self) -> Value {
        let text =
            std::fs::read_to_string(self.dir.join("report.json")).expect("report.json written");
        serde_json::from_str(&text).expect("report.json is JSON")
    }

    /// Asserts that no process of this mission is left and no iceoryx2
    /// file of its instance remains.
    pub fn assert_nothing_left(&self) {
        let needle = self.dir.to_string_lossy().to_string();
        let mut alive = Vec::new();
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
                if cmd.contains(&needle) && cmd.contains("service") {
                    alive.push(cmd);
                }
            }
        }
        assert!(alive.is_empty(), "processes left: {alive:?}");
        let prefix = format!("iox2_tk_{}_", self.instance);
        let left: Vec<String> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|n| n.starts_with(&prefix))
            .collect();
        assert!(left.is_empty(), "iceoryx2 files left in /dev/shm: {left:?}");
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
        // A mission whose supervisor was killed could not clean up its
        // iceoryx2 files; remove whatever its instance left.
        let prefix = format!("iox2_tk_{}_", self.instance);
        for dir in ["/dev/shm", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&prefix) {
                        let _ = std::fs::remove_dir_all(e.path());
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
    }
}

/// Asserts a successful exit, showing the output otherwise.
pub fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
