//! `--kill power@TIME`, what the report says of each power cut (sans-IO):
//! where the mission stood when the power went (its zone and the
//! waypoints reached), where the restarted planner took it up, and the
//! lawn cut again around the resume; and [`Catchup`], whether the brain
//! took in what the board said before the power went.
//!
//! A real cut takes the board and the brain at once, while the localizer
//! is a few milliseconds of the board's reports behind: at the robot's
//! pace a few millimetres. At 20 times the wall clock those milliseconds
//! are twenty times the ground, so the supervisor cuts the board first
//! (the simulator stopped: the wheels stand), lets the brain take in the
//! reports on their way, and kills it then.

use tankerino_ipc_types::{GroundTruth, MissionStatus, ReportTime};
use tankerino_report::PowerCutFigures;

/// One power cut as the supervisor saw it.
#[derive(Clone, Debug, PartialEq)]
struct Cut {
    sim_ms: u64,
    /// The mission status last heard before the cut.
    before: Option<MissionStatus>,
    /// The first status of the planner that came up after it.
    after: Option<MissionStatus>,
    /// When that status came, simulated ms.
    after_ms: Option<u64>,
    /// The truth's double-mowed area at the cut, m².
    double_mowed_at_cut: f64,
}

/// The power cuts of a mission.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PowerCuts {
    cuts: Vec<Cut>,
}

impl PowerCuts {
    /// The power is cut at simulated `sim_ms`, with `mission` the status
    /// last heard and `truth` the ground truth last seen.
    pub fn cut(
        &mut self,
        sim_ms: u64,
        mission: Option<&MissionStatus>,
        truth: Option<&GroundTruth>,
    ) {
        self.cuts.push(Cut {
            sim_ms,
            before: mission.copied(),
            after: None,
            after_ms: None,
            double_mowed_at_cut: truth.map_or(0.0, |t| t.body.double_mowed_m2),
        });
    }

    /// A mission status heard at simulated `sim_ms`, after every status
    /// the planner killed by the last cut had sent was taken: the first is
    /// where its successor took the mission up.
    pub fn observe(&mut self, mission: &MissionStatus, sim_ms: u64) {
        let Some(cut) = self.cuts.last_mut() else {
            return;
        };
        if cut.after.is_none() {
            cut.after = Some(*mission);
            cut.after_ms = Some(sim_ms);
        }
    }

    /// The report's figures, with `truth` the ground truth at the end:
    /// each cut's double-mowed area is what the truth counted from it to
    /// the next cut (or the end).
    pub fn figures(&self, truth: Option<&GroundTruth>) -> Vec<PowerCutFigures> {
        let end = truth.map_or(0.0, |t| t.body.double_mowed_m2);
        self.cuts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let until = self.cuts.get(i + 1).map_or(end, |n| n.double_mowed_at_cut);
                PowerCutFigures {
                    sim_s: c.sim_ms as f64 / 1000.0,
                    zone_before: c.before.map_or(0, |m| m.zone),
                    waypoints_done_before: c.before.map_or(0, |m| m.waypoints_done),
                    zone_after: c.after.map(|m| m.zone),
                    waypoints_done_after: c.after.map(|m| m.waypoints_done),
                    resumed_after_s: c
                        .after_ms
                        .map(|t| t.saturating_sub(c.sim_ms) as f64 / 1000.0),
                    double_mowed_m2: ((until - c.double_mowed_at_cut).max(0.0) * 1000.0).round()
                        / 1000.0,
                }
            })
            .collect()
    }
}

/// Whether the brain took in every report the board sent: the report
/// last published by the serial gateway against the report of the last
/// pose the localizer published.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Catchup {
    report: Option<ReportTime>,
    pose: Option<ReportTime>,
}

impl Catchup {
    /// The serial gateway published a report sent at `at`.
    pub fn report(&mut self, at: ReportTime) {
        self.report = Some(at);
    }

    /// The localizer published a pose of the report sent at `at`.
    pub fn pose(&mut self, at: ReportTime) {
        self.pose = Some(at);
    }

    /// Whether the last pose is of the last report (or of one after it,
    /// a report this side has not seen yet), or no report came at all.
    pub fn caught_up(&self) -> bool {
        match (self.report, self.pose) {
            (None, _) => true,
            (Some(_), None) => false,
            (Some(report), Some(pose)) => !report.after(pose),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_brain_has_caught_up_once_a_pose_of_the_last_report_came() {
        let at = |epoch, device_time_ms| ReportTime {
            epoch,
            device_time_ms,
        };
        let mut c = Catchup::default();
        assert!(c.caught_up(), "nothing said, nothing to take in");
        c.report(at(7, 1_000));
        assert!(!c.caught_up());
        c.pose(at(7, 950));
        c.report(at(7, 1_050));
        assert!(!c.caught_up(), "two reports behind");
        c.pose(at(7, 1_050));
        assert!(c.caught_up());
        // A pose of the boot before is not of the board's last report.
        c.report(at(8, 10));
        assert!(!c.caught_up());
        c.pose(at(8, 10));
        assert!(c.caught_up());
    }

    fn status(zone: u32, done: u32, resumes: u32) -> MissionStatus {
        MissionStatus {
            zone,
            waypoints_done: done,
            resumes,
            ..MissionStatus::default()
        }
    }

    fn mowed(m2: f64) -> GroundTruth {
        let mut t = GroundTruth::default();
        t.body.double_mowed_m2 = m2;
        t
    }

    #[test]
    fn a_cut_is_taken_up_by_the_restarted_planner_s_first_status() {
        let mut cuts = PowerCuts::default();
        cuts.cut(60_000, Some(&status(2, 40, 0)), Some(&mowed(0.1)));
        cuts.observe(&status(2, 40, 1), 63_000);
        cuts.observe(&status(2, 45, 1), 70_000);
        let f = cuts.figures(Some(&mowed(0.4)));
        assert_eq!(f.len(), 1);
        assert_eq!((f[0].zone_before, f[0].waypoints_done_before), (2, 40));
        assert_eq!(
            (f[0].zone_after, f[0].waypoints_done_after),
            (Some(2), Some(40))
        );
        assert_eq!(f[0].resumed_after_s, Some(3.0));
        assert_eq!(f[0].double_mowed_m2, 0.3);
    }

    #[test]
    fn each_cut_counts_the_lawn_cut_again_until_the_next() {
        let mut cuts = PowerCuts::default();
        cuts.cut(10_000, Some(&status(1, 5, 0)), Some(&mowed(0.0)));
        cuts.cut(20_000, None, Some(&mowed(0.25)));
        cuts.observe(&status(1, 9, 2), 21_000);
        let f = cuts.figures(Some(&mowed(0.5)));
        assert_eq!((f[0].double_mowed_m2, f[1].double_mowed_m2), (0.25, 0.25));
        // The first cut's planner never spoke again before the second.
        assert_eq!(f[0].zone_after, None);
        assert_eq!(f[1].waypoints_done_after, Some(9));
    }
}
