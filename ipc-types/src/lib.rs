//! What crosses a process boundary over iceoryx2: the message types, the
//! service names, and the one place where each service's quality of service
//! is set, so that every side opens it the same way.
//!
//! Every payload is `#[repr(C)]` and [`ZeroCopySend`]: fixed-size, no heap
//! pointers. Map tiles travel as iceoryx2 slices with a [`TileHeader`],
//! camera frames as slices of bytes with a [`FrameHeader`].
//! Enumerations travel as plain `u8` codes with checked conversions, so a
//! byte from another process can never form an invalid Rust enum.

use iceoryx2::prelude::*;

pub mod channel;
pub mod open;
pub mod text;
pub mod wake;

pub use open::{config_for_instance, Ports};
pub use text::FixedText;

/// The names of the iceoryx2 services, one place for all of them.
pub mod names {
    /// Sensor reports from the robot, published by the serial gateway.
    pub const SENSOR_REPORTS: &str = "tankerino/robot/sensor_reports";
    /// Outcomes of commands (accepted, refused, done, indeterminate).
    pub const COMMAND_STATUS: &str = "tankerino/robot/command_status";
    /// Motion and scan commands for the robot, for the serial gateway.
    pub const COMMAND_REQUESTS: &str = "tankerino/robot/command_requests";
    /// Link counters of the serial gateway.
    pub const LINK_STATS: &str = "tankerino/robot/link_stats";
    /// The estimated pose, published by the localizer.
    pub const POSE: &str = "tankerino/localization/pose";
    /// Map tiles, published by the mapper.
    pub const MAP_TILES: &str = "tankerino/mapping/tiles";
    /// The planned path, published by the planner.
    pub const PLAN_PATH: &str = "tankerino/planning/path";
    /// Mission progress and mode, published by the planner.
    pub const MISSION_STATUS: &str = "tankerino/planning/mission_status";
    /// Operator commands from the browser, for the planner.
    pub const OPERATOR_COMMANDS: &str = "tankerino/operator/commands";
    /// Heartbeats of every service, for the supervisor.
    pub const HEARTBEATS: &str = "tankerino/supervision/heartbeats";
    /// The supervisor's service table.
    pub const SERVICE_TABLE: &str = "tankerino/supervision/service_table";
    /// The simulator's ground truth (simulation only).
    pub const GROUND_TRUTH: &str = "tankerino/sim/ground_truth";
    /// Camera frames (`[u8]` + [`crate::FrameHeader`]): the camera
    /// service's on the robot, the simulator's in simulation.
    pub const CAMERA_FRAMES: &str = "tankerino/camera/frames";
    /// What the lawn-edge detector saw in a frame ([`crate::LawnEdges`]).
    pub const LAWN_EDGES: &str = "tankerino/perception/lawn_edges";
}

/// The services a mission runs, in start order; the MQTT gateway only
/// when the mission names a broker, and the camera service only on the
/// robot with a camera (in simulation the simulator renders the frames).
pub const SERVICE_NAMES: [&str; 8] = [
    "simulator",
    "serial-gateway",
    "localizer",
    "mapper",
    "planner",
    "web-gateway",
    "mqtt-gateway",
    "camera",
];

/// The index of the service `name` in [`SERVICE_NAMES`], the number its
/// heartbeats and the service table carry.
pub fn service_index(name: &str) -> Option<u8> {
    SERVICE_NAMES
        .iter()
        .position(|n| *n == name)
        .map(|i| i as u8)
}

/// One periodic sensor report from the robot, as the gateway received it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct SensorReport {
    /// The firmware's boot epoch.
    pub epoch: u32,
    /// Report sequence number within the epoch.
    pub seq: u32,
    /// Firmware clock in milliseconds since boot.
    pub device_time_ms: u64,
    /// Cumulative left encoder ticks since boot.
    pub ticks_left: i64,
    /// Cumulative right encoder ticks since boot.
    pub ticks_right: i64,
    /// Ultrasonic ranges in millimetres, 0 for no echo: right, front-right,
    /// front, front-left, left.
    pub ultrasonic_mm: [u16; 5],
    /// ToF lidar range in millimetres, 0 for no return.
    pub lidar_mm: u16,
    /// Lidar stepper angle relative to the robot's heading, millidegrees, CCW.
    pub lidar_angle_mdeg: i32,
    /// Magnetometer heading, millidegrees, CCW from east.
    pub heading_mdeg: i32,
    /// ID of the command being executed, 0 when idle.
    pub active_command: u64,
    /// Bit flags, see [`report_flags`].
    pub flags: u32,
    /// The battery pack's voltage, millivolts.
    pub battery_mv: u16,
    /// The charging current from the dock, milliamperes.
    pub charge_ma: u16,
    /// The IMU's pitch, millidegrees, nose up positive.
    pub pitch_mdeg: i32,
    /// The IMU's roll, millidegrees, left side up positive.
    pub roll_mdeg: i32,
}

