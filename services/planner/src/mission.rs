//! The mission executor: manual and automatic mode, and the coverage plan
//! turned into robot commands move by move (sans-IO).
//!
//! In automatic mode it plans coverage from the current map and pose with
//! the chosen [`CoveragePlanner`], then drives the plan's waypoints in
//! order. Each command is one move of the thesis' CarrotCasing: a turn
//! towards the carrot, a point on the line to the next waypoint a little
//! ahead of the robot, or a straight step of at most 40 cm, taken without a
//! turn while it keeps the robot within 2 cm of the line. After a
//! command ends it waits for fresh poses and computes the next move from
//! the new estimate, so errors of one move are corrected by the next; along
//! a straight lane it asks for the next step before the running one ends,
//! from where that one will end, so that the board drives the lane without
//! stopping (`ahead`, off with [`Mission::set_queued`]). A leg
//! that the map now shows blocked is driven around with A*; a waypoint that
//! no longer has clearance is skipped.
//!
//! In manual mode it drives only what the operator asks for, one command
//! at a time: a step forward or backward, a turn, a scan, or the blade on
//! or off (in automatic mode the mission decides the blade and ignores the
//! operator's). The step climbs or descends a ladder ([`MANUAL_STEPS`],
//! 5 cm and 5 degrees to 1 m and 45 degrees) by the operator's Increase and
//! Decrease, clamped at its ends.
//!
//! A command whose outcome it has not heard of after a while is requested
//! again with the same ID: the gateway and the firmware answer a repeat
//! from what they know, and never run it twice.
//!
//! On an owner's garden ([`Mission::set_garden`]) the plan is the zoned
//! planner's, zone by zone, and each waypoint says whether the blade turns
//! on the way to it: before the first move of a leg whose blade differs
//! from what the blade last did, the mission switches it on or off with a
//! command of its own. A raster map is all lawn: the blade turns on every
//! leg. A stop, or a command that did not end well, leaves the blade's
//! state unknown, and the next leg sets it again; so does a report that
//! says the blade stopped (a dead-man trip, a reset). The garden's drivable
//! ground is the map its moves are checked on, and it reaches its
//! waypoints closer ([`Precision::garden`]): its border laps run half a cut
//! from open edges no sensor sees.
//!
//! With a [`SafetyPolicy`] set ([`Mission::set_safety`]; the planner
//! service always sets one on a garden), every straight move it drives
//! passes the [`Guard`] first. While the pose is good it is driven as
//! planned; while it is too uncertain, a move that could bring the disk
//! over a no-go area, off-limits ground or an obstacle stops the mower: it
//! turns the blade off and re-localizes (a lidar scan, then a turn round
//! in [`RELOCALIZE_LOOKS`] steps to look at the edges, until the pose is
//! good again) before it goes on, in short moves if it is still unsure.

use std::sync::Arc;

use tankerino_coverage::astar::transit;
use tankerino_coverage::clearance::ClearanceGrid;
use tankerino_coverage::moves::{moves_to, Move, Pose};
use tankerino_coverage::zoned::plan_zoned_keeping;
use tankerino_coverage::CoveragePlanner;
use tankerino_garden::Garden;
use tankerino_ipc_types::{
    CommandKind, CommandOutcome, CommandRequest, CommandState, CommandStatus, OperatorAction,
    ReportTime,
};
use tankerino_map::safety::SafetyPolicy;
use tankerino_map::GridMap;
use tankerino_model::angle::wrap;

use crate::guard::{Guard, Verdict};

mod ahead;
mod errand;
pub use errand::{DockPlace, Errand, ErrandEvent, DOCK_APPROACH_M, DOCK_TRIES};

/// A waypoint nearer than this is reached, metres.
pub const REACHED_M: f64 = 0.05;
/// A waypoint nearer than this and behind the robot was passed, metres.
pub const PASSED_M: f64 = 0.15;
/// A straight step is driven without a turn first when it would end at
/// most this far to the side of the line being followed, metres: turning
/// for every small error makes the robot dither, and leaving a larger one
/// leaves unmowed strips between neighbouring lanes.
pub const LATERAL_TOLERANCE_M: f64 = 0.02;
/// ... and when the heading is within this of the carrot's bearing, degrees.
pub const TURN_DEADBAND_DEG: f64 = 20.0;
/// The carrot: the point on the line being followed this far ahead of the
/// robot's projection on it, metres, which the robot aims at so that it
/// comes back onto the line instead of converging on the line's far end.
pub const LOOKAHEAD_M: f64 = 1.0;
/// A leg starts on the line from the point last reached when the robot is
/// within this of it, metres (else from where the robot stands).
const LINE_START_M: f64 = 0.3;
/// How far from an uncleared pose the nearest clear cell is looked for, metres.
const SNAP_M: f64 = 0.5;
/// Manual drive: the length of one forward or backward step, metres.
pub const MANUAL_STEP_M: f64 = 0.20;
/// Manual drive: the angle of one turn step, degrees.
pub const MANUAL_TURN_DEG: f64 = 15.0;
/// Manual drive: the steps [`OperatorAction::IncreaseStep`] and
/// [`OperatorAction::DecreaseStep`] go through, smallest first. A mission
/// starts on [`MANUAL_START`], [`MANUAL_STEP_M`] and [`MANUAL_TURN_DEG`].
pub const MANUAL_STEPS: [ManualStep; 5] = [
    ManualStep {
        step_mm: 50,
        turn_mdeg: 5_000,
    },
    ManualStep {
        step_mm: 100,
        turn_mdeg: 10_000,
    },
    ManualStep {
        step_mm: 200,
        turn_mdeg: 15_000,
    },
    ManualStep {
        step_mm: 500,
        turn_mdeg: 30_000,
    },
    ManualStep {
        step_mm: 1_000,
        turn_mdeg: 45_000,
    },
];
/// The index in [`MANUAL_STEPS`] a mission starts on.
pub const MANUAL_START: usize = 2;
/// A command with no final outcome after this long is requested again, ms.
pub const RESEND_AFTER_MS: u64 = 4_000;
/// After a move was stopped by an obstacle ahead, the robot backs off this far, metres.
pub const BACK_OFF_M: f64 = 0.10;
/// A waypoint whose approach was stopped by obstacles this often is skipped.
pub const MAX_OBSTRUCTIONS: u32 = 2;
/// Moves within [`REACHED_M`] of a target after which it counts as reached.
const MAX_MOVES_CLOSE: u32 = 6;
/// Fresh poses to wait for after a command ends before the next move.
const SETTLE_POSES: u32 = 2;

/// One rung of the manual drive's ladder ([`MANUAL_STEPS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ManualStep {
    /// A forward or backward step, mm.
    pub step_mm: u32,
    /// A turn step, millidegrees.
    pub turn_mdeg: u32,
}

/// How close the mission keeps to its plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Precision {
    /// A waypoint nearer than this is reached, metres.
    pub reached_m: f64,
    /// A straight step may end this far to the side of the line, metres.
    pub lateral_m: f64,
    /// The carrot's distance ahead on the line, metres: the robot stays
    /// within this times the smallest turn's tangent of the line.
    pub lookahead_m: f64,
}

impl Precision {
    /// On a walled lawn: [`REACHED_M`] and [`LATERAL_TOLERANCE_M`].
    pub const LAWN: Self = Self {
        reached_m: REACHED_M,
        lateral_m: LATERAL_TOLERANCE_M,
        lookahead_m: LOOKAHEAD_M,
    };

    /// On an owner's garden, whose open edges no sensor sees and whose
    /// border laps keep the disk just inside them: 1 cm and 5 mm, and a
    /// carrot 30 cm ahead, so that a drift under the smallest turn (1
    /// degree) stays within 5 mm of the line.
    pub fn garden() -> Self {
        Self {
            reached_m: 0.01,
            lateral_m: 0.005,
            lookahead_m: 0.30,
        }
    }
}

/// A plan: its waypoints, and whether the blade turns on the way to each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    /// The mower's centre, in order.
    pub points: Vec<(f64, f64)>,
    /// `blade[i]`: the blade turns on the way to `points[i]`.
    pub blade: Vec<bool>,
    /// `zone[i]`: the garden's zone `points[i]` is cut in or on the way
    /// to, its index plus one; 0 for none (a raster map).
    pub zone: Vec<u8>,
}

impl Plan {
    /// A plan cut all along (a raster map is all lawn).
    pub fn cut_all_along(points: Vec<(f64, f64)>) -> Self {
        let blade = vec![true; points.len()];
        let zone = vec![0; points.len()];
        Self {
            points,
            blade,
            zone,
        }
    }
}

/// A plan, or why none could be made.
pub type PlanResult = Result<Plan, String>;

/// Hands out command IDs that are never reused (the shell persists them).
pub trait IdSource {
    /// The next unused ID.
    fn next_id(&mut self) -> u64;
}

/// What the executor is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Manual mode: drive commands from the operator only.
    Manual,
    /// Automatic: waiting for a map and a pose to plan from.
    Planning,
    /// Automatic: driving the plan.
    Driving,
    /// Every waypoint was visited.
    Completed,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Outstanding {
    request: CommandRequest,
    sent_at: u64,
    accepted: bool,
    /// A straight step of a lane: where it will end, for the step after
    /// to follow it without stopping ([`ahead`]).
    lane: Option<ahead::LaneStep>,
}

/// One thing the shell must do.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// Publish this command request (new, or repeated with its ID).
    Request {
        /// The request.
        request: CommandRequest,
        /// False when it repeats an earlier request.
        first: bool,
    },
    /// A command reached a final state (for the command log).
    Final {
        /// Its ID.
        id: u64,
        /// Its final state.
        state: CommandState,
    },
    /// A new plan was made (publish it, persist it).
    NewPlan,
    /// A waypoint was reached or skipped (persist the progress).
    Progress,
    /// Plan this, away from the loop, and hand the result to
    /// [`Mission::plan_done`].
    Plan(PlanJob),
    /// A waypoint was given up.
    Skipped {
        /// Its index in the plan.
        waypoint: usize,
        /// Why.
        reason: &'static str,
    },
    /// An errand to or from the dock came this far (for the mower's day).
    Errand(ErrandEvent),
}

/// A mower set down after a lift mows on once its position deviation is
/// under this, metres: the localizer found it again.
pub const FOUND_SIGMA_M: f64 = 0.12;
/// Each look of the search after a lift turns this far, millidegrees: the
/// camera and the range sensors see another side.
const LOOK_TURN_MDEG: u32 = 45_000;
/// Looks (a whole turn round) before the mower may be found: the camera
/// and the range sensors have seen every side.
const MIN_LOOKS: u32 = 8;
/// Looks (three turns round) before a search gives up and holds.
const MAX_LOOKS: u32 = 24;

