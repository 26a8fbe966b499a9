//! The `--faults SPEC` of `tankerino sim`: which faults the simulator's
//! serial line injects, each direction a [`FaultyLine`] of
//! `tankerino_model::line_faults` between the pty and the firmware core,
//! and when the board resets.
//!
//! SPEC is a comma-separated list of `KEY=VALUE`; a key applies to both
//! directions, or to one with the prefix `to_robot.` or `to_host.`:
//! `drop=P`, `corrupt=P` (per frame: one to three bit flips), `dup=P`,
//! `reorder=P`, `delay_ms=A..B` (uniform extra delay per frame),
//! `split=P` (a frame is let out in two parts one control period apart),
//! `stray=P` (per frame: garbage bytes before it). `reset@T` (e.g.
//! `reset@30s`) resets the board at simulated time T; it may repeat.
//! `lift@T+D` (e.g. `lift@40s+2s`) lifts the mower off its wheels at T for
//! D; it may repeat.
//! T has its unit, `ms`, `s` or `m`; the delays of `delay_ms` are plain
//! numbers of milliseconds, the unit being in the key's name.

use tankerino_model::line_faults::LineFaults;
// The simulator's shell builds its two lines beside the spec.
pub(crate) use tankerino_model::line_faults::{FaultyLine, BAUD};

/// A parsed `--faults` spec.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultSpec {
    /// Faults on bytes from the host to the robot.
    pub to_robot: LineFaults,
    /// Faults on bytes from the robot to the host.
    pub to_host: LineFaults,
    /// Simulated times (ms) at which the board resets, ascending.
    pub resets_ms: Vec<u64>,
    /// When the mower is lifted and for how long, in order.
    pub lifts: Vec<tankerino_config::day::Shower>,
}

/// A point in time such as `30s`: the unit is required.
fn parse_time_ms(s: &str) -> Result<u64, String> {
    tankerino_config::parse_duration_ms(s).map_err(|e| format!("reset@{}: {e}", s.trim()))
}

/// One bound of `delay_ms=A..B`: a whole number of milliseconds.
fn parse_delay_ms(key: &str, value: &str, bound: &str) -> Result<u64, String> {
    bound.trim().parse().map_err(|_| {
        format!(
            "{key}={value}: `{}` is not a whole number of milliseconds (e.g. {key}=0..50)",
            bound.trim()
        )
    })
}

fn parse_p(key: &str, v: &str) -> Result<f64, String> {
    let p: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{key}={v}: not a probability"))?;
    if !(0.0..=1.0).contains(&p) {
        return Err(format!("{key}={v}: a probability is between 0 and 1"));
    }
    Ok(p)
}

impl FaultSpec {
    /// Parses SPEC; an empty spec injects nothing.
    pub fn parse(spec: &str) -> Result<FaultSpec, String> {
        let mut out = FaultSpec::default();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            if let Some(t) = item.strip_prefix("reset@") {
                out.resets_ms.push(parse_time_ms(t)?);
                continue;
            }
            if item.starts_with("lift@") {
                out.lifts
                    .extend(tankerino_config::day::parse_spans(item, "lift")?);
                continue;
            }
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| format!("`{item}`: expected KEY=VALUE or reset@TIME"))?;
            let (dirs, name): (&[bool], &str) = if let Some(k) = key.strip_prefix("to_robot.") {
                (&[true], k)
            } else if let Some(k) = key.strip_prefix("to_host.") {
                (&[false], k)
            } else {
                (&[true, false], key)
            };
            for &to_robot in dirs {
                let line = if to_robot {
                    &mut out.to_robot
                } else {
                    &mut out.to_host
                };
                match name {
                    "drop" => line.drop = parse_p(key, value)?,
                    "corrupt" => line.corrupt = parse_p(key, value)?,
                    "dup" => line.dup = parse_p(key, value)?,
                    "reorder" => line.reorder = parse_p(key, value)?,
                    "split" => line.split = parse_p(key, value)?,
                    "stray" => line.stray = parse_p(key, value)?,
                    "delay_ms" => {
                        let (a, b) = value.split_once("..").unwrap_or((value, value));
                        let (a, b) = (
                            parse_delay_ms(key, value, a)?,
                            parse_delay_ms(key, value, b)?,
                        );
                        if a > b || b > 60_000 {
                            return Err(format!(
                                "{key}={value}: expected A..B with A <= B <= 60000"
                            ));
                        }
                        line.delay_ms = (a, b);
                    }
                    other => return Err(format!("unknown fault `{other}`")),
                }
            }
        }
        out.resets_ms.sort_unstable();
        out.lifts.sort_by_key(|l| l.start_ms);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_specs_and_refuses_bad_ones() {
        let s = FaultSpec::parse(
            "drop=0.2,to_host.corrupt=0.05,dup=0.05,reorder=0.05,delay_ms=0..50,reset@30s",
        )
        .unwrap();
        assert_eq!(s.to_robot.drop, 0.2);
        assert_eq!(s.to_host.drop, 0.2);
        assert_eq!(s.to_host.corrupt, 0.05);
        assert_eq!(s.to_robot.corrupt, 0.0);
        assert_eq!(s.to_robot.delay_ms, (0, 50));
        assert_eq!(s.resets_ms, [30_000]);
        assert_eq!(FaultSpec::parse("").unwrap(), FaultSpec::default());
        assert!(FaultSpec::parse("drop=2").is_err());
        assert!(FaultSpec::parse("explode=0.1").is_err());
        assert!(FaultSpec::parse("delay_ms=50..10").is_err());
        assert!(FaultSpec::parse("drop").is_err());
        assert!(FaultSpec::parse("reset@soon").is_err());
    }

    #[test]
    fn reset_times_need_a_unit_and_delays_are_milliseconds() {
        assert_eq!(FaultSpec::parse("reset@1500ms").unwrap().resets_ms, [1500]);
        assert_eq!(FaultSpec::parse("reset@2m").unwrap().resets_ms, [120_000]);
        let lifts = FaultSpec::parse("lift@40s+2s,drop=0.1").unwrap().lifts;
        assert_eq!((lifts[0].start_ms, lifts[0].duration_ms), (40_000, 2_000));
        assert!(FaultSpec::parse("lift@40s").is_err());
        let e = FaultSpec::parse("reset@30").unwrap_err();
        assert!(e.contains("unit") && e.contains("30s"), "{e}");
        // The unit of delay_ms is in its name (CONTRACT.md: `delay_ms=0..50`).
        let s = FaultSpec::parse("delay_ms=0..50").unwrap();
        assert_eq!(
            (s.to_robot.delay_ms, s.to_host.delay_ms),
            ((0, 50), (0, 50))
        );
        assert_eq!(
            FaultSpec::parse("to_host.delay_ms=20")
                .unwrap()
                .to_host
                .delay_ms,
            (20, 20)
        );
        for other_unit in ["delay_ms=0..1s", "delay_ms=1m", "delay_ms=0..2.5"] {
            let e = FaultSpec::parse(other_unit).unwrap_err();
            assert!(e.contains("milliseconds"), "{other_unit}: {e}");
        }
    }
}
