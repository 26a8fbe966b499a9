//! Tankerino's web gateway: the only service that talks HTTP.
//!
//! It mirrors the robot's state from iceoryx2 (pose, mission status, link
//! counters, the supervisor's service table, ground truth in simulation,
//! the planned path, the map assembled from its tiles, the last sensor
//! report, the planner's command requests), serves the owner's browser
//! three pages (Dashboard, New Map, Report) and a JSON API, keeps a record
//! of the mission for the report and the map history, stores saved maps,
//! and publishes the operator's commands (manual drive, autopilot) for the
//! planner. It publishes a heartbeat every 100 ms.
//!
//! The supervisor starts it as its own process; the binary calls [`run`].
//! Tests and embedders use [`start`] and the [`Gateway`] handle, or
//! [`serve`]. The mission record, its files and the report page are the
//! `tankerino-report` crate's, which the supervisor also uses for
//! `report.json` and the offline report; the gateway feeds the record and
//! serves the page live.
//!
//! # Layout
//!
//! - `http/`: the HTTP side. `routes`, `map_routes`, `record_routes`,
//!   `live`, `page`: the endpoints, the WebSocket, the pages (with their
//!   HTML and scripts beside `page`); `view`: the JSON shapes; `auth`,
//!   `token`, `rate_limit`, `serve`, `error`: the token and its checks, the
//!   flood limit, the connection limits, the error answer.
//! - `bridge/`: the iceoryx2 side, the one thread that owns the iceoryx2
//!   node and ports, bridged to tokio by a `watch` of state snapshots and
//!   an `mpsc` of operator commands; `bridge::mirror`: the mirrored state
//!   (sans-IO); `map` is [`tankerino_map_layers::assembled`], the map
//!   assembled from the tiles with its layer images.
//! - `record` ([`tankerino_report::record`], sans-IO), `recording`: the
//!   mission record and the task that feeds and persists it.
//! - `store`: saved maps and gardens, the checked decoding of uploads.
//! - `garden`: reading a garden file within its limit, the mission's
//!   garden.
//! - `server`: start and stop.
//!
//! # Security
//!
//! A random token (32 bytes from the OS RNG, hex) is created on the first
//! start in `DATA_DIR/web-token` (mode 0600) and reused. Every request that
//! changes something, and the WebSocket, needs `Authorization: Bearer TOKEN`
//! or the login cookie set by `GET /?token=TOKEN`; otherwise 401 and nothing
//! is published or saved. A browser request from another origin is refused
//! with 403. Bodies over 64 KiB get 413 (map uploads: [`UPLOAD_BODY_LIMIT`],
//! [`MAX_UPLOAD_FILE`] per file, [`MAX_NEW_MAP_CELLS`] per map; a garden:
//! [`GARDEN_BODY_LIMIT`], the garden's own limit); more than 50
//! requests per second (bursts of 100) from one IP get 429. At most
//! [`MAX_MAPS_IN_PROGRESS`] maps are created, checked or uploaded at once
//! (503 past that) and at most [`MAX_SAVED_MAPS`] are kept (507). No answer
//! names a folder of the machine. The token is never logged.

use std::future::Future;
use std::path::PathBuf;

use anyhow::Context;

mod bridge;
mod garden;
mod http;
mod recording;
mod server;
mod store;

// Used here as the gateway's own modules.
use tankerino_map_layers::assembled as map;
use tankerino_report::record;

pub use bridge::{BridgeError, HEARTBEAT_PERIOD, NODE_NAME};
pub use http::garden_routes::GARDEN_BODY_LIMIT;
pub use http::live::{MIN_PUSH_PERIOD, PUSH_PERIOD};
pub use http::map_routes::UPLOAD_BODY_LIMIT;
pub use http::routes::BODY_LIMIT;
pub use http::token::{TokenError, TOKEN_FILE};
pub use server::{start, Gateway, StartError, StopError};
pub use store::{GARDEN_FILE, MAPS_DIR, ZONES_FILE};
pub use tankerino_map::manage::{
    MAX_MAPS_IN_PROGRESS, MAX_NEW_MAP_CELLS, MAX_SAVED_MAPS, MAX_UPLOAD_FILE,
};

/// How the gateway is set up.
#[derive(Debug, Clone)]
pub struct WebConfig {
    /// Address to listen on; port 0 picks a free port.
    pub listen: std::net::SocketAddr,
    /// Where the token file is kept (created if missing).
    pub data_dir: PathBuf,
    /// The mission's iceoryx2 configuration (see
    /// `tankerino_ipc_types::config_for_instance`).
    pub iox_config: iceoryx2::config::Config,
    /// "simulation" or "arduino".
    pub mode: String,
    /// The map the mission runs on, shown on the dashboard: the map file
    /// as the mission configuration names it, or `builtin:garden`. A
    /// `.geojson` file is an owner's garden, read when the gateway starts
    /// and served at `GET /api/garden`.
    pub map_name: String,
    /// For a mission with a mower's day: its configured mowing windows
    /// and the file the owner's are saved in (`GET`, `PUT /api/schedule`).
    pub schedule: Option<ScheduleSetting>,
}

/// The mowing windows of a mission with a mower's day.
#[derive(Debug, Clone)]
pub struct ScheduleSetting {
    /// The windows of the mission's configuration.
    pub configured: tankerino_config::day::Schedule,
    /// Where the owner's windows are saved; where they can be read they
    /// are in force.
    pub path: PathBuf,
}

/// Runs the gateway until `shutdown` resolves or SIGINT/SIGTERM arrives,
/// then stops it. Prints nothing; [`run`] prints the login line.
pub async fn serve(config: WebConfig, shutdown: impl Future<Output = ()>) -> anyhow::Result<()> {
    let gateway = start(config)
        .await
        .context("cannot start the web gateway")?;
    tokio::select! {
        () = shutdown => {}
        () = gateway.terminated() => {}
    }
    gateway
        .shutdown()
        .await
        .context("the web gateway did not stop cleanly")
}

/// The service's main: builds a tokio runtime, starts the gateway, prints
/// `dashboard: http://HOST:PORT/?token=TOKEN` on stdout (the bound address,
/// a wildcard shown as loopback) and blocks until SIGTERM or SIGINT.
pub fn run(config: WebConfig) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("web-gateway")
        .enable_all()
        .build()
        .context("cannot build the tokio runtime")?;
    runtime.block_on(async {
        let listen = config.listen;
        let gateway = start(config)
            .await
            .with_context(|| format!("cannot start the web gateway on {listen}"))?;
        print_login_line(&gateway.login_url()).context("cannot print the dashboard link")?;
        gateway.terminated().await;
        gateway
            .shutdown()
            .await
            .context("the web gateway did not stop cleanly")
    })
}

/// Prints the login line and flushes stdout.
fn print_login_line(url: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "dashboard: {url}")?;
    out.flush()
}
