//! The dashboard in a real browser: `tankerino sim --manual` is started,
//! its login link opened in headless Chromium (driven through chromedriver
//! over WebDriver), the autopilot switched on with the dashboard's button,
//! and the robot's pose and the visited map seen to change, in the page's
//! status table and in `/api/state`. A screenshot of the dashboard is
//! saved and checked not to be blank. Then the mission is stopped with
//! SIGINT and must end by itself. On the way the map history, the report
//! page and the New Map page's form are used too.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them); `CHROMIUM` and `CHROMEDRIVER` override where they are. The
//! screenshot is kept at `target/tmp/browser-dashboard.png`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, OnceLock};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use serde_json::{json, Value};

/// The whole test must finish in about this long.
const BUDGET: Duration = Duration::from_secs(90);

/// A child process in its own process group, killed with its group when
/// dropped (chromedriver's browser, the mission's services).
struct Group {
    child: Child,
    name: &'static str,
}

impl Group {
    fn spawn(mut command: Command, name: &'static str) -> Self {
        command.process_group(0);
        let child = command
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Self { child, name }
    }

    fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    /// Waits for the process to end by itself.
    fn wait_for_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return Some(status);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        if std::thread::panicking() && self.child.try_wait().ok().flatten().is_none() {
            eprintln!("browser test: killing {}", self.name);
        }
        // The group's ID is the child's PID: this kills what it started.
        let _ = kill(Pid::from_raw(-(self.child.id() as i32)), Signal::SIGKILL);
        let _ = self.child.wait();
    }
}

/// A program from the environment variable `var`, else the first of
/// `names` found on the PATH.
fn program(var: &str, names: &[&str]) -> PathBuf {
    if let Some(p) = std::env::var_os(var) {
        return PathBuf::from(p);
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        for name in names {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return candidate;
            }
        }
    }
    panic!(
        "{} not found: install Debian's chromium and chromium-driver (see .ci/run) or set {var}",
        names.join(" or ")
    );
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Polls `f` every 100 ms until it gives a value or `timeout` passes.
async fn until<T, Fut: std::future::Future<Output = Option<T>>>(
    timeout: Duration,
    what: &str,
    mut f: impl FnMut() -> Fut,
) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(
            Instant::now() <= deadline,
            "timed out waiting for {what}{}",
            diagnosis().await
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// The gateway's address and the sim's stderr file, once known.
static DIAGNOSIS: OnceLock<(String, PathBuf)> = OnceLock::new();

/// What the mission looked like, for a failure message: the state's
/// mission, mode and services, and the end of the sim's stderr.
async fn diagnosis() -> String {
    let Some((base, stderr)) = DIAGNOSIS.get() else {
        return String::new();
    };
    let state = match reqwest::get(format!("{base}/api/state")).await {
        Ok(r) => r.json::<Value>().await.ok(),
        Err(_) => None,
    };
    let state = state.map_or_else(
        || "unavailable".to_owned(),
        |s| {
            json!({"mode": s["mode"], "mission": s["mission"], "safe_stopped": s["safe_stopped"],
                   "services": s["services"], "operator": s["operator"]})
            .to_string()
        },
    );
    let log = std::fs::read_to_string(stderr).unwrap_or_default();
    let tail: Vec<&str> = log.lines().rev().take(25).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    format!(
        "\nstate: {state}\nsim stderr (last lines):\n{}",
        tail.join("\n")
    )
}

async fn text_of(client: &Client, css: &str) -> Option<String> {
    client.find(Locator::Css(css)).await.ok()?.text().await.ok()
}

async fn click(client: &Client, css: &str) {
    client
        .find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("click {css}: {e}"));
}

async fn api_state(base: &str) -> Value {
    reqwest::get(format!("{base}/api/state"))
        .await
        .expect("GET /api/state")
        .json()
        .await
        .expect("state JSON")
}

