//! The mission's errands away from the plan (sans-IO): home to the dock
//! and into it, out of it again, and back to where mowing stopped.
//!
//! Home is an A* transit with the blade off to the approach point, a
//! [`DOCK_APPROACH_M`] out from the docked pose on the dock's centre line;
//! a turn onto the dock's heading and a lidar sweep over the dock (back to
//! the approach point when it shows the mower off the line); and one
//! straight move in, a little
//! longer than the way left, that the firmware ends where the charging
//! contacts close (`CommandOutcome::Docked`). A run that ends short of
//! the dock (nothing stopped it) goes on in short steps, up to 1.5 m
//! more: the estimate was short of the dock, and the dock is ahead. One
//! that the dock's face stopped without the contacts backs out to the
//! approach point and tries again, aiming a little to one side of the
//! line and then the other, at most [`DOCK_TRIES`] times. Leaving reverses out along the same line; then a
//! transit with the blade off takes the mower back to the point where it
//! stopped mowing, and the plan goes on from its next waypoint.

use tankerino_config::day::DockPose;
use tankerino_config::BODY_RADIUS_M;
use tankerino_coverage::moves::{Move, Pose};
use tankerino_coverage::zoned::GardenWays;
use tankerino_ipc_types::CommandKind;
use tankerino_model::angle::wrap;

use super::{line_step, passed, IdSource, Mission, Output, BACK_OFF_M};

/// How far out from the docked pose the straight run into the dock
/// begins, metres.
pub const DOCK_APPROACH_M: f64 = 0.6;
/// The run in is this much longer than the way to the docked pose; the
/// contacts end it first.
const DOCK_OVERSHOOT_M: f64 = 0.08;
/// Runs into the dock before the mission gives up.
pub const DOCK_TRIES: u32 = 5;
/// Each run in aims this far to the left of the dock's centre line (to the
/// right when negative), metres: a run the dock's face stopped beside the
/// contacts says the estimate is off sideways, not to which side, so the
/// next runs search either side of the line, a contact window's half
/// (8 cm) at a time, covering an estimate up to 16 cm off the line.
const LATERAL_SEARCH_M: [f64; DOCK_TRIES as usize] = [0.0, 0.04, -0.04, 0.08, -0.08];
/// A run in that ended short of the dock (neither the contacts nor the
/// dock's face stopped it) goes on in steps of this, metres: the dock is
/// ahead, the estimate was short of it.
const CREEP_STEP_M: f64 = 0.15;
/// At most this far beyond the run's planned end, metres.
const CREEP_MAX_M: f64 = 1.5;
/// Times a way home drives to the approach point again because a sweep
/// at it showed the mower off the dock's line.
const MAX_REALIGNS: u32 = 3;
/// Moves of a transit an obstacle stopped before the errand gives up.
const MAX_ERRAND_OBSTRUCTIONS: u32 = 8;
/// Aligned with the dock's heading within this, degrees.
const ALIGN_DEG: f64 = 2.0;
/// Farther than this off the dock's line after a miss, the mower drives
/// to the approach point again before it turns in, metres.
const OFF_LINE_M: f64 = 0.05;

/// Nearer the docked pose than this, the run in keeps the dock's heading,
/// metres.
const AIM_MIN_M: f64 = 0.3;

/// Where the errands go: the dock's docked pose and approach point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DockPlace {
    /// The dock as the owner placed it.
    pub dock: DockPose,
    /// The mower's centre and heading when docked.
    pub docked: (f64, f64, f64),
    /// Where the run in starts.
    pub approach: (f64, f64),
}

impl DockPlace {
    /// How far `pose` is off the dock's centre line, metres.
    pub fn off_line(&self, pose: Pose) -> f64 {
        let (ax, ay) = self.approach;
        let h = self.docked.2;
        ((pose.x - ax) * h.sin() - (pose.y - ay) * h.cos()).abs()
    }

    /// The places of `dock` for the mower's body.
    pub fn new(dock: DockPose) -> Self {
        Self {
            dock,
            docked: dock.docked(BODY_RADIUS_M),
            approach: dock.approach(BODY_RADIUS_M, DOCK_APPROACH_M),
        }
    }

