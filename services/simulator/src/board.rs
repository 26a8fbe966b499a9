//! The HAL traits of the firmware, implemented on the simulated robot.

use tankerino_firmware::hal::{
    Attitude, Blade, Compass, Encoders, Imu, Lidar, Motors, Power, Rain, Ultrasonic,
};
use tankerino_model::angle::wrap;
use tankerino_model::sensors::{LIDAR_MAX_M, ULTRASONIC_ANGLES, ULTRASONIC_MAX_M};

use crate::body::Body;
use crate::noise::{NoiseModel, NoiseSource};
use crate::robot::RobotState;
use crate::world::World;

/// The simulated board: the robot's state seen through its sensors, and
/// driven by its actuators (the motors' duties, the blade in
/// [`RobotState::blade_on`]); the pack, the contacts, the rain and lift
/// sensors are the [`Body`]'s.
pub struct SimBoard<'w> {
    /// The true robot state, advanced by the physics between control steps.
    pub state: RobotState,
    /// The duties the firmware last set.
    pub duty: (i16, i16),
    /// The garden.
    pub world: &'w World,
    /// Noise parameters.
    pub noise: NoiseModel,
    /// Noise samples.
    pub rng: NoiseSource,
    /// Encoder ticks per metre of wheel travel.
    pub ticks_per_m: f64,
    /// Radius at which the ultrasonic sensors sit, metres
    /// ([`tankerino_model::sensors::ULTRASONIC_RADIUS_M`] on the robot).
    pub sensor_radius: f64,
    /// Lidar stepper angle, millidegrees.
    pub lidar_angle_mdeg: i32,
    /// The last ultrasonic readings and the physics step they belong to:
    /// the firmware asks several times per control period, the echo is one.
    pub ultrasonic_cache: Option<(u64, [u16; 5])>,
    /// The pack, the dock's contacts, the rain and the lift sensor.
    pub body: Body,
}

fn to_mm(d: f64) -> u16 {
    (d * 1000.0).round().clamp(1.0, f64::from(u16::MAX)) as u16
}

impl Motors for SimBoard<'_> {
    fn set_duty(&mut self, left: i16, right: i16) {
        self.duty = (left.clamp(-255, 255), right.clamp(-255, 255));
    }
}

impl Blade for SimBoard<'_> {
    fn set_blade(&mut self, on: bool) {
        self.state.blade_on = on;
    }
}

impl Encoders for SimBoard<'_> {
    fn ticks(&mut self) -> (i64, i64) {
        let k = self.ticks_per_m * self.noise.encoder_scale;
        (
            (self.state.wheel_left * k).round() as i64,
            (self.state.wheel_right * k).round() as i64,
        )
    }
}

impl SimBoard<'_> {
    /// One ultrasonic reading from `(x, y)` towards `heading`: the nearest
    /// echo inside the sensor's cone, with noise, missed echoes and
    /// spurious ranges; `None` for no echo.
    fn ultrasonic(&mut self, x: f64, y: f64, heading: f64) -> Option<f64> {
        let n = self.noise;
        let nearest =
            self.world
                .cone_range(x, y, heading, n.ultrasonic_half_cone, ULTRASONIC_MAX_M);
        if self.rng.chance(n.ultrasonic_outlier) {
            return Some(self.rng.uniform(0.02, ULTRASONIC_MAX_M));
        }
        let d = nearest?;
        if self.rng.chance(n.ultrasonic_dropout) {
            return None;
        }
        Some((d + self.rng.gauss(n.ultrasonic_sigma_at(d))).max(0.0))
    }
}

impl Ultrasonic for SimBoard<'_> {
    fn ranges_mm(&mut self) -> [u16; 5] {
        let key = self.state.steps;
        if let Some((k, r)) = self.ultrasonic_cache {
            if k == key {
                return r;
            }
        }
        let mut out = [0u16; 5];
        for (o, a) in out.iter_mut().zip(ULTRASONIC_ANGLES) {
            let heading = self.state.theta + a;
            let sx = self.state.x + self.sensor_radius * heading.cos();
            let sy = self.state.y + self.sensor_radius * heading.sin();
            *o = self.ultrasonic(sx, sy, heading).map_or(0, to_mm);
        }
        self.ultrasonic_cache = Some((key, out));
        out
    }
}

