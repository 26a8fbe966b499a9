//! The mower's day (sans-IO): when it mows, when it goes home and why,
//! when it leaves the dock again, and what it is doing in Home
//! Assistant's terms ([`MowerActivity`]).
//!
//! It reads the body off the sensor reports ([`Day::report`]: the pack's
//! voltage with the sag or rise of its load taken off, the charging
//! contacts, the rain and lift sensors), is told the way home's length
//! ([`Day::set_way_home`]) and what the mission's errands came to
//! ([`Day::errand`]), and at each step ([`Day::step`]) says what the
//! mission is to do ([`Order`]):
//!
//! - home when it rains, when the mowing window closes, when the plan is
//!   done, when the owner says so, or when the energy left is less than
//!   the way home takes with [`ENERGY_MARGIN`] and [`RESERVE_FRAC`] of
//!   the pack besides;
//! - out again once the pack holds [`RESUME_SOC`], a window is open, the
//!   rain sensor has been dry for the dry time, the plan is not done and
//!   the owner did not send it home;
//! - a lift or a tilt (the firmware already stopped wheels and blade), a
//!   dock it cannot get into, or a flat pack is an error that holds until
//!   the owner starts it again.

use serde::{Deserialize, Serialize};
use tankerino_config::day::{week_minute, Schedule};
use tankerino_ipc_types::{report_flags, DayStatus, HomeReason, MowerActivity, SensorReport};
use tankerino_model::battery;

use crate::mission::{Errand, ErrandEvent, Phase};

/// The mower leaves the dock once its pack holds this much.
pub const RESUME_SOC: f64 = 0.95;
/// The way home's energy is taken this many times over.
pub const ENERGY_MARGIN: f64 = 1.5;
/// Besides, this share of the pack is kept for dockings tried again.
pub const RESERVE_FRAC: f64 = 0.05;
/// The way home is reckoned again this often while mowing, mission ms.
pub const WAY_HOME_EVERY_MS: u64 = 2_000;
/// A pack read at this state of charge away from the dock is flat.
pub const FLAT_SOC: f64 = 0.005;
/// Each report moves the state of charge this share of the way to what
/// its voltage says (a low-pass against the load's swings).
const SOC_GAIN: f64 = 0.05;

/// The energy a drive of `metres` with the blade off takes a pack of
/// `capacity_wh` at `cruise` (m/s, duty 0..1), with [`ENERGY_MARGIN`] and
/// the reserve of [`RESERVE_FRAC`], Wh: what the mission keeps for its way
/// home, and what a mission's check asks of the pack for the farthest
/// lawn and back.
pub fn energy_for(metres: f64, capacity_wh: f64, cruise: (f64, f64)) -> f64 {
    battery::drive_wh(metres, cruise.0, cruise.1) * ENERGY_MARGIN + RESERVE_FRAC * capacity_wh
}

/// The mower's cruise speed (m/s) and its wheels' duty there (0..1).
pub fn cruise() -> (f64, f64) {
    use tankerino_model::robot::{cruise_mps, CRUISE_DUTY};
    (f64::from(cruise_mps()), f64::from(CRUISE_DUTY) / 255.0)
}

/// What the day tells the mission to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// Nothing new.
    Carry,
    /// Go home (see [`Day::home_reason`]).
    GoHome,
    /// Leave the dock and mow on.
    Leave,
}

/// Why the mower cannot go on by itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fault {
    /// Lifted or tilted past the firmware's limit.
    Lifted,
    /// It could not get into its dock, or found no way home.
    Stuck,
    /// The pack is flat.
    Flat,
}

/// How the mission's day is set: the schedule, the pack, the dry time.
#[derive(Clone, Debug, PartialEq)]
pub struct DayPolicy {
    /// The weekly mowing windows.
    pub schedule: Schedule,
    /// The pack's usable energy, Wh.
    pub capacity_wh: f64,
    /// The rain sensor must have been dry this long, mission ms.
    pub dry_ms: u64,
    /// The minute of the week at mission time 0.
    pub start_minute: u32,
    /// The mower's cruise speed, m/s, and its wheels' mean duty there
    /// (0..1), for the energy of the way home.
    pub cruise: (f64, f64),
}

