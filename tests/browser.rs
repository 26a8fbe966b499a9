//! The dashboard in a real browser: `tankerino sim --manual` is started,
//! its login link opened in headless Chromium (driven through chromedriver
//! over WebDriver), the autopilot switched on with the dashboard's button,
//! and the robot's pose and the visited map seen to change, in the page's
//! status table and in `/api/state`. A screenshot of the dashboard is
//! saved and checked not to be blank. Then the mission is stopped with
//! SIGINT and must end by itself. On the way the map history, the report
//! page and the New Map page's form are used too.
//!
//! The garden editor in the same browser: a mission on an owner's garden,
//! a no-go area drawn by clicks on the New Map page, saved, seen again
//! after a reload, and the plan of the saved garden checked to keep the
//! blade away from it (where the original garden's plan cuts); a
//! self-intersecting polygon is refused with the server's message and
//! saves nothing. The two tests take turns: each runs a mission and a
//! browser.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them); `CHROMIUM` and `CHROMEDRIVER` override where they are. The
//! screenshots are kept at `target/tmp/browser-*.png`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
use fantoccini::{Client, ClientBuilder, Locator};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use serde_json::{json, Value};

/// The whole test must finish in about this long.
const BUDGET: Duration = Duration::from_secs(90);
/// The garden editor's test must finish in about this long (two plans of
/// the garden in the debug build among it).
const GARDEN_BUDGET: Duration = Duration::from_secs(120);

/// Held by each test while it runs its mission and browser, so that the
/// two do not share the machine's cores.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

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

/// The running test's gateway address and sim's stderr file, once known.
static DIAGNOSIS: Mutex<Option<(String, PathBuf)>> = Mutex::new(None);

/// What the mission looked like, for a failure message: the state's
/// mission, mode and services, and the end of the sim's stderr.
async fn diagnosis() -> String {
    let known = DIAGNOSIS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .clone();
    let Some((base, stderr)) = known else {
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
                   "services": s["services"], "operator": s["operator"], "zones": s["zones"]})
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

/// A mission of `tankerino sim` with its own instance and data directory.
struct Mission {
    sim: Group,
    /// `http://127.0.0.1:PORT`.
    base: String,
    /// The login link the sim printed.
    login: String,
    /// The data directory.
    data: PathBuf,
    instance: String,
    /// The sim's stderr.
    stderr: PathBuf,
}

impl Mission {
    /// Starts `tankerino sim ARGS` on 127.0.0.1:0 with the instance and
    /// data directory, its stderr in `tmp/sim.stderr`, and waits for the
    /// login link.
    fn start(tmp: &Path, instance: &str, args: &[&str]) -> Self {
        let data = tmp.join("data");
        let mut sim = Command::new(env!("CARGO_BIN_EXE_tankerino"));
        sim.args(["sim", "--instance", instance, "--data-dir"])
            .arg(&data)
            .args(["--listen", "127.0.0.1:0"])
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(tmp.join("sim.stderr")).expect("stderr file"));
        let mut sim = Group::spawn(sim, "tankerino sim");
        let stdout = BufReader::new(sim.child.stdout.take().expect("stdout"));
        let (lines_tx, lines_rx) = mpsc::channel();
        // Reads the sim's stdout to its end, so its last lines (the summary)
        // are not written into a closed pipe once the login link is known.
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                let _ = lines_tx.send(line);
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
        *DIAGNOSIS
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) =
            Some((base.clone(), tmp.join("sim.stderr")));
        Self {
            sim,
            base,
            login,
            data,
            instance: instance.to_owned(),
            stderr: tmp.join("sim.stderr"),
        }
    }

    /// Stops the mission with SIGINT: it must end by itself, write its
    /// report and leave no iceoryx2 file behind.
    fn stop(mut self) {
        kill(self.sim.pid(), Signal::SIGINT).expect("SIGINT");
        let status = self
            .sim
            .wait_for_exit(Duration::from_secs(20))
            .expect("the sim ends within 20 s of SIGINT");
        let log = std::fs::read_to_string(&self.stderr).unwrap_or_default();
        let tail: Vec<&str> = log.lines().rev().take(25).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        assert!(
            matches!(status.code(), Some(0 | 1)),
            "the sim exited by itself (0 completed, 1 not): {status}\nsim stderr (last lines):\n{}",
            tail.join("\n")
        );
        assert!(
            self.data.join("report.json").is_file(),
            "report.json written"
        );
        let prefix = format!("iox2_tk_{}_", self.instance);
        let left: Vec<String> = std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(&prefix))
                    .collect()
            })
            .unwrap_or_default();
        assert!(left.is_empty(), "iceoryx2 files left: {left:?}");
    }
}

