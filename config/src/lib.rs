//! The mission configuration that the supervisor writes into the data
//! directory and every service reads at start, the robot's dimensions, and
//! the files a mission keeps in its data directory.

use std::path::{Path, PathBuf};

pub mod clock;
pub mod day;
pub mod in_place;

pub use clock::MissionClock;
pub use day::DayConfig;

use serde::{Deserialize, Serialize};
use tankerino_garden::{Garden, GardenError};
use tankerino_map::{builtin_garden, load_map, GridMap, LoadLimits, MapError};

/// Diameter of the mower's cutting disk, metres.
pub const CUT_WIDTH_M: f64 = 0.25;
/// Radius of the robot's body for collisions, metres (the cutting disk).
pub const BODY_RADIUS_M: f64 = CUT_WIDTH_M / 2.0;
/// The body touches an obstacle when its centre is this much closer to a
/// solid cell's centre than [`BODY_RADIUS_M`] (the give of its bumper),
/// metres.
pub const CONTACT_TOLERANCE_M: f64 = 0.03;
/// Name of the map built into the binary.
pub const BUILTIN_MAP: &str = "builtin:garden";

/// The localizer a mission uses unless told otherwise.
pub const DEFAULT_LOCALIZER: &str = "mcl";

fn default_localizer() -> String {
    DEFAULT_LOCALIZER.to_string()
}

/// Which noise the simulator adds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseLevel {
    /// No noise at all: the thesis' "ideal mower".
    Ideal,
    /// Sensor and actuator noise like the real robot's.
    Realistic,
}

impl NoiseLevel {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            NoiseLevel::Ideal => "ideal",
            NoiseLevel::Realistic => "realistic",
        }
    }
}

/// Everything a mission's services need to know, written once by the
/// supervisor as `mission.json` in the data directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionConfig {
    /// iceoryx2 instance name (own prefix), or the standard configuration.
    pub instance: Option<String>,
    /// Where state, maps, logs and the token live.
    pub data_dir: PathBuf,
    /// The map file, or [`BUILTIN_MAP`].
    pub map: String,
    /// Coverage planner name.
    pub planner: String,
    /// Localizer: `odometry` (the thesis' dead reckoning) or the project's
    /// default estimator.
    #[serde(default = "default_localizer")]
    pub localizer: String,
    /// Simulated time runs this many times faster than wall time.
    pub speed: f64,
    /// Seed of the simulator's noise.
    pub seed: u64,
    /// Simulator noise.
    pub noise: NoiseLevel,
    /// Serial fault injection spec (simulator side), empty for none.
    pub faults: String,
    /// Mower cutting width, metres.
    pub cut_width_m: f64,
    /// Web gateway listen address.
    pub listen: String,
    /// Serial device the gateway opens.
    pub serial_device: PathBuf,
    /// Whether the planner starts the autopilot at once.
    pub autostart: bool,
    /// "simulation" or "arduino".
    pub mode: String,
    /// Whether the planner checks every straight move with the safety rule
    /// on a raster map too (`tankerino_map::safety`: shortened or refused
    /// where the pose's uncertainty leaves too little room, a stop to
    /// re-localize where it is too uncertain that close). On an owner's
    /// garden the rule always runs (its no-go areas and off-limits ground
    /// have no wall); on a raster map it is off unless asked for: the
    /// localizer holds on walled lawns without it.
    #[serde(default)]
    pub safety_guard: bool,
    /// Of a garden, the zones to mow, in this order; empty mows them all.
    #[serde(default)]
    pub zones: Vec<String>,
    /// Whether the robot carries the forward-and-down camera whose frames
    /// the localizer reads for the lawn's edges (on a garden: it weighs
    /// them against the zones' outlines). In simulation the simulator
    /// renders the frames. Off by default: the thesis robot's camera was
    /// unused.
    #[serde(default)]
    pub camera: bool,
    /// On the robot, the V4L2 device the camera service captures from
    /// (`[camera]` of `tankerino.toml`); `None` in simulation, where the
    /// simulator renders the frames instead.
    #[serde(default)]
    pub camera_device: Option<PathBuf>,
    /// The RTK receiver, when one is fitted: the localizer reads its NMEA
    /// and weighs its fixes; in simulation the simulator writes them. The
    /// thesis robot has none.
    #[serde(default)]
    pub gnss: Option<GnssConfig>,
    /// Whether the serial gateway keeps the fixed retransmission timeout
    /// and heartbeat period instead of pacing them by what it measures
    /// (the baseline of the throughput benchmark).
    #[serde(default)]
    pub fixed_link_timing: bool,
    /// Whether the planner drives one move at a time, waiting for each to
    /// end before it sends the next (the thesis' executor, the baseline of
    /// the throughput benchmark), instead of sending a lane's next
    /// straight step to follow the running one on the board.
    #[serde(default)]
    pub one_move_at_a_time: bool,
    /// The MQTT gateway's broker and mower ID; no MQTT gateway runs
    /// without it.
    #[serde(default)]
    pub mqtt: Option<MqttConfig>,
    /// The mower's day: its dock, battery, schedule and weather. Without
    /// it the mission mows its plan once and has no battery to mind.
    #[serde(default)]
    pub day: Option<DayConfig>,
    /// When the mission started, wall-clock ms since the UNIX epoch: the
    /// origin of [`MissionConfig::clock`] in every process. `None` in a
    /// configuration written before it was kept (each process then counts
    /// from its own start).
    #[serde(default)]
    pub epoch_unix_ms: Option<u64>,
}

