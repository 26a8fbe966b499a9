//! Supervision end to end: services killed or frozen mid-mission come
//! back and the mission completes; the supervisor's own death takes every
//! child with it; a service that crashes at start-up forever stops the
//! robot safely while the rest stays up.

mod common;

use std::time::Duration;

use common::{bin, ok, Scratch};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

#[test]
fn services_killed_mid_mission_are_restarted_and_the_mission_completes() {
    let s = Scratch::new("k");
    let out = s.sim(&[
        "--speed",
        "10",
        "--noise",
        "ideal",
        "--planner",
        "grid",
        "--kill",
        "mapper@8s,planner@16s,serial-gateway@24s,localizer@32s,web-gateway@40s",
    ]);
    ok(&out);
    let r = s.report();
    assert_eq!(r["completed"], true, "{r}");
    assert_eq!(r["supervisor"]["kills_injected"], 5, "{r}");
    // Every restarted service came back and said so.
    assert!(r["supervisor"]["recoveries"].as_u64().unwrap() >= 5, "{r}");
    assert!(
        r["supervisor"]["recovery_ms_max"].as_u64().unwrap() > 0,
        "{r}"
    );
    for name in [
        "mapper",
        "planner",
        "serial-gateway",
        "localizer",
        "web-gateway",
    ] {
        assert!(
            r["supervisor"]["restarts"][name].as_u64().unwrap() >= 1,
            "{name} not restarted: {r}"
        );
    }
    assert_eq!(r["link"]["executed_twice"], 0, "{r}");
    assert!(
        r["coverage"]["coverage_pct"].as_f64().unwrap() > 50.0,
        "{r}"
    );
    s.assert_nothing_left();
}

#[test]
fn a_frozen_service_misses_its_deadline_and_is_restarted() {
    let s = Scratch::new("h");
    let mut child = s.spawn_sim(&["--speed", "10", "--noise", "ideal", "--planner", "grid"]);
    std::thread::sleep(Duration::from_secs(6));
    let pid = s.service_pid("mapper").expect("mapper runs");
    kill(Pid::from_raw(pid), Signal::SIGSTOP).unwrap();
    // The deadline is 1.5 s: well past it, the supervisor has killed it.
    std::thread::sleep(Duration::from_secs(4));
    assert_ne!(
        s.service_pid("mapper"),
        Some(pid),
        "the frozen mapper was not replaced"
    );
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let r = s.report();
    assert_eq!(r["completed"], true, "{r}");
    assert!(r["supervisor"]["hung_killed"].as_u64().unwrap() >= 1, "{r}");
    assert!(
        r["supervisor"]["restarts"]["mapper"].as_u64().unwrap() >= 1,
        "{r}"
    );
    s.assert_nothing_left();
}

#[test]
fn no_child_outlives_the_supervisor() {
    let s = Scratch::new("o");
    let mut child = s.spawn_sim(&["--speed", "10", "--noise", "ideal", "--planner", "grid"]);
    std::thread::sleep(Duration::from_secs(5));
    for name in [
        "simulator",
        "serial-gateway",
        "localizer",
        "mapper",
        "planner",
        "web-gateway",
    ] {
        assert!(s.service_pid(name).is_some(), "{name} runs");
    }
    kill(Pid::from_raw(child.id() as i32), Signal::SIGKILL).unwrap();
    child.wait().unwrap();
    // The parent-death signal takes the children at once; give the kernel a moment.
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    while s.any_service_alive() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!s.any_service_alive(), "a child outlived the supervisor");
}

