//! The mission report: the thesis' tables (messages overview, maps
//! overview over time, visited percentage over time) with charts, and the
//! map layers as images.
//!
//! One page, `report.html`, draws both forms from one JSON document, a
//! [`Document`]:
//!
//! - live, at the web gateway's `GET /report`: the page fetches
//!   `GET /api/report` every two seconds; the layer images are the
//!   gateway's layer endpoints ([`live_layers`]);
//! - offline, [`report_html`]: the document is written into the page and
//!   the layer images are `data:` URIs, so the file reads without a
//!   network or a server. The supervisor writes it next to `report.json`.
//!
//! Every number comes from what the services published (the serial
//! gateway's link counters, the planner's command requests, the mapper's
//! layers, the simulator's ground truth) or from `report.json`. Counters
//! of the thesis that no service publishes are listed under "not
//! published" instead of being shown as numbers: see [`NOT_PUBLISHED`].
//!
//! The page's script (`report.js`) reads the document's fields by these
//! names; a unit test pins them.

use std::path::Path;

use serde::Serialize;
use tankerino_map::b64::png_data_uri;
use tankerino_map_layers::assembled::{Layer, MapGeometry, MapGrid};
use tankerino_model::link::LinkCounters;

use crate::record::{CommandCounts, Record, Sample};
use crate::recording::{load_record, read_snapshot, RECORD_DIR};
use crate::schema::Report;

/// The report page; the offline form replaces [`DATA_SLOT`] with the
/// document and [`SCRIPT_TAG`] with the script itself.
pub const REPORT_PAGE: &str = include_str!("report.html");
/// The report page's script, served as `/assets/report.js` (the live
/// page) or written into the offline page.
pub const REPORT_SCRIPT: &str = include_str!("report.js");
/// Where the document goes in [`REPORT_PAGE`] (`null` for the live page,
/// which fetches it): a JSON data block, which no policy runs as a script.
pub const DATA_SLOT: &str = r#"<script type="application/json" id="report-data">null</script>"#;
/// The element that loads the script in [`REPORT_PAGE`].
pub const SCRIPT_TAG: &str = r#"<script src="/assets/report.js"></script>"#;

/// A counter of the thesis' messages overview that no service publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct NotPublished {
    /// The thesis' name of the counter.
    pub name: &'static str,
    /// Why there is no number.
    pub why: &'static str,
}

/// Counters of the thesis' messages overview that no service publishes.
pub const NOT_PUBLISHED: [NotPublished; 2] = [
    NotPublished {
        name: "Angular correction",
        why: "the firmware's balance loop does not report its corrections",
    },
    NotPublished {
        name: "Potential layer",
        why: "the planner does not publish its potential field",
    },
];

/// The titles of the layers, in the page's order.
const LAYER_TITLES: [(Layer, &str); 4] = [
    (Layer::Combined, "Trajectory"),
    (Layer::Obstacles, "Obstacles"),
    (Layer::Visited, "Visited"),
    (Layer::Explored, "Explored"),
];

/// The report document the page draws.
#[derive(Debug, Serialize)]
pub struct Document<'a, H> {
    /// Whether the page should keep fetching updates.
    pub live: bool,
    /// Map, planner, mode, state and the like, shown on top: an
    /// [`OfflineHeading`] offline; the web gateway's own live (the page
    /// reads `map`, `planner`, `run_mode` or `noise`, `state`, `notes`,
    /// and live `mode`, `safe_stopped`, `truth`, `coverage`).
    pub heading: H,
    /// `report.json` (offline) or null.
    pub outcome: Option<&'a Report>,
    /// The messages overview.
    pub messages: Messages,
    /// The record's cell counts over time.
    pub samples: &'a [Sample],
    /// The record's estimated trajectory: x, y, metres.
    pub track: &'a [[f32; 2]],
    /// The layers' geometry, for drawing the trajectory on them; null
    /// before a map.
    pub map: Option<MapView>,
    /// Each layer's title and image.
    pub layers: Vec<LayerImage>,
    /// Map snapshots in the record.
    pub snapshots: usize,
}

/// The top of the offline report, from `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OfflineHeading<'a> {
    /// Map file, or `builtin:garden`.
    pub map: &'a str,
    /// Planner name.
    pub planner: &'a str,
    /// `ideal` or `realistic`.
    pub noise: &'a str,
    /// Seed of the simulation.
    pub seed: u64,
    /// `completed` or `not completed`.
    pub state: &'static str,
    /// What could not be read or drawn.
    pub notes: Vec<String>,
}