/// Bits of [`SensorReport::flags`].
pub mod report_flags {
    /// The dead-man switch is armed: motion commands are accepted.
    pub const ARMED: u32 = 1;
    /// The motors are running.
    pub const MOVING: u32 = 2;
    /// The last motion was stopped by an obstacle ahead.
    pub const OBSTACLE_STOP: u32 = 4;
    /// The cutting motor is on.
    pub const BLADE: u32 = 8;
    /// The charging contacts touch the dock.
    pub const DOCKED: u32 = 16;
    /// The dock is charging the pack.
    pub const CHARGING: u32 = 32;
    /// The rain sensor is wet.
    pub const RAIN: u32 = 64;
    /// The lift sensor says the body is off its wheels.
    pub const LIFTED: u32 = 128;
    /// The body is tilted past the firmware's limit.
    pub const TILTED: u32 = 256;
    /// Off the ground: lifted or tilted (either stops wheels and blade).
    pub const OFF_GROUND: u32 = LIFTED | TILTED;
}

/// The kind of a robot command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandKind {
    /// Drive forward by `value` millimetres.
    Forward = 1,
    /// Drive backward by `value` millimetres.
    Backward = 2,
    /// Turn left (counter-clockwise) on the spot by `value` millidegrees.
    TurnLeft = 3,
    /// Turn right (clockwise) on the spot by `value` millidegrees.
    TurnRight = 4,
    /// Stop the motors now.
    Stop = 5,
    /// Sweep the lidar across the front half-plane.
    Scan = 6,
    /// Turn the cutting motor on (`value` 1) or off (`value` 0). It runs
    /// at once, beside a running motion.
    Blade = 7,
}

impl CommandKind {
    /// The kind from its wire code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Forward,
            2 => Self::Backward,
            3 => Self::TurnLeft,
            4 => Self::TurnRight,
            5 => Self::Stop,
            6 => Self::Scan,
            7 => Self::Blade,
            _ => return None,
        })
    }

    /// A lower-case name for logs and the browser.
    pub fn name(self) -> &'static str {
        match self {
            Self::Forward => "forward",
            Self::Backward => "backward",
            Self::TurnLeft => "left",
            Self::TurnRight => "right",
            Self::Stop => "stop",
            Self::Scan => "scan",
            Self::Blade => "blade",
        }
    }
}

/// A request to run one command on the robot.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandRequest {
    /// The command's ID: unique, never reused across restarts.
    pub id: u64,
    /// [`CommandKind`] code.
    pub kind: u8,
    /// Distance in millimetres or angle in millidegrees; for
    /// [`CommandKind::Blade`] 1 (on) or 0 (off).
    pub value: u32,
}

/// Where a command stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandState {
    /// The robot accepted the command.
    Accepted = 1,
    /// The robot refused it; see [`CommandStatus::reason`].
    Refused = 2,
    /// The robot finished it; the ticks say how far it went.
    Done = 3,
    /// The robot reset while running it: it may have run in part.
    Indeterminate = 4,
    /// The gateway gave up delivering it after its retries.
    Undelivered = 5,
}

impl CommandState {
    /// The state from its wire code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Accepted,
            2 => Self::Refused,
            3 => Self::Done,
            4 => Self::Indeterminate,
            5 => Self::Undelivered,
            _ => return None,
        })
    }

    /// Whether no further status follows for the command.
    pub fn is_final(self) -> bool {
        !matches!(self, Self::Accepted)
    }
}

/// The outcome of a command, published by the serial gateway.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandStatus {
    /// The command's ID.
    pub id: u64,
    /// [`CommandState`] code.
    pub state: u8,
    /// For [`CommandState::Done`] a [`CommandOutcome`] code, for
    /// [`CommandState::Refused`] a [`RefusalReason`] code; 0 otherwise.
    pub reason: u8,
    /// Left encoder ticks travelled by this command.
    pub ticks_left: i32,
    /// Right encoder ticks travelled by this command.
    pub ticks_right: i32,
    /// The boot ([`SensorReport::epoch`]) of the last sensor report the
    /// gateway published before this status.
    pub report_epoch: u32,
    /// The board's clock ([`SensorReport::device_time_ms`]) in that
    /// report, 0 when none came before: the reports after it show the
    /// robot where the command left it, whatever the lag of the poses.
    pub report_time_ms: u64,
}

/// When the board sent a report: its boot and its clock. A pose is of
/// the report it was made from; a command's status names the last report
/// published before it ([`CommandStatus::report_epoch`] and
/// [`CommandStatus::report_time_ms`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReportTime {
    /// The board's boot ([`SensorReport::epoch`]).
    pub epoch: u32,
    /// The board's clock, ms since that boot.
    pub device_time_ms: u64,
}