/// What the day counted, persisted across restarts of the planner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DayCounts {
    /// Runs into the dock begun.
    pub dockings_tried: u32,
    /// Runs that closed the contacts.
    pub dockings_made: u32,
    /// Times the mower went back out to where it stopped.
    pub resumes: u32,
    /// Mission ms mowing.
    pub mowing_ms: u64,
    /// Mission ms on the way home and docking.
    pub returning_ms: u64,
    /// Mission ms docked and charging.
    pub charging_ms: u64,
    /// Mission time of the last wet report, ms.
    pub last_wet_ms: Option<u64>,
    /// The fault that holds, if one does.
    pub fault: Option<Fault>,
    /// The owner sent the mower home: it stays until started again.
    pub held_home: bool,
    /// Of the ways home for rain, the longest from the order to the
    /// contacts closing, ms, and the time that way takes at cruise speed.
    pub rain_home_ms_max: u64,
    /// See [`DayCounts::rain_home_ms_max`].
    pub rain_way_ms: u64,
    /// Of the departures after rain, the shortest time since the sensor
    /// was last wet, ms.
    pub dry_wait_ms_min: Option<u64>,
}

/// The mower's day.
#[derive(Clone, Debug)]
pub struct Day {
    policy: DayPolicy,
    counts: DayCounts,
    soc: Option<f64>,
    on_contacts: bool,
    charging: bool,
    raining: bool,
    lifted: bool,
    way_home_wh: Option<f64>,
    way_home_m: Option<f64>,
    way_home_at: Option<u64>,
    /// A way home for rain under way: when it was ordered, and how long
    /// the way takes at cruise speed, ms.
    rain_return: Option<(u64, u64)>,
    /// It rained since the mower last left the dock.
    wet_since_left: bool,
    home_reason: Option<HomeReason>,
    activity: MowerActivity,
    last_step_ms: Option<u64>,
    changed: bool,
}

impl Day {
    /// A day under `policy`, going on from `counts` (a restarted planner's
    /// saved ones, or the default).
    pub fn new(policy: DayPolicy, counts: DayCounts) -> Self {
        Self {
            policy,
            counts,
            soc: None,
            on_contacts: false,
            charging: false,
            raining: false,
            lifted: false,
            way_home_wh: None,
            way_home_m: None,
            way_home_at: None,
            rain_return: None,
            wet_since_left: false,
            home_reason: None,
            activity: MowerActivity::Docked,
            last_step_ms: None,
            changed: false,
        }
    }

    /// What the day counted.
    pub fn counts(&self) -> DayCounts {
        self.counts
    }

    /// Whether the counts changed since the last call (to persist them).
    pub fn take_changed(&mut self) -> bool {
        std::mem::take(&mut self.changed)
    }

    /// The state of charge as the mission reads it, 0..1.
    pub fn soc(&self) -> Option<f64> {
        self.soc
    }

    /// The charging contacts touch the dock (as the last report said).
    pub fn on_contacts(&self) -> bool {
        self.on_contacts
    }

    /// Why the mower last went home.
    pub fn home_reason(&self) -> Option<HomeReason> {
        self.home_reason
    }

    /// The fault that holds.
    pub fn fault(&self) -> Option<Fault> {
        self.counts.fault
    }

    /// What the mower is doing.
    pub fn activity(&self) -> MowerActivity {
        self.activity
    }

    /// A sensor report at mission time `now`.
    pub fn report(&mut self, r: &SensorReport, now: u64) {
        let flag = |bit: u32| r.flags & bit != 0;
        self.on_contacts = flag(report_flags::DOCKED);
        self.charging = flag(report_flags::CHARGING);
        self.raining = flag(report_flags::RAIN);
        self.lifted = flag(report_flags::OFF_GROUND);
        if self.raining {
            self.counts.last_wet_ms = Some(now);
            self.wet_since_left = true;
        }
        if self.lifted && self.counts.fault != Some(Fault::Lifted) {
            self.counts.fault = Some(Fault::Lifted);
            self.changed = true;
        }
        let volts = f64::from(r.battery_mv) / 1000.0;
        if volts > 1.0 {
            let (load, charge) = if self.on_contacts {
                (0.0, volts * f64::from(r.charge_ma) / 1000.0)
            } else {
                let duty = if flag(report_flags::MOVING) {
                    self.policy.cruise.1
                } else {
                    0.0
                };
                (battery::load_w(duty, flag(report_flags::BLADE)), 0.0)
            };
            let read = battery::soc_of_terminal(volts, load, charge);
            let soc = match self.soc {
                Some(s) => s + SOC_GAIN * (read - s),
                None => read,
            };
            self.soc = Some(soc);
            if soc <= FLAT_SOC && !self.on_contacts && self.counts.fault.is_none() {
                self.counts.fault = Some(Fault::Flat);
                self.changed = true;
            }
        }
    }

