//! Saved maps (create, check, upload, save the built map), the map layers,
//! the mission record (history, trajectory, command counts) and the report,
//! end to end; and the live push's rate.

use std::time::{Duration, Instant};

use futures_util::StreamExt;
use reqwest::multipart::{Form, Part};
use reqwest::StatusCode;
use serde_json::{json, Value};
use tankerino_ipc_types::open::Ports;
use tankerino_ipc_types::{cell_bits, CommandKind, CommandRequest, Pose, TileHeader};
use tankerino_report::{report_html, Report, ReportData};
use tankerino_web_gateway::{start, MAPS_DIR, MAX_UPLOAD_FILE, UPLOAD_BODY_LIMIT};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

use crate::{eventually, web_config, Harness};

/// A grayscale PNG, rows top-down.
fn gray_png(w: u32, h: u32, pixels: &[u8]) -> Vec<u8> {
    tankerino_map::encode_gray8(w, h, pixels).unwrap()
}

/// Width and height of a PNG.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes.to_vec()));
    let reader = decoder.read_info().unwrap();
    (reader.info().width, reader.info().height)
}

impl Harness {
    async fn post_form(&self, path: &str, form: Form, token: Option<&str>) -> reqwest::Response {
        let mut request = self.http.post(self.url(path)).multipart(form);
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        request.send().await.unwrap()
    }

