//! What every estimator takes and gives, and the choice between them by
//! name.
//!
//! - `odometry`: the thesis' dead reckoning ([`crate::odometry`]), its
//!   heading taken up from the magnetometer after a board reset.
//! - `mcl`: Monte Carlo localization ([`crate::mcl`]), fusing the encoders,
//!   the range sensors against the map and the magnetometer; the default.

use std::sync::Arc;

use crate::field::DistanceField;
use crate::lawn::{LawnField, LawnModel, LawnSighting};
use crate::mcl::{Mcl, MclParams};
use crate::odometry::{Estimate, Odometry, OdometryParams};

/// The names of the estimators, the default first.
pub const LOCALIZERS: [&str; 2] = ["mcl", "odometry"];

/// One sensor report, as far as the localizer uses it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// The board's boot epoch.
    pub epoch: u32,
    /// Board clock, milliseconds.
    pub device_time_ms: u64,
    /// Cumulative left encoder ticks in this epoch.
    pub ticks_left: i64,
    /// Cumulative right encoder ticks in this epoch.
    pub ticks_right: i64,
    /// Ultrasonic ranges, millimetres, 0 for no echo (right to left).
    pub ultrasonic_mm: [u16; 5],
    /// Lidar range, millimetres, 0 for no return.
    pub lidar_mm: u16,
    /// Lidar angle from the heading, millidegrees, CCW.
    pub lidar_angle_mdeg: i32,
    /// Magnetometer heading, millidegrees CCW from east.
    pub heading_mdeg: i32,
    /// ID of the command the board is executing, 0 when idle.
    pub active_command: u64,
    /// The report's flags (`ipc_types::report_flags`).
    pub flags: u32,
}

impl From<&tankerino_ipc_types::SensorReport> for Measurement {
    fn from(r: &tankerino_ipc_types::SensorReport) -> Self {
        Self {
            epoch: r.epoch,
            device_time_ms: r.device_time_ms,
            ticks_left: r.ticks_left,
            ticks_right: r.ticks_right,
            ultrasonic_mm: r.ultrasonic_mm,
            lidar_mm: r.lidar_mm,
            lidar_angle_mdeg: r.lidar_angle_mdeg,
            heading_mdeg: r.heading_mdeg,
            active_command: r.active_command,
            flags: r.flags,
        }
    }
}

/// A localizer name that is not one of [`LOCALIZERS`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown localizer `{0}` (known: mcl, odometry)")]
pub struct UnknownLocalizer(pub String);

/// One of the estimators, chosen by name.
#[derive(Clone, Debug)]
pub enum Localizer {
    /// Dead reckoning.
    Odometry(Box<Odometry>),
    /// Monte Carlo localization.
    Mcl(Box<Mcl>),
}

impl Localizer {
    /// The estimator called `name`, starting from `initial`. `field` is
    /// built only when the estimator needs the map.
    pub fn by_name(
        name: &str,
        initial: Estimate,
        field: impl FnOnce() -> Option<Arc<DistanceField>>,
        seed: u64,
    ) -> Result<Self, LocalizerError> {
        match name {
            "odometry" => Ok(Self::Odometry(Box::new(Odometry::new(
                OdometryParams::default(),
                initial,
            )))),
            "mcl" => {
                let field = field().ok_or(LocalizerError::NoField)?;
                Ok(Self::Mcl(Box::new(Mcl::new(
                    MclParams::default(),
                    field,
                    initial,
                    seed,
                ))))
            }
            other => Err(LocalizerError::Unknown(UnknownLocalizer(other.to_string()))),
        }
    }

    /// Monte Carlo localization with `params` rather than the defaults.
    pub fn mcl_with(
        params: MclParams,
        initial: Estimate,
        field: Arc<DistanceField>,
        seed: u64,
    ) -> Self {
        Self::Mcl(Box::new(Mcl::new(params, field, initial, seed)))
    }

    /// The estimator's name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Odometry(_) => "odometry",
            Self::Mcl(_) => "mcl",
        }
    }

    /// Applies one report and returns the new estimate.
    pub fn update(&mut self, m: &Measurement) -> Estimate {
        match self {
            Self::Odometry(o) => {
                o.update(m.epoch, m.ticks_left, m.ticks_right, m.device_time_ms);
                *o.compass_reading(m.heading_mdeg)
            }
            Self::Mcl(f) => *f.update(m),
        }
    }

    /// Applies only the motion of a report (see [`Mcl::update_motion`]);
    /// for odometry the same as [`Localizer::update`].
    pub fn update_motion(&mut self, m: &Measurement) -> Estimate {
        match self {
            Self::Odometry(_) => self.update(m),
            Self::Mcl(f) => *f.update_motion(m),
        }
    }

    /// Weighs in a position fix (a GNSS receiver's, in the map's frame,
    /// one-sigma `sigma_m`) and returns the estimate; dead reckoning, the
    /// thesis' estimator, takes no fixes and is left as it is.
    pub fn update_position(&mut self, x: f64, y: f64, sigma_m: f64) -> Estimate {
        match self {
            Self::Odometry(o) => *o.estimate(),
            Self::Mcl(f) => *f.update_position(x, y, sigma_m),
        }
    }

    /// Weighs in what the camera saw of the lawn (see
    /// [`Mcl::update_lawn`]) and returns the estimate; dead reckoning
    /// takes no sightings.
    pub fn update_lawn(&mut self, sightings: &[LawnSighting]) -> Estimate {
        match self {
            Self::Odometry(o) => *o.estimate(),
            Self::Mcl(f) => *f.update_lawn(sightings),
        }
    }

    /// Gives the filter the zones' lawn to weigh the camera's sightings
    /// against; dead reckoning has no use for it.
    pub fn set_lawn(&mut self, field: LawnField, model: LawnModel) {
        if let Self::Mcl(f) = self {
            f.set_lawn(field, model);
        }
    }

    /// The current estimate.
    pub fn estimate(&self) -> &Estimate {
        match self {
            Self::Odometry(o) => o.estimate(),
            Self::Mcl(f) => f.estimate(),
        }
    }
}

/// Why an estimator could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocalizerError {
    /// The name is not known.
    #[error(transparent)]
    Unknown(#[from] UnknownLocalizer),
    /// The estimator needs a map and none could be made into a field.
    #[error("the localizer needs a map it can use")]
    NoField,
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::{Cell, GridMap};

    #[test]
    fn chooses_by_name_and_refuses_unknown_names() {
        let map = GridMap::new(30, 30, 0.1, (0.0, 0.0), Cell::Free);
        let field = || DistanceField::new(&map, 2, 1.0).ok().map(Arc::new);
        let start = Estimate::at(1.0, 1.0, 0.0);
        for name in LOCALIZERS {
            assert_eq!(
                Localizer::by_name(name, start, field, 1).unwrap().name(),
                name
            );
        }
        assert!(matches!(
            Localizer::by_name("sonar", start, field, 1),
            Err(LocalizerError::Unknown(_))
        ));
        assert_eq!(
            Localizer::by_name("mcl", start, || None, 1).unwrap_err(),
            LocalizerError::NoField
        );
        let mut o = Localizer::by_name("odometry", start, || None, 1).unwrap();
        let m = Measurement {
            epoch: 3,
            ..Default::default()
        };
        o.update(&m);
        let e = o.update(&Measurement {
            ticks_left: 6800,
            ticks_right: 6800,
            ..m
        });
        assert!((e.x - 1.1).abs() < 1e-9);
    }
}