    /// The heading of the run in from `pose`: at the docked pose's centre,
    /// which takes a mower a little off the line onto it over the run;
    /// the dock's own heading within [`AIM_MIN_M`] of it.
    pub fn aim(&self, pose: Pose) -> f64 {
        let (dx, dy, h) = self.docked;
        if (dx - pose.x).hypot(dy - pose.y) < AIM_MIN_M {
            h
        } else {
            (dy - pose.y).atan2(dx - pose.x)
        }
    }

    /// The same places `d` metres to the left of the centre line (to the
    /// right when negative).
    pub fn shifted(&self, d: f64) -> Self {
        let h = self.docked.2;
        let (nx, ny) = (-h.sin() * d, h.cos() * d);
        Self {
            dock: self.dock,
            docked: (self.docked.0 + nx, self.docked.1 + ny, h),
            approach: (self.approach.0 + nx, self.approach.1 + ny),
        }
    }
}

/// The stage of an errand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Errand {
    /// Driving to the approach point, blade off.
    ToDock,
    /// Turning onto the dock's heading at the approach point.
    Align,
    /// The straight run in.
    Enter,
    /// A run in missed: backing out to the approach point.
    BackOut,
    /// In the dock, contacts closed.
    Docked,
    /// Reversing out of the dock along its line.
    Leave,
    /// Driving back to where mowing stopped, blade off.
    ToResume,
}

/// What an errand came to, for the mower's day.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrandEvent {
    /// A run into the dock began.
    DockTried,
    /// The contacts closed: docked.
    Docked,
    /// A run in ended without the contacts; another follows.
    DockMissed,
    /// [`DOCK_TRIES`] runs in missed, or no way home is known.
    DockFailed,
    /// Out of the dock.
    LeftDock,
    /// Back where mowing stopped: the plan goes on.
    Resumed,
}

impl Mission {
    /// Gives the mission its dock, for the errands. On a garden (given
    /// first, [`Mission::set_garden`]) the errands' ways are found as the
    /// plan's transits are.
    pub fn set_dock(&mut self, dock: DockPose) {
        self.dock = Some(DockPlace::new(dock));
        if let Some(g) = &self.garden {
            match GardenWays::new(&g.garden, self.cut_width) {
                Ok(w) => self.ways = Some(std::sync::Arc::new(w)),
                Err(e) => tracing::warn!("the garden's ways for errands: {e}"),
            }
        }
    }

    /// The points that take the mower from `pose` to `goal` with the blade
    /// off: on a garden the way its transits would take, else the leg the
    /// plan's own detours take.
    pub(super) fn errand_way(&self, pose: Pose, goal: (f64, f64)) -> Option<Vec<(f64, f64)>> {
        match &self.ways {
            Some(w) => w
                .way((pose.x, pose.y), goal)
                .map(|way| way.into_iter().skip(1).collect()),
            None => self.leg_to(pose, goal),
        }
    }

    /// The dock's places, if the mission has a dock.
    pub fn dock_place(&self) -> Option<DockPlace> {
        self.dock
    }

    /// The errand under way.
    pub fn errand(&self) -> Option<Errand> {
        self.errand
    }

    /// The mower stands in its dock (it started there): nothing moves
    /// until [`Mission::leave_dock`].
    pub fn assume_docked(&mut self) {
        if self.dock.is_some() {
            self.errand = Some(Errand::Docked);
            self.errand_leg.clear();
        }
    }

    /// Sends the mower home: the move under way ends, then the blade goes
    /// off and the mower drives into the dock. Where it stopped mowing is
    /// kept to go back to. `false` without a dock.
    pub fn go_home(&mut self) -> bool {
        if self.dock.is_none() {
            return false;
        }
        match self.errand {
            Some(Errand::ToDock | Errand::Align | Errand::Enter | Errand::BackOut) => {}
            Some(Errand::Docked) => {}
            Some(Errand::Leave | Errand::ToResume) => {
                // Out again before it got back to work: where it stopped
                // is still where it stopped.
                self.start_errand(Errand::ToDock);
                self.dock_tries = 0;
            }
            None => {
                self.mark_resume = self.phase == super::Phase::Driving;
                self.leg.clear();
                self.start_errand(Errand::ToDock);
                self.dock_tries = 0;
            }
        }
        self.errand_obstructions = 0;
        self.realigns = 0;
        true
    }

    /// Leaves the dock and goes back to mowing where it stopped. `false`
    /// when the mower is not docked.
    pub fn leave_dock(&mut self) -> bool {
        if self.errand != Some(Errand::Docked) {
            return false;
        }
        self.start_errand(Errand::Leave);
        self.errand_obstructions = 0;
        true
    }

