//! The New Map page's API: saved maps under `DATA_DIR/maps/` (see
//! [`crate::store`]).
//!
//! | endpoint                        | token | answer |
//! |---------------------------------|-------|--------|
//! | `GET /api/maps`                 | no    | `{"dir": "maps", "maps": [...]}`: each a `SavedMap` with `"kind": "map"` or a `SavedGarden` with `"kind": "garden"` (`dir` relative to the data directory) |
//! | `GET /api/maps/{name}/image.png`| no    | the saved map's PNG |
//! | `POST /api/maps/create`         | yes   | create a blank map: `{"name", "width_m", "height_m", "resolution_cm"}` -> 201 `SavedMap` |
//! | `POST /api/maps/check`          | yes   | multipart upload, checked but not saved -> `{"map": SavedMap, "preview": data URI}` |
//! | `POST /api/maps/upload`         | yes   | multipart upload, checked and saved -> 201 the same |
//! | `POST /api/maps/save-current`   | yes   | `{"name"}`: save the map the robot has built -> 201 `SavedMap` |
//!
//! A multipart upload has the fields `name` (text), `map` (a PNG or a ROS
//! map YAML), `image` (the PNG a YAML names) and `resolution_cm` (text, for
//! a bare PNG; default 10). Refusals: 401 without the token, 408 when an
//! upload's body has not come within [`UPLOAD_READ_TIMEOUT`], 409 for a
//! name that exists, 413 over a limit, 415 when the body is not multipart,
//! 422 for a bad name, value or image, 503 while [`MAX_MAPS_IN_PROGRESS`]
//! maps are being created, checked, uploaded or saved, 507 when
//! [`MAX_SAVED_MAPS`](tankerino_map::manage::MAX_SAVED_MAPS) maps are
//! saved. A refused request changes no saved map.
//!
//! The listing names no folder of the machine: `dir` is the maps' folder
//! inside the data directory, and each map is known by its name.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::multipart::{Field, MultipartRejection};
use axum::extract::rejection::JsonRejection;
use axum::extract::{Multipart, Path as UrlPath, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use tankerino_garden::GardenError;
use tankerino_map::b64::png_data_uri;
use tankerino_map::manage::{
    blank, check_name, decode_upload, ManageError, Upload, MAX_MAPS_IN_PROGRESS, MAX_NAME_LEN,
    MAX_UPLOAD_FILE,
};
use tankerino_map::{GridMap, MapError};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::error::ApiError;
use super::routes::AppState;
use crate::store::{Listed, SavedMap, StoreError, MAPS_DIR};

/// Largest body of a multipart upload: a map file, its image and the text
/// fields.
pub const UPLOAD_BODY_LIMIT: usize = 2 * MAX_UPLOAD_FILE as usize + 64 * 1024;
/// An upload's body must have come within this time of its headers; the
/// upload holds one of the [`MAX_MAPS_IN_PROGRESS`] permits meanwhile.
pub const UPLOAD_READ_TIMEOUT: Duration = Duration::from_secs(60);
/// Largest text field of an upload, bytes.
const MAX_TEXT_FIELD: usize = 256;

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        let status = match &e {
            StoreError::BadName | StoreError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            StoreError::Exists(_) => StatusCode::CONFLICT,
            StoreError::NotFound(_) | StoreError::NoGarden(_) => StatusCode::NOT_FOUND,
            StoreError::MapNamed(_) => StatusCode::CONFLICT,
            StoreError::Garden(GardenError::TooLarge { .. }) => StatusCode::PAYLOAD_TOO_LARGE,
            StoreError::Garden(_) | StoreError::Zones(_) => StatusCode::UNPROCESSABLE_ENTITY,
            StoreError::Full => StatusCode::INSUFFICIENT_STORAGE,
            StoreError::TooLarge(_) | StoreError::Map(MapError::TooLarge(_)) => {
                StatusCode::PAYLOAD_TOO_LARGE
            }
            StoreError::Map(_) => StatusCode::UNPROCESSABLE_ENTITY,
            StoreError::Io(_) => StatusCode::INTERNAL_SERVER_ERROR,
        };
        ApiError::new(status, e.to_string())
    }
}

impl From<ManageError> for ApiError {
    fn from(e: ManageError) -> Self {
        StoreError::from(e).into()
    }
}

/// `GET /api/maps`.
#[derive(Debug, Serialize)]
pub struct MapList {
    /// The folder of the saved maps inside the data directory (`--data-dir`):
    /// map NAME is `DATA_DIR/DIR/NAME/map.yaml`. Never a path of the
    /// machine.
    pub dir: &'static str,
    /// The saved maps and gardens, by name, each with its `kind`, `map` or
    /// `garden`.
    pub maps: Vec<Listed>,
}

/// `GET /api/maps`.
pub async fn list(State(state): State<AppState>) -> Result<Json<MapList>, ApiError> {
    let store = state.store.clone();
    let maps = tokio::task::spawn_blocking(move || store.list())
        .await
        .map_err(internal)?;
    Ok(Json(MapList {
        dir: MAPS_DIR,
        maps,
    }))
}