impl ReportTime {
    /// The report's own.
    pub fn of_report(r: &SensorReport) -> Self {
        Self {
            epoch: r.epoch,
            device_time_ms: r.device_time_ms,
        }
    }

    /// That of the report `p` was made from.
    pub fn of_pose(p: &Pose) -> Self {
        Self {
            epoch: p.epoch,
            device_time_ms: p.device_time_ms,
        }
    }

    /// The last report before the status `s`; `None` when none came
    /// before it (or the status does not say).
    pub fn of_status(s: &CommandStatus) -> Option<Self> {
        (s.report_epoch != 0 || s.report_time_ms != 0).then_some(Self {
            epoch: s.report_epoch,
            device_time_ms: s.report_time_ms,
        })
    }

    /// Whether a report at `self` came after one at `earlier`: later on
    /// the same boot, or of another boot (a reset ends every motion).
    pub fn after(self, earlier: ReportTime) -> bool {
        self.epoch != earlier.epoch || self.device_time_ms > earlier.device_time_ms
    }
}

/// How a command the robot ran came to its end: the
/// [`CommandStatus::reason`] of a [`CommandState::Done`] status. The codes
/// are the firmware's (`link::Outcome`); the serial gateway translates them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandOutcome {
    /// It ran to its target.
    Completed = 1,
    /// An obstacle ahead stopped it.
    Obstructed = 2,
    /// A stop command ended it.
    Stopped = 3,
    /// The dead-man switch tripped.
    DeadMan = 4,
    /// A lift or a tilt stopped wheels and blade.
    Lifted = 5,
    /// The dock's charging contacts closed and ended the move.
    Docked = 6,
}

impl CommandOutcome {
    /// The outcome from its wire code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Completed,
            2 => Self::Obstructed,
            3 => Self::Stopped,
            4 => Self::DeadMan,
            5 => Self::Lifted,
            6 => Self::Docked,
            _ => return None,
        })
    }
}

/// Why the robot or the gateway refused a command: the
/// [`CommandStatus::reason`] of a [`CommandState::Refused`] status. The
/// codes are the firmware's (`link::NakReason`); the serial gateway
/// translates them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum RefusalReason {
    /// A frame failed its CRC or framing.
    Garbled = 1,
    /// Another motion is still running.
    Busy = 2,
    /// The ID is older than the newest executed one and no longer cached.
    Stale = 3,
    /// The command is not known (to the firmware), or the gateway cannot
    /// read the request (a kind it does not know, a value out of range).
    UnknownCommand = 4,
    /// The dead-man switch is not armed.
    NotArmed = 5,
    /// The command was meant for the board before a reset.
    OtherBoard = 6,
    /// The mower is lifted or tilted: no wheels, no blade.
    Lifted = 7,
    /// The motion it was to follow did not reach its target (an obstacle,
    /// a stop, the dead-man switch, a lift, the dock): it did not run.
    Dropped = 8,
}

impl RefusalReason {
    /// The reason from its wire code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Garbled,
            2 => Self::Busy,
            3 => Self::Stale,
            4 => Self::UnknownCommand,
            5 => Self::NotArmed,
            6 => Self::OtherBoard,
            7 => Self::Lifted,
            8 => Self::Dropped,
            _ => return None,
        })
    }
}

/// The estimated pose of the robot in the world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Pose {
    /// Metres east of the map origin.
    pub x: f64,
    /// Metres north of the map origin.
    pub y: f64,
    /// Heading, radians counter-clockwise from east, in (-pi, pi].
    pub theta: f64,
    /// Covariance of (x, y, theta), row-major.
    pub covariance: [f64; 9],
    /// Encoder ticks (left, right) and firmware epoch of the last report used.
    pub ticks_left: i64,
    /// See `ticks_left`.
    pub ticks_right: i64,
    /// See `ticks_left`.
    pub epoch: u32,
    /// Device clock of the report the estimate is valid at, milliseconds.
    pub device_time_ms: u64,
    /// Increments with every published pose.
    pub seq: u32,
    /// The flags of the report the estimate is valid at
    /// ([`report_flags`]): what the board said it was doing then.
    pub flags: u32,
}

/// Bits of a map cell byte in a tile.
pub mod cell_bits {
    /// Mask of the occupancy value: 0 unknown, 1 free, 2 occupied.
    pub const OCCUPANCY: u8 = 0b11;
    /// The cell has been mowed.
    pub const VISITED: u8 = 0b100;
    /// The cell has been seen by a range sensor.
    pub const EXPLORED: u8 = 0b1000;
}

/// Header of a map tile; the payload is one byte per cell (see
/// [`cell_bits`]), row by row from the tile's bottom row.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TileHeader {
    /// Whole map width in cells.
    pub map_width: u32,
    /// Whole map height in cells.
    pub map_height: u32,
    /// Metres per cell.
    pub resolution: f64,
    /// World x of the map's lower-left corner.
    pub origin_x: f64,
    /// World y of the map's lower-left corner.
    pub origin_y: f64,
    /// Column of the tile's lower-left cell.
    pub x0: u32,
    /// Row of the tile's lower-left cell.
    pub y0: u32,
    /// Tile width in cells.
    pub width: u32,
    /// Tile height in cells.
    pub height: u32,
    /// Map revision this tile belongs to.
    pub revision: u64,
}

