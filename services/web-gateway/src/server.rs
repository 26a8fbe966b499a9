//! Starting and stopping the gateway inside a tokio runtime: the token, the
//! listening socket, the IPC thread and the axum server, held by one
//! [`Gateway`] handle.

use std::collections::HashMap;
use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::sync::{Arc, Mutex as StdMutex};
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tokio::sync::{watch, Mutex, Semaphore};
use tokio::task::JoinHandle;

use crate::bridge::{Bridge, BridgeError, BridgeExit};
use crate::garden::MissionGarden;
use crate::http::auth::Auth;
use crate::http::rate_limit::{RateLimiter, BURST, RATE_PER_S};
use crate::http::routes::{self, AppState};
use crate::http::schedule_routes::ScheduleStore;
use crate::http::token::{Token, TokenError};
use crate::http::view::ServerInfo;
use crate::http::{live, map_routes, serve};
use crate::recording::SharedRecorder;
use crate::store::MapStore;
use crate::WebConfig;

/// How long a shutdown waits for open HTTP requests to finish.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(5);

/// Why the gateway could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// `mode` is neither "simulation" nor "arduino".
    #[error("mode must be \"simulation\" or \"arduino\", not {0:?}")]
    BadMode(String),
    /// The access token could not be loaded or created.
    #[error(transparent)]
    Token(#[from] TokenError),
    /// The listening socket could not be opened.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address asked for.
        addr: SocketAddr,
        /// What the operating system said.
        source: io::Error,
    },
    /// The iceoryx2 side could not be set up.
    #[error(transparent)]
    Ipc(#[from] BridgeError),
}

/// Why the gateway did not stop cleanly.
#[derive(Debug, thiserror::Error)]
pub enum StopError {
    /// The HTTP server failed.
    #[error("the HTTP server failed: {0}")]
    Server(io::Error),
    /// The HTTP server task panicked.
    #[error("the HTTP server task panicked")]
    Panicked,
    /// The IPC thread panicked.
    #[error("the IPC thread panicked")]
    IpcPanicked,
}

/// A running gateway.
#[derive(Debug)]
pub struct Gateway {
    addr: SocketAddr,
    token: Token,
    shutdown: watch::Sender<bool>,
    server: Option<JoinHandle<io::Result<()>>>,
    recording: Option<JoinHandle<()>>,
    bridge: Bridge,
}

/// The address to show for a bound one: a wildcard is reached locally on
/// the loopback address.
fn reachable(addr: SocketAddr) -> SocketAddr {
    match addr.ip() {
        IpAddr::V4(ip) if ip.is_unspecified() => {
            SocketAddr::new(Ipv4Addr::LOCALHOST.into(), addr.port())
        }
        IpAddr::V6(ip) if ip.is_unspecified() => {
            SocketAddr::new(Ipv6Addr::LOCALHOST.into(), addr.port())
        }
        _ => addr,
    }
}

