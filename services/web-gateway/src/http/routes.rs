//! The HTTP API: the router with its middleware, and the handlers of the
//! JSON endpoints.
//!
//! | endpoint              | token | answer                                  |
//! |-----------------------|-------|-----------------------------------------|
//! | `GET /`               | no    | the dashboard; `?token=` logs in        |
//! | `GET /maps`, `/report`| no    | the New Map page, the report page       |
//! | `GET /assets/{file}`  | no    | the pages' scripts                      |
//! | `GET /api/state`      | no    | [`super::view::StateView`]              |
//! | `GET /api/map`        | no    | the map as a PNG, 404 before the first  |
//! | `GET /api/path`       | no    | [`super::view::PathView`]               |
//! | `GET /api/garden`     | no    | the mission's garden (GeoJSON), 404 on a raster map |
//! | `PUT`, `GET /api/gardens/{name}[/zones]` | PUT | saved gardens and the zones to mow |
//! | `GET /api/session`    | no    | `{"authorized": bool}`                  |
//! | `POST /api/autopilot` | yes   | `{"on": bool}` -> [`CommandAck`]        |
//! | `POST /api/drive`     | yes   | `{"command": "forward", ...}` (also `increase`, `decrease`, `blade_on`, `blade_off`) -> ack |
//! | `GET /api/live`       | yes   | WebSocket of state JSON, on change, 5 to 20 Hz |
//! | `GET`, `PUT /api/schedule` | PUT | the mowing windows ([`super::schedule_routes`]) |
//!
//! The layer, trajectory, history and report endpoints are in
//! [`super::record_routes`], the saved maps' in [`super::map_routes`], the
//! gardens' in [`super::garden_routes`].
//!
//! Every request passes the rate limiter (429), the host check (421, see
//! [`super::auth`]) and the body limit (413);
//! the routes that change something, and the WebSocket, pass the origin
//! check (403) and the token check (401) before their handler runs.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post, put};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use tankerino_ipc_types::OperatorAction;
use tokio::sync::{watch, Mutex, Semaphore};

use super::auth::{self, SharedAuth};
use super::error::ApiError;
use super::garden_routes::{self, GARDEN_BODY_LIMIT};
use super::map_routes::{self, UPLOAD_BODY_LIMIT};
use super::rate_limit::{self, SharedLimiter};
use super::record_routes;
use super::schedule_routes::{self, ScheduleStore};
use super::view::{self, action_name, RecordInfo, ServerInfo};
use super::{live, page};
use crate::bridge::mirror::Snapshot;
use crate::bridge::{Commander, PublishError};
use crate::map::Layer;
use crate::recording::SharedRecorder;
use crate::store::MapStore;

/// Largest request body accepted, bytes.
pub const BODY_LIMIT: usize = 64 * 1024;
/// How long a handler waits for the IPC thread to publish a command.
const PUBLISH_TIMEOUT: Duration = Duration::from_secs(2);

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    /// Facts about this gateway.
    pub info: Arc<ServerInfo>,
    /// The credentials check.
    pub auth: SharedAuth,
    /// The latest state from the IPC thread.
    pub snapshots: watch::Receiver<Arc<Snapshot>>,
    /// Publishes operator commands.
    pub commander: Commander,
    /// The last encoded image of each map layer and the map version it shows.
    pub png_cache: Arc<Mutex<HashMap<Layer, (u64, Bytes)>>>,
    /// The mission record.
    pub recorder: SharedRecorder,
    /// The saved maps.
    pub store: MapStore,
    /// Bounds the uploads decoded at once.
    pub decoding: Arc<Semaphore>,
    /// Becomes true when the gateway shuts down.
    pub shutdown: watch::Receiver<bool>,
    /// Bounds the number of WebSocket clients.
    pub live_clients: Arc<Semaphore>,
    /// The mowing windows, for a mission with a mower's day.
    pub schedule: Option<Arc<ScheduleStore>>,
}

