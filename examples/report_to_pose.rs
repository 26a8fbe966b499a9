//! Benchmark: the time from a sensor report published by the serial
//! gateway to the pose the localizer estimated from it, both as a
//! subscriber in a third process sees them (each wake-up timed at once),
//! over a real mission at `--speed 1` on the built-in garden. The pose names
//! the report it comes from by the board's epoch and time.
//!
//!   cargo build --release && cargo run --release --example report_to_pose [SECONDS]

#[path = "common/mission.rs"]
mod mission;

use std::collections::HashMap;
use std::time::{Duration, Instant};

use mission::Mission;
use tankerino_ipc_types::config_for_instance;
use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::wake::{wait, waitset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: u64 = std::env::args().nth(1).map_or(Ok(30), |s| s.parse())?;
    let mission = Mission::start("r2p", &[])?;
    let iox = config_for_instance(Some(&mission.instance))?;
    let node = create_node("report-to-pose", &iox)?;
    let ports = Ports::new(&node);
    let reports = ports.sensor_reports()?.receiver()?;
    let poses = ports.pose()?.receiver()?;
    let waits = waitset()?;
    let _a = waits.attach_notification(&reports)?;
    let _b = waits.attach_notification(&poses)?;
    let mut seen: HashMap<(u32, u64), Instant> = HashMap::new();
    let mut lat_us: Vec<f64> = Vec::new();
    let warm_up = Instant::now() + Duration::from_secs(5);
    let end = warm_up + Duration::from_secs(seconds);
    while Instant::now() < end {
        if !wait(
            &waits,
            Some(end.saturating_duration_since(Instant::now())),
            |_| {},
        )? {
            break;
        }
        let now = Instant::now();
        reports.clear_wakeups();
        poses.clear_wakeups();
        while let Some(r) = reports.receive()? {
            seen.insert((r.epoch, r.device_time_ms), now);
        }
        while let Some(p) = poses.receive()? {
            if let Some(t) = seen.remove(&(p.epoch, p.device_time_ms)) {
                if now >= warm_up {
                    lat_us.push(now.duration_since(t).as_secs_f64() * 1e6);
                }
            }
        }
        seen.retain(|_, t| now.duration_since(*t) < Duration::from_secs(2));
    }
    mission.stop()?;
    drop((_a, _b));
    drop((reports, poses, waits, ports));
    drop(node);
    tankerino_supervisor::process::remove_instance_files(&iox);
    if lat_us.is_empty() {
        return Err("no report was followed by its pose".into());
    }
    lat_us.sort_by(f64::total_cmp);
    let at = |p: f64| lat_us[((lat_us.len() - 1) as f64 * p).round() as usize];
    println!(
        "report published to pose received, {} reports: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        lat_us.len(),
        at(0.5),
        at(0.99),
        lat_us[lat_us.len() - 1]
    );
    Ok(())
}