/// Headless Chromium through chromedriver (the driver's group is killed
/// when the first value is dropped), with its profile in `tmp`.
async fn browser(tmp: &Path) -> (Group, Client) {
    let chromium = program("CHROMIUM", &["chromium", "chromium-browser"]);
    let chromedriver = program("CHROMEDRIVER", &["chromedriver"]);
    let port = free_port();
    let mut driver = Command::new(&chromedriver);
    driver
        .arg(format!("--port={port}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let driver = Group::spawn(driver, "chromedriver");
    let profile = tmp.join("chromium-profile");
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
    (driver, client)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_in_headless_chromium_drives_the_mission() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let started = Instant::now();
    let tmp = tempfile::tempdir().expect("temp dir");
    let instance = format!("browser-{}", std::process::id());

    // The mission, with the autopilot off. The thesis planner plans in
    // milliseconds even in a debug build, so the test sees the robot move
    // soon after Autopilot ON.
    let mission = Mission::start(
        tmp.path(),
        &instance,
        &["--manual", "--speed", "5", "--planner", "grid"],
    );
    let (base, login, data) = (
        mission.base.clone(),
        mission.login.clone(),
        mission.data.clone(),
    );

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
    let (_driver, client) = browser(tmp.path()).await;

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

    // The manual step, shown beside its buttons: Increase takes the next one.
    until(Duration::from_secs(10), "the manual step", || async {
        (text_of(&client, "#manual-step").await?.as_str() == "step 0.20 m / 15 deg").then_some(())
    })
    .await;
    click(&client, "[data-drive=increase]").await;
    until(
        Duration::from_secs(10),
        "the larger manual step",
        || async {
            (text_of(&client, "#manual-step").await?.as_str() == "step 0.50 m / 30 deg")
                .then_some(())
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
    mission.stop();
    assert!(
        started.elapsed() < BUDGET,
        "the browser test took {:?}",
        started.elapsed()
    );
}

/// Half the cut width, less the 2 cm the garden's scorers allow: no point
/// of a blade-on segment may come closer than this to a no-go area.
const CLEARANCE_M: f64 = 0.125 - 0.02;

/// The path of `tankerino plan --map GARDEN --path-out CSV --json`, as
/// `(x, y, blade)` rows (blade on the segment from a row to the next).
fn plan(garden: &Path, csv: &Path) -> Vec<(f64, f64, bool)> {
    let out = Command::new(env!("CARGO_BIN_EXE_tankerino"))
        .args(["plan", "--map"])
        .arg(garden)
        .arg("--path-out")
        .arg(csv)
        .arg("--json")
        .stdin(Stdio::null())
        .output()
        .expect("run tankerino plan");
    assert!(
        out.status.success(),
        "tankerino plan {}: {}\n{}",
        garden.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("the plan's JSON");
    assert!(
        report["zones"].as_array().is_some_and(|z| !z.is_empty()),
        "{report}"
    );
    let text = std::fs::read_to_string(csv).expect("the path CSV");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,blade"));
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let num = |i: usize| v[i].parse::<f64>().expect("a number");
            (num(0), num(1), v[2] == "1")
        })
        .collect()
}

/// Distance from `p` to the polygon `ring` (closed or not), 0 inside.
fn distance_to_polygon(p: (f64, f64), ring: &[(f64, f64)]) -> f64 {
    let n = ring.len();
    let mut inside = false;
    let mut best = f64::INFINITY;
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < (b.0 - a.0) * (p.1 - a.1) / (b.1 - a.1) + a.0 {
            inside = !inside;
        }
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l2 = dx * dx + dy * dy;
        let t = if l2 == 0.0 {
            0.0
        } else {
            (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
        };
        best = best.min((p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy));
    }
    if inside {
        0.0
    } else {
        best
    }
}

/// The closest any blade-on segment of `path` comes to `ring`, sampled
/// every centimetre, and the blade-on length within `limit` of it.
fn blade_near(path: &[(f64, f64, bool)], ring: &[(f64, f64)], limit: f64) -> (f64, f64) {
    let mut closest = f64::INFINITY;
    let mut near_m = 0.0;
    for w in path.windows(2) {
        let ((x0, y0, on), (x1, y1, _)) = (w[0], w[1]);
        if !on {
            continue;
        }
        let len = (x1 - x0).hypot(y1 - y0);
        let steps = (len / 0.01).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let d = distance_to_polygon((x0 + t * (x1 - x0), y0 + t * (y1 - y0)), ring);
            closest = closest.min(d);
            if d < limit && k < steps {
                near_m += len / steps as f64;
            }
        }
    }
    (closest, near_m)
}

/// The editor's features (`window.gardenEditor.features()`).
async fn editor_features(client: &Client) -> Vec<Value> {
    client
        .execute("return window.gardenEditor.features();", vec![])
        .await
        .ok()
        .and_then(|v| v.as_array().cloned())
        .unwrap_or_default()
}

/// The feature of `kind` called `name` in `features`.
fn feature<'a>(features: &'a [Value], kind: &str, name: &str) -> Option<&'a Value> {
    features
        .iter()
        .find(|f| f["properties"]["kind"] == kind && f["properties"]["name"] == name)
}

