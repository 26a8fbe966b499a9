//! Staying inside the lawn given the pose uncertainty: which motions are
//! safe to command, and when the robot must stop and re-localize.
//!
//! The planners keep the mower's centre [`SafetyPolicy::planned_clearance_m`]
//! (half the cut width) from the centre of every non-free cell; the body
//! touches an obstacle when its centre comes closer than
//! [`SafetyPolicy::contact_clearance_m`] (the body radius less the give of
//! its bumper). What lies between is the budget for not knowing exactly
//! where the robot is and for not driving exactly where it was sent:
//!
//! - a forward move of `d` metres from the estimated pose is safe when every
//!   point of it keeps, from every non-free cell's centre, the contact
//!   clearance plus [`SafetyPolicy::sigmas`] times the spread of the robot's
//!   true position there: the estimate's position deviation, plus the
//!   heading deviation and the execution error of the heading
//!   ([`SafetyPolicy::heading_execution_rad`]) swung over the distance
//!   driven;
//! - a turn on the spot is safe where the robot stands (the body is a disk)
//!   when that spot has the contact clearance plus the position spread;
//! - when the position deviation (the major axis of the covariance) grows
//!   over [`SafetyPolicy::relocalize_above_m`], or the heading deviation
//!   over [`SafetyPolicy::relocalize_above_rad`], the robot stops mowing and
//!   re-localizes (scans) until both are back under the `resume_below`
//!   bounds (hysteresis, so it does not dither at the bound).
//!
//! Everything here is a pure function of the map, the pose and its
//! covariance (sans-IO).

use nalgebra::Matrix2;

use crate::{distance_to_blocked, Cell, GridMap};

/// The rule's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyPolicy {
    /// Distance the planners keep between the centre and a non-free cell's
    /// centre, metres (half the cut width).
    pub planned_clearance_m: f64,
    /// The body touches an obstacle when its centre is closer than this to
    /// a non-free cell's centre, metres.
    pub contact_clearance_m: f64,
    /// How many standard deviations of the true position must clear.
    pub sigmas: f64,
    /// Error of a commanded heading (turn accuracy, drift), radians.
    pub heading_execution_rad: f64,
    /// Re-localize when the position deviation exceeds this, metres.
    pub relocalize_above_m: f64,
    /// Resume mowing when the position deviation is under this, metres.
    pub resume_below_m: f64,
    /// Re-localize when the heading deviation exceeds this, radians.
    pub relocalize_above_rad: f64,
    /// Resume mowing when the heading deviation is under this, radians.
    pub resume_below_rad: f64,
}

impl SafetyPolicy {
    /// The policy for a mower of cut width `cut_width_m` whose bumper gives
    /// `give_m` before it counts as touching (the simulator: 3 cm).
    pub fn for_mower(cut_width_m: f64, give_m: f64) -> Self {
        Self {
            planned_clearance_m: cut_width_m / 2.0,
            contact_clearance_m: cut_width_m / 2.0 - give_m,
            sigmas: 2.0,
            heading_execution_rad: 0.01,
            relocalize_above_m: 0.15,
            resume_below_m: 0.06,
            relocalize_above_rad: 0.07,
            resume_below_rad: 0.035,
        }
    }
}

impl Default for SafetyPolicy {
    /// The thesis mower: 25 cm cut, 3 cm of give.
    fn default() -> Self {
        Self::for_mower(0.25, 0.03)
    }
}

/// The pose's uncertainty, from its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Uncertainty {
    /// Covariance of the position: xx, xy, yy, square metres.
    pub position: [f64; 3],
    /// Standard deviation of the position along its worst direction, metres.
    pub sigma_m: f64,
    /// Standard deviation of the heading, radians.
    pub sigma_rad: f64,
}

impl Uncertainty {
    /// From a row-major covariance of (x, y, theta). Broken values (not
    /// finite, negative variances) count as infinitely uncertain.
    pub fn from_covariance(cov: &[f64; 9]) -> Self {
        let (a, b, d) = (cov[0], 0.5 * (cov[1] + cov[3]), cov[4]);
        let sane = [a, b, d].iter().all(|v| v.is_finite()) && a >= 0.0 && d >= 0.0;
        let worst = if sane {
            // The variance along the worst direction: the position block's
            // largest eigenvalue.
            Matrix2::new(a, b, b, d)
                .symmetric_eigenvalues()
                .max()
                .max(0.0)
        } else {
            f64::INFINITY
        };
        let theta = if cov[8].is_finite() && cov[8] >= 0.0 {
            cov[8]
        } else {
            f64::INFINITY
        };
        Self {
            position: if sane {
                [a, b, d]
            } else {
                [f64::INFINITY, 0.0, f64::INFINITY]
            },
            sigma_m: worst.sqrt(),
            sigma_rad: theta.sqrt(),
        }
    }