impl AppState {
    /// The current state as JSON text.
    pub fn state_json(&self) -> String {
        let snapshot = Arc::clone(&self.snapshots.borrow());
        let now = Instant::now();
        let mut view = view::state(&snapshot, &self.info, now);
        let t = self.recorder.mission_time_s(&snapshot, now);
        view.record = Some(RecordInfo::of(self.recorder.lock().record(), t));
        serde_json::to_string(&view)
            .unwrap_or_else(|e| format!(r#"{{"error":"cannot encode the state: {e}"}}"#))
    }
}

/// The whole application: routes and middleware.
pub fn router(state: AppState, limiter: SharedLimiter) -> Router {
    let protected = Router::new()
        .route("/api/autopilot", post(autopilot))
        .route("/api/schedule", put(schedule_routes::put_schedule))
        .route("/api/drive", post(drive))
        .route("/api/live", get(live::upgrade))
        .route("/api/maps/create", post(map_routes::create))
        .route("/api/maps/save-current", post(map_routes::save_current))
        .route(
            "/api/gardens/{name}",
            put(garden_routes::put_garden).layer(DefaultBodyLimit::max(GARDEN_BODY_LIMIT)),
        )
        .route("/api/gardens/{name}/zones", put(garden_routes::put_zones))
        .route(
            "/api/maps/check",
            post(map_routes::check).layer(DefaultBodyLimit::max(UPLOAD_BODY_LIMIT)),
        )
        .route(
            "/api/maps/upload",
            post(map_routes::upload).layer(DefaultBodyLimit::max(UPLOAD_BODY_LIMIT)),
        )
        .route_layer(middleware::from_fn_with_state(
            state.auth.clone(),
            auth::require_token,
        ))
        .route_layer(middleware::from_fn_with_state(
            state.auth.clone(),
            auth::same_origin,
        ));
    Router::new()
        .route("/", get(page::index))
        .route("/maps", get(page::maps))
        .route("/report", get(page::report))
        .route("/assets/{file}", get(page::asset))
        .route("/api/state", get(state_handler))
        .route("/api/map", get(record_routes::map_png))
        .route("/api/map/{file}", get(record_routes::map_layer))
        .route("/api/path", get(path))
        .route("/api/garden", get(garden_routes::mission_garden))
        .route("/api/trajectory", get(record_routes::trajectory))
        .route("/api/history", get(record_routes::history))
        .route(
            "/api/history/{id}/{file}",
            get(record_routes::history_layer),
        )
        .route("/api/report", get(record_routes::report_document))
        .route("/api/maps", get(map_routes::list))
        .route("/api/maps/{name}/{file}", get(map_routes::image))
        .route("/api/gardens/{name}", get(garden_routes::get_garden))
        .route("/api/gardens/{name}/zones", get(garden_routes::get_zones))
        .route("/api/session", get(session))
        .route("/api/schedule", get(schedule_routes::get_schedule))
        .merge(protected)
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn(body_limit))
        .layer(middleware::from_fn_with_state(
            state.auth.clone(),
            auth::known_host,
        ))
        .layer(middleware::from_fn_with_state(limiter, rate_limit::limit))
        // Outermost, so that every answer has them, 429 and 421 too.
        .layer(middleware::map_response(security_headers))
        .with_state(state)
}

/// The body limit of a request path: [`UPLOAD_BODY_LIMIT`] for map
/// uploads, [`GARDEN_BODY_LIMIT`] for a garden, [`BODY_LIMIT`] for
/// everything else.
pub fn body_limit_of(path: &str) -> usize {
    match path {
        "/api/maps/check" | "/api/maps/upload" => UPLOAD_BODY_LIMIT,
        p if garden_routes::is_garden_upload(p) => GARDEN_BODY_LIMIT,
        _ => BODY_LIMIT,
    }
}

/// Middleware: 413 at once when the declared body is over the limit (a
/// body without a length is cut by [`DefaultBodyLimit`] as it is read).
async fn body_limit(request: Request, next: Next) -> Response {
    let limit = body_limit_of(request.uri().path());
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        if garden_routes::is_garden_upload(request.uri().path()) {
            return garden_routes::too_large(declared).into_response();
        }
        return ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("request body over the limit of {limit} bytes"),
        )
        .into_response();
    }
    next.run(request).await
}

/// Adds headers that keep the answers out of frames, caches and sniffers.
async fn security_headers(mut response: Response) -> Response {
    let h = response.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        format!("no such endpoint: {}", uri.path()),
    )
}

