//! From path points to robot moves (the thesis's CarrotCasing).
//!
//! The robot turns on the spot and drives straight. To reach a target point
//! from a pose it turns by the shortest angle towards the target (turns
//! under [`MIN_TURN_RAD`] are skipped), then drives the distance in steps of
//! at most [`MAX_STEP_M`]: the thesis found that short steps keep uneven
//! ground from pulling the robot off its line, and each step ends with a
//! fresh pose to correct from.
//!
//! Poses follow ROS REP 103: x right, y up, metres; `theta` counter-clockwise
//! from the x axis, radians. A positive turn is to the left.
//!
//! This is the one converter from paths to moves, for every planner:
//! [`path_to_moves`]. Where a planner wants the robot to drive curves, its
//! path holds them as arcs cut into short chords ([`fillet`] turns corners
//! into arcs of a given radius), and the converter drives each chord as a
//! small turn and a short step: the robot turns on the spot between
//! straight moves.

use serde::{Deserialize, Serialize};
use tankerino_model::angle::wrap;

/// The longest single forward move, metres.
pub const MAX_STEP_M: f64 = 0.40;

/// Turns smaller than this (about one degree) are not made, radians.
pub const MIN_TURN_RAD: f64 = std::f64::consts::PI / 180.0;

/// Targets nearer than this are already reached, metres.
pub const MIN_DISTANCE_M: f64 = 1e-3;

/// One motion of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Move {
    /// Turn on the spot; positive is left (counter-clockwise), radians in
    /// `(-pi, pi]`.
    Turn {
        /// The angle to turn, radians.
        angle_rad: f64,
    },
    /// Drive straight ahead, metres (positive, at most [`MAX_STEP_M`]).
    Forward {
        /// The distance to drive, metres.
        distance_m: f64,
    },
}

/// Where the robot is and which way it faces.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from the x axis.
    pub theta: f64,
}

impl Pose {
    /// The pose at `(x, y)` facing `theta`.
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// The pose after making `m` exactly.
    pub fn after(self, m: Move) -> Pose {
        match m {
            Move::Turn { angle_rad } => Pose {
                theta: wrap(self.theta + angle_rad),
                ..self
            },
            Move::Forward { distance_m } => Pose {
                x: self.x + distance_m * self.theta.cos(),
                y: self.y + distance_m * self.theta.sin(),
                ..self
            },
        }
    }
}

/// The moves that take the robot from `pose` to the point `target`, and the
/// pose they end in (at `target`, give or take a skipped small turn). No
/// moves when the target is within [`MIN_DISTANCE_M`]; nothing for
/// non-finite input.
pub fn moves_to(pose: Pose, target: (f64, f64)) -> (Vec<Move>, Pose) {
    let mut out = Vec::new();
    let (dx, dy) = (target.0 - pose.x, target.1 - pose.y);
    let distance = dx.hypot(dy);
    if !(distance.is_finite() && pose.theta.is_finite()) || distance < MIN_DISTANCE_M {
        return (out, pose);
    }
    let mut now = pose;
    let turn = wrap(dy.atan2(dx) - pose.theta);
    if turn.abs() >= MIN_TURN_RAD {
        let m = Move::Turn { angle_rad: turn };
        out.push(m);
        now = now.after(m);
    }
    let mut left = distance;
    while left > MIN_DISTANCE_M {
        let step = left.min(MAX_STEP_M);
        let m = Move::Forward { distance_m: step };
        out.push(m);
        now = now.after(m);
        left -= step;
    }
    (out, now)
}

/// The moves that drive a whole path from `start`: [`moves_to`] each point
/// in turn, each from the pose the previous moves ended in.
pub fn path_to_moves(start: Pose, path: &[(f64, f64)]) -> Vec<Move> {
    let mut pose = start;
    let mut out = Vec::new();
    for &p in path {
        let (moves, next) = moves_to(pose, p);
        out.extend(moves);
        pose = next;
    }
    out
}

/// The largest turn of one chord of an arc, radians (15 degrees).
pub const ARC_STEP_RAD: f64 = std::f64::consts::PI / 12.0;