/// The mower's ID on a broker when none is given.
pub const DEFAULT_MOWER_ID: &str = "tankerino";

/// An RTK GNSS receiver, where one is fitted: the `[gnss]` section of the
/// robot's `tankerino.toml`, and in simulation `tankerino sim --gnss`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// Its serial device (a USB receiver's `/dev/ttyACM1`; in simulation
    /// `DATA/gnss.tty`, the pseudo-terminal the simulator writes its NMEA
    /// on).
    pub device: PathBuf,
    /// The garden frame's origin on the globe, degrees north.
    pub datum_lat_deg: f64,
    /// See `datum_lat_deg`, degrees east.
    pub datum_lon_deg: f64,
}

/// The robot's camera: the `[camera]` section of its `tankerino.toml`.
/// With it the camera service captures the frames the localizer's
/// lawn-edge detector reads.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Its V4L2 capture device, e.g. `/dev/video0`.
    pub device: PathBuf,
}

/// The simulated garden's place on the globe, degrees (latitude,
/// longitude): anywhere will do, the frame is the garden's.
pub const SIM_GNSS_DATUM: (f64, f64) = (48.1, 11.5);

/// Where the MQTT gateway connects and what it calls the mower (checked by
/// the gateway's `Settings`): the mission's `mqtt`, and the `[mqtt]`
/// section of the robot's `tankerino.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttConfig {
    /// `mqtt://USER:PASSWORD@HOST:PORT`, or `mqtts://` for TLS.
    pub url: String,
    /// Names the mower's topics and its Home Assistant device.
    #[serde(default = "default_mower_id")]
    pub mower_id: String,
    /// With TLS, a PEM file of the certificate authorities to trust.
    #[serde(default)]
    pub ca_file: Option<PathBuf>,
}

fn default_mower_id() -> String {
    DEFAULT_MOWER_ID.into()
}

/// Why the configuration could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is not a valid mission configuration.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        source: serde_json::Error,
    },
    /// The instance name is unusable.
    #[error(transparent)]
    Ipc(#[from] tankerino_ipc_types::open::IpcError),
}

impl MissionConfig {
    /// Path of the configuration file in `data_dir`.
    pub fn path_in(data_dir: &Path) -> PathBuf {
        data_dir.join("mission.json")
    }