/// Looks (45-degree turns after the lidar scan, a whole turn round) the
/// mower takes at most when the safety rule finds its pose too uncertain
/// near the edge; it goes on sooner once the pose is good again.
pub const RELOCALIZE_LOOKS: u32 = 8;

/// How much further inside a garden's lawn than half a cut the plan
/// keeps when the robot localizes on the lawn's edges by its camera,
/// metres: its pose near an edge is off by a few centimetres, and a disk
/// that reaches 2 cm over a bed counts. The open-edge benchmark
/// (`bench/localization/zoned.sh`) measures what it buys and costs.
pub const CAMERA_EDGE_MARGIN_M: f64 = 0.03;

/// An owner's garden and the zones to mow, in order (empty: all).
#[derive(Clone, Debug, PartialEq)]
struct GardenJob {
    garden: Arc<Garden>,
    zones: Vec<String>,
    /// How much further inside the lawn than half a cut the plan keeps,
    /// metres ([`plan_zoned_keeping`]).
    edge_margin: f64,
}

/// A coverage plan to compute.
#[derive(Clone)]
pub struct PlanJob {
    planner: Arc<dyn CoveragePlanner>,
    garden: Option<GardenJob>,
    map: GridMap,
    start: (f64, f64),
    cut_width: f64,
}

impl PlanJob {
    /// Computes the plan: the garden's zone by zone, or the planner's on
    /// the map.
    pub fn run(&self) -> PlanResult {
        match &self.garden {
            Some(g) => {
                let plan = plan_zoned_keeping(
                    &g.garden,
                    &g.zones,
                    self.cut_width,
                    Some(self.start),
                    g.edge_margin,
                )
                .map_err(|e| e.to_string())?;
                // The blade of a segment is its first point's.
                let blade = std::iter::once(false)
                    .chain(plan.path.iter().map(|p| p.blade))
                    .take(plan.path.len())
                    .collect();
                let zone = plan
                    .zone_of
                    .iter()
                    .map(|z| z.map_or(0, |i| u8::try_from(i + 1).unwrap_or(u8::MAX)))
                    .collect();
                Ok(Plan {
                    points: plan.points(),
                    blade,
                    zone,
                })
            }
            None => self
                .planner
                .plan(&self.map, self.start, self.cut_width)
                .map(Plan::cut_all_along)
                .map_err(|e| e.to_string()),
        }
    }
}

impl std::fmt::Debug for PlanJob {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanJob")
            .field("planner", &self.planner.name())
            .field("start", &self.start)
            .finish_non_exhaustive()
    }
}

impl PartialEq for PlanJob {
    fn eq(&self, other: &Self) -> bool {
        self.planner.name() == other.planner.name()
            && self.garden == other.garden
            && self.start == other.start
            && self.map == other.map
    }
}

/// The mission executor.
pub struct Mission {
    planner: Arc<dyn CoveragePlanner>,
    garden: Option<GardenJob>,
    precision: Precision,
    planning: bool,
    cut_width: f64,
    phase: Phase,
    plan: Vec<(f64, f64)>,
    /// `blade[i]`: the blade turns on the way to `plan[i]`.
    blade: Vec<bool>,
    /// `zone[i]`: the zone of `plan[i]`, its index plus one, 0 for none.
    zone: Vec<u8>,
    /// What the blade does, as far as the mission knows.
    blade_on: Option<bool>,
    /// The pose count from which reports say what the blade does after
    /// the last blade command.
    blade_settle: u32,
    /// The blade's flag is believed from reports after this one: the last
    /// before the status of the last blade command.
    blade_after: Option<ReportTime>,
    next: usize,
    leg: Vec<(f64, f64)>,
    /// Where the line to `leg[0]` starts: the point last reached.
    line_from: Option<(f64, f64)>,
    pose: Option<Pose>,
    pose_count: u32,
    settle_until: u32,
    /// The report of the last pose, when the shell says.
    report_time: Option<ReportTime>,
    /// The next move waits for a pose of a report after this one: the
    /// last before the status that ended the command (the poses come
    /// through the localizer, the status straight from the gateway, and a
    /// pose of a report sent while the robot still moved would put it
    /// short of where it stopped).
    settle_after: Option<ReportTime>,
    outstanding: Option<Outstanding>,
    /// The lane's next step, requested to follow the outstanding one on
    /// the board without stopping ([`ahead`]).
    ahead: Option<ahead::Ahead>,
    /// Whether a lane's next step is sent while the current one runs.
    queued: bool,
    requested: u32,
    last_request: Option<CommandRequest>,
    map: Option<GridMap>,
    grid: Option<ClearanceGrid>,
    map_changed: bool,
    plan_error: Option<String>,
    obstructions: u32,
    /// Moves made within [`REACHED_M`] of the current target.
    moves_to_target: u32,
    /// The last move was stopped by an obstacle ahead; what that means is
    /// decided once the robot has settled.
    obstructed: bool,
    back_off: bool,
    /// The last report said the mower is off the ground (lifted, tilted).
    lifted: bool,
    /// Set down after a lift: looking for where it is, blade off, before
    /// it mows on; the turns it took to look.
    searching: Option<u32>,
    /// Where the mower stood when it was lifted (its last pose before).
    lifted_at: Option<(f64, f64)>,
    /// Found again after a lift: the way back to where it was lifted,
    /// driven with the blade off over the garden's ways; mowing goes on
    /// from there, so nothing of the lane is left uncut.
    back_to: Option<(f64, f64)>,
    /// Too unsure near the edge: re-localizing with the blade off before
    /// the plan goes on; the looks taken (the first is a lidar scan).
    relocalizing: Option<u32>,
    /// The safety rule, when one is set.
    safety: Option<SafetyPolicy>,
    guard: Option<Guard>,
    /// The pose estimate's covariance of (x, y, theta), row-major.
    covariance: [f64; 9],
    guarded: GuardCounts,
    /// The manual drive's step: an index into [`MANUAL_STEPS`].
    manual_step: usize,
    /// The dock, when the mission has one.
    dock: Option<DockPlace>,
    /// On a garden, the ways the errands drive (as the plan's transits).
    ways: Option<Arc<tankerino_coverage::zoned::GardenWays>>,
    /// The errand to or from the dock under way.
    errand: Option<Errand>,
    /// The errand's transit still to drive.
    errand_leg: Vec<(f64, f64)>,
    /// The errand's one move of this stage was requested.
    errand_sent: bool,
    /// A move ended where the dock's contacts closed.
    docked_outcome: bool,
    /// Runs into the dock that missed on this way home.
    dock_tries: u32,
    /// How far the run in under way went on beyond its planned end.
    creep_m: f64,
    /// Moves of this errand's transits an obstacle stopped.
    errand_obstructions: u32,
    /// Drives back to the approach point after a sweep on this way home.
    realigns: u32,
    /// Where mowing stopped, to go back to.
    resume_at: Option<(f64, f64)>,
    /// Keep the pose where the way home begins as the point to go back to.
    mark_resume: bool,
    /// Held by a fault: nothing is driven, an outstanding request is
    /// still asked for.
    held: bool,
}

/// What the safety rule did to the mission's moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GuardCounts {
    /// Moves driven shorter than planned (creeping on, unsure near the
    /// edge).
    pub shortened: u32,
    /// Times the mower stopped, turned the blade off and re-localized
    /// because its pose was too uncertain near the edge.
    pub relocalizations: u32,
}

impl Mission {
    /// An executor in manual mode.
    pub fn new(planner: Box<dyn CoveragePlanner>, cut_width: f64) -> Self {
        Self {
            planner: Arc::from(planner),
            garden: None,
            precision: Precision::LAWN,
            planning: false,
            cut_width,
            phase: Phase::Manual,
            plan: Vec::new(),
            blade: Vec::new(),
            zone: Vec::new(),
            blade_on: None,
            blade_settle: 0,
            blade_after: None,
            next: 0,
            leg: Vec::new(),
            line_from: None,
            pose: None,
            pose_count: 0,
            settle_until: 0,
            report_time: None,
            settle_after: None,
            outstanding: None,
            ahead: None,
            queued: true,
            requested: 0,
            last_request: None,
            map: None,
            grid: None,
            map_changed: false,
            plan_error: None,
            obstructions: 0,
            moves_to_target: 0,
            obstructed: false,
            back_off: false,
            lifted: false,
            searching: None,
            lifted_at: None,
            back_to: None,
            relocalizing: None,
            safety: None,
            guard: None,
            covariance: [0.0; 9],
            guarded: GuardCounts::default(),
            manual_step: MANUAL_START,
            dock: None,
            ways: None,
            errand: None,
            errand_leg: Vec::new(),
            errand_sent: false,
            docked_outcome: false,
            dock_tries: 0,
            creep_m: 0.0,
            errand_obstructions: 0,
            realigns: 0,
            resume_at: None,
            mark_resume: false,
            held: false,
        }
    }

    /// Sends a lane's next straight step while the current one runs, to
    /// follow it on the board without stopping (`true`, the default), or
    /// one move at a time, each when the last ended (`false`: the
    /// thesis' executor).
    pub fn set_queued(&mut self, queued: bool) {
        self.queued = queued;
    }

    /// Checks every straight move with `policy` before it is driven
    /// (see [`Guard`]), or with nothing (`None`, the default).
    pub fn set_safety(&mut self, policy: Option<SafetyPolicy>) {
        self.safety = policy;
        self.guard = match (policy, &self.map) {
            (Some(p), Some(m)) => Some(Guard::new(m, p)),
            _ => None,
        };
    }

    /// Plans `garden` zone by zone, the `zones` named in that order (all
    /// when empty), and drives it with [`Precision::garden`]. The map its
    /// moves are checked on is then the garden's drivable ground, given
    /// once with [`Mission::set_map`].
    pub fn set_garden(&mut self, garden: Arc<Garden>, zones: Vec<String>) {
        self.garden = Some(GardenJob {
            garden,
            zones,
            edge_margin: 0.0,
        });
        self.precision = Precision::garden();
    }

    /// Keeps the garden's plan `margin` metres further inside the lawn
    /// than half a cut (see [`plan_zoned_keeping`]), from the next plan
    /// on; nothing without a garden.
    pub fn set_edge_margin(&mut self, margin: f64) {
        if let Some(g) = self.garden.as_mut() {
            g.edge_margin = margin;
        }
    }

    /// What the safety rule did so far.
    pub fn guarded(&self) -> GuardCounts {
        self.guarded
    }

    /// The manual drive's current step (a rung of [`MANUAL_STEPS`]).
    pub fn manual_step(&self) -> ManualStep {
        MANUAL_STEPS[self.manual_step]
    }

