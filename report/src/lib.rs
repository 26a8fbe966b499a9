//! Tankerino's mission report, typed in one place: what `report.json`
//! holds, what is kept of a mission over time, and the page that shows
//! both.
//!
//! The supervisor (`tankerino sim`) writes `report.json` with [`Report`]
//! and beside it the offline page ([`report_html`], from
//! [`ReportData::load`] of the mission's data directory); the web gateway
//! keeps the mission [`record`] as the mission goes, in the files of
//! [`recording`], and serves the same page live. Sans-IO but for files:
//! no iceoryx2 port, no HTTP, no async runtime. The map comes as the
//! mapper's tiles put together ([`tankerino_map_layers::assembled`]) or as
//! the mapper's saved layers ([`tankerino_map_layers::persist`]).
//!
//! - [`schema`]: [`Report`] and its sections, CONTRACT.md's fields of
//!   `report.json`, read back by the offline report; an older file that
//!   lacks a newer field still reads.
//! - [`record`]: the mission record (cell counts over time, trajectory,
//!   map snapshots, command counts) and its sans-IO [`record::Recorder`].
//! - [`recording`]: the record's files in `DATA_DIR/state/web-gateway/`.
//! - [`page`]: the report document ([`page::Document`]) the page's script
//!   reads, the page and its script, and the offline page.

pub mod page;
pub mod record;
pub mod recording;
pub mod schema;

pub use page::{report_html, ReportData};
pub use schema::{
    Coverage, DayFigures, Link, Localization, PathStats, PowerCutFigures, ReadError, Report,
    Safety, SupervisorStats, Throughput, ZoneSummary, REPORT_FILE,
};
