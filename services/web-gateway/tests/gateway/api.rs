//! The HTTP API, the WebSocket and the IPC mirror, end to end.

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use reqwest::StatusCode;
use serde_json::{json, Value};
use tankerino_config::day::{read_saved_schedule, Schedule};
use tankerino_ipc_types::channel::Receiver;
use tankerino_ipc_types::open::{IpcNode, Ports};
use tankerino_ipc_types::{
    cell_bits, FixedText, GroundTruth, Heartbeat, LinkStats, MissionStatus, OperatorAction,
    OperatorCommand, PathHeader, PathPoint, Pose, ServiceEntry, ServiceTable, TileHeader,
};
use tankerino_web_gateway::{start, ScheduleSetting, TOKEN_FILE};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, http::HeaderValue, Message};

use crate::{assert_no_iceoryx_leftovers, eventually, new_instance, web_config, Harness};

/// A subscription to the operator's commands the gateway publishes.
fn operator_commands(node: &IpcNode) -> Receiver<OperatorCommand> {
    Ports::new(node)
        .operator_commands()
        .unwrap()
        .receiver()
        .unwrap()
}

#[tokio::test]
async fn state_json_has_the_contract_shape() {
    let h = Harness::start().await;
    let s = h.state().await;
    for key in ["x", "y", "theta"] {
        assert!(s["pose"][key].is_number(), "pose.{key} in {s}");
    }
    assert_eq!(s["mode"], "manual");
    assert_eq!(s["autopilot"], false);
    assert_eq!(s["connected"], false);
    assert_eq!(s["server_status"], "running");
    assert_eq!(s["run_mode"], "simulation");
    assert_eq!(s["map_name"], "test-garden");
    assert_eq!(s["address"], format!("{}/", h.base));
    assert_eq!(s["mission"]["state"], "idle");
    for key in ["waypoints_done", "waypoints_total", "progress_pct"] {
        assert!(s["mission"][key].is_number(), "mission.{key}");
    }
    assert!(s["services"].is_array());
    assert!(s["link"].is_null() && s["truth"].is_null() && s["map"].is_null());
    assert_eq!(s["operator"]["commands_sent"], 0);

    let page = h.http.get(h.url("/")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert!(page.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .contains("default-src 'none'"));
    let html = page.text().await.unwrap();
    assert!(html.contains("Autopilot ON") && html.contains("<canvas"));

    let map = h.http.get(h.url("/api/map")).send().await.unwrap();
    assert_eq!(map.status(), StatusCode::NOT_FOUND, "no map yet");
    let path: Value = h
        .http
        .get(h.url("/api/path"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(path, json!({"revision": 0, "next": 0, "points": []}));
    let missing = h.http.get(h.url("/api/nope")).send().await.unwrap();
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    assert!(missing.json::<Value>().await.unwrap()["error"].is_string());
    h.finish().await;
}

#[tokio::test]
async fn commands_need_the_token_and_are_published() {
    let h = Harness::start().await;
    let node = h.node();
    let commands = operator_commands(&node);

    let wrong = "0".repeat(64);
    let refused = [
        h.post("/api/drive", json!({"command": "forward"}), None)
            .await,
        h.post("/api/drive", json!({"command": "forward"}), Some(&wrong))
            .await,
        h.post("/api/autopilot", json!({"on": true}), Some(&wrong))
            .await,
        h.http
            .post(h.url("/api/autopilot"))
            .header("cookie", format!("tankerino_token_1={}", h.token))
            .json(&json!({"on": true}))
            .send()
            .await
            .unwrap(),
    ];
    for r in refused {
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
        assert!(r.json::<Value>().await.unwrap()["error"].is_string());
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(
        commands.receive().unwrap().is_none(),
        "nothing published without the token"
    );
    assert_eq!(h.state().await["operator"]["commands_sent"], 0);

    let r = h
        .post("/api/drive", json!({"command": "forward"}), Some(&h.token))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let ack: Value = r.json().await.unwrap();
    assert_eq!(ack["action"], "forward");
    let first: OperatorCommand = eventually(Duration::from_secs(3), || async {
        commands.receive().unwrap().map(|s| *s)
    })
    .await
    .expect("the command reaches a subscriber");
    assert_eq!(first.action, OperatorAction::Forward as u8);
    assert_eq!(ack["seq"], first.seq);

    // The login link sets a cookie that authorizes like the header does.
    let login = h
        .http
        .get(h.url(&format!("/?token={}", h.token)))
        .send()
        .await
        .unwrap();
    assert_eq!(login.status(), StatusCode::SEE_OTHER);
    assert_eq!(login.headers()["location"], "/");
    let cookie = login.headers()["set-cookie"].to_str().unwrap().to_owned();
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"));
    let pair = cookie.split(';').next().unwrap().to_owned();
    let session: Value = h
        .http
        .get(h.url("/api/session"))
        .header("cookie", &pair)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(session["authorized"], true);
    let r = h
        .http
        .post(h.url("/api/autopilot"))
        .header("cookie", &pair)
        .header("origin", &h.base)
        .json(&json!({"on": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let second = eventually(Duration::from_secs(3), || async {
        commands.receive().unwrap().map(|s| *s)
    })
    .await
    .unwrap();
    assert_eq!(second.action, OperatorAction::AutopilotOn as u8);
    assert!(second.seq > first.seq, "sequence numbers increase");

    // A browser POST from another site is refused even with the cookie.
    let r = h
        .http
        .post(h.url("/api/drive"))
        .header("cookie", &pair)
        .header("origin", "http://evil.example")
        .json(&json!({"command": "stop"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let bad_login = h
        .http
        .get(h.url(&format!("/?token={wrong}")))
        .send()
        .await
        .unwrap();
    assert_eq!(bad_login.status(), StatusCode::UNAUTHORIZED);
    assert!(bad_login.headers().get("set-cookie").is_none());

    // The state is a snapshot the bridge thread refreshes: wait for it to
    // show the second command.
    let s = eventually(Duration::from_secs(3), || async {
        let s = h.state().await;
        (s["operator"]["commands_sent"] == 2).then_some(s)
    })
    .await
    .unwrap_or_else(|| panic!("state never showed 2 commands: {}", "commands_sent"));
    assert_eq!(s["operator"]["commands_sent"], 2);
    assert_eq!(s["operator"]["last_command"]["action"], "autopilot-on");
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(
        commands.receive().unwrap().is_none(),
        "the refused POST published nothing"
    );
    drop(commands);
    drop(node);
    h.finish().await;
}

/// The owner's windows: read by anyone, changed with the token; a bad
/// schedule is refused with the reason and leaves the file and the planner
/// alone; a good one is saved and announced. A mission without a day has
/// none.
#[tokio::test]
async fn the_schedule_is_checked_saved_and_announced() {
    let h = Harness::start_with(|c| {
        c.schedule = Some(ScheduleSetting {
            configured: Schedule::parse("sat 10:00-16:00").unwrap(),
            path: c.data_dir.join("schedule.json"),
        });
    })
    .await;
    let node = h.node();
    let commands = operator_commands(&node);
    let saved = h.data.path().join("schedule.json");
    let get = || async {
        let r = h.http.get(h.url("/api/schedule")).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        r.json::<Value>().await.unwrap()["schedule"].clone()
    };
    assert_eq!(get().await, "sat 10:00-16:00");
    let put = |body: Value, token: Option<String>| {
        let mut request = h.http.put(h.url("/api/schedule")).json(&body);
        if let Some(t) = token {
            request = request.bearer_auth(t);
        }
        async move { request.send().await.unwrap() }
    };
    let token = Some(h.token.clone());
    let r = put(json!({"schedule": "mon-fri 09:00-12:00"}), None).await;
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    for (body, says) in [
        (
            json!({"schedule": "mon 12:00-09:00"}),
            "closes before it opens",
        ),
        (json!({"schedule": "someday 09:00-12:00"}), "is not a day"),
        (json!({"schedule": ""}), "no window"),
    ] {
        let r = put(body.clone(), token.clone()).await;
        assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        let why = r.json::<Value>().await.unwrap()["error"].to_string();
        assert!(why.contains(says), "{body}: {why}");
    }
    let r = put(json!({"windows": "mon 09:00-12:00"}), token.clone()).await;
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert!(!saved.exists(), "nothing saved");
    assert_eq!(get().await, "sat 10:00-16:00");
    assert!(commands.receive().unwrap().is_none(), "nothing announced");

    let r = put(json!({"schedule": "mon,tue,wed 09:00-12:00"}), token).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(
        r.json::<Value>().await.unwrap()["schedule"],
        "mon-wed 09:00-12:00"
    );
    assert_eq!(get().await, "mon-wed 09:00-12:00");
    assert_eq!(
        read_saved_schedule(&saved),
        Ok(Some(Schedule::parse("mon-wed 09:00-12:00").unwrap()))
    );
    let told: OperatorCommand = eventually(Duration::from_secs(3), || async {
        commands.receive().unwrap().map(|s| *s)
    })
    .await
    .expect("the planner is told");
    assert_eq!(told.action, OperatorAction::ScheduleChanged as u8);
    drop(commands);
    drop(node);
    h.finish().await;

    let h = Harness::start().await;
    let r = h.http.get(h.url("/api/schedule")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    h.finish().await;
}

#[tokio::test]
async fn robot_state_is_mirrored() {
    let h = Harness::start().await;
    let node = h.node();
    let ports = Ports::new(&node);
    let heartbeats = ports.heartbeats().unwrap().receiver().unwrap();
    let pose_pub = ports.pose().unwrap().sender().unwrap();
    let mission_pub = ports.mission_status().unwrap().sender().unwrap();
    let link_pub = ports.link_stats().unwrap().sender().unwrap();
    let table_pub = ports.service_table().unwrap().sender().unwrap();
    let truth_pub = ports.ground_truth().unwrap().sender().unwrap();
    let path_pub = ports.plan_path().unwrap().sender(16).unwrap();
    let tile_pub = ports.map_tiles().unwrap().sender(64 * 64).unwrap();

    let mut table = ServiceTable {
        count: 1,
        ..ServiceTable::default()
    };
    table.entries[0] = ServiceEntry {
        name: FixedText::new("mapper"),
        state: 2,
        pid: 4242,
        uptime_ms: 2500,
        restarts: 3,
        last_exit: FixedText::new("killed by SIGKILL"),
    };
    // A 70 x 10 map in two tiles, sent right tile first.
    let tile = |x0: u32, width: u32, cells: &[u8]| {
        let header = TileHeader {
            map_width: 70,
            map_height: 10,
            resolution: 0.1,
            origin_x: -1.0,
            origin_y: -2.0,
            x0,
            y0: 0,
            width,
            height: 10,
            revision: 5,
        };
        tile_pub.send(header, cells).unwrap();
    };
    let mut left = vec![1u8; 64 * 10];
    left[0] = 1 | cell_bits::VISITED; // bottom-left cell mowed
    left[9 * 64] = 2; // top-left cell an obstacle
    let pose = Pose {
        x: 1.25,
        y: -0.5,
        theta: 0.75,
        seq: 17,
        ..Pose::default()
    };
    let mission = MissionStatus {
        state: 1,
        autopilot: true,
        planner: FixedText::new("boustrophedon"),
        waypoints_done: 3,
        waypoints_total: 12,
        last_command_id: 44,
        last_command_kind: 3,
        last_command_value: 90_000,
        ..MissionStatus::default()
    };
    let send_all = || {
        pose_pub.send_copy(pose).unwrap();
        mission_pub.send_copy(mission).unwrap();
        link_pub
            .send_copy(LinkStats {
                connected: true,
                sent: 10,
                acks: 9,
                naks: 1,
                ..LinkStats::default()
            })
            .unwrap();
        table_pub.send_copy(table).unwrap();
        truth_pub
            .send_copy(GroundTruth {
                reachable_cells: 200,
                mowed_cells: 50,
                ..GroundTruth::default()
            })
            .unwrap();
        let header = PathHeader {
            revision: 2,
            next: 1,
        };
        path_pub
            .send(
                header,
                &[
                    PathPoint { x: 0.0, y: 0.0 },
                    PathPoint { x: 1.0, y: 0.5 },
                    PathPoint { x: 2.0, y: 0.5 },
                ],
            )
            .unwrap();
        tile(64, 6, &[2u8; 60]);
        tile(0, 64, &left);
    };
    send_all();
    let s = eventually(Duration::from_secs(3), || async {
        let s = h.state().await;
        (s["map"]["version"] == 2
            && s["pose"]["seq"] == 17
            && !s["services"].as_array().unwrap().is_empty())
        .then_some(s)
    })
    .await
    .expect("the published state shows up");
    assert_eq!(s["pose"]["x"], 1.25);
    assert_eq!(s["pose"]["y"], -0.5);
    assert_eq!(s["pose"]["theta"], 0.75);
    assert_eq!(s["mode"], "automatic");
    assert_eq!(s["autopilot"], true);
    assert_eq!(s["mission"]["state"], "running");
    assert_eq!(s["mission"]["planner"], "boustrophedon");
    assert_eq!(s["mission"]["progress_pct"], 25.0);
    assert_eq!(
        s["mission"]["last_command"],
        json!({"id": 44, "kind": "left", "value": 90_000})
    );
    assert_eq!(s["connected"], true);
    assert_eq!(s["link"]["naks"], 1);
    assert_eq!(
        s["services"][0],
        json!({"name": "mapper", "state": "restarting", "pid": 4242, "uptime_s": 2.5,
               "restarts": 3, "last_exit": "killed by SIGKILL"})
    );
    assert_eq!(s["truth"]["coverage_pct"], 25.0);
    assert_eq!(s["map"]["width"], 70);
    assert_eq!(s["map"]["origin_x"], -1.0);
    assert_eq!(s["coverage"]["visited_cells"], 1);
    assert_eq!(s["coverage"]["free_cells"], 64 * 10 - 1);
    assert_eq!(s["path"], json!({"revision": 2, "next": 1, "points": 3}));

    let path: Value = h
        .http
        .get(h.url("/api/path"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(
        path,
        json!({"revision": 2, "next": 1, "points": [[0.0, 0.0], [1.0, 0.5], [2.0, 0.5]]})
    );

    let r = h.http.get(h.url("/api/map")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "image/png");
    let png_bytes = r.bytes().await.unwrap();
    let mut decoder = png::Decoder::new(std::io::Cursor::new(png_bytes.to_vec()));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().unwrap();
    let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgb).unwrap();
    assert_eq!((info.width, info.height), (70, 10));
    let pixel = |x: usize, y_from_top: usize| {
        let i = (y_from_top * 70 + x) * 3;
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    assert_eq!(
        pixel(0, 9),
        [0x3c, 0xb0, 0x43],
        "bottom-left visited: green"
    );
    assert_eq!(pixel(0, 0), [0, 0, 0], "top-left obstacle: black");
    assert_eq!(pixel(5, 5), [255, 255, 255], "free: white");
    assert_eq!(pixel(65, 5), [0, 0, 0], "right tile obstacles");

    let beat: Heartbeat = eventually(Duration::from_secs(2), || async {
        heartbeats.receive().unwrap().map(|s| *s)
    })
    .await
    .expect("the gateway beats");
    assert_eq!(beat.service, 5);
    assert_eq!(beat.pid, std::process::id());
    let later: Heartbeat = eventually(Duration::from_secs(2), || async {
        heartbeats.receive().unwrap().map(|s| *s)
    })
    .await
    .unwrap();
    assert!(later.seq > beat.seq);

    drop((
        heartbeats,
        pose_pub,
        mission_pub,
        link_pub,
        table_pub,
        truth_pub,
        path_pub,
        tile_pub,
    ));
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn websocket_checks_origin_and_token_and_pushes_state() {
    let mut h = Harness::start().await;
    let addr = h.gateway.as_ref().unwrap().local_addr();
    let request = |origin: Option<&str>, token: Option<&str>| {
        let mut r = format!("ws://{addr}/api/live")
            .into_client_request()
            .unwrap();
        if let Some(o) = origin {
            r.headers_mut()
                .insert("origin", HeaderValue::from_str(o).unwrap());
        }
        if let Some(t) = token {
            r.headers_mut().insert(
                "authorization",
                HeaderValue::from_str(&format!("Bearer {t}")).unwrap(),
            );
        }
        r
    };
    let status = |e: tungstenite::Error| match e {
        tungstenite::Error::Http(response) => response.status().as_u16(),
        other => panic!("expected an HTTP refusal, got {other}"),
    };
    let cross =
        tokio_tungstenite::connect_async(request(Some("http://evil.example"), Some(&h.token)))
            .await;
    assert_eq!(status(cross.unwrap_err()), 403);
    let other_port = format!("http://127.0.0.1:{}", addr.port().wrapping_add(1));
    let cross = tokio_tungstenite::connect_async(request(Some(&other_port), Some(&h.token))).await;
    assert_eq!(status(cross.unwrap_err()), 403);
    let anonymous = tokio_tungstenite::connect_async(request(Some(&h.base), None)).await;
    assert_eq!(status(anonymous.unwrap_err()), 401);

    let (mut ws, response) =
        tokio_tungstenite::connect_async(request(Some(&h.base), Some(&h.token)))
            .await
            .expect("same origin with the token is accepted");
    assert_eq!(response.status().as_u16(), 101);
    let started = Instant::now();
    let mut states = 0;
    while states < 3 {
        let message = tokio::time::timeout(Duration::from_secs(2), ws.next())
            .await
            .expect("a push within 2 s")
            .expect("stream open")
            .unwrap();
        if let Message::Text(text) = message {
            let s: Value = serde_json::from_str(&text).unwrap();
            assert!(s["pose"]["x"].is_number() && s["mode"].is_string());
            states += 1;
        }
    }
    let elapsed = started.elapsed();
    assert!(
        elapsed >= Duration::from_millis(300) && elapsed < Duration::from_millis(1500),
        "about 5 Hz: 3 states took {elapsed:?}"
    );

    // Shutting down closes the socket with "going away".
    let closing = async {
        loop {
            match ws.next().await {
                Some(Ok(Message::Close(frame))) => return frame.map(|f| u16::from(f.code)),
                Some(Ok(_)) => continue,
                _ => return None,
            }
        }
    };
    let gateway = h.gateway.take().unwrap();
    let (code, stopped) = tokio::join!(closing, gateway.shutdown());
    stopped.unwrap();
    assert_eq!(code, Some(1001));
    h.finish().await;
}

#[tokio::test]
async fn bad_requests_floods_and_huge_bodies_are_refused() {
    let h = Harness::start().await;
    let node = h.node();
    let commands = operator_commands(&node);
    let send_raw = |body: String, content_type: &str| {
        h.http
            .post(h.url("/api/drive"))
            .bearer_auth(&h.token)
            .header("content-type", content_type)
            .body(body)
            .send()
    };
    let cases = [
        (
            r#"{"command": "forward""#.to_owned(),
            "application/json",
            400,
        ),
        (r#"{"command": "fly"}"#.to_owned(), "application/json", 422),
        (
            r#"{"command": "stop", "speed": 3}"#.to_owned(),
            "application/json",
            422,
        ),
        // serde_json reports a non-string enum as a syntax error: 400.
        (r#"{"command": 7}"#.to_owned(), "application/json", 400),
        (r"{}".to_owned(), "application/json", 422),
        (r#"{"command": "stop"}"#.to_owned(), "text/plain", 415),
        (
            format!(r#"{{"command": "{}"}}"#, "x".repeat(100_000)),
            "application/json",
            413,
        ),
    ];
    for (body, content_type, expected) in cases {
        let r = send_raw(body.clone(), content_type).await.unwrap();
        assert_eq!(r.status().as_u16(), expected, "body {body:.60}");
        let answer: Value = r.json().await.unwrap();
        assert!(
            answer["error"].as_str().is_some_and(|m| !m.is_empty()),
            "{answer}"
        );
    }
    let r = h
        .post("/api/autopilot", json!({"on": "yes"}), Some(&h.token))
        .await;
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(
        commands.receive().unwrap().is_none(),
        "no refused request published anything"
    );

    // A flood from one client, in concurrent batches so that it outruns the
    // refill even on a slow machine: the burst passes, then 429.
    let mut passed = 0;
    let mut limited = None;
    for _ in 0..20 {
        let batch = (0..50).map(|_| h.http.get(h.url("/api/state")).send());
        for r in futures_util::future::join_all(batch).await {
            let r = r.unwrap();
            match r.status() {
                StatusCode::OK => passed += 1,
                StatusCode::TOO_MANY_REQUESTS => limited = Some(r),
                other => panic!("unexpected {other}"),
            }
        }
        if limited.is_some() {
            break;
        }
    }
    let limited = limited.expect("a flood gets 429");
    assert!(limited.headers().contains_key("retry-after"));
    assert_eq!(limited.headers()["x-content-type-options"], "nosniff");
    assert_eq!(limited.headers()["x-frame-options"], "DENY");
    assert!(passed >= 100, "the burst passes first ({passed})");
    drop(commands);
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn token_file_is_private_and_reused() {
    let (instance, iox) = new_instance();
    let data = tempfile::tempdir().unwrap();
    let first = start(web_config(&iox, data.path())).await.unwrap();
    let token = first.token().to_owned();
    assert_eq!(token.len(), 64);
    assert!(token.bytes().all(|b| b.is_ascii_hexdigit()));
    let path = data.path().join(TOKEN_FILE);
    let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    assert_eq!(std::fs::read_to_string(&path).unwrap().trim(), token);
    let port = first.local_addr().port();
    assert_ne!(port, 0, "port 0 chose a real port");
    assert_eq!(
        first.login_url(),
        format!("http://127.0.0.1:{port}/?token={token}")
    );
    first.shutdown().await.unwrap();

    let second = start(web_config(&iox, data.path())).await.unwrap();
    assert_eq!(second.token(), token, "the token is reused");
    second.shutdown().await.unwrap();

    let other = tempfile::tempdir().unwrap();
    let third = start(web_config(&iox, other.path())).await.unwrap();
    assert_ne!(
        third.token(),
        token,
        "a new data directory gets a new token"
    );
    third.shutdown().await.unwrap();

    let mut bad = web_config(&iox, data.path());
    bad.mode = "teleport".into();
    assert!(start(bad).await.is_err());
    assert_no_iceoryx_leftovers(&instance, &iox);
}

#[tokio::test]
async fn manual_drive_in_automatic_mode_is_refused_but_stop_is_not() {
    let h = Harness::start().await;
    let node = h.node();
    let ports = Ports::new(&node);
    let mission_pub = ports.mission_status().unwrap().sender().unwrap();
    let commands = ports.operator_commands().unwrap().receiver().unwrap();
    mission_pub
        .send_copy(MissionStatus {
            state: 1,
            autopilot: true,
            ..MissionStatus::default()
        })
        .unwrap();
    eventually(Duration::from_secs(5), || async {
        (h.state().await["mode"] == "automatic").then_some(())
    })
    .await
    .expect("the gateway sees the automatic mode");
    let r = h
        .post("/api/drive", json!({"command": "forward"}), Some(&h.token))
        .await;
    assert_eq!(r.status(), StatusCode::CONFLICT);
    let reason = r.json::<Value>().await.unwrap()["error"].clone();
    assert!(reason.as_str().unwrap().contains("manual mode"), "{reason}");
    assert_eq!(h.state().await["operator"]["commands_sent"], 0);
    let r = h
        .post("/api/drive", json!({"command": "stop"}), Some(&h.token))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let stop: OperatorCommand = eventually(Duration::from_secs(3), || async {
        commands.receive().unwrap().map(|s| *s)
    })
    .await
    .expect("the stop is published");
    assert_eq!(stop.action, OperatorAction::Stop as u8);
    drop((mission_pub, commands));
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn step_and_blade_commands_reach_the_operator_topic_in_manual_mode() {
    let h = Harness::start().await;
    let node = h.node();
    let ports = Ports::new(&node);
    let mission_pub = ports.mission_status().unwrap().sender().unwrap();
    let commands = ports.operator_commands().unwrap().receiver().unwrap();
    let cases = [
        ("increase", OperatorAction::IncreaseStep),
        ("decrease", OperatorAction::DecreaseStep),
        ("blade_on", OperatorAction::BladeOn),
        ("blade_off", OperatorAction::BladeOff),
    ];
    for (name, action) in cases {
        let r = h
            .post("/api/drive", json!({"command": name}), Some(&h.token))
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{name}");
        let ack: Value = r.json().await.unwrap();
        assert_eq!(ack["action"], name);
        let sent: OperatorCommand = eventually(Duration::from_secs(3), || async {
            commands.receive().unwrap().map(|s| *s)
        })
        .await
        .unwrap_or_else(|| panic!("{name} reaches a subscriber"));
        assert_eq!(sent.action, action as u8, "{name}");
        assert_eq!(ack["seq"], sent.seq);
    }
    // Neither a misspelt nor a differently spelt command is one.
    for bad in ["blade", "blade-on", "BladeOn", "increase_step"] {
        let r = h
            .post("/api/drive", json!({"command": bad}), Some(&h.token))
            .await;
        assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY, "{bad}");
    }
    // The planner's step shows in the state.
    mission_pub
        .send_copy(MissionStatus {
            manual_step_mm: 500,
            manual_turn_mdeg: 30_000,
            ..MissionStatus::default()
        })
        .unwrap();
    let mission = eventually(Duration::from_secs(5), || async {
        let s = h.state().await;
        (s["mission"]["manual_step_mm"] == 500).then(|| s["mission"].clone())
    })
    .await
    .expect("the state shows the manual step");
    assert_eq!(mission["manual_turn_deg"], 30.0);
    // In automatic mode the mission decides the blade: refused; the step
    // may still change.
    mission_pub
        .send_copy(MissionStatus {
            state: 1,
            autopilot: true,
            ..MissionStatus::default()
        })
        .unwrap();
    eventually(Duration::from_secs(5), || async {
        (h.state().await["mode"] == "automatic").then_some(())
    })
    .await
    .expect("the gateway sees the automatic mode");
    for name in ["blade_on", "blade_off"] {
        let r = h
            .post("/api/drive", json!({"command": name}), Some(&h.token))
            .await;
        assert_eq!(r.status(), StatusCode::CONFLICT, "{name}");
    }
    let r = h
        .post("/api/drive", json!({"command": "increase"}), Some(&h.token))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let sent: OperatorCommand = eventually(Duration::from_secs(3), || async {
        commands.receive().unwrap().map(|s| *s)
    })
    .await
    .expect("increase is published in automatic mode");
    assert_eq!(sent.action, OperatorAction::IncreaseStep as u8);
    assert!(
        commands.receive().unwrap().is_none(),
        "nothing but the increase was published"
    );
    drop((mission_pub, commands));
    drop(node);
    h.finish().await;
}

#[tokio::test]
async fn a_request_naming_another_host_is_refused_with_the_security_headers() {
    let h = Harness::start().await;
    // What a page of a rebound name sends: its own name, the gateway's port.
    let port = h.base.rsplit(':').next().unwrap().to_owned();
    for path in ["/api/state", "/api/maps", "/"] {
        let r = h
            .http
            .get(h.url(path))
            .header("host", format!("evil.example:{port}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::MISDIRECTED_REQUEST, "{path}");
        assert_eq!(r.headers()["x-frame-options"], "DENY");
    }
    let ok = h
        .http
        .get(h.url("/api/state"))
        .header("host", format!("localhost:{port}"))
        .send()
        .await
        .unwrap();
    assert_eq!(ok.status(), StatusCode::OK);
    h.finish().await;
}

/// Reads from `stream` until the server closes it; false if it is still
/// open after `limit`.
async fn closed_within(stream: &mut tokio::net::TcpStream, limit: Duration) -> bool {
    use tokio::io::AsyncReadExt;
    let mut buf = [0u8; 1024];
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Err(_) => return false,
            Ok(Ok(0) | Err(_)) => return true,
            Ok(Ok(_)) => {}
        }
    }
}

#[tokio::test]
async fn a_client_that_trickles_its_headers_is_disconnected() {
    use tokio::io::AsyncWriteExt;
    let h = Harness::start().await;
    let addr = h.base.trim_start_matches("http://").to_owned();
    let mut slow = tokio::net::TcpStream::connect(&addr).await.unwrap();
    slow.write_all(b"GET /api/state HTTP/1.1\r\nHost: ")
        .await
        .unwrap();
    // The header timeout is 10 s: the connection is closed after it, long
    // before this bound, without the request ever completing.
    assert!(closed_within(&mut slow, Duration::from_secs(40)).await);
    h.finish().await;
}

#[tokio::test]
async fn connections_past_the_cap_are_closed_and_the_gateway_serves_again_after() {
    let h = Harness::start().await;
    let addr = h.base.trim_start_matches("http://").to_owned();
    let mut open = Vec::new();
    for _ in 0..128 {
        open.push(tokio::net::TcpStream::connect(&addr).await.unwrap());
    }
    // The gateway has accepted them all once one past the cap is closed.
    let mut extra = tokio::net::TcpStream::connect(&addr).await.unwrap();
    assert!(closed_within(&mut extra, Duration::from_secs(20)).await);
    drop(open);
    let served = eventually(Duration::from_secs(20), || async {
        let r = h.http.get(h.url("/api/state")).send().await.ok()?;
        (r.status() == StatusCode::OK).then_some(())
    })
    .await;
    assert!(served.is_some(), "served again once the connections closed");
    h.finish().await;
}

#[tokio::test]
async fn pages_run_only_the_scripts_served_beside_them() {
    let h = Harness::start().await;
    for (page, script) in [
        ("/", "/assets/dashboard.js"),
        ("/maps", "/assets/maps.js"),
        ("/report", "/assets/report.js"),
    ] {
        let r = h.http.get(h.url(page)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let csp = r.headers()["content-security-policy"]
            .to_str()
            .unwrap()
            .to_owned();
        let scripts = csp
            .split(';')
            .find(|d| d.trim().starts_with("script-src"))
            .unwrap();
        assert_eq!(scripts.trim(), "script-src 'self'", "{page}: {csp}");
        let html = r.text().await.unwrap();
        assert!(html.contains(&format!("<script src=\"{script}\"></script>")));
        assert!(!html.contains("<script>"), "{page} has no inline script");
        let js = h.http.get(h.url(script)).send().await.unwrap();
        assert_eq!(js.status(), StatusCode::OK);
        assert!(js.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/javascript"));
        assert!(js.text().await.unwrap().contains("\"use strict\""));
    }
    let missing = h.http.get(h.url("/assets/nope.js")).send().await.unwrap();
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    h.finish().await;
}