    /// Whether the way home is to be reckoned again at `now`.
    pub fn wants_way_home(&self, now: u64) -> bool {
        self.activity == MowerActivity::Mowing
            && self
                .way_home_at
                .is_none_or(|t| now >= t + WAY_HOME_EVERY_MS)
    }

    /// The way home from here is `metres` long (`None`: none is known).
    pub fn set_way_home(&mut self, metres: Option<f64>, now: u64) {
        self.way_home_at = Some(now);
        self.way_home_m = metres;
        self.way_home_wh = metres.map(|m| self.energy_for(m));
    }

    /// The energy a way home of `metres` takes, with the margin, Wh.
    pub fn energy_for(&self, metres: f64) -> f64 {
        energy_for(metres, self.policy.capacity_wh, self.policy.cruise)
    }

    /// What an errand came to at mission time `now`.
    pub fn errand(&mut self, e: ErrandEvent, now: u64) {
        match e {
            ErrandEvent::DockTried => self.counts.dockings_tried += 1,
            ErrandEvent::Docked => {
                self.counts.dockings_made += 1;
                if let Some((from, way)) = self.rain_return.take() {
                    let took = now.saturating_sub(from);
                    if took >= self.counts.rain_home_ms_max {
                        self.counts.rain_home_ms_max = took;
                        self.counts.rain_way_ms = way;
                    }
                }
            }
            ErrandEvent::Resumed => self.counts.resumes += 1,
            ErrandEvent::DockFailed => self.counts.fault = Some(Fault::Stuck),
            ErrandEvent::DockMissed | ErrandEvent::LeftDock => {}
        }
        self.changed = true;
    }

    /// The owner starts the mower: a fault is cleared once its cause is
    /// gone (a lifted mower stands on its wheels again), and a mower sent
    /// home may go out again. `false` while the cause holds.
    pub fn owner_start(&mut self) -> bool {
        if self.lifted {
            return false;
        }
        self.counts.fault = None;
        self.counts.held_home = false;
        self.changed = true;
        true
    }

    /// The owner's new mowing windows, from now on: a mowing mower whose
    /// window they close goes home, a docked one waits for theirs.
    pub fn set_schedule(&mut self, schedule: Schedule) {
        self.policy.schedule = schedule;
        self.changed = true;
    }

    /// The owner sends the mower home to stay.
    pub fn owner_dock(&mut self) {
        self.counts.held_home = true;
        self.changed = true;
    }

    /// Minutes from mission time `now` until a mowing window opens (0
    /// while one is open).
    pub fn minutes_to_window(&self, now: u64) -> Option<u32> {
        let minute = week_minute(self.policy.start_minute, now);
        self.policy.schedule.minutes_until_open(minute)
    }

    /// Whether the rain sensor has been dry for the dry time at `now`.
    fn dry(&self, now: u64) -> bool {
        !self.raining
            && self
                .counts
                .last_wet_ms
                .is_none_or(|t| now >= t + self.policy.dry_ms)
    }

    /// Steps the day at mission time `now` with the mission in `phase`,
    /// on `errand`: the activity, the time it took, and the order.
    pub fn step(&mut self, now: u64, phase: Phase, errand: Option<Errand>) -> Order {
        let activity = self.activity_of(phase, errand);
        if let Some(last) = self.last_step_ms {
            let dt = now.saturating_sub(last);
            match self.activity {
                MowerActivity::Mowing => self.counts.mowing_ms += dt,
                MowerActivity::Returning | MowerActivity::Docking => self.counts.returning_ms += dt,
                MowerActivity::Charging => self.counts.charging_ms += dt,
                _ => {}
            }
        }
        self.last_step_ms = Some(now);
        self.activity = activity;
        if self.counts.fault.is_some() || phase == Phase::Manual {
            return Order::Carry;
        }
        let window_open = self.minutes_to_window(now) == Some(0);
        match errand {
            None if phase == Phase::Completed => self.home(HomeReason::Done),
            // Mowing, or on the way out to mow: the reasons to go home;
            // the battery's only while mowing (leaving, it is charged).
            None | Some(Errand::Leave | Errand::ToResume)
                if phase == Phase::Driving || errand.is_some() =>
            {
                if self.counts.held_home {
                    self.home(HomeReason::Operator)
                } else if self.raining {
                    self.rain_home(now)
                } else if !window_open {
                    self.home(HomeReason::Schedule)
                } else if errand.is_none() && self.low_battery() {
                    self.home(HomeReason::Battery)
                } else {
                    Order::Carry
                }
            }
            Some(Errand::Docked) => {
                let full = self.soc.is_some_and(|s| s >= RESUME_SOC);
                let go = phase == Phase::Driving
                    && !self.counts.held_home
                    && window_open
                    && self.dry(now)
                    && full;
                if go {
                    // Rain since it last left (home for it or not): how
                    // long the lawn had been dry.
                    if let Some(wet) = self.counts.last_wet_ms.filter(|_| self.wet_since_left) {
                        let waited = now.saturating_sub(wet);
                        let min = self.counts.dry_wait_ms_min.get_or_insert(waited);
                        *min = (*min).min(waited);
                    }
                    self.wet_since_left = false;
                    Order::Leave
                } else {
                    Order::Carry
                }
            }
            _ => Order::Carry,
        }
    }

