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

/// The allotment garden with `edit` applied to its JSON.
fn allotment_with(edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut g: Value =
        serde_json::from_slice(&std::fs::read(shared_garden("allotment_14x10.geojson")).unwrap())
            .unwrap();
    edit(&mut g);
    serde_json::to_vec_pretty(&g).unwrap()
}

/// A polygon feature of `kind` called `name`.
fn polygon(kind: &str, name: &str, ring: &[[f64; 2]]) -> Value {
    json!({"type": "Feature", "properties": {"kind": kind, "name": name},
           "geometry": {"type": "Polygon", "coordinates": [ring]}})
}

/// Every file under `dir`, relative, sorted, with its contents.
fn tree(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string() + "/",
                    vec![],
                ));
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

impl Harness {
    async fn put(&self, path: &str, body: Vec<u8>, token: Option<&str>) -> reqwest::Response {
        let mut request = self
            .http
            .put(self.url(path))
            .header("content-type", "application/geo+json")
            .body(body);
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        request.send().await.unwrap()
    }

    async fn put_json(&self, path: &str, body: Value, token: Option<&str>) -> reqwest::Response {
        let mut request = self.http.put(self.url(path)).json(&body);
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        request.send().await.unwrap()
    }
}

async fn refusal(r: reqwest::Response) -> (StatusCode, String) {
    let status = r.status();
    let body: Value = r.json().await.unwrap();
    (
        status,
        body["error"].as_str().unwrap_or_default().to_owned(),
    )
}

