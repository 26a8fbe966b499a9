//! The mower's day end to end, with the real processes: a mission that
//! starts in its dock on `tests/gardens/two_lawns.geojson` with a pack too
//! small to mow it in one go, rain that sends it home and a lift that
//! stops it until the owner starts it again from the web API; and the
//! days that are refused before anything starts.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::Scratch;
use serde_json::Value;

fn two_lawns() -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/gardens/two_lawns.geojson")
        .display()
        .to_string()
}

/// A mission running in the background, and the web API it serves.
struct Live {
    child: Child,
    base: String,
    token: String,
    http: reqwest::Client,
    rt: tokio::runtime::Runtime,
}

impl Live {
    /// Starts `tankerino sim` with `args` and waits for its login link.
    fn start(s: &Scratch, args: &[&str]) -> Self {
        let mut child = s
            .sim_command(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("tankerino starts");
        let stdout = BufReader::new(child.stdout.take().expect("stdout"));
        let (tx, rx) = mpsc::channel();
        // Reads stdout to its end, so the summary is not written into a
        // closed pipe.
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let login = loop {
            let line = rx
                .recv_timeout(Duration::from_secs(60))
                .expect("the sim prints the dashboard's login link");
            if let Some(url) = line.strip_prefix("dashboard: ") {
                break url.trim().to_owned();
            }
        };
        let (base, token) = login
            .split_once("/?token=")
            .expect("HOST:PORT/?token=TOKEN");
        Self {
            child,
            base: base.to_owned(),
            token: token.to_owned(),
            http: reqwest::Client::new(),
            rt: tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap(),
        }
    }

    fn state(&self) -> Value {
        self.rt.block_on(async {
            self.http
                .get(format!("{}/api/state", self.base))
                .bearer_auth(&self.token)
                .send()
                .await
                .expect("GET /api/state")
                .json()
                .await
                .expect("JSON")
        })
    }

    fn autopilot_on(&self) {
        let status = self.rt.block_on(async {
            self.http
                .post(format!("{}/api/autopilot", self.base))
                .bearer_auth(&self.token)
                .json(&serde_json::json!({ "on": true }))
                .send()
                .await
                .expect("POST /api/autopilot")
                .status()
        });
        assert!(status.is_success(), "{status}");
    }

    /// Waits (at most `timeout`) until `what` holds of the state.
    fn wait_for(&self, what: &str, timeout: Duration, holds: impl Fn(&Value) -> bool) -> Value {
        let until = Instant::now() + timeout;
        loop {
            let s = self.state();
            if holds(&s) {
                return s;
            }
            assert!(Instant::now() < until, "never {what}: {s}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits for the mission to end by itself.
    fn wait_exit(mut self, timeout: Duration) -> std::process::ExitStatus {
        let until = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                return status;
            }
            assert!(Instant::now() < until, "the mission did not end");
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Docked at the start, a 3 Wh pack (a fourth of what the lawns take), rain
/// at 9.5 minutes for 2 (in the second bout of mowing) with 3 dry minutes
/// asked for, and the mower lifted
/// at 3 minutes for 5 seconds: it charges and goes out again where it
/// stopped until both lawns are cut, goes home in the rain and waits out
/// the dry time, stops at the lift within a control period and stays
/// stopped once set down until the owner starts it.
#[test]
fn a_day_charges_resumes_waits_out_rain_and_stops_for_a_lift() {
    let s = Scratch::new("day");
    let garden = two_lawns();
    let live = Live::start(
        &s,
        &[
            "--map",
            &garden,
            "--noise",
            "ideal",
            "--localizer",
            "odometry",
            "--speed",
            "20",
            "--battery-wh",
            "3",
            "--weather",
            "rain@570s+2m",
            "--dry-minutes",
            "3",
            "--faults",
            "lift@3m+5s",
            "--max-sim-minutes",
            "90",
        ],
    );
    let first = live.wait_for("the first report", Duration::from_secs(60), |s| {
        s["mission"]["day"].is_object() && s["sensors"].is_object()
    });
    assert_eq!(first["sensors"]["docked"], true, "starts docked: {first}");
    live.wait_for("docked", Duration::from_secs(30), |s| {
        s["mission"]["day"]["activity"] == "docked" || s["mission"]["day"]["activity"] == "charging"
    });
    let lifted = live.wait_for("stopped by the lift", Duration::from_secs(120), |s| {
        s["mission"]["day"]["activity"] == "error"
    });
    assert_eq!(lifted["mission"]["day"]["home_assistant"], "error");
    // Set down again: it stays stopped until the owner says so.
    let down = live.wait_for("set down", Duration::from_secs(30), |s| {
        s["sensors"]["lifted"] == false
    });
    assert_eq!(down["mission"]["day"]["activity"], "error", "{down}");
    live.autopilot_on();
    live.wait_for("mowing again", Duration::from_secs(30), |s| {
        s["mission"]["day"]["activity"] != "error"
    });
    let status = live.wait_exit(Duration::from_secs(900));
    assert!(status.success(), "{status}");

    let r = s.report();
    assert_eq!(r["completed"], true, "{r}");
    for field in ["no_go_violation_m", "outside_m", "blade_on_outside_zone_m"] {
        assert_eq!(r["safety"][field].as_f64(), Some(0.0), "{field}: {r}");
    }
    assert_eq!(r["safety"]["collisions"], 0, "{r}");
    for z in r["zones"].as_array().unwrap() {
        assert!(z["coverage_pct"].as_f64().unwrap() >= 98.5, "{z}: {r}");
    }
    let d = &r["day"];
    let n = |k: &str| d[k].as_u64().unwrap_or_else(|| panic!("{k}: {d}"));
    let f = |k: &str| d[k].as_f64().unwrap_or_else(|| panic!("{k}: {d}"));
    assert!(n("charges") >= 2, "{d}");
    assert!(f("energy_wh") > 2.0 * 3.0, "more than two packs mowed: {d}");
    assert_eq!(n("stranded"), 0, "{d}");
    assert_eq!(n("dockings_made"), n("dockings_tried"), "{d}");
    assert!(n("resumes") >= 2, "{d}");
    assert!(
        f("double_mowed_m2") < n("resumes") as f64,
        "under 1 m2 a resume: {d}"
    );
    assert_eq!(n("lift_stops"), 1, "{d}");
    assert!(f("lift_stop_ms_max") <= 100.0, "{d}");
    assert!(f("charging_s") > 0.0 && f("mowing_s") > 0.0 && f("returning_s") > 0.0);
    // Home for the rain, and out again only after the dry time.
    assert!(f("rain_home_s") > 0.0, "{d}");
    assert!(f("rain_dry_wait_s_min") >= 180.0, "{d}");
    let days = r["days"].as_array().expect("days");
    assert_eq!(days.len(), 1, "{r}");
    s.assert_nothing_left();
}

/// A day that cannot be is refused with exit 2 and one line saying why,
/// before anything is written.
#[test]
fn impossible_days_are_refused_before_the_start() {
    let garden = two_lawns();
    for (args, says) in [
        (
            vec!["--map", &garden, "--dock", "30,30,0"],
            "off the ground",
        ),
        (
            vec!["--map", &garden, "--schedule", "mon 12:00-09:00"],
            "closes before it opens",
        ),
        (
            vec!["--map", &garden, "--battery-wh", "0.02"],
            "cannot take the mower",
        ),
        (vec!["--map", &garden, "--weather", "rain@1h"], "--weather"),
        (vec!["--days", "2"], "needs a dock"),
        (vec!["--map", &garden, "--battery-wh", "0"], "battery"),
    ] {
        let s = Scratch::new("badday");
        let out = s.sim(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(
            !s.dir.join("mission.json").exists() && !s.dir.join("report.json").exists(),
            "{args:?}: nothing written"
        );
    }
}
