//! `--kill SPEC`: which service to kill with SIGKILL, and when (sans-IO).
//!
//! `every=5s` kills a random service every 5 seconds;
//! `serial-gateway@30s,mapper@60s` kills those services at those times.
//! Every time has its unit, `ms`, `s` or `m`; a bare number is refused.
//! Times are wall-clock from the mission's start: processes die and are
//! restarted in real time whatever the simulation's speed.
//! The simulator is the robot's body, not a service of the brain: it is
//! never killed. `power@TIME` cuts the robot's power: every process of
//! the brain is killed at once, the board boots again, and the supervisor
//! forgets what it knew (a new supervisor comes up with the power).

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use tankerino_config::parse_duration_ms;

/// Services `--kill every=` chooses from: those of every mission.
pub const KILLABLE: [&str; 5] = [
    "serial-gateway",
    "localizer",
    "mapper",
    "planner",
    "web-gateway",
];

/// The target of `--kill power@TIME`: the power cut, not a service.
pub const POWER: &str = "power";

/// Whether `--kill NAME@TIME` may name the service: any of a mission's
/// services but the simulator (the MQTT gateway too, where it runs), and
/// not the camera service, which runs on the robot only.
pub fn killable_by_name(name: &str) -> bool {
    name != "simulator"
        && name != tankerino_camera::NODE_NAME
        && tankerino_ipc_types::SERVICE_NAMES.contains(&name)
}

/// A parsed kill schedule.
#[derive(Clone, Debug, PartialEq)]
pub enum KillSpec {
    /// A random service every this many milliseconds.
    Every(u64),
    /// These services at these times (ms), in time order.
    At(Vec<(String, u64)>),
}

impl KillSpec {
    /// Parses a spec.
    pub fn parse(spec: &str) -> Result<KillSpec, String> {
        if let Some(p) = spec.strip_prefix("every=") {
            let ms = parse_duration_ms(p)?;
            if ms == 0 {
                return Err("--kill every= needs a period over 0".into());
            }
            return Ok(KillSpec::Every(ms));
        }
        let mut at = Vec::new();
        for part in spec.split(',').filter(|p| !p.trim().is_empty()) {
            let (name, t) = part
                .split_once('@')
                .ok_or_else(|| format!("`{part}`: expected SERVICE@TIME or every=PERIOD"))?;
            let name = name.trim();
            if name != POWER && !killable_by_name(name) {
                return Err(format!(
                    "`{name}` cannot be killed; one of: {}, or {POWER} (a power cut)",
                    tankerino_ipc_types::SERVICE_NAMES
                        .iter()
                        .copied()
                        .filter(|n| killable_by_name(n))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            at.push((name.to_string(), parse_duration_ms(t)?));
        }
        if at.is_empty() {
            return Err("--kill needs SERVICE@TIME[,...] or every=PERIOD".into());
        }
        at.sort_by_key(|(_, t)| *t);
        Ok(KillSpec::At(at))
    }
}

/// Decides the kills as simulated time passes.
pub struct KillSchedule {
    spec: KillSpec,
    next: usize,
    next_at: u64,
    rng: SmallRng,
}

impl KillSchedule {
    /// A schedule for `spec`, choosing random targets from `seed`.
    pub fn new(spec: KillSpec, seed: u64) -> Self {
        let next_at = match &spec {
            KillSpec::Every(ms) => *ms,
            KillSpec::At(v) => v.first().map_or(u64::MAX, |(_, t)| *t),
        };
        Self {
            spec,
            next: 0,
            next_at,
            rng: SmallRng::seed_from_u64(seed ^ 0x6b69_6c6c),
        }
    }

    /// When the next kill is due (the time `due` takes), if any is left.
    pub fn next_at(&self) -> Option<u64> {
        (self.next_at != u64::MAX).then_some(self.next_at)
    }

    /// Whether the schedule cuts the power at some time.
    pub fn cuts_power(&self) -> bool {
        matches!(&self.spec, KillSpec::At(v) if v.iter().any(|(n, _)| n == POWER))
    }

    /// The services due to be killed by simulated time `now_ms`.
    pub fn due(&mut self, now_ms: u64) -> Vec<String> {
        let mut out = Vec::new();
        while now_ms >= self.next_at {
            match &self.spec {
                KillSpec::Every(ms) => {
                    out.push(KILLABLE[self.rng.random_range(0..KILLABLE.len())].to_string());
                    self.next_at += ms;
                }
                KillSpec::At(v) => {
                    out.push(v[self.next].0.clone());
                    self.next += 1;
                    self.next_at = v.get(self.next).map_or(u64::MAX, |(_, t)| *t);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_forms_and_refuses_bad_ones() {
        assert_eq!(KillSpec::parse("every=5s"), Ok(KillSpec::Every(5000)));
        assert_eq!(
            KillSpec::parse("mapper@60s,serial-gateway@30s"),
            Ok(KillSpec::At(vec![
                ("serial-gateway".into(), 30_000),
                ("mapper".into(), 60_000)
            ]))
        );
        assert!(KillSpec::parse("simulator@1s").is_err());
        // The camera service runs on the robot only, never in a simulation.
        assert!(KillSpec::parse("camera@1s").is_err());
        assert_eq!(
            KillSpec::parse("power@20s"),
            Ok(KillSpec::At(vec![(POWER.into(), 20_000)]))
        );
        assert!(KillSpec::parse("every=0s").is_err());
        assert!(KillSpec::parse("mapper").is_err());
        assert!(KillSpec::parse("mapper@soon").is_err());
    }

    #[test]
    fn times_need_a_unit() {
        assert_eq!(KillSpec::parse("every=500ms"), Ok(KillSpec::Every(500)));
        assert_eq!(KillSpec::parse("every=2m"), Ok(KillSpec::Every(120_000)));
        for bare in ["every=5", "mapper@30", "mapper@30s,planner@60"] {
            let e = KillSpec::parse(bare).unwrap_err();
            assert!(
                e.contains("unit") && e.contains("ms") && e.contains('s'),
                "{bare}: {e}"
            );
        }
    }

    #[test]
    fn schedule_fires_on_time() {
        let mut s = KillSchedule::new(KillSpec::parse("planner@2s,mapper@1s").unwrap(), 1);
        assert!(s.due(999).is_empty());
        assert_eq!(s.due(1000), ["mapper"]);
        assert_eq!(s.due(5000), ["planner"]);
        assert!(s.due(1_000_000).is_empty());
        let mut e = KillSchedule::new(KillSpec::Every(1000), 1);
        assert_eq!(e.due(3500).len(), 3);
        assert!(e.due(3600).is_empty());
    }
}
