//! The mower's day of `tankerino sim`: its options read into the
//! mission's [`DayConfig`] and checked before anything starts (a window
//! that cannot be, a dock off the ground, a pack that cannot take the
//! mower to the farthest lawn and back), and the report's `day` figures,
//! for the whole run and for each simulated day.

use tankerino_config::day::{
    parse_spans, parse_week_minute, DockPose, Schedule, DAY_MS, DEFAULT_DRY_MIN,
};
use tankerino_config::{DayConfig, MissionConfig, BODY_RADIUS_M};
use tankerino_coverage::zoned::drive_map;
use tankerino_ipc_types::{DayStatus, GroundTruth};
use tankerino_map::reach::{clearance_mask, distances_from};
use tankerino_map::{Cell, GridMap};
use tankerino_planner::day::{cruise, energy_for};
use tankerino_planner::mission::DOCK_APPROACH_M;
use tankerino_report::DayFigures;

use crate::cli::SimArgs;
use crate::UsageError;

/// A refusal of option `flag` saying why.
fn usage(flag: &'static str) -> impl Fn(String) -> UsageError {
    move |e| UsageError(format!("{flag}: {e}"))
}

/// The mower's day the options ask for; `None` when none of them is given.
pub fn from_args(args: &SimArgs) -> Result<Option<DayConfig>, UsageError> {
    let wanted = args.dock.is_some()
        || args.battery_wh.is_some()
        || args.days.is_some()
        || args.weather.is_some()
        || args.schedule.is_some()
        || args.dry_minutes.is_some();
    if !wanted {
        return Ok(None);
    }
    let dock = args
        .dock
        .as_deref()
        .map(DockPose::parse)
        .transpose()
        .map_err(usage("--dock"))?;
    let schedule = match &args.schedule {
        Some(s) => Schedule::parse(s).map_err(usage("--schedule"))?,
        None => Schedule::always(),
    };
    let weather =
        parse_spans(args.weather.as_deref().unwrap_or(""), "rain").map_err(usage("--weather"))?;
    if args.days == Some(0) {
        return Err(UsageError("--days 0: run at least one day".into()));
    }
    let day = DayConfig {
        dock,
        battery_wh: args
            .battery_wh
            .unwrap_or(tankerino_model::battery::DEFAULT_CAPACITY_WH),
        schedule,
        dry_min: args.dry_minutes.unwrap_or(DEFAULT_DRY_MIN),
        days: args.days.unwrap_or(0),
        weather,
        start_minute: parse_week_minute(&args.start_at).map_err(usage("--start-at"))?,
    };
    day.check()
        .map_err(|e| UsageError(format!("the mower's day: {e}")))?;
    Ok(Some(day))
}

/// Checks the day of `cfg` against its ground: a dock to go home to, on
/// the ground with room to drive in, and a pack that takes the mower from
/// it to the farthest lawn and back with the mission's margin.
pub fn check_ground(cfg: &MissionConfig) -> Result<(), UsageError> {
    let Some(day) = &cfg.day else {
        return Ok(());
    };
    let bad = |e: String| UsageError(e);
    let dock = cfg.dock().map_err(|e| bad(e.to_string()))?.ok_or_else(|| {
        bad("the mower's day needs a dock: the garden has none; give --dock X,Y,HEADING_DEG".into())
    })?;
    let ground: GridMap = match cfg.load_garden().map_err(|e| bad(e.to_string()))? {
        Some(garden) => {
            drive_map(&garden, 0.03).map_err(|e| bad(format!("the drivable ground: {e}")))?
        }
        None => cfg.load_map().map_err(|e| bad(e.to_string()))?,
    };
    let (dx, dy, _) = dock.docked(BODY_RADIUS_M);
    let (ax, ay) = dock.approach(BODY_RADIUS_M, DOCK_APPROACH_M);
    let cell = |x: f64, y: f64| {
        let (cx, cy) = ground.world_to_cell(x, y);
        (cx >= 0 && cy >= 0 && (cx as usize) < ground.width() && (cy as usize) < ground.height())
            .then(|| ground.index(cx as usize, cy as usize))
    };
    let free = |x: f64, y: f64| {
        let (cx, cy) = ground.world_to_cell(x, y);
        ground.get(cx, cy) == Cell::Free
    };
    if !free(dx, dy) {
        return Err(bad(format!(
            "the dock at ({}, {}) heading {} deg: the mower would stand docked at ({dx:.2}, {dy:.2}), off the ground it may drive on",
            dock.x, dock.y, dock.heading_deg
        )));
    }
    let mask = clearance_mask(&ground, cfg.cut_width_m / 2.0);
    let start = cell(ax, ay).filter(|&i| mask[i]).ok_or_else(|| {
        bad(format!(
            "the dock at ({}, {}) heading {} deg: no room to drive in: the mower cannot stand {DOCK_APPROACH_M} m in front of it at ({ax:.2}, {ay:.2})",
            dock.x, dock.y, dock.heading_deg
        ))
    })?;
    let far = distances_from(&mask, ground.width(), ground.resolution(), start)
        .into_iter()
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max)
        + DOCK_APPROACH_M;
    let need = energy_for(2.0 * far, day.battery_wh, cruise());
    if need > day.battery_wh {
        return Err(bad(format!(
            "a {} Wh battery cannot take the mower to the farthest ground ({far:.1} m from the dock) and back: that takes {need:.1} Wh with the mission's margin",
            day.battery_wh
        )));
    }
    Ok(())
}