    /// A round uncertainty of `sigma_m` in position and `sigma_rad` in heading.
    pub fn round(sigma_m: f64, sigma_rad: f64) -> Self {
        let v = sigma_m * sigma_m;
        Self {
            position: [v, 0.0, v],
            sigma_m,
            sigma_rad,
        }
    }

    /// Standard deviation of the position along the unit vector `(nx, ny)`.
    pub fn sigma_along(&self, nx: f64, ny: f64) -> f64 {
        let [a, b, d] = self.position;
        (nx * nx * a + 2.0 * nx * ny * b + ny * ny * d)
            .max(0.0)
            .sqrt()
    }
}

/// Whether the robot may mow or must re-localize first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Localization {
    /// The pose is good enough to mow.
    Good,
    /// Stop mowing and re-localize (scan) until the pose is good again.
    Relocalize,
}

/// Why a motion is refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{at_m:.2} m into the move the clearance is {clearance_m:.3} m, {required_m:.3} m needed")]
pub struct Unsafe {
    /// How far along the move the first unsafe point is, metres.
    pub at_m: f64,
    /// Clearance there from the nearest non-free cell's centre, metres.
    pub clearance_m: f64,
    /// Clearance needed there, metres.
    pub required_m: f64,
}

/// A map prepared for clearance queries.
#[derive(Clone, Debug)]
pub struct SafetyMap {
    map: GridMap,
    /// Distance from each cell's centre to the nearest non-free cell's centre.
    edt: Vec<f64>,
}

/// Spacing of the points checked along a move, metres.
const STEP_M: f64 = 0.02;
/// A point of a move this much clearer than its start is leaving a tight
/// spot, metres.
const LEAVING_M: f64 = 0.01;

impl SafetyMap {
    /// Prepares `map` (every non-free cell, and everything off the map, is
    /// to be avoided).
    pub fn new(map: &GridMap) -> Self {
        Self {
            edt: distance_to_blocked(map, |c| c != Cell::Free),
            map: map.clone(),
        }
    }

    /// The map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// Distance from `(x, y)` to the centre of the nearest non-free cell
    /// (cells off the map included), metres; 0 for points off the map.
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        self.nearest(x, y).0
    }

    /// The clearance at `(x, y)` and the unit vector from there towards
    /// the nearest non-free cell's centre.
    pub fn nearest(&self, x: f64, y: f64) -> (f64, (f64, f64)) {
        let res = self.map.resolution();
        let (cx, cy) = self.map.world_to_cell(x, y);
        if !(x.is_finite() && y.is_finite())
            || cx < 0
            || cy < 0
            || cx as usize >= self.map.width()
            || cy as usize >= self.map.height()
        {
            return (0.0, (1.0, 0.0));
        }
        // The cell's own value bounds the answer to within half a diagonal;
        // search exactly only nearby.
        let coarse = self.edt[self.map.index(cx as usize, cy as usize)];
        let reach = ((coarse + res) / res).ceil() as i64 + 1;
        let mut best = (f64::INFINITY, (1.0, 0.0));
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (nx, ny) = (cx + dx, cy + dy);
                if self.map.get(nx, ny) != Cell::Free {
                    let (px, py) = self.map.cell_center(nx, ny);
                    let d = (px - x).hypot(py - y);
                    if d < best.0 {
                        let dir = if d > 0.0 {
                            ((px - x) / d, (py - y) / d)
                        } else {
                            (1.0, 0.0)
                        };
                        best = (d, dir);
                    }
                }
            }
        }
        best
    }
}

impl SafetyPolicy {
    /// Whether the robot may mow, given the state it was in (`previous`)
    /// and the pose's uncertainty now.
    pub fn localization(&self, previous: Localization, u: &Uncertainty) -> Localization {
        match previous {
            Localization::Good
                if u.sigma_m > self.relocalize_above_m
                    || u.sigma_rad > self.relocalize_above_rad =>
            {
                Localization::Relocalize
            }
            Localization::Relocalize
                if u.sigma_m < self.resume_below_m && u.sigma_rad < self.resume_below_rad =>
            {
                Localization::Good
            }
            other => other,
        }
    }

    /// The clearance a point `s` metres into a move along heading `theta`
    /// needs, when the nearest obstacle lies in direction `towards` (a unit
    /// vector): only the spread of the true position in that direction
    /// counts.
    pub fn required_clearance(
        &self,
        u: &Uncertainty,
        s: f64,
        theta: f64,
        towards: (f64, f64),
    ) -> f64 {
        let (nx, ny) = towards;
        let across = (-theta.sin() * nx + theta.cos() * ny).abs();
        let swing = s.abs() * (u.sigma_rad + self.heading_execution_rad) * across;
        let pos = u.sigma_along(nx, ny);
        self.contact_clearance_m + self.sigmas * (pos * pos + swing * swing).sqrt()
    }

