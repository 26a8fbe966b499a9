//! The host side of the serial link protocol, sans-IO.
//!
//! Feed it command submissions ([`HostLink::submit`]), decoded device
//! frames ([`HostLink::handle_frame`]) and the passing of time
//! ([`HostLink::poll`]); take frames to send from
//! [`HostLink::poll_transmit`] and outcomes from [`HostLink::poll_event`].
//! Time is a value in milliseconds of the mission clock.
//!
//! Motions follow one another on the board without stopping: once the
//! motion sent last is ACKed, the next one goes out naming it (`after`),
//! and waits in the firmware's short queue ([`MOTION_WINDOW`] motions in
//! flight at most: the running one and those waiting behind it). Only one
//! command is unACKed at a time, so the board gets them in the order of
//! their IDs and its stale rule holds. A blade command waits until no
//! motion is in flight, so it keeps its place between the moves; a stop
//! is sent at once. An unanswered command is sent again with
//! the same ID after a timeout that doubles up to a cap, a bounded number
//! of times. The first timeout comes from the round trips measured
//! ([`pace`]: RFC 6298's smoothed round trip and its variation, no sample
//! from a retransmitted command), and the heartbeats come faster when the
//! board's reports show a lossy line, so that the dead-man switch does not
//! trip while the line still carries frames. After the ACK the gateway waits for DONE; when a report shows
//! the firmware idle with no DONE seen, or after a long timeout, it asks
//! again with the same ID and the firmware answers from its cache. When the
//! boot epoch changes, every command that was sent becomes indeterminate:
//! it is reported, never replayed blindly.
//!
//! The same holds across a restart of the gateway itself: before a command
//! goes out, [`HostLink::sent_record`] names the board and the highest ID
//! sent to it, for the shell to persist. A gateway started again is told it
//! ([`HostLink::remember`]); an ID up to that one, asked for again (the
//! planner's re-ask, the supervisor's replay), is sent only to the same
//! board, whose cache answers it; a board that has reset since gets none
//! of them: they are indeterminate. So motions wait until the board has
//! been heard and its epoch is known.

pub mod pace;

use std::collections::VecDeque;

use tankerino_firmware::link::{
    report_flags, Command, DeviceFrame, DeviceMsg, HostFrame, NakReason, Outcome, Report,
};
use tankerino_model::link::LinkCounters;

/// Timing and retry settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HostConfig {
    /// First retransmission timeout, ms: before any round trip was
    /// measured, or always when `measured` is off.
    pub retransmit_ms: u64,
    /// The smallest first retransmission timeout from measured round trips, ms.
    pub min_rto_ms: u64,
    /// Whether the timeout and the heartbeat period follow what the link
    /// measures ([`pace`]); off, they are the fixed `retransmit_ms` and
    /// `heartbeat_ms` (the baseline the throughput benchmark compares with).
    pub measured: bool,
    /// Largest retransmission timeout, ms.
    pub max_backoff_ms: u64,
    /// Sends of one command before it is given up.
    pub max_tries: u32,
    /// Heartbeat period on a clean line (the longest), ms.
    pub heartbeat_ms: u64,
    /// Heartbeat period on the lossiest line (the shortest), ms.
    pub min_heartbeat_ms: u64,
    /// The window within which the heartbeats keep the dead-man switch
    /// armed on a lossy line: its 500 ms less a margin for the scheduling
    /// of both sides, ms.
    pub deadman_window_ms: u64,
    /// After an ACK, ask again when no DONE came for this long, ms.
    pub done_timeout_ms: u64,
    /// The link counts as disconnected after this long without a frame, ms.
    pub silence_ms: u64,
}

impl Default for HostConfig {
    fn default() -> Self {
        Self {
            retransmit_ms: 150,
            min_rto_ms: 20,
            measured: true,
            max_backoff_ms: 1_000,
            max_tries: 20,
            heartbeat_ms: 100,
            min_heartbeat_ms: 25,
            deadman_window_ms: 350,
            done_timeout_ms: 15_000,
            silence_ms: 1_000,
        }
    }
}