/// `GET /api/maps/{name}/image.png`.
pub async fn image(
    State(state): State<AppState>,
    UrlPath((name, file)): UrlPath<(String, String)>,
) -> Result<Response, ApiError> {
    if file != "image.png" {
        return Err(ApiError::new(StatusCode::NOT_FOUND, "no such map file"));
    }
    let store = state.store.clone();
    let png = tokio::task::spawn_blocking(move || store.image(&name))
        .await
        .map_err(internal)??;
    Ok(png_response(png))
}

/// A PNG answer.
pub fn png_response(png: Vec<u8>) -> Response {
    (
        [(header::CONTENT_TYPE, HeaderValue::from_static("image/png"))],
        png,
    )
        .into_response()
}

pub(super) fn internal(e: impl std::fmt::Display) -> ApiError {
    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
}

/// One of the [`MAX_MAPS_IN_PROGRESS`] permits of a map being created,
/// checked, uploaded or saved; 503 when they are all taken.
pub(super) fn begin(state: &AppState) -> Result<OwnedSemaphorePermit, ApiError> {
    Arc::clone(&state.decoding)
        .try_acquire_owned()
        .map_err(|_| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!(
                    "{MAX_MAPS_IN_PROGRESS} maps are being created, checked or uploaded already, \
                 the most at once; try again when they are done"
                ),
            )
        })
}

/// Runs `job` off the async workers, holding `permit` until the job ends,
/// also when the client has gone.
pub(super) async fn blocking<T: Send + 'static>(
    permit: OwnedSemaphorePermit,
    job: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        job()
    })
    .await
    .map_err(internal)?
}

/// Refuses, before a map is made or read, what saving it would: 409 for a
/// `name` that exists, then 507 when the store is full (any name: an
/// upload's comes with its body).
async fn check_room(state: &AppState, name: Option<&str>) -> Result<(), ApiError> {
    let store = state.store.clone();
    let name = name.map(str::to_owned);
    tokio::task::spawn_blocking(move || match name {
        Some(name) => store.check_new(&name),
        None => store.check_room(),
    })
    .await
    .map_err(internal)??;
    Ok(())
}

/// Body of `POST /api/maps/create`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateBody {
    /// The map's name.
    name: String,
    /// Width, metres.
    width_m: f64,
    /// Height, metres.
    height_m: f64,
    /// Centimetres per cell (default 10).
    #[serde(default = "default_resolution_cm")]
    resolution_cm: f64,
}

fn default_resolution_cm() -> f64 {
    10.0
}

/// `POST /api/maps/create`: a blank map.
pub async fn create(
    State(state): State<AppState>,
    body: Result<Json<CreateBody>, JsonRejection>,
) -> Result<(StatusCode, Json<SavedMap>), ApiError> {
    let Json(body) = body?;
    check_name(&body.name)?;
    let permit = begin(&state)?;
    check_room(&state, Some(&body.name)).await?;
    let store = state.store.clone();
    let saved = blocking(permit, move || {
        let map = blank(body.width_m, body.height_m, body.resolution_cm / 100.0)?;
        Ok(store.save(&body.name, &map, "created")?)
    })
    .await?;
    tracing::info!(name = %saved.name, source = "created", "map saved");
    Ok((StatusCode::CREATED, Json(saved)))
}

/// Body of `POST /api/maps/save-current`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SaveCurrentBody {
    /// The name to save it as.
    name: String,
}

/// `POST /api/maps/save-current`: the map the robot has built, saved.
pub async fn save_current(
    State(state): State<AppState>,
    body: Result<Json<SaveCurrentBody>, JsonRejection>,
) -> Result<(StatusCode, Json<SavedMap>), ApiError> {
    let Json(body) = body?;
    check_name(&body.name)?;
    let grid = state
        .snapshots
        .borrow()
        .map
        .clone()
        .ok_or_else(|| ApiError::new(StatusCode::CONFLICT, "no map received yet"))?;
    let permit = begin(&state)?;
    check_room(&state, Some(&body.name)).await?;
    let store = state.store.clone();
    let saved = blocking(permit, move || {
        let map = grid.to_grid_map();
        if map.free_cells() == 0 {
            return Err(StoreError::Map(MapError::NoFreeCell).into());
        }
        Ok(store.save(&body.name, &map, "mission")?)
    })
    .await?;
    tracing::info!(name = %saved.name, source = "mission", "map saved");
    Ok((StatusCode::CREATED, Json(saved)))
}

/// The answer to an upload: the map's summary and a preview image.
#[derive(Debug, Serialize)]
pub struct Checked {
    /// The summary (as it is or would be saved).
    pub map: SavedMap,
    /// The decoded map as a PNG `data:` URI (free white, occupied black,
    /// unknown grey).
    pub preview: String,
}

/// An upload's fields.
struct Parsed {
    name: String,
    upload: Upload,
}