    /// Checks a forward (or, with a negative `distance_m`, backward) move
    /// of `distance_m` from the estimated pose `(x, y, theta)`.
    pub fn check_move(
        &self,
        map: &SafetyMap,
        pose: (f64, f64, f64),
        u: &Uncertainty,
        distance_m: f64,
    ) -> Result<(), Unsafe> {
        let (x, y, theta) = pose;
        if !(distance_m.is_finite() && x.is_finite() && y.is_finite() && theta.is_finite()) {
            return Err(Unsafe {
                at_m: 0.0,
                clearance_m: 0.0,
                required_m: f64::INFINITY,
            });
        }
        let n = (distance_m.abs() / STEP_M).ceil() as usize;
        let (c, s) = (theta.cos(), theta.sin());
        let start = map.clearance(x, y);
        // The start is where the robot already is; every point after it
        // must clear the need, or at least lie well clear of the start's
        // tightness (a move out of a tight spot is how the robot leaves it).
        for k in 1..=n {
            let along = distance_m * k as f64 / n as f64;
            let (px, py) = (x + along * c, y + along * s);
            let (have, towards) = map.nearest(px, py);
            let need = self.required_clearance(u, along, theta, towards);
            // Not enough clearance (a NaN counts as not enough).
            let short = !matches!(
                have.partial_cmp(&need),
                Some(std::cmp::Ordering::Greater | std::cmp::Ordering::Equal)
            );
            if short && have <= start + LEAVING_M {
                return Err(Unsafe {
                    at_m: along.abs(),
                    clearance_m: have,
                    required_m: need,
                });
            }
        }
        Ok(())
    }

    /// The longest part of a forward move of `distance_m` (at most that)
    /// that [`SafetyPolicy::check_move`] accepts, in steps of 2 cm; 0 when
    /// not even the first step is safe.
    pub fn safe_distance(
        &self,
        map: &SafetyMap,
        pose: (f64, f64, f64),
        u: &Uncertainty,
        distance_m: f64,
    ) -> f64 {
        let mut d = distance_m.abs();
        while d > 0.0 {
            if self
                .check_move(map, pose, u, d.copysign(distance_m))
                .is_ok()
            {
                return d.copysign(distance_m);
            }
            d = (d - STEP_M).max(0.0);
            if d < STEP_M {
                break;
            }
        }
        0.0
    }

