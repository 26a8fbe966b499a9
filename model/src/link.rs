//! The serial link's counters: one definition for the gateway's link core,
//! which counts them, for the [`LinkStats`] payload it publishes, and for
//! the services that show or keep them. A new counter is a field here and
//! in [`LinkStats`]; the two conversions below name every field, so the
//! compiler points at both.

use serde::{Deserialize, Serialize};
use tankerino_ipc_types::LinkStats;

/// Counters of the serial link since the gateway started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct LinkCounters {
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
    /// Frames dropped for a bad CRC or framing (here or reported by the
    /// firmware).
    pub bad_frames: u64,
    /// Commands given up after their retries.
    pub undelivered: u64,
    /// Commands made indeterminate by a robot reset.
    pub indeterminate: u64,
    /// Keep-alive frames sent (heartbeats and re-arms), within `sent`.
    pub keep_alives: u64,
}

impl LinkCounters {
    /// The payload the serial gateway publishes: these counters, whether
    /// frames arrive from the robot, and its boot epoch (0 before one was
    /// heard).
    pub fn to_stats(&self, connected: bool, epoch: u32) -> LinkStats {
        LinkStats {
            connected,
            epoch,
            commands: self.commands,
            sent: self.sent,
            received: self.received,
            reports: self.reports,
            acks: self.acks,
            naks: self.naks,
            done: self.done,
            retransmits: self.retransmits,
            bad_frames: self.bad_frames,
            undelivered: self.undelivered,
            indeterminate: self.indeterminate,
            keep_alives: self.keep_alives,
        }
    }
}

impl core::ops::Add for LinkCounters {
    type Output = Self;

    /// The counters of two runs of the link together (a gateway that was
    /// restarted counts from zero again).
    fn add(self, o: Self) -> Self {
        Self {
            commands: self.commands + o.commands,
            sent: self.sent + o.sent,
            received: self.received + o.received,
            reports: self.reports + o.reports,
            acks: self.acks + o.acks,
            naks: self.naks + o.naks,
            done: self.done + o.done,
            retransmits: self.retransmits + o.retransmits,
            bad_frames: self.bad_frames + o.bad_frames,
            undelivered: self.undelivered + o.undelivered,
            indeterminate: self.indeterminate + o.indeterminate,
            keep_alives: self.keep_alives + o.keep_alives,
        }
    }
}

impl From<&LinkStats> for LinkCounters {
    /// The counters of a published [`LinkStats`], without the link's state.
    fn from(s: &LinkStats) -> Self {
        Self {
            commands: s.commands,
            sent: s.sent,
            received: s.received,
            reports: s.reports,
            acks: s.acks,
            naks: s.naks,
            done: s.done,
            retransmits: s.retransmits,
            bad_frames: s.bad_frames,
            undelivered: s.undelivered,
            indeterminate: s.indeterminate,
            keep_alives: s.keep_alives,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distinct() -> LinkCounters {
        LinkCounters {
            commands: 1,
            sent: 2,
            received: 3,
            reports: 4,
            acks: 5,
            naks: 6,
            done: 7,
            retransmits: 8,
            bad_frames: 9,
            undelivered: 10,
            indeterminate: 11,
            keep_alives: 12,
        }
    }

    #[test]
    fn every_counter_survives_the_payload() {
        let c = distinct();
        let s = c.to_stats(true, 42);
        assert!(s.connected);
        assert_eq!(s.epoch, 42);
        assert_eq!(
            (s.commands, s.sent, s.received, s.reports, s.acks, s.naks),
            (1, 2, 3, 4, 5, 6)
        );
        assert_eq!(
            (
                s.done,
                s.retransmits,
                s.bad_frames,
                s.undelivered,
                s.indeterminate,
                s.keep_alives
            ),
            (7, 8, 9, 10, 11, 12)
        );
        assert_eq!(LinkCounters::from(&s), c);
    }

    #[test]
    fn json_names_every_counter_and_reads_what_it_lacks_as_zero() {
        let v = serde_json::to_value(distinct()).unwrap();
        let names: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        for name in [
            "commands",
            "sent",
            "received",
            "reports",
            "acks",
            "naks",
            "done",
            "retransmits",
            "bad_frames",
            "undelivered",
            "indeterminate",
            "keep_alives",
        ] {
            assert!(names.contains(&name), "{name} missing from {names:?}");
        }
        assert_eq!(names.len(), 12);
        let old: LinkCounters = serde_json::from_str(r#"{"sent": 5, "acks": 2}"#).unwrap();
        assert_eq!(
            old,
            LinkCounters {
                sent: 5,
                acks: 2,
                ..LinkCounters::default()
            }
        );
    }
}