#[test]
fn a_service_that_crashes_at_start_forever_stops_the_robot_safely() {
    let s = Scratch::new("f");
    let mut child = s.spawn_sim(&["--speed", "10", "--noise", "ideal", "--planner", "grid"]);
    std::thread::sleep(Duration::from_secs(6));
    // Damage the planner's command-ID reservation on disk: it cannot start
    // without knowing which IDs are used, so every start fails.
    std::fs::write(s.dir.join("state/command-ids"), "not a number").unwrap();
    let planner = s.service_pid("planner").expect("planner runs");
    kill(Pid::from_raw(planner), Signal::SIGKILL).unwrap();
    // Five restarts within the intensity window (the first at once, then
    // after 0.1, 0.2, 0.4 and 0.8 s), then the sixth death makes it failing.
    let deadline = std::time::Instant::now() + Duration::from_secs(15);
    let status = loop {
        let out = std::process::Command::new(bin())
            .args(["status", "--json", "--instance", &s.instance])
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        if v["safe_stopped"] == true || std::time::Instant::now() > deadline {
            break v;
        }
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_eq!(status["safe_stopped"], true, "{status}");
    let services = status["services"].as_array().unwrap();
    for svc in services {
        if svc["name"] != "planner" {
            assert_eq!(svc["state"], "running", "{status}");
        }
    }
    let planner = services.iter().find(|s| s["name"] == "planner").unwrap();
    assert!(planner["restarts"].as_u64().unwrap() >= 5, "{status}");
    assert!(
        planner["last_exit"].as_str().unwrap().contains("code 1"),
        "{status}"
    );
    // The firmware ran the supervisor's stop (IDs from 2^62 up).
    std::thread::sleep(Duration::from_secs(1));
    let log = std::fs::read_to_string(s.dir.join("state/executions.log")).unwrap();
    assert!(
        log.lines().any(|l| l
            .split_whitespace()
            .nth(1)
            .and_then(|id| id.parse::<u64>().ok())
            .is_some_and(|id| id >= 1 << 62)),
        "no safe stop executed"
    );
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "an unfinished mission exits 1");
    let r = s.report();
    assert_eq!(r["completed"], false);
    assert_eq!(r["supervisor"]["safe_stopped"], true, "{r}");
    s.assert_nothing_left();
}

/// The chaos run: a random service SIGKILLed every 5 s through a whole
/// mission, beside the same mission without kills (the ideal mower with
/// odometry, so that the two differ only by the kills). Nothing is lost or
/// run twice, and the kills cost at most one point of coverage.
#[test]
fn random_kills_every_five_seconds_lose_nothing_and_cost_no_coverage() {
    let map = common::shared().join("maps/gardens/geometric_garden_12x16.yaml");
    let map = map.to_str().unwrap();
    let args = [
        "--map",
        map,
        "--seed",
        "1",
        "--speed",
        "10",
        "--noise",
        "ideal",
        "--localizer",
        "odometry",
        "--planner",
        "grid",
        "--max-sim-minutes",
        "120",
    ];
    let calm = Scratch::new("kc");
    let killed = Scratch::new("kk");
    // Both missions at once: the same garden, seed and speed.
    let calm_run = calm.spawn_sim(&args);
    let mut with_kills: Vec<&str> = args.to_vec();
    with_kills.extend(["--kill", "every=5s"]);
    let killed_run = killed.spawn_sim(&with_kills);
    for (mut run, s) in [(calm_run, &calm), (killed_run, &killed)] {
        let status = run.wait().unwrap();
        assert!(status.success(), "{status:?}: {}", s.report());
    }
    let (a, b) = (calm.report(), killed.report());
    assert_eq!(b["completed"], true, "{b}");
    assert!(
        b["supervisor"]["kills_injected"].as_u64().unwrap() >= 50,
        "{b}"
    );
    assert_eq!(b["link"]["lost"], 0, "{b}");
    assert_eq!(b["link"]["executed_twice"], 0, "{b}");
    let (ca, cb) = (
        a["coverage"]["coverage_pct"].as_f64().unwrap(),
        b["coverage"]["coverage_pct"].as_f64().unwrap(),
    );
    println!(
        "chaos: coverage {ca:.2} % without kills, {cb:.2} % with; link {}; supervisor {}",
        b["link"], b["supervisor"]
    );
    assert!(
        (ca - cb).abs() <= 1.0,
        "coverage {ca:.2} without kills, {cb:.2} with"
    );
    calm.assert_nothing_left();
    killed.assert_nothing_left();
}
