//! The host link wired to the real firmware device through an in-memory
//! line that can lose frames.

use super::*;
use tankerino_firmware::device::{Device, DeviceConfig};
use tankerino_firmware::link::{decode_frame, encode_frame, MAX_FRAME};
use tankerino_firmware::testing::IdealBoard;

struct Rig {
    host: HostLink,
    device: Device,
    wheels: IdealBoard,
    now: u64,
    drop_to_device: Vec<bool>,
    drop_to_host: Vec<bool>,
    events: Vec<HostEvent>,
    executed: Vec<u64>,
    /// The commands the host sent, with the time, in order.
    sent: Vec<(u64, HostFrame)>,
}

impl Rig {
    fn new() -> Self {
        Self {
            host: HostLink::new(HostConfig::default()),
            device: Device::new(DeviceConfig::new(11)),
            wheels: IdealBoard::default(),
            now: 0,
            drop_to_device: Vec::new(),
            drop_to_host: Vec::new(),
            events: Vec::new(),
            executed: Vec::new(),
            sent: Vec::new(),
        }
    }

    /// Runs `ms` milliseconds of both sides in 10 ms steps.
    fn run(&mut self, ms: u64) {
        let end = self.now + ms;
        while self.now < end {
            self.now += 10;
            self.host.poll(self.now);
            while let Some(f) = self.host.poll_transmit() {
                if matches!(f, HostFrame::Command { .. }) {
                    self.sent.push((self.now, f));
                }
                let drop = !self.drop_to_device.is_empty() && self.drop_to_device.remove(0);
                if drop {
                    continue;
                }
                let mut buf = [0u8; MAX_FRAME];
                let n = encode_frame(&f, &mut buf).unwrap();
                self.device
                    .handle_bytes(&buf[..n], self.now, &mut self.wheels);
            }
            self.device.tick(self.now, &mut self.wheels);
            self.wheels.advance(10);
            while let Some(id) = self.device.poll_executed() {
                self.executed.push(id);
            }
            let mut buf = [0u8; MAX_FRAME];
            while let Some(n) = self.device.poll_transmit(&mut buf) {
                let f: DeviceFrame = decode_frame(&mut buf[..n - 1]).unwrap();
                let is_report = matches!(f.msg, DeviceMsg::Report(_));
                let drop =
                    !is_report && !self.drop_to_host.is_empty() && self.drop_to_host.remove(0);
                if !drop {
                    self.host.handle_frame(f, self.now);
                }
            }
            while let Some(e) = self.host.poll_event() {
                self.events.push(e);
            }
        }
    }

    /// The commands sent so far, in order: (ID, the motion it follows).
    fn sent_commands(&self) -> Vec<(u64, u64)> {
        self.sent
            .iter()
            .filter_map(|(_, f)| match *f {
                HostFrame::Command { id, after, .. } => Some((id, after)),
                _ => None,
            })
            .collect()
    }

    fn finals(&self, id: u64) -> Vec<Resolution> {
        self.events
            .iter()
            .filter_map(|e| match e {
                HostEvent::Command { id: i, resolution } if *i == id && resolution.is_final() => {
                    Some(*resolution)
                }
                _ => None,
            })
            .collect()
    }
}

#[test]
fn command_is_acked_then_done() {
    let mut r = Rig::new();
    r.run(200);
    r.host.submit(1, Command::Forward { ticks: 5_000 }, r.now);
    r.run(3_000);
    assert_eq!(r.executed, [1]);
    assert!(matches!(
        r.finals(1)[..],
        [Resolution::Done {
            outcome: Outcome::Completed,
            ..
        }]
    ));
    assert_eq!(r.host.outstanding(), 0);
}

#[test]
fn lost_command_and_lost_answers_are_recovered_without_running_twice() {
    let mut r = Rig::new();
    r.run(200);
    // Lose the command once, then the ACK and the DONE on the way back.
    r.drop_to_device = vec![false; 0];
    r.host.submit(2, Command::Forward { ticks: 5_000 }, r.now);
    // The submit already queued the first send: drop it.
    let first = r.host.poll_transmit();
    assert!(matches!(first, Some(HostFrame::Command { id: 2, .. })));
    r.drop_to_host = vec![true, true];
    r.run(6_000);
    assert_eq!(r.executed, [2]);
    assert_eq!(r.finals(2).len(), 1);
    assert!(matches!(r.finals(2)[0], Resolution::Done { .. }));
    assert!(r.host.stats().retransmits >= 1);
}

