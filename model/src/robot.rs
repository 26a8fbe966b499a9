//! Facts about the robot's device that the firmware and the host side
//! both rely on. This module needs no standard library: the firmware core
//! uses it.

/// Period of the device's sensor reports, milliseconds (20 Hz): the
/// firmware's default, and what the mapper expects when it counts the
/// reports that never arrived.
pub const REPORT_PERIOD_MS: u64 = 50;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_come_at_20_hz() {
        assert_eq!(1000 / REPORT_PERIOD_MS, 20);
    }
}
