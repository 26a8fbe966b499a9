//! [`run`] as the supervisor sees it: a process of its own that prints one
//! login line on stdout, serves, and stops cleanly on SIGTERM.
//!
//! The test binary runs itself again as the child (selected by an
//! environment variable), so the child is a real process calling `run`.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use tankerino_ipc_types::config_for_instance;
use tankerino_web_gateway::{run, WebConfig, TOKEN_FILE};

use crate::assert_no_iceoryx_leftovers;

const CHILD_DATA: &str = "TANKERINO_WG_TEST_CHILD_DATA";
const CHILD_INSTANCE: &str = "TANKERINO_WG_TEST_CHILD_INSTANCE";

#[test]
fn run_prints_the_login_line_and_stops_on_sigterm() {
    if let (Ok(data), Ok(instance)) = (std::env::var(CHILD_DATA), std::env::var(CHILD_INSTANCE)) {
        // The child: the gateway's main.
        let config = WebConfig {
            listen: "127.0.0.1:0".parse().unwrap(),
            data_dir: data.into(),
            iox_config: config_for_instance(Some(&instance)).unwrap(),
            mode: "arduino".into(),
            map_name: "process-test".into(),
            schedule: None,
        };
        run(config).expect("run ends cleanly on SIGTERM");
        return;
    }

    let data = tempfile::tempdir().unwrap();
    let instance = format!("wgtest-{}-proc", std::process::id());
    let child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "process::run_prints_the_login_line_and_stops_on_sigterm",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_DATA, data.path())
        .env(CHILD_INSTANCE, &instance)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    let stdout = BufReader::new(child.0.stdout.take().unwrap());
    let (lines_tx, lines_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stdout.lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                return;
            }
        }
    });

    let deadline = Instant::now() + Duration::from_secs(20);
    let url = loop {
        let line = lines_rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("the child prints the login line");
        // The test harness of the child may have written "test NAME ... "
        // before it on the same line; the real binary starts the line with it.
        if let Some((_, url)) = line.split_once("dashboard: ") {
            break url.trim().to_owned();
        }
    };
    let token = std::fs::read_to_string(data.path().join(TOKEN_FILE)).unwrap();
    let (base, query_token) = url
        .split_once("/?token=")
        .expect("http://HOST:PORT/?token=TOKEN");
    assert_eq!(query_token, token.trim());
    let port: u16 = base
        .strip_prefix("http://127.0.0.1:")
        .unwrap()
        .parse()
        .unwrap();
    assert_ne!(port, 0, "the chosen port is printed");

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let state: serde_json::Value = runtime.block_on(async {
        reqwest::get(format!("{base}/api/state"))
            .await
            .unwrap()
            .json()
            .await
            .unwrap()
    });
    assert_eq!(state["run_mode"], "arduino");
    assert_eq!(state["map_name"], "process-test");

    kill(Pid::from_raw(child.0.id() as i32), Signal::SIGTERM).unwrap();
    // Asleep on the child's pidfd until it exits, 10 s at most.
    tankerino_supervisor::process::wait_for_exit(&[child.0.id()], Duration::from_secs(10));
    let status = child
        .0
        .try_wait()
        .unwrap()
        .expect("the child stops within 10 s of SIGTERM");
    assert!(status.success(), "run returned Ok: {status}");
    let extra: Vec<String> = lines_rx
        .try_iter()
        .filter(|l| l.starts_with("dashboard: "))
        .collect();
    assert!(extra.is_empty(), "exactly one login line: {extra:?}");

    // The child and its node are gone.
    assert_no_iceoryx_leftovers(&instance, &config_for_instance(Some(&instance)).unwrap());
}

/// Kills the child if the test fails before it ends.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}
