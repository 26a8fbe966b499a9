//! Serving HTTP connections with the limits a gateway on the owner's LAN
//! needs: at most [`MAX_CONNECTIONS`] open at once (a connection past the
//! cap is closed at once), and a client that has not sent a request's
//! headers within [`HEADER_READ_TIMEOUT`] is disconnected, so a client that
//! trickles header bytes (slowloris) cannot hold connections open. Each
//! request carries the peer's address as axum's `ConnectInfo`, for the rate
//! limiter. WebSocket upgrades are served on the same connections.

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::TcpListener;
use tokio::sync::{watch, Semaphore};
use tower::ServiceExt;

/// Connections open at once, at most.
pub const MAX_CONNECTIONS: u32 = 128;
/// A request's headers must have come within this time.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// After a failed accept (no descriptors left, say), the next is tried after
/// this pause, so the loop does not spin while the condition lasts.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// Serves `app` on `listener` until `shutdown` becomes true, then lets open
/// requests finish (WebSockets end on the same signal) and returns when
/// every connection is closed; the caller bounds that wait.
pub async fn serve(listener: TcpListener, app: Router, mut shutdown: watch::Receiver<bool>) {
    let open = Arc::new(Semaphore::new(MAX_CONNECTIONS as usize));
    loop {
        let (stream, remote) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    tracing::warn!(error = %e, "cannot accept a connection");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = async { let _ = shutdown.wait_for(|d| *d).await; } => break,
        };
        let Ok(permit) = Arc::clone(&open).try_acquire_owned() else {
            tracing::debug!(%remote, "connection refused: too many open");
            continue; // dropping the stream closes it
        };
        let app = app.clone();
        let service = hyper::service::service_fn(move |mut request: hyper::Request<Incoming>| {
            request.extensions_mut().insert(ConnectInfo(remote));
            let app = app.clone();
            async move {
                Ok::<_, Infallible>(
                    app.oneshot(request.map(Body::new))
                        .await
                        .unwrap_or_else(|e| match e {}),
                )
            }
        });
        let mut shutdown = shutdown.clone();
        tokio::spawn(async move {
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(HEADER_READ_TIMEOUT);
            let conn = builder
                .serve_connection(TokioIo::new(stream), service)
                .with_upgrades();
            let mut conn = std::pin::pin!(conn);
            let stopping = async {
                let _ = shutdown.wait_for(|d| *d).await;
            };
            let finished = tokio::select! {
                result = conn.as_mut() => {
                    if let Err(e) = result {
                        tracing::debug!(%remote, error = %e, "connection ended");
                    }
                    true
                }
                () = stopping => false,
            };
            if !finished {
                conn.as_mut().graceful_shutdown();
                let _ = conn.await;
            }
            drop(permit);
        });
    }
    drop(listener);
    let _ = open.acquire_many(MAX_CONNECTIONS).await;
}
