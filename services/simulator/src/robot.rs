//! Physics of the simulated differential-drive robot: motor lag, wheel
//! slip, body motion, and contact with obstacles.

use tankerino_model::angle::wrap;

use crate::noise::{NoiseModel, NoiseSource};
use crate::world::World;

/// Physical constants of the simulated robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chassis {
    /// Wheel ground speed at full duty, m/s.
    pub max_wheel_speed: f64,
    /// Time constant of the motors' response, seconds.
    pub motor_tau: f64,
    /// Distance between the wheels, metres.
    pub wheel_base: f64,
    /// Radius of the body, metres.
    pub body_radius: f64,
}

impl Chassis {
    /// The thesis robot with a body of `body_radius`.
    pub fn thesis(body_radius: f64) -> Self {
        Self {
            max_wheel_speed: f64::from(tankerino_model::robot::MAX_WHEEL_SPEED_MPS),
            motor_tau: f64::from(tankerino_model::robot::MOTOR_TAU_MS) / 1000.0,
            wheel_base: 0.30,
            body_radius,
        }
    }

    /// The ground speed on a straight at the firmware's cruise duty, m/s:
    /// the speed a mission would keep if it never slowed or stopped.
    pub fn cruise_mps(&self, params: &tankerino_firmware::hal::RobotParams) -> f64 {
        f64::from(params.cruise_duty) / 255.0 * self.max_wheel_speed
    }
}

/// Contact tolerance: the body touches an obstacle when its centre is this
/// much closer to a solid cell's centre than its radius.
pub use tankerino_config::CONTACT_TOLERANCE_M;
/// The body cannot push deeper than this into an obstacle.
pub const MAX_PENETRATION_M: f64 = 0.06;

/// The robot's true state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotState {
    /// Position, metres.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Heading, radians.
    pub theta: f64,
    /// Wheel ground speeds, m/s.
    pub v_left: f64,
    /// See `v_left`.
    pub v_right: f64,
    /// Cumulative wheel travel as the encoders see it (signed), metres.
    pub wheel_left: f64,
    /// See `wheel_left`.
    pub wheel_right: f64,
    /// Physics steps taken (sensors take one fresh reading per step).
    pub steps: u64,
    /// The motion under way and its slip (see [`Slip`]).
    pub slip: Slip,
    /// The cutting motor runs. The board sets it as the firmware says
    /// ([`tankerino_firmware::hal::Blade`]); the firmware turns it off at
    /// boot, so a board reset turns it off.
    pub blade_on: bool,
}

/// What the wheels are doing, and the slip drawn for it: each straight
/// run and each spin draws its own slip when its command starts, as the
/// ground under the robot changes from move to move, and keeps it while
/// the wheels coast after the motors stop.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Slip {
    /// Standing still.
    #[default]
    Stopped,
    /// Both wheels the same way.
    Run {
        /// Wheel travel since the run began, metres.
        run_m: f64,
        /// The run's maximum slip fraction.
        max: f64,
        /// Left wheel's slip minus the right's, fraction.
        diff: f64,
        /// The motors are off and the wheels coast.
        coasting: bool,
    },
    /// Wheels opposite: turning on the spot.
    Spin {
        /// Fraction by which the body turns less than the wheels.
        scrub: f64,
        /// Difference of the wheels' ground travel, fraction.
        asym: f64,
        /// The motors are off and the wheels coast.
        coasting: bool,
    },
}

/// Speed under which a wheel counts as stopped, m/s.
const STOPPED_SPEED: f64 = 1e-3;