    /// Continues a mission from a saved plan and progress.
    pub fn resume(&mut self, plan: Plan, next: usize) {
        self.next = next.min(plan.points.len());
        self.plan = plan.points;
        self.blade = plan.blade;
        self.zone = plan.zone;
        self.phase = if self.next >= self.plan.len() {
            Phase::Completed
        } else {
            Phase::Driving
        };
    }

    /// The result of a [`PlanJob`].
    pub fn plan_done(&mut self, result: PlanResult) -> Vec<Output> {
        self.planning = false;
        let mut out = Vec::new();
        if self.phase != Phase::Planning {
            return out; // the operator switched the autopilot off meanwhile
        }
        match result {
            Ok(plan) => {
                self.plan = plan.points;
                self.blade = plan.blade;
                self.zone = plan.zone;
                self.next = 0;
                self.leg.clear();
                self.plan_error = None;
                self.phase = if self.plan.is_empty() {
                    Phase::Completed
                } else {
                    Phase::Driving
                };
                out.push(Output::NewPlan);
            }
            Err(e) => self.plan_error = Some(e),
        }
        out
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The plan's waypoints and the index of the next one.
    pub fn plan(&self) -> (&[(f64, f64)], usize) {
        (&self.plan, self.next)
    }

    /// Whether the blade turns on the way to each waypoint.
    pub fn blade_plan(&self) -> &[bool] {
        &self.blade
    }

    /// The zone of each waypoint, its index in the garden plus one (0 for
    /// none).
    pub fn zone_plan(&self) -> &[u8] {
        &self.zone
    }

    /// The zone being mowed or driven to (its index in the garden plus
    /// one), its waypoints reached and its waypoints; `None` on a raster
    /// map or once the plan is done.
    pub fn zone_progress(&self) -> Option<(u8, usize, usize)> {
        let zone = *self.zone.get(self.next).filter(|&&z| z != 0)?;
        let of_zone = |z: &&u8| **z == zone;
        let total = self.zone.iter().filter(of_zone).count();
        let done = self.zone[..self.next].iter().filter(of_zone).count();
        Some((zone, done, total))
    }

    /// What the blade does, as far as the mission knows.
    pub fn blade_on(&self) -> Option<bool> {
        self.blade_on
    }

    /// The planner's name.
    pub fn planner_name(&self) -> &'static str {
        self.planner.name()
    }

    /// Commands requested so far.
    pub fn requested(&self) -> u32 {
        self.requested
    }

    /// The last command requested.
    pub fn last_request(&self) -> Option<CommandRequest> {
        self.last_request
    }

    /// Why the last planning attempt failed, if it did.
    pub fn plan_error(&self) -> Option<&str> {
        self.plan_error.as_deref()
    }

    /// Holds the mission (a fault: nothing is driven until released) or
    /// releases it.
    pub fn hold(&mut self, held: bool) {
        self.held = held;
    }

    /// The last pose estimate, `(x, y, theta)`.
    pub fn pose(&self) -> Option<(f64, f64, f64)> {
        self.pose.map(|p| (p.x, p.y, p.theta))
    }

    /// The latest map.
    pub fn set_map(&mut self, map: GridMap) {
        self.map = Some(map);
        self.map_changed = true;
    }

    /// The covariance of (x, y, theta), row-major, of the last pose
    /// estimate given to [`Mission::set_pose`].
    pub fn set_covariance(&mut self, covariance: [f64; 9]) {
        self.covariance = covariance;
    }

    /// The report the next pose given to [`Mission::set_pose`] is of.
    pub fn set_report_time(&mut self, at: ReportTime) {
        self.report_time = Some(at);
    }

    /// Whether the poses since the last command ended are fresh enough to
    /// move on from: [`SETTLE_POSES`] of them, and the latest of a report
    /// sent after the command's end.
    fn settled(&self) -> bool {
        self.counted_to(self.settle_until) && self.fresh_since(self.settle_after)
    }

    /// Whether the pose count reached `until` (counts wrap).
    fn counted_to(&self, until: u32) -> bool {
        self.pose_count.wrapping_sub(until) <= u32::MAX / 2
    }

    /// Whether the last pose is of a report after `end` (or either is
    /// not known).
    fn fresh_since(&self, end: Option<ReportTime>) -> bool {
        match (end, self.report_time) {
            (Some(end), Some(at)) => at.after(end),
            _ => true,
        }
    }

    /// A new pose estimate.
    pub fn set_pose(&mut self, x: f64, y: f64, theta: f64) {
        self.pose = Some(Pose::new(x, y, theta));
        self.pose_count = self.pose_count.wrapping_add(1);
    }

    /// What the board said of the blade in the report of the last pose.
    /// Believed once the poses after the last blade command are of reports
    /// that came after it: a dead-man trip or a reset turns the blade off
    /// without a word to the mission, and the next leg turns it on again.
    pub fn blade_reported(&mut self, on: bool) {
        let blade_pending = self
            .outstanding
            .is_some_and(|o| o.request.kind == CommandKind::Blade as u8);
        let settled = self.counted_to(self.blade_settle) && self.fresh_since(self.blade_after);
        if !blade_pending && settled {
            self.blade_on = Some(on);
        }
    }

    /// Whether the last report said the mower is off the ground (the
    /// lift sensor, or tilted past the firmware's limit). Set down again,
    /// it may stand anywhere: before it mows on, it looks for where it is
    /// ([`Mission::searching`]).
    pub fn lifted_reported(&mut self, lifted: bool) {
        if lifted && !self.lifted {
            self.searching = Some(0);
            self.relocalizing = None;
            self.lifted_at = self.pose.map(|p| (p.x, p.y)).or(self.lifted_at);
            self.back_to = None;
            self.leg.clear();
            self.line_from = None;
        }
        self.lifted = lifted;
    }

    /// Whether the mower, set down after a lift, is still looking for
    /// where it is (blade off, turning on the spot until the pose's
    /// position deviation is under [`FOUND_SIGMA_M`]).
    pub fn searching(&self) -> bool {
        self.searching.is_some()
    }

    /// One step of the search after a lift: `true` while it goes on (a
    /// command was asked for, or the mission holds), `false` once the
    /// pose is sure again and the plan may go on from here.
    fn search(&mut self, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) -> bool {
        let Some(looks) = self.searching else {
            return false;
        };
        if self.lifted {
            // Off the ground: the firmware takes nothing; wait to stand.
            return true;
        }
        let sigma = tankerino_map::safety::Uncertainty::from_covariance(&self.covariance).sigma_m;
        // A whole turn round first: what one side shows may fit elsewhere
        // too.
        if sigma < FOUND_SIGMA_M && looks >= MIN_LOOKS {
            tracing::info!(looks, sigma_m = sigma, "found again after the lift");
            self.searching = None;
            self.back_to = self.lifted_at.take();
            self.errand_leg.clear();
            self.leg.clear();
            self.line_from = None;
            return false;
        }
        if self.blade_off_first(now, ids, out) {
            return true;
        }
        if looks >= MAX_LOOKS {
            // Not found: never mow blind. The owner sets it right.
            tracing::warn!(sigma_m = sigma, "not found after the lift: held");
            self.held = true;
            return true;
        }
        self.searching = Some(looks + 1);
        self.request(CommandKind::TurnLeft, LOOK_TURN_MDEG, now, ids, out);
        true
    }

    /// One move of the way back to where the mower was lifted, blade off:
    /// `true` while it goes on, `false` once it is there (or no way
    /// there is known: the plan's own leg takes it on).
    fn return_after_lift(
        &mut self,
        pose: Pose,
        now: u64,
        ids: &mut dyn IdSource,
        out: &mut Vec<Output>,
    ) -> bool {
        let Some(goal) = self.back_to else {
            return false;
        };
        if self.blade_off_first(now, ids, out) {
            return true;
        }
        if self.errand_leg.is_empty() {
            match self.errand_way(pose, goal) {
                Some(leg) => self.errand_leg = leg,
                None => {
                    self.back_to = None;
                    return false;
                }
            }
        }
        if self.follow_errand_leg(pose, now, ids, out) {
            self.back_to = None;
            self.errand_leg.clear();
            self.leg.clear();
            self.line_from = None;
            return false;
        }
        true
    }

    /// Asks for the blade off unless it is known to be off: `true` when it
    /// asked (the caller's step waits for it).
    fn blade_off_first(&mut self, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) -> bool {
        if self.blade_on == Some(false) {
            return false;
        }
        self.request(CommandKind::Blade, 0, now, ids, out);
        true
    }

    /// Whether the mower stopped to re-localize because its pose was too
    /// uncertain near the edge (blade off, scanning and looking round).
    pub fn relocalizing(&self) -> bool {
        self.relocalizing.is_some()
    }

    /// One step of re-localizing after the safety rule found the pose too
    /// uncertain near the edge: the blade off, a lidar scan, then turns
    /// round to look, until the pose is good again or a whole turn is
    /// done. `true` while it goes on (a command was asked for), `false`
    /// once the plan may go on (its leg turns the blade on again).
    fn relocalize(&mut self, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) -> bool {
        let Some(looks) = self.relocalizing else {
            return false;
        };
        let good = self.guard.as_mut().is_none_or(|g| {
            g.assess(&self.covariance) == tankerino_map::safety::Localization::Good
        });
        if (good && looks > 0) || looks > RELOCALIZE_LOOKS {
            tracing::info!(looks, good, "re-localized: mowing on");
            self.relocalizing = None;
            return false;
        }
        if self.blade_off_first(now, ids, out) {
            return true;
        }
        self.relocalizing = Some(looks + 1);
        if looks == 0 {
            self.request(CommandKind::Scan, 0, now, ids, out);
        } else {
            self.request(CommandKind::TurnLeft, LOOK_TURN_MDEG, now, ids, out);
        }
        true
    }

