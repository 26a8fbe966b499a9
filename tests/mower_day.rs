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

use common::{ideal_on, one_long_mission_at_a_time, two_lawns, Scratch};
use serde_json::Value;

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

    /// `PUT /api/schedule` with `text`: the status and the answer.
    fn put_schedule(&self, text: &str) -> (u16, Value) {
        self.rt.block_on(async {
            let r = self
                .http
                .put(format!("{}/api/schedule", self.base))
                .bearer_auth(&self.token)
                .json(&serde_json::json!({ "schedule": text }))
                .send()
                .await
                .expect("PUT /api/schedule");
            (r.status().as_u16(), r.json().await.expect("JSON"))
        })
    }

    /// `GET /api/schedule`'s windows.
    fn schedule(&self) -> String {
        self.rt.block_on(async {
            let v: Value = self
                .http
                .get(format!("{}/api/schedule", self.base))
                .send()
                .await
                .expect("GET /api/schedule")
                .json()
                .await
                .expect("JSON");
            v["schedule"].as_str().expect("schedule").to_owned()
        })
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

    /// Ends the mission as Ctrl-C does, and waits for it to stop.
    fn stop(self) -> std::process::ExitStatus {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).expect("SIGINT");
        self.wait_exit(Duration::from_secs(60))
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
/// stopped once set down until the owner starts it. The mission time
/// allowed is three times what it takes: a machine short of CPU at 20 times
/// the wall clock trips the dead-man switch and mows slower, and the test
/// is of what the day does, not of how fast.
#[test]
fn a_day_charges_resumes_waits_out_rain_and_stops_for_a_lift() {
    let _alone = one_long_mission_at_a_time();
    let s = Scratch::new("day");
    let garden = two_lawns();
    let live = Live::start(
        &s,
        &ideal_on(
            &garden,
            &[
                "--battery-wh",
                "3",
                "--weather",
                "rain@570s+2m",
                "--dry-minutes",
                "3",
                "--faults",
                "lift@3m+5s",
                "--max-sim-minutes",
                "240",
            ],
        ),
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
    assert!(status.success(), "{status}: {}", s.report());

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

/// Two days of the schedule's calendar in a few simulated minutes: the run
/// starts on Monday at 23:50 with a window that closes at 23:56; the
/// mower goes home at the close, waits docked through midnight for
/// Tuesday's window at 00:04, goes back out to where it stopped and mows
/// both lawns. The report has a Monday and a Tuesday, and the blade never
/// turned outside a window.
#[test]
fn two_days_mow_only_inside_their_windows() {
    let _alone = one_long_mission_at_a_time();
    let s = Scratch::new("days");
    let garden = two_lawns();
    let out = s.sim(&ideal_on(
        &garden,
        &[
            "--days",
            "2",
            "--start-at",
            "mon 23:50",
            "--schedule",
            "mon 23:50-23:56; tue 00:04-23:00",
        ],
    ));
    let r = s.report();
    assert!(out.status.success(), "{}: {r}", out.status);
    assert_eq!(r["completed"], true, "{r}");
    for z in r["zones"].as_array().unwrap() {
        assert!(z["coverage_pct"].as_f64().unwrap() >= 98.5, "{z}: {r}");
    }
    let days = r["days"].as_array().expect("days");
    assert_eq!(days.len(), 2, "a Monday and a Tuesday: {r}");
    let f = |d: &Value, k: &str| d[k].as_f64().unwrap_or_else(|| panic!("{k}: {d}"));
    // Monday's window is six minutes long; the way home is blade off.
    assert!(f(&days[0], "mowing_s") > 60.0, "{r}");
    assert!(f(&days[0], "mowing_s") <= 360.0, "{r}");
    assert!(f(&days[1], "mowing_s") > 60.0, "{r}");
    assert!(
        f(&days[0], "coverage_pct") < f(&days[1], "coverage_pct"),
        "{r}"
    );
    assert_eq!(r["day"]["dockings_made"], r["day"]["dockings_tried"], "{r}");
    assert!(r["day"]["resumes"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["day"]["stranded"], 0, "{r}");
    // The move under way when the window closed ends first: its seconds
    // are all the blade turns outside the windows.
    assert!(f(&r["day"], "mowing_outside_window_s") <= 5.0, "{r}");
    s.assert_nothing_left();
}

/// A power cut while mowing: every process of the brain SIGKILLed at once
/// and the board booted again where the mower stands. The processes that
/// come up take the mission up from what they saved: the same zone, the
/// same place in its plan, little lawn cut twice, nothing lost or run
/// twice, and the lawns finished.
#[test]
fn after_a_power_cut_the_mower_goes_on_where_it_stopped() {
    let _alone = one_long_mission_at_a_time();
    let s = Scratch::new("power");
    let garden = two_lawns();
    let out = s.sim(&ideal_on(
        &garden,
        &[
            "--battery-wh",
            "20",
            "--kill",
            "power@25s",
            "--max-sim-minutes",
            "240",
        ],
    ));
    let r = s.report();
    assert!(out.status.success(), "{}: {r}", out.status);
    assert_eq!(r["completed"], true, "{r}");
    let cuts = r["supervisor"]["power_cuts"]
        .as_array()
        .expect("power_cuts");
    assert_eq!(cuts.len(), 1, "{r}");
    let c = &cuts[0];
    assert!(
        c["zone_before"].as_u64().unwrap() >= 1,
        "cut while mowing a zone: {c}"
    );
    assert_eq!(c["zone_after"], c["zone_before"], "the same zone: {c}");
    let (before, after) = (
        c["waypoints_done_before"].as_i64().unwrap(),
        c["waypoints_done_after"].as_i64().expect("resumed"),
    );
    assert!((before - after).abs() <= 1, "the same lane: {c}");
    assert!(c["double_mowed_m2"].as_f64().unwrap() < 1.0, "{c}");
    // The board booted again: the truth saw the blade start once more
    // after the cut, a resume (the 20 Wh pack is charged only at the end,
    // docked with the lawns mowed).
    assert!(r["day"]["resumes"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["link"]["lost"], 0, "{r}");
    assert_eq!(r["link"]["executed_twice"], 0, "{r}");
    for name in [
        "serial-gateway",
        "localizer",
        "mapper",
        "planner",
        "web-gateway",
    ] {
        assert!(
            r["supervisor"]["restarts"][name].as_u64().unwrap() >= 1,
            "{name} came back: {r}"
        );
    }
    for z in r["zones"].as_array().unwrap() {
        assert!(z["coverage_pct"].as_f64().unwrap() >= 98.5, "{z}: {r}");
    }
    assert_eq!(r["safety"]["collisions"], 0, "{r}");
    s.assert_nothing_left();
}

/// The owner edits the windows through the web API: a bad one is refused
/// with the reason and changes nothing; a good one is saved and the mower,
/// docked outside its windows on a Monday morning, goes out under the new
/// ones.
#[test]
fn the_owner_s_new_windows_are_saved_and_followed() {
    let _alone = one_long_mission_at_a_time();
    let s = Scratch::new("sched");
    let garden = two_lawns();
    let live = Live::start(
        &s,
        &ideal_on(
            &garden,
            &[
                "--schedule",
                "sat 10:00-16:00",
                "--start-at",
                "mon 08:00",
                "--max-sim-minutes",
                "90",
            ],
        ),
    );
    let waiting = live.wait_for("docked until Saturday", Duration::from_secs(60), |s| {
        s["sensors"]["docked"] == true && s["mission"]["day"]["activity"] == "docked"
    });
    let days = waiting["mission"]["day"]["minutes_to_window"]
        .as_u64()
        .unwrap();
    assert!(days > 24 * 60, "the window opens on Saturday: {waiting}");
    assert_eq!(live.schedule(), "sat 10:00-16:00");
    let saved = s.dir.join("state/schedule.json");
    let (status, answer) = live.put_schedule("mon 12:00-09:00");
    assert_eq!(status, 422, "{answer}");
    let why = answer["error"].as_str().unwrap();
    assert!(why.contains("closes before it opens"), "{why}");
    assert_eq!(live.schedule(), "sat 10:00-16:00", "nothing changed");
    assert!(!saved.exists(), "nothing saved");
    let (status, answer) = live.put_schedule("mon-fri 08:00-18:00");
    assert_eq!(status, 200, "{answer}");
    assert_eq!(answer["schedule"], "mon-fri 08:00-18:00");
    assert_eq!(live.schedule(), "mon-fri 08:00-18:00");
    let text = std::fs::read_to_string(&saved).expect("saved");
    assert!(text.contains("08:00-18:00"), "{text}");
    live.wait_for("out under the new windows", Duration::from_secs(60), |s| {
        let a = &s["mission"]["day"]["activity"];
        a == "leaving" || a == "mowing"
    });
    live.stop();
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
