//! `report.json` of a simulated mission: [`Report`] and its sections, with
//! CONTRACT.md's fields (never renamed or dropped). The supervisor writes it
//! at the end of `tankerino sim` ([`Report::to_json`]); the offline report
//! reads it back ([`Report::read`]).
//!
//! A field added after the first version of the file is
//! `#[serde(default)]`, so a `report.json` written before it still reads
//! (the field then reads as zero or false); fields this version does not
//! know are ignored, so a newer file reads too.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// The report's file name in the report folder.
pub const REPORT_FILE: &str = "report.json";

/// Why `report.json` could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is not a report.
    #[error("{path} is not a report: {source}")]
    Json {
        /// The file.
        path: String,
        /// What is wrong with it.
        source: serde_json::Error,
    },
}

/// The whole report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Map file, or `builtin:garden`.
    pub map: String,
    /// Planner name.
    pub planner: String,
    /// `ideal` or `realistic`.
    pub noise: String,
    /// Seed of the simulation.
    pub seed: u64,
    /// Whether the planner reported the mission complete.
    pub completed: bool,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Wall-clock seconds.
    pub wall_time_s: f64,
    /// Coverage from ground truth.
    pub coverage: Coverage,
    /// The true path.
    pub path: PathStats,
    /// Safety from ground truth.
    pub safety: Safety,
    /// Estimate against ground truth.
    pub localization: Localization,
    /// The serial link and the history check.
    pub link: Link,
    /// Supervision.
    pub supervisor: SupervisorStats,
    /// How fast the mission went against how fast the robot drives.
    #[serde(default)]
    pub throughput: Throughput,
    /// On a garden: each zone's figures from the mowed ground truth, in
    /// the garden's order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub zones: Vec<ZoneSummary>,
    /// The mower's day, for a mission with one: the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub day: Option<DayFigures>,
    /// The mower's day, each simulated day apart (day 1 first).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub days: Vec<DayFigures>,
}

/// The mower's day (CONTRACT.md's `day`): the pack, the dock, the time
/// spent on each activity, resumes and lifts. The charges, the pack, the
/// charging time, the resumes and the lifts come from the simulator's
/// ground truth; the dockings tried and made (the firmware's word that
/// the contacts closed) and the time mowing and returning from the
/// mission.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DayFigures {
    /// Times the contacts closed with the pack not full.
    pub charges: u64,
    /// Runs into the dock begun.
    pub dockings_tried: u64,
    /// Runs into the dock that closed the contacts.
    pub dockings_made: u64,
    /// Times the pack went flat away from the dock.
    pub stranded: u64,
    /// What the pack gave the mower, Wh.
    pub energy_wh: f64,
    /// Time spent mowing, simulated seconds.
    pub mowing_s: f64,
    /// Time docked with the charger pushing current, simulated seconds.
    pub charging_s: f64,
    /// Time on the way home and docking, simulated seconds.
    pub returning_s: f64,
    /// Times the mower went back out to where it stopped and mowed on.
    pub resumes: u64,
    /// Lawn cut twice around the points where mowing resumed, m² (not
    /// measured yet: absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub double_mowed_m2: Option<f64>,
    /// Lifts that stopped wheels and blade.
    pub lift_stops: u64,
    /// Longest time from a lift to wheels and blade stopped, ms.
    pub lift_stop_ms_max: f64,
    /// Time the blade turned outside every window of the schedule,
    /// simulated seconds.
    #[serde(default)]
    pub mowing_outside_window_s: f64,
    /// Of the ways home for rain, the longest from the order to the
    /// contacts closing, simulated seconds (absent without rain).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rain_home_s: Option<f64>,
    /// The time that way takes at cruise speed, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rain_way_home_s: Option<f64>,
    /// Of the departures after rain, the shortest time since the rain
    /// sensor was last wet, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rain_dry_wait_s_min: Option<f64>,
    /// Of the whole day list only: the lawn mowed by the end of the day, %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage_pct: Option<f64>,
}