    /// Reads `data_dir/mission.json`.
    pub fn load(data_dir: &Path) -> Result<Self, ConfigError> {
        let path = Self::path_in(data_dir);
        let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::Io {
            path: path.clone(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| ConfigError::Parse { path, source })
    }

    /// Writes `data_dir/mission.json` atomically (write, fsync, rename).
    pub fn save(&self) -> Result<(), ConfigError> {
        let path = Self::path_in(&self.data_dir);
        let text = serde_json::to_string_pretty(self).expect("configuration serialises");
        write_atomic(&path, text.as_bytes()).map_err(|source| ConfigError::Io { path, source })
    }

    /// The mission's clock, the same in every process (see [`clock`]).
    pub fn clock(&self) -> MissionClock {
        MissionClock::new(self.epoch_unix_ms, self.speed)
    }

    /// The iceoryx2 configuration of this mission.
    pub fn iox_config(&self) -> Result<iceoryx2::config::Config, ConfigError> {
        Ok(tankerino_ipc_types::config_for_instance(
            self.instance.as_deref(),
        )?)
    }

    /// Whether the mission's map is an owner's garden (`.geojson`).
    pub fn is_garden(&self) -> bool {
        is_garden_file(Path::new(&self.map))
    }

    /// Reads the mission's garden, or `None` when its map is a raster.
    pub fn load_garden(&self) -> Result<Option<Garden>, WorldError> {
        if !self.is_garden() {
            return Ok(None);
        }
        read_garden(Path::new(&self.map)).map(Some)
    }

    /// Loads the mission's map: a raster map as it is, or a garden's world
    /// ([`Garden::world_map`]: only its solids are solid).
    pub fn load_map(&self) -> Result<GridMap, WorldError> {
        if self.map == BUILTIN_MAP {
            Ok(builtin_garden())
        } else if self.is_garden() {
            Ok(read_garden(Path::new(&self.map))?.world_map())
        } else {
            Ok(load_map(Path::new(&self.map), 0.1, &LoadLimits::default())?)
        }
    }

    /// The dock of the mower's day: the one the day names, else the
    /// garden's; `None` without a day.
    pub fn dock(&self) -> Result<Option<day::DockPose>, WorldError> {
        let Some(day) = &self.day else {
            return Ok(None);
        };
        if let Some(d) = day.dock {
            return Ok(Some(d));
        }
        Ok(self
            .load_garden()?
            .and_then(|g| g.dock)
            .map(|d| day::DockPose {
                x: d.position.0,
                y: d.position.1,
                heading_deg: d.heading_deg,
            }))
    }

    /// Where the mower starts the mission on `map`, `(x, y, heading)`:
    /// docked when the mission has a day with a dock, else a garden's
    /// start ([`Garden::start_pose`]), else [`start_pose`].
    pub fn start_pose(&self, map: &GridMap) -> Result<(f64, f64, f64), WorldError> {
        if let Some(dock) = self.dock()? {
            return Ok(dock.docked(BODY_RADIUS_M));
        }
        match self.load_garden()? {
            Some(garden) => Ok(garden.start_pose()),
            None => start_pose(map, self.cut_width_m).ok_or(WorldError::NoRoom),
        }
    }

    /// Folder of the mission's running state (poses, map layers, progress,
    /// logs), cleared when a new mission starts.
    pub fn state_dir(&self) -> PathBuf {
        self.data_dir.join("state")
    }

    /// The file of a named piece of mission state.
    pub fn state_file(&self, name: &str) -> PathBuf {
        self.state_dir().join(name)
    }
}

/// Why a mission's map or garden could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The raster map is unusable.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The garden file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The garden is refused.
    #[error("{path}: {source}")]
    Garden {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        source: GardenError,
    },
    /// The mower fits nowhere on the map.
    #[error("the map has no place where the mower fits")]
    NoRoom,
}

/// Whether `path` names an owner's garden (`NAME.geojson`).
pub fn is_garden_file(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "geojson")
}