    /// Home for rain, timed from the first order to the contacts.
    fn rain_home(&mut self, now: u64) -> Order {
        if self.rain_return.is_none() {
            let speed = self.policy.cruise.0.max(1e-3);
            let way_ms = self.way_home_m.map_or(0, |m| (m / speed * 1000.0) as u64);
            self.rain_return = Some((now, way_ms));
        }
        self.home(HomeReason::Rain)
    }

    fn home(&mut self, reason: HomeReason) -> Order {
        self.home_reason = Some(reason);
        Order::GoHome
    }

    /// Whether the energy left is no more than the way home takes.
    fn low_battery(&self) -> bool {
        let (Some(soc), Some(need)) = (self.soc, self.way_home_wh) else {
            return false;
        };
        soc * self.policy.capacity_wh <= need
    }

    fn activity_of(&self, phase: Phase, errand: Option<Errand>) -> MowerActivity {
        if self.counts.fault.is_some() {
            return MowerActivity::Error;
        }
        if phase == Phase::Manual {
            return MowerActivity::Paused;
        }
        match errand {
            Some(Errand::Docked) if self.charging => MowerActivity::Charging,
            Some(Errand::Docked) => MowerActivity::Docked,
            Some(Errand::Leave | Errand::ToResume) => MowerActivity::Leaving,
            Some(Errand::ToDock | Errand::Align | Errand::BackOut) => MowerActivity::Returning,
            Some(Errand::Enter) => MowerActivity::Docking,
            None if phase == Phase::Completed => MowerActivity::Returning,
            // Still planning: where the reports put it.
            None if phase == Phase::Planning && self.on_contacts => MowerActivity::Docked,
            None => MowerActivity::Mowing,
        }
    }

