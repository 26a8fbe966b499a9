//! The gateway's core (sans-IO): the robot's state in, what to publish on
//! the broker out; a message from the broker in, the operator action to
//! publish on iceoryx2 out (or the reason it is dropped).
//!
//! The shell feeds [`Relay`] the samples it takes from iceoryx2 and the
//! messages and connection events of the MQTT client, with the time as a
//! value, publishes what [`Relay::due`] returns and sleeps until
//! [`Relay::next_deadline`]. Each kind of state is published when it
//! changed, at most once per its period (the pose and the state 5 times a
//! second, the map every 10 s), and all of it, retained, again on every
//! connection, so a broker that restarted without persistence has it back.
//!
//! Commands pass the checks a browser command passes: a drive needs manual
//! mode (a stop does not), at most [`COMMAND_RATE`] a second in bursts of
//! [`COMMAND_BURST`], payloads at most [`MAX_PAYLOAD`] bytes of the exact
//! form. A start while the mower mows (or was just told to) acts once: the
//! second is counted as a duplicate, as is a message the broker delivers
//! again (QoS 1, DUP set, with a packet ID seen within [`DUP_WINDOW`]).
//! Every message dropped is counted by its reason, and changes nothing.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rumqttc::QoS;
use serde::{Deserialize, Serialize};
use serde_json::json;
use tankerino_ipc_types::{
    HomeReason, LinkStats, MissionState, MissionStatus, MowerActivity, OperatorAction, Pose,
    ServiceTable, TileHeader,
};
use tankerino_map_layers::assembled::{apply_tile, Layer, MapGrid, TileError};

use crate::discovery;
use crate::topics::{Topics, OFFLINE, ONLINE};
use crate::Publication;

/// The pose is published at most this often: the first pose to arrive
/// once this long has passed goes out at once.
pub const POSE_EVERY: Duration = Duration::from_millis(200);
/// A pose that arrived too soon goes out this long after its turn came if
/// no newer one has arrived by then (the robot stopped reporting fast).
pub const POSE_GRACE: Duration = Duration::from_millis(100);
/// The mission's state is published at most this often.
pub const STATE_EVERY: Duration = Duration::from_millis(200);
/// The map image is published at most this often.
pub const MAP_EVERY: Duration = Duration::from_secs(10);
/// The gateway's counters are published at most this often.
pub const COUNTERS_EVERY: Duration = Duration::from_secs(1);
/// Commands accepted per second, on average.
pub const COMMAND_RATE: f64 = 10.0;
/// Commands accepted at once after a quiet spell.
pub const COMMAND_BURST: f64 = 20.0;
/// The longest command payload.
pub const MAX_PAYLOAD: usize = 256;
/// A redelivered message (DUP) with a packet ID seen within this long is
/// the same message.
pub const DUP_WINDOW: Duration = Duration::from_secs(30);
/// After an autopilot command, this long for the mission status to show
/// it; a second, equal command meanwhile is a duplicate.
pub const SETTLE: Duration = Duration::from_secs(3);

/// The lawn mower entity's activity, as Home Assistant names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    /// The autopilot mows (or leaves the dock to).
    Mowing,
    /// Manual mode, waiting, or the plan done without a dock.
    Paused,
    /// In the dock, charging or not.
    Docked,
    /// On the way home, or docking.
    Returning,
    /// Stopped safely after a failure, lifted, stuck: needs the owner.
    Error,
}

impl Activity {
    /// The payload of the activity topic.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mowing => "mowing",
            Self::Paused => "paused",
            Self::Docked => "docked",
            Self::Returning => "returning",
            Self::Error => "error",
        }
    }

    /// The activity of the mower's day, mapped one to one onto Home
    /// Assistant's.
    fn of_day(a: MowerActivity) -> Self {
        match a.home_assistant() {
            "mowing" => Self::Mowing,
            "docked" => Self::Docked,
            "returning" => Self::Returning,
            "error" => Self::Error,
            _ => Self::Paused,
        }
    }
}