impl Lidar for SimBoard<'_> {
    fn set_angle_mdeg(&mut self, mdeg: i32) {
        self.lidar_angle_mdeg = mdeg;
    }

    fn angle_mdeg(&mut self) -> i32 {
        self.lidar_angle_mdeg
    }

    fn range_mm(&mut self) -> u16 {
        let n = self.noise;
        let heading = self.state.theta + (f64::from(self.lidar_angle_mdeg) / 1000.0).to_radians();
        let hit = self
            .world
            .raycast(self.state.x, self.state.y, heading, LIDAR_MAX_M);
        if self.rng.chance(n.lidar_outlier) {
            return to_mm(self.rng.uniform(0.03, LIDAR_MAX_M));
        }
        match hit {
            Some(_) if self.rng.chance(n.lidar_dropout) => 0,
            Some(d) => to_mm((d + self.rng.gauss(n.lidar_sigma_at(d))).max(0.0)),
            None => 0,
        }
    }
}

impl Power for SimBoard<'_> {
    fn pack_mv(&mut self) -> u16 {
        let v = self.body.pack_volts(&self.state, self.duty);
        (v * 1000.0).round().clamp(0.0, f64::from(u16::MAX)) as u16
    }

    fn charge_ma(&mut self) -> u16 {
        let w = self.body.charge_w();
        let v = self.body.pack_volts(&self.state, self.duty).max(1.0);
        (w / v * 1000.0).round().clamp(0.0, f64::from(u16::MAX)) as u16
    }

    fn on_contacts(&mut self) -> bool {
        self.body.on_contacts
    }
}

impl Rain for SimBoard<'_> {
    fn is_wet(&mut self) -> bool {
        self.body.wet()
    }
}

impl Imu for SimBoard<'_> {
    fn attitude(&mut self) -> Attitude {
        // The simulated lawn is flat: level unless someone lifts the mower.
        Attitude {
            lifted: self.body.lifted(),
            ..Attitude::default()
        }
    }
}

impl Compass for SimBoard<'_> {
    fn heading_mdeg(&mut self) -> i32 {
        let n = self.noise;
        let theta = self.state.theta;
        let mut h = theta + n.compass_error(theta) + self.rng.gauss(n.compass_sigma);
        if self.rng.chance(n.compass_spike) {
            h += self.rng.uniform(-n.compass_spike_max, n.compass_spike_max);
        }
        (wrap(h).to_degrees() * 1000.0).round() as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{Chassis, Physics};
    use tankerino_config::NoiseLevel;
    use tankerino_firmware::device::{Device, DeviceConfig};
    use tankerino_firmware::link::{Command, HostFrame};
    use tankerino_map::{Cell, GridMap};

    #[test]
    fn the_robot_state_says_whether_the_blade_runs_as_the_firmware_set_it() {
        assert!(!RobotState::default().blade_on);
        let w = World::new(GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free));
        let noise = NoiseModel::for_level(NoiseLevel::Ideal);
        let mut board = SimBoard {
            state: RobotState {
                x: 5.0,
                y: 5.0,
                ..Default::default()
            },
            duty: (0, 0),
            world: &w,
            noise,
            rng: NoiseSource::new(1),
            ticks_per_m: f64::from(tankerino_firmware::hal::RobotParams::THESIS.ticks_per_m),
            sensor_radius: 0.125,
            lidar_angle_mdeg: 0,
            ultrasonic_cache: None,
            body: Body::bare(0.125),
        };
        let physics = Physics {
            chassis: Chassis::thesis(0.125),
            noise,
            world: &w,
        };
        let cmd = |id, command| HostFrame::Command {
            id,
            board: 0,
            after: 0,
            command,
        };
        let mut device = Device::new(DeviceConfig::new(5));
        device.handle_frame(HostFrame::Arm, 0, &mut board);
        device.handle_frame(cmd(1, Command::Blade { on: true }), 0, &mut board);
        device.handle_frame(cmd(2, Command::Forward { ticks: 5_000 }), 0, &mut board);
        for t in 0..20 {
            device.handle_frame(
                HostFrame::Heartbeat { seq: t },
                u64::from(t) * 10,
                &mut board,
            );
            device.tick(u64::from(t) * 10, &mut board);
            physics.step(&mut board.state, board.duty, 0.01, &mut board.rng, false);
            assert!(board.state.blade_on, "on while driving, step {t}");
        }
        device.handle_frame(cmd(3, Command::Blade { on: false }), 200, &mut board);
        assert!(!board.state.blade_on);
        device.handle_frame(cmd(4, Command::Blade { on: true }), 210, &mut board);
        device.handle_frame(cmd(5, Command::Stop), 220, &mut board);
        assert!(!board.state.blade_on, "a stop stops the blade");
        // A board reset with the blade on: the new firmware turns it off
        // at its first control step.
        device.handle_frame(cmd(6, Command::Blade { on: true }), 230, &mut board);
        assert!(board.state.blade_on);
        let mut device = Device::new(DeviceConfig::new(6));
        device.tick(0, &mut board);
        assert!(!board.state.blade_on, "off after a reset");
    }
}