    /// The day as the mission status carries it, at mission time `now`.
    pub fn status(&self, now: u64) -> DayStatus {
        DayStatus {
            activity: self.activity as u8,
            home_reason: self.home_reason.map_or(0, |r| r as u8),
            battery_pct: self.soc.map_or(0.0, |s| (s * 100.0) as f32),
            minutes_to_window: self.minutes_to_window(now).unwrap_or(u32::MAX),
            way_home_wh: self.way_home_wh.unwrap_or(0.0) as f32,
            dockings_tried: self.counts.dockings_tried,
            dockings_made: self.counts.dockings_made,
            resumes: self.counts.resumes,
            mowing_ms: self.counts.mowing_ms,
            returning_ms: self.counts.returning_ms,
            charging_ms: self.counts.charging_ms,
            rain_home_ms_max: self.counts.rain_home_ms_max,
            rain_way_ms: self.counts.rain_way_ms,
            dry_wait_ms_min: self.counts.dry_wait_ms_min.unwrap_or(u64::MAX),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(schedule: &str) -> DayPolicy {
        DayPolicy {
            schedule: Schedule::parse(schedule).unwrap(),
            capacity_wh: 20.0,
            dry_ms: 30 * 60_000,
            start_minute: 9 * 60, // Monday 09:00
            cruise: (0.2, 0.8),
        }
    }

    /// A report of a pack at `soc`, with `flags`, as the firmware sends it.
    fn report(soc: f64, flags: u32) -> SensorReport {
        let docked = flags & report_flags::DOCKED != 0;
        let (net, ma) = if docked {
            let w = battery::charge_w(soc);
            (-w, w / battery::pack_ocv(soc) * 1000.0)
        } else {
            let duty = if flags & report_flags::MOVING != 0 {
                0.8
            } else {
                0.0
            };
            (battery::load_w(duty, flags & report_flags::BLADE != 0), 0.0)
        };
        SensorReport {
            battery_mv: (battery::terminal_volts(soc, net) * 1000.0) as u16,
            charge_ma: ma as u16,
            flags: flags
                | if docked && ma > 0.0 {
                    report_flags::CHARGING
                } else {
                    0
                },
            ..SensorReport::default()
        }
    }

    const MOWING: u32 = report_flags::MOVING | report_flags::BLADE;

    #[test]
    fn the_charge_is_read_through_the_load_and_the_charger() {
        for (soc, flags) in [(0.3, MOWING), (0.7, 0), (0.5, report_flags::DOCKED)] {
            let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
            d.report(&report(soc, flags), 0);
            let read = d.soc().unwrap();
            assert!((read - soc).abs() < 0.02, "{soc} read {read}");
        }
    }

    #[test]
    fn it_goes_home_when_the_way_home_takes_what_is_left() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(0.5, MOWING), 0);
        assert_eq!(d.step(0, Phase::Driving, None), Order::Carry);
        assert_eq!(d.activity(), MowerActivity::Mowing);
        assert!(d.wants_way_home(0));
        d.set_way_home(Some(30.0), 0);
        assert!(!d.wants_way_home(1_000) && d.wants_way_home(WAY_HOME_EVERY_MS));
        assert_eq!(
            d.step(100, Phase::Driving, None),
            Order::Carry,
            "plenty left"
        );
        // A pack nearly flat: what is left is less than the way home takes.
        let need = d.energy_for(30.0);
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(need / 20.0 * 0.9, MOWING), 0);
        d.set_way_home(Some(30.0), 0);
        assert_eq!(d.step(0, Phase::Driving, None), Order::GoHome);
        assert_eq!(d.home_reason(), Some(HomeReason::Battery));
        // Farther from home, it turns back sooner.
        assert!(d.energy_for(60.0) > need);
    }

    #[test]
    fn rain_sends_it_home_and_it_waits_out_the_dry_time() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(0.9, MOWING | report_flags::RAIN), 1_000);
        d.set_way_home(Some(12.0), 1_000);
        assert_eq!(d.step(1_000, Phase::Driving, None), Order::GoHome);
        assert_eq!(d.home_reason(), Some(HomeReason::Rain));
        // Home 80 s later, the contacts closed: timed against the way's 60 s.
        d.step(2_000, Phase::Driving, Some(Errand::ToDock));
        d.errand(ErrandEvent::Docked, 81_000);
        assert_eq!(d.counts().rain_home_ms_max, 80_000);
        assert_eq!(d.counts().rain_way_ms, 60_000);
        // Home, full, the rain over at 10 minutes: out only 30 dry minutes later.
        let docked = report(0.99, report_flags::DOCKED | report_flags::RAIN);
        d.report(&docked, 600_000);
        let dry = report(0.99, report_flags::DOCKED);
        for t in 0..100 {
            d.report(&dry, 601_000 + t);
        }
        let wait = d.step(601_000, Phase::Driving, Some(Errand::Docked));
        assert_eq!(wait, Order::Carry);
        assert_eq!(
            d.step(600_000 + 29 * 60_000, Phase::Driving, Some(Errand::Docked)),
            Order::Carry
        );
        assert_eq!(
            d.step(600_000 + 30 * 60_000, Phase::Driving, Some(Errand::Docked)),
            Order::Leave
        );
        assert_eq!(d.counts().dry_wait_ms_min, Some(30 * 60_000));
    }

    #[test]
    fn no_mowing_outside_the_windows() {
        // Monday 09:00 at mission time 0; the window opens at 10:00.
        let mut d = Day::new(policy("mon-fri 10:00-11:00"), DayCounts::default());
        d.report(&report(1.0, report_flags::DOCKED), 0);
        assert_eq!(d.minutes_to_window(0), Some(60));
        assert_eq!(
            d.step(0, Phase::Driving, Some(Errand::Docked)),
            Order::Carry
        );
        let ten = 60 * 60_000;
        assert_eq!(d.minutes_to_window(ten), Some(0));
        assert_eq!(
            d.step(ten, Phase::Driving, Some(Errand::Docked)),
            Order::Leave
        );
        // Mowing when the window closes at 11:00: home.
        d.report(&report(0.8, MOWING), ten + 1);
        assert_eq!(d.step(2 * ten, Phase::Driving, None), Order::GoHome);
        assert_eq!(d.home_reason(), Some(HomeReason::Schedule));
        assert_eq!(d.status(2 * ten).minutes_to_window, 23 * 60);
    }

    #[test]
    fn the_owner_s_new_windows_hold_from_the_next_step() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(0.8, MOWING), 0);
        assert_eq!(d.step(0, Phase::Driving, None), Order::Carry);
        // Monday 09:00: the owner keeps the mower to the weekend.
        d.set_schedule(Schedule::parse("sat,sun 10:00-16:00").unwrap());
        assert!(d.take_changed(), "saved with the day");
        assert_eq!(d.step(1_000, Phase::Driving, None), Order::GoHome);
        assert_eq!(d.home_reason(), Some(HomeReason::Schedule));
        assert_eq!(d.minutes_to_window(1_000), Some(5 * 24 * 60 + 60));
    }

    #[test]
    fn it_leaves_only_charged_and_not_once_the_plan_is_done() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(0.5, report_flags::DOCKED), 0);
        assert_eq!(
            d.step(0, Phase::Driving, Some(Errand::Docked)),
            Order::Carry
        );
        assert_eq!(d.activity(), MowerActivity::Charging);
        d.report(&report(0.97, report_flags::DOCKED), 1);
        for i in 0..200 {
            d.report(&report(0.97, report_flags::DOCKED), i);
        }
        assert_eq!(
            d.step(10_000, Phase::Driving, Some(Errand::Docked)),
            Order::Leave
        );
        assert_eq!(
            d.step(20_000, Phase::Driving, Some(Errand::Leave)),
            Order::Carry
        );
        assert_eq!(d.activity(), MowerActivity::Leaving);
        // Docked with the plan done: it stays.
        let done = d.step(25_000, Phase::Completed, Some(Errand::Docked));
        assert_eq!(done, Order::Carry);
        assert_eq!(d.step(30_000, Phase::Completed, None), Order::GoHome);
        assert_eq!(d.home_reason(), Some(HomeReason::Done));
        // Each stretch counts for what the mower did in it.
        assert_eq!(d.counts().charging_ms, 20_000 + 5_000);
    }

    #[test]
    fn a_lift_is_an_error_until_the_owner_starts_it_standing() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(0.8, MOWING | report_flags::LIFTED), 0);
        assert_eq!(d.step(0, Phase::Driving, None), Order::Carry);
        assert_eq!(d.activity(), MowerActivity::Error);
        assert_eq!(d.fault(), Some(Fault::Lifted));
        assert!(!d.owner_start(), "still in the air");
        d.report(&report(0.8, 0), 10);
        assert_eq!(d.step(10, Phase::Driving, None), Order::Carry);
        assert_eq!(d.activity(), MowerActivity::Error, "set down: still held");
        assert!(d.owner_start());
        d.step(20, Phase::Driving, None);
        assert_eq!(d.activity(), MowerActivity::Mowing);
    }

    #[test]
    fn sent_home_it_stays_until_started_and_a_failed_docking_is_an_error() {
        let mut d = Day::new(policy("mon-sun 00:00-24:00"), DayCounts::default());
        d.report(&report(1.0, report_flags::DOCKED), 0);
        d.owner_dock();
        assert_eq!(
            d.step(0, Phase::Driving, Some(Errand::Docked)),
            Order::Carry
        );
        assert!(d.owner_start());
        assert_eq!(
            d.step(1, Phase::Driving, Some(Errand::Docked)),
            Order::Leave
        );
        for e in [
            ErrandEvent::DockTried,
            ErrandEvent::DockMissed,
            ErrandEvent::Resumed,
        ] {
            d.errand(e, 2);
        }
        d.errand(ErrandEvent::DockFailed, 2);
        d.step(2, Phase::Driving, Some(Errand::ToDock));
        assert_eq!(d.activity(), MowerActivity::Error);
        let c = d.counts();
        assert_eq!(
            (c.dockings_tried, c.resumes, c.fault),
            (1, 1, Some(Fault::Stuck))
        );
        assert!(d.take_changed() && !d.take_changed());
    }
}
