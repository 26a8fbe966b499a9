//! The mower's day as the owner sets it: where the dock stands, how much
//! energy the pack holds, the weekly mowing windows, how long the lawn
//! must be dry after rain, and in simulation the days to run and the
//! weather to script. Each is checked when it is read: a bad window, a
//! weather item that cannot be, a battery of no energy are refused with
//! a message naming what is wrong.

use serde::{Deserialize, Serialize};

use crate::parse_duration_ms;

/// Minutes in a week.
pub const WEEK_MIN: u32 = 7 * 24 * 60;
/// Milliseconds in a day.
pub const DAY_MS: u64 = 24 * 3_600_000;
/// The names of the days, Monday first, as a window gives them.
pub const WEEKDAYS: [&str; 7] = ["mon", "tue", "wed", "thu", "fri", "sat", "sun"];
/// The dry time after rain when none is given, minutes.
pub const DEFAULT_DRY_MIN: f64 = 30.0;

/// Where the dock stands and which way the mower faces in it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DockPose {
    /// Its centre, metres.
    pub x: f64,
    /// Its centre, metres.
    pub y: f64,
    /// The heading in which the mower drives into it, degrees from x.
    pub heading_deg: f64,
}

/// How far the dock's charging contacts reach out of its face, metres:
/// they close while the mower's front is at most this far from the face.
pub const CONTACT_REACH_M: f64 = 0.06;
/// How far off the dock's centre line the contacts still meet (its guide
/// rails steer the mower in), metres.
pub const CONTACT_LATERAL_M: f64 = 0.08;
/// How far off the dock's heading the contacts still meet, degrees.
pub const CONTACT_HEADING_DEG: f64 = 15.0;

impl DockPose {
    /// The heading into the dock, radians.
    pub fn heading(&self) -> f64 {
        self.heading_deg.to_radians()
    }

    /// The centre of the face the mower drives at: the dock's centre less
    /// half its length ([`tankerino_garden::DOCK_SIZE_M`]) along its heading.
    pub fn face(&self) -> (f64, f64) {
        let h = self.heading();
        let half = tankerino_garden::DOCK_SIZE_M.0 / 2.0;
        (self.x - half * h.cos(), self.y - half * h.sin())
    }

    /// Where a mower of `body_radius` stands docked, `(x, y, heading)`:
    /// on the centre line, facing in, its front half the contacts' reach
    /// from the face.
    pub fn docked(&self, body_radius: f64) -> (f64, f64, f64) {
        let h = self.heading();
        let (fx, fy) = self.face();
        let back = body_radius + CONTACT_REACH_M / 2.0;
        (fx - back * h.cos(), fy - back * h.sin(), h)
    }

    /// The point `distance` metres out from the docked pose on the centre
    /// line: where the last straight metres into the dock begin.
    pub fn approach(&self, body_radius: f64, distance: f64) -> (f64, f64) {
        let (x, y, h) = self.docked(body_radius);
        (x - distance * h.cos(), y - distance * h.sin())
    }

    /// Whether the contacts of a mower of `body_radius` at `(x, y, theta)`
    /// touch the dock's.
    pub fn contacts_touch(&self, body_radius: f64, x: f64, y: f64, theta: f64) -> bool {
        let h = self.heading();
        let (fx, fy) = self.face();
        let (px, py) = (x + body_radius * theta.cos(), y + body_radius * theta.sin());
        let gap = (fx - px) * h.cos() + (fy - py) * h.sin();
        let lateral = ((px - fx) * h.sin() - (py - fy) * h.cos()).abs();
        let off = (theta - h)
            .sin()
            .atan2((theta - h).cos())
            .abs()
            .to_degrees();
        (-0.02..=CONTACT_REACH_M).contains(&gap)
            && lateral <= CONTACT_LATERAL_M
            && off <= CONTACT_HEADING_DEG
    }