/// Edge length of a map tile in cells.
pub const TILE_SIZE: u32 = 64;

/// Header of the planned path; the payload is the path's points.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PathHeader {
    /// Increments with every new plan.
    pub revision: u64,
    /// Index of the next point the robot heads for.
    pub next: u32,
}

/// One point of a planned path, metres in the world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PathPoint {
    /// East.
    pub x: f32,
    /// North.
    pub y: f32,
}

/// Longest path a single [`PathHeader`] sample carries.
pub const MAX_PATH_POINTS: usize = 65_536;

/// The pixel layout of a camera frame.
pub mod frame_format {
    /// Three bytes a pixel, red, green, blue; rows from the top.
    pub const RGB24: u8 = 1;
}

/// Header of a camera frame; the payload is its pixels
/// ([`frame_format`]), `width * height * 3` bytes for RGB24.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct FrameHeader {
    /// Increments with every frame of the camera.
    pub seq: u64,
    /// When the frame was exposed: the board's time of the last report
    /// before it, milliseconds (as [`Pose::device_time_ms`]), so that the
    /// frame is weighed against the pose of its moment.
    pub device_time_ms: u64,
    /// The board's epoch that time belongs to.
    pub epoch: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// [`frame_format`] code.
    pub format: u8,
}

/// Largest frame a [`FrameHeader`] sample carries, bytes (640 x 480 RGB).
pub const MAX_FRAME_BYTES: usize = 640 * 480 * 3;

/// What one direction of a camera frame showed of the lawn (see
/// [`LawnEdges`]), in the robot's frame from the wheel axle's centre.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct EdgeSample {
    /// Ahead, metres.
    pub forward_m: f32,
    /// To the left, metres.
    pub left_m: f32,
    /// How sure the detector is, 0 to 1.
    pub confidence: f32,
    /// [`EdgeKind`] code.
    pub kind: u8,
}

/// What an [`EdgeSample`] says lies at its point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum EdgeKind {
    /// The lawn ends there.
    Edge = 0,
    /// Lawn at least as far as there.
    LawnBeyond = 1,
    /// Not lawn, already there (the nearest ground the camera sees).
    NotLawn = 2,
}

impl EdgeKind {
    /// The kind of code `v`, if it is one.
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Edge),
            1 => Some(Self::LawnBeyond),
            2 => Some(Self::NotLawn),
            _ => None,
        }
    }
}

/// Most directions one [`LawnEdges`] carries.
pub const MAX_EDGE_SAMPLES: usize = 40;

/// The lawn-edge detector's reading of one camera frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LawnEdges {
    /// The frame's [`FrameHeader::seq`].
    pub frame_seq: u64,
    /// The frame's [`FrameHeader::device_time_ms`].
    pub device_time_ms: u64,
    /// The frame's [`FrameHeader::epoch`].
    pub epoch: u32,
    /// How many of `samples` hold a direction.
    pub count: u32,
    /// The directions, left to right.
    pub samples: [EdgeSample; MAX_EDGE_SAMPLES],
}

impl Default for LawnEdges {
    fn default() -> Self {
        Self {
            frame_seq: 0,
            device_time_ms: 0,
            epoch: 0,
            count: 0,
            samples: [EdgeSample::default(); MAX_EDGE_SAMPLES],
        }
    }
}

impl LawnEdges {
    /// The samples it holds (no more than [`MAX_EDGE_SAMPLES`] whatever
    /// `count` says).
    pub fn samples(&self) -> &[EdgeSample] {
        &self.samples[..(self.count as usize).min(MAX_EDGE_SAMPLES)]
    }
}

/// What the mission is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum MissionState {
    /// Waiting for the operator.
    Idle = 0,
    /// Mowing on autopilot.
    Running = 1,
    /// Every planned cell was visited.
    Completed = 2,
    /// Stopped safely after a failure.
    SafeStopped = 3,
}

impl MissionState {
    /// The state from its wire code.
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Running,
            2 => Self::Completed,
            3 => Self::SafeStopped,
            _ => Self::Idle,
        }
    }

    /// A lower-case name for the browser.
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Running => "running",
            Self::Completed => "completed",
            Self::SafeStopped => "safe-stopped",
        }
    }
}

