//! The simulated body beyond wheels and range sensors (sans-IO): the
//! battery pack (drained by the wheels, the blade and the electronics,
//! charged on the dock, by `tankerino_model::battery`), the dock's
//! charging contacts, the rain sensor under the weather script, and the
//! lift sensor under the `lift@T+D` faults; with the figures the report's
//! `day` section takes from the ground truth: energy used, charges,
//! dockings, time charging, strandings and how fast a lift stopped the
//! wheels and the blade.

use tankerino_config::day::{in_spans, week_minute, DockPose, Schedule, Shower};
use tankerino_model::battery;

use crate::robot::RobotState;

/// The pack's state of charge at which its protection cuts the motors off:
/// the mower is stranded where it stands.
pub const FLAT_SOC: f64 = 0.0;

/// The body's state and what it counted.
#[derive(Clone, Debug)]
pub struct Body {
    /// The pack's usable energy, Wh.
    pub capacity_wh: f64,
    /// The energy in the pack now, Wh.
    pub energy_wh: f64,
    /// The dock, if the mission has one.
    pub dock: Option<DockPose>,
    /// The body's radius, metres (where the contacts sit).
    pub body_radius: f64,
    /// When it rains.
    pub weather: Vec<Shower>,
    /// When someone lifts the mower.
    pub lifts: Vec<Shower>,
    /// Simulated time of the last step, ms.
    pub now_ms: u64,
    /// The contacts touched the dock at the last step.
    pub on_contacts: bool,
    /// The pack is flat: the motors get no power.
    pub flat: bool,
    /// What the pack gave the mower, Wh.
    pub energy_used_wh: f64,
    /// Times the contacts closed with a pack not full.
    pub charges: u32,
    /// Times the contacts closed.
    pub contacts_made: u32,
    /// Simulated ms on the dock with the charger pushing current.
    pub charging_ms: u64,
    /// Times the pack went flat away from the dock.
    pub stranded: u32,
    /// Lifts begun, and the longest time from a lift to wheels and blade
    /// stopped, ms.
    pub lift_stops: u32,
    /// See [`Body::lift_stops`].
    pub lift_stop_ms_max: u64,
    /// The lift under way and whether its stop was seen.
    lift_pending: Option<u64>,
    /// Stepped before: contacts found closed at the first step (a mower
    /// that starts in its dock) are no docking.
    started: bool,
    /// The pack never runs down (a mission without a day): its energy is
    /// counted, but it stays full.
    unlimited: bool,
    /// The owner's mowing windows and the minute of the week the run
    /// started at, where the mission has a day.
    schedule: Option<(Schedule, u32)>,
    /// Simulated ms the blade turned outside every mowing window.
    pub blade_outside_window_ms: u64,
}

impl Body {
    /// A full pack of `capacity_wh`, with `dock`, `weather` and `lifts`.
    pub fn new(
        capacity_wh: f64,
        dock: Option<DockPose>,
        body_radius: f64,
        weather: Vec<Shower>,
        lifts: Vec<Shower>,
    ) -> Self {
        Self {
            capacity_wh,
            energy_wh: capacity_wh,
            dock,
            body_radius,
            weather,
            lifts,
            now_ms: 0,
            on_contacts: false,
            flat: false,
            energy_used_wh: 0.0,
            charges: 0,
            contacts_made: 0,
            charging_ms: 0,
            stranded: 0,
            lift_stops: 0,
            lift_stop_ms_max: 0,
            lift_pending: None,
            started: false,
            unlimited: false,
            schedule: None,
            blade_outside_window_ms: 0,
        }
    }

    /// The same body under the owner's `schedule`, the run starting at
    /// `start_minute` of the week: the blade's time outside its windows is
    /// counted.
    pub fn with_schedule(mut self, schedule: Schedule, start_minute: u32) -> Self {
        self.schedule = Some((schedule, start_minute));
        self
    }

    /// The owner's new windows, from now on (the run's start stays).
    pub fn set_schedule(&mut self, schedule: Schedule) {
        if let Some((s, _)) = &mut self.schedule {
            *s = schedule;
        }
    }

