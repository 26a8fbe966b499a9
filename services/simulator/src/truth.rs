//! Ground-truth accounting: what the robot really mowed, hit and did,
//! independent of what it believes.

use std::collections::{HashMap, VecDeque};

use tankerino_map::reach::reachable_cells;
use tankerino_map::{Cell, GridMap};
use tankerino_model::angle::wrap;

use crate::garden_truth::GardenTruth;
use crate::robot::RobotState;

/// Counts turns the way the coverage scorer does: heading changes of over
/// 1 degree between 2 cm samples belong to one turn while they are less
/// than 0.3 m apart; a turn counts when it adds up to over 30 degrees.
#[derive(Clone, Debug, Default)]
pub struct TurnCounter {
    last_point: Option<(f64, f64)>,
    last_heading: Option<f64>,
    travelled: f64,
    last_turn_at: Option<f64>,
    run_deg: f64,
    done_turns: u32,
    /// Sum of absolute heading change, degrees.
    pub turning_deg: f64,
}

/// Spacing of the samples the turn counter looks at, metres.
pub const TURN_SAMPLE_M: f64 = 0.02;
const TURN_GAP_M: f64 = 0.30;

impl TurnCounter {
    /// Feeds the robot's position; samples are taken every [`TURN_SAMPLE_M`].
    pub fn feed(&mut self, x: f64, y: f64) {
        let Some((lx, ly)) = self.last_point else {
            self.last_point = Some((x, y));
            return;
        };
        let d = (x - lx).hypot(y - ly);
        if d < TURN_SAMPLE_M {
            return;
        }
        let h = (y - ly).atan2(x - lx);
        self.travelled += d;
        self.last_point = Some((x, y));
        if let Some(prev) = self.last_heading {
            let dh = wrap(h - prev).abs().to_degrees();
            self.turning_deg += dh;
            if dh > 1.0 {
                if let Some(at) = self.last_turn_at {
                    if self.travelled - at >= TURN_GAP_M {
                        self.done_turns += u32::from(self.run_deg > 30.0);
                        self.run_deg = 0.0;
                    }
                }
                self.run_deg += dh;
                self.last_turn_at = Some(self.travelled);
            }
        }
        self.last_heading = Some(h);
    }

    /// Turns so far.
    pub fn turns(&self) -> u32 {
        self.done_turns + u32::from(self.run_deg > 30.0)
    }
}

/// The simulator's ground truth of one mission.
pub struct Truth {
    map: GridMap,
    radius: f64,
    reachable: Vec<bool>,
    reachable_count: u32,
    mowed: Vec<bool>,
    mowed_count: u32,
    outside: Vec<bool>,
    outside_count: u32,
    /// Contacts with obstacles.
    pub collisions: u32,
    /// Sim time of the first contact with an obstacle, ms.
    pub first_collision_ms: Option<u64>,
    /// Sim time at which the centre was first over a non-lawn cell, ms.
    pub first_outside_ms: Option<u64>,
    /// Sim time at which an estimate was first off the true position by
    /// more than [`ERROR_BOUND_M`], ms.
    pub first_error_over_ms: Option<u64>,
    /// Distance travelled by the centre, metres.
    pub path_length_m: f64,
    /// Heading changes.
    pub turns: TurnCounter,
    executions: HashMap<u64, u32>,
    executed_twice: u32,
    executions_total: u32,
    history: VecDeque<(u64, f64, f64)>,
    err_sq_sum: f64,
    err_n: u64,
    err_max: f64,
    garden: Option<GardenTruth>,
    /// For each cell, the bout that first cut it (0: uncut).
    cut_bout: Vec<u32>,
    /// Bouts of mowing: the first blade turning after the mower left its
    /// dock starts the next (the first bout is the mission's first).
    bout: u32,
    /// The mower left the dock: the blade's next turning starts a bout.
    bout_pending: bool,
    /// Metres driven with the blade on in this bout.
    bout_blade_m: f64,
    double_mowed_cells: u32,
}

/// After a resume, lawn that an earlier bout cut and this one cuts again
/// within its first this many metres with the blade on is counted as
/// double-mowed.
pub const RESUME_WINDOW_M: f64 = 1.0;

/// The position error the localization targets allow at most, metres.
pub const ERROR_BOUND_M: f64 = 0.25;

/// How long true poses are kept to compare estimates against, milliseconds.
const HISTORY_MS: u64 = 10_000;

