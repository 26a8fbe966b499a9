//! The safety rule on the mission's motions (sans-IO).
//!
//! Before the mission sends a forward or backward move, the guard checks it
//! with [`tankerino_map::safety`] against the map and the pose estimate's
//! covariance: a move that would bring the body, spread by what the robot
//! does not know about its pose, within contact of an obstacle is
//! shortened to the safe part, and refused when that part is too short to
//! be worth driving; while the estimate is too uncertain the robot scans
//! (the lidar sweep the localizer uses to find itself) before it moves,
//! a few times at most, so a robot that cannot get sure still goes on.
//! Turns on the spot pass: the body is a disk.

use tankerino_ipc_types::CommandKind;
use tankerino_map::safety::{Localization, SafetyMap, SafetyPolicy, Uncertainty};
use tankerino_map::GridMap;

/// Scans in a row the guard asks for while the estimate stays too
/// uncertain; after these the robot moves on (shortened moves still keep
/// it clear).
pub const MAX_SCANS: u32 = 3;
/// Safe parts shorter than this are refused rather than driven, metres.
pub const MIN_MOVE_M: f64 = 0.03;

/// What the guard makes of a move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Drive it, this far (millimetres; at most what was asked).
    Drive(u32),
    /// Do not drive it: the way is not safe (as if an obstacle stopped it).
    Refuse,
    /// Scan first, then ask again.
    ScanFirst,
}

/// The safety rule with its state (whether the robot is re-localizing).
#[derive(Clone, Debug)]
pub struct Guard {
    map: SafetyMap,
    policy: SafetyPolicy,
    state: Localization,
    scans: u32,
}

impl Guard {
    /// A guard on `map` with `policy`.
    pub fn new(map: &GridMap, policy: SafetyPolicy) -> Self {
        Self {
            map: SafetyMap::new(map),
            policy,
            state: Localization::Good,
            scans: 0,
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

    /// Checks a move of `kind` and `value_mm` from `pose` (x, y, theta)
    /// whose estimate has the row-major `covariance` of (x, y, theta).
    pub fn check(
        &mut self,
        kind: CommandKind,
        value_mm: u32,
        pose: (f64, f64, f64),
        covariance: &[f64; 9],
    ) -> Verdict {
        let u = Uncertainty::from_covariance(covariance);
        self.state = self.policy.localization(self.state, &u);
        if self.state == Localization::Good {
            self.scans = 0;
        }
        let sign = match kind {
            CommandKind::Forward => 1.0,
            CommandKind::Backward => -1.0,
            _ => return Verdict::Drive(value_mm),
        };
        if self.state == Localization::Relocalize && self.scans < MAX_SCANS {
            self.scans += 1;
            return Verdict::ScanFirst;
        }
        let asked = sign * f64::from(value_mm) / 1000.0;
        let safe = self.policy.safe_distance(&self.map, pose, &u, asked).abs();
        if safe < MIN_MOVE_M {
            Verdict::Refuse
        } else {
            Verdict::Drive(((safe * 1000.0).round() as u32).min(value_mm))
        }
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
    fn a_move_in_the_open_passes_whole() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let v = g.check(
            CommandKind::Forward,
            400,
            (3.0, 3.0, 0.0),
            &round(0.02, 0.01),
        );
        assert_eq!(v, Verdict::Drive(400));
        // A turn passes whatever is near.
        let v = g.check(
            CommandKind::TurnLeft,
            90_000,
            (0.3, 0.3, 0.0),
            &round(0.02, 0.01),
        );
        assert_eq!(v, Verdict::Drive(90_000));
    }

    #[test]
    fn a_move_towards_the_wall_is_shortened_then_refused() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let cov = round(0.02, 0.01);
        // Heading east from 0.4 m short of the east wall's cell centres: a
        // 0.4 m step would touch; less of it is driven.
        let x = 5.975 - 0.4;
        let Verdict::Drive(mm) = g.check(CommandKind::Forward, 400, (x, 3.0, 0.0), &cov) else {
            panic!("a shorter move is still safe");
        };
        assert!(mm > 0 && mm < 400, "{mm}");
        // Standing as close as is safe: nothing left to drive.
        let x = x + f64::from(mm) / 1000.0;
        assert_eq!(
            g.check(CommandKind::Forward, 400, (x, 3.0, 0.0), &cov),
            Verdict::Refuse
        );
        // Backing away from it is fine.
        assert_eq!(
            g.check(CommandKind::Backward, 150, (x, 3.0, 0.0), &cov),
            Verdict::Drive(150)
        );
    }

    #[test]
    fn a_lost_robot_scans_a_few_times_then_goes_on_carefully() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let lost = round(0.5, 0.3);
        for _ in 0..MAX_SCANS {
            assert_eq!(
                g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &lost),
                Verdict::ScanFirst
            );
            assert_eq!(g.localization(), Localization::Relocalize);
        }
        // Still unsure after the scans: a move, shortened by the spread.
        let v = g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &lost);
        assert!(matches!(v, Verdict::Drive(_) | Verdict::Refuse), "{v:?}");
        // Sure again: back to whole moves, and the scan budget is renewed.
        let sure = round(0.01, 0.01);
        assert_eq!(
            g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &sure),
            Verdict::Drive(400)
        );
        assert_eq!(
            g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &lost),
            Verdict::ScanFirst
        );
    }

    #[test]
    fn a_broken_covariance_counts_as_lost() {
        let mut g = Guard::new(&walled(), SafetyPolicy::default());
        let broken = [f64::NAN, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01];
        assert_eq!(
            g.check(CommandKind::Forward, 400, (3.0, 3.0, 0.0), &broken),
            Verdict::ScanFirst
        );
    }
}