/// The messages overview section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Messages {
    /// Mission time, seconds.
    pub duration_s: f64,
    /// The serial gateway's link counters; null when none were published.
    pub link: Option<LinkCounters>,
    /// The planner's command requests by kind.
    pub commands: CommandTotals,
    /// The thesis' counters that no service publishes ([`NOT_PUBLISHED`]).
    pub not_published: &'static [NotPublished],
}

/// The planner's command requests by kind, in the overview's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CommandTotals {
    /// Commands counted.
    pub total: u64,
    /// Turns, both ways.
    pub turns: u64,
    /// Turns to the left.
    pub left: u64,
    /// Turns to the right.
    pub right: u64,
    /// Degrees of turns requested, both ways.
    pub turn_deg: f64,
    /// Forward moves.
    pub forward: u64,
    /// Metres of forward moves requested.
    pub forward_m: f64,
    /// Backward moves.
    pub backward: u64,
    /// Metres of backward moves requested.
    pub backward_m: f64,
    /// Stops.
    pub stops: u64,
    /// Lidar scans.
    pub scans: u64,
    /// Requests to turn the blade on.
    pub blade_on: u64,
    /// Requests to turn the blade off.
    pub blade_off: u64,
    /// Requests of an unknown kind (or a bad blade value).
    pub unknown: u64,
}

impl From<&CommandCounts> for CommandTotals {
    fn from(c: &CommandCounts) -> Self {
        Self {
            total: c.total(),
            turns: c.left + c.right,
            left: c.left,
            right: c.right,
            turn_deg: c.turn_mdeg as f64 / 1000.0,
            forward: c.forward,
            forward_m: c.forward_mm as f64 / 1000.0,
            backward: c.backward,
            backward_m: c.backward_mm as f64 / 1000.0,
            stops: c.stops,
            scans: c.scans,
            blade_on: c.blade_on,
            blade_off: c.blade_off,
            unknown: c.unknown,
        }
    }
}

/// The map's geometry as the page reads it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MapView {
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution_m: f64,
    /// World x of the lower-left corner, metres.
    pub origin_x: f64,
    /// World y of the lower-left corner, metres.
    pub origin_y: f64,
}

impl From<&MapGeometry> for MapView {
    fn from(g: &MapGeometry) -> Self {
        Self {
            width: g.width,
            height: g.height,
            resolution_m: g.resolution,
            origin_x: g.origin_x,
            origin_y: g.origin_y,
        }
    }
}

/// One layer image of the page.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LayerImage {
    /// Its title ("Trajectory", "Obstacles", "Visited", "Explored").
    pub title: &'static str,
    /// The image: a URL (live) or a `data:` URI (offline).
    pub src: String,
}

/// The messages overview section.
pub fn messages(
    duration_s: f64,
    link: Option<&LinkCounters>,
    commands: &CommandCounts,
) -> Messages {
    Messages {
        duration_s,
        link: link.copied(),
        commands: CommandTotals::from(commands),
        not_published: &NOT_PUBLISHED,
    }
}

/// The report document the page draws.
///
/// - `live`: whether the page should keep fetching updates;
/// - `heading`: map, planner, mode, state and the like, shown on top;
/// - `outcome`: `report.json` (offline) or `None`;
/// - `layers`: each layer's title and image source;
/// - `map`: the layers' geometry, for drawing the trajectory on them.
pub fn document<'a, H>(
    live: bool,
    heading: H,
    outcome: Option<&'a Report>,
    record: &'a Record,
    messages: Messages,
    layers: Vec<LayerImage>,
    map: Option<&MapGeometry>,
) -> Document<'a, H> {
    Document {
        live,
        heading,
        outcome,
        messages,
        samples: &record.samples,
        track: &record.track,
        map: map.map(MapView::from),
        layers,
        snapshots: record.snapshots.len(),
    }
}

/// The layer titles and their URLs on a live gateway, for map `version`.
pub fn live_layers(version: u64) -> Vec<LayerImage> {
    LAYER_TITLES
        .iter()
        .map(|(layer, title)| LayerImage {
            title,
            src: format!("/api/map/{}.png?v={version}", layer.name()),
        })
        .collect()
}

/// What the offline report is made of besides `report.json`: the gateway's
/// mission record and the map's final layers.
#[derive(Debug, Clone, Default)]
pub struct ReportData {
    /// The gateway's record (empty if it kept none).
    pub record: Record,
    /// The final map: the mapper's saved layers, else the gateway's last
    /// snapshot; `None` when neither could be read.
    pub map: Option<MapGrid>,
    /// What could not be read, for the page's notes.
    pub notes: Vec<String>,
}

