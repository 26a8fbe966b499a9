//! The endpoints of the map layers, the mission record and the report.
//!
//! | endpoint                            | answer |
//! |-------------------------------------|--------|
//! | `GET /api/map/{layer}.png`          | the live map's layer (`combined`, `obstacles`, `visited`, `explored`), one pixel per cell, north up; header `x-map-version` |
//! | `GET /api/trajectory?from=K`        | `{"generation", "total", "from", "points": [[x, y], ...]}`: the estimated trajectory from point K on |
//! | `GET /api/history`                  | `{"snapshots": [{"id", "t_s", "pose", "track_len", "counts"}...]}`, oldest first |
//! | `GET /api/history/{id}/{layer}.png` | a snapshot's layer |
//! | `GET /api/report`                   | the report document (see [`tankerino_report::page`]) |
//!
//! None needs the token: they only read.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use tankerino_report::page;
use tankerino_report::recording::SnapshotError;

use super::error::ApiError;
use super::map_routes::png_response;
use super::routes::AppState;
use super::view::{CoverageView, TruthView};
use crate::map::Layer;
use crate::record::{Sample, SnapshotMeta};

fn internal(e: impl std::fmt::Display) -> ApiError {
    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
}

/// The layer named by a file name like `visited.png`.
fn layer_of(file: &str) -> Result<Layer, ApiError> {
    file.strip_suffix(".png")
        .and_then(Layer::from_name)
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                "no such layer; one of combined, obstacles, visited, explored (.png)",
            )
        })
}

/// The live map's layer as a PNG, encoded once per map version and layer.
pub async fn layer(state: &AppState, layer: Layer) -> Result<Response, ApiError> {
    let map = state
        .snapshots
        .borrow()
        .map
        .clone()
        .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, "no map received yet"))?;
    let version = map.version();
    let mut cache = state.png_cache.lock().await;
    let png = match cache.get(&layer) {
        Some((v, png)) if *v == version => png.clone(),
        _ => {
            let encoded = tokio::task::spawn_blocking(move || map.layer_png(layer))
                .await
                .map_err(internal)?
                .map_err(|e| internal(format!("cannot encode the map: {e}")))?;
            let png = Bytes::from(encoded);
            cache.insert(layer, (version, png.clone()));
            png
        }
    };
    drop(cache);
    let mut response = png_response(png.to_vec());
    if let Ok(v) = HeaderValue::from_str(&version.to_string()) {
        response.headers_mut().insert("x-map-version", v);
    }
    Ok(response)
}

/// `GET /api/map` (the combined layer).
pub async fn map_png(State(state): State<AppState>) -> Result<Response, ApiError> {
    layer(&state, Layer::Combined).await
}

/// `GET /api/map/{layer}.png`.
pub async fn map_layer(
    State(state): State<AppState>,
    UrlPath(file): UrlPath<String>,
) -> Result<Response, ApiError> {
    layer(&state, layer_of(&file)?).await
}

/// The query of `GET /api/trajectory`.
#[derive(Debug, Deserialize)]
pub struct TrajectoryQuery {
    /// The first point wanted.
    #[serde(default)]
    from: usize,
}

/// `GET /api/trajectory`.
#[derive(Debug, Serialize)]
pub struct TrajectoryView {
    /// Changes when the trajectory was thinned: reload it from 0.
    pub generation: u64,
    /// Points kept.
    pub total: usize,
    /// Index of the first point in `points`.
    pub from: usize,
    /// Points `[x, y]`, metres in the world frame.
    pub points: Vec<[f32; 2]>,
}

/// `GET /api/trajectory?from=K`.
pub async fn trajectory(
    State(state): State<AppState>,
    query: Result<Query<TrajectoryQuery>, QueryRejection>,
) -> Result<Json<TrajectoryView>, ApiError> {
    let Query(q) = query?;
    let recorder = state.recorder.lock();
    let r = recorder.record();
    let from = q.from.min(r.track.len());
    Ok(Json(TrajectoryView {
        generation: r.track_generation,
        total: r.track.len(),
        from,
        points: r.track[from..].to_vec(),
    }))
}