/// Why a garden file could not be used (its path not named: a caller
/// that may name it adds it, as [`read_garden`] does).
#[derive(Debug, thiserror::Error)]
pub enum GardenFileError {
    /// The file could not be opened or read.
    #[error("cannot read the garden: {0}")]
    Io(#[from] std::io::Error),
    /// The garden is refused (over the size limit, not GeoJSON, a feature
    /// that is wrong); the message names the feature.
    #[error(transparent)]
    Garden(#[from] GardenError),
}

/// Reads the garden file at `path` and checks it: a file over
/// [`tankerino_garden::MAX_FILE_BYTES`] is refused before it is read, and
/// no more than the limit and one byte is read should it grow meanwhile.
/// Gives the bytes as read and the garden they hold.
pub fn read_garden_file(path: &Path) -> Result<(Vec<u8>, Garden), GardenFileError> {
    use std::io::Read;
    let limit = tankerino_garden::MAX_FILE_BYTES;
    let file = std::fs::File::open(path)?;
    let size = file.metadata()?.len();
    if size > limit as u64 {
        return Err(GardenError::TooLarge {
            bytes: usize::try_from(size).unwrap_or(usize::MAX),
            limit,
        }
        .into());
    }
    let mut bytes = Vec::new();
    file.take(limit as u64 + 1).read_to_end(&mut bytes)?;
    let garden = Garden::from_geojson(&bytes)?;
    Ok((bytes, garden))
}

/// Reads and checks the garden at `path` ([`read_garden_file`]); the
/// error names the file.
pub fn read_garden(path: &Path) -> Result<Garden, WorldError> {
    let path_buf = || path.to_path_buf();
    match read_garden_file(path) {
        Ok((_, garden)) => Ok(garden),
        Err(GardenFileError::Io(source)) => Err(WorldError::Io {
            path: path_buf(),
            source,
        }),
        Err(GardenFileError::Garden(source)) => Err(WorldError::Garden {
            path: path_buf(),
            source,
        }),
    }
}

/// Where the mower starts on `map`: the centre of the cell nearest the
/// map's origin where a disk of `cut_width` fits, heading east.
pub fn start_pose(map: &GridMap, cut_width: f64) -> Option<(f64, f64, f64)> {
    let mask = tankerino_map::reach::clearance_mask(map, cut_width / 2.0);
    let (ox, oy) = map.origin();
    let i = tankerino_map::reach::nearest_clear_cell(map, &mask, ox, oy)?;
    let (x, y) = map.cell_center((i % map.width()) as i64, (i / map.width()) as i64);
    Some((x, y, 0.0))
}

/// Parses a duration with its unit, `500ms`, `5s`, `2m` or `1h`, into
/// milliseconds. A bare number is refused: its unit would be a guess.
pub fn parse_duration_ms(s: &str) -> Result<u64, String> {
    let s = s.trim();
    let (num, scale) = if let Some(v) = s.strip_suffix("ms") {
        (v, 1.0)
    } else if let Some(v) = s.strip_suffix('s') {
        (v, 1000.0)
    } else if let Some(v) = s.strip_suffix('m') {
        (v, 60_000.0)
    } else if let Some(v) = s.strip_suffix('h') {
        (v, 3_600_000.0)
    } else if s.parse::<f64>().is_ok() {
        return Err(format!(
            "`{s}` has no unit: write {s}ms, {s}s, {s}m or {s}h (milliseconds, seconds, minutes, hours)"
        ));
    } else {
        return Err(format!("`{s}` is not a duration (e.g. 500ms, 5s, 2m, 1h)"));
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a duration (e.g. 500ms, 5s, 2m, 1h)"))?;
    let ms = v * scale;
    if !(ms.is_finite() && ms >= 0.0 && ms < u64::MAX as f64) {
        return Err(format!("`{s}` is not a duration"));
    }
    Ok(ms as u64)
}

/// Writes `bytes` to `path` so that a crash leaves either the old or the
/// new content (a temporary file of its own, fsync, rename, fsync the
/// folder): [`tankerino_map::write_atomic`], re-exported for the services.
pub use tankerino_map::write_atomic;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_units() {
        assert_eq!(parse_duration_ms("500ms"), Ok(500));
        assert_eq!(parse_duration_ms("5s"), Ok(5000));
        assert_eq!(parse_duration_ms(" 1.5s "), Ok(1500));
        assert_eq!(parse_duration_ms("2m"), Ok(120_000));
        assert_eq!(parse_duration_ms("2h"), Ok(7_200_000));
        let bare = parse_duration_ms("7").unwrap_err();
        assert!(bare.contains("no unit") && bare.contains("7ms") && bare.contains("7s"));
        assert!(parse_duration_ms("soon").is_err());
        assert!(parse_duration_ms("s").is_err());
        assert!(parse_duration_ms("-1s").is_err());
        assert!(parse_duration_ms("1e300m").is_err());
    }

    #[test]
    fn round_trips_through_the_data_dir() {
        let dir = std::env::temp_dir().join(format!("tk-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let c = MissionConfig {
            instance: Some("t1".into()),
            data_dir: dir.clone(),
            map: BUILTIN_MAP.into(),
            planner: "grid".into(),
            localizer: DEFAULT_LOCALIZER.into(),
            speed: 4.0,
            seed: 3,
            noise: NoiseLevel::Realistic,
            faults: String::new(),
            cut_width_m: CUT_WIDTH_M,
            listen: "127.0.0.1:0".into(),
            serial_device: dir.join("robot.tty"),
            autostart: true,
            mode: "simulation".into(),
            safety_guard: true,
            camera: false,
            camera_device: None,
            gnss: None,
            zones: Vec::new(),
            fixed_link_timing: false,
            one_move_at_a_time: false,
            mqtt: None,
            day: None,
            epoch_unix_ms: Some(1_765_000_000_000),
        };
        c.save().unwrap();
        assert_eq!(MissionConfig::load(&dir).unwrap(), c);
        assert!(c.load_map().unwrap().free_cells() > 0);
        std::fs::write(MissionConfig::path_in(&dir), "{").unwrap();
        assert!(matches!(
            MissionConfig::load(&dir),
            Err(ConfigError::Parse { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
