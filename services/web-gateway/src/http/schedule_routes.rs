//! The owner's mowing windows, for a mission with a mower's day.
//!
//! | endpoint              | token | answer |
//! |-----------------------|-------|--------|
//! | `GET /api/schedule`   | no    | [`ScheduleView`]: the windows in force, as text |
//! | `PUT /api/schedule`   | yes   | `{"schedule": "mon-fri 09:00-12:00; sat 10:00-16:00"}` -> [`ScheduleView`] |
//!
//! A new schedule is checked as `tankerino_config::day::Schedule` reads
//! one (a window that closes before it opens, an unknown day, no window:
//! 422 with the reason, and nothing is saved), then saved atomically in
//! the mission's state directory, where it takes the place of the
//! configuration's, and the planner is told to read it again. Without a
//! mower's day both answer 404.

use std::path::PathBuf;
use std::sync::Arc;

use axum::extract::rejection::JsonRejection;
use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
use tankerino_config::day::{save_schedule, schedule_in_force, Schedule};
use tankerino_ipc_types::OperatorAction;
use tokio::sync::Mutex;

use super::error::ApiError;
use super::map_routes::internal;
use super::routes::{publish, AppState};

/// The mission's mowing windows and where the owner's are saved.
#[derive(Debug)]
pub struct ScheduleStore {
    path: PathBuf,
    /// The windows in force; held while a new one is saved, so that two
    /// owners saving at once leave the last one saved in force.
    current: Mutex<Schedule>,
}

impl ScheduleStore {
    /// The store of a mission whose configuration has `configured`, the
    /// owner's windows saved at `path`: the saved ones are in force where
    /// they can be read.
    pub fn open(path: PathBuf, configured: Schedule) -> Arc<Self> {
        let (current, passed_over) = schedule_in_force(&path, &configured);
        if let Some(e) = passed_over {
            tracing::warn!("the configuration's windows: {e}");
        }
        Arc::new(Self {
            path,
            current: Mutex::new(current),
        })
    }
}

/// The schedule's JSON, in `GET` and `PUT` answers.
#[derive(Debug, Serialize)]
pub struct ScheduleView {
    /// The windows, as `Schedule::parse` reads them.
    pub schedule: String,
}

/// Body of `PUT /api/schedule`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleBody {
    /// The windows, e.g. `mon-fri 09:00-12:00; sat 10:00-16:00`.
    schedule: String,
}

fn store(state: &AppState) -> Result<&Arc<ScheduleStore>, ApiError> {
    state.schedule.as_ref().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "this mission has no mower's day, so no mowing windows",
        )
    })
}

/// `GET /api/schedule`.
pub async fn get_schedule(State(state): State<AppState>) -> Result<Json<ScheduleView>, ApiError> {
    let store = store(&state)?;
    let schedule = store.current.lock().await.to_text();
    Ok(Json(ScheduleView { schedule }))
}

/// `PUT /api/schedule`: checked, saved, in force.
pub async fn put_schedule(
    State(state): State<AppState>,
    body: Result<Json<ScheduleBody>, JsonRejection>,
) -> Result<Json<ScheduleView>, ApiError> {
    let store = Arc::clone(store(&state)?);
    let Json(body) = body?;
    let schedule = Schedule::parse(&body.schedule).map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("the schedule: {e}"),
        )
    })?;
    let mut current = store.current.lock().await;
    let path = store.path.clone();
    let saved = schedule.clone();
    tokio::task::spawn_blocking(move || save_schedule(&path, &saved))
        .await
        .map_err(internal)?
        .map_err(|e| internal(format!("saving the schedule: {e}")))?;
    *current = schedule;
    let text = current.to_text();
    drop(current);
    tracing::info!(schedule = %text, "the owner saved new mowing windows");
    let _sent = publish(&state.commander, OperatorAction::ScheduleChanged).await?;
    Ok(Json(ScheduleView { schedule: text }))
}
