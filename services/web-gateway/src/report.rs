//! The mission report: the thesis' tables (messages overview, maps
//! overview over time, visited percentage over time) with charts, and the
//! map layers as images.
//!
//! One page, `report.html`, draws both forms from one JSON document (see
//! [`document`]):
//!
//! - live, at `GET /report`: the page fetches `GET /api/report` every two
//!   seconds; the layer images are the gateway's layer endpoints;
//! - offline, [`report_html`]: the document is written into the page and
//!   the layer images are `data:` URIs, so the file reads without a
//!   network or a server. The supervisor writes it next to `report.json`.
//!
//! Every number comes from what the services published (the serial
//! gateway's link counters, the planner's command requests, the mapper's
//! layers, the simulator's ground truth) or from `report.json`. Counters
//! of the thesis that no service publishes are listed under "not
//! published" instead of being shown as numbers: see [`NOT_PUBLISHED`].

use std::path::Path;

use serde_json::{json, Value};
use tankerino_model::link::LinkCounters;

use crate::b64::png_data_uri;
use crate::map::{Layer, MapGeometry, MapGrid};
use crate::record::{CommandCounts, Record};
use crate::recording::{load_record, read_snapshot, RECORD_DIR};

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

/// Counters of the thesis' messages overview that no service publishes.
pub const NOT_PUBLISHED: [(&str, &str); 3] = [
    (
        "Count alive",
        "the serial gateway counts keep-alive frames within \"sent\", not on their own",
    ),
    (
        "Angular correction",
        "the firmware's balance loop does not report its corrections",
    ),
    (
        "Potential layer",
        "the planner does not publish its potential field",
    ),
];

/// The titles of the layers, in the page's order.
const LAYER_TITLES: [(Layer, &str); 4] = [
    (Layer::Combined, "Trajectory"),
    (Layer::Obstacles, "Obstacles"),
    (Layer::Visited, "Visited"),
    (Layer::Explored, "Explored"),
];

/// The messages overview section.
pub fn messages(duration_s: f64, link: Option<&LinkCounters>, commands: &CommandCounts) -> Value {
    let c = commands;
    json!({
        "duration_s": duration_s,
        "link": link,
        "commands": {
            "total": c.total(),
            "turns": c.left + c.right, "left": c.left, "right": c.right,
            "turn_deg": c.turn_mdeg as f64 / 1000.0,
            "forward": c.forward, "forward_m": c.forward_mm as f64 / 1000.0,
            "backward": c.backward, "backward_m": c.backward_mm as f64 / 1000.0,
            "stops": c.stops, "scans": c.scans, "unknown": c.unknown,
        },
        "not_published": NOT_PUBLISHED
            .iter()
            .map(|(name, why)| json!({"name": name, "why": why}))
            .collect::<Vec<_>>(),
    })
}

/// The map geometry as JSON.
fn geometry(g: &MapGeometry) -> Value {
    json!({
        "width": g.width, "height": g.height, "resolution_m": g.resolution,
        "origin_x": g.origin_x, "origin_y": g.origin_y,
    })
}

/// The report document the page draws.
///
/// - `live`: whether the page should keep fetching updates;
/// - `heading`: map, planner, mode, state and the like, shown on top;
/// - `outcome`: `report.json` (offline) or null;
/// - `layers`: `(title, image source)` of each layer;
/// - `map`: the layers' geometry, for drawing the trajectory on them.
pub fn document(
    live: bool,
    heading: Value,
    outcome: Option<&Value>,
    record: &Record,
    messages: Value,
    layers: Vec<(&str, String)>,
    map: Option<&MapGeometry>,
) -> Value {
    json!({
        "live": live,
        "heading": heading,
        "outcome": outcome,
        "messages": messages,
        "samples": record.samples,
        "track": record.track,
        "map": map.map(geometry),
        "layers": layers
            .into_iter()
            .map(|(title, src)| json!({"title": title, "src": src}))
            .collect::<Vec<_>>(),
        "snapshots": record.snapshots.len(),
    })
}

/// The layer titles and their URLs on a live gateway, for map `version`.
pub fn live_layers(version: u64) -> Vec<(&'static str, String)> {
    LAYER_TITLES
        .iter()
        .map(|(layer, title)| (*title, format!("/api/map/{}.png?v={version}", layer.name())))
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

/// Puts `document` and the script into the report page, which then needs
/// nothing else. The JSON is made safe inside a `<script>` element (every
/// `<` is written `\u003c`), and so is the script (it holds no `</script>`:
/// a unit test checks).
pub fn page_with(document: &Value) -> String {
    let json = document.to_string().replace('<', "\\u003c");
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
/// SVG, the layers as `data:` images) from `report_json` (the contents of
/// `report.json`) and `data` ([`ReportData::load`] of the mission's data
/// directory).
pub fn report_html(report_json: &serde_json::Value, data: &ReportData) -> String {
    let text = |key: &str| report_json.get(key).cloned().unwrap_or(Value::Null);
    let duration_s = report_json
        .get("sim_time_s")
        .and_then(Value::as_f64)
        .unwrap_or(data.record.last_t_s);
    let mut notes = data.notes.clone();
    let layers = match &data.map {
        Some(map) => LAYER_TITLES
            .iter()
            .filter_map(|(layer, title)| match map.layer_png(*layer) {
                Ok(png) => Some((*title, png_data_uri(&png))),
                Err(e) => {
                    notes.push(format!("cannot draw the {title} layer: {e}"));
                    None
                }
            })
            .collect(),
        None => Vec::new(),
    };
    let heading = json!({
        "map": text("map"),
        "planner": text("planner"),
        "noise": text("noise"),
        "seed": text("seed"),
        "state": if report_json.get("completed").and_then(Value::as_bool) == Some(true) {
            "completed"
        } else {
            "not completed"
        },
        "notes": notes,
    });
    let doc = document(
        false,
        heading,
        Some(report_json),
        &data.record,
        messages(duration_s, data.record.link.as_ref(), &data.record.commands),
        layers,
        data.map.as_ref().map(|m| m.geometry()).as_ref(),
    );
    page_with(&doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{Recorder, Sample};

    #[test]
    fn offline_report_is_self_contained() {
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
        record.commands.forward = 3;
        let geometry = MapGeometry {
            width: 2,
            height: 2,
            resolution: 0.1,
            origin_x: 0.0,
            origin_y: 0.0,
        };
        let data = ReportData {
            record: Recorder::new(record).record().clone(),
            map: Some(MapGrid::from_cells(geometry, &[1, 2, 5, 0]).unwrap()),
            notes: vec!["a note with </script> in it".into()],
        };
        let report = json!({"map": "builtin:garden", "planner": "grid", "completed": true,
                            "sim_time_s": 12.5, "coverage": {"coverage_pct": 99.0}});
        let html = report_html(&report, &data);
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
        let html = report_html(&json!({}), &data);
        assert!(html.contains("could not be read"));
    }
}