    async fn map_names(&self) -> Vec<String> {
        let list: Value = self
            .http
            .get(self.url("/api/maps"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        list["maps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["name"].as_str().unwrap().to_owned())
            .collect()
    }
}

fn png_form(name: &str, png: Vec<u8>) -> Form {
    Form::new()
        .text("name", name.to_owned())
        .text("resolution_cm", "5")
        .part("map", Part::bytes(png).file_name("lawn.png"))
}

async fn error_of(r: reqwest::Response, status: StatusCode) -> String {
    assert_eq!(r.status(), status);
    let body: Value = r.json().await.unwrap();
    body["error"].as_str().unwrap().to_owned()
}

#[tokio::test]
async fn maps_are_created_checked_uploaded_and_refused_cleanly() {
    let h = Harness::start().await;
    let t = Some(h.token.as_str());
    assert!(h.map_names().await.is_empty());
    let create = json!({"name": "home", "width_m": 3.0, "height_m": 2.0});

    // Without the token nothing is saved.
    let wrong = "0".repeat(64);
    for token in [None, Some(wrong.as_str())] {
        let r = h.post("/api/maps/create", create.clone(), token).await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
        let r = h
            .post_form(
                "/api/maps/upload",
                png_form("up", gray_png(1, 1, &[255])),
                token,
            )
            .await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    }
    assert!(h.map_names().await.is_empty());

    // Create: 3 m x 2 m at the default 10 cm.
    let r = h.post("/api/maps/create", create.clone(), t).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let m: Value = r.json().await.unwrap();
    assert_eq!(
        (m["width"].as_u64(), m["height"].as_u64()),
        (Some(30), Some(20))
    );
    assert_eq!(m["free_cells"], 600);
    assert_eq!(m["source"], "created");
    let saved = h.data.path().join(MAPS_DIR).join("home").join("map.yaml");
    let loaded =
        tankerino_map::load_map(&saved, 0.1, &tankerino_map::LoadLimits::default()).unwrap();
    assert_eq!((loaded.width(), loaded.height()), (30, 20));
    let image = h
        .http
        .get(h.url("/api/maps/home/image.png"))
        .send()
        .await
        .unwrap();
    assert_eq!(image.status(), StatusCode::OK);
    assert_eq!(png_size(&image.bytes().await.unwrap()), (30, 20));

    // Refusals of create.
    let e = error_of(
        h.post("/api/maps/create", create.clone(), t).await,
        StatusCode::CONFLICT,
    )
    .await;
    assert!(e.contains("exists"), "{e}");
    for (body, status) in [
        (
            json!({"name": "../x", "width_m": 1, "height_m": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            json!({"name": "x", "width_m": -1, "height_m": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            json!({"name": "x", "width_m": 1, "height_m": 1, "resolution_cm": 0}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            json!({"name": "x", "width_m": 1000, "height_m": 1000, "resolution_cm": 1}),
            StatusCode::PAYLOAD_TOO_LARGE,
        ),
        (
            json!({"name": "x", "width_m": 1, "height_m": 1, "extra": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
    ] {
        let r = h.post("/api/maps/create", body.clone(), t).await;
        assert_eq!(r.status(), status, "{body}");
    }

    // Check: a preview, nothing saved.
    let lawn = gray_png(4, 2, &[255, 255, 0, 255, 255, 128, 255, 255]);
    let r = h
        .post_form("/api/maps/check", png_form("lawn", lawn.clone()), t)
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let checked: Value = r.json().await.unwrap();
    assert!(checked["preview"]
        .as_str()
        .unwrap()
        .starts_with("data:image/png;base64,"));
    assert_eq!(checked["map"]["occupied_cells"], 1);
    assert_eq!(checked["map"]["unknown_cells"], 1);
    assert_eq!(checked["map"]["resolution_m"], 0.05);
    assert_eq!(h.map_names().await, ["home"]);

    // Upload a PNG, then a YAML with its image.
    let r = h
        .post_form("/api/maps/upload", png_form("lawn", lawn.clone()), t)
        .await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let yaml = "image: whatever.png\nresolution: 0.2\norigin: [1.5, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    let form = Form::new()
        .text("name", "ros")
        .part(
            "map",
            Part::bytes(yaml.as_bytes().to_vec()).file_name("ros.yaml"),
        )
        .part("image", Part::bytes(lawn.clone()).file_name("whatever.png"));
    let r = h.post_form("/api/maps/upload", form, t).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let ros: Value = r.json().await.unwrap();
    assert_eq!(ros["map"]["origin"], json!([1.5, -2.0]));
    assert_eq!(ros["map"]["resolution_m"], 0.2);
    assert_eq!(h.map_names().await, ["home", "lawn", "ros"]);

    // Malformed, oversized and hostile uploads change nothing.
    let mut truncated = lawn.clone();
    truncated.truncate(40);
    let huge_header = {
        // A valid PNG whose header claims 20000 x 20000 pixels.
        let mut p = lawn.clone();
        p[16..20].copy_from_slice(&20_000u32.to_be_bytes());
        p[20..24].copy_from_slice(&20_000u32.to_be_bytes());
        let crc = crc32(&p[12..29]);
        p[29..33].copy_from_slice(&crc.to_be_bytes());
        p
    };
    let refused: Vec<(Form, StatusCode)> = vec![
        (png_form("bad", truncated), StatusCode::UNPROCESSABLE_ENTITY),
        (
            png_form("bad", b"not an image at all".to_vec()),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            png_form("bad", gray_png(2, 2, &[0; 4])),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (png_form("bad", huge_header), StatusCode::PAYLOAD_TOO_LARGE),
        (
            png_form("bad", vec![0x89; MAX_UPLOAD_FILE as usize + 1]),
            StatusCode::PAYLOAD_TOO_LARGE,
        ),
        (png_form("lawn", lawn.clone()), StatusCode::CONFLICT),
        (
            png_form("no/slash", lawn.clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            Form::new().text("name", "bad").part(
                "map",
                Part::bytes(yaml.as_bytes().to_vec()).file_name("x.yaml"),
            ),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            Form::new().text("name", "bad"),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            png_form("bad", lawn.clone()).text("surprise", "1"),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
    ];
    for (i, (form, status)) in refused.into_iter().enumerate() {
        let r = h.post_form("/api/maps/upload", form, t).await;
        assert_eq!(r.status(), status, "refusal {i}");
        assert!(r.json::<Value>().await.unwrap()["error"].is_string());
    }
    // Not multipart at all; a declared body over the upload limit.
    let r = h
        .http
        .post(h.url("/api/maps/upload"))
        .bearer_auth(&h.token)
        .header("content-type", "image/png")
        .body(lawn.clone())
        .send()
        .await
        .unwrap();
    assert!(r.status().is_client_error(), "{}", r.status());
    let r = h
        .http
        .post(h.url("/api/maps/upload"))
        .bearer_auth(&h.token)
        .header("content-type", "multipart/form-data; boundary=x")
        .body(vec![b'x'; UPLOAD_BODY_LIMIT + 1])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::PAYLOAD_TOO_LARGE);
    // A cross-origin browser upload, even with the cookie.
    let r = h
        .http
        .post(h.url("/api/maps/create"))
        .header(
            "cookie",
            format!(
                "tankerino_token_{}={}",
                h.gateway.as_ref().unwrap().local_addr().port(),
                h.token
            ),
        )
        .header("origin", "http://evil.example")
        .json(&json!({"name": "evil", "width_m": 1, "height_m": 1}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);

    assert_eq!(
        h.map_names().await,
        ["home", "lawn", "ros"],
        "nothing else saved"
    );
    let entries: Vec<String> = std::fs::read_dir(h.data.path().join(MAPS_DIR))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries.len(), 3, "no temporary folder left: {entries:?}");
    let image = h
        .http
        .get(h.url("/api/maps/nope/image.png"))
        .send()
        .await
        .unwrap();
    assert_eq!(image.status(), StatusCode::NOT_FOUND);
    let page = h.http.get(h.url("/maps")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert!(page.text().await.unwrap().contains("Create a new map"));
    h.finish().await;
}

/// CRC-32 (IEEE) for patching a PNG header.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[tokio::test]
async fn layers_record_and_report_follow_the_robot_and_survive_a_restart() {
    let mut h = Harness::start().await;
    let t = Some(h.token.as_str());
    let node = h.node();
    let ports = Ports::new(&node);
    let tiles = ports.map_tiles().unwrap().sender(64 * 64).unwrap();
    let poses = ports.pose().unwrap().sender().unwrap();
    let requests = ports.command_requests().unwrap().sender().unwrap();
    let send_map = |visited: usize| {
        let mut cells = vec![1u8 | cell_bits::EXPLORED; 20 * 10];
        cells[5] = 2;
        for c in cells.iter_mut().take(visited) {
            *c |= cell_bits::VISITED;
        }
        let header = TileHeader {
            map_width: 20,
            map_height: 10,
            resolution: 0.1,
            width: 20,
            height: 10,
            revision: visited as u64,
            ..TileHeader::default()
        };
        tiles.send(header, &cells).unwrap();
    };
    send_map(0);
    for (id, kind, value) in [
        (10, CommandKind::Forward, 400),
        (10, CommandKind::Forward, 400), // a repeat counts once
        (11, CommandKind::TurnLeft, 90_000),
        (12, CommandKind::Forward, 200),
        (13, CommandKind::Scan, 0),
    ] {
        requests
            .send_copy(CommandRequest {
                id,
                kind: kind as u8,
                value,
            })
            .unwrap();
    }
    for i in 0..5 {
        poses
            .send_copy(Pose {
                x: 0.1 * f64::from(i),
                y: 0.5,
                seq: i,
                ..Pose::default()
            })
            .unwrap();
        tokio::time::sleep(Duration::from_millis(120)).await;
    }
    let s = eventually(Duration::from_secs(5), || async {
        let s = h.state().await;
        (s["record"]["snapshots"].as_u64() >= Some(1)
            && s["record"]["track_points"].as_u64() >= Some(2)
            && s["commands"]["forward"] == 2)
            .then_some(s)
    })
    .await
    .expect("the record fills");
    assert_eq!(s["commands"]["left"], 1);
    assert_eq!(s["commands"]["scans"], 1);
    assert_eq!(s["commands"]["forward_mm"], 600);

    // Layers of the live map.
    for layer in ["combined", "obstacles", "visited", "explored"] {
        let r = h
            .http
            .get(h.url(&format!("/api/map/{layer}.png")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{layer}");
        assert_eq!(png_size(&r.bytes().await.unwrap()), (20, 10));
    }
    let r = h
        .http
        .get(h.url("/api/map/potential.png"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);

    // Trajectory, history and its images.
    let track: Value = h
        .http
        .get(h.url("/api/trajectory"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let points = track["points"].as_array().unwrap();
    assert!(points.len() >= 2, "{track}");
    assert_eq!(points[0], json!([0.0, 0.5]));
    let rest: Value = h
        .http
        .get(h.url("/api/trajectory?from=1"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(rest["from"], 1);
    assert_eq!(rest["points"].as_array().unwrap().len(), points.len() - 1);
    let history: Value = h
        .http
        .get(h.url("/api/history"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = history["snapshots"][0]["id"].as_u64().unwrap();
    let r = h
        .http
        .get(h.url(&format!("/api/history/{id}/visited.png")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(png_size(&r.bytes().await.unwrap()), (20, 10));
    for bad in [
        "/api/history/999999/visited.png",
        "/api/history/0/nope.png",
        "/api/history/x/visited.png",
    ] {
        let r = h.http.get(h.url(bad)).send().await.unwrap();
        assert!(r.status().is_client_error(), "{bad}: {}", r.status());
        assert!(
            r.json::<Value>().await.unwrap()["error"].is_string(),
            "{bad}"
        );
    }

    // The report document and page.
    send_map(7);
    let doc = eventually(Duration::from_secs(5), || async {
        let doc: Value = h
            .http
            .get(h.url("/api/report"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        // Cells 0..7 mowed, cell 5 an obstacle: 6 mowed lawn cells.
        (doc["samples"]
            .as_array()
            .is_some_and(|s| s.iter().any(|x| x["visited"] == 6)))
        .then_some(doc)
    })
    .await
    .expect("a sample of the new map");
    assert_eq!(doc["live"], true);
    assert_eq!(doc["messages"]["commands"]["forward"], 2);
    assert_eq!(doc["messages"]["commands"]["turns"], 1);
    assert_eq!(doc["layers"].as_array().unwrap().len(), 4);
    assert!(doc["messages"]["not_published"].as_array().unwrap().len() >= 2);
    let page = h.http.get(h.url("/report")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert!(page.text().await.unwrap().contains("Tankerino report"));

    // Save the map the robot built.
    let r = h
        .post("/api/maps/save-current", json!({"name": "built"}), None)
        .await;
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = h
        .post("/api/maps/save-current", json!({"name": "built"}), t)
        .await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let built: Value = r.json().await.unwrap();
    assert_eq!(built["occupied_cells"], 1);
    assert_eq!(built["source"], "mission");
    let r = h
        .post("/api/maps/save-current", json!({"name": "built"}), t)
        .await;
    assert_eq!(r.status(), StatusCode::CONFLICT);

    // A restarted gateway continues the record.
    let snapshots = h.state().await["record"]["snapshots"].as_u64().unwrap();
    h.gateway.take().unwrap().shutdown().await.unwrap();
    let gateway = start(web_config(&h.iox, h.data.path())).await.unwrap();
    h.base = format!("http://{}", gateway.local_addr());
    h.gateway = Some(gateway);
    let s = h.state().await;
    assert!(s["record"]["snapshots"].as_u64().unwrap() >= snapshots);
    assert_eq!(s["commands"]["forward"], 2, "counts continue");
    requests
        .send_copy(CommandRequest {
            id: 12,
            kind: CommandKind::Forward as u8,
            value: 200,
        })
        .unwrap(); // seen before the restart: not counted again
    requests
        .send_copy(CommandRequest {
            id: 14,
            kind: CommandKind::Backward as u8,
            value: 100,
        })
        .unwrap();
    eventually(Duration::from_secs(3), || async {
        (h.state().await["commands"]["backward"] == 1).then_some(())
    })
    .await
    .expect("a new request counts");
    assert_eq!(h.state().await["commands"]["forward"], 2);

    // The offline report from what the gateway kept.
    h.gateway.take().unwrap().shutdown().await.unwrap();
    let data = ReportData::load(h.data.path());
    assert!(
        data.map.is_some(),
        "the last snapshot stands in for the mapper's layers"
    );
    let report = Report {
        map: "test".into(),
        sim_time_s: 3.0,
        ..Report::default()
    };
    let html = report_html(&report, &data);
    assert_eq!(html.matches("data:image/png;base64,").count(), 4);
    assert!(html.contains("Messages overview"));

    drop((tiles, poses, requests));
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn live_pushes_changes_at_once_and_at_least_five_times_a_second() {
    let h = Harness::start().await;
    let node = h.node();
    let poses = Ports::new(&node).pose().unwrap().sender().unwrap();
    let addr = h.gateway.as_ref().unwrap().local_addr();
    let mut request = format!("ws://{addr}/api/live")
        .into_client_request()
        .unwrap();
    request.headers_mut().insert(
        "authorization",
        format!("Bearer {}", h.token).parse().unwrap(),
    );
    let (mut ws, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    let mut next_state = async || -> Value {
        loop {
            match ws.next().await.unwrap().unwrap() {
                Message::Text(t) => return serde_json::from_str(&t).unwrap(),
                _ => continue,
            }
        }
    };
    // Idle: at least 5 Hz.
    next_state().await;
    let t0 = Instant::now();
    for _ in 0..5 {
        next_state().await;
    }
    let idle = t0.elapsed();
    assert!(
        idle <= Duration::from_millis(1200),
        "5 pushes took {idle:?}"
    );
    // A change arrives well before the idle period.
    let mut delays = Vec::new();
    for seq in 1..=10u32 {
        tokio::time::sleep(Duration::from_millis(70)).await;
        let sent = Instant::now();
        poses
            .send_copy(Pose {
                x: f64::from(seq),
                seq,
                ..Pose::default()
            })
            .unwrap();
        loop {
            let s = next_state().await;
            if s["pose"]["seq"] == seq {
                delays.push(sent.elapsed());
                break;
            }
        }
    }
    delays.sort();
    let median = delays[delays.len() / 2];
    assert!(
        median < Duration::from_millis(150),
        "median delay {median:?}: {delays:?}"
    );
    drop(ws);
    drop(poses);
    drop(node);
    h.finish().await;
}