/// Messages from the broker, counted by what became of them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Messages on the command and drive topics.
    pub received: u64,
    /// Operator actions published on iceoryx2.
    pub executed: u64,
    /// A second start or pause, or a redelivery, that changed nothing.
    pub duplicates: u64,
    /// Refused by the mission's rules (a drive in automatic mode).
    pub refused: u64,
    /// Over the rate limit.
    pub rate_limited: u64,
    /// Too long, not UTF-8, not JSON of the drive's form.
    pub malformed: u64,
    /// Well formed but not a command the gateway knows.
    pub unknown: u64,
    /// Connections to the broker made.
    pub connects: u64,
}

/// What became of a message from the broker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Publish this operator action.
    Execute(OperatorAction),
    /// Already done, or a redelivery.
    Duplicate,
    /// Not allowed now.
    Refused(&'static str),
    /// Too many commands.
    RateLimited,
    /// Not of the expected form.
    Malformed,
    /// Not a known command.
    Unknown,
}

/// The drive topic's payload, as the web API's `POST /api/drive` body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DriveBody {
    command: String,
}

/// A token bucket over the time given as values.
#[derive(Debug, Clone)]
struct TokenBucket {
    tokens: f64,
    at: Option<Instant>,
}

impl TokenBucket {
    fn new() -> Self {
        Self {
            tokens: COMMAND_BURST,
            at: None,
        }
    }