    /// An operator command.
    pub fn operator(
        &mut self,
        action: OperatorAction,
        now: u64,
        ids: &mut dyn IdSource,
    ) -> Vec<Output> {
        let mut out = Vec::new();
        match action {
            OperatorAction::AutopilotOn if self.phase == Phase::Manual => {
                self.phase = if self.plan.is_empty() {
                    Phase::Planning
                } else if self.next >= self.plan.len() {
                    Phase::Completed
                } else {
                    Phase::Driving
                };
            }
            OperatorAction::AutopilotOff if self.phase != Phase::Manual => {
                self.phase = Phase::Manual;
                self.leg.clear();
                self.obstructed = false;
                self.relocalizing = None;
                self.request(CommandKind::Stop, 0, now, ids, &mut out);
            }
            OperatorAction::AutopilotOn | OperatorAction::AutopilotOff => {}
            // The mower's day sends it home (`Mission::go_home`) and keeps
            // the schedule.
            OperatorAction::Dock | OperatorAction::ScheduleChanged => {}
            OperatorAction::Stop => self.request(CommandKind::Stop, 0, now, ids, &mut out),
            // The step changes in either mode; it is only driven in manual.
            OperatorAction::IncreaseStep => {
                self.manual_step = (self.manual_step + 1).min(MANUAL_STEPS.len() - 1);
            }
            OperatorAction::DecreaseStep => {
                self.manual_step = self.manual_step.saturating_sub(1);
            }
            manual if self.phase == Phase::Manual && self.outstanding.is_none() => {
                let step = self.manual_step();
                let (kind, value) = match manual {
                    OperatorAction::Forward => (CommandKind::Forward, step.step_mm),
                    OperatorAction::Backward => (CommandKind::Backward, step.step_mm),
                    OperatorAction::Left => (CommandKind::TurnLeft, step.turn_mdeg),
                    OperatorAction::Right => (CommandKind::TurnRight, step.turn_mdeg),
                    // In automatic mode the mission decides the blade.
                    OperatorAction::BladeOn => (CommandKind::Blade, 1),
                    OperatorAction::BladeOff => (CommandKind::Blade, 0),
                    _ => (CommandKind::Scan, 0),
                };
                self.request(kind, value, now, ids, &mut out);
            }
            _ => {}
        }
        out
    }

    fn request(
        &mut self,
        kind: CommandKind,
        value: u32,
        now: u64,
        ids: &mut dyn IdSource,
        out: &mut Vec<Output>,
    ) {
        let (kind, value) = self.guard_move(kind, value);
        let request = self.publish(kind, value, ids, out);
        if kind == CommandKind::Stop {
            // A stop stops the blade too; the next leg sets it again.
            self.blade_on = None;
        } else {
            self.outstanding = Some(Outstanding {
                request,
                sent_at: now,
                accepted: false,
                lane: None,
            });
        }
    }

    /// A new request of `kind` with `value`, under an ID of its own:
    /// counted, kept as the last, and published.
    fn publish(
        &mut self,
        kind: CommandKind,
        value: u32,
        ids: &mut dyn IdSource,
        out: &mut Vec<Output>,
    ) -> CommandRequest {
        let request = CommandRequest {
            id: ids.next_id(),
            kind: kind as u8,
            value,
        };
        self.requested += 1;
        self.last_request = Some(request);
        out.push(Output::Request {
            request,
            first: true,
        });
        request
    }

    /// The move to drive instead of `kind` with `value` under the safety
    /// rule (the same one when there is none or it is not a straight
    /// move while driving the plan): the move, a shorter one, or the first
    /// command of re-localizing.
    fn guard_move(&mut self, kind: CommandKind, value: u32) -> (CommandKind, u32) {
        let (Some(g), Some(p), Phase::Driving) = (self.guard.as_mut(), self.pose, self.phase)
        else {
            return (kind, value);
        };
        match g.check(kind, value, (p.x, p.y, p.theta), &self.covariance) {
            Verdict::Drive(v) => {
                if v < value {
                    self.guarded.shortened += 1;
                }
                (kind, v)
            }
            Verdict::Relocalize => {
                self.guarded.relocalizations += 1;
                tracing::info!(
                    sigma_m = tankerino_map::safety::Uncertainty::from_covariance(&self.covariance)
                        .sigma_m,
                    "too unsure this close to the edge: re-localizing, blade off"
                );
                self.relocalizing = Some(0);
                if self.blade_on == Some(false) {
                    self.relocalizing = Some(1);
                    (CommandKind::Scan, 0)
                } else {
                    (CommandKind::Blade, 0)
                }
            }
        }
    }

    /// A command's status from the gateway.
    pub fn status(&mut self, s: &CommandStatus) -> Vec<Output> {
        let mut out = Vec::new();
        let Some(state) = CommandState::from_u8(s.state) else {
            return out;
        };
        if state.is_final() {
            out.push(Output::Final { id: s.id, state });
        }
        if self.ahead_status(s.id, state) {
            return out;
        }
        if let Some(o) = self.outstanding.as_mut().filter(|o| o.request.id == s.id) {
            if state.is_final() {
                let blade = o.request.kind == CommandKind::Blade as u8;
                let outcome = CommandOutcome::from_u8(s.reason);
                let stopped_all = matches!(
                    outcome,
                    Some(CommandOutcome::DeadMan | CommandOutcome::Stopped)
                );
                if state != CommandState::Done || stopped_all {
                    // Refused, lost, of a board that reset, or ended by
                    // the dead-man switch or a stop, which stop the blade
                    // with the wheels: what the blade does is not known.
                    self.blade_on = None;
                } else if blade {
                    self.blade_on = Some(o.request.value == 1);
                    // The next poses may be of reports sent before it ran.
                    self.blade_settle = self.pose_count.wrapping_add(SETTLE_POSES + 1);
                    self.blade_after = ReportTime::of_status(s);
                }
                if state == CommandState::Done
                    && outcome == Some(CommandOutcome::Obstructed)
                    && (self.phase == Phase::Driving || self.errand.is_some())
                {
                    self.obstructed = true;
                }
                if state == CommandState::Done && outcome == Some(CommandOutcome::Docked) {
                    self.docked_outcome = true;
                }
                self.outstanding = None;
                let completed =
                    state == CommandState::Done && outcome == Some(CommandOutcome::Completed);
                if self.promote_ahead(completed) {
                    // The lane's next step runs on: no stop to wait out.
                    return out;
                }
                if !blade {
                    // The blade moves nothing: no fresh pose is needed.
                    self.settle_until = self.pose_count.wrapping_add(SETTLE_POSES);
                    self.settle_after = ReportTime::of_status(s);
                }
            } else {
                o.accepted = true;
            }
        }
        out
    }

    /// How long the outstanding request is waited for before it is
    /// published again.
    fn patience(o: &Outstanding) -> u64 {
        if o.accepted {
            RESEND_AFTER_MS * 5
        } else {
            RESEND_AFTER_MS
        }
    }

    /// The next time [`Mission::poll`] has something to do by itself (an
    /// unanswered request to repeat), or `None` when only an input can
    /// move the mission on. The shell sleeps until then or until an input
    /// comes, and calls `poll` after either.
    pub fn poll_timeout(&self) -> Option<u64> {
        let ahead = self.ahead.as_ref().filter(|a| !a.ended);
        self.outstanding
            .iter()
            .chain(ahead.map(|a| &a.outstanding))
            .map(|o| o.sent_at + Self::patience(o))
            .min()
    }

    /// Lets time pass: plan, drive, repeat unanswered requests.
    pub fn poll(&mut self, now: u64, ids: &mut dyn IdSource) -> Vec<Output> {
        let mut out = Vec::new();
        if self.outstanding.is_some() {
            let ahead = self
                .ahead
                .as_mut()
                .filter(|a| !a.ended)
                .map(|a| &mut a.outstanding);
            for o in self.outstanding.iter_mut().chain(ahead) {
                let patience = Self::patience(o);
                if now.saturating_sub(o.sent_at) >= patience {
                    o.sent_at = now;
                    out.push(Output::Request {
                        request: o.request,
                        first: false,
                    });
                }
            }
            self.look_ahead(now, ids, &mut out);
            return out;
        }
        if self.held {
            return out;
        }
        if self.map_changed {
            self.map_changed = false;
            if let Some(m) = &self.map {
                self.grid = Some(ClearanceGrid::new(m, self.cut_width));
                match (&mut self.guard, self.safety) {
                    (Some(g), _) => g.set_map(m),
                    (None, Some(p)) => self.guard = Some(Guard::new(m, p)),
                    (None, None) => {}
                }
            }
        }
        let errands = matches!(self.phase, Phase::Driving | Phase::Completed);
        if let Some(errand) = self.errand.filter(|_| errands) {
            if !self.settled() {
                return out; // still waiting for fresh poses
            }
            let (Some(pose), Some(_)) = (self.pose, self.grid.as_ref()) else {
                return out;
            };
            self.drive_errand(errand, pose, now, ids, &mut out);
            return out;
        }
        match self.phase {
            Phase::Manual | Phase::Completed => {}
            Phase::Planning => {
                let (Some(map), Some(pose)) = (&self.map, self.pose) else {
                    return out;
                };
                if !self.planning {
                    // Planning a large lawn takes a while: the shell runs
                    // the job away from its loop and hands back the result.
                    self.planning = true;
                    out.push(Output::Plan(PlanJob {
                        planner: Arc::clone(&self.planner),
                        garden: self.garden.clone(),
                        map: map.clone(),
                        start: (pose.x, pose.y),
                        cut_width: self.cut_width,
                    }));
                }
            }
            Phase::Driving => {
                if !self.settled() {
                    return out; // still waiting for fresh poses
                }
                // No driving blind: after a restart, wait for the map.
                let (Some(pose), Some(_)) = (self.pose, self.grid.as_ref()) else {
                    return out;
                };
                if std::mem::take(&mut self.obstructed) {
                    self.after_obstruction(pose, &mut out);
                }
                if self.search(now, ids, &mut out)
                    || self.return_after_lift(pose, now, ids, &mut out)
                    || self.relocalize(now, ids, &mut out)
                {
                    return out;
                }
                if std::mem::take(&mut self.back_off) {
                    self.request(
                        CommandKind::Backward,
                        (BACK_OFF_M * 1000.0) as u32,
                        now,
                        ids,
                        &mut out,
                    );
                    return out;
                }
                self.drive(pose, now, ids, &mut out);
            }
        }
        out
    }