impl ReportData {
    /// Reads the mission kept in `data_dir`: the gateway's record in
    /// `state/web-gateway/`, and the mapper's layers in
    /// `state/map-layers.bin`. Never fails: what is missing is noted.
    pub fn load(data_dir: &Path) -> Self {
        let record = load_record(data_dir);
        let mut notes = Vec::new();
        let layers_file = data_dir
            .join("state")
            .join(tankerino_map_layers::persist::STATE_FILE);
        let map = match tankerino_map_layers::persist::load(&layers_file) {
            Ok(layers) => {
                let geometry = MapGeometry {
                    width: layers.width() as u32,
                    height: layers.height() as u32,
                    resolution: layers.resolution(),
                    origin_x: layers.origin().0,
                    origin_y: layers.origin().1,
                };
                let cells: Vec<u8> = (0..layers.width() * layers.height())
                    .map(|i| layers.cell_byte(i))
                    .collect();
                MapGrid::from_cells(geometry, &cells)
                    .map_err(|e| notes.push(format!("the mapper's layers are unusable: {e}")))
                    .ok()
            }
            Err(e) => {
                notes.push(format!("the mapper's layers could not be read: {e}"));
                None
            }
        };
        let map = map.or_else(|| {
            let last = record.snapshots.last()?;
            match read_snapshot(&data_dir.join(RECORD_DIR), last) {
                Ok(grid) => {
                    notes.push(format!(
                        "the layers shown are the gateway's snapshot at {:.0} s",
                        last.t_s
                    ));
                    Some(grid)
                }
                Err(e) => {
                    notes.push(e.to_string());
                    None
                }
            }
        });
        Self { record, map, notes }
    }
}