/// Reads a field to its end, refusing more than `limit` bytes.
async fn read_field(field: &mut Field<'_>, limit: usize) -> Result<Vec<u8>, ApiError> {
    let mut bytes = Vec::new();
    while let Some(chunk) = field.chunk().await.map_err(multipart_error)? {
        if bytes.len() + chunk.len() > limit {
            return Err(ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("an uploaded file is over the limit of {limit} bytes"),
            ));
        }
        bytes.extend_from_slice(&chunk);
    }
    Ok(bytes)
}

fn multipart_error(e: axum::extract::multipart::MultipartError) -> ApiError {
    ApiError::new(e.status(), e.body_text())
}

async fn read_text(field: &mut Field<'_>) -> Result<String, ApiError> {
    let bytes = read_field(field, MAX_TEXT_FIELD).await?;
    String::from_utf8(bytes)
        .map(|s| s.trim().to_owned())
        .map_err(|_| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "a text field is not UTF-8",
            )
        })
}

/// Reads an upload's fields, all within [`UPLOAD_READ_TIMEOUT`].
async fn parse(multipart: Result<Multipart, MultipartRejection>) -> Result<Parsed, ApiError> {
    tokio::time::timeout(UPLOAD_READ_TIMEOUT, read_fields(multipart))
        .await
        .map_err(|_| {
            ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                format!(
                    "the upload did not arrive within {} s",
                    UPLOAD_READ_TIMEOUT.as_secs()
                ),
            )
        })?
}

async fn read_fields(multipart: Result<Multipart, MultipartRejection>) -> Result<Parsed, ApiError> {
    let mut multipart = multipart.map_err(|r| ApiError::new(r.status(), r.body_text()))?;
    let mut name = None;
    let mut upload = Upload::default();
    let mut seen_map = false;
    while let Some(mut field) = multipart.next_field().await.map_err(multipart_error)? {
        let key = field.name().unwrap_or_default().to_owned();
        match key.as_str() {
            "name" => name = Some(read_text(&mut field).await?),
            "resolution_cm" => {
                let text = read_text(&mut field).await?;
                if !text.is_empty() {
                    let v = text.parse::<f64>().map_err(|_| {
                        ApiError::new(
                            StatusCode::UNPROCESSABLE_ENTITY,
                            "resolution_cm is not a number",
                        )
                    })?;
                    upload.resolution_m = Some(v / 100.0);
                }
            }
            "map" => {
                upload.map = read_field(&mut field, MAX_UPLOAD_FILE as usize).await?;
                seen_map = true;
            }
            "image" => {
                let image = read_field(&mut field, MAX_UPLOAD_FILE as usize).await?;
                upload.image = (!image.is_empty()).then_some(image);
            }
            other => {
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    format!(
                        "unknown upload field {:?}; expected name, map, image, resolution_cm",
                        other.chars().take(MAX_NAME_LEN).collect::<String>()
                    ),
                ))
            }
        }
    }
    if !seen_map {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "the upload has no `map` file",
        ));
    }
    Ok(Parsed {
        name: name.unwrap_or_default(),
        upload,
    })
}

fn checked(name: &str, map: &GridMap, source: &str) -> Checked {
    Checked {
        map: SavedMap::of(name, map, source),
        preview: png_data_uri(&tankerino_map::encode_png(map)),
    }
}

/// `POST /api/maps/check`: decodes an upload and shows it, saves nothing.
pub async fn check(
    State(state): State<AppState>,
    multipart: Result<Multipart, MultipartRejection>,
) -> Result<Json<Checked>, ApiError> {
    let permit = begin(&state)?;
    let Parsed { name, upload } = parse(multipart).await?;
    let answer = blocking(permit, move || {
        let map = decode_upload(&upload)?;
        Ok(checked(&name, &map, "uploaded"))
    })
    .await?;
    Ok(Json(answer))
}

/// `POST /api/maps/upload`: decodes an upload and saves it.
pub async fn upload(
    State(state): State<AppState>,
    multipart: Result<Multipart, MultipartRejection>,
) -> Result<(StatusCode, Json<Checked>), ApiError> {
    let permit = begin(&state)?;
    check_room(&state, None).await?;
    let Parsed { name, upload } = parse(multipart).await?;
    check_name(&name)?;
    let store = state.store.clone();
    let answer = blocking(permit, move || {
        let map = decode_upload(&upload)?;
        let preview = png_data_uri(&tankerino_map::encode_png(&map));
        let saved = store.save(&name, &map, "uploaded")?;
        Ok(Checked {
            map: saved,
            preview,
        })
    })
    .await?;
    tracing::info!(name = %answer.map.name, source = "uploaded", "map saved");
    Ok((StatusCode::CREATED, Json(answer)))
}

/// Shared by the map handlers: the [`MAX_MAPS_IN_PROGRESS`] permits of the
/// maps being created, checked, uploaded or saved at once.
pub fn map_permits() -> Arc<Semaphore> {
    Arc::new(Semaphore::new(MAX_MAPS_IN_PROGRESS))
}
