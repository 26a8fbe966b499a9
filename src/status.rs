//! `tankerino status`: the supervisor's service table of a running mission.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_ipc_types::{ServiceRunState, ServiceTable};

use crate::cli::StatusArgs;
use crate::UsageError;

/// How long to wait for the supervisor's table.
const WAIT: Duration = Duration::from_secs(2);

fn to_json(t: &ServiceTable) -> serde_json::Value {
    let services: Vec<serde_json::Value> = t.entries[..(t.count as usize).min(t.entries.len())]
        .iter()
        .map(|e| {
            serde_json::json!({
                "name": e.name.as_str(),
                "state": ServiceRunState::from_u8(e.state).name(),
                "pid": e.pid,
                "uptime_s": e.uptime_ms as f64 / 1000.0,
                "restarts": e.restarts,
                "last_exit": e.last_exit.as_str(),
            })
        })
        .collect();
    serde_json::json!({ "safe_stopped": t.safe_stopped, "services": services })
}

/// Prints the table; exit 1 when no supervisor answers.
pub fn run(args: StatusArgs) -> anyhow::Result<ExitCode> {
    let iox = tankerino_ipc_types::config_for_instance(args.instance.as_deref())
        .map_err(|e| UsageError(e.to_string()))?;
    let node = create_node(&format!("status-{}", std::process::id()), &iox)?;
    let sub = Ports::new(&node).service_table()?.receiver()?;
    let waits = waitset()?;
    let _table_ready = waits.attach_notification(&sub)?;
    let give_up = Instant::now() + WAIT;
    // The table has a history of one: a running supervisor's last table
    // is there at once; else wait for the next, at most WAIT.
    let table = loop {
        sub.clear_wakeups();
        if let Some(t) = sub.receive().context("receiving the service table")? {
            break Some(*t);
        }
        let left = give_up.saturating_duration_since(Instant::now());
        if left.is_zero() || !wait(&waits, Some(left), |_| {})? {
            break None;
        }
    };
    let Some(t) = table else {
        eprintln!(
            "tankerino: no supervisor answered (is a mission running{}?)",
            match &args.instance {
                Some(i) => format!(" with --instance {i}"),
                None => String::new(),
            }
        );
        return Ok(ExitCode::from(1));
    };
    if args.json {
        println!("{}", to_json(&t));
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<16} {:<11} {:>8} {:>10} {:>8}  last exit",
        "service", "state", "pid", "uptime s", "restarts"
    );
    for e in &t.entries[..(t.count as usize).min(t.entries.len())] {
        println!(
            "{:<16} {:<11} {:>8} {:>10.1} {:>8}  {}",
            e.name.as_str(),
            ServiceRunState::from_u8(e.state).name(),
            e.pid,
            e.uptime_ms as f64 / 1000.0,
            e.restarts,
            e.last_exit.as_str()
        );
    }
    if t.safe_stopped {
        println!("the robot is stopped safely: a service keeps failing");
    }
    Ok(ExitCode::SUCCESS)
}