/// One power cut (`--kill power@TIME`): where the mission stood and where
/// the restarted planner took it up.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PowerCutFigures {
    /// When the power went, simulated seconds.
    pub sim_s: f64,
    /// The zone being mowed (its index plus one; 0 on a raster map).
    pub zone_before: u32,
    /// The plan's waypoints reached before the cut.
    pub waypoints_done_before: u32,
    /// The zone the restarted planner went on in (absent: it never did).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_after: Option<u32>,
    /// The waypoints it counted reached when it went on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints_done_after: Option<u32>,
    /// From the cut to the restarted planner's first status, simulated s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_after_s: Option<f64>,
    /// Lawn cut again within a metre of the resume, m².
    pub double_mowed_m2: f64,
}

/// How fast the mission went (CONTRACT.md's `throughput`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Throughput {
    /// The robot's ground speed on a straight at cruise duty, m/s.
    #[serde(default)]
    pub cruise_mps: f64,
    /// `sim_time_s` over (`path.length_m` / `cruise_mps`): 1 would be a
    /// mission that never slowed, stopped or turned on the spot.
    #[serde(default)]
    pub time_ratio: f64,
    /// Lawn mowed per simulated hour, square metres.
    #[serde(default)]
    pub area_m2_per_h: f64,
}

/// One zone of a garden mission, as CONTRACT.md's `zones` list has it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ZoneSummary {
    /// The zone's name.
    pub name: String,
    /// Share of the lawn a cutting disk can reach that the blade cut, %.
    pub coverage_pct: f64,
    /// The same for the strip within 0.30 m of the zone's outline, %.
    pub edge_coverage_pct: f64,
    /// Path length cut in the zone, metres.
    pub length_m: f64,
}

/// Coverage section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// Free cells a mower disk can sweep at all from the start.
    pub reachable_cells: u64,
    /// Of those, cells the cutting disk swept.
    pub mowed_cells: u64,
    /// mowed / reachable, percent.
    pub coverage_pct: f64,
    /// Cells the range sensors have seen, percent of the map (the mapper's layer).
    pub explored_pct: f64,
}

/// Path section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PathStats {
    /// Distance the centre travelled, metres.
    pub length_m: f64,
    /// Heading changes over 30 degrees.
    pub turns: u64,
}

/// Safety section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Safety {
    /// Contacts with obstacles.
    pub collisions: u64,
    /// Distinct non-lawn cells the centre was over.
    pub outside_area_cells: u64,
    /// On a garden: path length with part of the mower over a no-go
    /// area, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_go_violation_m: Option<f64>,
    /// On a garden: path length with part of the mower off limits, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outside_m: Option<f64>,
    /// On a garden: path length with the blade on and part of the disk
    /// outside the zones' lawn, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blade_on_outside_zone_m: Option<f64>,
}

/// Localization section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Localization {
    /// RMS position error of the published estimate, metres.
    pub rms_error_m: f64,
    /// Largest error, metres.
    pub max_error_m: f64,
}

/// Link section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Link {
    /// Distinct commands the planner requested.
    pub commands: u64,
    /// Frames the gateway sent.
    pub sent: u64,
    /// Valid frames the gateway received.
    pub received: u64,
    /// ACKs.
    pub acks: u64,
    /// NAKs.
    pub naks: u64,
    /// Retransmissions.
    pub retransmits: u64,
    /// Duplicates the firmware answered from its cache without running them.
    pub duplicates_suppressed: u64,
    /// Requested commands whose end the planner never heard while the
    /// mission went on.
    pub lost: u64,
    /// Requested commands still without an end when the mission was cut
    /// off (none requested after them ended either).
    #[serde(default)]
    pub in_flight_at_end: u64,
    /// Commands made indeterminate by a board reset.
    pub indeterminate: u64,
    /// Command IDs the firmware executed more than once.
    pub executed_twice: u64,
    /// Commands reported done that the firmware never executed.
    #[serde(default)]
    pub done_not_executed: u64,
    /// Frames the gateway could not decode.
    #[serde(default)]
    pub bad_frames: u64,
    /// Commands the gateway gave up after its retries.
    #[serde(default)]
    pub undelivered: u64,
    /// Frames the simulator's fault injector dropped, corrupted,
    /// duplicated, reordered or split.
    #[serde(default)]
    pub faults_injected: u64,
    /// Keep-alive frames the serial gateway sent (heartbeats and re-arms),
    /// within `sent`.
    #[serde(default)]
    pub keep_alives: u64,
    /// Board resets injected.
    #[serde(default)]
    pub board_resets: u64,
    /// Times the firmware's dead-man switch stopped the motors.
    #[serde(default)]
    pub deadman_trips: u64,
    /// Longest time from the last valid host frame to the dead-man stop,
    /// simulated ms.
    #[serde(default)]
    pub deadman_latency_max_ms: u64,
}