    fn drive(&mut self, pose: Pose, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) {
        loop {
            // The next target: the current leg's next point, else the next waypoint.
            if self.leg.is_empty() {
                let Some(&wp) = self.plan.get(self.next) else {
                    self.phase = Phase::Completed;
                    self.request(CommandKind::Stop, 0, now, ids, out);
                    self.outstanding = None;
                    return;
                };
                let clear_here = self.grid.as_ref().is_none_or(|g| {
                    let (cx, cy) = g.cell_of(wp);
                    g.is_clear(cx, cy)
                });
                if !clear_here {
                    out.push(Output::Skipped {
                        waypoint: self.next,
                        reason: "no clearance on the map",
                    });
                    self.next += 1;
                    out.push(Output::Progress);
                    continue;
                }
                match self.leg_to(pose, wp) {
                    Some(leg) => {
                        self.leg = leg;
                        let here = (pose.x, pose.y);
                        self.line_from = self
                            .line_from
                            .filter(|f| (f.0 - here.0).hypot(f.1 - here.1) < LINE_START_M);
                    }
                    None => {
                        // No way there from here now: skip it.
                        out.push(Output::Skipped {
                            waypoint: self.next,
                            reason: "no way there",
                        });
                        self.next += 1;
                        out.push(Output::Progress);
                        continue;
                    }
                }
            }
            let target = self.leg[0];
            let distance = (target.0 - pose.x).hypot(target.1 - pose.y);
            // A target the robot keeps circling close by is reached as a
            // walled lawn's would be.
            let worn = self.moves_to_target >= MAX_MOVES_CLOSE && distance < REACHED_M;
            if distance < self.precision.reached_m || passed(pose, target) || worn {
                self.line_from = Some(target);
                self.moves_to_target = 0;
                self.leg.remove(0);
                if self.leg.is_empty() {
                    self.next += 1;
                    self.obstructions = 0;
                    out.push(Output::Progress);
                }
                continue;
            }
            let from = self.line_from.unwrap_or((pose.x, pose.y));
            let first = line_step(pose, from, target, self.precision);
            // The blade as the leg wants it, before the leg's first move.
            let want = self.blade.get(self.next).copied().unwrap_or(true);
            if first.is_some() && self.blade_on != Some(want) {
                self.request(CommandKind::Blade, u32::from(want), now, ids, out);
                return;
            }
            if distance < REACHED_M && first.is_some() {
                self.moves_to_target += 1;
            }
            match first {
                Some(m) => {
                    self.request_move(m, now, ids, out);
                    // A straight step the step after may follow.
                    if let Some(o) = self
                        .outstanding
                        .as_mut()
                        .filter(|o| o.request.kind == CommandKind::Forward as u8)
                    {
                        let length = f64::from(o.request.value) / 1000.0;
                        o.lane = Some(ahead::LaneStep::new(from, target, pose, length));
                    }
                }
                None => {
                    self.leg.remove(0);
                    self.moves_to_target = 0;
                    if self.leg.is_empty() {
                        self.next += 1;
                        out.push(Output::Progress);
                    }
                    continue;
                }
            }
            return;
        }
    }
}

/// Whether the robot at `pose` has passed `target`: close by, and behind it.
fn passed(pose: Pose, target: (f64, f64)) -> bool {
    let distance = (target.0 - pose.x).hypot(target.1 - pose.y);
    let bearing = wrap((target.1 - pose.y).atan2(target.0 - pose.x) - pose.theta);
    distance < PASSED_M && bearing.abs() > std::f64::consts::FRAC_PI_2
}

impl Mission {
    /// Requests `m` as the robot's command: a turn left or right by its
    /// angle, or a forward move by its length.
    fn request_move(&mut self, m: Move, now: u64, ids: &mut dyn IdSource, out: &mut Vec<Output>) {
        match m {
            Move::Turn { angle_rad } => {
                let mdeg = (angle_rad.abs().to_degrees() * 1000.0).round() as u32;
                let kind = if angle_rad > 0.0 {
                    CommandKind::TurnLeft
                } else {
                    CommandKind::TurnRight
                };
                self.request(kind, mdeg, now, ids, out);
            }
            Move::Forward { distance_m } => {
                let mm = (distance_m * 1000.0).round() as u32;
                self.request(CommandKind::Forward, mm, now, ids, out);
            }
        }
    }
}

/// The next move towards `target` on the line from `from`: straight on
/// when a step would end within [`LATERAL_TOLERANCE_M`] of the line and the
/// heading is near the carrot's bearing ([`LOOKAHEAD_M`]), else a turn
/// towards the carrot. `None` when the target is reached.
fn line_step(
    pose: Pose,
    from: (f64, f64),
    target: (f64, f64),
    precision: Precision,
) -> Option<Move> {
    let (lx, ly) = (target.0 - from.0, target.1 - from.1);
    let line = lx.hypot(ly);
    let aim = if line < 1e-3 {
        target
    } else {
        let (ux, uy) = (lx / line, ly / line);
        let s = (pose.x - from.0) * ux + (pose.y - from.1) * uy + precision.lookahead_m;
        if s >= line {
            target
        } else {
            (from.0 + ux * s.max(0.0), from.1 + uy * s.max(0.0))
        }
    };
    let distance = (target.0 - pose.x).hypot(target.1 - pose.y);
    let step = distance.min(tankerino_coverage::moves::MAX_STEP_M);
    let (ex, ey) = (
        pose.x + step * pose.theta.cos(),
        pose.y + step * pose.theta.sin(),
    );
    let off_line = if line < 1e-3 {
        (target.0 - ex).hypot(target.1 - ey).min(distance)
    } else {
        ((ex - from.0) * ly - (ey - from.1) * lx).abs() / line
    };
    let to_aim = wrap((aim.1 - pose.y).atan2(aim.0 - pose.x) - pose.theta);
    let (moves, _) = moves_to(pose, aim);
    let straight_on = off_line <= precision.lateral_m
        && to_aim.abs().to_degrees() < TURN_DEADBAND_DEG
        // Within the tolerance of the target itself: no turn is worth it.
        || distance < precision.lateral_m;
    match moves.first() {
        Some(&turn @ Move::Turn { .. }) if !straight_on => Some(turn),
        _ if distance >= tankerino_coverage::moves::MIN_DISTANCE_M => {
            Some(Move::Forward { distance_m: step })
        }
        _ => None,
    }
}

impl Mission {
    /// A move was stopped by an obstacle ahead and the robot stands at
    /// `pose`. Stopped within [`REACHED_M`] of its target it got there (a
    /// lane's end by a wall lies within the firmware's stopping distance),
    /// and driving goes on. Else something stands in the way: back off, try
    /// the waypoint again from the updated map, and give it up if it keeps
    /// happening.
    fn after_obstruction(&mut self, pose: Pose, out: &mut Vec<Output>) {
        let at_target = self
            .leg
            .first()
            .is_some_and(|t| (t.0 - pose.x).hypot(t.1 - pose.y) < REACHED_M);
        if at_target {
            // Reached, however close the mission otherwise comes: the
            // firmware stops it there again.
            let target = self.leg.remove(0);
            self.line_from = Some(target);
            self.moves_to_target = 0;
            if self.leg.is_empty() {
                self.next += 1;
                self.obstructions = 0;
                out.push(Output::Progress);
            }
            return;
        }
        self.back_off = true;
        self.leg.clear();
        self.obstructions += 1;
        if self.obstructions >= MAX_OBSTRUCTIONS {
            self.obstructions = 0;
            out.push(Output::Skipped {
                waypoint: self.next,
                reason: "obstructed",
            });
            self.next += 1;
            out.push(Output::Progress);
        }
    }