impl Slip {
    /// The slip state after one step with `duty`, drawing a new slip when
    /// a new motion starts.
    fn next(
        self,
        duty: (i16, i16),
        state: &RobotState,
        noise: &NoiseModel,
        rng: &mut NoiseSource,
    ) -> Slip {
        let straight = duty.0 != 0 && duty.1 != 0 && (duty.0 > 0) == (duty.1 > 0);
        let spin = duty.0 != 0 && duty.1 != 0 && (duty.0 > 0) != (duty.1 > 0);
        let still = state.v_left.abs() < STOPPED_SPEED && state.v_right.abs() < STOPPED_SPEED;
        let off = duty == (0, 0);
        match self {
            Slip::Run {
                coasting: false, ..
            } if straight => self,
            Slip::Spin {
                coasting: false, ..
            } if spin => self,
            // A new command: the ground under the robot has changed.
            _ if straight => Slip::Run {
                run_m: 0.0,
                max: (noise.run_slip_max_mean + rng.gauss(noise.run_slip_max_sigma))
                    .clamp(0.0, 0.5),
                diff: rng.gauss(noise.run_slip_diff_sigma),
                coasting: false,
            },
            _ if spin => Slip::Spin {
                scrub: (noise.turn_slip_mean + rng.gauss(noise.turn_slip_sigma)).clamp(-0.2, 0.5),
                asym: rng.gauss(noise.turn_asym_sigma),
                coasting: false,
            },
            _ if still => Slip::Stopped,
            // The motors are off: the wheels coast on with the move's slip.
            Slip::Run {
                run_m, max, diff, ..
            } if off => Slip::Run {
                run_m,
                max,
                diff,
                coasting: true,
            },
            Slip::Spin { scrub, asym, .. } if off => Slip::Spin {
                scrub,
                asym,
                coasting: true,
            },
            other => other,
        }
    }
}

/// What one physics step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepResult {
    /// The body started touching an obstacle in this step.
    pub new_contact: bool,
    /// The body touches an obstacle.
    pub in_contact: bool,
    /// Distance the centre moved, metres.
    pub moved: f64,
}

/// The physics of one robot in one world.
pub struct Physics<'w> {
    /// The robot's build.
    pub chassis: Chassis,
    /// Its actuator noise.
    pub noise: NoiseModel,
    /// The garden.
    pub world: &'w World,
}