/// Starts the gateway: loads or creates the token in `config.data_dir`,
/// binds `config.listen`, opens the iceoryx2 ports and serves HTTP. Must be
/// called inside a tokio runtime with I/O and timers enabled.
pub async fn start(config: WebConfig) -> Result<Gateway, StartError> {
    if !matches!(config.mode.as_str(), "simulation" | "arduino") {
        return Err(StartError::BadMode(config.mode));
    }
    let token = Token::load_or_create(&config.data_dir)?;
    let listen_err = |source| StartError::Listen {
        addr: config.listen,
        source,
    };
    let listener = TcpListener::bind(config.listen).await.map_err(listen_err)?;
    let addr = listener.local_addr().map_err(listen_err)?;
    let recorder = SharedRecorder::open(&config.data_dir);
    let counts = recorder.lock().record().commands;
    let store = MapStore::new(&config.data_dir);
    store.clean_up();
    let map_file = config.map_name.clone();
    let garden = tokio::task::spawn_blocking(move || MissionGarden::load(&map_file))
        .await
        .unwrap_or_else(|e| MissionGarden::Unreadable(format!("the garden was not read: {e}")));
    let bridge = Bridge::start(config.iox_config, counts).await?;
    let (shutdown, shutdown_rx) = watch::channel(false);
    let state = AppState {
        info: Arc::new(ServerInfo {
            address: format!("http://{}/", reachable(addr)),
            run_mode: config.mode,
            map_name: config.map_name,
            garden,
            started: Instant::now(),
        }),
        auth: Arc::new(Auth::new(token.clone(), addr.port())),
        snapshots: bridge.snapshots(),
        commander: bridge.commander(),
        png_cache: Arc::new(Mutex::new(HashMap::new())),
        recorder: recorder.clone(),
        store,
        decoding: map_routes::map_permits(),
        shutdown: shutdown_rx.clone(),
        live_clients: Arc::new(Semaphore::new(live::MAX_CLIENTS)),
        schedule: config
            .schedule
            .map(|s| ScheduleStore::open(s.path, s.configured)),
    };
    let recording = tokio::spawn(recorder.run(bridge.snapshots(), shutdown_rx.clone()));
    let limiter = Arc::new(StdMutex::new(RateLimiter::new(RATE_PER_S, BURST)));
    let app = routes::router(state, limiter);
    let server = tokio::spawn(async move {
        serve::serve(listener, app, shutdown_rx).await;
        Ok(())
    });
    tracing::info!(%addr, "web gateway listening");
    Ok(Gateway {
        addr,
        token,
        shutdown,
        server: Some(server),
        recording: Some(recording),
        bridge,
    })
}

impl Drop for Gateway {
    /// A gateway dropped without [`Gateway::shutdown`] still stops serving
    /// and ends its IPC thread.
    fn drop(&mut self) {
        self.shutdown.send_replace(true);
    }
}

impl Gateway {
    /// The address the server is bound to (with the chosen port when the
    /// configuration asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The access token, for `Authorization: Bearer TOKEN`.
    pub fn token(&self) -> &str {
        self.token.as_str()
    }

    /// The dashboard's login link, `http://HOST:PORT/?token=TOKEN` (a
    /// wildcard address shows as the loopback address).
    pub fn login_url(&self) -> String {
        format!(
            "http://{}/?token={}",
            reachable(self.addr),
            self.token.as_str()
        )
    }

    /// Resolves when the IPC thread has ended: SIGINT or SIGTERM arrived
    /// (iceoryx2 catches them), so the gateway should shut down.
    pub fn terminated(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        self.bridge.ended()
    }

    /// Stops serving (open WebSockets get a close frame), waits for open
    /// requests up to a few seconds, then stops the IPC thread, which drops
    /// the iceoryx2 node.
    pub async fn shutdown(mut self) -> Result<(), StopError> {
        self.shutdown.send_replace(true);
        let mut result = Ok(());
        if let Some(mut server) = self.server.take() {
            result = match tokio::time::timeout(DRAIN_TIMEOUT, &mut server).await {
                Ok(Ok(Ok(()))) => Ok(()),
                Ok(Ok(Err(e))) => Err(StopError::Server(e)),
                Ok(Err(_)) => Err(StopError::Panicked),
                Err(_) => {
                    tracing::warn!("open requests did not finish in time; closing them");
                    server.abort();
                    Ok(())
                }
            };
        }
        // The recorder's last sample and save, before the IPC side goes.
        if let Some(recording) = self.recording.take() {
            if tokio::time::timeout(DRAIN_TIMEOUT, recording)
                .await
                .is_err()
            {
                tracing::warn!("the mission record was not saved in time");
            }
        }
        match self.bridge.stop().await {
            Some(BridgeExit::Signal) => tracing::info!("web gateway stopped on a signal"),
            Some(BridgeExit::Stopped) => tracing::info!("web gateway stopped"),
            None => {
                if result.is_ok() {
                    result = Err(StopError::IpcPanicked);
                }
            }
        }
        result
    }
}
