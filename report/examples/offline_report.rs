//! Writes the offline report of a mission's data directory, as the
//! supervisor does at the end of `tankerino sim`:
//!
//! ```text
//! cargo run -p tankerino-report --example offline_report -- DATA_DIR [REPORT_JSON] [OUT_HTML]
//! ```
//!
//! `REPORT_JSON` defaults to `DATA_DIR/report.json`, `OUT_HTML` to
//! `report.html` beside it.

use std::path::PathBuf;

use anyhow::Context;
use tankerino_report::{report_html, Report, ReportData, REPORT_FILE};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args_os().skip(1).map(PathBuf::from);
    let data_dir = args
        .next()
        .context("usage: offline_report DATA_DIR [REPORT_JSON] [OUT_HTML]")?;
    let report_path = args.next().unwrap_or_else(|| data_dir.join(REPORT_FILE));
    let out = args
        .next()
        .unwrap_or_else(|| report_path.with_file_name("report.html"));
    let report = Report::read(&report_path)?;
    let html = report_html(&report, &ReportData::load(&data_dir));
    std::fs::write(&out, html).with_context(|| format!("writing {}", out.display()))?;
    println!("{}", out.display());
    Ok(())
}
