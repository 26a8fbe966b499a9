//! The command line, as CONTRACT.md fixes it.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Control software of an autonomous robot lawnmower.
#[derive(Parser, Debug)]
#[command(name = "tankerino", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The roles of the binary.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a whole mission in simulation.
    Sim(Box<SimArgs>),
    /// Plan coverage of a known map offline.
    Plan(PlanArgs),
    /// Run one service (the supervisor starts these).
    Service(ServiceArgs),
    /// Show the supervisor's service table of a running mission.
    Status(StatusArgs),
    /// Run the mission on the real robot (systemd starts this).
    Run(RunArgs),
}

/// `tankerino run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// The robot's configuration file (see deploy/tankerino.toml).
    #[arg(long, default_value = "/etc/tankerino/tankerino.toml")]
    pub config: PathBuf,
    /// Own iceoryx2 prefix (for tests); the standard configuration otherwise.
    #[arg(long)]
    pub instance: Option<String>,
}

/// `tankerino status`.
#[derive(Args, Debug, Clone)]
pub struct StatusArgs {
    /// The mission's iceoryx2 instance (as given to `sim --instance`).
    #[arg(long)]
    pub instance: Option<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Noise of the simulated robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Noise {
    /// No noise: the thesis' ideal mower.
    Ideal,
    /// Noise like the real robot's.
    Realistic,
}

/// How the serial link times its retransmissions and heartbeats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LinkTiming {
    /// From the round trips and the loss the link measures.
    Measured,
    /// Fixed: the first retransmission after 150 ms, a heartbeat every 100 ms.
    Fixed,
}

/// How the planner hands the plan's moves to the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Executor {
    /// A lane's next straight step is sent while the running one drives,
    /// and follows it on the board without stopping.
    Queued,
    /// One move at a time, each sent when the last ended (the thesis').
    OneMove,
}