/// Simulated ms from the day's midnight to the start of the run.
fn since_midnight_ms(day: &DayConfig) -> u64 {
    u64::from(day.start_minute % (24 * 60)) * 60_000
}

/// How long a run of the day lasts at most, simulated ms: its days, the
/// first from the start to its midnight (a run started at Monday 08:50
/// with `--days 2` ends at Tuesday's midnight).
pub fn run_ms(day: &DayConfig) -> Option<u64> {
    (day.days > 0).then(|| u64::from(day.days) * DAY_MS - since_midnight_ms(day))
}

/// The day's figures at moments of the run: the ground truth and the
/// mission's day, kept at each midnight of the schedule's clock to tell
/// the days apart (the first day is the part of it the run started in).
#[derive(Debug, Default)]
pub struct DayLog {
    /// Simulated ms from the first day's midnight to the run's start.
    offset_ms: u64,
    /// At the end of each day passed.
    marks: Vec<(GroundTruth, DayStatus)>,
}

impl DayLog {
    /// The log of a run of `day`, whose days end at midnight.
    pub fn new(day: &DayConfig) -> Self {
        Self {
            offset_ms: since_midnight_ms(day),
            marks: Vec::new(),
        }
    }

    /// Notes the truth and the mission's day as the run goes: a day ends
    /// when the truth's clock passes its midnight.
    pub fn observe(&mut self, truth: &GroundTruth, day: &DayStatus) {
        let ended = ((self.offset_ms + truth.sim_time_ms) / DAY_MS) as usize;
        while self.marks.len() < ended {
            self.marks.push((*truth, *day));
        }
    }

    /// The figures of the whole run and of each day, from what was noted
    /// and the last `truth` and `day`.
    pub fn figures(&self, truth: &GroundTruth, day: &DayStatus) -> (DayFigures, Vec<DayFigures>) {
        let total = figures(&GroundTruth::default(), &DayStatus::default(), truth, day);
        let mut days = Vec::new();
        let mut from = (GroundTruth::default(), DayStatus::default());
        for to in self.marks.iter().chain(std::iter::once(&(*truth, *day))) {
            let mut f = figures(&from.0, &from.1, &to.0, &to.1);
            f.coverage_pct = Some(round(pct(to.0.mowed_cells, to.0.reachable_cells), 100.0));
            days.push(f);
            from = *to;
        }
        // The last mark can be the final state itself, which adds nothing.
        if self.marks.last().is_some_and(|m| m.0 == *truth) {
            days.pop();
        }
        (total, days)
    }
}

fn pct(a: u32, b: u32) -> f64 {
    if b == 0 {
        0.0
    } else {
        100.0 * f64::from(a) / f64::from(b)
    }
}

fn round(v: f64, f: f64) -> f64 {
    (v * f).round() / f
}