/// Number of distinct colours of a PNG, and the share of its most common one.
fn colours(png_bytes: &[u8]) -> (usize, f64, (u32, u32)) {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().expect("the screenshot is a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let frame = reader.next_frame(&mut buf).expect("decode the screenshot");
    let channels = frame.color_type.samples();
    let mut counts: HashMap<[u8; 3], usize> = HashMap::new();
    let mut pixels = 0usize;
    for row in buf[..frame.buffer_size()].chunks(frame.line_size) {
        for px in row.chunks_exact(channels) {
            let rgb = if channels >= 3 {
                [px[0], px[1], px[2]]
            } else {
                [px[0]; 3]
            };
            *counts.entry(rgb).or_default() += 1;
            pixels += 1;
        }
    }
    let top = counts.values().copied().max().unwrap_or(0);
    (
        counts.len(),
        top as f64 / pixels.max(1) as f64,
        (frame.width, frame.height),
    )
}

/// The mowed cells in the status table's "Visited" row,
/// `1.2 % (25 of 2025 free cells)`.
fn mowed_cells(text: &str) -> Option<u64> {
    text.split_once('(')?
        .1
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The pose in `/api/state`, and the visited cells.
fn pose_and_visited(s: &Value) -> ((f64, f64), u64) {
    (
        (
            s["pose"]["x"].as_f64().unwrap_or(f64::NAN),
            s["pose"]["y"].as_f64().unwrap_or(f64::NAN),
        ),
        s["coverage"]["visited_cells"].as_u64().unwrap_or(0),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_in_headless_chromium_drives_the_mission() {
    let started = Instant::now();
    let chromium = program("CHROMIUM", &["chromium", "chromium-browser"]);
    let chromedriver = program("CHROMEDRIVER", &["chromedriver"]);
    let tmp = tempfile::tempdir().expect("temp dir");
    let data = tmp.path().join("data");
    let instance = format!("browser-{}", std::process::id());

    // The mission, with the autopilot off.
    let mut sim = Command::new(env!("CARGO_BIN_EXE_tankerino"));
    sim.args(["sim", "--instance", &instance, "--data-dir"])
        .arg(&data)
        // The thesis planner plans in milliseconds even in a debug build,
        // so the test sees the robot move soon after Autopilot ON.
        .args([
            "--listen",
            "127.0.0.1:0",
            "--manual",
            "--speed",
            "5",
            "--planner",
            "grid",
        ])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(tmp.path().join("sim.stderr")).expect("stderr file"));
    let mut sim = Group::spawn(sim, "tankerino sim");
    let stdout = BufReader::new(sim.child.stdout.take().expect("stdout"));
    let (lines_tx, lines_rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in stdout.lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                return;
            }
        }
    });
    let login = loop {
        let line = lines_rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the sim prints the dashboard's login link");
        if let Some(url) = line.strip_prefix("dashboard: ") {
            break url.trim().to_owned();
        }
    };
    let base = login
        .split_once("/?token=")
        .map(|(b, _)| b.to_owned())
        .expect("http://HOST:PORT/?token=TOKEN");
    assert!(base.starts_with("http://127.0.0.1:"), "{base}");
    let _ = DIAGNOSIS.set((base.clone(), tmp.path().join("sim.stderr")));

    // The robot is known, and at rest.
    let before = until(
        Duration::from_secs(30),
        "the first pose and map",
        || async {
            let s = api_state(&base).await;
            (!s["pose"]["age_ms"].is_null() && !s["coverage"].is_null()).then_some(s)
        },
    )
    .await;
    assert_eq!(
        before["autopilot"], false,
        "--manual starts without the autopilot"
    );

    // The browser.
    let port = free_port();
    let mut driver = Command::new(&chromedriver);
    driver
        .arg(format!("--port={port}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let _driver = Group::spawn(driver, "chromedriver");
    let profile = tmp.path().join("chromium-profile");
    let capabilities = json!({
        "browserName": "chrome",
        "goog:chromeOptions": {
            "binary": chromium,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync",
                "--disable-dev-shm-usage", "--window-size=1400,1250",
                format!("--user-data-dir={}", profile.display()),
            ],
        },
    });
    let capabilities = capabilities.as_object().expect("a JSON object").clone();
    let webdriver = format!("http://127.0.0.1:{port}");
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let client = until(Duration::from_secs(20), "chromedriver", || async {
        ClientBuilder::new(connector.clone())
            .capabilities(capabilities.clone())
            .connect(&webdriver)
            .await
            .ok()
    })
    .await;

    // Log in: the link sets the cookie and redirects to the dashboard.
    client.goto(&login).await.expect("open the login link");
    let url = client.current_url().await.expect("current URL");
    assert_eq!(url.path(), "/");
    assert!(
        url.query().is_none(),
        "the token left the address bar: {url}"
    );
    until(Duration::from_secs(15), "the live WebSocket", || async {
        (text_of(&client, "#live").await.as_deref() == Some("live")).then_some(())
    })
    .await;
    let pose0 = until(
        Duration::from_secs(10),
        "the pose in the status table",
        || async {
            text_of(&client, "#st-pose")
                .await
                .filter(|t| t.contains(" m"))
        },
    )
    .await;
    let visited0 = until(Duration::from_secs(5), "the visited row", || async {
        text_of(&client, "#st-visited").await
    })
    .await;
    until(
        Duration::from_secs(5),
        "manual mode on the page",
        || async {
            (text_of(&client, "#st-mower-mode").await.as_deref() == Some("MANUAL")).then_some(())
        },
    )
    .await;

    // Autopilot ON, with the dashboard's button.
    let button = client
        .find(Locator::Css("#ap-on"))
        .await
        .expect("the Autopilot ON button");
    assert_eq!(
        button.attr("disabled").await.expect("attr"),
        None,
        "logged in"
    );
    button.click().await.expect("click Autopilot ON");
    until(
        Duration::from_secs(10),
        "automatic mode on the page",
        || async {
            (text_of(&client, "#st-mower-mode").await.as_deref() == Some("AUTOMATIC")).then_some(())
        },
    )
    .await;
    let mowed0 = mowed_cells(&visited0).expect("visited cells on the page");
    let (pose1, visited1) = until(
        Duration::from_secs(40),
        "the pose and the visited cells to change on the page",
        || async {
            let p = text_of(&client, "#st-pose").await?;
            let v = text_of(&client, "#st-visited").await?;
            (p != pose0 && mowed_cells(&v)? > mowed0).then_some((p, v))
        },
    )
    .await;
    eprintln!("browser test: pose {pose0:?} -> {pose1:?}; visited {visited0:?} -> {visited1:?}");
    let ((x0, y0), cells0) = pose_and_visited(&before);
    let after = api_state(&base).await;
    let ((x1, y1), cells1) = pose_and_visited(&after);
    assert_eq!(after["autopilot"], true);
    assert!(
        (x1 - x0).hypot(y1 - y0) > 0.05,
        "the robot moved: ({x0}, {y0}) -> ({x1}, {y1})"
    );
    assert!(cells1 > cells0, "visited cells grew: {cells0} -> {cells1}");
    assert_eq!(after["operator"]["last_command"]["action"], "autopilot-on");

    // Let the maps draw, then a screenshot that is not blank.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let shot = client.screenshot().await.expect("screenshot");
    let shot_path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-dashboard.png");
    std::fs::write(&shot_path, &shot).expect("save the screenshot");
    let (distinct, top_share, size) = colours(&shot);
    eprintln!(
        "browser test: screenshot {} ({} x {}, {distinct} colours, top colour {:.0} %)",
        shot_path.display(),
        size.0,
        size.1,
        top_share * 100.0
    );
    assert!(size.0 >= 800 && size.1 >= 600, "screenshot size {size:?}");
    assert!(distinct >= 32, "a blank screenshot: {distinct} colours");
    assert!(
        top_share < 0.9,
        "one colour covers {:.0} %",
        top_share * 100.0
    );

    // History: back to the first snapshot and live again.
    until(Duration::from_secs(10), "map snapshots", || async {
        let t = text_of(&client, "#h-where").await?;
        t.contains("snapshots").then_some(())
    })
    .await;
    click(&client, "#h-first").await;
    until(Duration::from_secs(5), "the first snapshot", || async {
        let t = text_of(&client, "#h-where").await?;
        t.starts_with("map 1 of ").then_some(())
    })
    .await;
    click(&client, "#h-live").await;
    until(Duration::from_secs(5), "live again", || async {
        let t = text_of(&client, "#h-where").await?;
        t.starts_with("live").then_some(())
    })
    .await;

    // The report page shows the link's counters and the command counts.
    client
        .goto(&format!("{base}/report"))
        .await
        .expect("open the report");
    let forward = until(Duration::from_secs(10), "the messages overview", || async {
        let sent = text_of(&client, "#msg-sent").await?;
        let forward = text_of(&client, "#msg-forward").await?;
        (sent.parse::<u64>().ok()? > 0).then_some(forward)
    })
    .await;
    assert!(forward.parse::<u64>().is_ok(), "forward count {forward:?}");
    let report_shot = client.screenshot().await.expect("report screenshot");
    std::fs::write(
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-report.png"),
        &report_shot,
    )
    .expect("save the report screenshot");

    // The New Map page creates a map with its form.
    client
        .goto(&format!("{base}/maps"))
        .await
        .expect("open New Map");
    for (css, value) in [
        ("#c-name", "browser-lawn"),
        ("#c-width", "4"),
        ("#c-height", "3"),
    ] {
        let input = client.find(Locator::Css(css)).await.expect(css);
        input.send_keys(value).await.expect("type");
    }
    click(&client, "#c-go").await;
    until(Duration::from_secs(10), "the created map", || async {
        let t = text_of(&client, "#c-msg").await?;
        t.starts_with("created browser-lawn").then_some(())
    })
    .await;
    assert!(data.join("maps/browser-lawn/map.yaml").is_file());
    client.close().await.expect("close the browser");

    // SIGINT ends the mission cleanly: the services stop and the report is written.
    kill(sim.pid(), Signal::SIGINT).expect("SIGINT");
    let status = sim
        .wait_for_exit(Duration::from_secs(20))
        .expect("the sim ends within 20 s of SIGINT");
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "the sim exited by itself (0 completed, 1 not): {status}"
    );
    assert!(data.join("report.json").is_file(), "report.json written");
    let prefix = format!("iox2_tk_{instance}_");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(&prefix))
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "iceoryx2 files left: {left:?}");
    assert!(
        started.elapsed() < BUDGET,
        "the browser test took {:?}",
        started.elapsed()
    );
}