/// Mission progress and mode, published by the planner.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MissionStatus {
    /// [`MissionState`] code.
    pub state: u8,
    /// True when the autopilot drives; false in manual mode.
    pub autopilot: bool,
    /// Planner name.
    pub planner: FixedText<16>,
    /// Waypoints of the plan reached so far.
    pub waypoints_done: u32,
    /// Waypoints in the plan.
    pub waypoints_total: u32,
    /// ID of the last command the planner requested.
    pub last_command_id: u64,
    /// Kind code of that command.
    pub last_command_kind: u8,
    /// Its value (mm or millidegrees).
    pub last_command_value: u32,
    /// Commands requested in this mission.
    pub commands_requested: u32,
    /// Planner process restarts seen (resumed missions).
    pub resumes: u32,
    /// Manual drive: the length of one forward or backward step, mm.
    pub manual_step_mm: u32,
    /// Manual drive: the angle of one turn step, millidegrees.
    pub manual_turn_mdeg: u32,
    /// On a garden: the zone being mowed or driven to, its index in the
    /// garden plus one; 0 on a raster map or before the first zone.
    pub zone: u32,
    /// Of that zone's waypoints, those reached.
    pub zone_waypoints_done: u32,
    /// That zone's waypoints.
    pub zone_waypoints_total: u32,
    /// The mower's day: its activity, the battery, the schedule (all zero
    /// for a mission without a day).
    pub day: DayStatus,
}

/// The mower's day in the mission status.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct DayStatus {
    /// [`MowerActivity`] code; 0 for a mission without a day.
    pub activity: u8,
    /// [`HomeReason`] code of the last way home; 0 for none.
    pub home_reason: u8,
    /// The battery's state of charge as the mission reads it, %.
    pub battery_pct: f32,
    /// Minutes until the next mowing window opens: 0 while one is open.
    pub minutes_to_window: u32,
    /// The energy the way home takes from here with its margin, Wh.
    pub way_home_wh: f32,
    /// Runs into the dock begun.
    pub dockings_tried: u32,
    /// Runs into the dock that closed the contacts.
    pub dockings_made: u32,
    /// Times the mower went back out to where it stopped and mowed on.
    pub resumes: u32,
    /// Mission time spent mowing, ms.
    pub mowing_ms: u64,
    /// Mission time spent on the way home and docking, ms.
    pub returning_ms: u64,
    /// Mission time docked with the charger pushing current, ms.
    pub charging_ms: u64,
    /// Of the ways home for rain, the longest from the order to the
    /// contacts closing, ms.
    pub rain_home_ms_max: u64,
    /// The time that way takes at cruise speed, ms.
    pub rain_way_ms: u64,
    /// Of the departures after rain, the shortest time since the rain
    /// sensor was last wet, ms; `u64::MAX` before the first.
    pub dry_wait_ms_min: u64,
}

/// What the mower is doing, in the terms of Home Assistant's lawn mower
/// (whose activities are mowing, paused, docked, returning and error;
/// [`MowerActivity::home_assistant`] maps the finer ones onto them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum MowerActivity {
    /// In the dock, not charging.
    Docked = 1,
    /// In the dock, charging.
    Charging = 2,
    /// Backing out of the dock and driving back to work.
    Leaving = 3,
    /// Mowing.
    Mowing = 4,
    /// On the way home.
    Returning = 5,
    /// The last metres into the dock.
    Docking = 6,
    /// Paused by the owner.
    Paused = 7,
    /// Stopped by a fault: lifted, stuck, safe-stopped, a flat pack.
    Error = 8,
}

impl MowerActivity {
    /// The activity from its code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Docked,
            2 => Self::Charging,
            3 => Self::Leaving,
            4 => Self::Mowing,
            5 => Self::Returning,
            6 => Self::Docking,
            7 => Self::Paused,
            8 => Self::Error,
            _ => return None,
        })
    }

    /// A lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Docked => "docked",
            Self::Charging => "charging",
            Self::Leaving => "leaving",
            Self::Mowing => "mowing",
            Self::Returning => "returning",
            Self::Docking => "docking",
            Self::Paused => "paused",
            Self::Error => "error",
        }
    }

    /// Home Assistant's lawn mower activity for it.
    pub fn home_assistant(self) -> &'static str {
        match self {
            Self::Docked | Self::Charging => "docked",
            Self::Leaving | Self::Mowing => "mowing",
            Self::Returning | Self::Docking => "returning",
            Self::Paused => "paused",
            Self::Error => "error",
        }
    }
}

/// Why the mower went home.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum HomeReason {
    /// The battery would not take it much farther than home.
    Battery = 1,
    /// It rains.
    Rain = 2,
    /// The mowing window closed.
    Schedule = 3,
    /// The plan is done.
    Done = 4,
    /// The owner sent it home.
    Operator = 5,
}

impl HomeReason {
    /// The reason from its code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Battery,
            2 => Self::Rain,
            3 => Self::Schedule,
            4 => Self::Done,
            5 => Self::Operator,
            _ => return None,
        })
    }

    /// A lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Battery => "battery",
            Self::Rain => "rain",
            Self::Schedule => "schedule",
            Self::Done => "done",
            Self::Operator => "operator",
        }
    }
}