    fn take(&mut self, now: Instant) -> bool {
        if let Some(at) = self.at {
            let dt = now.saturating_duration_since(at).as_secs_f64();
            self.tokens = (self.tokens + dt * COMMAND_RATE).min(COMMAND_BURST);
        }
        self.at = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// One kind of state: changed since it was published, and when it was.
#[derive(Debug, Clone, Copy, Default)]
struct Pacing {
    dirty: bool,
    sent_at: Option<Instant>,
}

impl Pacing {
    /// When it may be published next, if it waits to be.
    fn due_at(&self, every: Duration) -> Option<Instant> {
        self.dirty.then(|| self.sent_at.map(|t| t + every))?
    }

    /// Whether it is to be published now; marks it published if so.
    fn take(&mut self, now: Instant, every: Duration) -> bool {
        let due = self.dirty && self.sent_at.is_none_or(|t| now >= t + every);
        if due {
            self.dirty = false;
            self.sent_at = Some(now);
        }
        due
    }
}

/// The gateway's core; see the module documentation.
#[derive(Debug)]
pub struct Relay {
    topics: Topics,
    connected: bool,
    mission: Option<MissionStatus>,
    services: Option<ServiceTable>,
    link: Option<LinkStats>,
    pose: Option<(Pose, u64)>,
    /// When the latest pose arrived.
    pose_at: Option<Instant>,
    map: Option<std::sync::Arc<MapGrid>>,
    map_version: Option<u64>,
    last_state: Option<String>,
    last_activity: Option<Activity>,
    state: Pacing,
    pose_pace: Pacing,
    map_pace: Pacing,
    counters_pace: Pacing,
    counters: Counters,
    bucket: TokenBucket,
    /// An autopilot command published and not yet shown by the mission.
    pending: Option<(bool, Instant)>,
    /// Packet IDs of recent QoS 1 messages.
    recent: VecDeque<(u16, Instant)>,
}

impl Relay {
    /// The core of the gateway of the mower named by `topics`.
    pub fn new(topics: Topics) -> Self {
        Self {
            topics,
            connected: false,
            mission: None,
            services: None,
            link: None,
            pose: None,
            pose_at: None,
            map: None,
            map_version: None,
            last_state: None,
            last_activity: None,
            state: Pacing::default(),
            pose_pace: Pacing::default(),
            map_pace: Pacing::default(),
            counters_pace: Pacing::default(),
            counters: Counters::default(),
            bucket: TokenBucket::new(),
            pending: None,
            recent: VecDeque::new(),
        }
    }

    /// The mower's topics.
    pub fn topics(&self) -> &Topics {
        &self.topics
    }

    /// The counters of the messages from the broker.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The last will: availability offline, retained.
    pub fn last_will(&self) -> Publication {
        Publication::retained(self.topics.availability.clone(), OFFLINE.into())
    }

    /// The broker accepted the connection: availability online, every
    /// discovery config, and the current state, all retained.
    pub fn connected(&mut self, now: Instant) -> Vec<Publication> {
        self.connected = true;
        self.counters.connects += 1;
        let mut out = vec![Publication::retained(
            self.topics.availability.clone(),
            ONLINE.into(),
        )];
        out.extend(discovery::configs(&self.topics));
        // Everything known is sent again now, whatever its pacing.
        self.last_state = None;
        self.last_activity = None;
        self.map_version = None;
        for pace in [
            &mut self.state,
            &mut self.pose_pace,
            &mut self.map_pace,
            &mut self.counters_pace,
        ] {
            *pace = Pacing {
                dirty: true,
                sent_at: None,
            };
        }
        out.extend(self.due(now));
        out
    }

    /// The connection to the broker is lost; nothing is published until
    /// it is back.
    pub fn disconnected(&mut self) {
        self.connected = false;
    }

    /// The planner's mission status.
    pub fn mission(&mut self, status: MissionStatus) {
        if let Some((on, _)) = self.pending {
            if status.autopilot == on {
                self.pending = None;
            }
        }
        self.mission = Some(status);
        self.state.dirty = true;
    }

    /// The supervisor's service table.
    pub fn services(&mut self, table: ServiceTable) {
        self.services = Some(table);
        self.state.dirty = true;
    }

    /// The serial gateway's link counters.
    pub fn link(&mut self, stats: LinkStats) {
        self.link = Some(stats);
        self.state.dirty = true;
    }

    /// The localizer's pose, arrived at `now`, and the wall-clock time of
    /// its arrival (microseconds since the Unix epoch), which the pose
    /// message carries for a subscriber that measures how late it comes.
    pub fn pose(&mut self, pose: Pose, now: Instant, unix_us: u64) {
        self.pose = Some((pose, unix_us));
        self.pose_at = Some(now);
        self.pose_pace.dirty = true;
        self.state.dirty = true;
    }

    /// A map tile from the mapper.
    pub fn tile(&mut self, header: &TileHeader, cells: &[u8]) -> Result<(), TileError> {
        if apply_tile(&mut self.map, header, cells)? {
            self.map_pace.dirty = true;
        }
        Ok(())
    }

    /// The activity of the lawn mower entity, once the mission is known.
    pub fn activity(&self) -> Option<Activity> {
        let mission = self.mission?;
        let safe_stopped = self.services.is_some_and(|t| t.safe_stopped)
            || MissionState::from_u8(mission.state) == MissionState::SafeStopped;
        let day = MowerActivity::from_u8(mission.day.activity);
        Some(if safe_stopped {
            Activity::Error
        } else if let Some(a) = day {
            Activity::of_day(a)
        } else if mission.autopilot && MissionState::from_u8(mission.state) == MissionState::Running
        {
            Activity::Mowing
        } else {
            Activity::Paused
        })
    }

    /// Whether the mission has a mower's day (a dock and a battery).
    fn has_day(&self) -> bool {
        self.mission
            .is_some_and(|m| MowerActivity::from_u8(m.day.activity).is_some())
    }

    /// Why the mower last went home.
    fn home_reason(&self) -> Option<HomeReason> {
        self.mission
            .and_then(|m| HomeReason::from_u8(m.day.home_reason))
    }

    /// Whether the mower's day holds it where a start would let it go:
    /// an error, or sent home by the owner.
    fn held(&self) -> bool {
        self.has_day()
            && (self.activity() == Some(Activity::Error)
                || (matches!(
                    self.activity(),
                    Some(Activity::Docked | Activity::Returning)
                ) && self.home_reason() == Some(HomeReason::Operator)))
    }

    /// Whether the autopilot is on, or was just asked to be.
    fn autopilot(&self, now: Instant) -> bool {
        match self.pending {
            Some((on, at)) if now.saturating_duration_since(at) < SETTLE => on,
            _ => self.mission.is_some_and(|m| m.autopilot),
        }
    }

    /// A message from the broker on `topic`; `redelivered` is the MQTT DUP
    /// flag, `pkid` its packet ID (0 for QoS 0).
    pub fn message(
        &mut self,
        topic: &str,
        payload: &[u8],
        redelivered: bool,
        pkid: u16,
        now: Instant,
    ) -> Verdict {
        self.counters_pace.dirty = true;
        self.counters.received += 1;
        let verdict = self.judge(topic, payload, redelivered, pkid, now);
        let counter = match verdict {
            Verdict::Execute(action) => {
                if matches!(
                    action,
                    OperatorAction::AutopilotOn | OperatorAction::AutopilotOff
                ) {
                    self.pending = Some((action == OperatorAction::AutopilotOn, now));
                }
                &mut self.counters.executed
            }
            Verdict::Duplicate => &mut self.counters.duplicates,
            Verdict::Refused(_) => &mut self.counters.refused,
            Verdict::RateLimited => &mut self.counters.rate_limited,
            Verdict::Malformed => &mut self.counters.malformed,
            Verdict::Unknown => &mut self.counters.unknown,
        };
        *counter += 1;
        verdict
    }

    fn judge(
        &mut self,
        topic: &str,
        payload: &[u8],
        redelivered: bool,
        pkid: u16,
        now: Instant,
    ) -> Verdict {
        while self
            .recent
            .front()
            .is_some_and(|(_, at)| now.saturating_duration_since(*at) > DUP_WINDOW)
        {
            self.recent.pop_front();
        }
        if pkid != 0 {
            if redelivered && self.recent.iter().any(|(id, _)| *id == pkid) {
                return Verdict::Duplicate;
            }
            self.recent.push_back((pkid, now));
        }
        if !self.bucket.take(now) {
            return Verdict::RateLimited;
        }
        if payload.len() > MAX_PAYLOAD {
            return Verdict::Malformed;
        }
        let Ok(text) = std::str::from_utf8(payload) else {
            return Verdict::Malformed;
        };
        if topic == self.topics.command {
            let autopilot = self.autopilot(now);
            match text.trim() {
                // A mower with a day that an error or the owner holds
                // (docked, or home) starts again on a start.
                "start_mowing" if autopilot && !self.held() => Verdict::Duplicate,
                "start_mowing" => Verdict::Execute(OperatorAction::AutopilotOn),
                // With a dock the mower goes home; without one docking
                // stops it where it is.
                "dock" if self.has_day() => match self.activity() {
                    Some(Activity::Docked | Activity::Returning)
                        if self.home_reason() == Some(HomeReason::Operator) =>
                    {
                        Verdict::Duplicate
                    }
                    _ => Verdict::Execute(OperatorAction::Dock),
                },
                "pause" | "dock" if !autopilot => Verdict::Duplicate,
                "pause" | "dock" => Verdict::Execute(OperatorAction::AutopilotOff),
                _ => Verdict::Unknown,
            }
        } else if topic == self.topics.drive {
            let Ok(body) = serde_json::from_str::<DriveBody>(text) else {
                return Verdict::Malformed;
            };
            match OperatorAction::drive_command(&body.command) {
                None => Verdict::Unknown,
                Some(action) if self.autopilot(now) && !action.works_in_automatic() => {
                    Verdict::Refused("manual drive needs manual mode: pause the mower first")
                }
                Some(action) => Verdict::Execute(action),
            }
        } else {
            Verdict::Unknown
        }
    }

    /// What is due to be published now; nothing while disconnected.
    pub fn due(&mut self, now: Instant) -> Vec<Publication> {
        let mut out = Vec::new();
        if !self.connected {
            return out;
        }
        // Each kind waits while there is nothing of it to send.
        if self.mission.is_some() && self.state.take(now, STATE_EVERY) {
            if let Some(activity) = self.activity() {
                if self.last_activity != Some(activity) {
                    self.last_activity = Some(activity);
                    out.push(Publication::retained(
                        self.topics.activity.clone(),
                        activity.name().into(),
                    ));
                }
                let state = self.state_json(activity);
                if self.last_state.as_ref() != Some(&state) {
                    out.push(Publication::retained(
                        self.topics.state.clone(),
                        state.clone().into_bytes(),
                    ));
                    self.last_state = Some(state);
                }
            }
        }
        if self.pose_due(now) && self.pose_pace.take(now, Duration::ZERO) {
            if let Some((pose, unix_us)) = self.pose {
                let payload = json!({
                    "x": round(pose.x, 3),
                    "y": round(pose.y, 3),
                    "theta": round(pose.theta, 4),
                    "seq": pose.seq,
                    "t_us": unix_us,
                });
                out.push(Publication {
                    topic: self.topics.pose.clone(),
                    payload: payload.to_string().into_bytes(),
                    retain: true,
                    qos: QoS::AtMostOnce,
                });
            }
        }
        if self.map.is_some() && self.map_pace.take(now, MAP_EVERY) {
            if let Some(map) = &self.map {
                if self.map_version != Some(map.version()) {
                    match map.layer_png(Layer::Combined) {
                        Ok(png) => {
                            self.map_version = Some(map.version());
                            out.push(Publication::retained(self.topics.map.clone(), png));
                        }
                        Err(e) => tracing::warn!(error = %e, "cannot draw the map"),
                    }
                }
            }
        }
        if self.counters_pace.take(now, COUNTERS_EVERY) {
            let payload = serde_json::to_vec(&self.counters).unwrap_or_default();
            out.push(Publication::retained(self.topics.gateway.clone(), payload));
        }
        out
    }

    /// Whether the pose waiting is to go out now: the first to arrive after
    /// its turn came goes out on arrival; one that came too soon, once
    /// [`POSE_GRACE`] has passed since its turn without a newer one.
    fn pose_due(&self, now: Instant) -> bool {
        let Some(arrived) = self.pose_at else {
            return false;
        };
        match self.pose_pace.sent_at {
            None => true,
            Some(sent) => arrived >= sent + POSE_EVERY || now >= sent + POSE_EVERY + POSE_GRACE,
        }
    }

    /// How long until something waiting is due, if anything waits.
    pub fn next_deadline(&self, now: Instant) -> Option<Duration> {
        if !self.connected {
            return None;
        }
        [
            self.mission.and(self.state.due_at(STATE_EVERY)),
            self.pose
                .and(self.pose_pace.due_at(POSE_EVERY + POSE_GRACE)),
            self.map.as_ref().and(self.map_pace.due_at(MAP_EVERY)),
            self.counters_pace.due_at(COUNTERS_EVERY),
        ]
        .into_iter()
        .flatten()
        .min()
        .map(|at| at.saturating_duration_since(now))
    }

    /// The mission's state as the state topic carries it.
    fn state_json(&self, activity: Activity) -> String {
        let mission = self.mission.unwrap_or_default();
        let pct = |done: u32, total: u32| {
            if total == 0 {
                0.0
            } else {
                round(f64::from(done) * 100.0 / f64::from(total), 1)
            }
        };
        let link = match self.link {
            None => "unknown",
            Some(l) if l.connected => "connected",
            Some(_) => "disconnected",
        };
        let link_counters = self.link.map_or(json!({}), |l| {
            json!({
                "retransmits": l.retransmits,
                "bad_frames": l.bad_frames,
                "naks": l.naks,
                "undelivered": l.undelivered,
                "indeterminate": l.indeterminate,
            })
        });
        json!({
            "activity": activity.name(),
            "mode": if mission.autopilot { "automatic" } else { "manual" },
            "mission": MissionState::from_u8(mission.state).name(),
            "progress_pct": pct(mission.waypoints_done, mission.waypoints_total),
            "zone": mission.zone,
            "zone_progress_pct": pct(mission.zone_waypoints_done, mission.zone_waypoints_total),
            "safe_stopped": activity == Activity::Error,
            "day_activity": MowerActivity::from_u8(mission.day.activity).map(MowerActivity::name),
            "battery_pct": MowerActivity::from_u8(mission.day.activity)
                .map(|_| round(f64::from(mission.day.battery_pct), 1)),
            "minutes_to_window": (mission.day.activity != 0 && mission.day.minutes_to_window != u32::MAX)
                .then_some(mission.day.minutes_to_window),
            "home_reason": HomeReason::from_u8(mission.day.home_reason).map(HomeReason::name),
            "localization_sigma_m": self.pose.map(|(p, _)| round(position_sigma(&p), 2)),
            "link": link,
            "link_counters": link_counters,
        })
        .to_string()
    }
}

/// The standard deviation of the position along its least certain
/// direction: the square root of the larger eigenvalue of the pose's x-y
/// covariance, metres.
pub fn position_sigma(pose: &Pose) -> f64 {
    let (a, b, d) = (pose.covariance[0], pose.covariance[1], pose.covariance[4]);
    let mean = (a + d) / 2.0;
    let spread = ((a - d) * (a - d) / 4.0 + b * b).sqrt();
    (mean + spread).max(0.0).sqrt()
}

fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relay() -> (Relay, Instant) {
        let mut r = Relay::new(Topics::new("m"));
        let now = Instant::now();
        r.connected(now);
        (r, now)
    }

    fn status(autopilot: bool, state: MissionState) -> MissionStatus {
        MissionStatus {
            autopilot,
            state: state as u8,
            waypoints_done: 1,
            waypoints_total: 4,
            ..MissionStatus::default()
        }
    }

    fn topics_of(p: &[Publication]) -> Vec<&str> {
        p.iter().map(|p| p.topic.as_str()).collect()
    }

    #[test]
    fn a_connection_publishes_availability_discovery_and_state() {
        let mut r = Relay::new(Topics::new("m"));
        let now = Instant::now();
        r.mission(status(false, MissionState::Idle));
        assert!(r.due(now).is_empty(), "nothing while disconnected");
        let out = r.connected(now);
        let topics = topics_of(&out);
        assert_eq!(topics[0], "tankerino/m/availability");
        assert_eq!(out[0].payload, b"online");
        assert!(topics.contains(&"homeassistant/lawn_mower/m/config"));
        assert!(topics.contains(&"tankerino/m/activity"));
        assert!(topics.contains(&"tankerino/m/state"));
        let state: serde_json::Value = serde_json::from_slice(
            &out[topics
                .iter()
                .position(|t| *t == "tankerino/m/state")
                .unwrap()]
            .payload,
        )
        .unwrap();
        assert_eq!(state["progress_pct"], 25.0);
        assert_eq!(state["activity"], "paused");
        // Reconnected: all of it again.
        r.disconnected();
        let again = r.connected(now + Duration::from_millis(1));
        assert_eq!(topics_of(&again).len(), topics.len());
        assert_eq!(r.counters().connects, 2);
    }

    #[test]
    fn state_is_paced_and_sent_only_when_changed() {
        let (mut r, t0) = relay();
        r.mission(status(true, MissionState::Running));
        let out = r.due(t0 + Duration::from_millis(1));
        assert!(topics_of(&out).contains(&"tankerino/m/activity"));
        let t1 = t0 + Duration::from_millis(50);
        r.mission(MissionStatus {
            waypoints_done: 2,
            ..status(true, MissionState::Running)
        });
        assert!(r.due(t1).iter().all(|p| p.topic != "tankerino/m/state"));
        let wait = r.next_deadline(t1).unwrap();
        assert!(wait <= STATE_EVERY && wait > Duration::ZERO);
        let out = r.due(t1 + wait);
        assert_eq!(
            topics_of(&out),
            ["tankerino/m/state"],
            "the activity did not change"
        );
        // The same status again publishes nothing.
        r.mission(MissionStatus {
            waypoints_done: 2,
            ..status(true, MissionState::Running)
        });
        assert!(r.due(t1 + wait + STATE_EVERY).is_empty());
        assert_eq!(r.next_deadline(t1 + wait + STATE_EVERY), None);
    }

    #[test]
    fn activity_follows_the_mission_and_the_safe_stop() {
        let (mut r, _) = relay();
        assert_eq!(r.activity(), None);
        r.mission(status(true, MissionState::Running));
        assert_eq!(r.activity(), Some(Activity::Mowing));
        r.mission(status(true, MissionState::Completed));
        assert_eq!(r.activity(), Some(Activity::Paused));
        r.services(ServiceTable {
            safe_stopped: true,
            ..ServiceTable::default()
        });
        assert_eq!(r.activity(), Some(Activity::Error));
    }

    #[test]
    fn the_days_activities_map_onto_home_assistants_and_dock_sends_it_home() {
        let (mut r, t0) = relay();
        let with_day = |activity: MowerActivity, reason: u8| MissionStatus {
            day: tankerino_ipc_types::DayStatus {
                activity: activity as u8,
                home_reason: reason,
                battery_pct: 57.25,
                minutes_to_window: 0,
                ..Default::default()
            },
            ..status(true, MissionState::Running)
        };
        for (a, want) in [
            (MowerActivity::Charging, Activity::Docked),
            (MowerActivity::Docked, Activity::Docked),
            (MowerActivity::Leaving, Activity::Mowing),
            (MowerActivity::Mowing, Activity::Mowing),
            (MowerActivity::Docking, Activity::Returning),
            (MowerActivity::Returning, Activity::Returning),
            (MowerActivity::Error, Activity::Error),
        ] {
            r.mission(with_day(a, 0));
            assert_eq!(r.activity(), Some(want), "{a:?}");
        }
        r.mission(with_day(MowerActivity::Mowing, 0));
        let cmd = "tankerino/m/command";
        assert_eq!(
            r.message(cmd, b"dock", false, 1, t0),
            Verdict::Execute(OperatorAction::Dock)
        );
        // Home because the owner said so: a second dock changes nothing,
        // a start lets it out again.
        r.mission(with_day(
            MowerActivity::Returning,
            HomeReason::Operator as u8,
        ));
        assert_eq!(r.message(cmd, b"dock", false, 2, t0), Verdict::Duplicate);
        assert_eq!(
            r.message(cmd, b"start_mowing", false, 3, t0),
            Verdict::Execute(OperatorAction::AutopilotOn)
        );
        let state: serde_json::Value =
            serde_json::from_str(&r.state_json(Activity::Returning)).unwrap();
        assert_eq!(state["battery_pct"], 57.3);
        assert_eq!(state["day_activity"], "returning");
        assert_eq!(state["home_reason"], "operator");
    }

    #[test]
    fn a_start_acts_once_and_a_redelivery_is_a_duplicate() {
        let (mut r, t0) = relay();
        r.mission(status(false, MissionState::Idle));
        let cmd = "tankerino/m/command";
        assert_eq!(
            r.message(cmd, b"start_mowing", false, 7, t0),
            Verdict::Execute(OperatorAction::AutopilotOn)
        );
        // The broker delivers the same message again.
        assert_eq!(
            r.message(cmd, b"start_mowing", true, 7, t0),
            Verdict::Duplicate
        );
        // A second start before the mission shows the first.
        assert_eq!(
            r.message(cmd, b"start_mowing", false, 8, t0),
            Verdict::Duplicate
        );
        r.mission(status(true, MissionState::Running));
        assert_eq!(
            r.message(cmd, b"start_mowing", false, 9, t0 + SETTLE * 2),
            Verdict::Duplicate
        );
        assert_eq!(
            r.message(cmd, b"pause", false, 10, t0 + SETTLE * 2),
            Verdict::Execute(OperatorAction::AutopilotOff)
        );
        let c = r.counters();
        assert_eq!((c.received, c.executed, c.duplicates), (5, 2, 3));
    }

    #[test]
    fn drive_needs_manual_mode_but_stop_does_not() {
        let (mut r, t0) = relay();
        let drive = "tankerino/m/drive";
        r.mission(status(true, MissionState::Running));
        assert!(matches!(
            r.message(drive, br#"{"command":"forward"}"#, false, 0, t0),
            Verdict::Refused(_)
        ));
        assert_eq!(
            r.message(drive, br#"{"command":"stop"}"#, false, 0, t0),
            Verdict::Execute(OperatorAction::Stop)
        );
        r.mission(status(false, MissionState::Idle));
        assert_eq!(
            r.message(drive, br#"{"command":"forward"}"#, false, 0, t0),
            Verdict::Execute(OperatorAction::Forward)
        );
    }

    #[test]
    fn bad_payloads_are_counted_and_change_nothing() {
        let (mut r, t0) = relay();
        r.mission(status(false, MissionState::Idle));
        let drive = "tankerino/m/drive";
        let cmd = "tankerino/m/command";
        let long = vec![b'a'; MAX_PAYLOAD + 1];
        let cases: [(&str, &[u8], Verdict); 7] = [
            (drive, b"forward", Verdict::Malformed),
            (drive, br#"{"command":"forward","x":1}"#, Verdict::Malformed),
            (drive, br#"{"command":"jump"}"#, Verdict::Unknown),
            (drive, &[0xff, 0xfe], Verdict::Malformed),
            (cmd, b"mow_faster", Verdict::Unknown),
            (cmd, &long, Verdict::Malformed),
            ("tankerino/other/command", b"start_mowing", Verdict::Unknown),
        ];
        for (topic, payload, want) in cases {
            assert_eq!(r.message(topic, payload, false, 0, t0), want, "{payload:?}");
        }
        let c = r.counters();
        assert_eq!((c.executed, c.malformed, c.unknown), (0, 4, 3));
        assert_eq!(r.pending, None);
    }

    #[test]
    fn a_flood_is_rate_limited() {
        let (mut r, t0) = relay();
        r.mission(status(false, MissionState::Idle));
        let stop = br#"{"command":"stop"}"#;
        let executed = (0..100)
            .filter(|_| {
                matches!(
                    r.message("tankerino/m/drive", stop, false, 0, t0),
                    Verdict::Execute(_)
                )
            })
            .count();
        assert_eq!(executed, COMMAND_BURST as usize);
        // A second later the bucket holds COMMAND_RATE more.
        let later = t0 + Duration::from_secs(1);
        let executed = (0..100)
            .filter(|_| {
                matches!(
                    r.message("tankerino/m/drive", stop, false, 0, later),
                    Verdict::Execute(_)
                )
            })
            .count();
        assert_eq!(executed, COMMAND_RATE as usize);
        assert_eq!(r.counters().rate_limited, 200 - 30);
    }

    #[test]
    fn the_first_pose_after_its_turn_goes_out_on_arrival() {
        let (mut r, t0) = relay();
        let pose = |seq| Pose {
            seq,
            ..Pose::default()
        };
        let is_pose = |out: &[Publication]| out.iter().any(|p| p.topic == "tankerino/m/pose");
        r.pose(pose(1), t0, 0);
        assert!(is_pose(&r.due(t0)), "the first goes out at once");
        // Too soon: held, and the timer waits past its turn for a newer one.
        let t1 = t0 + Duration::from_millis(150);
        r.pose(pose(2), t1, 0);
        assert!(!is_pose(&r.due(t1)));
        assert_eq!(
            r.next_deadline(t1),
            Some(POSE_EVERY + POSE_GRACE - Duration::from_millis(150))
        );
        // Its turn came: the next arrival goes out at once, the newest.
        let t2 = t0 + Duration::from_millis(210);
        assert!(!is_pose(&r.due(t2)));
        r.pose(pose(3), t2, 0);
        let out = r.due(t2);
        let p = out.iter().find(|p| p.topic == "tankerino/m/pose").unwrap();
        let v: serde_json::Value = serde_json::from_slice(&p.payload).unwrap();
        assert_eq!(v["seq"], 3);
        // A held pose with no newer one goes out after the grace.
        let t3 = t2 + Duration::from_millis(50);
        r.pose(pose(4), t3, 0);
        assert!(!is_pose(&r.due(t3)));
        assert!(is_pose(&r.due(t2 + POSE_EVERY + POSE_GRACE)));
    }

    #[test]
    fn the_pose_carries_its_arrival_time_and_sigma() {
        let (mut r, t0) = relay();
        let mut pose = Pose {
            x: 1.23456,
            y: -2.0,
            ..Pose::default()
        };
        pose.covariance[0] = 0.04;
        pose.covariance[4] = 0.01;
        assert!((position_sigma(&pose) - 0.2).abs() < 1e-12);
        r.pose(pose, t0, 1_700_000_000_123_456);
        let out = r.due(t0);
        let p = out.iter().find(|p| p.topic == "tankerino/m/pose").unwrap();
        let v: serde_json::Value = serde_json::from_slice(&p.payload).unwrap();
        assert_eq!(v["x"], 1.235);
        assert_eq!(v["t_us"], 1_700_000_000_123_456u64);
    }
}
