//! Benchmark (not a test): the delay from a pose published over iceoryx2 to
//! a WebSocket client of `/api/live` having it, with 1 and with 20 clients.
//!
//! ```text
//! cargo run --release -p tankerino-web-gateway --example live_latency [SECONDS]
//! ```
//!
//! The gateway runs in this process on 127.0.0.1:0 with its own iceoryx2
//! instance and data directory; a publisher sends a pose every 50 ms
//! (20 Hz, faster than the localizer) with a new sequence number, and every
//! client notes when each sequence number first reaches it. Publisher and
//! clients share one clock. The clients are tokio-tungstenite clients, not
//! browsers: a browser adds its own event-loop delay on top.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::{config_for_instance, Pose};
use tankerino_web_gateway::{start, WebConfig};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// When each pose was published, by sequence number.
type Sent = Arc<Mutex<HashMap<u32, Instant>>>;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let seconds: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10);
    let instance = format!("wglat-{}", std::process::id());
    let iox = config_for_instance(Some(&instance))?;
    let data = tempfile::tempdir()?;
    let gateway = start(WebConfig {
        listen: "127.0.0.1:0".parse()?,
        data_dir: data.path().to_owned(),
        iox_config: iox.clone(),
        mode: "simulation".into(),
        map_name: "latency".into(),
        schedule: None,
    })
    .await?;
    let url = format!("ws://{}/api/live", gateway.local_addr());
    let token = gateway.token().to_owned();
    println!("pose -> WebSocket client delay, {seconds} s per run, poses at 20 Hz");
    println!("clients  samples    p50 ms   p99 ms   max ms");
    let mut seq = 0u32;
    for clients in [1usize, 20] {
        let sent: Sent = Arc::default();
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let mut tasks = Vec::new();
        for _ in 0..clients {
            let mut request = url.as_str().into_client_request()?;
            request
                .headers_mut()
                .insert("authorization", format!("Bearer {token}").parse()?);
            let (ws, _) = tokio_tungstenite::connect_async(request).await?;
            let sent = Arc::clone(&sent);
            let mut stopped = stopped.clone();
            tasks.push(tokio::spawn(async move {
                let (_, mut rx) = ws.split();
                let mut last = None;
                let mut delays = Vec::new();
                loop {
                    let message = tokio::select! {
                        m = rx.next() => m,
                        _ = stopped.wait_for(|s| *s) => break,
                    };
                    let Some(Ok(message)) = message else {
                        break;
                    };
                    let Message::Text(text) = message else {
                        continue;
                    };
                    let now = Instant::now();
                    let Ok(state) = serde_json::from_str::<serde_json::Value>(&text) else {
                        continue;
                    };
                    let Some(s) = state["pose"]["seq"].as_u64().map(|s| s as u32) else {
                        continue;
                    };
                    if last == Some(s) {
                        continue;
                    }
                    last = Some(s);
                    if let Some(at) = sent.lock().map(|m| m.get(&s).copied()).ok().flatten() {
                        delays.push(now.duration_since(at));
                    }
                }
                delays
            }));
        }
        // Publish on a thread of its own: iceoryx2 ports are not Send.
        let iox = iox.clone();
        let sent_pub = Arc::clone(&sent);
        let first = seq + 1;
        let publisher = std::thread::spawn(move || -> anyhow::Result<u32> {
            let node = create_node("latency-bench", &iox)?;
            let poses = Ports::new(&node).pose()?.sender()?;
            let end = Instant::now() + Duration::from_secs(seconds);
            let mut s = first;
            std::thread::sleep(Duration::from_millis(300));
            while Instant::now() < end {
                if let Ok(mut m) = sent_pub.lock() {
                    m.insert(s, Instant::now());
                }
                poses.send_copy(Pose {
                    x: f64::from(s) * 0.01,
                    seq: s,
                    ..Pose::default()
                })?;
                s += 1;
                std::thread::sleep(Duration::from_millis(50));
            }
            std::thread::sleep(Duration::from_millis(300));
            Ok(s)
        });
        seq = tokio::task::spawn_blocking(move || publisher.join())
            .await?
            .map_err(|_| anyhow::anyhow!("the publisher panicked"))??;
        stop.send_replace(true);
        let mut delays = Vec::new();
        for task in tasks {
            delays.extend(task.await?);
        }
        if delays.is_empty() {
            anyhow::bail!("no samples");
        }
        delays.sort();
        let pick = |q: f64| delays[((delays.len() - 1) as f64 * q).round() as usize];
        let ms = |d: Duration| d.as_secs_f64() * 1000.0;
        println!(
            "{clients:>7}  {:>7}  {:>8.1} {:>8.1} {:>8.1}",
            delays.len(),
            ms(pick(0.5)),
            ms(pick(0.99)),
            ms(pick(1.0))
        );
    }
    gateway.shutdown().await?;
    remove_instance(&iox);
    Ok(())
}

/// Removes the benchmark's iceoryx2 instance's global management segment.
#[allow(unsafe_code)]
fn remove_instance(iox: &iceoryx2::config::Config) {
    // SAFETY: the instance is this benchmark's own; no other process uses it.
    unsafe {
        iceoryx2::testing::remove_global_mgmt_segment::<iceoryx2::prelude::ipc::Service>(iox)
    }
    .ok();
}
