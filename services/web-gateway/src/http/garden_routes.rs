//! The gardens' API: the mission's garden, and the owner's saved gardens
//! (see [`crate::store`]).
//!
//! | endpoint               | token | answer |
//! |------------------------|-------|--------|
//! | `GET /api/garden`      | no    | the mission's garden, its GeoJSON text as read and checked when the gateway started; 404 when the mission's map is not a garden |
//! | `PUT /api/gardens/{name}` | yes | a garden's GeoJSON as the body: checked, then saved as `DATA_DIR/maps/NAME/garden.geojson` -> 201 (new) or 200 (replaced) [`SavedGarden`] |
//! | `GET /api/gardens/{name}` | no  | the saved garden's GeoJSON text |
//! | `PUT /api/gardens/{name}/zones` | yes | `{"zones": ["front", ...]}`: the zones to mow, in order -> [`ZonePick`] |
//! | `GET /api/gardens/{name}/zones` | no  | [`ZonePick`]: the garden's zones and the ones to mow |
//!
//! A garden is refused with one message that names the feature (the
//! [`GardenError`](tankerino_garden::GardenError) text, `{"error": ...}`):
//! 413 over [`GARDEN_BODY_LIMIT`] (the garden's own size limit), 422 for
//! a garden that is not GeoJSON, has a coordinate that is not a number, a
//! self-intersecting polygon, overlapping zones, duplicate names, a no-go
//! area covering a zone and the rest of the garden's rules. Also 401
//! without the token, 409 for the name of a raster map, 422 for a bad
//! name, 503 while
//! [`MAX_MAPS_IN_PROGRESS`](tankerino_map::manage::MAX_MAPS_IN_PROGRESS)
//! maps or gardens are being
//! saved, 507 when the store is full. A refused request writes nothing.
//! The pick of zones is refused with 422 when it is empty, names a zone
//! the garden does not have or one twice, 404 when there is no such
//! garden.

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, JsonRejection};
use axum::extract::{Path as UrlPath, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use tankerino_garden::{GardenError, MAX_FILE_BYTES};

use super::error::ApiError;
use super::map_routes::{begin, blocking, internal};
use super::routes::AppState;
use crate::garden::MissionGarden;
use crate::store::{GardenSave, SavedGarden, ZonePick};

/// Largest body of `PUT /api/gardens/{name}`: the garden's own limit,
/// [`MAX_FILE_BYTES`] (4 MiB), so that every garden `tankerino sim` reads
/// can be saved.
pub const GARDEN_BODY_LIMIT: usize = MAX_FILE_BYTES;

/// Whether `path` is a garden's, whose body may be [`GARDEN_BODY_LIMIT`].
pub fn is_garden_upload(path: &str) -> bool {
    path.strip_prefix("/api/gardens/")
        .is_some_and(|name| !name.is_empty() && !name.contains('/'))
}

/// The answer to a garden body over [`GARDEN_BODY_LIMIT`], `declared`
/// bytes long if its length is known: the garden's own refusal.
pub fn too_large(declared: Option<u64>) -> ApiError {
    let message = match declared {
        Some(bytes) => GardenError::TooLarge {
            bytes: usize::try_from(bytes).unwrap_or(usize::MAX),
            limit: MAX_FILE_BYTES,
        }
        .to_string(),
        None => {
            format!("the garden file is more than the {MAX_FILE_BYTES} bytes a garden may have")
        }
    };
    ApiError::new(StatusCode::PAYLOAD_TOO_LARGE, message)
}

/// The media type of a garden's text.
pub const GEOJSON_TYPE: &str = "application/geo+json";

/// A GeoJSON answer.
fn geojson_response(text: Bytes) -> Response {
    (
        [(header::CONTENT_TYPE, HeaderValue::from_static(GEOJSON_TYPE))],
        text,
    )
        .into_response()
}

/// `GET /api/garden`: the mission's garden.
pub async fn mission_garden(State(state): State<AppState>) -> Result<Response, ApiError> {
    match &state.info.garden {
        MissionGarden::Loaded { text, .. } => Ok(geojson_response(text.clone())),
        MissionGarden::NotAGarden => Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "the mission's map is not a garden: it runs on a raster map",
        )),
        MissionGarden::Unreadable(why) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("the mission's garden cannot be served: {why}"),
        )),
    }
}

/// `PUT /api/gardens/{name}`: checks the garden in the body and saves it.
pub async fn put_garden(
    State(state): State<AppState>,
    UrlPath(name): UrlPath<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<(StatusCode, Json<SavedGarden>), ApiError> {
    let permit = begin(&state)?;
    let body = body.map_err(|r| {
        if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            too_large(None)
        } else {
            ApiError::new(r.status(), r.body_text())
        }
    })?;
    let store = state.store.clone();
    let (saved, how) = blocking(permit, move || Ok(store.save_garden(&name, &body)?)).await?;
    tracing::info!(name = %saved.name, ?how, "garden saved");
    let status = match how {
        GardenSave::Created => StatusCode::CREATED,
        GardenSave::Replaced => StatusCode::OK,
    };
    Ok((status, Json(saved)))
}

/// `GET /api/gardens/{name}`: the saved garden's text.
pub async fn get_garden(
    State(state): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> Result<Response, ApiError> {
    let store = state.store.clone();
    let text = tokio::task::spawn_blocking(move || store.garden(&name))
        .await
        .map_err(internal)??;
    Ok(geojson_response(Bytes::from(text)))
}

/// Body of `PUT /api/gardens/{name}/zones`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZonesBody {
    /// The zones to mow, in the order to mow them.
    zones: Vec<String>,
}

/// `PUT /api/gardens/{name}/zones`: the owner's pick of the zones to mow.
pub async fn put_zones(
    State(state): State<AppState>,
    UrlPath(name): UrlPath<String>,
    body: Result<Json<ZonesBody>, JsonRejection>,
) -> Result<Json<ZonePick>, ApiError> {
    let Json(body) = body?;
    let permit = begin(&state)?;
    let store = state.store.clone();
    let pick = blocking(permit, move || Ok(store.save_zones(&name, &body.zones)?)).await?;
    Ok(Json(pick))
}

/// `GET /api/gardens/{name}/zones`: the garden's zones and those to mow.
pub async fn get_zones(
    State(state): State<AppState>,
    UrlPath(name): UrlPath<String>,
) -> Result<Json<ZonePick>, ApiError> {
    let store = state.store.clone();
    let pick = tokio::task::spawn_blocking(move || store.zones(&name))
        .await
        .map_err(internal)??;
    Ok(Json(pick))
}
