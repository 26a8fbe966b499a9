//! Lanes driven without stopping: the next straight step of a lane,
//! requested while the current one runs (sans-IO).
//!
//! A lane is driven in straight steps of at most 40 cm, each computed
//! from where the robot stands. Waiting for each step to end, the robot
//! would stop every 40 cm. Instead, once the board accepted a straight
//! step of the plan, the mission computes the next one from where that
//! step will end (its start and its length along its heading) and
//! requests it at once; the gateway sends it behind the running one, and
//! the firmware starts it without slowing down when the first reaches its
//! target. One step waits at most: the next is asked for when the one
//! waiting starts.
//!
//! The step after is asked for only while the lane goes on straight:
//! the same target, the blade as the leg wants it, no safety rule cutting
//! it short, and the latest pose still on the line: carried on along its
//! heading to the end of the step after, it stays within the lateral
//! tolerance. Otherwise the running step ends the run; the mission waits
//! for fresh poses and corrects from the new estimate, as before.
//!
//! What stops the running step (an obstacle, a stop, the dead-man
//! switch, a lift, the dock) drops the one waiting on the board: the
//! mission waits for its end too (a DONE with no ticks, or the firmware's
//! `Dropped`) before it decides what comes next.

use tankerino_coverage::moves::{Move, Pose};
use tankerino_ipc_types::{CommandKind, CommandState};

use super::{line_step, IdSource, Mission, Output, Outstanding, Phase};

/// A straight step of a lane: the line it follows and where it will end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LaneStep {
    /// Where the line starts.
    pub from: (f64, f64),
    /// The lane's target the step drives towards.
    pub target: (f64, f64),
    /// Where the step ends if it runs to its length: its start moved its
    /// length along its heading.
    pub end: Pose,
}

impl LaneStep {
    /// The step of `distance_m` from `start` on the line `from` to
    /// `target`.
    pub fn new(from: (f64, f64), target: (f64, f64), start: Pose, distance_m: f64) -> Self {
        let end = Pose::new(
            start.x + distance_m * start.theta.cos(),
            start.y + distance_m * start.theta.sin(),
            start.theta,
        );
        Self { from, target, end }
    }
}

/// The request waiting behind the running one, and whether its final
/// status came already (before the running one's: a lost DONE asked
/// again).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Ahead {
    /// The request.
    pub outstanding: Outstanding,
    /// Its final status came.
    pub ended: bool,
}

/// Lateral distance of `p` from the line through `from` and `target`
/// (the distance to `target` when they coincide).
fn off_line(p: (f64, f64), from: (f64, f64), target: (f64, f64)) -> f64 {
    let (lx, ly) = (target.0 - from.0, target.1 - from.1);
    let line = lx.hypot(ly);
    if line < 1e-3 {
        return (target.0 - p.0).hypot(target.1 - p.1);
    }
    ((p.0 - from.0) * ly - (p.1 - from.1) * lx).abs() / line
}

impl Mission {
    /// Requests the lane's next straight step behind the running one when
    /// the lane goes on straight (see the module's doc).
    pub(super) fn look_ahead(&mut self, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) {
        if !self.queued || self.ahead.is_some() || self.held || self.errand.is_some() {
            return;
        }
        if self.phase != Phase::Driving {
            return;
        }
        let Some(Outstanding {
            accepted: true,
            lane: Some(lane),
            ..
        }) = self.outstanding
        else {
            return;
        };
        let (Some(pose), Some(&target)) = (self.pose, self.leg.first()) else {
            return;
        };
        if target != lane.target {
            return;
        }
        let want = self.blade.get(self.next).copied().unwrap_or(true);
        if self.blade_on != Some(want) {
            return;
        }
        let start = lane.end;
        let Some(Move::Forward { distance_m }) =
            line_step(start, lane.from, target, self.precision)
        else {
            return;
        };
        let left = (target.0 - start.x).hypot(target.1 - start.y);
        if left < self.precision.reached_m {
            return;
        }
        // The robot as the latest estimate has it, carried on along its
        // heading to where the step after would end.
        let reach = (start.x - pose.x).hypot(start.y - pose.y) + distance_m;
        let carried = (
            pose.x + reach * pose.theta.cos(),
            pose.y + reach * pose.theta.sin(),
        );
        if off_line(carried, lane.from, target) > self.precision.lateral_m {
            return;
        }
        let mm = (distance_m * 1000.0).round() as u32;
        if let Some(g) = self.guard.as_ref() {
            if !g.passes_forward(mm, (start.x, start.y, start.theta), &self.covariance) {
                return;
            }
        }
        let request = self.publish(CommandKind::Forward, mm, ids, out);
        self.ahead = Some(Ahead {
            outstanding: Outstanding {
                request,
                sent_at: now,
                accepted: false,
                lane: Some(LaneStep::new(lane.from, target, start, distance_m)),
            },
            ended: false,
        });
    }

