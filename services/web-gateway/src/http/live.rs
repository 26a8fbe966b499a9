//! `GET /api/live`: the WebSocket that pushes the state JSON (the same as
//! `GET /api/state`) until the client or the gateway closes it. A change of
//! the mirrored state is pushed at once, but at most every
//! [`MIN_PUSH_PERIOD`] (so at most 20 Hz); without changes the state is
//! pushed every [`PUSH_PERIOD`] (5 Hz), so ages and clocks keep moving.
//! The origin and token checks run before the upgrade (see
//! [`super::routes`]); messages from the client are read and ignored.

use std::time::Duration;

use tokio::time::Instant;

use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use tokio::sync::{watch, OwnedSemaphorePermit};

use super::error::ApiError;
use super::routes::AppState;

/// Longest time between two pushes (5 Hz).
pub const PUSH_PERIOD: Duration = Duration::from_millis(200);
/// Shortest time between two pushes (20 Hz).
pub const MIN_PUSH_PERIOD: Duration = Duration::from_millis(50);
/// WebSocket clients served at once at most.
pub const MAX_CLIENTS: usize = 32;
/// Largest message accepted from a client, bytes.
const MAX_CLIENT_MESSAGE: usize = 4096;
/// Close code "going away" (RFC 6455).
const GOING_AWAY: u16 = 1001;

/// Upgrades the connection and starts pushing.
pub async fn upgrade(
    State(state): State<AppState>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let ws = match ws {
        Ok(ws) => ws,
        Err(rejection) => {
            return ApiError::new(rejection.status(), rejection.body_text()).into_response()
        }
    };
    let Ok(permit) = state.live_clients.clone().try_acquire_owned() else {
        return ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "too many live clients")
            .into_response();
    };
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| push(socket, state, permit))
}

/// Pushes the state until the client leaves or the gateway shuts down.
async fn push(mut socket: WebSocket, state: AppState, _permit: OwnedSemaphorePermit) {
    let mut changes = state.snapshots.clone();
    let mut shutdown = state.shutdown.clone();
    // Something changed since the last push.
    let mut dirty = true;
    let mut last = Instant::now() - PUSH_PERIOD;
    loop {
        let due = last + if dirty { MIN_PUSH_PERIOD } else { PUSH_PERIOD };
        tokio::select! {
            () = tokio::time::sleep_until(due) => {
                last = Instant::now();
                dirty = false;
                changes.mark_unchanged();
                if socket.send(Message::Text(state.state_json().into())).await.is_err() {
                    return;
                }
            }
            changed = changes.changed(), if !dirty => {
                if changed.is_err() {
                    return;
                }
                dirty = true;
            }
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Close(_)) | Err(_)) | None => return,
                Some(Ok(_)) => {}
            },
            () = until_down(&mut shutdown) => {
                let frame = CloseFrame { code: GOING_AWAY, reason: "gateway shutting down".into() };
                let _ = socket.send(Message::Close(Some(frame))).await;
                return;
            }
        }
    }
}

/// Resolves when the gateway shuts down (or its state is gone).
async fn until_down(shutdown: &mut watch::Receiver<bool>) {
    let _ = shutdown.wait_for(|down| *down).await;
}