/// Supervisor section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SupervisorStats {
    /// SIGKILLs injected by `--kill`.
    pub kills_injected: u64,
    /// The power cuts of `--kill power@TIME`, in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub power_cuts: Vec<PowerCutFigures>,
    /// Restarts per service.
    pub restarts: BTreeMap<String, u64>,
    /// Restarted services that sent their first heartbeat.
    #[serde(default)]
    pub recoveries: u64,
    /// Median time from a service's death to its successor's first
    /// heartbeat, ms (wall clock).
    #[serde(default)]
    pub recovery_ms_p50: u64,
    /// 99th percentile of those times, ms.
    #[serde(default)]
    pub recovery_ms_p99: u64,
    /// Longest such time, ms.
    #[serde(default)]
    pub recovery_ms_max: u64,
    /// Commands sent again after a gateway restart.
    #[serde(default)]
    pub replayed: u64,
    /// Services killed for missing their heartbeat deadline.
    #[serde(default)]
    pub hung_killed: u64,
    /// Whether the robot was stopped safely because a service kept failing.
    #[serde(default)]
    pub safe_stopped: bool,
}

impl Report {
    /// The text of `report.json`: the report as pretty-printed JSON, the
    /// fields in the order of this schema.
    pub fn to_json(&self) -> String {
        // Every field is a plain value or a map with string keys.
        serde_json::to_string_pretty(self).expect("a report serializes")
    }