impl Truth {
    /// Accounting on `map` for a cutting disk of `cut_width` starting at `start`.
    pub fn new(map: GridMap, cut_width: f64, start: (f64, f64)) -> Self {
        let reachable = reachable_cells(&map, start, cut_width);
        let reachable_count = reachable.iter().filter(|&&r| r).count() as u32;
        let n = reachable.len();
        Self {
            map,
            radius: cut_width / 2.0,
            reachable,
            reachable_count,
            mowed: vec![false; n],
            mowed_count: 0,
            outside: vec![false; n],
            outside_count: 0,
            collisions: 0,
            first_collision_ms: None,
            first_outside_ms: None,
            first_error_over_ms: None,
            path_length_m: 0.0,
            turns: TurnCounter::default(),
            executions: HashMap::new(),
            executed_twice: 0,
            executions_total: 0,
            history: VecDeque::new(),
            err_sq_sum: 0.0,
            err_n: 0,
            err_max: 0.0,
            garden: None,
            cut_bout: vec![0; n],
            bout: 0,
            bout_pending: true,
            bout_blade_m: 0.0,
            double_mowed_cells: 0,
        }
    }

    /// The mower left its dock, or the power came back after a cut: the
    /// blade's next turning is a resume.
    pub fn bout_ended(&mut self) {
        self.bout_pending = true;
    }

    /// Lawn cut again within [`RESUME_WINDOW_M`] of each resume that an
    /// earlier bout had cut, square metres.
    pub fn double_mowed_m2(&self) -> f64 {
        f64::from(self.double_mowed_cells) * self.map.resolution().powi(2)
    }

    /// Bouts of mowing after the first: the resumes the truth saw.
    pub fn resumes(&self) -> u32 {
        self.bout.saturating_sub(1)
    }

    /// The same accounting on an owner's garden: only lawn cells count as
    /// reachable, and [`GardenTruth`] keeps the rest.
    pub fn with_garden(mut self, garden: GardenTruth) -> Self {
        for y in 0..self.map.height() {
            for x in 0..self.map.width() {
                let i = self.map.index(x, y);
                let (cx, cy) = self.map.cell_center(x as i64, y as i64);
                if self.reachable[i] && !garden.on_lawn(cx, cy) {
                    self.reachable[i] = false;
                    self.reachable_count -= 1;
                }
            }
        }
        self.garden = Some(garden);
        self
    }

    /// The garden part, on an owner's garden.
    pub fn garden(&self) -> Option<&GardenTruth> {
        self.garden.as_ref()
    }