/// One entry of `GET /api/history`.
#[derive(Debug, Serialize)]
pub struct SnapshotView {
    /// The snapshot's ID, for its images.
    pub id: u64,
    /// Mission time, seconds.
    pub t_s: f64,
    /// The estimated pose then: x, y, theta.
    pub pose: [f64; 3],
    /// Trajectory points recorded by then.
    pub track_len: usize,
    /// The map's counts then.
    pub counts: Sample,
}

impl From<&SnapshotMeta> for SnapshotView {
    fn from(s: &SnapshotMeta) -> Self {
        Self {
            id: s.id,
            t_s: s.t_s,
            pose: s.pose,
            track_len: s.track_len,
            counts: s.counts,
        }
    }
}

/// `GET /api/history`.
pub async fn history(State(state): State<AppState>) -> Json<Value> {
    let recorder = state.recorder.lock();
    let list: Vec<SnapshotView> = recorder
        .record()
        .snapshots
        .iter()
        .map(SnapshotView::from)
        .collect();
    Json(json!({ "snapshots": list }))
}

/// `GET /api/history/{id}/{layer}.png`.
pub async fn history_layer(
    State(state): State<AppState>,
    path: Result<UrlPath<(u64, String)>, PathRejection>,
) -> Result<Response, ApiError> {
    let UrlPath((id, file)) = path.map_err(|r| ApiError::new(r.status(), r.body_text()))?;
    let layer = layer_of(&file)?;
    let recorder = state.recorder.clone();
    let png = tokio::task::spawn_blocking(move || {
        recorder.snapshot(id).map(|(_, grid)| grid.layer_png(layer))
    })
    .await
    .map_err(internal)?
    .map_err(|e| match e {
        SnapshotError::Unknown(_) => ApiError::new(StatusCode::NOT_FOUND, e.to_string()),
        _ => internal(e),
    })?
    .map_err(internal)?;
    Ok(png_response(png))
}

/// The top of the live report.
#[derive(Debug, Serialize)]
pub struct LiveHeading<'a> {
    /// The map's name.
    pub map: &'a str,
    /// The planner.
    pub planner: String,
    /// "simulation" or "arduino".
    pub run_mode: &'a str,
    /// The mission's state ("idle", "running", ...).
    pub state: &'static str,
    /// "automatic" or "manual".
    pub mode: &'static str,
    /// The supervisor stopped the robot safely.
    pub safe_stopped: bool,
    /// The simulator's ground truth, null without one.
    pub truth: Option<TruthView>,
    /// Coverage counted on the map, null before a map.
    pub coverage: Option<CoverageView>,
    /// Notes for the reader (none live).
    pub notes: Vec<String>,
}

/// `GET /api/report`: the live report document.
pub async fn report_document(State(state): State<AppState>) -> Response {
    let snapshot = Arc::clone(&state.snapshots.borrow());
    let now = std::time::Instant::now();
    let t = state.recorder.mission_time_s(&snapshot, now);
    let view = super::view::state(&snapshot, &state.info, now);
    let heading = LiveHeading {
        map: &state.info.map_name,
        planner: view.mission.planner,
        run_mode: &state.info.run_mode,
        state: view.mission.state,
        mode: view.mode,
        safe_stopped: view.safe_stopped,
        truth: view.truth,
        coverage: view.coverage,
        notes: Vec::new(),
    };
    let link = snapshot
        .link
        .map(|l| tankerino_model::link::LinkCounters::from(&l.value));
    let messages = page::messages(t, link.as_ref(), &snapshot.commands);
    let geometry = snapshot.map.as_ref().map(|m| m.geometry());
    let layers = snapshot
        .map
        .as_ref()
        .map_or_else(Vec::new, |m| page::live_layers(m.version()));
    let recorder = state.recorder.lock();
    let doc = page::document(
        true,
        heading,
        None,
        recorder.record(),
        messages,
        layers,
        geometry.as_ref(),
    );
    // Serialized while the record is locked; the lock is released at once.
    let response = Json(doc).into_response();
    drop(recorder);
    response
}
