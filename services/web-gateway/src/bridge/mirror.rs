//! The gateway's mirror of the robot's state: the latest value of every
//! topic it follows, when it arrived, the assembled map and the planned
//! path.
//!
//! [`Mirror`] is owned by the IPC thread, which feeds it samples together
//! with the time they arrived; [`Mirror::snapshot`] hands an immutable,
//! cheap-to-clone [`Snapshot`] to the web side.

use std::sync::Arc;
use std::time::Instant;

use tankerino_ipc_types::{
    CommandRequest, GroundTruth, LinkStats, MissionStatus, OperatorAction, PathHeader, PathPoint,
    Pose, SensorReport, ServiceTable, TileHeader,
};

use crate::map::{apply_tile, MapGrid, TileError};
use crate::record::CommandCounts;

/// A value and when the gateway received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// The value.
    pub value: T,
    /// When it arrived.
    pub at: Instant,
}

/// The planned path, as the planner published it last.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanPath {
    /// The plan's revision.
    pub revision: u64,
    /// Index of the point the robot heads for.
    pub next: u32,
    /// The path's points, metres in the world frame.
    pub points: Vec<PathPoint>,
}

/// An operator command this gateway published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SentCommand {
    /// What was asked for.
    pub action: OperatorAction,
    /// Its sequence number.
    pub seq: u64,
}

/// Everything the web side shows, as of one moment.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// The localizer's pose.
    pub pose: Option<Stamped<Pose>>,
    /// The planner's mission status.
    pub mission: Option<Stamped<MissionStatus>>,
    /// The serial gateway's link counters.
    pub link: Option<Stamped<LinkStats>>,
    /// The supervisor's service table.
    pub services: Option<Stamped<ServiceTable>>,
    /// The simulator's ground truth (simulation only).
    pub truth: Option<Stamped<GroundTruth>>,
    /// The last sensor report.
    pub sensors: Option<Stamped<SensorReport>>,
    /// The planned path.
    pub path: Option<Arc<PlanPath>>,
    /// The map, once a tile arrived.
    pub map: Option<Arc<MapGrid>>,
    /// The last operator command published, and how many were.
    pub last_command: Option<SentCommand>,
    /// Operator commands published since the start.
    pub commands_sent: u64,
    /// The planner's command requests, counted by kind.
    pub commands: CommandCounts,
}

/// The state mirror, fed by the IPC thread.
#[derive(Debug, Default)]
pub struct Mirror {
    state: Snapshot,
    changed: bool,
}

impl Mirror {
    /// An empty mirror.
    #[cfg(test)]
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty mirror whose command counts continue from `counts` (kept
    /// by an earlier run of the gateway in the same mission).
    pub fn with_commands(counts: CommandCounts) -> Self {
        let mut mirror = Self::default();
        mirror.state.commands = counts;
        mirror
    }

    /// Counts a command request of the planner.
    pub fn command_request(&mut self, request: &CommandRequest) {
        let before = self.state.commands;
        self.state.commands.observe(request);
        self.changed |= before != self.state.commands;
    }

    /// Records a pose.
    pub fn pose(&mut self, value: Pose, at: Instant) {
        self.state.pose = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records a mission status.
    pub fn mission(&mut self, value: MissionStatus, at: Instant) {
        self.state.mission = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records link counters.
    pub fn link(&mut self, value: LinkStats, at: Instant) {
        self.state.link = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records the service table.
    pub fn services(&mut self, value: ServiceTable, at: Instant) {
        self.state.services = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records the ground truth.
    pub fn truth(&mut self, value: GroundTruth, at: Instant) {
        self.state.truth = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records a sensor report.
    pub fn sensors(&mut self, value: SensorReport, at: Instant) {
        self.state.sensors = Some(Stamped { value, at });
        self.changed = true;
    }

    /// Records a planned path; the points are copied.
    pub fn path(&mut self, header: PathHeader, points: &[PathPoint]) {
        self.state.path = Some(Arc::new(PlanPath {
            revision: header.revision,
            next: header.next,
            points: points.to_vec(),
        }));
        self.changed = true;
    }

    /// Applies a map tile; one the map holds already changes nothing.
    pub fn tile(&mut self, header: &TileHeader, cells: &[u8]) -> Result<(), TileError> {
        if apply_tile(&mut self.state.map, header, cells)? {
            self.changed = true;
        }
        Ok(())
    }

    /// Records an operator command that was published.
    pub fn command_sent(&mut self, command: SentCommand) {
        self.state.last_command = Some(command);
        self.state.commands_sent += 1;
        self.changed = true;
    }

    /// Whether anything changed since the last snapshot.
    pub fn has_changes(&self) -> bool {
        self.changed
    }

    /// A snapshot if anything changed since the last one.
    pub fn take_snapshot(&mut self) -> Option<Arc<Snapshot>> {
        std::mem::take(&mut self.changed).then(|| self.snapshot())
    }

    /// A snapshot of the current state.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        Arc::new(self.state.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_only_after_changes() {
        let mut m = Mirror::new();
        assert!(m.take_snapshot().is_none());
        let now = Instant::now();
        m.pose(
            Pose {
                x: 1.0,
                ..Pose::default()
            },
            now,
        );
        let s = m.take_snapshot().unwrap();
        assert_eq!(s.pose.unwrap().value.x, 1.0);
        assert!(m.take_snapshot().is_none());
        m.command_sent(SentCommand {
            action: OperatorAction::Stop,
            seq: 9,
        });
        let s = m.take_snapshot().unwrap();
        assert_eq!(s.commands_sent, 1);
        assert_eq!(s.last_command.unwrap().seq, 9);
    }

    #[test]
    fn path_is_copied() {
        let mut m = Mirror::new();
        let points = [PathPoint { x: 1.0, y: 2.0 }, PathPoint { x: 3.0, y: 4.0 }];
        m.path(
            PathHeader {
                revision: 7,
                next: 1,
            },
            &points,
        );
        let path = m.snapshot().path.clone().unwrap();
        assert_eq!(path.revision, 7);
        assert_eq!(path.points, points);
    }
}