    /// The points that take the robot from `pose` to waypoint `wp`: the
    /// waypoint itself when the way is clear; else an A* transit, starting
    /// from the nearest clear cell when the robot stands too close to an
    /// obstacle. `None` when no way is known.
    fn leg_to(&self, pose: Pose, wp: (f64, f64)) -> Option<Vec<(f64, f64)>> {
        let Some(g) = self.grid.as_ref() else {
            return Some(vec![wp]);
        };
        let here = (pose.x, pose.y);
        if g.segment_is_clear(here, wp) {
            return Some(vec![wp]);
        }
        let (cx, cy) = g.cell_of(here);
        let mut leg = Vec::new();
        let from = if g.is_clear(cx, cy) {
            here
        } else {
            let c = g.center(g.nearest_clear(here, SNAP_M)?);
            leg.push(c);
            c
        };
        let path = transit(g, from, wp)?;
        leg.extend(path.into_iter().skip(1));
        (!leg.is_empty()).then_some(leg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_coverage::planner_by_name;
    use tankerino_map::Cell;

    pub(super) struct Counter(pub(super) u64);
    impl IdSource for Counter {
        fn next_id(&mut self) -> u64 {
            self.0 += 1;
            self.0
        }
    }

    #[test]
    fn a_step_that_would_leave_the_line_turns_back_towards_it() {
        // On the line from (0, 0) to (5, 0), heading along it: straight on.
        let on = line_step(
            Pose::new(1.0, 0.0, 0.0),
            (0.0, 0.0),
            (5.0, 0.0),
            Precision::LAWN,
        );
        assert_eq!(on, Some(Move::Forward { distance_m: 0.4 }));
        // 5 cm to the left, heading along it: a right turn towards the
        // carrot, not a step parallel to the line.
        let off = line_step(
            Pose::new(1.0, 0.05, 0.0),
            (0.0, 0.0),
            (5.0, 0.0),
            Precision::LAWN,
        );
        assert!(
            matches!(off, Some(Move::Turn { angle_rad }) if angle_rad < 0.0),
            "{off:?}"
        );
        // Heading slightly off but ending within the tolerance: no turn.
        let near = line_step(
            Pose::new(1.0, 0.0, 0.02),
            (0.0, 0.0),
            (5.0, 0.0),
            Precision::LAWN,
        );
        assert_eq!(near, Some(Move::Forward { distance_m: 0.4 }));
        // Close to the target, the last short step.
        let end = line_step(
            Pose::new(4.9, 0.0, 0.0),
            (0.0, 0.0),
            (5.0, 0.0),
            Precision::LAWN,
        );
        assert!(
            matches!(end, Some(Move::Forward { distance_m }) if (distance_m - 0.1).abs() < 1e-9)
        );
    }

    pub(super) fn m_poll(m: &mut Mission, t: u64, ids: &mut Counter) -> Vec<Output> {
        m.poll(t, ids)
    }

    /// Runs the plan jobs in `outs` as the shell would, and returns the
    /// outputs with the plans' own.
    pub(super) fn run_plans(m: &mut Mission, mut outs: Vec<Output>) -> Vec<Output> {
        let jobs: Vec<PlanJob> = outs
            .iter()
            .filter_map(|o| match o {
                Output::Plan(j) => Some(j.clone()),
                _ => None,
            })
            .collect();
        for j in jobs {
            outs.extend(m.plan_done(j.run()));
        }
        outs
    }

    pub(super) fn done(id: u64) -> CommandStatus {
        CommandStatus {
            id,
            state: CommandState::Done as u8,
            ..Default::default()
        }
    }

    /// Where an ideal robot at `pose` is after doing exactly `request`.
    pub(super) fn ideal_after(pose: Pose, request: CommandRequest) -> Pose {
        let v = f64::from(request.value) / 1000.0;
        match CommandKind::from_u8(request.kind).unwrap() {
            CommandKind::Forward => pose.after(Move::Forward { distance_m: v }),
            CommandKind::TurnLeft => pose.after(Move::Turn {
                angle_rad: v.to_radians(),
            }),
            CommandKind::TurnRight => pose.after(Move::Turn {
                angle_rad: -v.to_radians(),
            }),
            _ => pose,
        }
    }

    /// The poses lag behind the statuses (they come through the
    /// localizer): after a move ends, poses of the reports sent while it
    /// ran, however many, do not start the next move; the first of a
    /// report after its end does, from where the robot stopped.
    #[test]
    fn the_next_move_starts_from_a_pose_of_a_report_after_the_last_ended() {
        let map = GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free);
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(map);
        let at = |ms: u64| ReportTime {
            epoch: 7,
            device_time_ms: ms,
        };
        let start = Pose::new(0.15, 0.15, 0.0);
        m.set_report_time(at(100));
        m.set_pose(start.x, start.y, start.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        let mut t = 0;
        let first = loop {
            t += 100;
            assert!(t < 100_000, "no first move");
            let polled = m_poll(&mut m, t, &mut ids);
            let outs = run_plans(&mut m, polled);
            if let Some(r) = outs.iter().find_map(|o| match o {
                Output::Request {
                    request,
                    first: true,
                } if request.kind != CommandKind::Blade as u8 => Some(*request),
                Output::Request { request, .. } => {
                    m.status(&done(request.id));
                    None
                }
                _ => None,
            }) {
                break r;
            }
        };
        let end = ideal_after(start, first);
        // The move ended after the report of 2 s: the board's reports to
        // 2 s show the robot on its way.
        m.status(&CommandStatus {
            report_epoch: 7,
            report_time_ms: 2_000,
            ..done(first.id)
        });
        let halfway = Pose::new((start.x + end.x) / 2.0, (start.y + end.y) / 2.0, end.theta);
        for ms in [1_900, 1_950, 2_000] {
            m.set_report_time(at(ms));
            m.set_pose(halfway.x, halfway.y, halfway.theta);
            t += 100;
            let moved = m_poll(&mut m, t, &mut ids)
                .iter()
                .any(|o| matches!(o, Output::Request { .. }));
            assert!(!moved, "a move from a pose of {ms} ms, before the end");
        }
        m.set_report_time(at(2_050));
        m.set_pose(end.x, end.y, end.theta);
        t += 100;
        let next = m_poll(&mut m, t, &mut ids);
        assert!(
            next.iter().any(|o| matches!(o, Output::Request { .. })),
            "the pose after the end starts the next move: {next:?}"
        );
        // A report of a new boot is after any of the old one.
        assert!(ReportTime {
            epoch: 8,
            device_time_ms: 10
        }
        .after(at(2_000)));
    }

    /// Drives the executor with an ideal robot that does exactly what it is told.
    #[test]
    fn drives_the_whole_plan_with_an_ideal_robot() {
        let map = GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free);
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(map);
        let mut pose = Pose::new(0.15, 0.15, 0.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        assert!(m
            .operator(OperatorAction::AutopilotOn, 0, &mut ids)
            .is_empty());
        let mut t = 0;
        let mut commands = 0;
        while m.phase() != Phase::Completed {
            t += 100;
            assert!(t < 1_000_000, "mission does not end");
            let polled = m_poll(&mut m, t, &mut ids);
            for o in run_plans(&mut m, polled) {
                if let Output::Request {
                    request,
                    first: true,
                } = o
                {
                    commands += 1;
                    pose = ideal_after(pose, request);
                    m.status(&done(request.id));
                    for _ in 0..SETTLE_POSES {
                        m.set_pose(pose.x, pose.y, pose.theta);
                    }
                }
            }
        }
        let (plan, next) = m.plan();
        assert_eq!(next, plan.len());
        assert!(commands > 20);
    }

    /// Two lawns joined by a path: the blade turns on the lawns only.
    const TWO_LAWNS: &str = r#"{"type": "FeatureCollection", "features": [
      {"type": "Feature", "properties": {"kind": "zone", "name": "west"},
       "geometry": {"type": "Polygon", "coordinates": [[[0,0],[2,0],[2,1.5],[0,1.5],[0,0]]]}},
      {"type": "Feature", "properties": {"kind": "zone", "name": "east"},
       "geometry": {"type": "Polygon", "coordinates": [[[3,0],[5,0],[5,1.5],[3,1.5],[3,0]]]}},
      {"type": "Feature", "properties": {"kind": "passage", "name": "path"},
       "geometry": {"type": "Polygon", "coordinates": [[[2,0.25],[3,0.25],[3,1.25],[2,1.25],[2,0.25]]]}},
      {"type": "Feature", "properties": {"kind": "start"},
       "geometry": {"type": "Point", "coordinates": [0.5, 0.75]}}
    ]}"#;

    /// A mission on [`TWO_LAWNS`] with the autopilot on, its IDs and the
    /// robot at the garden's start.
    fn on_two_lawns() -> (Mission, Counter, Pose) {
        let garden = Garden::from_geojson(TWO_LAWNS.as_bytes()).unwrap();
        let mut m = Mission::new(planner_by_name("swath").unwrap(), 0.25);
        m.set_garden(Arc::new(garden.clone()), Vec::new());
        m.set_map(tankerino_coverage::zoned::drive_map(&garden, 0.03).unwrap());
        let mut ids = Counter(0);
        let (sx, sy, sth) = garden.start_pose();
        let pose = Pose::new(sx, sy, sth);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        (m, ids, pose)
    }