/// `tankerino sim`.
#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// Map (PNG, ROS map YAML, or an owner's garden `.geojson`); the
    /// built-in garden when absent.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Of a `.geojson` garden, the zones to mow, in this order; all,
    /// nearest first, when absent.
    #[arg(long, value_delimiter = ',')]
    pub zones: Vec<String>,
    /// Coverage planner (see `tankerino plan --list`).
    #[arg(long)]
    pub planner: Option<String>,
    /// Localizer: `odometry` (the thesis' dead reckoning) or the default estimator.
    #[arg(long)]
    pub localizer: Option<String>,
    /// Simulated time runs this many times faster than real time.
    #[arg(long, default_value_t = 5.0)]
    pub speed: f64,
    /// Seed of the simulation's noise and of random kills.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulator noise.
    #[arg(long, value_enum, default_value_t = Noise::Realistic)]
    pub noise: Noise,
    /// Serial fault injection, e.g. `drop=0.2,corrupt=0.05,delay_ms=0..50`
    /// or `reset@30s` (a time with its unit: ms, s or m).
    #[arg(long, default_value = "")]
    pub faults: String,
    /// Kill services with SIGKILL during the mission, e.g. `every=5s` or
    /// `mapper@60s` (wall-clock times from the mission's start, each with
    /// its unit: ms, s or m).
    #[arg(long)]
    pub kill: Option<String>,
    /// Stop after this many simulated minutes.
    #[arg(long, default_value_t = 120.0)]
    pub max_sim_minutes: f64,
    /// Where report.json is written (default: the data directory's reports/).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// Web gateway address; port 0 picks a free one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Exit when the mission completes or the time is up, after the report.
    #[arg(long)]
    pub until_done: bool,
    /// Own iceoryx2 prefix for this mission, so missions never share services.
    #[arg(long)]
    pub instance: Option<String>,
    /// Where maps, state and the token are kept.
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
    /// Start in manual mode instead of mowing at once.
    #[arg(long)]
    pub manual: bool,
    /// Check every straight move with the safety rule on a raster map too
    /// (on an owner's garden it always runs): shorten or refuse moves that
    /// the pose's uncertainty leaves too little room for, and stop, blade
    /// off, to re-localize where the pose is too uncertain that close.
    #[arg(long)]
    pub safety_guard: bool,
    /// The robot carries its camera: the simulator renders what it sees of
    /// the ground, and the localizer weighs the lawn's edges it finds in
    /// the frames against the garden's zones (a garden only).
    #[arg(long)]
    pub camera: bool,
    /// An RTK GNSS receiver is fitted: the simulator writes its NMEA
    /// sentences on a second pseudo-terminal (`DATA/gnss.tty`; RTK fixed
    /// in the open, float and single beside obstacles, dropouts), and the
    /// localizer reads them there and weighs every fix.
    #[arg(long)]
    pub gnss: bool,
    /// Mower cutting width in metres.
    #[arg(long)]
    pub cut_width: Option<f64>,
    /// The serial link's retransmission timeout and heartbeat period:
    /// `measured` (from the round trips and the loss the link measures) or
    /// `fixed` (150 ms and 100 ms, the baseline for benchmarks).
    #[arg(long, value_enum, default_value_t = LinkTiming::Measured)]
    pub link_timing: LinkTiming,
    /// How the plan's moves go to the board: `queued` (a lane's steps
    /// follow each other without stopping) or `one-move` (one move at a
    /// time, stopping after each: the thesis' executor, the baseline for
    /// benchmarks).
    #[arg(long, value_enum, default_value_t = Executor::Queued)]
    pub executor: Executor,
    /// Connect the MQTT gateway to this broker,
    /// `mqtt://USER:PASSWORD@HOST:PORT` (`mqtts://` for TLS): Home
    /// Assistant discovery, the mower's state and its commands.
    #[arg(long)]
    pub mqtt: Option<String>,
    /// The mower's ID on the broker: names its topics and its Home
    /// Assistant device.
    #[arg(long, default_value = tankerino_config::DEFAULT_MOWER_ID)]
    pub mower_id: String,
    /// With `--mqtt mqtts://`, a PEM file of the certificate authorities
    /// to trust (the system's when absent).
    #[arg(long)]
    pub mqtt_ca: Option<PathBuf>,
    /// The dock, `X,Y,HEADING_DEG`, where the garden has none. With a dock
    /// (the garden's or this) and any of the mower's day options the
    /// mission runs the mower's day: it starts docked, mows within the
    /// schedule, goes home to charge and when it rains, and resumes.
    #[arg(long, allow_hyphen_values = true)]
    pub dock: Option<String>,
    /// The pack's usable energy, watt-hours (default 50 with a day).
    #[arg(long)]
    pub battery_wh: Option<f64>,
    /// Run the schedule over this many simulated days (at most; the run
    /// ends sooner when the lawn is mowed and the mower is docked).
    #[arg(long)]
    pub days: Option<u32>,
    /// Scripted rain, e.g. `rain@2h+30m,rain@26h+1h` (start after the
    /// mission's start, then duration).
    #[arg(long)]
    pub weather: Option<String>,
    /// Weekly mowing windows, e.g. `mon-fri 09:00-12:00; sat 10:00-16:00`
    /// (default: every day, all day).
    #[arg(long)]
    pub schedule: Option<String>,
    /// After rain the lawn must have been dry this long before the mower
    /// goes out again, minutes.
    #[arg(long)]
    pub dry_minutes: Option<f64>,
    /// The day and time of the week the simulated mission starts at,
    /// `DAY HH:MM`.
    #[arg(long, default_value = "mon 08:00")]
    pub start_at: String,
}

/// `tankerino plan`.
#[derive(Args, Debug, Clone)]
pub struct PlanArgs {
    /// Map (PNG, ROS map YAML, a polygon garden `.json`, or an owner's
    /// garden `.geojson`).
    #[arg(long, required_unless_present = "list")]
    pub map: Option<PathBuf>,
    /// Of a `.geojson` garden, the zones to mow, in this order
    /// (`front,back`); all, nearest first, when absent.
    #[arg(long, value_delimiter = ',')]
    pub zones: Vec<String>,
    /// Metres per pixel of a PNG map, and the raster a garden `.json` is
    /// scored on (`grid` and `estar` plan and are scored on one at most a
    /// fifth of the cut width).
    #[arg(long, default_value_t = 0.10)]
    pub resolution: f64,
    /// Coverage planner; the project's best when absent.
    #[arg(long)]
    pub planner: Option<String>,
    /// Mower cutting width in metres.
    #[arg(long)]
    pub cut_width: Option<f64>,
    /// Start position of the mower's centre, `X,Y` in metres.
    #[arg(long)]
    pub start: Option<String>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the path as CSV (`x,y`; `x,y,blade` for a `.geojson` garden).
    #[arg(long)]
    pub path_out: Option<PathBuf>,
    /// List the planners and exit.
    #[arg(long)]
    pub list: bool,
}

/// `tankerino service NAME`.
#[derive(Args, Debug, Clone)]
pub struct ServiceArgs {
    /// One of: simulator, serial-gateway, localizer, mapper, planner,
    /// web-gateway, mqtt-gateway, camera.
    pub name: String,
    /// The mission's data directory (holds mission.json).
    #[arg(long)]
    pub data_dir: PathBuf,
}
