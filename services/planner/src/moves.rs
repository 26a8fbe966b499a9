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
//! into arcs; [`dubins`] joins two poses by the shortest curve of a given
//! radius), and the converter drives each chord as a small turn and a
//! short step: the robot turns on the spot between straight moves.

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

/// [`path_to_moves`] after [`fillet`]: the corners of `path` driven as arcs
/// of `radius` metres where `is_clear` accepts every chord of the arc.
pub fn smooth_moves(
    start: Pose,
    path: &[(f64, f64)],
    radius: f64,
    is_clear: impl Fn((f64, f64), (f64, f64)) -> bool,
) -> Vec<Move> {
    path_to_moves(start, &fillet(path, radius, is_clear))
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

/// Dubins paths: the shortest curve from one pose to another for a vehicle
/// that drives forwards and turns no tighter than a given radius; a left
/// arc, a straight or right arc, and a last arc (six words: LSL, RSR, LSR,
/// RSL, RLR, LRL).
pub mod dubins {
    use super::Pose;
    use std::f64::consts::PI;
    use tankerino_model::angle::wrap;

    /// One piece of a Dubins path.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Piece {
        /// An arc to the left (counter-clockwise).
        Left,
        /// Straight ahead.
        Straight,
        /// An arc to the right.
        Right,
    }

    /// A Dubins path: three pieces and their lengths in radii.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct DubinsPath {
        /// Where it starts.
        pub start: Pose,
        /// The turning radius, metres.
        pub radius: f64,
        /// The three pieces.
        pub word: [Piece; 3],
        /// Their lengths, in radii (an arc's angle in radians).
        pub lengths: [f64; 3],
    }

    fn mod2pi(a: f64) -> f64 {
        a.rem_euclid(2.0 * PI)
    }

    /// The pose after driving `len` radii of `piece` of radius `rho` from `q`.
    fn advance(q: Pose, piece: Piece, len: f64, rho: f64) -> Pose {
        match piece {
            Piece::Straight => Pose::new(
                q.x + rho * len * q.theta.cos(),
                q.y + rho * len * q.theta.sin(),
                q.theta,
            ),
            Piece::Left => Pose::new(
                q.x + rho * ((q.theta + len).sin() - q.theta.sin()),
                q.y + rho * (q.theta.cos() - (q.theta + len).cos()),
                wrap(q.theta + len),
            ),
            Piece::Right => Pose::new(
                q.x + rho * (q.theta.sin() - (q.theta - len).sin()),
                q.y + rho * ((q.theta - len).cos() - q.theta.cos()),
                wrap(q.theta - len),
            ),
        }
    }

    impl DubinsPath {
        /// Total length, metres.
        pub fn length(&self) -> f64 {
            self.lengths.iter().sum::<f64>() * self.radius
        }

        /// The pose at the end.
        pub fn end(&self) -> Pose {
            let mut q = self.start;
            for k in 0..3 {
                q = advance(q, self.word[k], self.lengths[k], self.radius);
            }
            q
        }

        /// Points along the path: its start, then every piece cut into
        /// chords that turn at most `max_turn` radians (straights whole).
        pub fn points(&self, max_turn: f64) -> Vec<(f64, f64)> {
            let max_turn = if max_turn > 1e-3 { max_turn } else { 1e-3 };
            let mut q = self.start;
            let mut out = vec![(q.x, q.y)];
            for k in 0..3 {
                let (piece, len) = (self.word[k], self.lengths[k]);
                if len <= 1e-12 {
                    continue;
                }
                let steps = match piece {
                    Piece::Straight => 1,
                    _ => ((len / max_turn).ceil() as usize).max(1),
                };
                for i in 1..=steps {
                    let p = advance(q, piece, len * i as f64 / steps as f64, self.radius);
                    out.push((p.x, p.y));
                }
                q = advance(q, piece, len, self.radius);
            }
            out
        }
    }

    /// The shortest Dubins path from `q0` to `q1` with turning radius
    /// `radius` metres; `None` for a radius that is not positive or input
    /// that is not finite.
    pub fn shortest(q0: Pose, q1: Pose, radius: f64) -> Option<DubinsPath> {
        use Piece::{Left as L, Right as R, Straight as S};
        let finite = [q0.x, q0.y, q0.theta, q1.x, q1.y, q1.theta, radius];
        if !(finite.iter().all(|v| v.is_finite()) && radius > 0.0) {
            return None;
        }
        let (dx, dy) = (q1.x - q0.x, q1.y - q0.y);
        let d = (dx * dx + dy * dy).sqrt() / radius;
        let th = if d > 0.0 { mod2pi(dy.atan2(dx)) } else { 0.0 };
        let (a, b) = (mod2pi(q0.theta - th), mod2pi(q1.theta - th));
        let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
        let cab = (a - b).cos();
        let mut cands: Vec<([Piece; 3], [f64; 3])> = Vec::new();
        // LSL
        let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
        if p2 >= 0.0 {
            let tmp = (cb - ca).atan2(d + sa - sb);
            cands.push(([L, S, L], [mod2pi(tmp - a), p2.sqrt(), mod2pi(b - tmp)]));
        }
        // RSR
        let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
        if p2 >= 0.0 {
            let tmp = (ca - cb).atan2(d - sa + sb);
            cands.push(([R, S, R], [mod2pi(a - tmp), p2.sqrt(), mod2pi(tmp - b)]));
        }
        // LSR
        let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
        if p2 >= 0.0 {
            let p = p2.sqrt();
            let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
            cands.push(([L, S, R], [mod2pi(tmp - a), p, mod2pi(tmp - mod2pi(b))]));
        }
        // RSL
        let p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb);
        if p2 >= 0.0 {
            let p = p2.sqrt();
            let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
            cands.push(([R, S, L], [mod2pi(a - tmp), p, mod2pi(b - tmp)]));
        }
        // RLR
        let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
        if tmp.abs() <= 1.0 {
            let p = mod2pi(2.0 * PI - tmp.acos());
            let t = mod2pi(a - (ca - cb).atan2(d - sa + sb) + p / 2.0);
            cands.push(([R, L, R], [t, p, mod2pi(a - b - t + p)]));
        }
        // LRL
        let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
        if tmp.abs() <= 1.0 {
            let p = mod2pi(2.0 * PI - tmp.acos());
            let t = mod2pi(-a - (ca - cb).atan2(d + sa - sb) + p / 2.0);
            cands.push(([L, R, L], [t, p, mod2pi(mod2pi(b) - a - t + p)]));
        }
        // Keep only candidates that really end at q1 (guards every formula),
        // and take the shortest.
        let tol = 1e-6 * (1.0 + d) * radius.max(1.0);
        cands
            .into_iter()
            .map(|(word, lengths)| DubinsPath {
                start: q0,
                radius,
                word,
                lengths,
            })
            .filter(|p| {
                let e = p.end();
                (e.x - q1.x).abs() <= tol
                    && (e.y - q1.y).abs() <= tol
                    && wrap(e.theta - q1.theta).abs() <= 1e-6
            })
            .min_by(|x, y| x.length().total_cmp(&y.length()))
    }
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
            m => panic!("{m:?}"),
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
    fn dubins_paths_end_where_asked_and_are_shortest() {
        let r = 0.5;
        // Straight ahead: a straight line.
        let p = dubins::shortest(Pose::new(0.0, 0.0, 0.0), Pose::new(3.0, 0.0, 0.0), r).unwrap();
        assert!((p.length() - 3.0).abs() < 1e-9, "{p:?}");
        // A U-turn to a pose one diameter to the left: a half circle.
        let p = dubins::shortest(Pose::new(0.0, 0.0, 0.0), Pose::new(0.0, 1.0, PI), r).unwrap();
        assert!((p.length() - PI * r).abs() < 1e-6, "{p:?}");
        // Every word is found somewhere: random poses always get a path
        // that ends there and is no longer than going round a circle and a
        // straight between them.
        let mut seed = 99u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            let q0 = Pose::new(next() * 4.0 - 2.0, next() * 4.0 - 2.0, next() * 2.0 * PI);
            let q1 = Pose::new(next() * 4.0 - 2.0, next() * 4.0 - 2.0, next() * 2.0 * PI);
            let p = dubins::shortest(q0, q1, r).expect("a Dubins path always exists");
            let e = p.end();
            assert!((e.x - q1.x).abs() < 1e-6 && (e.y - q1.y).abs() < 1e-6);
            let crow = (q1.x - q0.x).hypot(q1.y - q0.y);
            assert!(p.length() + 1e-9 >= crow);
            assert!(p.length() <= crow + 4.0 * PI * r + 1e-6, "{p:?}");
            let pts = p.points(PI / 12.0);
            let last = pts[pts.len() - 1];
            assert!((last.0 - q1.x).abs() < 1e-6 && (last.1 - q1.y).abs() < 1e-6);
        }
        assert!(
            dubins::shortest(Pose::new(0.0, 0.0, 0.0), Pose::new(1.0, 0.0, 0.0), 0.0).is_none()
        );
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
        let moves = smooth_moves(Pose::new(0.0, 0.0, FRAC_PI_2), &path, 0.1, |_, _| true);
        assert!(moves.iter().all(|m| match m {
            Move::Turn { angle_rad } => angle_rad.abs() <= ARC_STEP_RAD + 1e-9,
            Move::Forward { distance_m } => *distance_m <= MAX_STEP_M + 1e-12,
        }));
    }
}
