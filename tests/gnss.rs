//! The RTK receiver's path end to end: the simulator writes the simulated
//! receiver's NMEA sentences on a pseudo-terminal of their own, the
//! localizer reads them through the serialport crate, decodes them and
//! weighs every fix; its counts say what it read and refused.

mod common;

use common::{shared, Scratch};

#[test]
fn a_fitted_receivers_sentences_cross_a_serial_line_and_every_fix_is_weighed() {
    let s = Scratch::new("gnss");
    let garden = shared().join("maps/gardens/backyard_20x12.yaml");
    let out = s.sim(&[
        "--map",
        garden.to_str().unwrap(),
        "--gnss",
        "--noise",
        "realistic",
        "--seed",
        "2",
        "--speed",
        "10",
        "--max-sim-minutes",
        "1.5",
    ]);
    // The time ran out before the lawn was mowed: exit 1.
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let timing: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(s.dir.join("state/localizer-timing.json")).unwrap(),
    )
    .unwrap();
    let g = &timing["gnss"];
    // 5 epochs a second for 90 simulated seconds, less the time before
    // the localizer opened the line and the dropouts beside the walls.
    let fixes = g["fixes"].as_u64().unwrap();
    assert!(fixes > 300, "{timing}");
    assert_eq!(g["weighed"], g["fixes"], "{timing}");
    for refused in ["bad_checksum", "malformed", "not_ascii", "too_long"] {
        assert_eq!(g[refused], 0, "{refused}: {timing}");
    }
    let r = s.report();
    assert!(
        r["localization"]["max_error_m"].as_f64().unwrap() < 0.25,
        "{r}"
    );
    s.assert_nothing_left();
}
