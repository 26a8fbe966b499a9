//! State-machine property test of the link: the gateway's host core and
//! the firmware's device core wired together through a faulty line that
//! drops, duplicates, reorders and corrupts frames in both directions, with
//! board resets. Over many generated cases it checks the link's
//! invariants:
//!
//! - every command is executed at most once;
//! - every command reported DONE was executed exactly once;
//! - no command is lost: each gets exactly one final outcome;
//! - a command is indeterminate only when the board reset;
//! - the planner keeps up to three motions in flight (the board's queue):
//!   the motions run in the order they were submitted, and one is refused
//!   as `Dropped` (the motion before it did not reach its target) only
//!   when a stop, a reset or the dead-man switch ended the one before.

use std::collections::HashMap;

use proptest::prelude::*;
use tankerino_firmware::device::{Device, DeviceConfig};
use tankerino_firmware::link::{
    encode_frame, Command, DeviceFrame, FrameDecoder, NakReason, MAX_FRAME,
};
use tankerino_firmware::testing::IdealBoard;
use tankerino_model::line_faults::{FaultyLine, LineFaults};
use tankerino_serial_gateway::host::{HostConfig, HostEvent, HostLink, Resolution};

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        (100u32..3000).prop_map(|ticks| Command::Forward { ticks }),
        (100u32..3000).prop_map(|ticks| Command::Backward { ticks }),
        (any::<bool>(), 1_000u32..90_000).prop_map(|(left, mdeg)| Command::Turn { left, mdeg }),
        Just(Command::Scan),
        Just(Command::Stop),
        any::<bool>().prop_map(|on| Command::Blade { on }),
    ]
}

fn faults() -> impl Strategy<Value = LineFaults> {
    (
        0.0..0.3f64,
        0.0..0.2f64,
        0.0..0.2f64,
        0.0..0.05f64,
        0.0..0.2f64,
        0u64..40,
    )
        .prop_map(|(drop, dup, reorder, corrupt, split, delay)| LineFaults {
            drop,
            dup,
            reorder,
            corrupt,
            split,
            delay_ms: (0, delay),
            stray: 0.01,
        })
}

#[derive(Debug, Clone)]
struct Case {
    commands: Vec<Command>,
    to_robot: LineFaults,
    to_host: LineFaults,
    reset_at: Option<u64>,
    seed: u64,
    /// Commands the planner keeps in flight at most (1: one at a time).
    window: usize,
}

fn case() -> impl Strategy<Value = Case> {
    (
        proptest::collection::vec(command(), 1..12),
        faults(),
        faults(),
        proptest::option::of(0u64..5_000),
        any::<u64>(),
        1usize..=3,
    )
        .prop_map(
            |(commands, to_robot, to_host, reset_at, seed, window)| Case {
                commands,
                to_robot,
                to_host,
                reset_at,
                seed,
                window,
            },
        )
}

struct Outcome {
    finals: HashMap<u64, Vec<Resolution>>,
    executions: HashMap<u64, u32>,
    submitted: Vec<u64>,
    resets: u32,
    /// IDs in the order the board ran them.
    order: Vec<u64>,
    deadman_trips: u32,
}