/// An operator command from the browser.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct OperatorCommand {
    /// [`OperatorAction`] code.
    pub action: u8,
    /// Increments with every command from one web gateway.
    pub seq: u64,
}

/// What the operator asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum OperatorAction {
    /// Autopilot on: automatic mode.
    AutopilotOn = 1,
    /// Autopilot off: manual mode, the robot stops.
    AutopilotOff = 2,
    /// Manual drive forward one step.
    Forward = 3,
    /// Manual drive backward one step.
    Backward = 4,
    /// Manual turn left one step.
    Left = 5,
    /// Manual turn right one step.
    Right = 6,
    /// Stop now.
    Stop = 7,
    /// Lidar scan.
    Scan = 8,
    /// Manual drive: the next larger step (forward, backward and turns).
    IncreaseStep = 9,
    /// Manual drive: the next smaller step.
    DecreaseStep = 10,
    /// Manual mode: turn the cutting blade on (ignored in automatic mode).
    BladeOn = 11,
    /// Manual mode: turn the cutting blade off (ignored in automatic mode).
    BladeOff = 12,
    /// Go home to the dock and stay there until the owner starts mowing
    /// again (a mission with a dock; ignored without one).
    Dock = 13,
    /// The owner saved new mowing windows (`tankerino_config::day`'s
    /// schedule file): the planner reads them again.
    ScheduleChanged = 14,
}

impl OperatorAction {
    /// The action from its wire code.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::AutopilotOn,
            2 => Self::AutopilotOff,
            3 => Self::Forward,
            4 => Self::Backward,
            5 => Self::Left,
            6 => Self::Right,
            7 => Self::Stop,
            8 => Self::Scan,
            9 => Self::IncreaseStep,
            10 => Self::DecreaseStep,
            11 => Self::BladeOn,
            12 => Self::BladeOff,
            13 => Self::Dock,
            14 => Self::ScheduleChanged,
            _ => return None,
        })
    }

    /// A manual drive command by the name the operator's interfaces give
    /// it (the web API's `POST /api/drive`, the MQTT gateway's drive
    /// topic): `forward`, `backward`, `left`, `right`, `stop`, `scan`,
    /// `increase`, `decrease`, `blade_on`, `blade_off`, `dock`.
    pub fn drive_command(name: &str) -> Option<Self> {
        Some(match name {
            "forward" => Self::Forward,
            "backward" => Self::Backward,
            "left" => Self::Left,
            "right" => Self::Right,
            "stop" => Self::Stop,
            "scan" => Self::Scan,
            "increase" => Self::IncreaseStep,
            "decrease" => Self::DecreaseStep,
            "blade_on" => Self::BladeOn,
            "blade_off" => Self::BladeOff,
            "dock" => Self::Dock,
            _ => return None,
        })
    }

    /// Whether the planner acts on this command in automatic mode: the
    /// autopilot switch, a stop, and the manual step's size. It ignores a
    /// drive, a scan or a blade command there, so an operator's interface
    /// refuses those in automatic mode instead of sending them.
    pub fn works_in_automatic(self) -> bool {
        matches!(
            self,
            Self::AutopilotOn
                | Self::AutopilotOff
                | Self::Stop
                | Self::IncreaseStep
                | Self::DecreaseStep
                | Self::Dock
                | Self::ScheduleChanged
        )
    }
}

/// A service's sign of life.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Heartbeat {
    /// Index into [`SERVICE_NAMES`].
    pub service: u8,
    /// The process ID.
    pub pid: u32,
    /// Increments with every beat.
    pub seq: u64,
}

/// Counters of the serial link, published by the serial gateway.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LinkStats {
    /// True while frames arrive from the robot.
    pub connected: bool,
    /// The robot's current boot epoch.
    pub epoch: u32,
    /// Command requests received from other services.
    pub commands: u64,
    /// Frames sent to the robot (commands, retransmissions, heartbeats).
    pub sent: u64,
    /// Valid frames received from the robot.
    pub received: u64,
    /// Sensor reports received.
    pub reports: u64,
    /// ACKs received.
    pub acks: u64,
    /// NAKs received.
    pub naks: u64,
    /// DONE answers received.
    pub done: u64,
    /// Command retransmissions.
    pub retransmits: u64,
    /// Frames dropped for a bad CRC or framing.
    pub bad_frames: u64,
    /// Commands given up after their retries.
    pub undelivered: u64,
    /// Commands made indeterminate by a robot reset.
    pub indeterminate: u64,
    /// Keep-alive frames sent (heartbeats and re-arms of the dead-man
    /// switch), counted within `sent` too.
    pub keep_alives: u64,
}