    /// Records the robot at `state` at sim time `now_ms`, after it moved `moved` metres.
    pub fn observe(&mut self, now_ms: u64, state: &RobotState, moved: f64, new_contact: bool) {
        self.path_length_m += moved;
        self.collisions += u32::from(new_contact);
        if new_contact && self.first_collision_ms.is_none() {
            self.first_collision_ms = Some(now_ms);
            tracing::warn!(
                sim_s = now_ms as f64 / 1000.0,
                x = state.x,
                y = state.y,
                "ground truth: first collision"
            );
        }
        self.turns.feed(state.x, state.y);
        let (cx, cy) = self.map.world_to_cell(state.x, state.y);
        if self.map.get(cx, cy) != Cell::Free && cx >= 0 && cy >= 0 {
            let (cx, cy) = (cx as usize, cy as usize);
            if cx < self.map.width() && cy < self.map.height() {
                let i = self.map.index(cx, cy);
                if !self.outside[i] {
                    self.outside[i] = true;
                    self.outside_count += 1;
                    if self.first_outside_ms.is_none() {
                        self.first_outside_ms = Some(now_ms);
                        tracing::warn!(
                            sim_s = now_ms as f64 / 1000.0,
                            x = state.x,
                            y = state.y,
                            "ground truth: first outside-area cell"
                        );
                    }
                }
            }
        }
        if let Some(g) = self.garden.as_mut() {
            g.observe(state.x, state.y, moved, state.blade_on);
        }
        let reach = (self.radius / self.map.resolution()).ceil() as i64 + 1;
        // Only a turning blade mows.
        let reach = if state.blade_on { reach } else { -1 };
        if state.blade_on {
            if std::mem::take(&mut self.bout_pending) {
                self.bout += 1;
                self.bout_blade_m = 0.0;
            }
            self.bout_blade_m += moved;
        }
        let in_window = self.bout > 1 && self.bout_blade_m <= RESUME_WINDOW_M;
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let (nx, ny) = (cx + dx, cy + dy);
                if nx < 0
                    || ny < 0
                    || nx as usize >= self.map.width()
                    || ny as usize >= self.map.height()
                {
                    continue;
                }
                let (px, py) = self.map.cell_center(nx, ny);
                if (px - state.x).hypot(py - state.y) <= self.radius + 1e-9 {
                    let i = self.map.index(nx as usize, ny as usize);
                    if !self.mowed[i] {
                        self.mowed[i] = true;
                        self.cut_bout[i] = self.bout;
                        if self.reachable[i] {
                            self.mowed_count += 1;
                        }
                    } else if in_window && self.cut_bout[i] < self.bout {
                        self.cut_bout[i] = self.bout;
                        if self.reachable[i] {
                            self.double_mowed_cells += 1;
                        }
                    }
                }
            }
        }
        if self.history.back().is_none_or(|&(t, _, _)| now_ms > t) {
            self.history.push_back((now_ms, state.x, state.y));
        }
        while self
            .history
            .front()
            .is_some_and(|&(t, _, _)| t + HISTORY_MS < now_ms)
        {
            self.history.pop_front();
        }
    }

    /// Records that the firmware executed command `id`.
    pub fn executed(&mut self, id: u64) {
        self.executions_total += 1;
        let n = self.executions.entry(id).or_insert(0);
        *n += 1;
        if *n == 2 {
            self.executed_twice += 1;
        }
    }

    /// Compares an estimate valid at sim time `at_ms` with the true position then.
    pub fn estimate(&mut self, at_ms: u64, x: f64, y: f64) {
        let Some(&(_, tx, ty)) = self
            .history
            .iter()
            .min_by_key(|&&(t, _, _)| t.abs_diff(at_ms))
            .filter(|&&(t, _, _)| t.abs_diff(at_ms) <= 50)
        else {
            return;
        };
        let e = (x - tx).hypot(y - ty);
        self.err_sq_sum += e * e;
        self.err_n += 1;
        self.err_max = self.err_max.max(e);
        if e > ERROR_BOUND_M && self.first_error_over_ms.is_none() {
            self.first_error_over_ms = Some(at_ms);
            tracing::warn!(
                sim_s = at_ms as f64 / 1000.0,
                error_m = e,
                "ground truth: first pose error over 0.25 m"
            );
        }
    }

    /// Reachable cells.
    pub fn reachable_count(&self) -> u32 {
        self.reachable_count
    }

    /// Reachable cells mowed.
    pub fn mowed_count(&self) -> u32 {
        self.mowed_count
    }

    /// The mowed cells' area, square metres.
    pub fn mowed_m2(&self) -> f64 {
        f64::from(self.mowed_count) * self.map.resolution() * self.map.resolution()
    }

    /// What was mowed, as a map on the mission's grid: reachable cells the
    /// cutting disk went over are free, reachable cells it missed unknown,
    /// cells the disk cannot reach occupied (written as a PNG in
    /// map_server's colours, the missed cells stand out grey).
    pub fn mowed_map(&self) -> GridMap {
        let mut m = self.map.clone();
        for y in 0..m.height() {
            for x in 0..m.width() {
                let i = m.index(x, y);
                let cell = match (self.reachable[i], self.mowed[i]) {
                    (true, true) => Cell::Free,
                    (true, false) => Cell::Unknown,
                    (false, _) => Cell::Occupied,
                };
                m.set(x, y, cell);
            }
        }
        m
    }

    /// Distinct non-lawn cells the centre has been over.
    pub fn outside_count(&self) -> u32 {
        self.outside_count
    }

    /// Commands executed, and IDs executed more than once.
    pub fn executions(&self) -> (u32, u32) {
        (self.executions_total, self.executed_twice)
    }

    /// RMS and max error of the estimates so far, metres.
    pub fn pose_errors(&self) -> (f64, f64) {
        if self.err_n == 0 {
            return (0.0, 0.0);
        }
        ((self.err_sq_sum / self.err_n as f64).sqrt(), self.err_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lawn_cut_again_after_a_resume_is_counted_near_the_resume_only() {
        let map = GridMap::new(100, 20, 0.05, (0.0, 0.0), Cell::Free);
        let mut t = Truth::new(map, 0.25, (0.2, 0.5));
        let drive = |t: &mut Truth, from: f64, to: f64, blade: bool| {
            let mut x = from;
            while x < to {
                let s = RobotState {
                    x,
                    y: 0.5,
                    blade_on: blade,
                    ..Default::default()
                };
                t.observe(0, &s, 0.01, false);
                x += 0.01;
            }
        };
        drive(&mut t, 0.2, 2.0, true);
        assert_eq!(t.double_mowed_m2(), 0.0);
        // Home and back: the blade starts again 10 cm behind where it
        // stopped, and cuts on along the same line.
        t.bout_ended();
        drive(&mut t, 1.9, 4.5, true);
        let twice = t.double_mowed_m2();
        // About a disk and a 10 cm strip of it, not the 2.5 m driven on.
        assert!(twice > 0.04 && twice < 0.12, "{twice}");
        assert_eq!(t.resumes(), 1);
        // Back over old lawn far from any resume: not counted.
        drive(&mut t, 0.2, 4.0, true);
        assert_eq!(t.double_mowed_m2(), twice);
    }

    #[test]
    fn counts_a_u_turn_once_and_a_corner_once() {
        let mut t = TurnCounter::default();
        let mut x = 0.0;
        while x < 2.0 {
            t.feed(x, 0.0);
            x += 0.01;
        }
        // U-turn made of two corners 0.25 m apart.
        let mut y = 0.0;
        while y < 0.25 {
            t.feed(2.0, y);
            y += 0.01;
        }
        let mut x = 2.0;
        while x > 0.0 {
            t.feed(x, 0.25);
            x -= 0.01;
        }
        assert_eq!(t.turns(), 1);
        let mut y = 0.25;
        while y < 2.0 {
            t.feed(0.0, y);
            y += 0.01;
        }
        assert_eq!(t.turns(), 2);
        assert!((t.turning_deg - 270.0).abs() < 5.0, "{}", t.turning_deg);
    }

    #[test]
    fn records_when_the_centre_first_leaves_the_lawn() {
        let mut m = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Free);
        m.set(15, 10, Cell::Occupied);
        let mut t = Truth::new(m, 0.25, (1.0, 1.0));
        let on = |x: f64| RobotState {
            x,
            y: 1.05,
            ..Default::default()
        };
        t.observe(100, &on(1.0), 0.0, false);
        assert_eq!(t.first_outside_ms, None);
        t.observe(200, &on(1.55), 0.0, false);
        t.observe(300, &on(1.56), 0.0, false);
        assert_eq!((t.first_outside_ms, t.outside_count()), (Some(200), 1));
    }

    #[test]
    fn mows_a_disk_and_logs_double_execution() {
        let m = GridMap::new(20, 20, 0.1, (0.0, 0.0), Cell::Free);
        let mut t = Truth::new(m, 0.25, (1.0, 1.0));
        let mut s = RobotState {
            x: 1.0,
            y: 1.0,
            ..Default::default()
        };
        t.observe(0, &s, 0.0, false);
        assert_eq!(t.mowed_count(), 0, "a blade at rest cuts nothing");
        s.blade_on = true;
        t.observe(0, &s, 0.0, false);
        // Only the 2 x 2 cells around (1.0, 1.0) have their centres within
        // 0.125 m of it; the next ring is 0.158 m away.
        assert_eq!(t.mowed_count(), 4);
        let mowed = t.mowed_map();
        let count = |c: Cell| mowed.cells().iter().filter(|&&x| x == c).count();
        assert_eq!(count(Cell::Free), 4, "the mowed cells are free");
        assert_eq!(mowed.get(9, 9), Cell::Free);
        // The disk cannot reach the border ring: occupied; the rest missed.
        assert_eq!(mowed.get(0, 0), Cell::Occupied);
        assert_eq!(count(Cell::Unknown), t.reachable_count() as usize - 4);
        assert_eq!((t.first_collision_ms, t.first_outside_ms), (None, None));
        t.observe(10, &s, 0.0, true);
        t.observe(20, &s, 0.0, true);
        assert_eq!(t.first_collision_ms, Some(10));
        t.executed(3);
        t.executed(3);
        t.executed(4);
        assert_eq!(t.executions(), (3, 1));
        t.estimate(0, 1.03, 1.04);
        assert!((t.pose_errors().1 - 0.05).abs() < 1e-9);
        assert_eq!(t.first_error_over_ms, None);
        t.estimate(20, 1.3, 1.0);
        t.estimate(20, 1.4, 1.0);
        assert_eq!(t.first_error_over_ms, Some(20));
    }
}