fn run(case: &Case) -> Outcome {
    let mut host = HostLink::new(HostConfig::default());
    let mut epoch = 100u32;
    let mut device = Device::new(DeviceConfig::new(epoch));
    let mut board = IdealBoard::default();
    let mut to_robot = FaultyLine::new(case.to_robot, case.seed);
    let mut to_host = FaultyLine::new(case.to_host, case.seed.wrapping_add(1));
    let mut decoder = FrameDecoder::new();
    let mut finals: HashMap<u64, Vec<Resolution>> = HashMap::new();
    let mut executions: HashMap<u64, u32> = HashMap::new();
    let mut submitted = Vec::new();
    let mut next = 0usize;
    let mut waiting: Vec<u64> = Vec::new();
    let mut order = Vec::new();
    let mut deadman_trips = 0;
    let mut resets = 0;
    let mut boot = 0u64;
    let mut now = 0u64;
    let mut buf = [0u8; MAX_FRAME];
    while now < 600_000 {
        now += 10;
        if case.reset_at.is_some_and(|t| t + 200 == now) {
            deadman_trips += device.stats().deadman_trips;
            epoch += 1;
            device = Device::new(DeviceConfig::new(epoch));
            board = IdealBoard::default();
            boot = now;
            resets += 1;
        }
        // The planner: up to `window` commands in flight, the next when
        // one ended.
        while waiting.len() < case.window && next < case.commands.len() && now >= 200 {
            let id = 1_000 + next as u64;
            host.submit(id, case.commands[next], now);
            submitted.push(id);
            waiting.push(id);
            next += 1;
        }
        host.poll(now);
        while let Some(f) = host.poll_transmit() {
            let n = encode_frame(&f, &mut buf).expect("frame fits");
            to_robot.push(&buf[..n], now);
        }
        let bytes = to_robot.pull(now);
        device.handle_bytes(&bytes, now - boot, &mut board);
        device.tick(now - boot, &mut board);
        board.advance(10);
        while let Some(id) = device.poll_executed() {
            *executions.entry(id).or_insert(0) += 1;
            order.push(id);
        }
        while let Some(n) = device.poll_transmit(&mut buf) {
            to_host.push(&buf[..n], now);
        }
        for b in to_host.pull(now) {
            match decoder.push::<DeviceFrame>(b) {
                Some(Ok(f)) => host.handle_frame(f, now),
                Some(Err(_)) => host.handle_garbled(),
                None => {}
            }
        }
        while let Some(ev) = host.poll_event() {
            if let HostEvent::Command { id, resolution } = ev {
                if resolution.is_final() {
                    finals.entry(id).or_default().push(resolution);
                    waiting.retain(|&w| w != id);
                }
            }
        }
        if next == case.commands.len() && waiting.is_empty() && host.outstanding() == 0 {
            break;
        }
    }
    deadman_trips += device.stats().deadman_trips;
    Outcome {
        finals,
        executions,
        submitted,
        resets,
        order,
        deadman_trips,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn nothing_lost_nothing_done_twice(case in case()) {
        let o = run(&case);
        for id in &o.submitted {
            let finals = o.finals.get(id).cloned().unwrap_or_default();
            prop_assert_eq!(finals.len(), 1, "command {} ended {:?}", id, finals);
            let executed = o.executions.get(id).copied().unwrap_or(0);
            prop_assert!(executed <= 1, "command {} executed {} times", id, executed);
            match finals[0] {
                Resolution::Done { .. } => prop_assert_eq!(executed, 1, "command {} done but executed {} times", id, executed),
                Resolution::Indeterminate { .. } => prop_assert!(o.resets > 0, "indeterminate without a reset"),
                Resolution::Refused(NakReason::Dropped) => {
                    let stopped = case.commands.contains(&Command::Stop);
                    prop_assert!(
                        stopped || o.resets > 0 || o.deadman_trips > 0,
                        "command {} dropped with no stop, reset or dead-man trip", id
                    );
                    prop_assert_eq!(executed, 0);
                }
                Resolution::Refused(r) => prop_assert!(false, "command {} refused: {:?}", id, r),
                Resolution::Undelivered => prop_assert_eq!(executed, 0, "undelivered {} but executed", id),
                Resolution::Accepted => unreachable!("not final"),
            }
        }
        // The motions ran in the order they were submitted (a stop runs
        // at once, whatever waits).
        let stop = |id: u64| case.commands[(id - 1_000) as usize] == Command::Stop;
        let motions: Vec<u64> = o.order.iter().copied().filter(|&id| !stop(id)).collect();
        prop_assert!(
            motions.windows(2).all(|w| w[0] < w[1]),
            "run out of order: {:?}", o.order
        );
        // Nothing ran that was not asked for.
        for id in o.executions.keys() {
            prop_assert!(o.submitted.contains(id));
        }
    }
}