    /// Parses `X,Y,HEADING_DEG`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("`{s}`: expected X,Y,HEADING_DEG in metres and degrees"))?;
        match v[..] {
            [x, y, h] if v.iter().all(|c| c.is_finite()) => Ok(Self {
                x,
                y,
                heading_deg: h,
            }),
            _ => Err(format!(
                "`{s}`: expected X,Y,HEADING_DEG in metres and degrees"
            )),
        }
    }
}

/// One weekly mowing window: on the days of `days` (bit 0 Monday), from
/// `start_min` to `end_min` minutes after midnight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window {
    /// Bit `d` set: open on day `d` (0 Monday .. 6 Sunday).
    pub days: u8,
    /// Opens, minutes after midnight.
    pub start_min: u32,
    /// Closes, minutes after midnight (at most 24:00), after it opens.
    pub end_min: u32,
}

/// The weekly mowing windows. The mower leaves its dock only inside one
/// and comes home when it closes. In files it is the text
/// [`Schedule::parse`] reads (`"mon-fri 09:00-12:00; sat 10:00-16:00"`),
/// checked as it is read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Schedule {
    /// The windows, as the owner gave them.
    pub windows: Vec<Window>,
}

impl TryFrom<String> for Schedule {
    type Error = String;

    fn try_from(s: String) -> Result<Self, String> {
        Schedule::parse(&s)
    }
}

impl From<Schedule> for String {
    fn from(s: Schedule) -> String {
        s.to_text()
    }
}

fn parse_clock(s: &str, item: &str) -> Result<u32, String> {
    let bad = || format!("`{item}`: `{s}` is not a time of day HH:MM (00:00 to 24:00)");
    let (h, m) = s.trim().split_once(':').ok_or_else(bad)?;
    let (h, m): (u32, u32) = (h.parse().map_err(|_| bad())?, m.parse().map_err(|_| bad())?);
    if m >= 60 || h > 24 || (h == 24 && m != 0) {
        return Err(bad());
    }
    Ok(h * 60 + m)
}

fn parse_days(s: &str, item: &str) -> Result<u8, String> {
    let day = |d: &str| {
        WEEKDAYS
            .iter()
            .position(|w| *w == d.trim().to_ascii_lowercase())
            .ok_or_else(|| {
                format!(
                    "`{item}`: `{d}` is not a day (one of {})",
                    WEEKDAYS.join(", ")
                )
            })
    };
    let mut mask = 0u8;
    for part in s.split(',') {
        if let Some((a, b)) = part.split_once('-') {
            let (a, b) = (day(a)?, day(b)?);
            if a > b {
                return Err(format!("`{item}`: `{part}` runs backwards (write mon-fri)"));
            }
            for d in a..=b {
                mask |= 1 << d;
            }
        } else {
            mask |= 1 << day(part)?;
        }
    }
    Ok(mask)
}

impl Schedule {
    /// Every day, all day.
    pub fn always() -> Self {
        Self {
            windows: vec![Window {
                days: 0x7f,
                start_min: 0,
                end_min: 24 * 60,
            }],
        }
    }

