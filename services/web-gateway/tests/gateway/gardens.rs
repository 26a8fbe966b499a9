//! Gardens: the mission's garden (`GET /api/garden`) and its zones in the
//! state.

use std::path::PathBuf;
use std::time::Duration;

use reqwest::StatusCode;
use serde_json::{json, Value};
use tankerino_ipc_types::open::Ports;
use tankerino_ipc_types::{GroundTruth, ZoneTruth};

use crate::{eventually, Harness};

/// A garden of the development set in `../shared/maps/zoned/`.
fn shared_garden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/maps/zoned")
        .join(name)
}

#[tokio::test]
async fn the_mission_garden_is_served_as_read_and_its_zones_are_in_the_state() {
    // The mission's garden is a copy, so that changing the file afterwards
    // shows that the gateway serves what it read when it started.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("front_back.geojson");
    let original = std::fs::read(shared_garden("front_back_16x20.geojson")).unwrap();
    std::fs::write(&file, &original).unwrap();
    let h = Harness::start_on(file.to_str().unwrap()).await;
    std::fs::write(&file, b"changed").unwrap();

    let r = h.http.get(h.url("/api/garden")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "application/geo+json");
    assert_eq!(&r.bytes().await.unwrap()[..], &original[..]);

    // No truth yet: no zones.
    assert_eq!(h.state().await["zones"], json!([]));
    let node = h.node();
    let ports = Ports::new(&node);
    let truth = ports.ground_truth().unwrap().sender().unwrap();
    let mut t = GroundTruth {
        zone_count: 2,
        ..GroundTruth::default()
    };
    t.zones[0] = ZoneTruth {
        reachable_cells: 400,
        cut_cells: 100,
        edge_cells: 50,
        cut_edge_cells: 5,
        length_m: 31.5,
    };
    t.zones[1] = ZoneTruth {
        reachable_cells: 10,
        cut_cells: 10,
        edge_cells: 4,
        cut_edge_cells: 4,
        length_m: 2.0,
    };
    truth.send_copy(t).unwrap();
    let zones = eventually(Duration::from_secs(3), || async {
        let z = h.state().await["zones"].clone();
        (z != json!([])).then_some(z)
    })
    .await
    .expect("the zones show up");
    let names: Vec<String> = serde_json::from_slice::<Value>(&original).unwrap()["features"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["properties"]["kind"] == "zone")
        .map(|f| f["properties"]["name"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(names.len(), 2, "front_back has two zones");
    assert_eq!(
        zones,
        json!([
            {"name": names[0], "coverage_pct": 25.0, "edge_coverage_pct": 10.0, "length_m": 31.5},
            {"name": names[1], "coverage_pct": 100.0, "edge_coverage_pct": 100.0, "length_m": 2.0},
        ])
    );
    drop(truth);
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn a_raster_mission_has_no_garden_and_no_zones() {
    let h = Harness::start_on("/somewhere/lawn/map.yaml").await;
    let r = h.http.get(h.url("/api/garden")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    let body: Value = r.json().await.unwrap();
    assert!(
        body["error"].as_str().unwrap().contains("not a garden"),
        "{body}"
    );
    // A truth without zones, as the simulator sends on a raster map.
    let node = h.node();
    let ports = Ports::new(&node);
    let truth = ports.ground_truth().unwrap().sender().unwrap();
    truth
        .send_copy(GroundTruth {
            reachable_cells: 10,
            ..GroundTruth::default()
        })
        .unwrap();
    let s = eventually(Duration::from_secs(3), || async {
        let s = h.state().await;
        (!s["truth"].is_null()).then_some(s)
    })
    .await
    .expect("the truth shows up");
    assert_eq!(s["zones"], json!([]));
    drop(truth);
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn a_mission_garden_that_cannot_be_read_is_an_error_naming_no_folder() {
    let dir = tempfile::tempdir().unwrap();
    let gone = dir.path().join("gone.geojson");
    let h = Harness::start_on(gone.to_str().unwrap()).await;
    let r = h.http.get(h.url("/api/garden")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::INTERNAL_SERVER_ERROR);
    let body: Value = r.json().await.unwrap();
    let e = body["error"].as_str().unwrap();
    assert!(e.contains("cannot read the garden"), "{e}");
    assert!(!e.contains(dir.path().to_str().unwrap()), "{e}");
    h.finish().await;
}
