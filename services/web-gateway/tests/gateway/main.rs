//! End-to-end tests of the web gateway: the real axum server on
//! 127.0.0.1:0, a real iceoryx2 instance of its own per test, a real HTTP
//! client and a real WebSocket client, and `run` as a real child process.
//! Each test removes its data directory and checks that its iceoryx2
//! resources are gone at the end.

mod api;
mod gardens;
mod map_limits;
mod maps;
mod process;

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use reqwest::StatusCode;
use serde_json::Value;
use tankerino_ipc_types::config_for_instance;
use tankerino_ipc_types::open::{create_node, IpcNode};
use tankerino_web_gateway::{start, Gateway, WebConfig};

static NEXT_INSTANCE: AtomicU32 = AtomicU32::new(0);

/// A gateway under test, its instance, data directory and an HTTP client.
struct Harness {
    gateway: Option<Gateway>,
    instance: String,
    iox: Config,
    data: tempfile::TempDir,
    base: String,
    token: String,
    http: reqwest::Client,
}

fn new_instance() -> (String, Config) {
    let n = NEXT_INSTANCE.fetch_add(1, Ordering::Relaxed);
    let instance = format!("wgtest-{}-{n}", std::process::id());
    let config = config_for_instance(Some(&instance)).expect("instance config");
    (instance, config)
}

fn web_config(iox: &Config, data: &std::path::Path) -> WebConfig {
    WebConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        data_dir: data.to_owned(),
        iox_config: iox.clone(),
        mode: "simulation".into(),
        map_name: "test-garden".into(),
        schedule: None,
    }
}

impl Harness {
    async fn start() -> Self {
        Self::start_on("test-garden").await
    }

    /// A gateway of a mission on the map file `map_name`.
    async fn start_on(map_name: &str) -> Self {
        Self::start_with(|c| c.map_name = map_name.to_owned()).await
    }

    /// A gateway of the test mission as `change` makes its configuration.
    async fn start_with(change: impl FnOnce(&mut WebConfig)) -> Self {
        let (instance, iox) = new_instance();
        let data = tempfile::tempdir().expect("temp dir");
        let mut config = web_config(&iox, data.path());
        change(&mut config);
        let gateway = start(config).await.expect("gateway starts");
        let base = format!("http://{}", gateway.local_addr());
        let token = gateway.token().to_owned();
        let http = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap();
        Self {
            gateway: Some(gateway),
            instance,
            iox,
            data,
            base,
            token,
            http,
        }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn node(&self) -> IpcNode {
        create_node("wg-test", &self.iox).expect("test node")
    }

    async fn state(&self) -> Value {
        let r = self.http.get(self.url("/api/state")).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        r.json().await.unwrap()
    }

    async fn post(&self, path: &str, body: Value, token: Option<&str>) -> reqwest::Response {
        let mut request = self.http.post(self.url(path)).json(&body);
        if let Some(token) = token {
            request = request.bearer_auth(token);
        }
        request.send().await.unwrap()
    }

    /// Stops the gateway and checks that the instance left nothing behind;
    /// call after dropping the test's own nodes.
    async fn finish(mut self) {
        if let Some(gateway) = self.gateway.take() {
            gateway.shutdown().await.expect("clean shutdown");
        }
        assert_no_iceoryx_leftovers(&self.instance, &self.iox);
        let dir = self.data.path().to_owned();
        drop(self.data);
        assert!(!dir.exists());
    }
}

/// Removes the instance's global management segment (a node counter that
/// iceoryx2 keeps per prefix on purpose), then checks that no file of the
/// instance's prefix is left in /dev/shm or /tmp/iceoryx2.
#[allow(unsafe_code)]
fn assert_no_iceoryx_leftovers(instance: &str, iox: &Config) {
    // SAFETY: the instance is this test's own; no other process uses it.
    unsafe {
        iceoryx2::testing::remove_global_mgmt_segment::<iceoryx2::prelude::ipc::Service>(iox)
    }
    .expect("remove the global management segment");
    let prefix = format!("iox2_tk_{instance}_");
    let mut left = Vec::new();
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![std::path::PathBuf::from(root)];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            for entry in entries.flatten() {
                let path = entry.path();
                if entry.file_name().to_string_lossy().contains(&prefix) {
                    left.push(path.clone());
                }
                if entry.file_type().is_ok_and(|t| t.is_dir()) {
                    stack.push(path);
                }
            }
        }
    }
    assert!(left.is_empty(), "iceoryx2 leftovers: {left:?}");
}

/// Polls `f` every 20 ms until it gives a value or `timeout` passes.
async fn eventually<T, F: FnMut() -> Fut, Fut: std::future::Future<Output = Option<T>>>(
    timeout: Duration,
    mut f: F,
) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f().await {
            return Some(v);
        }
        if Instant::now() > deadline {
            return None;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}