/// A polygon feature's outer ring.
fn outer_ring(f: &Value) -> Vec<(f64, f64)> {
    f["geometry"]["coordinates"][0]
        .as_array()
        .expect("a ring")
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

/// Clicks the garden editor's canvas at garden point `(x, y)` with the
/// mouse, as the owner would.
async fn click_garden(client: &Client, x: f64, y: f64) {
    let at = client
        .execute(
            "return window.gardenEditor.toClient(arguments[0], arguments[1]);",
            vec![json!(x), json!(y)],
        )
        .await
        .expect("the canvas position");
    let (cx, cy) = (at["x"].as_f64().unwrap(), at["y"].as_f64().unwrap());
    let mouse = MouseActions::new("mouse".to_owned())
        .then(PointerAction::MoveTo {
            duration: None,
            x: cx.round(),
            y: cy.round(),
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    client
        .perform_actions(mouse)
        .await
        .unwrap_or_else(|e| panic!("click the garden at ({x}, {y}): {e}"));
}

/// Drags the mouse on the garden editor's canvas from garden point `from`
/// to `to`, in a few steps.
async fn drag_garden(client: &Client, from: (f64, f64), to: (f64, f64)) {
    let mut points = Vec::new();
    for (x, y) in [from, to] {
        let at = client
            .execute(
                "return window.gardenEditor.toClient(arguments[0], arguments[1]);",
                vec![json!(x), json!(y)],
            )
            .await
            .expect("the canvas position");
        points.push((
            at["x"].as_f64().unwrap().round(),
            at["y"].as_f64().unwrap().round(),
        ));
    }
    let mut mouse = MouseActions::new("mouse".to_owned())
        .then(PointerAction::MoveTo {
            duration: None,
            x: points[0].0,
            y: points[0].1,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        });
    for k in 1..=4 {
        let t = f64::from(k) / 4.0;
        mouse = mouse.then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(20)),
            x: (points[0].0 + t * (points[1].0 - points[0].0)).round(),
            y: (points[0].1 + t * (points[1].1 - points[0].1)).round(),
        });
    }
    let mouse = mouse.then(PointerAction::Up {
        button: MOUSE_BUTTON_LEFT,
    });
    client
        .perform_actions(mouse)
        .await
        .unwrap_or_else(|e| panic!("drag the garden from {from:?} to {to:?}: {e}"));
}

