//! The gardens' API: the mission's garden, and the owner's saved gardens
//! (see [`crate::store`]).
//!
//! | endpoint               | token | answer |
//! |------------------------|-------|--------|
//! | `GET /api/garden`      | no    | the mission's garden, its GeoJSON text as read and checked when the gateway started; 404 when the mission's map is not a garden |

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::routes::AppState;
use crate::garden::MissionGarden;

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