    /// Parses windows separated by `;`, each `DAYS HH:MM-HH:MM` with DAYS
    /// a day (`mon`), a range (`mon-fri`) or a list (`mon,wed,sat`):
    /// `mon-fri 09:00-12:00; sat 10:00-16:00`. A window that closes
    /// before it opens, an unknown day or no window at all is refused.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let mut windows = Vec::new();
        for item in spec.split(';').map(str::trim).filter(|s| !s.is_empty()) {
            let (days, times) = item.split_once(char::is_whitespace).ok_or_else(|| {
                format!("`{item}`: expected DAYS HH:MM-HH:MM (mon-fri 09:00-12:00)")
            })?;
            let (a, b) = times.trim().split_once('-').ok_or_else(|| {
                format!("`{item}`: expected DAYS HH:MM-HH:MM (mon-fri 09:00-12:00)")
            })?;
            let w = Window {
                days: parse_days(days, item)?,
                start_min: parse_clock(a, item)?,
                end_min: parse_clock(b, item)?,
            };
            if w.end_min <= w.start_min {
                return Err(format!(
                    "`{item}`: the window closes before it opens (a window ends on its own day; split one across midnight in two)"
                ));
            }
            windows.push(w);
        }
        let s = Self { windows };
        s.check()?;
        Ok(s)
    }

    /// Checks windows given as data (the robot's file, the dashboard):
    /// at least one, each on some day, opening before it closes, within
    /// the day.
    pub fn check(&self) -> Result<(), String> {
        if self.windows.is_empty() {
            return Err("the schedule has no window: the mower would never mow".into());
        }
        for w in &self.windows {
            if w.days & 0x7f == 0 || w.days & 0x80 != 0 {
                return Err(format!("a window names no day of the week ({:#x})", w.days));
            }
            if w.end_min > 24 * 60 || w.start_min >= w.end_min {
                return Err(format!(
                    "a window from minute {} to {} does not open before it closes within the day",
                    w.start_min, w.end_min
                ));
            }
        }
        Ok(())
    }

    /// Whether minute `m` of the week (0 is Monday 00:00) lies in a window.
    pub fn is_open(&self, m: u32) -> bool {
        let m = m % WEEK_MIN;
        let (day, min) = (m / 1440, m % 1440);
        self.windows
            .iter()
            .any(|w| w.days & (1 << day) != 0 && (w.start_min..w.end_min).contains(&min))
    }

    /// The first minute of the week at or after `m` that lies in a window,
    /// counted from `m` (0 when open now); `None` for a schedule without a
    /// window.
    pub fn minutes_until_open(&self, m: u32) -> Option<u32> {
        (0..WEEK_MIN).find(|d| self.is_open(m + d))
    }

    /// Minutes from `m` until the window open at `m` closes (0 when none is
    /// open).
    pub fn minutes_until_close(&self, m: u32) -> u32 {
        (0..WEEK_MIN)
            .find(|d| !self.is_open(m + d))
            .unwrap_or(WEEK_MIN)
    }

    /// The windows as text, the form [`Schedule::parse`] reads; three
    /// days or more in a row are a range (`mon-fri`, `sat,sun`).
    pub fn to_text(&self) -> String {
        let clock = |m: u32| format!("{:02}:{:02}", m / 60, m % 60);
        self.windows
            .iter()
            .map(|w| {
                let on = |d: usize| d < 7 && w.days & (1 << d) != 0;
                let mut days = Vec::new();
                let mut d = 0;
                while d < 7 {
                    if !on(d) {
                        d += 1;
                        continue;
                    }
                    let first = d;
                    while on(d + 1) {
                        d += 1;
                    }
                    match d - first {
                        0 => days.push(WEEKDAYS[first].to_string()),
                        1 => days.extend([WEEKDAYS[first].to_string(), WEEKDAYS[d].to_string()]),
                        _ => days.push(format!("{}-{}", WEEKDAYS[first], WEEKDAYS[d])),
                    }
                    d += 1;
                }
                format!(
                    "{} {}-{}",
                    days.join(","),
                    clock(w.start_min),
                    clock(w.end_min)
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// The minute of the week (0 is Monday 00:00) at mission time `t_ms` of a
/// mission that started at minute `start_minute`.
pub fn week_minute(start_minute: u32, t_ms: u64) -> u32 {
    ((u64::from(start_minute) + t_ms / 60_000) % u64::from(WEEK_MIN)) as u32
}

/// The owner's windows as last saved from the dashboard, in the mission's
/// state directory (`{"schedule": "mon-fri 09:00-12:00"}`): where the file
/// is, it takes the place of the configuration's schedule.
pub const SCHEDULE_FILE: &str = "schedule.json";

/// The file [`SCHEDULE_FILE`] holds.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedSchedule {
    schedule: Schedule,
}

/// The schedule the owner saved at `path`; `Ok(None)` when none was saved,
/// an error saying why when the file cannot be read or holds no schedule.
pub fn read_saved_schedule(path: &std::path::Path) -> Result<Option<Schedule>, String> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice::<SavedSchedule>(&bytes)
            .map(|s| Some(s.schedule))
            .map_err(|e| format!("{}: {e}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

/// The windows in force: those the owner saved at `path`, else
/// `configured`; with why a saved file was passed over, for the log.
pub fn schedule_in_force(
    path: &std::path::Path,
    configured: &Schedule,
) -> (Schedule, Option<String>) {
    match read_saved_schedule(path) {
        Ok(Some(saved)) => (saved, None),
        Ok(None) => (configured.clone(), None),
        Err(e) => (configured.clone(), Some(e)),
    }
}

/// Saves `schedule` at `path` atomically: a reader finds the old file or
/// the new one, never part of either.
pub fn save_schedule(path: &std::path::Path, schedule: &Schedule) -> std::io::Result<()> {
    let text = serde_json::to_vec(&SavedSchedule {
        schedule: schedule.clone(),
    })
    .map_err(std::io::Error::other)?;
    tankerino_map::write_atomic(path, &text)
}

/// Parses a time of the week, `DAY HH:MM` (`mon 08:00`), into minutes
/// after Monday 00:00.
pub fn parse_week_minute(s: &str) -> Result<u32, String> {
    let (d, t) = s
        .trim()
        .split_once(char::is_whitespace)
        .ok_or_else(|| format!("`{s}`: expected DAY HH:MM (mon 08:00)"))?;
    let day = WEEKDAYS
        .iter()
        .position(|w| *w == d.trim().to_ascii_lowercase())
        .ok_or_else(|| format!("`{s}`: `{d}` is not a day (one of {})", WEEKDAYS.join(", ")))?;
    let minute = parse_clock(t, s)?;
    if minute >= 24 * 60 {
        return Err(format!("`{s}`: a time of day before 24:00"));
    }
    Ok(day as u32 * 1440 + minute)
}

/// A stretch of rain in a weather script: it starts `start_ms` after the
/// mission's start and lasts `duration_ms`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shower {
    /// Mission time at which the rain starts, ms.
    pub start_ms: u64,
    /// How long it rains, ms.
    pub duration_ms: u64,
}

/// Parses an event list such as `rain@2h+30m,rain@26h+1h`: `WHAT@T+D`,
/// each with its units; `what` names the only event allowed.
pub fn parse_spans(spec: &str, what: &str) -> Result<Vec<Shower>, String> {
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let bad = |e: String| format!("`{item}`: {e}");
        let rest = item
            .strip_prefix(what)
            .and_then(|r| r.strip_prefix('@'))
            .ok_or_else(|| {
                bad(format!(
                    "expected {what}@START+DURATION (e.g. {what}@2h+30m)"
                ))
            })?;
        let (t, d) = rest.split_once('+').ok_or_else(|| {
            bad(format!(
                "expected {what}@START+DURATION (e.g. {what}@2h+30m)"
            ))
        })?;
        let shower = Shower {
            start_ms: parse_duration_ms(t).map_err(bad)?,
            duration_ms: parse_duration_ms(d).map_err(bad)?,
        };
        if shower.duration_ms == 0 {
            return Err(bad("lasts no time".into()));
        }
        out.push(shower);
    }
    out.sort_by_key(|s| s.start_ms);
    Ok(out)
}

/// Whether mission time `t_ms` lies in one of `spans`.
pub fn in_spans(spans: &[Shower], t_ms: u64) -> bool {
    spans
        .iter()
        .any(|s| t_ms >= s.start_ms && t_ms < s.start_ms + s.duration_ms)
}

/// The mower's day: the mission's `day`, and the `[day]` section of the
/// robot's `tankerino.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DayConfig {
    /// The dock where the garden has none.
    #[serde(default)]
    pub dock: Option<DockPose>,
    /// The pack's usable energy, watt-hours.
    pub battery_wh: f64,
    /// The mowing windows.
    pub schedule: Schedule,
    /// After rain, the lawn must have been dry this long before the mower
    /// goes out again, minutes.
    #[serde(default = "default_dry_min")]
    pub dry_min: f64,
    /// In simulation: how many days the run lasts at most.
    #[serde(default)]
    pub days: u32,
    /// In simulation: when it rains.
    #[serde(default)]
    pub weather: Vec<Shower>,
    /// The minute of the week at which the mission starts (0 is Monday
    /// 00:00); on the robot the wall clock's.
    #[serde(default)]
    pub start_minute: u32,
}

fn default_dry_min() -> f64 {
    DEFAULT_DRY_MIN
}

impl DayConfig {
    /// Checks what can be checked without the garden: a pack with energy,
    /// a schedule with windows, a dry time that is a time.
    pub fn check(&self) -> Result<(), String> {
        if !(self.battery_wh.is_finite() && self.battery_wh > 0.0 && self.battery_wh <= 10_000.0) {
            return Err(format!(
                "a battery of {} Wh: give its usable energy, more than 0 and at most 10000 Wh",
                self.battery_wh
            ));
        }
        if !(self.dry_min.is_finite() && self.dry_min >= 0.0) {
            return Err(format!("a dry time of {} minutes", self.dry_min));
        }
        if let Some(d) = self.dock {
            if !(d.x.is_finite() && d.y.is_finite() && d.heading_deg.is_finite()) {
                return Err("the dock's position is not a number".into());
            }
        }
        self.schedule.check()
    }

    /// The minute of the week at mission time `t_ms`.
    pub fn minute_at(&self, t_ms: u64) -> u32 {
        week_minute(self.start_minute, t_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_schedule_reads_back_and_a_bad_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(SCHEDULE_FILE);
        assert_eq!(read_saved_schedule(&path), Ok(None));
        let configured = Schedule::always();
        assert_eq!(
            schedule_in_force(&path, &configured),
            (configured.clone(), None)
        );
        let s = Schedule::parse("sat,sun 10:00-16:00").unwrap();
        save_schedule(&path, &s).unwrap();
        assert_eq!(read_saved_schedule(&path), Ok(Some(s.clone())));
        assert_eq!(schedule_in_force(&path, &configured), (s, None));
        std::fs::write(&path, r#"{"schedule": "mon 12:00-09:00"}"#).unwrap();
        let e = read_saved_schedule(&path).unwrap_err();
        assert!(e.contains("closes before it opens"), "{e}");
        let (kept, why) = schedule_in_force(&path, &configured);
        assert_eq!(kept, configured);
        assert!(why.is_some_and(|w| w.contains("closes before it opens")));
    }

    #[test]
    fn windows_parse_open_and_close() {
        let s = Schedule::parse("mon-fri 09:00-12:00; sat,sun 10:00-16:30").unwrap();
        assert_eq!(s.windows.len(), 2);
        assert_eq!(s.windows[0].days, 0b001_1111);
        assert!(s.is_open(9 * 60)); // Monday 09:00
        assert!(!s.is_open(12 * 60));
        assert!(!s.is_open(8 * 60 + 59));
        assert!(s.is_open(5 * 1440 + 16 * 60 + 29)); // Saturday 16:29
        assert!(!s.is_open(5 * 1440 + 9 * 60 + 30)); // Saturday 09:30
        assert_eq!(s.minutes_until_open(8 * 60), Some(60));
        assert_eq!(s.minutes_until_open(9 * 60 + 5), Some(0));
        assert_eq!(s.minutes_until_close(11 * 60), 60);
        // Sunday evening: next Monday 09:00, across the week's end.
        assert_eq!(s.minutes_until_open(6 * 1440 + 20 * 60), Some(13 * 60));
        assert_eq!(s.to_text(), "mon-fri 09:00-12:00; sat,sun 10:00-16:30");
        let odd = Schedule::parse("mon,wed-fri,sun 08:00-09:00").unwrap();
        assert_eq!(odd.to_text(), "mon,wed-fri,sun 08:00-09:00");
        assert_eq!(Schedule::parse(&s.to_text()).unwrap(), s);
        assert!(Schedule::always().is_open(3 * 1440 + 777));
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(json, "\"mon-fri 09:00-12:00; sat,sun 10:00-16:30\"");
        assert_eq!(serde_json::from_str::<Schedule>(&json).unwrap(), s);
        let bad = serde_json::from_str::<Schedule>("\"mon 12:00-09:00\"").unwrap_err();
        assert!(bad.to_string().contains("closes before it opens"), "{bad}");
    }

    #[test]
    fn bad_windows_are_refused_with_what_is_wrong() {
        for (spec, says) in [
            ("", "no window"),
            ("mon 12:00-09:00", "closes before it opens"),
            ("mon 09:00-09:00", "closes before it opens"),
            ("fun 09:00-10:00", "not a day"),
            ("fri-mon 09:00-10:00", "backwards"),
            ("mon 25:00-26:00", "not a time of day"),
            ("mon 09:60-10:00", "not a time of day"),
            ("mon 0900-1000", "not a time of day"),
            ("mon", "expected DAYS"),
        ] {
            let e = Schedule::parse(spec).unwrap_err();
            assert!(e.contains(says), "{spec}: {e}");
        }
    }

    #[test]
    fn a_time_of_the_week_parses() {
        assert_eq!(parse_week_minute("mon 08:00"), Ok(480));
        assert_eq!(parse_week_minute("Sun 23:59"), Ok(6 * 1440 + 23 * 60 + 59));
        assert!(parse_week_minute("mon 24:00").is_err());
        assert!(parse_week_minute("noon").is_err());
        assert!(parse_week_minute("xyz 08:00")
            .unwrap_err()
            .contains("not a day"));
    }

    #[test]
    fn weather_scripts_parse_and_bad_items_are_named() {
        let w = parse_spans("rain@26h+1h, rain@2h+30m", "rain").unwrap();
        assert_eq!(
            w,
            [
                Shower {
                    start_ms: 7_200_000,
                    duration_ms: 1_800_000
                },
                Shower {
                    start_ms: 93_600_000,
                    duration_ms: 3_600_000
                }
            ]
        );
        assert!(in_spans(&w, 7_200_000) && !in_spans(&w, 9_000_000));
        for bad in [
            "snow@1h+1h",
            "rain@1h",
            "rain@1h+0s",
            "rain@soon+1h",
            "rain@1+1h",
        ] {
            let e = parse_spans(bad, "rain").unwrap_err();
            assert!(e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn a_day_without_energy_or_windows_is_refused() {
        let ok = DayConfig {
            dock: Some(DockPose::parse("1,2,90").unwrap()),
            battery_wh: 50.0,
            schedule: Schedule::always(),
            dry_min: 30.0,
            days: 1,
            weather: Vec::new(),
            start_minute: 0,
        };
        ok.check().unwrap();
        assert!(DayConfig {
            battery_wh: 0.0,
            ..ok.clone()
        }
        .check()
        .unwrap_err()
        .contains("battery"));
        assert!(DayConfig {
            schedule: Schedule { windows: vec![] },
            ..ok.clone()
        }
        .check()
        .is_err());
        assert!(DockPose::parse("1,2").is_err());
        assert!(DockPose::parse("1,x,3").is_err());
        assert_eq!(ok.minute_at(61 * 60_000), 61);
    }

    #[test]
    fn the_contacts_touch_in_the_docked_pose_and_not_beside_it() {
        let d = DockPose::parse("5,5,90").unwrap();
        let (x, y, h) = d.docked(0.125);
        assert!(d.contacts_touch(0.125, x, y, h));
        let (ax, ay) = d.approach(0.125, 0.5);
        assert!((ay - (y - 0.5)).abs() < 1e-9 && (ax - x).abs() < 1e-9);
        assert!(!d.contacts_touch(0.125, ax, ay, h), "short of the dock");
        assert!(!d.contacts_touch(0.125, x + 0.1, y, h), "beside it");
        assert!(!d.contacts_touch(0.125, x, y, h + 0.5), "askew");
        assert!(
            d.contacts_touch(0.125, x + 0.05, y, h + 0.2),
            "the rails guide it in"
        );
    }
}