/// Replaces each corner of `path` by a circular arc of `radius` metres
/// tangent to both of its legs (the Dubins curve between the legs' poses),
/// cut into chords that turn at most [`ARC_STEP_RAD`] each. A corner keeps
/// its point when the arc would need more than half of a leg (then with a
/// radius as small as a third of `radius`), when it reverses the path, or
/// when `is_clear` refuses one of the arc's chords (or the legs to it).
/// Non-finite or non-positive radii leave the path as it is.
pub fn fillet(
    path: &[(f64, f64)],
    radius: f64,
    is_clear: impl Fn((f64, f64), (f64, f64)) -> bool,
) -> Vec<(f64, f64)> {
    let n = path.len();
    if n < 3 || !(radius.is_finite() && radius > 0.0) {
        return path.to_vec();
    }
    let mut out: Vec<(f64, f64)> = vec![path[0]];
    for k in 1..n - 1 {
        let (a, b, c) = (path[k - 1], path[k], path[k + 1]);
        let (l1, l2) = (dist(a, b), dist(b, c));
        if l1 < 1e-9 || l2 < 1e-9 {
            out.push(b);
            continue;
        }
        let u1 = ((b.0 - a.0) / l1, (b.1 - a.1) / l1);
        let u2 = ((c.0 - b.0) / l2, (c.1 - b.1) / l2);
        let cross = u1.0 * u2.1 - u1.1 * u2.0;
        let dot = (u1.0 * u2.0 + u1.1 * u2.1).clamp(-1.0, 1.0);
        let phi = cross.atan2(dot);
        if phi.abs() < MIN_TURN_RAD || phi.abs() > std::f64::consts::PI - 1e-3 {
            out.push(b);
            continue;
        }
        // Tangent length; at most half of each leg, so neighbours fit too.
        let tan = (phi.abs() / 2.0).tan();
        let room = l1.min(l2) / 2.0;
        let rho = radius.min(room / tan);
        if rho < radius / 3.0 {
            out.push(b);
            continue;
        }
        let t = rho * tan;
        let p1 = (b.0 - u1.0 * t, b.1 - u1.1 * t);
        let p2 = (b.0 + u2.0 * t, b.1 + u2.1 * t);
        // Centre on the inside of the turn.
        let side = phi.signum();
        let o = (p1.0 - side * u1.1 * rho, p1.1 + side * u1.0 * rho);
        let steps = ((phi.abs() / ARC_STEP_RAD).ceil() as usize).max(1);
        let a0 = (p1.1 - o.1).atan2(p1.0 - o.0);
        let mut arc = Vec::with_capacity(steps + 1);
        for i in 0..=steps {
            let ang = a0 + phi * i as f64 / steps as f64;
            arc.push((o.0 + rho * ang.cos(), o.1 + rho * ang.sin()));
        }
        arc[steps] = p2;
        let last = out[out.len() - 1];
        let ok =
            is_clear(last, p1) && arc.windows(2).all(|w| is_clear(w[0], w[1])) && is_clear(p2, c);
        if ok {
            out.push(p1);
            out.extend_from_slice(&arc[1..]);
        } else {
            out.push(b);
        }
    }
    out.push(path[n - 1]);
    out
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((b.0 - a.0) * (b.0 - a.0) + (b.1 - a.1) * (b.1 - a.1)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn forwards(moves: &[Move]) -> Vec<f64> {
        moves
            .iter()
            .filter_map(|m| match m {
                Move::Forward { distance_m } => Some(*distance_m),
                Move::Turn { .. } => None,
            })
            .collect()
    }

    #[test]
    fn splits_a_metre_into_steps_of_at_most_40_cm() {
        let (moves, end) = moves_to(Pose::new(0.0, 0.0, 0.0), (1.0, 0.0));
        let f = forwards(&moves);
        assert_eq!(moves.len(), 3, "no turn needed: {moves:?}");
        assert_eq!(f.len(), 3);
        assert!(
            (f[0] - 0.4).abs() < 1e-12 && (f[1] - 0.4).abs() < 1e-12 && (f[2] - 0.2).abs() < 1e-9
        );
        assert!((end.x - 1.0).abs() < 1e-9 && end.y.abs() < 1e-12);
        let (moves, _) = moves_to(Pose::new(0.0, 0.0, 0.0), (0.8, 0.0));
        assert_eq!(forwards(&moves).len(), 2);
    }

    #[test]
    fn turns_the_short_way() {
        // Facing +x, target behind on the right: turn right (negative).
        let (moves, end) = moves_to(Pose::new(0.0, 0.0, 0.0), (-1.0, -0.1));
        match moves[0] {
            Move::Turn { angle_rad } => assert!(
                (angle_rad - (-PI + 0.1f64.atan())).abs() < 1e-9,
                "{angle_rad}"
            ),
            m @ Move::Forward { .. } => panic!("{m:?}"),
        }
        assert!((end.x + 1.0).abs() < 1e-9 && (end.y + 0.1).abs() < 1e-9);
        // Facing -y (theta = -pi/2 ... written as 3pi/2), target to the +x: turn left.
        let (moves, _) = moves_to(Pose::new(0.0, 0.0, 1.5 * PI), (1.0, 0.0));
        assert_eq!(
            moves[0],
            Move::Turn {
                angle_rad: wrap(FRAC_PI_2)
            }
        );
    }

    #[test]
    fn skips_tiny_turns_and_tiny_moves() {
        let (moves, _) = moves_to(Pose::new(0.0, 0.0, 0.0), (1.0, 0.01));
        assert!(matches!(moves[0], Move::Forward { .. }), "{moves:?}");
        let (moves, end) = moves_to(Pose::new(2.0, 3.0, 1.0), (2.0, 3.0));
        assert!(moves.is_empty());
        assert_eq!(end, Pose::new(2.0, 3.0, 1.0));
        assert!(moves_to(Pose::new(0.0, 0.0, 0.0), (f64::NAN, 1.0))
            .0
            .is_empty());
    }

    #[test]
    fn a_square_path_is_four_sides_and_three_left_turns() {
        let path = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.5), (0.0, 0.5), (0.0, 0.0)];
        let moves = path_to_moves(Pose::new(0.0, 0.0, 0.0), &path);
        let turns: Vec<f64> = moves
            .iter()
            .filter_map(|m| match m {
                Move::Turn { angle_rad } => Some(*angle_rad),
                Move::Forward { .. } => None,
            })
            .collect();
        assert_eq!(turns.len(), 3);
        assert!(
            turns.iter().all(|t| (t - FRAC_PI_2).abs() < 1e-9),
            "{turns:?}"
        );
        let f = forwards(&moves);
        assert_eq!(f.len(), 8, "each 0.5 m side is 0.4 + 0.1: {f:?}");
        let end = moves
            .iter()
            .fold(Pose::new(0.0, 0.0, 0.0), |p, m| p.after(*m));
        assert!(end.x.abs() < 1e-9 && end.y.abs() < 1e-9);
    }

    #[test]
    fn fillets_round_corners_where_clear() {
        // Up a column, across, down the next: a half circle of radius 0.1.
        let path = [(0.0, 0.0), (0.0, 1.0), (0.2, 1.0), (0.2, 0.0)];
        let out = fillet(&path, 0.1, |_, _| true);
        assert!(out.len() > 6, "{out:?}");
        let (_, turns) = crate::metrics::turning(&out);
        assert_eq!(turns, 1);
        let top = out.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        assert!(
            (top - 1.0).abs() < 1e-9,
            "the arc stays under the corner: {top}"
        );
        // Nothing changes where the arc is refused, for a reversal or a
        // straight line.
        assert_eq!(fillet(&path, 0.1, |_, _| false), path.to_vec());
        let back = [(0.0, 0.0), (1.0, 0.0), (0.0, 0.0)];
        assert_eq!(fillet(&back, 0.1, |_, _| true), back.to_vec());
        assert_eq!(fillet(&path, f64::NAN, |_, _| true), path.to_vec());
        // Moves drive every chord: turns of at most 15 degrees on the arc.
        let moves = path_to_moves(Pose::new(0.0, 0.0, FRAC_PI_2), &out);
        assert!(moves.iter().all(|m| match m {
            Move::Turn { angle_rad } => angle_rad.abs() <= ARC_STEP_RAD + 1e-9,
            Move::Forward { distance_m } => *distance_m <= MAX_STEP_M + 1e-12,
        }));
    }
}
