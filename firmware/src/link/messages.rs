//! The messages of the serial protocol.

use bincode::{Decode, Encode};

/// A frame from the host (the Pi) to the device (the Arduino).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
pub enum HostFrame {
    /// Run a command. Sent again with the same ID until answered.
    Command {
        /// Never reused, across restarts of any process.
        id: u64,
        /// The boot epoch of the board it is meant for, 0 while the host
        /// has heard no board. A board of another epoch refuses it
        /// ([`NakReason::OtherBoard`]): a command sent before a reset and
        /// sent again after it does not run a second time on the new board.
        board: u32,
        /// The motion this one is to follow without stopping, 0 for none.
        /// A motion that names the one running (or the last one waiting
        /// behind it) waits in the board's short queue and starts the
        /// control period that one ends at its target; one whose
        /// predecessor ended otherwise (an obstacle, a stop, the dead-man
        /// switch, a lift, the dock) is refused ([`NakReason::Dropped`]),
        /// and one whose predecessor completed before it came starts at
        /// once.
        after: u64,
        /// What to do.
        command: Command,
    },
    /// Keeps the dead-man switch from tripping.
    Heartbeat {
        /// Increments with every heartbeat.
        seq: u32,
    },
    /// Re-arms the dead-man switch after it tripped (or after boot).
    Arm,
}

/// A command for the robot's body.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
pub enum Command {
    /// Drive forward until both wheels travelled `ticks` on average.
    Forward {
        /// Encoder ticks.
        ticks: u32,
    },
    /// Drive backward by `ticks`.
    Backward {
        /// Encoder ticks.
        ticks: u32,
    },
    /// Turn on the spot, counter-clockwise when `left`.
    Turn {
        /// Direction.
        left: bool,
        /// Angle in millidegrees.
        mdeg: u32,
    },
    /// Stop the motors now. Always accepted, also when disarmed or busy.
    Stop,
    /// Sweep the lidar across the front half-plane, reporting each step.
    Scan,
    /// Turn the cutting motor on or off. It runs and completes at once
    /// (ACK, then DONE with no ticks), alongside a running motion, which it
    /// neither waits for nor ends. Turning it on needs the dead-man switch
    /// armed; turning it off is always accepted, like [`Command::Stop`].
    /// A stop and a dead-man trip turn it off too.
    Blade {
        /// On when true, off when false.
        on: bool,
    },
}

impl Command {
    /// Whether the command moves the wheels.
    pub fn is_motion(&self) -> bool {
        matches!(
            self,
            Command::Forward { .. } | Command::Backward { .. } | Command::Turn { .. }
        )
    }

    /// Whether the command needs the dead-man switch armed: the motions,
    /// and turning the blade on. A stop and turning the blade off make the
    /// robot safer, so they are accepted disarmed.
    pub fn needs_arming(&self) -> bool {
        self.is_motion() || *self == Command::Blade { on: true }
    }
}

/// A frame from the device to the host; every one carries the boot epoch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
pub struct DeviceFrame {
    /// Chosen at each boot, never 0: a change means the board reset.
    pub epoch: u32,
    /// The message.
    pub msg: DeviceMsg,
}

/// What the device says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
pub enum DeviceMsg {
    /// The command was accepted (and runs, or ran).
    Ack {
        /// Command ID.
        id: u64,
    },
    /// The command was refused; it did not run.
    Nak {
        /// Command ID; 0 when the frame was garbled and no ID was readable.
        id: u64,
        /// Why.
        reason: NakReason,
    },
    /// The command finished.
    Done {
        /// Command ID.
        id: u64,
        /// How it ended.
        outcome: Outcome,
        /// Left wheel ticks travelled by the command (signed).
        ticks_left: i32,
        /// Right wheel ticks travelled by the command (signed).
        ticks_right: i32,
    },
    /// Periodic state of the sensors.
    Report(Report),
}

/// Why the device refused a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
#[repr(u8)]
pub enum NakReason {
    /// A frame failed its CRC or framing.
    Garbled = 1,
    /// Another motion is still running.
    Busy = 2,
    /// The ID is older than the newest executed one and no longer cached.
    Stale = 3,
    /// The command is not known to this firmware.
    UnknownCommand = 4,
    /// The dead-man switch is not armed.
    NotArmed = 5,
    /// The command was meant for a board of another boot epoch: it was
    /// sent before this board started.
    OtherBoard = 6,
    /// The mower is lifted or tilted past its limit: nothing that moves
    /// the wheels or turns the blade on runs until it stands again.
    Lifted = 7,
    /// The motion it was to follow (`after`) did not reach its target: an
    /// obstacle, a stop, the dead-man switch, a lift or the dock ended it
    /// and dropped what waited behind it. It did not run.
    Dropped = 8,
}

/// How a command ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Encode, Decode)]
#[repr(u8)]
pub enum Outcome {
    /// It ran to its target.
    Completed = 1,
    /// An obstacle ahead stopped it.
    Obstructed = 2,
    /// A stop command ended it.
    Stopped = 3,
    /// The dead-man switch tripped.
    DeadMan = 4,
    /// The mower was lifted or tilted past its limit: wheels and blade
    /// stopped.
    Lifted = 5,
    /// The charging contacts closed: a move onto the dock ends there.
    Docked = 6,
}

/// The periodic sensor report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Encode, Decode)]
pub struct Report {
    /// Increments with every report.
    pub seq: u32,
    /// Device clock, milliseconds since boot.
    pub time_ms: u64,
    /// Cumulative left ticks.
    pub ticks_left: i64,
    /// Cumulative right ticks.
    pub ticks_right: i64,
    /// Ultrasonic ranges (right, front-right, front, front-left, left), mm.
    pub ultrasonic_mm: [u16; 5],
    /// Lidar range, mm, 0 for no return.
    pub lidar_mm: u16,
    /// Lidar stepper angle, millidegrees from straight ahead.
    pub lidar_angle_mdeg: i32,
    /// Magnetometer heading, millidegrees CCW from east.
    pub heading_mdeg: i32,
    /// ID of the running command, 0 when idle.
    pub active_id: u64,
    /// Bits of [`report_flags`]: armed, moving, stopped by an obstacle,
    /// blade on, on the dock, charging, rain, lifted, tilted.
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

/// Bits of [`Report::flags`]. The serial gateway maps them to the flags
/// that cross a process boundary (`tankerino_ipc_types::report_flags`) in
/// one place, its `codes` module.
pub mod report_flags {
    /// The dead-man switch is armed: motion commands are accepted.
    pub const ARMED: u32 = 1;
    /// The wheels are being driven.
    pub const MOVING: u32 = 1 << 1;
    /// The last motion was stopped by an obstacle ahead.
    pub const OBSTACLE_STOP: u32 = 1 << 2;
    /// The cutting motor is on.
    pub const BLADE: u32 = 1 << 3;
    /// The charging contacts touch the dock.
    pub const DOCKED: u32 = 1 << 4;
    /// The dock is charging the pack.
    pub const CHARGING: u32 = 1 << 5;
    /// The rain sensor is wet.
    pub const RAIN: u32 = 1 << 6;
    /// The lift sensor says the body is off its wheels.
    pub const LIFTED: u32 = 1 << 7;
    /// The body is tilted past the firmware's limit.
    pub const TILTED: u32 = 1 << 8;
}