#[test]
fn reset_makes_inflight_indeterminate_and_it_is_not_replayed() {
    let mut r = Rig::new();
    r.run(200);
    r.host
        .submit(3, Command::Forward { ticks: 1_000_000 }, r.now);
    // A blade command waits until no motion is in flight.
    r.host.submit(4, Command::Blade { on: true }, r.now);
    r.run(500);
    assert_eq!(r.executed, [3]);
    // The board resets: a new device with a new epoch.
    r.device = Device::new(DeviceConfig::new(12));
    r.wheels.duty = (0, 0);
    r.run(3_000);
    let f = r.finals(3);
    assert!(
        matches!(f[..], [Resolution::Indeterminate { ticks_left, ticks_right }] if ticks_left > 0 && ticks_right > 0),
        "{f:?}"
    );
    // Command 4 was never sent before the reset, so it runs on the new board.
    assert_eq!(r.executed, [3, 4]);
    assert!(matches!(r.finals(4)[..], [Resolution::Done { .. }]));
}

#[test]
fn a_stop_sent_again_after_a_reset_does_not_run_on_the_new_board() {
    let mut r = Rig::new();
    r.run(200);
    // The stop runs, and its ACK and DONE are lost.
    r.drop_to_host = vec![true, true];
    let sent_at = r.now;
    r.host.submit(8, Command::Stop, sent_at);
    r.run(10);
    assert_eq!(r.executed, [8]);
    // The board resets just before the retransmission is due, so the copy
    // goes out before the host hears the new board.
    let retransmit_at = sent_at + HostConfig::default().retransmit_ms;
    r.run(retransmit_at - 10 - r.now);
    r.device = Device::new(DeviceConfig::new(12));
    let retransmits = r.host.stats().retransmits;
    r.run(3_000);
    assert!(
        r.host.stats().retransmits > retransmits,
        "the stop was sent again"
    );
    assert_eq!(r.executed, [8], "the copy for the old board did not run");
    assert!(
        matches!(r.finals(8)[..], [Resolution::Indeterminate { .. }]),
        "{:?}",
        r.finals(8)
    );
}

#[test]
fn resubmitting_a_resolved_id_reports_again_without_sending() {
    let mut r = Rig::new();
    r.run(200);
    r.host.submit(5, Command::Scan, r.now);
    r.run(2_000);
    let sent = r.host.stats().sent;
    r.host.submit(5, Command::Scan, r.now);
    assert_eq!(r.host.stats().sent, sent);
    r.run(20);
    assert_eq!(r.finals(5).len(), 2);
    assert_eq!(r.executed, [5]);
}

#[test]
fn silent_board_gives_up_after_retries() {
    let mut r = Rig::new();
    r.run(200);
    r.drop_to_device = vec![true; 1000];
    r.host.submit(
        6,
        Command::Turn {
            left: true,
            mdeg: 90_000,
        },
        r.now,
    );
    r.run(60_000);
    assert_eq!(r.finals(6), [Resolution::Undelivered]);
    assert!(r.executed.is_empty());
}

#[test]
fn the_poll_timeout_names_the_next_heartbeat_and_the_next_retransmission() {
    let mut r = Rig::new();
    r.run(200);
    let beat_at = r.host.poll_timeout();
    assert!(beat_at > r.now && beat_at <= r.now + 100, "{beat_at}");
    // Nothing is due before it; at it, the heartbeat goes out.
    while r.host.poll_transmit().is_some() {}
    r.host.poll(beat_at - 1);
    assert_eq!(r.host.poll_transmit(), None);
    let alive = r.host.stats().keep_alives;
    assert!(alive > 0, "the first 200 ms had their keep-alives");
    r.host.poll(beat_at);
    assert!(matches!(
        r.host.poll_transmit(),
        Some(HostFrame::Heartbeat { .. } | HostFrame::Arm)
    ));
    assert_eq!(r.host.stats().keep_alives, alive + 1, "counted once");
    // A command sent and lost is due for its retransmission after the
    // first timeout, before the next heartbeat if that comes later.
    r.now = beat_at;
    r.host.submit(7, Command::Scan, r.now);
    assert!(matches!(
        r.host.poll_transmit(),
        Some(HostFrame::Command { id: 7, .. })
    ));
    let config = HostConfig::default();
    assert!(
        config.heartbeat_ms < config.retransmit_ms
            && config.retransmit_ms < 2 * config.heartbeat_ms
    );
    r.host.poll(r.now + config.heartbeat_ms);
    while r.host.poll_transmit().is_some() {}
    assert_eq!(r.host.poll_timeout(), r.now + config.retransmit_ms);
    r.host.poll(r.now + config.retransmit_ms);
    let resent = std::iter::from_fn(|| r.host.poll_transmit())
        .any(|f| matches!(f, HostFrame::Command { id: 7, .. }));
    assert!(resent, "retransmitted when the timeout said");
}