/// What became of a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    /// The firmware accepted it.
    Accepted,
    /// It finished.
    Done {
        /// How.
        outcome: Outcome,
        /// Left ticks travelled.
        ticks_left: i32,
        /// Right ticks travelled.
        ticks_right: i32,
    },
    /// The firmware refused it; it did not run.
    Refused(NakReason),
    /// The board reset while it was sent or running: it may have run in
    /// part. The ticks are what the reports showed of it before the reset
    /// (0 when it was not seen running).
    Indeterminate {
        /// Left ticks seen travelled.
        ticks_left: i32,
        /// Right ticks seen travelled.
        ticks_right: i32,
    },
    /// No answer after every retry.
    Undelivered,
}

impl Resolution {
    /// Whether nothing more follows.
    pub fn is_final(&self) -> bool {
        !matches!(self, Resolution::Accepted)
    }
}

/// An output of the link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HostEvent {
    /// A command's state changed.
    Command {
        /// The command's ID.
        id: u64,
        /// Its new state.
        resolution: Resolution,
    },
    /// A sensor report arrived.
    Report {
        /// The firmware's epoch.
        epoch: u32,
        /// The report.
        report: Report,
    },
    /// The board's epoch changed (it reset), or was first seen.
    Epoch {
        /// The previous epoch, if one was known.
        old: Option<u32>,
        /// The new one.
        new: u32,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Queued,
    Sent { at: u64, tries: u32, timeout: u64 },
    Acked { at: u64, asked: u64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Pending {
    id: u64,
    command: Command,
    /// The motion it follows on the board (`HostFrame::Command::after`),
    /// chosen when it is first sent.
    after: u64,
    phase: Phase,
    /// Cumulative ticks of the last report before the ACK.
    ticks_at_ack: Option<(i64, i64)>,
}

/// Final outcomes kept to answer a repeated submission.
const RECENT: usize = 64;

/// Motions in flight at most: the one the board runs and those waiting
/// in its queue behind it.
pub const MOTION_WINDOW: usize = 1 + tankerino_firmware::control::MOTION_QUEUE;

/// The board a gateway sent commands to, and the highest ID it sent there:
/// what a gateway started again must know, so that it never sends an ID
/// that may have run to a board that has lost its memory since.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SentRecord {
    /// The board's epoch.
    pub epoch: u32,
    /// The highest command ID sent to it.
    pub last_id: u64,
}

/// The host side of the link.
pub struct HostLink {
    config: HostConfig,
    queue: VecDeque<Pending>,
    /// Sent and not yet final, oldest first: the board runs the first.
    inflight: VecDeque<Pending>,
    stops: Vec<Pending>,
    recent: VecDeque<(u64, Resolution)>,
    epoch: Option<u32>,
    last_ticks: Option<(i64, i64)>,
    armed: bool,
    arm_sent_at: Option<u64>,
    last_rx: Option<u64>,
    next_heartbeat: u64,
    heartbeat_seq: u32,
    out: VecDeque<HostFrame>,
    events: VecDeque<HostEvent>,
    stats: LinkCounters,
    /// What an earlier gateway sent, if it said.
    before: Option<SentRecord>,
    /// What this one has sent.
    sent: Option<SentRecord>,
    /// The measured round trip and timeout.
    rtt: pace::RttEstimator,
    /// The measured loss of the board's reports.
    loss: pace::LossEstimator,
}

impl HostLink {
    /// A link that has heard nothing yet.
    pub fn new(config: HostConfig) -> Self {
        Self {
            config,
            queue: VecDeque::new(),
            inflight: VecDeque::new(),
            stops: Vec::new(),
            recent: VecDeque::new(),
            epoch: None,
            last_ticks: None,
            armed: false,
            arm_sent_at: None,
            last_rx: None,
            next_heartbeat: 0,
            heartbeat_seq: 0,
            out: VecDeque::new(),
            events: VecDeque::new(),
            stats: LinkCounters::default(),
            before: None,
            sent: None,
            rtt: pace::RttEstimator::new(
                config.retransmit_ms,
                config.min_rto_ms,
                config.max_backoff_ms,
            ),
            loss: pace::LossEstimator::default(),
        }
    }

    /// The first retransmission timeout now, ms.
    pub fn rto_ms(&self) -> u64 {
        if self.config.measured {
            self.rtt.rto_ms()
        } else {
            self.config.retransmit_ms
        }
    }

    /// The heartbeat period now, ms.
    pub fn heartbeat_ms(&self) -> u64 {
        if self.config.measured {
            pace::heartbeat_period_ms(
                self.loss.loss(),
                self.config.deadman_window_ms,
                self.config.min_heartbeat_ms,
                self.config.heartbeat_ms,
            )
        } else {
            self.config.heartbeat_ms
        }
    }

    /// The smoothed round trip of ACKed commands, ms, once measured.
    pub fn srtt_ms(&self) -> Option<f64> {
        self.rtt.srtt_ms()
    }

    /// The estimated share of the board's frames lost on the way.
    pub fn loss(&self) -> f64 {
        self.loss.loss()
    }

    /// Tells the link what an earlier gateway sent (its persisted
    /// [`HostLink::sent_record`]). Call it before submitting anything.
    pub fn remember(&mut self, before: SentRecord) {
        self.before = Some(before);
        self.sent = Some(before);
    }

    /// The board commands were sent to and the highest ID sent to it, as
    /// soon as a command is queued for sending: persist it before writing
    /// the frames of [`HostLink::poll_transmit`] to the line.
    pub fn sent_record(&self) -> Option<SentRecord> {
        self.sent
    }

    /// Whether an earlier gateway may have sent `id` to a board other than
    /// the one connected now (which has then never seen it).
    fn sent_to_another_board(&self, id: u64) -> bool {
        self.before
            .is_some_and(|b| id <= b.last_id && self.epoch.is_some_and(|e| e != b.epoch))
    }

    /// The link's counters since this link started.
    pub fn stats(&self) -> LinkCounters {
        self.stats
    }

    /// The board's current epoch, once heard.
    pub fn epoch(&self) -> Option<u32> {
        self.epoch
    }

    /// Whether a frame came from the board within the silence timeout.
    pub fn is_connected(&self, now: u64) -> bool {
        self.last_rx
            .is_some_and(|t| now.saturating_sub(t) <= self.config.silence_ms)
    }

    /// Commands not yet resolved.
    pub fn outstanding(&self) -> usize {
        self.queue.len() + self.inflight.len() + self.stops.len()
    }

    /// Submits a command. A repeated ID is not sent twice: a pending one is
    /// left as it is, a resolved one has its outcome reported again.
    pub fn submit(&mut self, id: u64, command: Command, now: u64) {
        let known = self
            .inflight
            .iter()
            .chain(self.queue.iter())
            .chain(self.stops.iter())
            .any(|p| p.id == id);
        if known {
            return;
        }
        if let Some(&(_, resolution)) = self.recent.iter().find(|(i, _)| *i == id) {
            self.events.push_back(HostEvent::Command { id, resolution });
            return;
        }
        self.stats.commands += 1;
        let mut p = Pending {
            id,
            command,
            after: 0,
            phase: Phase::Queued,
            ticks_at_ack: None,
        };
        if command != Command::Stop && self.sent_to_another_board(id) {
            self.stats.indeterminate += 1;
            self.resolve(
                id,
                Resolution::Indeterminate {
                    ticks_left: 0,
                    ticks_right: 0,
                },
            );
            return;
        }
        if command == Command::Stop {
            self.transmit_command(&mut p, now, 1);
            self.stops.push(p);
        } else {
            self.queue.push_back(p);
            self.advance(now);
        }
    }

    fn transmit_command(&mut self, p: &mut Pending, now: u64, tries: u32) {
        if let (Some(epoch), true) = (self.epoch, p.command != Command::Stop) {
            let last_id = self
                .sent
                .filter(|s| s.epoch == epoch)
                .map_or(0, |s| s.last_id);
            self.sent = Some(SentRecord {
                epoch,
                last_id: last_id.max(p.id),
            });
        }
        let timeout = (self.rto_ms() << (tries - 1).min(10)).min(self.config.max_backoff_ms);
        p.phase = Phase::Sent {
            at: now,
            tries,
            timeout,
        };
        self.send(self.command_frame(p));
    }

    /// The frame that sends `p` to the board heard last.
    fn command_frame(&self, p: &Pending) -> HostFrame {
        HostFrame::Command {
            id: p.id,
            board: self.epoch.unwrap_or(0),
            after: p.after,
            command: p.command,
        }
    }

    fn send(&mut self, f: HostFrame) {
        self.stats.sent += 1;
        self.out.push_back(f);
    }

    fn advance(&mut self, now: u64) {
        // Motions go only to a board that has been heard: the record of
        // what was sent names its epoch.
        if self.epoch.is_none() {
            return;
        }
        while let Some(&next) = self.queue.front() {
            let Some(after) = self.may_send(&next) else {
                break;
            };
            let Some(mut p) = self.queue.pop_front() else {
                break;
            };
            if self.sent_to_another_board(p.id) {
                self.stats.indeterminate += 1;
                self.resolve(
                    p.id,
                    Resolution::Indeterminate {
                        ticks_left: 0,
                        ticks_right: 0,
                    },
                );
                continue;
            }
            p.after = after;
            self.transmit_command(&mut p, now, 1);
            self.inflight.push_back(p);
        }
    }

    /// Whether `next` may go out now, and then the motion it follows on
    /// the board (0 for none): anything when nothing is in flight; a
    /// motion behind motions that were all ACKed, while the board's queue
    /// has room.
    fn may_send(&self, next: &Pending) -> Option<u64> {
        let Some(last) = self.inflight.back() else {
            return Some(0);
        };
        let queueable = |c: &Command| c.is_motion() || *c == Command::Scan;
        let all_acked = self
            .inflight
            .iter()
            .all(|p| matches!(p.phase, Phase::Acked { .. }));
        (queueable(&next.command)
            && queueable(&last.command)
            && all_acked
            && self.inflight.len() < MOTION_WINDOW)
            .then_some(last.id)
    }

    /// The in-flight command `id`, if it is one.
    fn inflight_mut(&mut self, id: u64) -> Option<&mut Pending> {
        self.inflight.iter_mut().find(|p| p.id == id)
    }

    /// Takes the in-flight command `id` out, if it is one.
    fn take_inflight(&mut self, id: u64) -> Option<Pending> {
        let i = self.inflight.iter().position(|p| p.id == id)?;
        self.inflight.remove(i)
    }

    fn resolve(&mut self, id: u64, resolution: Resolution) {
        self.events.push_back(HostEvent::Command { id, resolution });
        if resolution.is_final() {
            self.recent.push_back((id, resolution));
            if self.recent.len() > RECENT {
                self.recent.pop_front();
            }
        }
    }

    /// Records that bytes failed to form a frame.
    pub fn handle_garbled(&mut self) {
        self.stats.bad_frames += 1;
    }

    /// Handles a decoded frame from the board.
    pub fn handle_frame(&mut self, frame: DeviceFrame, now: u64) {
        self.stats.received += 1;
        self.last_rx = Some(now);
        if self.epoch != Some(frame.epoch) {
            self.new_epoch(frame.epoch, now);
        }
        match frame.msg {
            DeviceMsg::Report(report) => {
                self.stats.reports += 1;
                self.loss.report(report.seq);
                self.last_ticks = Some((report.ticks_left, report.ticks_right));
                self.armed = report.flags & report_flags::ARMED != 0;
                if !self.armed
                    && self
                        .arm_sent_at
                        .is_none_or(|t| now.saturating_sub(t) >= self.rto_ms())
                {
                    self.arm_sent_at = Some(now);
                    self.send(HostFrame::Arm);
                }
                self.events.push_back(HostEvent::Report {
                    epoch: frame.epoch,
                    report,
                });
                // The oldest ACKed motion, which the board no longer runs,
                // with no DONE seen: its DONE was lost; ask again, the
                // cache answers. (Those behind it wait in the board's
                // queue, not running yet.)
                if let Some(&p) = self.inflight.front() {
                    if let Phase::Acked { at, asked } = p.phase {
                        if report.active_id != p.id
                            && report.time_ms > 0
                            && now > at
                            && now.saturating_sub(asked) >= self.rto_ms()
                        {
                            self.reask(p.id, now);
                        }
                    }
                }
            }
            DeviceMsg::Ack { id } => {
                self.stats.acks += 1;
                let ticks = self.last_ticks;
                let mut sample = None;
                let mut accepted = false;
                if let Some(p) = self.inflight_mut(id) {
                    if let Phase::Sent { at, tries, .. } = p.phase {
                        // Karn's rule: only a command sent once times the trip.
                        if tries == 1 {
                            sample = Some(now.saturating_sub(at));
                        }
                        p.phase = Phase::Acked {
                            at: now,
                            asked: now,
                        };
                        p.ticks_at_ack = ticks;
                        accepted = true;
                    }
                }
                if let Some(rtt) = sample {
                    self.rtt.sample(rtt);
                }
                if accepted {
                    self.resolve(id, Resolution::Accepted);
                    // The next motion may follow it on the board now.
                    self.advance(now);
                }
            }
            DeviceMsg::Nak { id: 0, .. } => {
                self.stats.naks += 1;
                self.stats.bad_frames += 1;
                // The board saw a garbled frame: resend what it may have been.
                // Only the one sent last can be unACKed.
                if let Some(mut p) = self
                    .inflight
                    .back()
                    .copied()
                    .filter(|p| matches!(p.phase, Phase::Sent { .. }))
                {
                    if let Phase::Sent { tries, .. } = p.phase {
                        self.stats.retransmits += 1;
                        self.transmit_command(&mut p, now, tries + 1);
                        if let Some(last) = self.inflight.back_mut() {
                            *last = p;
                        }
                    }
                }
            }
            DeviceMsg::Nak { id, reason } => {
                self.stats.naks += 1;
                self.handle_nak(id, reason, now);
            }
            DeviceMsg::Done {
                id,
                outcome,
                ticks_left,
                ticks_right,
            } => {
                self.stats.done += 1;
                let done = Resolution::Done {
                    outcome,
                    ticks_left,
                    ticks_right,
                };
                if self.take_inflight(id).is_some() {
                    self.resolve(id, done);
                    self.advance(now);
                } else if let Some(i) = self.stops.iter().position(|p| p.id == id) {
                    self.stops.remove(i);
                    self.resolve(id, done);
                }
            }
        }
    }

    fn handle_nak(&mut self, id: u64, reason: NakReason, now: u64) {
        // OtherBoard answers a copy sent before the host heard the board's
        // new epoch; the retransmission names the board it knows now.
        let retry_later = matches!(
            reason,
            NakReason::NotArmed | NakReason::Busy | NakReason::OtherBoard
        );
        if self.inflight.iter().any(|p| p.id == id) {
            if retry_later {
                if reason == NakReason::NotArmed {
                    self.arm_sent_at = Some(now);
                    self.send(HostFrame::Arm);
                }
                // Leave it in flight; the retransmission timer sends it again.
                return;
            }
            self.take_inflight(id);
            self.resolve(id, Resolution::Refused(reason));
            self.advance(now);
        } else if let Some(i) = self.stops.iter().position(|p| p.id == id) {
            self.stops.remove(i);
            self.resolve(id, Resolution::Refused(reason));
        }
    }

    fn reask(&mut self, id: u64, now: u64) {
        let Some(p) = self.inflight_mut(id) else {
            return;
        };
        if let Phase::Acked { at, .. } = p.phase {
            p.phase = Phase::Acked { at, asked: now };
        }
        let p = *p;
        let frame = self.command_frame(&p);
        self.stats.retransmits += 1;
        self.send(frame);
    }

    fn new_epoch(&mut self, new: u32, now: u64) {
        let old = self.epoch.replace(new);
        self.events.push_back(HostEvent::Epoch { old, new });
        self.loss.new_board();
        self.armed = false;
        if old.is_none() {
            // The first board heard: what waited for it goes out now.
            self.advance(now);
            return;
        }
        // The board lost its memory: whatever was sent may have run in part.
        let seen = |p: &Pending, last: Option<(i64, i64)>| match (p.ticks_at_ack, last) {
            (Some(a), Some(b)) => Resolution::Indeterminate {
                ticks_left: (b.0 - a.0) as i32,
                ticks_right: (b.1 - a.1) as i32,
            },
            _ => Resolution::Indeterminate {
                ticks_left: 0,
                ticks_right: 0,
            },
        };
        let last = self.last_ticks.take();
        // The board ran the first of them; the ones waiting behind it had
        // not started as far as the reports showed.
        for (i, p) in std::mem::take(&mut self.inflight).into_iter().enumerate() {
            self.stats.indeterminate += 1;
            let resolution = if i == 0 {
                seen(&p, last)
            } else {
                seen(&p, None)
            };
            self.resolve(p.id, resolution);
        }
        for p in std::mem::take(&mut self.stops) {
            self.stats.indeterminate += 1;
            self.resolve(p.id, seen(&p, last));
        }
        self.advance(now);
    }

    /// Lets time pass: retransmissions, give-ups, heartbeats.
    pub fn poll(&mut self, now: u64) {
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + self.heartbeat_ms();
            self.heartbeat_seq = self.heartbeat_seq.wrapping_add(1);
            if self.epoch.is_some()
                && !self.armed
                && self
                    .arm_sent_at
                    .is_none_or(|t| now.saturating_sub(t) >= self.rto_ms())
            {
                self.arm_sent_at = Some(now);
                self.send(HostFrame::Arm);
            } else {
                self.send(HostFrame::Heartbeat {
                    seq: self.heartbeat_seq,
                });
            }
            self.stats.keep_alives += 1;
        }
        let mut i = 0;
        while i < self.inflight.len() {
            let mut p = self.inflight[i];
            match p.phase {
                Phase::Sent { at, tries, timeout } if now.saturating_sub(at) >= timeout => {
                    if tries >= self.config.max_tries {
                        self.inflight.remove(i);
                        self.stats.undelivered += 1;
                        self.resolve(p.id, Resolution::Undelivered);
                        self.advance(now);
                        continue;
                    }
                    self.stats.retransmits += 1;
                    self.transmit_command(&mut p, now, tries + 1);
                    self.inflight[i] = p;
                }
                Phase::Acked { asked, .. }
                    if now.saturating_sub(asked) >= self.config.done_timeout_ms =>
                {
                    self.reask(p.id, now);
                }
                _ => {}
            }
            i += 1;
        }
        let mut i = 0;
        while i < self.stops.len() {
            let mut p = self.stops[i];
            if let Phase::Sent { at, tries, timeout } = p.phase {
                if now.saturating_sub(at) >= timeout {
                    if tries >= self.config.max_tries {
                        self.stops.remove(i);
                        self.stats.undelivered += 1;
                        self.resolve(p.id, Resolution::Undelivered);
                        continue;
                    }
                    self.stats.retransmits += 1;
                    self.transmit_command(&mut p, now, tries + 1);
                    self.stops[i] = p;
                }
            }
            i += 1;
        }
    }

    /// The next time [`HostLink::poll`] has something to do: the next
    /// heartbeat, retransmission or request for a lost DONE. The shell
    /// sleeps until then unless a frame or a request comes first.
    pub fn poll_timeout(&self) -> u64 {
        let mut next = self.next_heartbeat;
        let mut due = |p: &Pending| match p.phase {
            Phase::Sent { at, timeout, .. } => next = next.min(at + timeout),
            Phase::Acked { asked, .. } => next = next.min(asked + self.config.done_timeout_ms),
            Phase::Queued => {}
        };
        for p in &self.inflight {
            due(p);
        }
        for p in &self.stops {
            if let Phase::Sent { .. } = p.phase {
                due(p);
            }
        }
        next
    }

    /// The next frame to send.
    pub fn poll_transmit(&mut self) -> Option<HostFrame> {
        self.out.pop_front()
    }

    /// The next event.
    pub fn poll_event(&mut self) -> Option<HostEvent> {
        self.events.pop_front()
    }
}

#[cfg(test)]
mod tests;
