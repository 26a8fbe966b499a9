//! The mission's clock: milliseconds of mission time since the mission
//! started, the same in every process of the mission and across their
//! restarts. Mission time runs `speed` times the wall clock from the
//! mission's epoch, the wall-clock instant the supervisor wrote into the
//! configuration; the simulator paces its simulated time by it and the
//! planner reads the mower's day (the schedule's minute, the dry time) from
//! it, so the two agree on when a window opens whenever each started.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Milliseconds since the UNIX epoch of the wall clock at `t`.
pub fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The mission's clock (see the module's doc).
#[derive(Clone, Copy, Debug)]
pub struct MissionClock {
    epoch: SystemTime,
    speed: f64,
}

impl MissionClock {
    /// The clock of a mission that started at `epoch_unix_ms` (now when
    /// `None`, as for a configuration written before the epoch was kept)
    /// whose time runs `speed` times the wall clock.
    pub fn new(epoch_unix_ms: Option<u64>, speed: f64) -> Self {
        let epoch =
            epoch_unix_ms.map_or_else(SystemTime::now, |ms| UNIX_EPOCH + Duration::from_millis(ms));
        Self {
            epoch,
            speed: speed.max(0.01),
        }
    }

    /// Mission ms at the wall-clock instant `wall` (0 before the epoch).
    pub fn at(&self, wall: SystemTime) -> u64 {
        let since = wall.duration_since(self.epoch).unwrap_or_default();
        (since.as_secs_f64() * 1000.0 * self.speed) as u64
    }

    /// Mission ms now.
    pub fn now_ms(&self) -> u64 {
        self.at(SystemTime::now())
    }

    /// The wall time from `wall` until mission time `t_ms` (zero once it
    /// has passed).
    pub fn wall_until_from(&self, wall: SystemTime, t_ms: u64) -> Duration {
        let due = self.epoch + Duration::from_secs_f64(t_ms as f64 / 1000.0 / self.speed);
        due.duration_since(wall).unwrap_or_default()
    }

    /// The wall time from now until mission time `t_ms`.
    pub fn wall_until(&self, t_ms: u64) -> Duration {
        self.wall_until_from(SystemTime::now(), t_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mission_time_runs_speed_times_the_wall_clock_from_the_epoch() {
        let c = MissionClock::new(Some(1_000_000), 20.0);
        let epoch = UNIX_EPOCH + Duration::from_millis(1_000_000);
        assert_eq!(c.at(epoch - Duration::from_secs(1)), 0);
        assert_eq!(c.at(epoch + Duration::from_millis(500)), 10_000);
        // A process that starts later reads the same time.
        let later = MissionClock::new(Some(unix_ms(epoch)), 20.0);
        assert_eq!(later.at(epoch + Duration::from_secs(3)), 60_000);
        assert_eq!(
            c.wall_until_from(epoch + Duration::from_millis(500), 30_000),
            Duration::from_secs(1)
        );
        assert_eq!(
            c.wall_until_from(epoch + Duration::from_secs(9), 30_000),
            Duration::ZERO
        );
    }
}
