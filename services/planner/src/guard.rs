//! The safety rule on the mission's motions (sans-IO).
//!
//! Before the mission sends a forward or backward move, the guard checks it
//! with [`tankerino_map::safety`] against the map (on a garden: its
//! drivable ground, so no-go areas and off-limits ground count as
//! obstacles) and the pose estimate's covariance:
//!
//! - while the estimate is good enough to mow (the policy's hysteresis
//!   between its re-localize and resume bounds), every move is driven as
//!   planned: the plan's own margins are the budget of a good pose;
//! - while it is too uncertain, a move is driven whole only if its whole
//!   length keeps the body, spread by what the robot does not know about
//!   its pose, clear of contact: in the open, uncertainty does no harm;
//! - a move that would not is not driven: the robot stops, turns the blade
//!   off and re-localizes ([`Verdict::Relocalize`]: a lidar scan and a
//!   turn round to look, see the mission), up to [`MAX_RELOCALIZATIONS`]
//!   times in a spell of uncertainty; still unsure after them, it creeps
//!   on in moves of at most [`CREEP_M`], each checked again, so that a
//!   robot that cannot get sure still goes on, slowly, and is stopped
//!   again as soon as the pose says it could reach the edge.
//!
//! Turns on the spot pass: the body is a disk.

use tankerino_ipc_types::CommandKind;
use tankerino_map::safety::{Localization, SafetyMap, SafetyPolicy, Uncertainty};
use tankerino_map::GridMap;

/// Times the robot stops to re-localize in one spell of uncertainty
/// before it creeps on.
pub const MAX_RELOCALIZATIONS: u32 = 2;
/// The longest move driven while the pose is too uncertain that close to
/// the edge, after the re-localizations, metres: the filter weighs the
/// readings of every short move before the next is checked.
pub const CREEP_M: f64 = 0.10;

/// What the guard makes of a move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Drive it, this far (millimetres; at most what was asked).
    Drive(u32),
    /// Too unsure this close to the edge: stop, blade off, re-localize,
    /// then ask again.
    Relocalize,
}

/// The safety rule with its state (whether the estimate is good enough to
/// mow, and how often this spell of uncertainty was re-localized).
#[derive(Clone, Debug)]
pub struct Guard {
    map: SafetyMap,
    policy: SafetyPolicy,
    state: Localization,
    relocalized: u32,
}

impl Guard {
    /// A guard on `map` with `policy`.
    pub fn new(map: &GridMap, policy: SafetyPolicy) -> Self {
        Self {
            map: SafetyMap::new(map),
            policy,
            state: Localization::Good,
            relocalized: 0,
        }
    }

    /// The map changed (the mapper's obstacles): check against this one.
    pub fn set_map(&mut self, map: &GridMap) {
        self.map = SafetyMap::new(map);
    }

    /// Whether the last check found the estimate good enough to mow.
    pub fn localization(&self) -> Localization {
        self.state
    }

    /// Judges the estimate of the row-major `covariance` of (x, y, theta)
    /// (with the policy's hysteresis): whether it is good enough to mow.
    pub fn assess(&mut self, covariance: &[f64; 9]) -> Localization {
        let u = Uncertainty::from_covariance(covariance);
        self.state = self.policy.localization(self.state, &u);
        if self.state == Localization::Good {
            self.relocalized = 0;
        }
        self.state
    }

    /// Checks a move of `kind` and `value_mm` from `pose` (x, y, theta)
    /// whose estimate has the row-major `covariance` of (x, y, theta).
    pub fn check(
        &mut self,
        kind: CommandKind,
        value_mm: u32,
        pose: (f64, f64, f64),
        covariance: &[f64; 9],
    ) -> Verdict {
        if self.assess(covariance) == Localization::Good {
            return Verdict::Drive(value_mm);
        }
        let sign = match kind {
            CommandKind::Forward => 1.0,
            CommandKind::Backward => -1.0,
            _ => return Verdict::Drive(value_mm),
        };
        if self.safe_whole(
            sign,
            value_mm,
            pose,
            &Uncertainty::from_covariance(covariance),
        ) {
            return Verdict::Drive(value_mm);
        }
        if self.relocalized < MAX_RELOCALIZATIONS {
            self.relocalized += 1;
            return Verdict::Relocalize;
        }
        Verdict::Drive(value_mm.min((CREEP_M * 1000.0) as u32))
    }

