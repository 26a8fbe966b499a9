//! The pages, each one HTML file with inline CSS and its script served
//! beside it from `/assets/` (no build step, nothing from a CDN): `GET /`
//! the dashboard, `GET /maps` the New Map page, `GET /report` the mission
//! report; and the login link `/?token=TOKEN`, which sets the login cookie
//! and redirects to `/` so the token leaves the address bar. The content
//! security policy runs scripts from this gateway only, never inline ones,
//! so an injected `<script>` or event attribute does not run.

use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use serde::Deserialize;

use super::routes::AppState;

/// The dashboard page.
pub const DASHBOARD: &str = include_str!("dashboard.html");
/// The New Map page.
pub const MAPS: &str = include_str!("maps.html");
/// The scripts of the pages, by file name under `/assets/`.
const SCRIPTS: [(&str, &str); 3] = [
    ("dashboard.js", include_str!("dashboard.js")),
    ("maps.js", include_str!("maps.js")),
    ("report.js", tankerino_report::page::REPORT_SCRIPT),
];

/// What the page may load and run: only itself and this gateway.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; \
     style-src 'unsafe-inline'; img-src 'self' blob: data:; connect-src 'self' ws: wss:; \
     base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// The query of `GET /`.
#[derive(Debug, Deserialize)]
pub struct LoginQuery {
    /// The token from the login link.
    token: Option<String>,
}

/// An HTML page with the content security policy.
fn html(page: String) -> Response {
    let mut response = Html(page).into_response();
    response.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    response
}

/// `GET /assets/{file}`: a page's script.
pub async fn asset(Path(file): Path<String>) -> Response {
    match SCRIPTS.iter().find(|(name, _)| *name == file) {
        Some((_, script)) => (
            [(
                header::CONTENT_TYPE,
                HeaderValue::from_static("text/javascript; charset=utf-8"),
            )],
            *script,
        )
            .into_response(),
        None => {
            super::error::ApiError::new(StatusCode::NOT_FOUND, format!("no such asset: {file}"))
                .into_response()
        }
    }
}

/// `GET /maps`: the New Map page.
pub async fn maps() -> Response {
    html(MAPS.to_owned())
}

/// `GET /report`: the live mission report.
pub async fn report() -> Response {
    html(tankerino_report::page::REPORT_PAGE.to_owned())
}

/// Serves the dashboard, or logs in with `?token=`.
pub async fn index(
    State(state): State<AppState>,
    query: Result<Query<LoginQuery>, QueryRejection>,
) -> Response {
    let token = query.ok().and_then(|Query(q)| q.token);
    match token {
        None => html(DASHBOARD.to_owned()),
        Some(token) if state.auth.token_matches(&token) => {
            let mut response = (StatusCode::SEE_OTHER, [(header::LOCATION, "/")]).into_response();
            if let Ok(cookie) = HeaderValue::from_str(&state.auth.login_cookie()) {
                response.headers_mut().insert(header::SET_COOKIE, cookie);
            }
            response
        }
        Some(_) => (
            StatusCode::UNAUTHORIZED,
            Html(
                "<!doctype html><meta charset=utf-8><title>Tankerino</title>\
                 <p>This login link has a wrong token. Use the link the gateway printed on start.</p>",
            ),
        )
            .into_response(),
    }
}
