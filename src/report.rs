//! The console summary of `report.json` ([`tankerino_report::Report`],
//! typed in the report crate), printed at the end of `tankerino sim`.

use tankerino_report::Report;

/// A few lines for the console.
pub fn summary(report: &Report) -> String {
    let mut text = numbers(report);
    for c in &report.supervisor.power_cuts {
        text.push_str(&format!(
            "\n  power cut at {:.0} s: zone {}, {} waypoints reached; resumed {}, {:.2} m2 cut again",
            c.sim_s,
            c.zone_before,
            c.waypoints_done_before,
            match (c.zone_after, c.waypoints_done_after, c.resumed_after_s) {
                (Some(z), Some(w), Some(t)) =>
                    format!("{t:.1} s later in zone {z} at {w} waypoints"),
                _ => "never".to_string(),
            },
            c.double_mowed_m2
        ));
    }
    text
}

/// The lines every mission has.
fn numbers(report: &Report) -> String {
    format!(
        "mission {} on {} with {} ({} noise, seed {}): {:.1} sim s in {:.1} s\n  \
         coverage {:.1}% ({} of {} cells), explored {:.1}%\n  \
         path {:.1} m, {} turns; collisions {}, outside-area cells {}\n  \
         localization rms {:.3} m, max {:.3} m\n  \
         pace: {:.3} m/s cruise, time {:.2} x path / cruise, {:.1} m2 mowed an hour\n  \
         link: {} commands, {} sent, {} received, {} acks, {} naks, {} retransmits, {} lost, {} in flight at the end, {} executed twice, {} dead-man trips\n  \
         supervisor: {} kills injected, {} restarts",
        if report.completed { "completed" } else { "NOT completed" },
        report.map,
        report.planner,
        report.noise,
        report.seed,
        report.sim_time_s,
        report.wall_time_s,
        report.coverage.coverage_pct,
        report.coverage.mowed_cells,
        report.coverage.reachable_cells,
        report.coverage.explored_pct,
        report.path.length_m,
        report.path.turns,
        report.safety.collisions,
        report.safety.outside_area_cells,
        report.localization.rms_error_m,
        report.localization.max_error_m,
        report.throughput.cruise_mps,
        report.throughput.time_ratio,
        report.throughput.area_m2_per_h,
        report.link.commands,
        report.link.sent,
        report.link.received,
        report.link.acks,
        report.link.naks,
        report.link.retransmits,
        report.link.lost,
        report.link.in_flight_at_end,
        report.link.executed_twice,
        report.link.deadman_trips,
        report.supervisor.kills_injected,
        report.supervisor.restarts.values().sum::<u64>(),
    )
}
