//! Chaos tests of whole missions: faults injected on the real serial line
//! (a pty between the real simulator and the real gateway), a board reset
//! in the middle of a move, and a gateway frozen with SIGSTOP. Each checks
//! the link's invariants from the report's history check: no command
//! executed twice, none reported done without running, none lost, and the
//! mission still completes.

mod common;

use common::{ok, Scratch};

fn assert_link_invariants(r: &serde_json::Value) {
    let link = &r["link"];
    assert_eq!(r["completed"], true, "mission did not complete: {r}");
    assert_eq!(link["executed_twice"], 0, "{r}");
    assert_eq!(link["done_not_executed"], 0, "{r}");
    assert_eq!(link["lost"], 0, "{r}");
    assert!(link["commands"].as_u64().unwrap() > 50, "{r}");
}

fn chaos(faults: &str) -> serde_json::Value {
    let s = Scratch::new("c");
    let out = s.sim(&[
        "--speed",
        "10",
        "--noise",
        "ideal",
        "--planner",
        "grid",
        "--faults",
        faults,
    ]);
    ok(&out);
    let r = s.report();
    assert_link_invariants(&r);
    s.assert_nothing_left();
    r
}

#[test]
fn commands_to_the_robot_dropped() {
    let r = chaos("to_robot.drop=0.3");
    assert!(r["link"]["retransmits"].as_u64().unwrap() > 10, "{r}");
    assert!(r["link"]["faults_injected"].as_u64().unwrap() > 10, "{r}");
}

#[test]
fn answers_to_the_host_dropped() {
    let r = chaos("to_host.drop=0.3");
    assert!(r["link"]["retransmits"].as_u64().unwrap() > 10, "{r}");
    // Repeats of commands that already ran are answered from the cache.
    assert!(
        r["link"]["duplicates_suppressed"].as_u64().unwrap() > 0,
        "{r}"
    );
}

#[test]
fn frames_duplicated_and_reordered() {
    let r = chaos("dup=0.2,reorder=0.2");
    assert!(
        r["link"]["duplicates_suppressed"].as_u64().unwrap() > 0,
        "{r}"
    );
}

#[test]
fn frames_corrupted() {
    let r = chaos("corrupt=0.01,split=0.1,stray=0.01");
    assert!(
        r["link"]["naks"].as_u64().unwrap() > 0 || r["link"]["bad_frames"].as_u64().unwrap() > 0,
        "{r}"
    );
}

#[test]
fn board_reset_in_the_middle_of_a_move() {
    // At 60 s the robot is mid-mission: a move is running or about to,
    // and on a lane the next step may wait behind it on the board.
    let r = chaos("reset@60s");
    assert_eq!(r["link"]["board_resets"], 1, "{r}");
    assert!(r["link"]["indeterminate"].as_u64().unwrap() <= 2, "{r}");
}

#[test]
fn frozen_gateway_trips_the_dead_man_switch_in_time() {
    let s = Scratch::new("z");
    let mut child = s.spawn_sim(&["--speed", "10", "--noise", "ideal", "--planner", "grid"]);
    // Let the robot get going, then freeze the gateway for 2 s of wall time
    // (20 s of simulated time at speed 10).
    std::thread::sleep(std::time::Duration::from_secs(8));
    let pid = s.service_pid("serial-gateway").expect("gateway runs");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGSTOP,
    )
    .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(2));
    // The supervisor may have killed and replaced the frozen gateway after
    // its heartbeat deadline (1.5 s); then there is nothing to continue.
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGCONT,
    );
    let status = child.wait().unwrap();
    assert!(status.success(), "sim exited {status:?}");
    let r = s.report();
    assert_link_invariants(&r);
    let link = &r["link"];
    assert!(link["deadman_trips"].as_u64().unwrap() >= 1, "{r}");
    // 500 ms without a host frame, plus at most one 10 ms control period.
    assert!(
        link["deadman_latency_max_ms"].as_u64().unwrap() <= 510,
        "{r}"
    );
    s.assert_nothing_left();
}