    /// Lifted while it mows and set down elsewhere: nothing is asked while
    /// it is off the ground; standing again, the blade goes off and it
    /// turns round on the spot to look until the pose is sure, a whole
    /// turn at least; then it drives back to where it was lifted with the
    /// blade off, and mows on from there.
    #[test]
    fn set_down_after_a_lift_it_looks_round_with_the_blade_off_then_mows_on() {
        let (mut m, mut ids, mut pose) = on_two_lawns();
        // One move at a time: every request answered before the next.
        m.set_queued(false);
        let mut t = 0;
        // Drives an ideal robot until `stop` says so of a request.
        fn drive(
            m: &mut Mission,
            t: &mut u64,
            ids: &mut Counter,
            pose: &mut Pose,
            stop: &mut dyn FnMut(&Mission, CommandRequest) -> bool,
        ) -> CommandRequest {
            loop {
                *t += 100;
                assert!(*t < 10_000_000, "the mission does not go on");
                let polled = m_poll(m, *t, ids);
                for o in run_plans(m, polled) {
                    let Output::Request {
                        request,
                        first: true,
                    } = o
                    else {
                        continue;
                    };
                    if stop(m, request) {
                        return request;
                    }
                    *pose = ideal_after(*pose, request);
                    m.status(&done(request.id));
                    for _ in 0..SETTLE_POSES {
                        m.set_pose(pose.x, pose.y, pose.theta);
                    }
                }
            }
        }
        let kind = |r: CommandRequest| CommandKind::from_u8(r.kind).unwrap();
        // Mowing: a forward move with the blade on.
        let cutting = drive(&mut m, &mut t, &mut ids, &mut pose, &mut |m, r| {
            kind(r) == CommandKind::Forward && m.blade_on() == Some(true)
        });
        pose = ideal_after(pose, cutting);
        m.status(&done(cutting.id));
        m.set_pose(pose.x, pose.y, pose.theta);
        m.lifted_reported(true);
        let lifted_at = (pose.x, pose.y);
        m.set_pose(pose.x, pose.y, pose.theta);
        for _ in 0..20 {
            t += 100;
            let asked = m_poll(&mut m, t, &mut ids)
                .iter()
                .any(|o| matches!(o, Output::Request { .. }));
            assert!(!asked, "nothing is asked off the ground");
        }
        // Set down elsewhere on the west lawn, the pose lost: the blade
        // off, then looks round.
        pose = Pose::new(1.2, 0.8, 2.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.lifted_reported(false);
        m.set_covariance([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.01]);
        for _ in 0..SETTLE_POSES {
            m.set_pose(pose.x, pose.y, pose.theta);
        }
        assert!(m.searching());
        let mut turns = 0;
        let first = drive(&mut m, &mut t, &mut ids, &mut pose, &mut |_, r| {
            kind(r) != CommandKind::Blade
        });
        assert_eq!(kind(first), CommandKind::TurnLeft, "{first:?}");
        assert_eq!(m.blade_on(), Some(false));
        pose = ideal_after(pose, first);
        m.status(&done(first.id));
        m.set_pose(pose.x, pose.y, pose.theta);
        m.set_pose(pose.x, pose.y, pose.theta);
        turns += 1;
        // Sure again after two looks: it looks on, a whole turn round.
        m.set_covariance([0.004, 0.0, 0.0, 0.0, 0.004, 0.0, 0.0, 0.0, 0.001]);
        let next = drive(&mut m, &mut t, &mut ids, &mut pose, &mut |m, r| {
            if m.searching() {
                assert_eq!((kind(r), r.value), (CommandKind::TurnLeft, LOOK_TURN_MDEG));
                turns += 1;
                false
            } else {
                true
            }
        });
        assert_eq!(turns, MIN_LOOKS, "a whole turn round");
        assert!(!m.searching());
        assert_ne!(kind(next), CommandKind::Blade, "{next:?}");
        pose = ideal_after(pose, next);
        m.status(&done(next.id));
        m.set_pose(pose.x, pose.y, pose.theta);
        m.set_pose(pose.x, pose.y, pose.theta);
        // Back to where it was lifted with the blade off; on again there.
        let blade_on = drive(&mut m, &mut t, &mut ids, &mut pose, &mut |_, r| {
            kind(r) == CommandKind::Blade && r.value == 1
        });
        let off = (pose.x - lifted_at.0).hypot(pose.y - lifted_at.1);
        assert!(off < 0.05, "{blade_on:?} {off} m from where it was lifted");
    }

    /// Drives a garden with an ideal robot: the blade is switched before
    /// the legs that need it, on over the lawns and off on the path, and
    /// a stop leaves it to be set again.
    #[test]
    fn on_a_garden_the_blade_turns_on_the_lawns_only() {
        let (mut m, mut ids, mut pose) = on_two_lawns();
        let mut t = 0;
        let (mut switches, mut on_path_cutting, mut lawn_cutting) = (Vec::new(), 0, 0);
        let mut stopped_once = false;
        while m.phase() != Phase::Completed {
            t += 100;
            assert!(t < 10_000_000, "mission does not end");
            let polled = m_poll(&mut m, t, &mut ids);
            for o in run_plans(&mut m, polled) {
                let Output::Request {
                    request,
                    first: true,
                } = o
                else {
                    continue;
                };
                let kind = CommandKind::from_u8(request.kind).unwrap();
                if kind == CommandKind::Blade {
                    switches.push(request.value);
                }
                if kind == CommandKind::Forward {
                    // The blade is as the leg wants it when the wheels turn.
                    let want = m.blade_plan()[m.plan().1];
                    assert_eq!(m.blade_on(), Some(want), "at {pose:?}");
                    let end = ideal_after(pose, request);
                    let mid = ((pose.x + end.x) / 2.0, (pose.y + end.y) / 2.0);
                    if want && (2.05..2.95).contains(&mid.0) {
                        on_path_cutting += 1;
                    }
                    lawn_cutting += usize::from(want);
                }
                pose = ideal_after(pose, request);
                m.status(&done(request.id));
                for _ in 0..SETTLE_POSES {
                    m.set_pose(pose.x, pose.y, pose.theta);
                }
                if !stopped_once && switches.len() == 1 && kind == CommandKind::Forward {
                    // The operator stops the robot once while it cuts.
                    stopped_once = true;
                    m.operator(OperatorAction::Stop, t, &mut ids);
                    assert_eq!(m.blade_on(), None);
                }
            }
        }
        assert_eq!(on_path_cutting, 0, "no cutting on the path");
        assert!(lawn_cutting > 20, "{lawn_cutting}");
        // Off to drive to the first lap, set off again after the stop, then
        // on and off by turns (laps, interior, the path, the other lawn).
        assert_eq!(&switches[..3], &[0, 0, 1], "{switches:?}");
        assert!(
            switches[2..].windows(2).all(|w| w[0] != w[1]),
            "{switches:?}"
        );
        assert_eq!(switches.iter().filter(|&&v| v == 1).count(), 4);
        let (plan, next) = m.plan();
        assert_eq!(next, plan.len());
        assert_eq!(m.zone_progress(), None, "done");
        // West (1) first, from the start, then east (2).
        let zones = m.zone_plan();
        assert_eq!(zones.len(), plan.len());
        let mut order = zones.to_vec();
        order.dedup();
        assert_eq!(order, [0, 1, 2], "{zones:?}");
    }

    /// However far the poses lag, the blade's flag in a report sent
    /// before the blade's command ended is not believed; in the first
    /// report after it, it is.
    #[test]
    fn the_blade_is_believed_from_the_reports_after_its_command() {
        let (mut m, mut ids, mut pose) = on_two_lawns();
        let mut t = 0;
        let at = |ms: u64| ReportTime {
            epoch: 3,
            device_time_ms: ms,
        };
        let on = loop {
            let r = next_request_any(&mut m, &mut t, &mut ids);
            if r.kind == CommandKind::Blade as u8 && r.value == 1 {
                break r;
            }
            pose = ideal_after(pose, r);
            m.status(&done(r.id));
            for _ in 0..SETTLE_POSES {
                m.set_pose(pose.x, pose.y, pose.theta);
            }
        };
        m.status(&CommandStatus {
            report_epoch: 3,
            report_time_ms: 5_000,
            ..done(on.id)
        });
        for ms in [4_900, 4_950, 5_000, 5_000] {
            m.set_report_time(at(ms));
            m.set_pose(pose.x, pose.y, pose.theta);
            m.blade_reported(false);
            assert_eq!(m.blade_on(), Some(true), "believed a report of {ms} ms");
        }
        m.set_report_time(at(5_050));
        m.set_pose(pose.x, pose.y, pose.theta);
        m.blade_reported(false);
        assert_eq!(m.blade_on(), Some(false));
    }

    /// A report that says the blade stopped (a dead-man trip) while the
    /// mission cuts: the blade is turned on again before the next move,
    /// and reports of before the blade command are not believed.
    #[test]
    fn a_blade_the_board_stopped_is_turned_on_again() {
        let (mut m, mut ids, mut pose) = on_two_lawns();
        let mut t = 0;
        let answer = |m: &mut Mission, pose: &mut Pose, r: CommandRequest, blade: bool| {
            *pose = ideal_after(*pose, r);
            m.status(&done(r.id));
            for _ in 0..SETTLE_POSES {
                m.set_pose(pose.x, pose.y, pose.theta);
                m.blade_reported(blade);
            }
        };
        // Up to the blade's first turning on; the poses just after it still
        // say off, and are not believed.
        loop {
            let r = next_request_any(&mut m, &mut t, &mut ids);
            let on = r.kind == CommandKind::Blade as u8 && r.value == 1;
            answer(&mut m, &mut pose, r, false);
            if on {
                assert_eq!(m.blade_on(), Some(true));
                break;
            }
        }
        let r = next_request_any(&mut m, &mut t, &mut ids);
        assert_ne!(r.kind, CommandKind::Blade as u8, "{r:?}");
        answer(&mut m, &mut pose, r, true);
        // The board stops the blade: reports say so.
        m.set_pose(pose.x, pose.y, pose.theta);
        m.blade_reported(false);
        assert_eq!(m.blade_on(), Some(false));
        let r = next_request_any(&mut m, &mut t, &mut ids);
        assert_eq!((r.kind, r.value), (CommandKind::Blade as u8, 1), "{r:?}");
        answer(&mut m, &mut pose, r, true);
        // A move the dead-man switch ended: the blade stopped with the
        // wheels, whatever the next reports say.
        let r = next_request_any(&mut m, &mut t, &mut ids);
        assert_ne!(r.kind, CommandKind::Blade as u8, "{r:?}");
        m.status(&CommandStatus {
            id: r.id,
            state: CommandState::Done as u8,
            reason: CommandOutcome::DeadMan as u8,
            ..Default::default()
        });
        assert_eq!(m.blade_on(), None);
        for _ in 0..SETTLE_POSES {
            m.set_pose(pose.x, pose.y, pose.theta);
        }
        let r = next_request_any(&mut m, &mut t, &mut ids);
        assert_eq!((r.kind, r.value), (CommandKind::Blade as u8, 1), "{r:?}");
    }

    /// Polls until the executor asks for a new command, whatever it is.
    fn next_request_any(m: &mut Mission, t: &mut u64, ids: &mut Counter) -> CommandRequest {
        for _ in 0..100 {
            *t += 100;
            let polled = m.poll(*t, ids);
            if let Some(r) = run_plans(m, polled).iter().find_map(|o| match o {
                Output::Request {
                    request,
                    first: true,
                } => Some(*request),
                _ => None,
            }) {
                return r;
            }
        }
        panic!("no command asked for");
    }

    #[test]
    fn unanswered_request_is_repeated_with_the_same_id() {
        let map = GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free);
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(map);
        m.set_pose(0.15, 0.15, 0.0);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        let out = m.poll(10, &mut ids);
        assert!(matches!(out[..], [Output::Plan(_)]), "{out:?}");
        // Nothing more is asked while the plan is computed.
        assert!(m.poll(15, &mut ids).is_empty());
        run_plans(&mut m, out);
        let first = m.poll(20, &mut ids).iter().find_map(|o| match o {
            Output::Request { request, .. } => Some(*request),
            _ => None,
        });
        let first = first.expect("a first command");
        // The shell is told when to come back by itself.
        assert_eq!(m.poll_timeout(), Some(20 + RESEND_AFTER_MS));
        assert!(m.poll(1_000, &mut ids).is_empty());
        let again = m.poll(RESEND_AFTER_MS + 100, &mut ids);
        assert_eq!(
            again,
            [Output::Request {
                request: first,
                first: false
            }]
        );
    }

    /// Polls until the executor asks for a new command other than the
    /// blade's (which it answers done).
    fn next_request(m: &mut Mission, t: &mut u64, ids: &mut Counter) -> CommandRequest {
        loop {
            let r = next_request_any(m, t, ids);
            if r.kind != CommandKind::Blade as u8 {
                return r;
            }
            m.status(&done(r.id));
        }
    }

    /// Answers `request` as stopped by an obstacle ahead, the robot at `pose`.
    fn obstructed(m: &mut Mission, request: CommandRequest, pose: Pose) {
        m.status(&CommandStatus {
            id: request.id,
            state: CommandState::Done as u8,
            reason: CommandOutcome::Obstructed as u8,
            ..Default::default()
        });
        for _ in 0..SETTLE_POSES {
            m.set_pose(pose.x, pose.y, pose.theta);
        }
    }

    #[test]
    fn an_obstacle_stop_at_the_target_counts_as_reached_and_elsewhere_backs_off() {
        let map = GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free);
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        let mut t = 0;
        m.set_map(map);
        let mut pose = Pose::new(0.15, 0.15, 0.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        // Stopped 10 cm into a 40 cm step, far from the lane's end: back off.
        let step = next_request(&mut m, &mut t, &mut ids);
        assert_eq!((step.kind, step.value), (CommandKind::Forward as u8, 400));
        pose = pose.after(Move::Forward { distance_m: 0.1 });
        obstructed(&mut m, step, pose);
        let back = next_request(&mut m, &mut t, &mut ids);
        assert_eq!(back.kind, CommandKind::Backward as u8, "{back:?}");
        m.status(&done(back.id));
        pose = pose.after(Move::Forward { distance_m: -0.1 });
        for _ in 0..SETTLE_POSES {
            m.set_pose(pose.x, pose.y, pose.theta);
        }
        // Driven on to the lane's last step, stopped 4 mm short of its
        // end by the wall ahead: that end is reached, no back-off.
        let last = loop {
            let r = next_request(&mut m, &mut t, &mut ids);
            if r.kind == CommandKind::Forward as u8 && r.value < 400 {
                break r;
            }
            pose = ideal_after(pose, r);
            m.status(&done(r.id));
            for _ in 0..SETTLE_POSES {
                m.set_pose(pose.x, pose.y, pose.theta);
            }
        };
        let next_before = m.plan().1;
        pose = pose.after(Move::Forward {
            distance_m: f64::from(last.value) / 1000.0 - 0.004,
        });
        obstructed(&mut m, last, pose);
        let after = next_request(&mut m, &mut t, &mut ids);
        assert_ne!(after.kind, CommandKind::Backward as u8, "{after:?}");
        assert_eq!(
            m.plan().1,
            next_before + 1,
            "the waypoint counts as reached"
        );
    }