#[tokio::test]
async fn gardens_are_checked_saved_read_back_and_refused_cleanly() {
    let h = Harness::start().await;
    let t = Some(h.token.as_str());
    let maps = h.data.path().join(tankerino_web_gateway::MAPS_DIR);
    let text = std::fs::read(shared_garden("allotment_14x10.geojson")).unwrap();

    // Without the token nothing is saved.
    let wrong = "0".repeat(64);
    for token in [None, Some(wrong.as_str())] {
        let r = h.put("/api/gardens/allot", text.clone(), token).await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
        let r = h
            .put_json(
                "/api/gardens/allot/zones",
                json!({"zones": ["lawn"]}),
                token,
            )
            .await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    }
    assert!(tree(&maps).is_empty(), "nothing saved: {:?}", tree(&maps));

    // Saved as sent, read back, listed as a garden.
    let r = h.put("/api/gardens/allot", text.clone(), t).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let saved: Value = r.json().await.unwrap();
    assert_eq!(saved["name"], "allot");
    assert_eq!(saved["zones"], json!(["lawn"]));
    assert_eq!(saved["no_go_areas"], 3);
    let file = maps.join("allot").join(tankerino_web_gateway::GARDEN_FILE);
    assert_eq!(std::fs::read(&file).unwrap(), text);
    let r = h
        .http
        .get(h.url("/api/gardens/allot"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "application/geo+json");
    assert_eq!(&r.bytes().await.unwrap()[..], &text[..]);
    let list: Value = h
        .http
        .get(h.url("/api/maps"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(list["maps"][0]["kind"], "garden", "{list}");
    assert_eq!(list["maps"][0]["name"], "allot");
    assert_eq!(list["maps"][0]["mow"], json!(["lawn"]));

    // Saved again under its name: replaced (200).
    let with_bed = allotment_with(|g| {
        g["features"].as_array_mut().unwrap().push(polygon(
            "no_go",
            "bed 4",
            &[
                [11.0, 1.0],
                [12.5, 1.0],
                [12.5, 3.0],
                [11.0, 3.0],
                [11.0, 1.0],
            ],
        ));
    });
    let r = h.put("/api/gardens/allot", with_bed.clone(), t).await;
    assert_eq!(r.status(), StatusCode::OK);
    let saved: Value = r.json().await.unwrap();
    assert_eq!(saved["no_go_areas"], 4);
    assert_eq!(std::fs::read(&file).unwrap(), with_bed);

    // Each bad garden: a 4xx naming the feature, nothing written, under a
    // new name or over the saved garden.
    let add = |feature: Value| {
        allotment_with(move |g| g["features"].as_array_mut().unwrap().push(feature))
    };
    let bow_tie = add(polygon(
        "no_go",
        "bow tie",
        &[
            [11.0, 1.0],
            [12.5, 3.0],
            [12.5, 1.0],
            [11.0, 3.0],
            [11.0, 1.0],
        ],
    ));
    let overlapping = add(polygon(
        "zone",
        "meadow",
        &[
            [13.0, 0.0],
            [20.0, 0.0],
            [20.0, 5.0],
            [13.0, 5.0],
            [13.0, 0.0],
        ],
    ));
    let duplicate = allotment_with(|g| g["features"][2]["properties"]["name"] = json!("bed 1"));
    let covering = add(polygon(
        "no_go",
        "flood",
        &[
            [-1.0, -1.0],
            [15.0, -1.0],
            [15.0, 11.0],
            [-1.0, 11.0],
            [-1.0, -1.0],
        ],
    ));
    let not_numbers = add(
        json!({"type": "Feature", "properties": {"kind": "no_go", "name": "words"},
        "geometry": {"type": "Polygon", "coordinates": [[["11", "1"], [12, 1], [12, 2], ["11", "1"]]]}}),
    );
    let mut too_big = text.clone();
    too_big.resize(tankerino_web_gateway::GARDEN_BODY_LIMIT + 1, b' ');
    let cases: Vec<(&str, Vec<u8>, StatusCode, &[&str])> = vec![
        (
            "self-intersecting",
            bow_tie,
            StatusCode::UNPROCESSABLE_ENTITY,
            &["no_go `bow tie`", "valid polygon"],
        ),
        (
            "overlapping zones",
            overlapping,
            StatusCode::UNPROCESSABLE_ENTITY,
            &["`lawn`", "`meadow`", "overlap"],
        ),
        (
            "duplicate names",
            duplicate,
            StatusCode::UNPROCESSABLE_ENTITY,
            &["`bed 1`"],
        ),
        (
            "a no-go covering a zone",
            covering,
            StatusCode::UNPROCESSABLE_ENTITY,
            &["zone `lawn`", "covered"],
        ),
        (
            "not numbers",
            not_numbers,
            StatusCode::UNPROCESSABLE_ENTITY,
            &["not a GeoJSON garden", "\"11\""],
        ),
        (
            "over the limit",
            too_big,
            StatusCode::PAYLOAD_TOO_LARGE,
            &["garden file", "4194304"],
        ),
        (
            "not JSON",
            b"{\"type\": \"FeatureColl".to_vec(),
            StatusCode::UNPROCESSABLE_ENTITY,
            &["not a GeoJSON garden"],
        ),
    ];
    let before = tree(&maps);
    for (what, body, status, words) in cases {
        for name in ["fresh", "allot"] {
            let (got, e) = refusal(
                h.put(&format!("/api/gardens/{name}"), body.clone(), t)
                    .await,
            )
            .await;
            assert_eq!(got, status, "{what} as {name}: {e}");
            for w in words {
                assert!(e.contains(w), "{what} as {name}: {e:?} lacks {w:?}");
            }
            assert_eq!(tree(&maps), before, "{what} as {name}: nothing written");
        }
    }
    // A bad name, and the name of a raster map.
    for (name, status, word) in [
        ("bad%20name", StatusCode::UNPROCESSABLE_ENTITY, "name"),
        (".hidden", StatusCode::UNPROCESSABLE_ENTITY, "name"),
        (&"x".repeat(41), StatusCode::UNPROCESSABLE_ENTITY, "name"),
    ] {
        let (got, e) = refusal(
            h.put(&format!("/api/gardens/{name}"), text.clone(), t)
                .await,
        )
        .await;
        assert_eq!(got, status, "{name}: {e}");
        assert!(e.contains(word), "{name}: {e}");
    }
    let r = h
        .post(
            "/api/maps/create",
            json!({"name": "raster", "width_m": 1.0, "height_m": 1.0}),
            t,
        )
        .await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let before = tree(&maps);
    let (got, e) = refusal(h.put("/api/gardens/raster", text.clone(), t).await).await;
    assert_eq!(got, StatusCode::CONFLICT, "{e}");
    assert!(e.contains("raster"), "{e}");
    let r = h
        .post(
            "/api/maps/create",
            json!({"name": "allot", "width_m": 1.0, "height_m": 1.0}),
            t,
        )
        .await;
    assert_eq!(
        r.status(),
        StatusCode::CONFLICT,
        "a map never takes a garden's name"
    );
    assert_eq!(tree(&maps), before);
    let r = h
        .http
        .get(h.url("/api/gardens/raster"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    let r = h.http.get(h.url("/api/gardens/nope")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    h.finish().await;
}

#[tokio::test]
async fn the_owner_picks_the_zones_to_mow_beside_the_garden() {
    let h = Harness::start().await;
    let t = Some(h.token.as_str());
    let maps = h.data.path().join(tankerino_web_gateway::MAPS_DIR);
    let text = std::fs::read(shared_garden("front_back_16x20.geojson")).unwrap();
    let r = h.put("/api/gardens/home", text, t).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let pick: Value = h
        .http
        .get(h.url("/api/gardens/home/zones"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(
        pick,
        json!({"zones": ["front", "back"], "mow": ["front", "back"], "picked": false})
    );

    let r = h
        .put_json(
            "/api/gardens/home/zones",
            json!({"zones": ["back", "front"]}),
            t,
        )
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let pick: Value = r.json().await.unwrap();
    assert_eq!(
        pick["mow"],
        json!(["back", "front"]),
        "in the owner's order"
    );
    assert_eq!(pick["picked"], true);
    let file = maps.join("home").join(tankerino_web_gateway::ZONES_FILE);
    let saved: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    assert_eq!(saved, json!(["back", "front"]));

    let before = tree(&maps);
    for (body, status, word) in [
        (
            json!({"zones": ["pond"]}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "`pond`",
        ),
        (
            json!({"zones": []}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "at least one",
        ),
        (
            json!({"zones": ["back", "back"]}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "twice",
        ),
        (
            json!({"zones": "back"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "zones",
        ),
        (
            json!({"zones": ["back"], "extra": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "extra",
        ),
    ] {
        let (got, e) = refusal(h.put_json("/api/gardens/home/zones", body.clone(), t).await).await;
        assert_eq!(got, status, "{body}: {e}");
        assert!(e.contains(word), "{body}: {e}");
    }
    let (got, e) = refusal(
        h.put_json("/api/gardens/none/zones", json!({"zones": ["back"]}), t)
            .await,
    )
    .await;
    assert_eq!(got, StatusCode::NOT_FOUND, "{e}");
    assert_eq!(tree(&maps), before, "nothing written");
    let list: Value = h
        .http
        .get(h.url("/api/maps"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(list["maps"][0]["mow"], json!(["back", "front"]));
    assert_eq!(list["maps"][0]["picked"], true);
    h.finish().await;
}

#[tokio::test]
async fn a_garden_body_over_the_limit_without_a_length_is_cut_with_the_garden_message() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let h = Harness::start().await;
    let addr = h.base.trim_start_matches("http://").to_owned();
    let mut stream = tokio::net::TcpStream::connect(&addr).await.unwrap();
    let head = format!(
        "PUT /api/gardens/big HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {}\r\n\
         Content-Type: application/geo+json\r\nTransfer-Encoding: chunked\r\n\r\n",
        h.token
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    let chunk = vec![b' '; 256 << 10];
    let mut sent = 0;
    // The server may answer and close before the whole body is sent.
    while sent <= tankerino_web_gateway::GARDEN_BODY_LIMIT {
        let mut frame = format!("{:x}\r\n", chunk.len()).into_bytes();
        frame.extend_from_slice(&chunk);
        frame.extend_from_slice(b"\r\n");
        if stream.write_all(&frame).await.is_err() {
            break;
        }
        sent += chunk.len();
    }
    let _ = stream.write_all(b"0\r\n\r\n").await;
    let mut answer = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(10), async {
        let mut buf = [0u8; 4096];
        loop {
            match stream.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    answer.extend_from_slice(&buf[..n]);
                    if answer.windows(4).any(|w| w == b"\r\n\r\n") && answer.ends_with(b"}") {
                        break;
                    }
                }
            }
        }
    })
    .await;
    assert!(read.is_ok(), "the answer came");
    let answer = String::from_utf8_lossy(&answer).into_owned();
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(
        answer.contains("the garden file is more than the 4194304 bytes"),
        "{answer}"
    );
    assert!(
        tree(&h.data.path().join(tankerino_web_gateway::MAPS_DIR)).is_empty(),
        "nothing saved"
    );
    h.finish().await;
}