    /// A status of the request waiting behind the running one. Returns
    /// whether it was that request's.
    pub(super) fn ahead_status(&mut self, id: u64, state: CommandState) -> bool {
        let Some(a) = self
            .ahead
            .as_mut()
            .filter(|a| a.outstanding.request.id == id)
        else {
            return false;
        };
        if state.is_final() {
            a.ended = true;
        } else {
            a.outstanding.accepted = true;
        }
        true
    }

    /// The running request ended: the one waiting behind it, if any,
    /// becomes the running one. Returns whether the robot drives on
    /// (the first reached its target and the next runs): then no fresh
    /// pose is waited for.
    pub(super) fn promote_ahead(&mut self, completed: bool) -> bool {
        let Some(a) = self.ahead.take() else {
            return false;
        };
        if a.ended {
            // Its end came first (a lost DONE asked again): nothing runs.
            return false;
        }
        self.outstanding = Some(Outstanding {
            // Dropped by the board: nothing follows a step that does not run.
            lane: a.outstanding.lane.filter(|_| completed),
            ..a.outstanding
        });
        completed
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;

    use super::*;
    use crate::mission::tests::{done, ideal_after, m_poll, run_plans, Counter};
    use tankerino_coverage::planner_by_name;
    use tankerino_ipc_types::{CommandOutcome, CommandRequest, CommandStatus, OperatorAction};
    use tankerino_map::{Cell, GridMap};

    #[test]
    fn off_line_is_the_distance_across_the_line() {
        assert!((off_line((1.0, 0.3), (0.0, 0.0), (4.0, 0.0)) - 0.3).abs() < 1e-12);
        assert!((off_line((1.0, -0.3), (0.0, 0.0), (0.0, 4.0)) - 1.0).abs() < 1e-12);
        assert!((off_line((3.0, 4.0), (0.0, 0.0), (0.0, 0.0)) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn a_step_ends_its_length_along_its_heading() {
        let s = LaneStep::new(
            (0.0, 0.0),
            (0.0, 5.0),
            Pose::new(0.0, 1.0, std::f64::consts::FRAC_PI_2),
            0.4,
        );
        assert!(s.end.x.abs() < 1e-12 && (s.end.y - 1.4).abs() < 1e-12);
    }

    fn completed(id: u64) -> CommandStatus {
        CommandStatus {
            reason: CommandOutcome::Completed as u8,
            ..done(id)
        }
    }

    fn accepted(id: u64) -> CommandStatus {
        CommandStatus {
            id,
            state: CommandState::Accepted as u8,
            ..Default::default()
        }
    }

    /// A mission on a 6 m x 1.2 m open lawn, driving, and its first
    /// straight step of the plan (the blade's commands and the turns
    /// before it done by an ideal robot).
    fn driving() -> (Mission, Counter, Pose, CommandRequest, u64) {
        let map = GridMap::new(60, 12, 0.1, (0.0, 0.0), Cell::Free);
        let mut m = Mission::new(planner_by_name("swath").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(map);
        let mut pose = Pose::new(0.15, 0.15, 0.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        let mut t = 0;
        loop {
            t += 100;
            assert!(t < 100_000, "no first move");
            let polled = m_poll(&mut m, t, &mut ids);
            for o in run_plans(&mut m, polled) {
                if let Output::Request { request, .. } = o {
                    if request.kind == CommandKind::Forward as u8 {
                        return (m, ids, pose, request, t);
                    }
                    pose = ideal_after(pose, request);
                    m.status(&done(request.id));
                    for _ in 0..3 {
                        m.set_pose(pose.x, pose.y, pose.theta);
                    }
                }
            }
        }
    }

    fn requests(outs: &[Output]) -> Vec<CommandRequest> {
        outs.iter()
            .filter_map(|o| match o {
                Output::Request {
                    request,
                    first: true,
                } => Some(*request),
                _ => None,
            })
            .collect()
    }

    /// A board that runs what it is sent in order, a step behind the
    /// running one: the plan is driven with most steps following the one
    /// before without a stop, and to the end.
    #[test]
    fn a_lane_is_driven_in_steps_that_follow_each_other_without_a_stop() {
        let (mut m, mut ids, mut pose, first, mut t) = driving();
        let mut board: VecDeque<CommandRequest> = VecDeque::from([first]);
        m.status(&accepted(first.id));
        let (mut followed, mut stops) = (0, 0);
        // The running command has been seen by one poll since it started
        // (the mission had its chance to ask for the step after).
        let mut polled_since_start = false;
        let mut skipped = Vec::new();
        while m.phase() != Phase::Completed {
            t += 100;
            assert!(t < 10_000_000, "the mission does not end");
            let polled = m_poll(&mut m, t, &mut ids);
            let polled = run_plans(&mut m, polled);
            skipped.extend(
                polled
                    .iter()
                    .filter(|o| matches!(o, Output::Skipped { .. }))
                    .cloned(),
            );
            for r in requests(&polled) {
                if r.kind == CommandKind::Blade as u8 {
                    m.status(&done(r.id));
                    continue;
                }
                assert!(board.len() < 2, "more than one step waiting: {board:?}");
                if !board.is_empty() {
                    assert_eq!(r.kind, CommandKind::Forward as u8, "only steps follow");
                }
                board.push_back(r);
                m.status(&accepted(r.id));
            }
            if !std::mem::replace(&mut polled_since_start, true) {
                continue;
            }
            let Some(running) = board.pop_front() else {
                polled_since_start = false;
                continue;
            };
            polled_since_start = false;
            pose = ideal_after(pose, running);
            m.status(&completed(running.id));
            if board.is_empty() {
                stops += 1;
                for _ in 0..3 {
                    m.set_pose(pose.x, pose.y, pose.theta);
                }
            } else {
                followed += 1;
                // A pose while the next runs, as the localizer has it.
                m.set_pose(pose.x, pose.y, pose.theta);
            }
        }
        assert!(
            followed > stops,
            "{followed} steps followed the one before, {stops} stops"
        );
        assert!(skipped.is_empty(), "waypoints skipped: {skipped:?}");
    }

    #[test]
    fn no_step_follows_when_the_robot_drifts_off_the_line() {
        let (mut m, mut ids, pose, first, t) = driving();
        assert_eq!(first.kind, CommandKind::Forward as u8, "{first:?}");
        m.status(&accepted(first.id));
        // 3 cm to the side (the tolerance is 2): the next move must be
        // made from the pose the robot will stop at.
        m.set_pose(pose.x + 0.1, pose.y + 0.03, pose.theta);
        assert!(requests(&m_poll(&mut m, t + 100, &mut ids)).is_empty());
        // Back on the line: the step after is asked for.
        m.set_pose(pose.x + 0.1, pose.y, pose.theta);
        let next = requests(&m_poll(&mut m, t + 200, &mut ids));
        assert_eq!(next.len(), 1, "{next:?}");
        assert_eq!(next[0].kind, CommandKind::Forward as u8);
    }

    #[test]
    fn one_move_at_a_time_sends_nothing_ahead() {
        let (mut m, mut ids, _, first, t) = driving();
        m.set_queued(false);
        m.status(&accepted(first.id));
        assert!(requests(&m_poll(&mut m, t + 100, &mut ids)).is_empty());
        m.set_queued(true);
        assert_eq!(requests(&m_poll(&mut m, t + 200, &mut ids)).len(), 1);
    }

    #[test]
    fn an_obstacle_stopping_the_step_waits_for_the_dropped_one_then_backs_off() {
        let (mut m, mut ids, pose, first, t) = driving();
        m.status(&accepted(first.id));
        let next = requests(&m_poll(&mut m, t + 100, &mut ids));
        assert_eq!(next.len(), 1, "{next:?}");
        m.status(&accepted(next[0].id));
        let obstructed = |id| CommandStatus {
            reason: CommandOutcome::Obstructed as u8,
            ..done(id)
        };
        m.status(&obstructed(first.id));
        for _ in 0..3 {
            m.set_pose(pose.x + 0.2, pose.y, pose.theta);
        }
        let waiting = m_poll(&mut m, t + 200, &mut ids);
        assert!(
            requests(&waiting).is_empty(),
            "a move before the dropped step ended: {waiting:?}"
        );
        // The board dropped the step: its DONE, with the same outcome.
        m.status(&obstructed(next[0].id));
        for _ in 0..3 {
            m.set_pose(pose.x + 0.2, pose.y, pose.theta);
        }
        let after = requests(&m_poll(&mut m, t + 300, &mut ids));
        assert_eq!(after.len(), 1, "{after:?}");
        assert_eq!(after[0].kind, CommandKind::Backward as u8, "{after:?}");
    }
}