/// The figures between two moments `(t0, d0)` and `(t1, d1)`.
fn figures(t0: &GroundTruth, d0: &DayStatus, t1: &GroundTruth, d1: &DayStatus) -> DayFigures {
    let (b0, b1) = (&t0.body, &t1.body);
    let n = |a: u32, b: u32| u64::from(b.saturating_sub(a));
    let s = |a: u64, b: u64| b.saturating_sub(a) as f64 / 1000.0;
    DayFigures {
        charges: n(b0.charges, b1.charges),
        dockings_tried: n(d0.dockings_tried, d1.dockings_tried),
        dockings_made: n(d0.dockings_made, d1.dockings_made),
        stranded: n(b0.stranded, b1.stranded),
        energy_wh: round(b1.energy_used_wh - b0.energy_used_wh, 1000.0),
        mowing_s: round(s(d0.mowing_ms, d1.mowing_ms), 10.0),
        charging_s: round(s(b0.charging_ms, b1.charging_ms), 10.0),
        returning_s: round(s(d0.returning_ms, d1.returning_ms), 10.0),
        resumes: n(b0.resumes, b1.resumes),
        double_mowed_m2: Some(round(b1.double_mowed_m2 - b0.double_mowed_m2, 1000.0)),
        lift_stops: n(b0.lift_stops, b1.lift_stops),
        lift_stop_ms_max: b1.lift_stop_ms_max as f64,
        mowing_outside_window_s: round(
            s(b0.blade_outside_window_ms, b1.blade_outside_window_ms),
            10.0,
        ),
        // The rain's figures are the run's extremes so far: a stretch shows
        // them where it changed them.
        rain_home_s: (d1.rain_home_ms_max != d0.rain_home_ms_max)
            .then(|| d1.rain_home_ms_max as f64 / 1000.0),
        rain_way_home_s: (d1.rain_home_ms_max != d0.rain_home_ms_max)
            .then(|| d1.rain_way_ms as f64 / 1000.0),
        rain_dry_wait_s_min: (d1.dry_wait_ms_min != d0.dry_wait_ms_min
            && d1.dry_wait_ms_min != u64::MAX)
            .then(|| d1.dry_wait_ms_min as f64 / 1000.0),
        coverage_pct: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_ipc_types::BodyTruth;

    fn at(ms: u64, charges: u32, mowing_ms: u64) -> (GroundTruth, DayStatus) {
        (
            GroundTruth {
                sim_time_ms: ms,
                reachable_cells: 100,
                mowed_cells: (ms / 1_000_000) as u32,
                body: BodyTruth {
                    charges,
                    energy_used_wh: ms as f64 / 1e6,
                    ..BodyTruth::default()
                },
                ..GroundTruth::default()
            },
            DayStatus {
                mowing_ms,
                ..DayStatus::default()
            },
        )
    }

    #[test]
    fn each_day_has_its_own_figures_and_the_run_their_sum() {
        let mut log = DayLog::default();
        let (t, d) = at(1_000_000, 1, 500_000);
        log.observe(&t, &d);
        let (t, d) = at(DAY_MS + 5, 3, 900_000);
        log.observe(&t, &d);
        let (t, d) = at(DAY_MS + 2_000_000, 4, 1_000_000);
        log.observe(&t, &d);
        let (total, days) = log.figures(&t, &d);
        assert_eq!(total.charges, 4);
        assert_eq!(total.mowing_s, 1_000.0);
        assert_eq!(days.len(), 2);
        assert_eq!((days[0].charges, days[1].charges), (3, 1));
        assert_eq!((days[0].mowing_s, days[1].mowing_s), (900.0, 100.0));
        assert_eq!(days[1].coverage_pct, Some(88.0));
        assert!((days[0].energy_wh + days[1].energy_wh - total.energy_wh).abs() < 1e-9);
    }

    #[test]
    fn days_end_at_midnight_of_the_schedule_s_clock() {
        let day = DayConfig {
            dock: None,
            battery_wh: 10.0,
            schedule: Schedule::always(),
            dry_min: 0.0,
            days: 2,
            weather: Vec::new(),
            start_minute: 23 * 60 + 50, // Monday 23:50
        };
        // Monday's last ten minutes, then all of Tuesday.
        assert_eq!(run_ms(&day), Some(2 * DAY_MS - (23 * 60 + 50) * 60_000));
        let mut log = DayLog::new(&day);
        let (t, d) = at(9 * 60_000, 1, 60_000);
        log.observe(&t, &d);
        // The first truth after midnight closes Monday.
        let (t, d) = at(10 * 60_000 + 100, 1, 60_000);
        log.observe(&t, &d);
        let (t, d) = at(11 * 60_000, 2, 120_000);
        log.observe(&t, &d);
        let (total, days) = log.figures(&t, &d);
        assert_eq!(total.charges, 2);
        assert_eq!(days.len(), 2, "{days:?}");
        assert_eq!((days[0].charges, days[1].charges), (1, 1));
    }
}