    /// Whether a mowing window is open at simulated time `now_ms` (always
    /// without a schedule).
    fn window_open(&self, now_ms: u64) -> bool {
        self.schedule
            .as_ref()
            .is_none_or(|(s, start)| s.is_open(week_minute(*start, now_ms)))
    }

    /// The same body with a pack that never runs down: a mission without
    /// a day mows as the thesis robot did, on a pack that lasts.
    pub fn unlimited(mut self) -> Self {
        self.unlimited = true;
        self
    }

    /// A pack that never runs down, no dock, no rain, no lifts: the body
    /// of a mission without a day.
    pub fn bare(body_radius: f64) -> Self {
        Self::new(
            battery::DEFAULT_CAPACITY_WH,
            None,
            body_radius,
            Vec::new(),
            Vec::new(),
        )
        .unlimited()
    }

    /// The state of charge, 0..1.
    pub fn soc(&self) -> f64 {
        (self.energy_wh / self.capacity_wh).clamp(0.0, 1.0)
    }

    /// What the mower draws now with `duty` set and the blade as `state`
    /// says, W; the motors draw nothing from a flat pack.
    fn load_w(&self, state: &RobotState, duty: (i16, i16)) -> f64 {
        let d = (f64::from(duty.0.unsigned_abs()) + f64::from(duty.1.unsigned_abs())) / 510.0;
        battery::load_w(d, state.blade_on)
    }

    /// What the dock pushes into the pack now, W (0 off the dock).
    pub fn charge_w(&self) -> f64 {
        if self.on_contacts {
            battery::charge_w(self.soc())
        } else {
            0.0
        }
    }

    /// Whether the body is lifted at the last step's time.
    pub fn lifted(&self) -> bool {
        in_spans(&self.lifts, self.now_ms)
    }

    /// Whether the rain sensor is wet at the last step's time.
    pub fn wet(&self) -> bool {
        in_spans(&self.weather, self.now_ms)
    }

    /// The pack's terminal voltage now, V.
    pub fn pack_volts(&self, state: &RobotState, duty: (i16, i16)) -> f64 {
        let net = if self.on_contacts {
            // On the dock the charger feeds the electronics too.
            -self.charge_w()
        } else {
            self.load_w(state, duty)
        };
        battery::terminal_volts(self.soc(), net)
    }

    /// Advances the body to `now_ms` over `dt_s` seconds with the mower at
    /// `state` under `duty`: the contacts, the pack drained or charged,
    /// the pack going flat.
    pub fn step(&mut self, now_ms: u64, dt_s: f64, state: &RobotState, duty: (i16, i16)) {
        self.now_ms = now_ms;
        if state.blade_on && !self.window_open(now_ms) {
            self.blade_outside_window_ms += (dt_s * 1000.0).round() as u64;
        }
        let touch = self
            .dock
            .is_some_and(|d| d.contacts_touch(self.body_radius, state.x, state.y, state.theta));
        if touch && !self.on_contacts && std::mem::replace(&mut self.started, true) {
            self.contacts_made += 1;
            if self.soc() < battery::FULL_SOC {
                self.charges += 1;
            }
        }
        self.started = true;
        self.on_contacts = touch;
        if touch {
            let w = self.charge_w();
            if w > 0.0 {
                self.charging_ms += (dt_s * 1000.0).round() as u64;
            }
            self.energy_wh = (self.energy_wh + w * dt_s / 3600.0).min(self.capacity_wh);
            if self.soc() > FLAT_SOC {
                self.flat = false;
            }
        } else if !self.flat {
            let used = self.load_w(state, duty) * dt_s / 3600.0;
            self.energy_used_wh += used;
            if !self.unlimited {
                self.energy_wh -= used;
            }
            if self.energy_wh <= FLAT_SOC * self.capacity_wh {
                self.energy_wh = 0.0;
                self.flat = true;
                self.stranded += 1;
                tracing::warn!(
                    x = state.x,
                    y = state.y,
                    "the pack went flat away from the dock"
                );
            }
        }
    }