    fn start_errand(&mut self, errand: Errand) {
        self.errand = Some(errand);
        self.errand_leg.clear();
        self.errand_sent = false;
        self.line_from = None;
    }

    /// Drives the errand under way one move on from `pose`.
    pub(super) fn drive_errand(
        &mut self,
        errand: Errand,
        pose: Pose,
        now: u64,
        ids: &mut dyn IdSource,
        out: &mut Vec<Output>,
    ) {
        let Some(dock) = self.dock else {
            self.errand = None;
            return;
        };
        // After a miss, the next run in aims beside the line.
        let place = dock.shifted(
            LATERAL_SEARCH_M
                .get(self.dock_tries as usize)
                .copied()
                .unwrap_or(0.0),
        );
        let obstructed = std::mem::take(&mut self.obstructed);
        // Every errand runs with the blade off.
        if errand != Errand::Docked && self.blade_off_first(now, ids, out) {
            return;
        }
        match errand {
            Errand::Docked => {}
            Errand::ToDock | Errand::ToResume => {
                if self.mark_resume && errand == Errand::ToDock {
                    self.mark_resume = false;
                    self.resume_at = Some((pose.x, pose.y));
                }
                if obstructed {
                    self.errand_obstructions += 1;
                    if self.errand_obstructions >= MAX_ERRAND_OBSTRUCTIONS {
                        if errand == Errand::ToDock {
                            out.push(Output::Errand(ErrandEvent::DockFailed));
                            self.errand = None;
                            return;
                        }
                        return self.back_at_work(out);
                    }
                    self.errand_leg.clear();
                    self.request(
                        CommandKind::Backward,
                        (BACK_OFF_M * 1000.0) as u32,
                        now,
                        ids,
                        out,
                    );
                    return;
                }
                let goal = match errand {
                    Errand::ToDock => Some(place.approach),
                    _ => self.resume_at,
                };
                let Some(goal) = goal else {
                    return self.back_at_work(out);
                };
                if self.errand_leg.is_empty() {
                    match self.errand_way(pose, goal) {
                        Some(leg) => self.errand_leg = leg,
                        None if errand == Errand::ToDock => {
                            out.push(Output::Errand(ErrandEvent::DockFailed));
                            self.errand = None;
                            return;
                        }
                        // No way back to where it stopped: the plan's
                        // own leg finds its way to the next waypoint.
                        None => return self.back_at_work(out),
                    }
                }
                if self.follow_errand_leg(pose, now, ids, out) {
                    if errand == Errand::ToDock {
                        self.start_errand(Errand::Align);
                        self.drive_errand(Errand::Align, pose, now, ids, out);
                    } else {
                        self.back_at_work(out);
                    }
                }
            }
            Errand::Align => {
                let turn = wrap(place.aim(pose) - pose.theta);
                let aligned = turn.abs().to_degrees() <= ALIGN_DEG;
                if !self.errand_sent {
                    if aligned {
                        // Facing the dock: a lidar sweep over it and what
                        // stands around it sharpens the estimate before
                        // the run in.
                        self.errand_sent = true;
                        self.request(CommandKind::Scan, 0, now, ids, out);
                    } else {
                        self.request_move(Move::Turn { angle_rad: turn }, now, ids, out);
                    }
                } else if place.off_line(pose) > OFF_LINE_M && self.realigns < MAX_REALIGNS {
                    // The sweep put the mower off the dock's line: to the
                    // approach point again.
                    self.realigns += 1;
                    self.start_errand(Errand::ToDock);
                } else if !aligned {
                    // The sweep moved the estimate: face the contacts again.
                    self.request_move(Move::Turn { angle_rad: turn }, now, ids, out);
                } else {
                    self.start_errand(Errand::Enter);
                    self.drive_errand(Errand::Enter, pose, now, ids, out);
                }
            }
            Errand::Enter => {
                if !self.errand_sent {
                    self.errand_sent = true;
                    self.docked_outcome = false;
                    self.creep_m = 0.0;
                    let (dx, dy, h) = place.docked;
                    let along = (dx - pose.x) * h.cos() + (dy - pose.y) * h.sin();
                    let way = if along > 0.0 {
                        (dx - pose.x).hypot(dy - pose.y)
                    } else {
                        0.0
                    };
                    let mm = ((way + DOCK_OVERSHOOT_M) * 1000.0).round() as u32;
                    out.push(Output::Errand(ErrandEvent::DockTried));
                    self.request(CommandKind::Forward, mm, now, ids, out);
                } else if std::mem::take(&mut self.docked_outcome) {
                    self.errand = Some(Errand::Docked);
                    self.dock_tries = 0;
                    out.push(Output::Errand(ErrandEvent::Docked));
                } else if !obstructed && self.creep_m < CREEP_MAX_M {
                    self.creep_m += CREEP_STEP_M;
                    let mm = (CREEP_STEP_M * 1000.0).round() as u32;
                    self.request(CommandKind::Forward, mm, now, ids, out);
                } else {
                    self.dock_tries += 1;
                    if self.dock_tries >= DOCK_TRIES {
                        self.errand = None;
                        out.push(Output::Errand(ErrandEvent::DockFailed));
                    } else {
                        out.push(Output::Errand(ErrandEvent::DockMissed));
                        self.start_errand(Errand::BackOut);
                        self.drive_errand(Errand::BackOut, pose, now, ids, out);
                    }
                }
            }
            Errand::BackOut | Errand::Leave => {
                if !self.errand_sent {
                    self.errand_sent = true;
                    let (ax, ay) = place.approach;
                    let h = place.docked.2;
                    let back = if errand == Errand::Leave {
                        DOCK_APPROACH_M
                    } else {
                        ((pose.x - ax) * h.cos() + (pose.y - ay) * h.sin()).max(0.0)
                    };
                    let mm = (back * 1000.0).round() as u32;
                    if mm > 0 {
                        self.request(CommandKind::Backward, mm, now, ids, out);
                        return;
                    }
                }
                if errand == Errand::Leave {
                    out.push(Output::Errand(ErrandEvent::LeftDock));
                    self.start_errand(Errand::ToResume);
                    return;
                }
                // Off the line after the miss: drive to the approach point
                // again; else turn in from here.
                let next = if place.off_line(pose) > OFF_LINE_M {
                    Errand::ToDock
                } else {
                    Errand::Align
                };
                self.start_errand(next);
            }
        }
    }