#[test]
fn ids_an_earlier_gateway_sent_go_only_to_the_same_board() {
    let forward = Command::Forward { ticks: 1_000 };
    let epoch = Device::new(DeviceConfig::new(11)).epoch();
    // The board that ran them reset since: none of them is sent again.
    let mut r = Rig::new();
    r.host.remember(SentRecord {
        epoch: epoch.wrapping_add(1),
        last_id: 10,
    });
    // Asked for before the board is heard: it waits to learn which board.
    r.host.submit(9, forward, r.now);
    assert!(
        !std::iter::from_fn(|| r.host.poll_transmit())
            .any(|f| matches!(f, HostFrame::Command { .. })),
        "no motion before the board is heard"
    );
    r.run(200);
    r.host.submit(10, forward, r.now);
    r.host.submit(11, forward, r.now);
    r.run(3_000);
    assert_eq!(r.executed, [11], "9 and 10 may have run on the old board");
    for id in [9, 10] {
        assert!(matches!(
            r.finals(id)[..],
            [Resolution::Indeterminate { .. }]
        ));
    }
    assert_eq!(
        r.host.sent_record(),
        Some(SentRecord { epoch, last_id: 11 })
    );
    // The same board: its cache answers a repeat, so it is sent.
    let mut same = Rig::new();
    same.host.remember(SentRecord { epoch, last_id: 10 });
    same.run(200);
    same.host.submit(10, forward, same.now);
    same.run(3_000);
    assert_eq!(
        same.executed,
        [10],
        "a board that never saw it runs it once"
    );
}

#[test]
fn the_first_timeout_follows_the_measured_round_trip_and_not_a_retransmission() {
    let config = HostConfig::default();
    let mut r = Rig::new();
    r.run(200);
    assert_eq!(
        r.host.rto_ms(),
        config.retransmit_ms,
        "nothing measured yet"
    );
    // In the rig an answer comes back within the step its command went out.
    for id in 1..=5 {
        r.host.submit(id, Command::Scan, r.now);
        r.run(2_000);
    }
    let srtt = r.host.srtt_ms().expect("the ACKs timed the round trip");
    assert!(srtt <= 10.0, "{srtt}");
    assert_eq!(r.host.rto_ms(), config.min_rto_ms, "the floor");
    // The first copy of a command is lost: its ACK answers the second
    // copy, which says nothing of the round trip (Karn's rule).
    let retransmits = r.host.stats().retransmits;
    r.drop_to_device = vec![true];
    r.host.submit(6, Command::Scan, r.now);
    r.run(2_000);
    assert!(matches!(r.finals(6)[..], [Resolution::Done { .. }]));
    assert_eq!(r.host.stats().retransmits, retransmits + 1);
    assert_eq!(
        r.host.srtt_ms(),
        Some(srtt),
        "no sample from the retransmission"
    );
    assert_eq!(r.executed, [1, 2, 3, 4, 5, 6]);
}

/// Reports at 20 Hz for `ms`, losing every `nth` (0: none); returns the
/// keep-alive frames the host sent in the last two seconds.
fn keep_alives_with_report_loss(config: HostConfig, nth: u32, ms: u64) -> u64 {
    let mut host = HostLink::new(config);
    let mut seq = 0;
    let mut counted_from = None;
    for now in (10..=ms).step_by(10) {
        if now % 50 == 0 {
            seq += 1;
            if nth == 0 || seq % nth != 0 {
                let report = Report {
                    seq,
                    time_ms: now,
                    flags: report_flags::ARMED,
                    ..Report::default()
                };
                host.handle_frame(
                    DeviceFrame {
                        epoch: 3,
                        msg: DeviceMsg::Report(report),
                    },
                    now,
                );
            }
        }
        if now + 2_000 == ms {
            counted_from = Some(host.stats().keep_alives);
        }
        host.poll(now);
        while host.poll_transmit().is_some() {}
    }
    host.stats().keep_alives - counted_from.unwrap_or(0)
}

#[test]
fn heartbeats_come_faster_when_the_boards_reports_go_missing() {
    let calm = keep_alives_with_report_loss(HostConfig::default(), 0, 60_000);
    assert!(
        (19..=21).contains(&calm),
        "every 100 ms on a clean line: {calm}"
    );
    let lossy = keep_alives_with_report_loss(HostConfig::default(), 4, 60_000);
    // A quarter lost: at least 10 keep-alives in the 350 ms window.
    assert!(lossy >= 50, "{lossy}");
    let fixed = HostConfig {
        measured: false,
        ..HostConfig::default()
    };
    let baseline = keep_alives_with_report_loss(fixed, 4, 60_000);
    assert!(
        (19..=21).contains(&baseline),
        "the fixed timing: {baseline}"
    );
}