    /// After the firmware's control step at the current time: notes how
    /// long a lift under way took to stop the wheels (`duty`) and the
    /// blade.
    pub fn observe_lift(&mut self, duty: (i16, i16), blade_on: bool) {
        let lift = self
            .lifts
            .iter()
            .find(|s| self.now_ms >= s.start_ms && self.now_ms < s.start_ms + s.duration_ms)
            .map(|s| s.start_ms);
        if let Some(start) = lift.filter(|&s| self.lift_pending != Some(s)) {
            if duty == (0, 0) && !blade_on {
                self.lift_stops += 1;
                self.lift_stop_ms_max = self.lift_stop_ms_max.max(self.now_ms - start);
                self.lift_pending = Some(start);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dock() -> DockPose {
        DockPose::parse("5,5,0").unwrap()
    }

    #[test]
    fn the_pack_drains_by_what_runs_and_charges_on_the_dock() {
        let mut b = Body::new(10.0, Some(dock()), 0.125, vec![], vec![]);
        let away = RobotState {
            x: 1.0,
            y: 1.0,
            blade_on: true,
            ..Default::default()
        };
        for i in 0..3600 {
            b.step(i * 1000, 1.0, &away, (200, 200));
        }
        let used = battery::load_w(200.0 / 255.0, true);
        assert!(
            (b.energy_used_wh - used.min(10.0)).abs() < 0.05,
            "{}",
            b.energy_used_wh
        );
        assert!(
            b.flat && b.stranded == 1,
            "{used} W for an hour empties 10 Wh"
        );
        let (x, y, theta) = dock().docked(0.125);
        let docked = RobotState {
            x,
            y,
            theta,
            ..Default::default()
        };
        b.step(3_600_000, 1.0, &docked, (0, 0));
        assert!(b.on_contacts && !b.flat);
        assert_eq!((b.contacts_made, b.charges), (1, 1));
        let mut t = 3_601_000;
        while b.soc() < battery::FULL_SOC {
            b.step(t, 1.0, &docked, (0, 0));
            t += 1000;
        }
        // 9 Wh at the full rate and the taper above it.
        let hours = (t - 3_600_000) as f64 / 3.6e6;
        assert!(hours > 9.0 / battery::CHARGE_W && hours < 0.5, "{hours} h");
        assert!(b.charging_ms > 0);
        assert!(b.pack_volts(&docked, (0, 0)) > battery::pack_ocv(b.soc()));
    }

    #[test]
    fn a_mission_without_a_day_never_runs_its_pack_down() {
        let mut b = Body::bare(0.125);
        let s = RobotState {
            blade_on: true,
            ..Default::default()
        };
        for i in 0..10_000 {
            b.step(i * 1000, 1.0, &s, (255, 255));
        }
        assert!(!b.flat && b.stranded == 0 && b.soc() == 1.0);
        assert!(b.energy_used_wh > 100.0);
    }

    #[test]
    fn a_mower_that_starts_docked_is_on_its_contacts_without_a_docking() {
        let mut b = Body::new(10.0, Some(dock()), 0.125, vec![], vec![]);
        let (x, y, theta) = dock().docked(0.125);
        let docked = RobotState {
            x,
            y,
            theta,
            ..Default::default()
        };
        b.step(0, 0.0, &docked, (0, 0));
        assert!(b.on_contacts);
        assert_eq!((b.contacts_made, b.charges), (0, 0));
    }

    #[test]
    fn a_lift_is_timed_until_wheels_and_blade_stop() {
        let lift = Shower {
            start_ms: 1_000,
            duration_ms: 500,
        };
        let mut b = Body::new(10.0, None, 0.125, vec![], vec![lift]);
        let s = RobotState::default();
        b.step(990, 0.01, &s, (200, 200));
        assert!(!b.lifted());
        b.step(1_000, 0.01, &s, (200, 200));
        assert!(b.lifted());
        b.observe_lift((200, 200), true);
        b.step(1_010, 0.01, &s, (200, 200));
        b.observe_lift((0, 0), false);
        b.step(1_020, 0.01, &s, (0, 0));
        b.observe_lift((0, 0), false);
        assert_eq!((b.lift_stops, b.lift_stop_ms_max), (1, 10));
        b.step(1_500, 0.01, &s, (0, 0));
        assert!(!b.lifted());
    }
}
