//! The camera's path end to end: the simulator renders what the robot's
//! camera sees of an owner's garden into iceoryx2 samples, the localizer
//! reads the frames, publishes the lawn edges its detector finds and
//! weighs them against the zones' outlines; this test reads both topics
//! from a process of its own, as any other subscriber would.

mod common;

use std::time::{Duration, Instant};

use common::{shared, Scratch};
use tankerino_ipc_types::open::{config_for_instance, create_node};
use tankerino_ipc_types::{frame_format, EdgeKind, Ports};

#[test]
fn frames_cross_iceoryx2_and_their_lawn_edges_hold_the_pose_on_open_edges() {
    let s = Scratch::new("cam");
    let garden = shared().join("maps/zoned/allotment_14x10.geojson");
    let mut child = s.spawn_sim(&[
        "--map",
        garden.to_str().unwrap(),
        "--camera",
        "--noise",
        "realistic",
        "--seed",
        "2",
        "--speed",
        "10",
        "--max-sim-minutes",
        "1.5",
    ]);
    let config = config_for_instance(Some(&s.instance)).unwrap();
    let (mut frame_ok, mut edges_seen, mut edge_kinds) = (false, false, [0u32; 3]);
    {
        let node = create_node("camera-probe", &config).unwrap();
        let ports = Ports::new(&node);
        let frames = ports.camera_frames().unwrap().receiver().unwrap();
        let edges = ports.lawn_edges().unwrap().receiver().unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline && !(frame_ok && edges_seen) {
            if let Ok(Some(f)) = frames.receive() {
                let h = *f.user_header();
                frame_ok = h.width == 320
                    && h.height == 240
                    && h.format == frame_format::RGB24
                    && f.payload().len() == 320 * 240 * 3
                    && h.seq > 0;
            }
            while let Ok(Some(e)) = edges.receive() {
                for sample in e.samples() {
                    if let Some(k) = EdgeKind::from_u8(sample.kind) {
                        edge_kinds[k as usize] += 1;
                    }
                }
                edges_seen |= e.count > 0 && e.frame_seq > 0;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let status = child.wait().expect("the mission ends");
    assert!(
        frame_ok,
        "no 320 x 240 RGB frame read off the camera's topic"
    );
    assert!(edges_seen, "no lawn edges read off their topic");
    // On the lawn the detector mostly sees lawn going on.
    assert!(
        edge_kinds[EdgeKind::LawnBeyond as usize] > 0,
        "{edge_kinds:?}"
    );
    // The mission's time ran out before the lawn was mowed: exit 1.
    assert_eq!(status.code(), Some(1));
    let timing: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(s.dir.join("state/localizer-timing.json")).unwrap(),
    )
    .unwrap();
    let cam = &timing["camera"];
    // 90 simulated seconds at 4 frames a second: the localizer reads the
    // newest of those waiting, and weighs nearly every one.
    assert!(cam["weighed"].as_u64().unwrap() > 150, "{timing}");
    assert_eq!(cam["refused"], 0, "{timing}");
    // Without the camera the pose drifts off the open edges within the
    // first minute (the localization benchmark's rows); with it, it holds.
    let r = s.report();
    assert!(
        r["localization"]["max_error_m"].as_f64().unwrap() < 0.25,
        "{r}"
    );
    s.assert_nothing_left();
}