    /// Whether a turn on the spot at `(x, y)` is safe: the body is a disk,
    /// so only the position's spread (towards the nearest obstacle) matters.
    pub fn check_turn(
        &self,
        map: &SafetyMap,
        x: f64,
        y: f64,
        u: &Uncertainty,
    ) -> Result<(), Unsafe> {
        let (have, (nx, ny)) = map.nearest(x, y);
        let need = self.contact_clearance_m + self.sigmas * u.sigma_along(nx, ny);
        if have
            .partial_cmp(&need)
            .is_none_or(|o| o == std::cmp::Ordering::Less)
        {
            return Err(Unsafe {
                at_m: 0.0,
                clearance_m: have,
                required_m: need,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 m x 2 m lawn with a wall along x = 2.0 .. 2.1.
    fn walled() -> SafetyMap {
        let mut m = GridMap::new(30, 20, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..20 {
            m.set(20, y, Cell::Occupied);
        }
        SafetyMap::new(&m)
    }

    fn cov(sigma_m: f64, sigma_rad: f64) -> Uncertainty {
        Uncertainty::round(sigma_m, sigma_rad)
    }

    #[test]
    fn clearance_is_to_the_nearest_blocked_centre() {
        let m = walled();
        assert!((m.clearance(1.55, 1.05) - 0.5).abs() < 1e-9);
        assert!((m.clearance(1.9, 1.05) - 0.15).abs() < 1e-9);
        // The map's edge counts: 0.5 m from the lower edge's outer ring (y = -0.05).
        assert!((m.clearance(0.55, 0.45) - 0.5).abs() < 1e-9);
        assert_eq!(m.clearance(-1.0, 1.0), 0.0);
        assert_eq!(m.clearance(f64::NAN, 1.0), 0.0);
    }

    #[test]
    fn a_move_towards_the_wall_stops_short_by_the_uncertainty() {
        let m = walled();
        let p = SafetyPolicy::default();
        let sure = cov(0.005, 0.005);
        // Driving east from x = 1.0 towards the wall centre line at 2.05:
        // contact at 2.05 - 0.095 = 1.955.
        assert!(p.check_move(&m, (1.5, 1.05, 0.0), &sure, 0.4).is_ok());
        let e = p.check_move(&m, (1.6, 1.05, 0.0), &sure, 0.4).unwrap_err();
        assert!(e.at_m > 0.3 && e.at_m < 0.4, "{e}");
        let safe = p.safe_distance(&m, (1.6, 1.05, 0.0), &sure, 0.4);
        assert!(safe > 0.3 && safe < e.at_m, "{safe}");
        // More uncertainty, shorter moves.
        let vague = cov(0.05, 0.02);
        assert!(p.safe_distance(&m, (1.6, 1.05, 0.0), &vague, 0.4) < safe - 0.05);
        // Backing away from the wall is fine even from a tight spot.
        assert!(p.check_move(&m, (1.93, 1.05, 0.0), &vague, -0.1).is_ok());
        assert!(p.check_move(&m, (1.93, 1.05, 0.0), &vague, 0.05).is_err());
    }

    #[test]
    fn a_move_along_the_wall_is_checked_for_its_drift() {
        let m = walled();
        let p = SafetyPolicy::default();
        // 13 cm from the wall's centres, driving north parallel to it: fine
        // when sure, refused when the heading is vague (the swing reaches it).
        let sure = cov(0.005, 0.002);
        assert!(p
            .check_move(&m, (1.92, 0.3, std::f64::consts::FRAC_PI_2), &sure, 0.4)
            .is_ok());
        let vague = cov(0.005, 0.06);
        assert!(p
            .check_move(&m, (1.92, 0.3, std::f64::consts::FRAC_PI_2), &vague, 0.4)
            .is_err());
        // Crabbing into it at 5 degrees is refused even when sure.
        assert!(p
            .check_move(
                &m,
                (1.92, 0.3, std::f64::consts::FRAC_PI_2 - 0.0873),
                &sure,
                0.4
            )
            .is_err());
    }

    #[test]
    fn only_the_spread_towards_the_obstacle_counts() {
        let m = walled();
        let p = SafetyPolicy::default();
        // Very unsure along the wall (north), sure across it (east).
        let along = Uncertainty::from_covariance(&[1e-4, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 1e-4]);
        let across =
            Uncertainty::from_covariance(&[0.04, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4]);
        let north = std::f64::consts::FRAC_PI_2;
        assert!(p.check_move(&m, (1.85, 0.5, north), &along, 0.4).is_ok());
        assert!(p.check_move(&m, (1.85, 0.5, north), &across, 0.4).is_err());
        assert!(p.check_turn(&m, 1.85, 0.5, &along).is_ok());
        assert!(p.check_turn(&m, 1.85, 0.5, &across).is_err());
        // A broken move is refused.
        assert!(p.check_move(&m, (1.0, 0.5, f64::NAN), &along, 0.4).is_err());
    }

    #[test]
    fn turns_need_the_position_spread_only() {
        let m = walled();
        let p = SafetyPolicy::default();
        assert!(p.check_turn(&m, 1.9, 1.0, &cov(0.01, 0.5)).is_ok());
        assert!(p.check_turn(&m, 1.9, 1.0, &cov(0.04, 0.0)).is_err());
    }

    #[test]
    fn relocalization_has_hysteresis() {
        let p = SafetyPolicy::default();
        let good = cov(0.02, 0.01);
        let between = cov(0.10, 0.01);
        let bad = cov(0.16, 0.01);
        let bad_heading = cov(0.02, 0.1);
        use Localization::*;
        assert_eq!(p.localization(Good, &between), Good);
        assert_eq!(p.localization(Good, &bad), Relocalize);
        assert_eq!(p.localization(Good, &bad_heading), Relocalize);
        assert_eq!(p.localization(Relocalize, &between), Relocalize);
        assert_eq!(p.localization(Relocalize, &good), Good);
    }

    #[test]
    fn uncertainty_takes_the_worst_axis_and_distrusts_garbage() {
        let u =
            Uncertainty::from_covariance(&[0.0004, 0.0, 0.0, 0.0, 0.0009, 0.0, 0.0, 0.0, 0.0001]);
        assert!((u.sigma_m - 0.03).abs() < 1e-12 && (u.sigma_rad - 0.01).abs() < 1e-12);
        // Correlated: the major axis of [[1, 1], [1, 1]] * 1e-4 has variance 2e-4.
        let u = Uncertainty::from_covariance(&[1e-4, 1e-4, 0.0, 1e-4, 1e-4, 0.0, 0.0, 0.0, 0.0]);
        assert!((u.sigma_m - 2e-4f64.sqrt()).abs() < 1e-12);
        let u = Uncertainty::from_covariance(&[f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]);
        assert!(u.sigma_m.is_infinite() && u.sigma_rad.is_infinite());
        let p = SafetyPolicy::default();
        assert_eq!(
            p.localization(Localization::Good, &u),
            Localization::Relocalize
        );
        assert!(p.check_turn(&walled(), 1.0, 1.0, &u).is_err());
    }
}