impl Physics<'_> {
    /// Advances `state` by `dt` seconds under motor duties `duty`.
    pub fn step(
        &self,
        state: &mut RobotState,
        duty: (i16, i16),
        dt: f64,
        rng: &mut NoiseSource,
        was_in_contact: bool,
    ) -> StepResult {
        step(
            state,
            duty,
            dt,
            &self.chassis,
            &self.noise,
            rng,
            self.world,
            was_in_contact,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn step(
    state: &mut RobotState,
    duty: (i16, i16),
    dt: f64,
    chassis: &Chassis,
    noise: &NoiseModel,
    rng: &mut NoiseSource,
    world: &World,
    was_in_contact: bool,
) -> StepResult {
    let target_left = f64::from(duty.0) / 255.0 * chassis.max_wheel_speed;
    let target_right = f64::from(duty.1) / 255.0 * chassis.max_wheel_speed * noise.right_motor_gain;
    let k = (dt / chassis.motor_tau).min(1.0);
    state.v_left += (target_left - state.v_left) * k;
    state.v_right += (target_right - state.v_right) * k;
    let wheel_l = state.v_left * dt;
    let wheel_r = state.v_right * dt;
    state.steps += 1;
    state.slip = state.slip.next(duty, state, noise, rng);
    // The ground moves differently from the wheels: the motion's slip,
    // and a little white slip on top.
    let (frac_l, frac_r) = match &mut state.slip {
        Slip::Stopped => (0.0, 0.0),
        Slip::Run {
            run_m, max, diff, ..
        } => {
            *run_m += (wheel_l.abs() + wheel_r.abs()) / 2.0;
            let f = noise.run_slip_at(*run_m, *max);
            (f + *diff / 2.0, f - *diff / 2.0)
        }
        Slip::Spin { scrub, asym, .. } => (*scrub + *asym / 2.0, *scrub - *asym / 2.0),
    };
    let ground_l = wheel_l * (1.0 - frac_l + rng.gauss(noise.slip_sigma));
    let ground_r = wheel_r * (1.0 - frac_r + rng.gauss(noise.slip_sigma));
    let ds = (ground_l + ground_r) / 2.0;
    let dtheta = (ground_r - ground_l) / chassis.wheel_base;
    let mid = state.theta + dtheta / 2.0;
    let (nx, ny) = (state.x + ds * mid.cos(), state.y + ds * mid.sin());
    let look = chassis.body_radius + 0.2;
    let before = world.clearance(state.x, state.y, look);
    let after = world.clearance(nx, ny, look);
    let limit = chassis.body_radius - MAX_PENETRATION_M;
    let mut moved = 0.0;
    if after < limit && after < before {
        // Blocked: the wheels stall against the obstacle; nothing moves
        // and the encoders count nothing.
        state.v_left = 0.0;
        state.v_right = 0.0;
    } else {
        moved = ds.abs();
        state.x = nx;
        state.y = ny;
        state.theta = wrap(state.theta + dtheta);
        state.wheel_left += wheel_l;
        state.wheel_right += wheel_r;
    }
    let clearance = world.clearance(state.x, state.y, look);
    let in_contact = clearance < chassis.body_radius - CONTACT_TOLERANCE_M;
    StepResult {
        new_contact: in_contact && !was_in_contact,
        in_contact,
        moved,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_config::NoiseLevel;
    use tankerino_map::{Cell, GridMap};

    fn open_world() -> World {
        World::new(GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free))
    }

    #[test]
    fn equal_duties_drive_straight_at_speed() {
        let w = open_world();
        let mut s = RobotState {
            x: 5.0,
            y: 5.0,
            ..Default::default()
        };
        let ch = Chassis::thesis(0.125);
        let n = NoiseModel::for_level(NoiseLevel::Ideal);
        let mut rng = NoiseSource::new(1);
        for _ in 0..200 {
            Physics {
                chassis: ch,
                noise: n,
                world: &w,
            }
            .step(&mut s, (255, 255), 0.01, &mut rng, false);
        }
        assert!((s.x - 5.0 - 0.585).abs() < 0.01, "{}", s.x);
        assert!((s.y - 5.0).abs() < 1e-9 && s.theta.abs() < 1e-9, "{s:?}");
        assert!((s.wheel_left - (s.x - 5.0)).abs() < 1e-9);
    }

    #[test]
    fn opposite_duties_spin_on_the_spot() {
        let w = open_world();
        let mut s = RobotState {
            x: 5.0,
            y: 5.0,
            ..Default::default()
        };
        let ch = Chassis::thesis(0.125);
        let n = NoiseModel::for_level(NoiseLevel::Ideal);
        let mut rng = NoiseSource::new(1);
        for _ in 0..50 {
            Physics {
                chassis: ch,
                noise: n,
                world: &w,
            }
            .step(&mut s, (-100, 100), 0.01, &mut rng, false);
        }
        assert!(s.theta > 0.3);
        assert!((s.x - 5.0).hypot(s.y - 5.0) < 1e-9);
    }

    #[test]
    fn a_wall_stops_the_body_and_counts_one_contact() {
        let mut m = GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..100 {
            m.set(60, y, Cell::Occupied);
        }
        let w = World::new(m);
        let mut s = RobotState {
            x: 5.0,
            y: 5.05,
            ..Default::default()
        };
        let ch = Chassis::thesis(0.125);
        let n = NoiseModel::for_level(NoiseLevel::Ideal);
        let mut rng = NoiseSource::new(1);
        let (mut contacts, mut in_contact) = (0, false);
        for _ in 0..2000 {
            let r = Physics {
                chassis: ch,
                noise: n,
                world: &w,
            }
            .step(&mut s, (200, 200), 0.01, &mut rng, in_contact);
            contacts += u32::from(r.new_contact);
            in_contact = r.in_contact;
        }
        assert_eq!(contacts, 1);
        assert!(s.x < 6.05 - 0.125 + MAX_PENETRATION_M + 0.01, "{}", s.x);
    }

    /// Runs one command of the thesis' firmware (no coasting anticipated,
    /// a 5 cm slow zone: what the thesis measured) on a simulated board
    /// until it ends and the wheels stand still; returns (ticks counted,
    /// true distance, true heading change).
    fn run_command(
        noise: NoiseModel,
        seed: u64,
        command: tankerino_firmware::link::Command,
    ) -> (f64, f64, f64) {
        use tankerino_firmware::control::Controller;
        use tankerino_firmware::hal::RobotParams;
        let w = open_world();
        let params = RobotParams {
            coast_ms: 0,
            slow_zone_ticks: 3_400,
            ..RobotParams::THESIS
        };
        let mut board = crate::board::SimBoard {
            state: RobotState {
                x: 5.0,
                y: 5.0,
                ..Default::default()
            },
            duty: (0, 0),
            world: &w,
            noise,
            rng: NoiseSource::new(seed),
            ticks_per_m: f64::from(params.ticks_per_m),
            sensor_radius: 0.125,
            lidar_angle_mdeg: 0,
            ultrasonic_cache: None,
            body: crate::body::Body::bare(0.125),
        };
        let physics = Physics {
            chassis: Chassis::thesis(0.125),
            noise,
            world: &w,
        };
        let mut c = Controller::new(params);
        c.start(1, command, 0, &mut board).unwrap();
        let mut done = false;
        for t in 0..3000u64 {
            if !done {
                done = c.step(t * 10, &mut board).finished.is_some();
            }
            physics.step(&mut board.state, board.duty, 0.01, &mut board.rng, false);
        }
        let s = board.state;
        let ticks =
            (s.wheel_left.abs() + s.wheel_right.abs()) / 2.0 * f64::from(params.ticks_per_m);
        ((ticks), (s.x - 5.0).hypot(s.y - 5.0), s.theta)
    }

    #[test]
    fn straight_moves_match_the_thesis_measurements() {
        use tankerino_firmware::link::Command;
        let realistic = NoiseModel::for_level(NoiseLevel::Realistic);
        // (commanded cm, range of measured / counted in the thesis' table:
        // 9.8 / 10.11 to 10 / 10.0, 18.7 / 19.7 to 19.5 / 19.8, 36 / 39.1
        // to 38 / 39.1, widened a little for the mean of 20 runs).
        for (cm, lo, hi) in [(10.0, 0.965, 1.0), (20.0, 0.94, 0.99), (40.0, 0.92, 0.975)] {
            let ticks = (cm / 100.0 * 68_000.0) as u32;
            let (mut counted, mut dist) = (0.0, 0.0);
            for seed in 0..20 {
                let (c, d, _) = run_command(realistic, seed, Command::Forward { ticks });
                counted += c / 20.0;
                dist += d / 20.0;
            }
            // The wheels coast past the target as the thesis' did (250 to 350 ticks).
            let over = counted - f64::from(ticks);
            assert!((150.0..500.0).contains(&over), "{cm} cm: overshoot {over}");
            let ratio = dist / (counted / 68_000.0);
            assert!(
                (lo..hi).contains(&ratio),
                "{cm} cm: went {dist}, ratio {ratio}"
            );
        }
        // The ideal mower goes exactly as far as its encoders say.
        let (c, d, th) = run_command(NoiseModel::IDEAL, 1, Command::Forward { ticks: 27_200 });
        assert!(
            (c / 68_000.0 - d).abs() < 1e-6 && th.abs() < 1e-9,
            "{c} {d}"
        );
    }

    #[test]
    fn spins_fall_short_of_the_wheels() {
        use tankerino_firmware::link::Command;
        let realistic = NoiseModel::for_level(NoiseLevel::Realistic);
        let mut turned = Vec::new();
        for seed in 0..20 {
            let (_, moved, th) = run_command(
                realistic,
                seed,
                Command::Turn {
                    left: true,
                    mdeg: 90_000,
                },
            );
            assert!(moved < 0.02, "the centre wandered {moved}");
            turned.push(th.to_degrees());
        }
        let mean = turned.iter().sum::<f64>() / turned.len() as f64;
        let var = turned.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / turned.len() as f64;
        // Wheels say a bit over 90 (coasting); the body turns about 2 % less.
        assert!((87.0..91.0).contains(&mean), "mean {mean}");
        assert!(var.sqrt() > 0.5, "no spread: {turned:?}");
        let (_, _, th) = run_command(
            NoiseModel::IDEAL,
            1,
            Command::Turn {
                left: true,
                mdeg: 90_000,
            },
        );
        assert!((th.to_degrees() - 90.0).abs() < 2.0, "{}", th.to_degrees());
    }
}