async fn state_handler(State(state): State<AppState>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        state.state_json(),
    )
        .into_response()
}

async fn path(State(state): State<AppState>) -> Json<view::PathView> {
    let snapshot = Arc::clone(&state.snapshots.borrow());
    Json(view::path(snapshot.path.as_deref()))
}

/// `GET /api/session`.
#[derive(Debug, Serialize)]
struct SessionView {
    /// The request carries the token (header or cookie).
    authorized: bool,
}

async fn session(State(state): State<AppState>, headers: HeaderMap) -> Json<SessionView> {
    Json(SessionView {
        authorized: state.auth.is_authorized(&headers),
    })
}

/// Body of `POST /api/autopilot`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AutopilotBody {
    /// Autopilot on (automatic mode) or off (manual mode, the robot stops).
    on: bool,
}

/// A manual drive command.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DriveCommand {
    Forward,
    Backward,
    Left,
    Right,
    Stop,
    Scan,
    /// The next larger manual step.
    Increase,
    /// The next smaller manual step.
    Decrease,
    /// The blade on (manual mode).
    BladeOn,
    /// The blade off (manual mode).
    BladeOff,
}

impl From<DriveCommand> for OperatorAction {
    fn from(c: DriveCommand) -> Self {
        match c {
            DriveCommand::Forward => Self::Forward,
            DriveCommand::Backward => Self::Backward,
            DriveCommand::Left => Self::Left,
            DriveCommand::Right => Self::Right,
            DriveCommand::Stop => Self::Stop,
            DriveCommand::Scan => Self::Scan,
            DriveCommand::Increase => Self::IncreaseStep,
            DriveCommand::Decrease => Self::DecreaseStep,
            DriveCommand::BladeOn => Self::BladeOn,
            DriveCommand::BladeOff => Self::BladeOff,
        }
    }
}

/// Body of `POST /api/drive`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DriveBody {
    command: DriveCommand,
}

/// The answer to a published operator command.
#[derive(Debug, Serialize)]
pub struct CommandAck {
    /// Always true: failures are error answers.
    pub ok: bool,
    /// The action's name, e.g. "forward" or "autopilot-on".
    pub action: &'static str,
    /// The command's sequence number.
    pub seq: u64,
}

async fn autopilot(
    State(state): State<AppState>,
    body: Result<Json<AutopilotBody>, JsonRejection>,
) -> Result<Json<CommandAck>, ApiError> {
    let Json(body) = body?;
    let action = if body.on {
        OperatorAction::AutopilotOn
    } else {
        OperatorAction::AutopilotOff
    };
    publish(&state.commander, action).await
}

/// `POST /api/drive`: manual mode only, but for `stop`, which stops the
/// robot in either mode, and `increase` and `decrease`, which change the
/// manual step in either mode. In automatic mode the planner would ignore
/// a drive or blade command, so it is refused (409) with the reason.
async fn drive(
    State(state): State<AppState>,
    body: Result<Json<DriveBody>, JsonRejection>,
) -> Result<Json<CommandAck>, ApiError> {
    let Json(body) = body?;
    let automatic = state
        .snapshots
        .borrow()
        .mission
        .as_ref()
        .is_some_and(|m| m.value.autopilot);
    let action = OperatorAction::from(body.command);
    if automatic && !action.works_in_automatic() {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "manual drive needs manual mode: switch the autopilot off first",
        ));
    }
    publish(&state.commander, action).await
}

pub(super) async fn publish(
    commander: &Commander,
    action: OperatorAction,
) -> Result<Json<CommandAck>, ApiError> {
    let unavailable =
        |e: PublishError| ApiError::new(StatusCode::SERVICE_UNAVAILABLE, e.to_string());
    let sent = tokio::time::timeout(PUBLISH_TIMEOUT, commander.publish(action))
        .await
        .map_err(|_| {
            ApiError::new(
                StatusCode::GATEWAY_TIMEOUT,
                "the IPC thread did not answer in time",
            )
        })?
        .map_err(unavailable)?;
    Ok(Json(CommandAck {
        ok: true,
        action: action_name(sent.action),
        seq: sent.seq,
    }))
}