    /// Whether a forward move of `value_mm` from `pose` would be driven
    /// whole by [`Guard::check`] (a step queued behind the running one:
    /// only such a step is queued; the rest waits for the check). Changes
    /// nothing.
    pub fn passes_forward(
        &self,
        value_mm: u32,
        pose: (f64, f64, f64),
        covariance: &[f64; 9],
    ) -> bool {
        let u = Uncertainty::from_covariance(covariance);
        self.policy.localization(self.state, &u) == Localization::Good
            || self.safe_whole(1.0, value_mm, pose, &u)
    }

    /// Whether the whole of a move of `value_mm` in direction `sign` is
    /// safe under the uncertainty `u`.
    fn safe_whole(&self, sign: f64, value_mm: u32, pose: (f64, f64, f64), u: &Uncertainty) -> bool {
        let asked = sign * f64::from(value_mm) / 1000.0;
        self.policy.safe_distance(&self.map, pose, u, asked).abs() >= asked.abs() - 1e-6
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::Cell;

    /// A 6 m x 6 m lawn at 5 cm with a wall all round.
    fn walled() -> GridMap {
        let mut m = GridMap::new(120, 120, 0.05, (0.0, 0.0), Cell::Free);
        for i in 0..120 {
            m.set(i, 0, Cell::Occupied);
            m.set(i, 119, Cell::Occupied);
            m.set(0, i, Cell::Occupied);
            m.set(119, i, Cell::Occupied);
        }
        m
    }

    fn round(sigma_m: f64, sigma_rad: f64) -> [f64; 9] {
        let (v, t) = (sigma_m * sigma_m, sigma_rad * sigma_rad);
        [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, t]
    }

    #[test]
    fn a_sure_robot_drives_the_plan_as_planned() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let sure = round(0.02, 0.01);
        // In the open, and up to the wall: the plan's margins are the
        // budget of a good pose.
        for x in [3.0, 5.975 - 0.4, 5.975 - 0.2] {
            assert_eq!(
                g.check(CommandKind::Forward, 400, (x, 3.0, 0.0), &sure),
                Verdict::Drive(400)
            );
        }
        // A turn passes whatever is near.
        assert_eq!(
            g.check(CommandKind::TurnLeft, 90_000, (0.3, 0.3, 0.0), &sure),
            Verdict::Drive(90_000)
        );
        assert_eq!(g.localization(), Localization::Good);
    }

    #[test]
    fn a_lost_robot_goes_on_in_the_open_and_relocalizes_near_the_edge_then_creeps() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let lost = round(0.3, 0.1);
        // In the middle of the lawn nothing is near: the move is driven.
        assert_eq!(
            g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &lost),
            Verdict::Drive(400)
        );
        assert_eq!(g.localization(), Localization::Relocalize);
        // Heading for the east wall, 0.9 m off: unsure this close, it
        // re-localizes first, twice at most.
        let near = (5.975 - 0.9, 3.0, 0.0);
        for _ in 0..MAX_RELOCALIZATIONS {
            assert_eq!(
                g.check(CommandKind::Forward, 400, near, &lost),
                Verdict::Relocalize
            );
        }
        // Still unsure after them: on in short moves.
        assert_eq!(
            g.check(CommandKind::Forward, 400, near, &lost),
            Verdict::Drive((CREEP_M * 1000.0) as u32)
        );
        // Backing away from the wall is safe whole.
        assert_eq!(
            g.check(CommandKind::Backward, 400, near, &lost),
            Verdict::Drive(400)
        );
        // Sure again: the whole move, and the next spell of uncertainty
        // re-localizes again.
        let sure = round(0.01, 0.01);
        assert_eq!(
            g.check(CommandKind::Forward, 400, near, &sure),
            Verdict::Drive(400)
        );
        assert_eq!(g.localization(), Localization::Good);
        assert_eq!(
            g.check(CommandKind::Forward, 400, near, &lost),
            Verdict::Relocalize
        );
    }

    #[test]
    fn a_broken_covariance_counts_as_lost() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let broken = [f64::NAN, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01];
        assert_eq!(
            g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &broken),
            Verdict::Relocalize
        );
        assert_eq!(g.localization(), Localization::Relocalize);
    }
}