/// The simulator's ground truth, for the report and the dashboard.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct GroundTruth {
    /// Simulated time since the simulator started, milliseconds.
    pub sim_time_ms: u64,
    /// True pose.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub theta: f64,
    /// Free cells a mower disk can sweep at all from the start.
    pub reachable_cells: u32,
    /// Reachable cells the cutting disk has swept.
    pub mowed_cells: u32,
    /// Times the robot body ran into an obstacle.
    pub collisions: u32,
    /// Cells outside the lawn the robot's centre has been over.
    pub outside_area_cells: u32,
    /// Distance the robot's centre has travelled, metres.
    pub path_length_m: f64,
    /// Heading changes of over 30 degrees.
    pub turns: u32,
    /// Commands the firmware executed (the execution log's length).
    pub executions: u32,
    /// Command IDs executed more than once.
    pub executed_twice: u32,
    /// RMS error of the published pose against the true pose, metres.
    pub pose_rms_error_m: f64,
    /// Largest such error, metres.
    pub pose_max_error_m: f64,
    /// Board resets injected.
    pub resets: u32,
    /// Repeated commands the firmware answered from its cache.
    pub duplicates_suppressed: u32,
    /// Times the firmware's dead-man switch tripped.
    pub deadman_trips: u32,
    /// Longest time from the last valid host frame to the motors stopping
    /// by the dead-man switch, simulated ms.
    pub deadman_latency_max_ms: u64,
    /// Frames the fault injector dropped, corrupted, duplicated, reordered or split.
    pub faults_injected: u64,
    /// The mowed cells' area, square metres.
    pub mowed_m2: f64,
    /// On a garden: path length driven with part of the disk over a no-go
    /// area, metres.
    pub no_go_violation_m: f64,
    /// On a garden: path length driven with part of the disk off limits
    /// (on neither a zone nor a passage), metres.
    pub outside_m: f64,
    /// On a garden: path length driven with the blade on and part of the
    /// disk outside the zones' lawn, metres.
    pub blade_on_outside_zone_m: f64,
    /// On a garden: its zones, in the garden's order (0 on a raster map).
    pub zone_count: u32,
    /// The first [`GroundTruth::zone_count`] are the zones'.
    pub zones: [ZoneTruth; MAX_ZONES],
    /// The pack, the dock and the lift sensor.
    pub body: BodyTruth,
}

/// The body's part of the ground truth: the pack, the dock, lifts.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct BodyTruth {
    /// The pack's state of charge, 0..1.
    pub soc: f64,
    /// What the pack gave the mower so far, Wh.
    pub energy_used_wh: f64,
    /// Times the contacts closed with the pack not full.
    pub charges: u32,
    /// Times the contacts closed.
    pub dockings_made: u32,
    /// Simulated ms the dock charged the pack.
    pub charging_ms: u64,
    /// Times the pack went flat away from the dock.
    pub stranded: u32,
    /// Lifts that stopped wheels and blade.
    pub lift_stops: u32,
    /// Longest time from a lift to wheels and blade stopped, simulated ms.
    pub lift_stop_ms_max: u64,
    /// Simulated ms the blade turned outside every mowing window of the
    /// owner's schedule.
    pub blade_outside_window_ms: u64,
    /// The contacts touch the dock now.
    pub on_contacts: bool,
    /// It rains now.
    pub raining: bool,
    /// Lawn cut again near the resumes that earlier bouts had cut, m².
    pub double_mowed_m2: f64,
    /// Times the blade started again after the mower left its dock.
    pub resumes: u32,
}

/// The most zones a garden's ground truth reports.
pub const MAX_ZONES: usize = 16;

/// What of one zone the blade cut, scored on a raster of its lawn.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ZoneTruth {
    /// Lawn cells a cutting disk can reach.
    pub reachable_cells: u32,
    /// Of those, the cells the blade cut.
    pub cut_cells: u32,
    /// Reachable cells in the zone's edge strip.
    pub edge_cells: u32,
    /// Of those, the cells the blade cut.
    pub cut_edge_cells: u32,
    /// Path length driven with the blade on and the centre in the zone, metres.
    pub length_m: f64,
}

impl ZoneTruth {
    /// Share of the reachable lawn cut, %.
    pub fn coverage_pct(&self) -> f64 {
        pct(self.cut_cells, self.reachable_cells)
    }

    /// Share of the reachable edge strip cut, %.
    pub fn edge_coverage_pct(&self) -> f64 {
        pct(self.cut_edge_cells, self.edge_cells)
    }
}

/// `part` of `whole` in per cent, to two decimals; 100 of nothing.
fn pct(part: u32, whole: u32) -> f64 {
    if whole == 0 {
        100.0
    } else {
        (100.0 * f64::from(part) / f64::from(whole) * 100.0).round() / 100.0
    }
}