    /// A mission on an open 2 m x 1.2 m lawn under the default safety rule.
    fn guarded_mission() -> (Mission, Counter) {
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        m.set_safety(Some(SafetyPolicy::default()));
        m.set_map(GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free));
        (m, Counter(0))
    }

    /// Answers `r` as an ideal robot: done, the blade reported as asked,
    /// the pose moved by it and settled.
    fn answer(m: &mut Mission, pose: &mut Pose, r: CommandRequest) {
        m.status(&done(r.id));
        if r.kind == CommandKind::Blade as u8 {
            m.blade_reported(r.value == 1);
        }
        *pose = ideal_after(*pose, r);
        for _ in 0..SETTLE_POSES {
            m.set_pose(pose.x, pose.y, pose.theta);
        }
    }

    #[test]
    fn under_the_safety_rule_an_unsure_robot_near_the_edge_stops_the_blade_and_looks_round() {
        let kind = |r: CommandRequest| CommandKind::from_u8(r.kind).unwrap();
        let (mut m, mut ids) = guarded_mission();
        let mut t = 0;
        let mut pose = Pose::new(1.0, 0.6, 0.0);
        let lost = [0.09, 0.0, 0.0, 0.0, 0.09, 0.0, 0.0, 0.0, 0.01];
        m.set_covariance(lost);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        // 30 cm of spread, 60 cm from the map's edge: before the first
        // straight move the blade goes off and the lidar scans, then the
        // mower turns round to look.
        let mut sent = Vec::new();
        let blade_off = loop {
            let r = next_request(&mut m, &mut t, &mut ids);
            assert_ne!(kind(r), CommandKind::Forward, "driven unsure: {r:?}");
            if m.relocalizing() {
                break r;
            }
            assert!(sent.len() < 40, "{sent:?}");
            sent.push(r);
            answer(&mut m, &mut pose, r);
        };
        assert_eq!(m.guarded().relocalizations, 1);
        // The blade off first where it ran (here the way to the first lane
        // is driven with it off already).
        let mut scan = blade_off;
        if kind(scan) == CommandKind::Blade {
            assert_eq!(scan.value, 0, "{scan:?} after {sent:?}");
            answer(&mut m, &mut pose, scan);
            scan = next_request(&mut m, &mut t, &mut ids);
        }

        assert_eq!(kind(scan), CommandKind::Scan, "{scan:?}");
        answer(&mut m, &mut pose, scan);
        // Still lost: a look round.
        let look = next_request(&mut m, &mut t, &mut ids);
        assert_eq!(
            (kind(look), look.value),
            (CommandKind::TurnLeft, LOOK_TURN_MDEG),
            "{look:?}"
        );
        // Sure again after it: the plan's moves (the blade as its legs
        // want it), without another stop to re-localize.
        m.set_covariance([1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4]);
        answer(&mut m, &mut pose, look);
        let mut after = Vec::new();
        while !after.iter().any(|r| kind(*r) == CommandKind::Forward) && after.len() < 10 {
            let r = next_request(&mut m, &mut t, &mut ids);
            after.push(r);
            answer(&mut m, &mut pose, r);
        }
        assert!(!m.relocalizing());
        assert!(
            after.iter().all(|r| kind(*r) != CommandKind::Scan),
            "{after:?}"
        );
        assert_eq!(m.guarded().relocalizations, 1);
    }

    #[test]
    fn a_mower_mowing_when_its_pose_turns_unsure_near_the_edge_stops_its_blade_first() {
        let kind = |r: CommandRequest| CommandKind::from_u8(r.kind).unwrap();
        let (mut m, mut ids) = guarded_mission();
        let mut t = 0;
        let sure = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4];
        m.set_covariance(sure);
        let mut pose = Pose::new(0.15, 0.15, 0.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        // Sure: it mows, the blade on, until the pose turns unsure.
        let mut lost = false;
        for _ in 0..400 {
            let r = next_request_any(&mut m, &mut t, &mut ids);
            if lost {
                assert_ne!(kind(r), CommandKind::Forward, "driven unsure: {r:?}");
                if m.relocalizing() {
                    assert_eq!((kind(r), r.value), (CommandKind::Blade, 0), "{r:?}");
                    return;
                }
            }
            answer(&mut m, &mut pose, r);
            if !lost && m.blade_on() == Some(true) && kind(r) == CommandKind::Forward {
                lost = true;
                m.set_covariance([0.09, 0.0, 0.0, 0.0, 0.09, 0.0, 0.0, 0.0, 0.01]);
            }
        }
        panic!("never re-localized: {:?}", m.guarded());
    }

    #[test]
    fn under_the_safety_rule_a_robot_unsure_after_relocalizing_creeps_near_the_edge() {
        let map = GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free);
        let policy = SafetyPolicy::default();
        let safety_map = tankerino_map::safety::SafetyMap::new(&map);
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        m.set_safety(Some(policy));
        let mut ids = Counter(0);
        let mut t = 0;
        m.set_map(map);
        // 20 cm of spread that no look takes away.
        let cov = [0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 1e-4];
        let u = tankerino_map::safety::Uncertainty::from_covariance(&cov);
        m.set_covariance(cov);
        let mut pose = Pose::new(0.15, 0.15, 0.0);
        m.set_pose(pose.x, pose.y, pose.theta);
        m.operator(OperatorAction::AutopilotOn, 0, &mut ids);
        let creep = (crate::guard::CREEP_M * 1000.0) as u32;
        let mut crept = 0;
        let mut asked = 0;
        while m.phase() != Phase::Completed {
            asked += 1;
            assert!(asked < 5000, "the plan never ends: {:?}", m.guarded());
            let r = next_request(&mut m, &mut t, &mut ids);
            if r.kind == CommandKind::Forward as u8 {
                // Every step driven is safe by the rule, or a short one.
                let d = f64::from(r.value) / 1000.0;
                let safe = policy
                    .check_move(&safety_map, (pose.x, pose.y, pose.theta), &u, d)
                    .is_ok();
                assert!(safe || r.value <= creep, "{r:?} from {pose:?}");
                crept += u32::from(!safe);
            }
            answer(&mut m, &mut pose, r);
        }
        // Stopped to re-localize as often as the rule says, then crept on
        // in short moves, and mowed on: never stuck.
        assert_eq!(
            m.guarded().relocalizations,
            crate::guard::MAX_RELOCALIZATIONS
        );
        assert!(crept > 0 && m.guarded().shortened > 0, "{:?}", m.guarded());
        assert_eq!(m.phase(), Phase::Completed);
    }

    #[test]
    fn manual_mode_drives_only_on_operator_commands() {
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free));
        m.set_pose(0.5, 0.5, 0.0);
        assert!(m.poll(10, &mut ids).is_empty());
        let out = m.operator(OperatorAction::Left, 20, &mut ids);
        assert!(
            matches!(&out[..], [Output::Request { request, first: true }] if request.kind == CommandKind::TurnLeft as u8 && request.value == 15_000)
        );
        // One at a time: a second press while the first runs is ignored.
        assert!(m.operator(OperatorAction::Forward, 30, &mut ids).is_empty());
        m.status(&done(1));
        assert_eq!(m.operator(OperatorAction::Forward, 40, &mut ids).len(), 1);
    }

    /// The one request in `out`, first sent.
    fn only_request(out: &[Output]) -> CommandRequest {
        match out {
            [Output::Request {
                request,
                first: true,
            }] => *request,
            _ => panic!("not one request: {out:?}"),
        }
    }

    #[test]
    fn the_manual_step_climbs_and_descends_its_ladder_clamped_at_the_ends() {
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        let start = m.manual_step();
        assert_eq!(start.step_mm, (MANUAL_STEP_M * 1000.0).round() as u32);
        assert_eq!(start.turn_mdeg, (MANUAL_TURN_DEG * 1000.0).round() as u32);
        let mut seen = vec![start];
        for _ in 0..MANUAL_STEPS.len() + 2 {
            assert!(m
                .operator(OperatorAction::IncreaseStep, 0, &mut ids)
                .is_empty());
            seen.push(m.manual_step());
        }
        // 0.20 -> 0.50 -> 1.00 m, then it stays at the top.
        let steps: Vec<u32> = seen.iter().map(|s| s.step_mm).collect();
        assert_eq!(steps, [200, 500, 1000, 1000, 1000, 1000, 1000, 1000]);
        assert_eq!(m.manual_step().turn_mdeg, 45_000);
        let mut down = Vec::new();
        for _ in 0..MANUAL_STEPS.len() + 2 {
            m.operator(OperatorAction::DecreaseStep, 0, &mut ids);
            down.push(m.manual_step());
        }
        let expected: Vec<ManualStep> = MANUAL_STEPS
            .iter()
            .rev()
            .skip(1)
            .chain([MANUAL_STEPS[0]; 3].iter())
            .copied()
            .collect();
        assert_eq!(down, expected);
        assert_eq!(
            m.manual_step(),
            ManualStep {
                step_mm: 50,
                turn_mdeg: 5_000
            }
        );
        // Changing the step asks the robot for nothing.
        assert_eq!(m.requested(), 0);
    }

    #[test]
    fn manual_moves_use_the_current_step() {
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free));
        m.set_pose(0.5, 0.5, 0.0);
        let r = only_request(&m.operator(OperatorAction::Forward, 10, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::Forward as u8, 200));
        m.status(&done(r.id));
        m.operator(OperatorAction::IncreaseStep, 20, &mut ids);
        let r = only_request(&m.operator(OperatorAction::Forward, 30, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::Forward as u8, 500));
        m.status(&done(r.id));
        let r = only_request(&m.operator(OperatorAction::Left, 40, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::TurnLeft as u8, 30_000));
        m.status(&done(r.id));
        m.operator(OperatorAction::DecreaseStep, 50, &mut ids);
        m.operator(OperatorAction::DecreaseStep, 60, &mut ids);
        let r = only_request(&m.operator(OperatorAction::Backward, 70, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::Backward as u8, 100));
        m.status(&done(r.id));
        let r = only_request(&m.operator(OperatorAction::Right, 80, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::TurnRight as u8, 10_000));
    }

    #[test]
    fn the_owner_switches_the_blade_in_manual_mode_only() {
        let mut m = Mission::new(planner_by_name("grid").unwrap(), 0.25);
        let mut ids = Counter(0);
        m.set_map(GridMap::new(20, 12, 0.1, (0.0, 0.0), Cell::Free));
        m.set_pose(0.5, 0.5, 0.0);
        let r = only_request(&m.operator(OperatorAction::BladeOn, 10, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::Blade as u8, 1));
        // One command at a time, as every manual command.
        assert!(m
            .operator(OperatorAction::BladeOff, 15, &mut ids)
            .is_empty());
        m.status(&done(r.id));
        let r = only_request(&m.operator(OperatorAction::BladeOff, 20, &mut ids));
        assert_eq!((r.kind, r.value), (CommandKind::Blade as u8, 0));
        m.status(&done(r.id));
        // In automatic mode the mission decides the blade: ignored.
        m.operator(OperatorAction::AutopilotOn, 30, &mut ids);
        let requested = m.requested();
        assert!(m.operator(OperatorAction::BladeOn, 40, &mut ids).is_empty());
        assert!(m
            .operator(OperatorAction::BladeOff, 50, &mut ids)
            .is_empty());
        assert_eq!(m.requested(), requested);
        // ... and it drives its plan as before.
        let mut t = 100;
        let r = next_request(&mut m, &mut t, &mut ids);
        assert_ne!(r.kind, CommandKind::Blade as u8, "{r:?}");
    }
}