/// Puts the offline `document` and the script into the report page, which
/// then needs nothing else. The JSON is made safe inside a `<script>`
/// element (every `<` is written `\u003c`), and so is the script (it holds
/// no `</script>`: a unit test checks).
pub fn page_with(document: &Document<'_, OfflineHeading<'_>>) -> String {
    // Every map in the document has string keys, so it always serializes.
    let json = serde_json::to_string(document)
        .expect("a report document serializes")
        .replace('<', "\\u003c");
    REPORT_PAGE
        .replacen(
            DATA_SLOT,
            &format!(r#"<script type="application/json" id="report-data">{json}</script>"#),
            1,
        )
        .replacen(
            SCRIPT_TAG,
            &format!("<script>\n{REPORT_SCRIPT}</script>"),
            1,
        )
}

/// The offline report: a self-contained HTML page (inline CSS, JS and
/// SVG, the layers as `data:` images) from `report` (`report.json`) and
/// `data` ([`ReportData::load`] of the mission's data directory).
pub fn report_html(report: &Report, data: &ReportData) -> String {
    let mut notes = data.notes.clone();
    let layers = match &data.map {
        Some(map) => LAYER_TITLES
            .iter()
            .filter_map(|(layer, title)| match map.layer_png(*layer) {
                Ok(png) => Some(LayerImage {
                    title,
                    src: png_data_uri(&png),
                }),
                Err(e) => {
                    notes.push(format!("cannot draw the {title} layer: {e}"));
                    None
                }
            })
            .collect(),
        None => Vec::new(),
    };
    let heading = OfflineHeading {
        map: &report.map,
        planner: &report.planner,
        noise: &report.noise,
        seed: report.seed,
        state: if report.completed {
            "completed"
        } else {
            "not completed"
        },
        notes,
    };
    let doc = document(
        false,
        heading,
        Some(report),
        &data.record,
        messages(
            report.sim_time_s,
            data.record.link.as_ref(),
            &data.record.commands,
        ),
        layers,
        data.map
            .as_ref()
            .map(tankerino_map_layers::assembled::MapGrid::geometry)
            .as_ref(),
    );
    page_with(&doc)
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::record::Recorder;
    use crate::schema::Coverage;

    fn record() -> Record {
        let mut record = Record::default();
        record.samples.push(Sample {
            t_s: 1.0,
            cells: 4,
            unknown: 1,
            free: 2,
            obstacle: 1,
            visited: 1,
            explored: 2,
        });
        record.track = vec![[0.5, 0.25], [1.0, 0.75]];
        record.commands.forward = 3;
        record.commands.forward_mm = 1200;
        record.commands.left = 2;
        record.commands.turn_mdeg = 180_000;
        record
    }

    fn geometry() -> MapGeometry {
        MapGeometry {
            width: 2,
            height: 2,
            resolution: 0.1,
            origin_x: 0.0,
            origin_y: 0.0,
        }
    }

    fn report() -> Report {
        Report {
            map: "builtin:garden".into(),
            planner: "grid".into(),
            completed: true,
            sim_time_s: 12.5,
            coverage: Coverage {
                coverage_pct: 99.0,
                ..Coverage::default()
            },
            ..Report::default()
        }
    }

    #[test]
    fn offline_report_is_self_contained() {
        let data = ReportData {
            record: Recorder::new(record()).record().clone(),
            map: Some(MapGrid::from_cells(geometry(), &[1, 2, 5, 0]).unwrap()),
            notes: vec!["a note with </script> in it".into()],
        };
        let html = report_html(&report(), &data);
        assert!(html.starts_with("<!doctype html>"));
        assert!(!html.contains(DATA_SLOT), "the document is in");
        assert!(
            !REPORT_SCRIPT.contains("</script"),
            "the script can be inlined"
        );
        assert_eq!(
            html.matches("</script>").count(),
            REPORT_PAGE.matches("</script>").count()
        );
        assert_eq!(html.matches("data:image/png;base64,").count(), 4);
        for external in [
            "src=\"http",
            "href=\"http",
            "<link",
            "<script src",
            "url(",
            "src=\"/",
            "href=\"/",
        ] {
            assert!(!html.contains(external), "{external} in the offline report");
        }
        assert!(html.contains("\"forward\":3"));
        assert!(html.contains("Count alive"));
    }

    #[test]
    fn missing_files_are_noted_not_fatal() {
        let dir = tempfile::tempdir().unwrap();
        let data = ReportData::load(dir.path());
        assert!(data.map.is_none());
        assert!(!data.notes.is_empty());
        let html = report_html(&Report::default(), &data);
        assert!(html.contains("could not be read"));
    }

    /// The document as the page's script reads it (`report.js`): every
    /// field it looks up, by these names and in these shapes.
    #[test]
    fn the_document_has_the_fields_the_page_reads() {
        let record = record();
        let report = report();
        let link = LinkCounters {
            sent: 10,
            received: 9,
            ..LinkCounters::default()
        };
        let heading = OfflineHeading {
            map: "builtin:garden",
            planner: "grid",
            noise: "ideal",
            seed: 3,
            state: "completed",
            notes: vec!["a note".into()],
        };
        let layers = vec![LayerImage {
            title: "Trajectory",
            src: "data:image/png;base64,AA==".into(),
        }];
        let doc = document(
            false,
            heading,
            Some(&report),
            &record,
            messages(12.5, Some(&link), &record.commands),
            layers,
            Some(&geometry()),
        );
        let expected = json!({
            "live": false,
            "heading": {
                "map": "builtin:garden", "planner": "grid", "noise": "ideal", "seed": 3,
                "state": "completed", "notes": ["a note"],
            },
            "outcome": serde_json::to_value(&report).unwrap(),
            "messages": {
                "duration_s": 12.5,
                "link": serde_json::to_value(link).unwrap(),
                "commands": {
                    "total": 5, "turns": 2, "left": 2, "right": 0, "turn_deg": 180.0,
                    "forward": 3, "forward_m": 1.2, "backward": 0, "backward_m": 0.0,
                    "stops": 0, "scans": 0, "blade_on": 0, "blade_off": 0, "unknown": 0,
                },
                "not_published": NOT_PUBLISHED
                    .iter()
                    .map(|x| json!({"name": x.name, "why": x.why}))
                    .collect::<Vec<_>>(),
            },
            "samples": [{"t_s": 1.0, "cells": 4, "unknown": 1, "free": 2, "obstacle": 1,
                         "visited": 1, "explored": 2}],
            "track": record.track,
            "map": {"width": 2, "height": 2, "resolution_m": 0.1, "origin_x": 0.0,
                    "origin_y": 0.0},
            "layers": [{"title": "Trajectory", "src": "data:image/png;base64,AA=="}],
            "snapshots": 0,
        });
        assert_eq!(serde_json::to_value(&doc).unwrap(), expected);
        assert_eq!(expected["outcome"]["coverage"]["coverage_pct"], 99.0);
    }

    #[test]
    fn live_layers_name_the_gateway_endpoints() {
        let layers = live_layers(7);
        let titles: Vec<_> = layers.iter().map(|l| l.title).collect();
        assert_eq!(titles, ["Trajectory", "Obstacles", "Visited", "Explored"]);
        assert_eq!(layers[2].src, "/api/map/visited.png?v=7");
    }
}
