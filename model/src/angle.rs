//! Angles in radians: headings and bearings wrapped into one turn, as the
//! world frame has them (REP 103: counter-clockwise from east).

use std::f64::consts::{PI, TAU};

/// `a` wrapped into `(-π, π]`: the same direction, as a heading or as the
/// signed smallest turn (`wrap(b - a)` turns from `a` to `b`). `-π` wraps to
/// `π`; a value that is not finite stays not finite.
pub fn wrap(a: f64) -> f64 {
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI {
        r + TAU
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// Whether `a` and `b` differ by a whole number of turns.
    fn same_direction(a: f64, b: f64) -> bool {
        let turns = (a - b) / TAU;
        (turns - turns.round()).abs() < 1e-9
    }

    #[test]
    fn the_range_is_minus_pi_exclusive_to_pi_inclusive() {
        assert_eq!(wrap(PI), PI);
        assert_eq!(wrap(-PI), PI);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-3.0 * PI) - PI).abs() < 1e-12);
        assert_eq!(wrap(0.0), 0.0);
        assert!((wrap(-FRAC_PI_2) + FRAC_PI_2).abs() < 1e-12);
        assert!((wrap(7.0) - (7.0 - TAU)).abs() < 1e-12);
        assert!((wrap(-7.0) - (TAU - 7.0)).abs() < 1e-12);
        // Just past either end comes back in at the other.
        assert!((wrap(PI + 1e-9) - (-PI + 1e-9)).abs() < 1e-12);
        assert!((wrap(-PI + 1e-9) - (-PI + 1e-9)).abs() < 1e-12);
    }

    #[test]
    fn wrapping_keeps_the_direction() {
        for a in [-100.0, -10.0, -3.2, -1.0, 0.0, 0.5, 3.0, 3.2, 10.0, 1e6] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(same_direction(w, a), "{a} -> {w}");
        }
    }

    #[test]
    fn the_smallest_turn_between_two_headings() {
        // From just below +pi to just above -pi is a small left turn.
        let d = wrap((-PI + 0.1) - (PI - 0.1));
        assert!((d - 0.2).abs() < 1e-12, "{d}");
        assert!((wrap(0.1 - 6.2) - (0.1 - 6.2 + TAU)).abs() < 1e-12);
    }

    #[test]
    fn not_finite_stays_not_finite() {
        assert!(wrap(f64::NAN).is_nan());
        assert!(!wrap(f64::INFINITY).is_finite());
    }
}