    /// The report in `text` (the contents of a `report.json`).
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Reads the `report.json` at `path`.
    pub fn read(path: &Path) -> Result<Self, ReadError> {
        let shown = || path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
            path: shown(),
            source,
        })?;
        Self::from_json(&text).map_err(|source| ReadError::Json {
            path: shown(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A report with a value in every field.
    fn full() -> Report {
        Report {
            map: "builtin:garden".into(),
            planner: "swath".into(),
            noise: "realistic".into(),
            seed: 7,
            completed: true,
            sim_time_s: 812.5,
            wall_time_s: 41.25,
            coverage: Coverage {
                reachable_cells: 4000,
                mowed_cells: 3900,
                coverage_pct: 97.5,
                explored_pct: 88.0,
            },
            path: PathStats {
                length_m: 321.5,
                turns: 57,
            },
            safety: Safety {
                collisions: 1,
                outside_area_cells: 2,
                no_go_violation_m: Some(0.5),
                outside_m: Some(0.25),
                blade_on_outside_zone_m: Some(0.75),
            },
            localization: Localization {
                rms_error_m: 0.031,
                max_error_m: 0.09,
            },
            link: Link {
                commands: 900,
                sent: 5000,
                received: 4800,
                acks: 900,
                naks: 3,
                retransmits: 12,
                duplicates_suppressed: 4,
                lost: 0,
                in_flight_at_end: 1,
                indeterminate: 1,
                executed_twice: 0,
                done_not_executed: 0,
                bad_frames: 5,
                undelivered: 0,
                faults_injected: 30,
                keep_alives: 2900,
                board_resets: 1,
                deadman_trips: 2,
                deadman_latency_max_ms: 510,
            },
            supervisor: SupervisorStats {
                kills_injected: 3,
                power_cuts: vec![PowerCutFigures {
                    sim_s: 300.0,
                    zone_before: 2,
                    waypoints_done_before: 41,
                    zone_after: Some(2),
                    waypoints_done_after: Some(41),
                    resumed_after_s: Some(2.5),
                    double_mowed_m2: 0.12,
                }],
                restarts: [("mapper".to_string(), 2), ("planner".to_string(), 1)]
                    .into_iter()
                    .collect(),
                recoveries: 3,
                recovery_ms_p50: 120,
                recovery_ms_p99: 400,
                recovery_ms_max: 410,
                replayed: 2,
                hung_killed: 0,
                safe_stopped: false,
            },
            throughput: Throughput {
                cruise_mps: 0.235,
                time_ratio: 1.42,
                area_m2_per_h: 96.5,
            },
            zones: vec![ZoneSummary {
                name: "front".into(),
                coverage_pct: 99.5,
                edge_coverage_pct: 98.25,
                length_m: 120.5,
            }],
            day: Some(DayFigures {
                charges: 2,
                dockings_tried: 3,
                dockings_made: 3,
                energy_wh: 61.5,
                mowing_s: 5400.0,
                charging_s: 3600.0,
                returning_s: 300.0,
                resumes: 2,
                double_mowed_m2: Some(0.4),
                lift_stops: 1,
                lift_stop_ms_max: 10.0,
                ..DayFigures::default()
            }),
            days: vec![DayFigures {
                coverage_pct: Some(99.2),
                ..DayFigures::default()
            }],
        }
    }

    #[test]
    fn a_written_report_reads_back() {
        let report = full();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(REPORT_FILE);
        std::fs::write(&path, report.to_json()).unwrap();
        assert_eq!(Report::read(&path).unwrap(), report);
    }

    #[test]
    fn the_contract_fields_keep_their_names() {
        let value = serde_json::to_value(full()).unwrap();
        for top in [
            "map",
            "planner",
            "noise",
            "seed",
            "completed",
            "sim_time_s",
            "wall_time_s",
        ] {
            assert!(value.get(top).is_some(), "{top}");
        }
        for (section, fields) in [
            (
                "coverage",
                &[
                    "reachable_cells",
                    "mowed_cells",
                    "coverage_pct",
                    "explored_pct",
                ][..],
            ),
            ("path", &["length_m", "turns"][..]),
            ("safety", &["collisions", "outside_area_cells"][..]),
            ("localization", &["rms_error_m", "max_error_m"][..]),
            (
                "link",
                &[
                    "commands",
                    "sent",
                    "received",
                    "acks",
                    "naks",
                    "retransmits",
                    "duplicates_suppressed",
                    "lost",
                    "indeterminate",
                    "executed_twice",
                    "in_flight_at_end",
                    "deadman_trips",
                ][..],
            ),
            ("supervisor", &["kills_injected", "restarts"][..]),
            (
                "throughput",
                &["cruise_mps", "time_ratio", "area_m2_per_h"][..],
            ),
        ] {
            for field in fields {
                assert!(value[section].get(field).is_some(), "{section}.{field}");
            }
        }
        assert_eq!(value["supervisor"]["restarts"]["mapper"], 2);
    }

    /// A `report.json` of the first version, before the link's extras and
    /// the supervisor's recovery times, with a field of some later version.
    const OLDER: &str = r#"{
        "map": "garden.png", "planner": "grid", "noise": "ideal", "seed": 1,
        "completed": false, "sim_time_s": 60.0, "wall_time_s": 3.5,
        "coverage": {"reachable_cells": 10, "mowed_cells": 5, "coverage_pct": 50.0,
                     "explored_pct": 70.0},
        "path": {"length_m": 12.0, "turns": 4},
        "safety": {"collisions": 0, "outside_area_cells": 0},
        "localization": {"rms_error_m": 0.02, "max_error_m": 0.05},
        "link": {"commands": 20, "sent": 40, "received": 38, "acks": 20, "naks": 0,
                 "retransmits": 1, "duplicates_suppressed": 0, "lost": 0,
                 "indeterminate": 0, "executed_twice": 0, "in_flight_at_end": 0},
        "supervisor": {"kills_injected": 1, "restarts": {"mapper": 1}},
        "throughput": {"cruise_mps": 0.2}
    }"#;

    #[test]
    fn an_older_report_without_the_newer_fields_reads() {
        let report = Report::from_json(OLDER).unwrap();
        assert_eq!(report.map, "garden.png");
        assert_eq!(report.link.retransmits, 1);
        assert_eq!(report.coverage.explored_pct, 70.0);
        assert_eq!(report.supervisor.restarts["mapper"], 1);
        // Added later: read as zero, or as absent on a raster map.
        assert_eq!(report.link.deadman_trips, 0);
        assert_eq!(report.safety.no_go_violation_m, None);
        assert!(report.zones.is_empty());
        assert_eq!(report.link.bad_frames, 0);
        assert_eq!(report.supervisor.recoveries, 0);
        assert_eq!(report.supervisor.recovery_ms_p99, 0);
        assert!(!report.supervisor.safe_stopped);
    }

    #[test]
    fn a_report_without_a_contract_field_is_refused() {
        let text = OLDER.replace(r#""completed": false,"#, "");
        assert!(Report::from_json(&text).is_err());
    }
}