/// Draws a `kind` called `name` with the editor's tools: Draw, a click on
/// each corner, then a click on the first corner (or Close).
async fn draw_polygon(
    client: &Client,
    kind: &str,
    name: &str,
    corners: &[(f64, f64)],
    close: bool,
) {
    client
        .find(Locator::Css("#g-kind"))
        .await
        .expect("#g-kind")
        .select_by_value(kind)
        .await
        .expect("choose the kind");
    let input = client.find(Locator::Css("#g-name")).await.expect("#g-name");
    input.clear().await.expect("clear the name");
    input.send_keys(name).await.expect("type the name");
    click(client, "#g-draw").await;
    for &(x, y) in corners {
        click_garden(client, x, y).await;
    }
    if close {
        click(client, "#g-close").await;
    } else {
        click_garden(client, corners[0].0, corners[0].1).await;
    }
}

async fn set_value(client: &Client, css: &str, value: &str) {
    let input = client.find(Locator::Css(css)).await.expect(css);
    input.clear().await.expect("clear");
    input.send_keys(value).await.expect("type");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garden_editor_draws_a_no_go_area_that_the_plan_then_avoids() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let started = Instant::now();
    let tmp = tempfile::tempdir().expect("temp dir");
    let garden =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/maps/zoned/allotment_14x10.geojson");
    // Free lawn of the zone `lawn`, away from the beds, the shed and the
    // dock: where the new no-go area goes.
    let bed: [(f64, f64); 4] = [(11.0, 1.0), (12.5, 1.0), (12.5, 3.0), (11.0, 3.0)];

    // The original garden's plan cuts there, so the check after can fail.
    let original = plan(&garden, &tmp.path().join("before.csv"));
    let (closest, near_m) = blade_near(&original, &bed, CLEARANCE_M);
    assert!(
        closest == 0.0 && near_m > 5.0,
        "the original plan mows where the bed will be: closest {closest} m, {near_m:.1} m near"
    );

    // A mission on the garden, at rest.
    let instance = format!("browser-garden-{}", std::process::id());
    let mission = Mission::start(
        tmp.path(),
        &instance,
        &[
            "--map",
            garden.to_str().expect("a UTF-8 path"),
            "--manual",
            "--noise",
            "ideal",
            "--localizer",
            "odometry",
            "--speed",
            "5",
        ],
    );
    let (base, data) = (mission.base.clone(), mission.data.clone());
    let (_driver, client) = browser(tmp.path()).await;
    client
        .goto(&mission.login)
        .await
        .expect("open the login link");

    // The dashboard draws the garden and shows its zone's progress.
    until(Duration::from_secs(30), "the zones table", || async {
        let t = text_of(&client, "#zone-0").await?;
        t.starts_with("lawn").then_some(())
    })
    .await;
    let legend = client
        .find(Locator::Css("#garden-legend"))
        .await
        .expect("the garden's legend");
    assert!(
        legend.is_displayed().await.expect("displayed"),
        "the garden is drawn"
    );

    // The New Map page opens the mission's garden in the editor.
    client
        .goto(&format!("{base}/maps"))
        .await
        .expect("open New Map");
    click(&client, "#g-load-current").await;
    let loaded = until(
        Duration::from_secs(10),
        "the mission's garden in the editor",
        || async {
            let f = editor_features(&client).await;
            (f.len() == 7).then_some(f)
        },
    )
    .await;
    assert!(feature(&loaded, "zone", "lawn").is_some(), "{loaded:?}");
    client
        .execute(
            "document.getElementById('g-canvas').scrollIntoView({block: 'center'});",
            vec![],
        )
        .await
        .expect("scroll to the canvas");

    // Draw the no-go area by clicks on the lawn, closed on its first corner.
    draw_polygon(&client, "no_go", "bed 4", &bed, false).await;
    let drawn = until(Duration::from_secs(5), "the drawn no-go area", || async {
        let f = editor_features(&client).await;
        feature(&f, "no_go", "bed 4").map(outer_ring)
    })
    .await;
    assert_eq!(
        drawn.len(),
        5,
        "four corners and the closing one: {drawn:?}"
    );
    assert_eq!(drawn[0], drawn[4]);
    for (got, want) in drawn.iter().zip(&bed) {
        assert!(
            (got.0 - want.0).hypot(got.1 - want.1) < 0.05,
            "a corner at {got:?} for {want:?}"
        );
    }

    // Edit it: select it with a click inside, drag its third corner a
    // little further out.
    click_garden(&client, 11.75, 2.0).await;
    until(Duration::from_secs(5), "bed 4 selected", || async {
        let t = text_of(&client, "#g-selected").await?;
        (t == "no_go `bed 4`").then_some(())
    })
    .await;
    drag_garden(&client, drawn[2], (12.6, 3.2)).await;
    let drawn = until(Duration::from_secs(5), "the dragged corner", || async {
        let f = editor_features(&client).await;
        let ring = feature(&f, "no_go", "bed 4").map(outer_ring)?;
        ((ring[2].0 - 12.6).hypot(ring[2].1 - 3.2) < 0.05).then_some(ring)
    })
    .await;
    assert_eq!(drawn.len(), 5, "still four corners: {drawn:?}");

    // A scratch polygon: a corner deleted with the Delete key, then the
    // feature with its button.
    draw_polygon(
        &client,
        "no_go",
        "scratch",
        &[(6.0, 5.0), (7.0, 5.0), (7.0, 5.8), (6.0, 5.8)],
        true,
    )
    .await;
    let corners_of = |f: &[Value]| feature(f, "no_go", "scratch").map(|s| outer_ring(s).len());
    assert_eq!(corners_of(&editor_features(&client).await), Some(5));
    click_garden(&client, 7.0, 5.8).await;
    until(Duration::from_secs(5), "a corner selected", || async {
        let t = text_of(&client, "#g-selected").await?;
        (t == "no_go `scratch`, corner 3").then_some(())
    })
    .await;
    client
        .find(Locator::Css("#g-canvas"))
        .await
        .expect("the canvas")
        .send_keys("\u{E017}")
        .await
        .expect("press Delete");
    until(Duration::from_secs(5), "the corner deleted", || async {
        (corners_of(&editor_features(&client).await) == Some(4)).then_some(())
    })
    .await;
    click(&client, "#g-del-feature").await;
    until(
        Duration::from_secs(5),
        "the scratch polygon deleted",
        || async {
            let f = editor_features(&client).await;
            (f.len() == 8 && corners_of(&f).is_none()).then_some(())
        },
    )
    .await;
    let bed_drawn: Vec<(f64, f64)> = drawn[..4].to_vec();

    // Save it under a new name.
    set_value(&client, "#g-save-name", "allotment-bed4").await;
    click(&client, "#g-save").await;
    until(Duration::from_secs(10), "the garden saved", || async {
        let t = text_of(&client, "#g-msg").await?;
        t.starts_with("saved as allotment-bed4").then_some(())
    })
    .await;
    let saved = data.join("maps/allotment-bed4/garden.geojson");
    let saved_text = std::fs::read(&saved).expect("the saved garden");
    let checked = tankerino_garden::Garden::from_geojson(&saved_text).expect("a valid garden");
    assert_eq!(checked.no_go.len(), 4);

    // The zone to mow, picked with its checkbox.
    until(Duration::from_secs(5), "the zone checkbox", || async {
        let b = client.find(Locator::Css("#g-zone-0")).await.ok()?;
        b.is_selected().await.ok()?.then_some(())
    })
    .await;
    click(&client, "#g-zones-save").await;
    until(Duration::from_secs(5), "the zones saved", || async {
        let t = text_of(&client, "#g-zones-msg").await?;
        (t == "to mow: lawn").then_some(())
    })
    .await;
    let zones: Value = serde_json::from_slice(
        &std::fs::read(data.join("maps/allotment-bed4/zones.json")).expect("zones.json"),
    )
    .expect("a JSON list");
    assert_eq!(zones, json!(["lawn"]));

    // After a reload the saved garden opens from its card with the bed.
    client.refresh().await.expect("reload");
    click_when_there(&client, ".card[data-name=\"allotment-bed4\"]").await;
    let reopened = until(
        Duration::from_secs(10),
        "the saved garden reopened",
        || async {
            let name = client
                .execute("return window.gardenEditor.savedName();", vec![])
                .await
                .ok()?;
            if name != "allotment-bed4" {
                return None;
            }
            let f = editor_features(&client).await;
            feature(&f, "no_go", "bed 4").map(outer_ring)
        },
    )
    .await;
    assert_eq!(reopened, drawn, "the same polygon after the reload");
    until(
        Duration::from_secs(5),
        "the picked zone after the reload",
        || async {
            let b = client.find(Locator::Css("#g-zone-0")).await.ok()?;
            let zone = b.attr("data-zone").await.ok()??;
            (zone == "lawn" && b.is_selected().await.ok()?).then_some(())
        },
    )
    .await;
    assert!(
        client
            .find(Locator::Css("#g-features tr[data-name=\"bed 4\"]"))
            .await
            .is_ok(),
        "listed among the features"
    );
    let shot = client.screenshot().await.expect("screenshot");
    std::fs::write(
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-garden-editor.png"),
        &shot,
    )
    .expect("save the editor's screenshot");

    // The plan of the saved garden keeps the blade off the new bed.
    let replanned = plan(&saved, &tmp.path().join("after.csv"));
    let (closest, near_m) = blade_near(&replanned, &bed_drawn, CLEARANCE_M);
    assert!(
        closest >= CLEARANCE_M,
        "the blade comes {closest:.3} m from the drawn bed ({near_m:.2} m of path within {CLEARANCE_M} m)"
    );

    // A self-intersecting polygon is refused with the server's message,
    // and nothing is saved.
    let twist = [(6.0, 5.0), (7.0, 5.8), (7.0, 5.0), (6.0, 5.8)];
    draw_polygon(&client, "no_go", "twist", &twist, true).await;
    until(
        Duration::from_secs(5),
        "the twisted polygon drawn",
        || async { feature(&editor_features(&client).await, "no_go", "twist").map(|_| ()) },
    )
    .await;
    set_value(&client, "#g-save-name", "twisted").await;
    click(&client, "#g-save").await;
    let refusal = until(Duration::from_secs(10), "the refusal", || async {
        let t = text_of(&client, "#g-msg").await?;
        t.starts_with("422").then_some(t)
    })
    .await;
    assert!(
        refusal.contains("no_go `twist`") && refusal.contains("self-intersection"),
        "the server's message, naming the feature: {refusal}"
    );
    let class = client
        .find(Locator::Css("#g-msg"))
        .await
        .expect("#g-msg")
        .attr("class")
        .await
        .expect("class");
    assert_eq!(class.as_deref(), Some("msg bad"));
    assert!(!data.join("maps/twisted").exists(), "nothing saved");
    assert_eq!(
        std::fs::read(&saved).expect("the saved garden"),
        saved_text,
        "the saved garden unchanged"
    );
    let names: Vec<String> = std::fs::read_dir(data.join("maps"))
        .expect("the maps folder")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        vec!["allotment-bed4".to_owned()],
        "no temporary folder left"
    );

    client.close().await.expect("close the browser");
    mission.stop();
    assert!(
        started.elapsed() < GARDEN_BUDGET,
        "the garden editor's test took {:?}",
        started.elapsed()
    );
}

/// Clicks `css` once it is on the page.
async fn click_when_there(client: &Client, css: &str) {
    let element = until(Duration::from_secs(10), css, || async {
        client.find(Locator::Css(css)).await.ok()
    })
    .await;
    element
        .click()
        .await
        .unwrap_or_else(|e| panic!("click {css}: {e}"));
}