/// The ACK of command `id` came by `now`.
fn acked_by(r: &Rig, id: u64) -> bool {
    r.events.iter().any(
        |e| matches!(e, HostEvent::Command { id: i, resolution: Resolution::Accepted } if *i == id),
    )
}

#[test]
fn motions_follow_each_other_on_the_board_each_sent_after_the_one_before_was_acked() {
    let mut r = Rig::new();
    r.run(200);
    for id in 1..=4 {
        r.host.submit(id, Command::Forward { ticks: 3_000 }, r.now);
    }
    r.run(10);
    // Only the first went out before its ACK: the board gets them in order.
    assert_eq!(r.sent_commands(), [(1, 0)]);
    assert!(acked_by(&r, 1));
    r.run(20);
    // The second followed the first, the third the second; the fourth
    // waited for room in the board's queue.
    let afters = r.sent_commands();
    assert_eq!(afters, [(1, 0), (2, 1), (3, 2)]);
    assert_eq!(MOTION_WINDOW, 3);
    r.run(3_000);
    assert_eq!(r.executed, [1, 2, 3, 4]);
    for id in 1..=4 {
        assert!(
            matches!(
                r.finals(id)[..],
                [Resolution::Done {
                    outcome: Outcome::Completed,
                    ..
                }]
            ),
            "{id}: {:?}",
            r.finals(id)
        );
    }
    let fourth = r.sent_commands().into_iter().find(|&(id, _)| id == 4);
    assert_eq!(fourth, Some((4, 3)), "it followed the third");
    assert_eq!(r.host.outstanding(), 0);
}

#[test]
fn a_blade_command_waits_until_no_motion_is_in_flight_and_keeps_its_place() {
    let mut r = Rig::new();
    r.run(200);
    r.host.submit(1, Command::Forward { ticks: 3_000 }, r.now);
    r.host.submit(2, Command::Blade { on: true }, r.now);
    r.host.submit(3, Command::Forward { ticks: 3_000 }, r.now);
    r.run(3_000);
    let order = r.sent_commands();
    assert_eq!(
        order,
        [(1, 0), (2, 0), (3, 0)],
        "none followed across the blade"
    );
    let done_1 = r
        .events
        .iter()
        .position(
            |e| matches!(e, HostEvent::Command { id: 1, resolution } if resolution.is_final()),
        )
        .unwrap();
    let accepted_2 = r
        .events
        .iter()
        .position(|e| matches!(e, HostEvent::Command { id: 2, .. }))
        .unwrap();
    assert!(
        done_1 < accepted_2,
        "the blade switched after the move ended"
    );
    assert_eq!(r.executed, [1, 2, 3]);
}

#[test]
fn a_stop_ends_the_running_motion_and_drops_the_ones_waiting() {
    let mut r = Rig::new();
    r.run(200);
    for id in 1..=3 {
        r.host.submit(id, Command::Forward { ticks: 50_000 }, r.now);
    }
    r.run(100);
    assert!(acked_by(&r, 3), "all three on the board");
    r.host.submit(10, Command::Stop, r.now);
    r.run(500);
    assert!(
        matches!(r.finals(1)[..], [Resolution::Done { outcome: Outcome::Stopped, ticks_left, .. }] if ticks_left > 0),
        "{:?}",
        r.finals(1)
    );
    for id in [2, 3] {
        assert_eq!(
            r.finals(id),
            [Resolution::Done {
                outcome: Outcome::Stopped,
                ticks_left: 0,
                ticks_right: 0
            }],
            "{id}"
        );
    }
    assert_eq!(r.wheels.duty, (0, 0));
    assert_eq!(r.host.outstanding(), 0);
}

#[test]
fn a_motion_whose_predecessor_was_stopped_before_it_came_is_refused() {
    let mut r = Rig::new();
    r.run(200);
    r.host.submit(1, Command::Forward { ticks: 50_000 }, r.now);
    r.host.submit(2, Command::Forward { ticks: 3_000 }, r.now);
    r.run(10);
    assert!(acked_by(&r, 1));
    // The second is on its way behind the first when a stop overtakes it.
    r.drop_to_device = vec![true];
    r.run(10);
    r.host.submit(10, Command::Stop, r.now);
    r.run(1_000);
    assert_eq!(r.finals(2), [Resolution::Refused(NakReason::Dropped)]);
    assert_eq!(r.executed, [1, 10]);
}