    /// Back where mowing stopped: the plan goes on, on the line it was on.
    fn back_at_work(&mut self, out: &mut Vec<Output>) {
        self.line_from = self.resume_at.take();
        self.errand = None;
        self.errand_leg.clear();
        out.push(Output::Errand(ErrandEvent::Resumed));
    }

    /// One move along the errand's leg; `true` when its end is reached.
    pub(super) fn follow_errand_leg(
        &mut self,
        pose: Pose,
        now: u64,
        ids: &mut dyn IdSource,
        out: &mut Vec<Output>,
    ) -> bool {
        loop {
            let Some(&target) = self.errand_leg.first() else {
                return true;
            };
            let distance = (target.0 - pose.x).hypot(target.1 - pose.y);
            if distance < self.precision.reached_m || passed(pose, target) {
                self.line_from = Some(target);
                self.errand_leg.remove(0);
                continue;
            }
            let from = self.line_from.unwrap_or((pose.x, pose.y));
            match line_step(pose, from, target, self.precision) {
                Some(m) => {
                    self.request_move(m, now, ids, out);
                    return false;
                }
                None => {
                    self.line_from = Some(target);
                    self.errand_leg.remove(0);
                }
            }
        }
    }

    /// The length of the way home from `pose`: the transit to the approach
    /// point and the run in, metres; `None` without a dock or a way.
    pub fn way_home_m(&self, pose: (f64, f64, f64)) -> Option<f64> {
        let place = self.dock?;
        let p = Pose::new(pose.0, pose.1, pose.2);
        let leg = self.errand_way(p, place.approach)?;
        let mut at = (pose.0, pose.1);
        let mut len = 0.0;
        for q in leg {
            len += (q.0 - at.0).hypot(q.1 - at.1);
            at = q;
        }
        Some(len + DOCK_APPROACH_M)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Phase;
    use tankerino_coverage::planner_by_name;
    use tankerino_ipc_types::{
        CommandOutcome, CommandRequest, CommandState, CommandStatus, OperatorAction,
    };
    use tankerino_map::{Cell, GridMap};

    struct Counter(u64);
    impl IdSource for Counter {
        fn next_id(&mut self) -> u64 {
            self.0 += 1;
            self.0
        }
    }

    /// A robot that does exactly what it is told, and a dock whose
    /// contacts close on the run in, after `misses` runs that its face
    /// stops beside them and `shorts` runs that end short of it.
    struct Yard {
        mission: Mission,
        ids: Counter,
        pose: Pose,
        t: u64,
        misses: u32,
        shorts: u32,
        events: Vec<ErrandEvent>,
        blade: Option<bool>,
    }

    impl Yard {
        fn new(misses: u32) -> Self {
            let mut mission = Mission::new(planner_by_name("grid").unwrap(), 0.25);
            mission.set_map(GridMap::new(60, 40, 0.1, (0.0, 0.0), Cell::Free));
            mission.set_dock(DockPose::parse("5.5,2.0,0").unwrap());
            let pose = Pose::new(0.3, 0.3, 0.0);
            mission.set_pose(pose.x, pose.y, pose.theta);
            let mut ids = Counter(0);
            mission.operator(OperatorAction::AutopilotOn, 0, &mut ids);
            Self {
                mission,
                ids,
                pose,
                t: 0,
                misses,
                shorts: 0,
                events: Vec::new(),
                blade: None,
            }
        }

        /// Polls once, carries out what was requested.
        fn step(&mut self) {
            self.t += 100;
            let mut outs = self.mission.poll(self.t, &mut self.ids);
            let jobs: Vec<_> = outs
                .iter()
                .filter_map(|o| match o {
                    Output::Plan(j) => Some(j.clone()),
                    _ => None,
                })
                .collect();
            for j in jobs {
                outs.extend(self.mission.plan_done(j.run()));
            }
            for o in outs {
                match o {
                    Output::Errand(e) => self.events.push(e),
                    Output::Request {
                        request,
                        first: true,
                    } => self.carry_out(request),
                    _ => {}
                }
            }
        }

        fn carry_out(&mut self, r: CommandRequest) {
            let v = f64::from(r.value) / 1000.0;
            let mut outcome = CommandOutcome::Completed;
            let kind = CommandKind::from_u8(r.kind).unwrap();
            let entering = self.mission.errand() == Some(Errand::Enter);
            self.pose = match kind {
                CommandKind::Forward if entering && self.shorts > 0 => {
                    // The estimate was ahead of the truth: the run ends
                    // 10 cm short of the contacts, nothing stopped it.
                    self.shorts -= 1;
                    let (x, y, h) = self.mission.dock_place().unwrap().docked;
                    Pose::new(x - 0.1 * h.cos(), y - 0.1 * h.sin(), h)
                }
                CommandKind::Forward if entering && self.misses == 0 => {
                    outcome = CommandOutcome::Docked;
                    let (x, y, h) = self.mission.dock_place().unwrap().docked;
                    Pose::new(x, y, h)
                }
                CommandKind::Forward if entering => {
                    // Beside the contacts, the dock's face ahead: a little
                    // off the line, stopped by the obstacle.
                    self.misses -= 1;
                    outcome = CommandOutcome::Obstructed;
                    let p = self.pose.after(Move::Forward { distance_m: v });
                    Pose::new(p.x, p.y + 0.02, p.theta)
                }
                CommandKind::Forward => self.pose.after(Move::Forward { distance_m: v }),
                CommandKind::Backward => self.pose.after(Move::Forward { distance_m: -v }),
                CommandKind::TurnLeft => self.pose.after(Move::Turn {
                    angle_rad: v.to_radians(),
                }),
                CommandKind::TurnRight => self.pose.after(Move::Turn {
                    angle_rad: -v.to_radians(),
                }),
                CommandKind::Blade => {
                    self.blade = Some(r.value == 1);
                    self.pose
                }
                _ => self.pose,
            };
            let motion = matches!(
                kind,
                CommandKind::Forward
                    | CommandKind::Backward
                    | CommandKind::TurnLeft
                    | CommandKind::TurnRight
            );
            if motion && self.mission.errand().is_some() {
                assert_eq!(
                    self.blade,
                    Some(false),
                    "an errand drives with the blade off"
                );
            }
            self.mission.status(&CommandStatus {
                id: r.id,
                state: CommandState::Done as u8,
                reason: outcome as u8,
                ..Default::default()
            });
            for _ in 0..3 {
                self.mission
                    .set_pose(self.pose.x, self.pose.y, self.pose.theta);
            }
        }

        fn until(&mut self, what: &str, done: impl Fn(&Self) -> bool) {
            for _ in 0..5_000 {
                if done(self) {
                    return;
                }
                self.step();
            }
            panic!(
                "never {what}: {:?} at {:?}",
                self.mission.errand(),
                self.pose
            );
        }
    }

    #[test]
    fn runs_after_a_miss_aim_either_side_of_the_line() {
        // A dock facing +x: its line runs along y = 2.
        let place = DockPlace::new(DockPose::parse("5.5,2.0,0").unwrap());
        let (ax, ay) = place.approach;
        assert!((ay - 2.0).abs() < 1e-9);
        // From the approach point the run in heads straight along the line;
        // from 3 cm off it, at the contacts.
        assert!(place.aim(Pose::new(ax, ay, 0.0)).abs() < 1e-9);
        let off = place.aim(Pose::new(ax, ay - 0.03, 0.0));
        assert!(off > 0.0 && off.to_degrees() < 3.0, "{off}");
        let left = place.shifted(LATERAL_SEARCH_M[1]);
        let right = place.shifted(LATERAL_SEARCH_M[2]);
        assert!((left.docked.1 - 2.04).abs() < 1e-9 && (right.docked.1 - 1.96).abs() < 1e-9);
        assert_eq!(left.docked.0, place.docked.0);
        assert!(left.off_line(Pose::new(ax, 2.04, 0.0)) < 1e-9);
        // Every run searches a place of its own, the first on the line.
        assert_eq!(LATERAL_SEARCH_M[0], 0.0);
        for (i, a) in LATERAL_SEARCH_M.iter().enumerate() {
            for b in &LATERAL_SEARCH_M[i + 1..] {
                assert!((a - b).abs() >= 0.04, "{LATERAL_SEARCH_M:?}");
            }
        }
    }

    #[test]
    fn home_into_the_dock_out_again_and_on_from_where_it_stopped() {
        let mut y = Yard::new(0);
        y.until("mowing", |y| y.mission.plan().1 >= 5);
        let next = y.mission.plan().1;
        assert!(y.mission.go_home());
        y.until("docked", |y| y.mission.errand() == Some(Errand::Docked));
        assert_eq!(y.events, [ErrandEvent::DockTried, ErrandEvent::Docked]);
        let stopped = y.mission.resume_at.expect("where it stopped is kept");
        assert_eq!(
            y.mission.plan().1,
            next,
            "no waypoint skipped on the way home"
        );
        // Nothing moves while docked.
        let docked = y.pose;
        for _ in 0..20 {
            y.step();
        }
        assert_eq!(y.pose, docked);
        assert!(y.mission.leave_dock());
        y.until("back at work", |y| y.mission.errand().is_none());
        assert_eq!(y.events[2..], [ErrandEvent::LeftDock, ErrandEvent::Resumed]);
        assert!((y.pose.x - stopped.0).hypot(y.pose.y - stopped.1) < 0.05);
        y.until("done", |y| y.mission.phase() == Phase::Completed);
        // Done: home again.
        assert!(y.mission.go_home());
        y.until("docked", |y| y.mission.errand() == Some(Errand::Docked));
    }

    #[test]
    fn a_missed_run_in_backs_out_and_tries_again_and_too_many_give_up() {
        let mut y = Yard::new(1);
        y.until("mowing", |y| y.mission.plan().1 >= 2);
        y.mission.go_home();
        y.until("docked", |y| y.mission.errand() == Some(Errand::Docked));
        assert_eq!(
            y.events,
            [
                ErrandEvent::DockTried,
                ErrandEvent::DockMissed,
                ErrandEvent::DockTried,
                ErrandEvent::Docked
            ]
        );
        // A run that ends short of the dock goes on, without a new try.
        let mut y = Yard::new(0);
        y.shorts = 1;
        y.until("mowing", |y| y.mission.plan().1 >= 2);
        y.mission.go_home();
        y.until("docked", |y| y.mission.errand() == Some(Errand::Docked));
        assert_eq!(y.events, [ErrandEvent::DockTried, ErrandEvent::Docked]);
        let mut y = Yard::new(DOCK_TRIES);
        y.until("mowing", |y| y.mission.plan().1 >= 2);
        y.mission.go_home();
        y.until("given up", |y| y.events.contains(&ErrandEvent::DockFailed));
        let tried = y
            .events
            .iter()
            .filter(|e| **e == ErrandEvent::DockTried)
            .count();
        assert_eq!(tried, DOCK_TRIES as usize);
    }
}