/// The supervisor's view of one service.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ServiceEntry {
    /// Service name.
    pub name: FixedText<16>,
    /// [`ServiceRunState`] code.
    pub state: u8,
    /// Process ID, 0 when not running.
    pub pid: u32,
    /// Milliseconds since the current process started.
    pub uptime_ms: u64,
    /// Restarts so far.
    pub restarts: u32,
    /// How the last process ended, e.g. "killed by SIGKILL".
    pub last_exit: FixedText<32>,
}

/// Whether a service runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ServiceRunState {
    /// Not started yet.
    Stopped = 0,
    /// Running.
    Running = 1,
    /// Died; waiting for its restart.
    Restarting = 2,
    /// Gave up after too many restarts.
    Failed = 3,
}

impl ServiceRunState {
    /// The state from its wire code.
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Running,
            2 => Self::Restarting,
            3 => Self::Failed,
            _ => Self::Stopped,
        }
    }

    /// A lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Stopped => "stopped",
            Self::Running => "running",
            Self::Restarting => "restarting",
            Self::Failed => "failed",
        }
    }
}

/// The supervisor's service table.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ServiceTable {
    /// One entry per service; the first `count` are used.
    pub entries: [ServiceEntry; 8],
    /// Entries in use.
    pub count: u32,
    /// True when the supervisor stopped the robot safely.
    pub safe_stopped: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcome_and_refusal_codes_round_trip_and_unknown_codes_are_none() {
        for o in [
            CommandOutcome::Completed,
            CommandOutcome::Obstructed,
            CommandOutcome::Stopped,
            CommandOutcome::DeadMan,
            CommandOutcome::Lifted,
            CommandOutcome::Docked,
        ] {
            assert_eq!(CommandOutcome::from_u8(o as u8), Some(o));
        }
        for r in [
            RefusalReason::Garbled,
            RefusalReason::Busy,
            RefusalReason::Stale,
            RefusalReason::UnknownCommand,
            RefusalReason::NotArmed,
            RefusalReason::OtherBoard,
            RefusalReason::Lifted,
            RefusalReason::Dropped,
        ] {
            assert_eq!(RefusalReason::from_u8(r as u8), Some(r));
        }
        assert_eq!(CommandOutcome::Obstructed as u8, 2);
        for v in [0, 7, 255] {
            assert_eq!(CommandOutcome::from_u8(v), None);
        }
        for v in [0, 9, 255] {
            assert_eq!(RefusalReason::from_u8(v), None);
        }
    }

    #[test]
    fn activities_keep_their_codes_and_map_onto_home_assistants() {
        for code in 1..=8 {
            let a = MowerActivity::from_u8(code).unwrap();
            assert_eq!(a as u8, code);
            assert!(
                ["mowing", "paused", "docked", "returning", "error"].contains(&a.home_assistant())
            );
        }
        assert_eq!(MowerActivity::Charging.home_assistant(), "docked");
        assert_eq!(MowerActivity::Docking.home_assistant(), "returning");
        assert_eq!(MowerActivity::from_u8(0), None);
        for code in 1..=5 {
            assert_eq!(HomeReason::from_u8(code).unwrap() as u8, code);
        }
        assert_eq!(HomeReason::from_u8(6), None);
    }

    #[test]
    fn command_kinds_round_trip_with_their_numbers_and_names() {
        let kinds = [
            (CommandKind::Forward, 1, "forward"),
            (CommandKind::Backward, 2, "backward"),
            (CommandKind::TurnLeft, 3, "left"),
            (CommandKind::TurnRight, 4, "right"),
            (CommandKind::Stop, 5, "stop"),
            (CommandKind::Scan, 6, "scan"),
            (CommandKind::Blade, 7, "blade"),
        ];
        for (kind, code, name) in kinds {
            assert_eq!(kind as u8, code);
            assert_eq!(CommandKind::from_u8(code), Some(kind));
            assert_eq!(kind.name(), name);
        }
        for v in [0, 8, 255] {
            assert_eq!(CommandKind::from_u8(v), None);
        }
    }

    #[test]
    fn operator_actions_keep_their_codes_and_unknown_codes_are_none() {
        let actions = [
            (OperatorAction::AutopilotOn, 1),
            (OperatorAction::AutopilotOff, 2),
            (OperatorAction::Forward, 3),
            (OperatorAction::Backward, 4),
            (OperatorAction::Left, 5),
            (OperatorAction::Right, 6),
            (OperatorAction::Stop, 7),
            (OperatorAction::Scan, 8),
            (OperatorAction::IncreaseStep, 9),
            (OperatorAction::DecreaseStep, 10),
            (OperatorAction::BladeOn, 11),
            (OperatorAction::BladeOff, 12),
            (OperatorAction::Dock, 13),
            (OperatorAction::ScheduleChanged, 14),
        ];
        for (action, code) in actions {
            assert_eq!(action as u8, code);
            assert_eq!(OperatorAction::from_u8(code), Some(action));
        }
        for v in [0, 15, 255] {
            assert_eq!(OperatorAction::from_u8(v), None);
        }
    }
}
