//! Benchmark of the serial link at the simulated 115200 baud: bytes on the
//! wire per command and per report, and the command round trip (submitted
//! to ACK, and to DONE) with no faults and with 20 % of frames dropped each
//! way. It wires the gateway's host core to the firmware's device core
//! through the faulty line the simulator uses too
//! (`tankerino_model::line_faults`), in simulated time (the line and the
//! host polled every millisecond, the firmware's control loop every 10 ms),
//! so the figures are the protocol's, repeatable run to run. Each case runs
//! with the link's measured timing (the default) and, beside it, the fixed
//! timing it had before (150 ms first timeout, 100 ms heartbeats).
//!
//!     cargo run --release -p tankerino-serial-gateway --example link_bench

use tankerino_firmware::device::{Device, DeviceConfig};
use tankerino_firmware::link::{
    encode_frame, Command, DeviceFrame, DeviceMsg, FrameDecoder, HostFrame, Outcome, Report,
    MAX_FRAME,
};
use tankerino_firmware::testing::IdealBoard;
use tankerino_model::line_faults::{FaultyLine, LineFaults, BAUD};
use tankerino_serial_gateway::host::{HostConfig, HostEvent, HostLink, Resolution};

fn frame_len<T: bincode::Encode>(msg: &T) -> usize {
    let mut buf = [0u8; MAX_FRAME];
    encode_frame(msg, &mut buf).expect("fits")
}

/// The `p`th percentile (nearest rank) of `v`, which it sorts.
fn percentile(v: &mut [u64], p: usize) -> u64 {
    v.sort_unstable();
    tankerino_model::stats::percentile(v, p)
}

struct Run {
    ack_ms: Vec<u64>,
    done_ms: Vec<u64>,
    retransmits: u64,
}

/// Runs `n` short moves one after the other; times are simulated ms.
fn run(n: usize, drop: f64, seed: u64, measured: bool) -> Run {
    let faults = LineFaults {
        drop,
        ..Default::default()
    };
    let mut host = HostLink::new(HostConfig {
        measured,
        ..HostConfig::default()
    });
    let mut device = Device::new(DeviceConfig::new(7));
    let mut board = IdealBoard::default();
    let mut down = FaultyLine::new(faults, seed).with_baud(BAUD);
    let mut up = FaultyLine::new(faults, seed + 1).with_baud(BAUD);
    let mut decoder = FrameDecoder::new();
    let mut buf = [0u8; MAX_FRAME];
    let (mut ack_ms, mut done_ms) = (Vec::new(), Vec::new());
    let mut sent_at = None;
    let mut next_id = 1u64;
    let mut now = 0u64;
    while done_ms.len() < n {
        now += 1;
        if sent_at.is_none() && now > 500 {
            // A 1 cm step: the round trip is the link's, not the motion's.
            host.submit(next_id, Command::Forward { ticks: 680 }, now);
            sent_at = Some(now);
        }
        host.poll(now);
        while let Some(f) = host.poll_transmit() {
            let len = encode_frame(&f, &mut buf).unwrap();
            down.push(&buf[..len], now);
        }
        device.handle_bytes(&down.pull(now), now, &mut board);
        if now.is_multiple_of(10) {
            device.tick(now, &mut board);
            board.advance(10);
        }
        while device.poll_executed().is_some() {}
        while let Some(len) = device.poll_transmit(&mut buf) {
            up.push(&buf[..len], now);
        }
        for b in up.pull(now) {
            match decoder.push::<DeviceFrame>(b) {
                Some(Ok(f)) => host.handle_frame(f, now),
                Some(Err(_)) => host.handle_garbled(),
                None => {}
            }
        }
        while let Some(ev) = host.poll_event() {
            if let HostEvent::Command { id, resolution } = ev {
                let Some(t0) = sent_at.filter(|_| id == next_id) else {
                    continue;
                };
                match resolution {
                    Resolution::Accepted => ack_ms.push(now - t0),
                    r if r.is_final() => {
                        done_ms.push(now - t0);
                        sent_at = None;
                        next_id += 1;
                    }
                    _ => {}
                }
            }
        }
    }
    Run {
        ack_ms,
        done_ms,
        retransmits: host.stats().retransmits,
    }
}

fn main() {
    let command = HostFrame::Command {
        id: 1_000_000,
        board: 3_000_000_000,
        after: 0,
        command: Command::Forward { ticks: 27_200 },
    };
    let turn = HostFrame::Command {
        id: 1_000_001,
        board: 3_000_000_000,
        after: 0,
        command: Command::Turn {
            left: true,
            mdeg: 90_000,
        },
    };
    let report = DeviceFrame {
        epoch: 3_000_000_000,
        msg: DeviceMsg::Report(Report {
            seq: 120_000,
            time_ms: 3_600_000,
            ticks_left: 2_000_000,
            ticks_right: 2_000_100,
            ultrasonic_mm: [1200, 850, 2000, 640, 310],
            lidar_mm: 1830,
            lidar_angle_mdeg: -45_000,
            heading_mdeg: 91_250,
            active_id: 1_000_000,
            flags: 3,
            battery_mv: 26_400,
            charge_ma: 0,
            pitch_mdeg: 2_500,
            roll_mdeg: -1_200,
        }),
    };
    let ack = DeviceFrame {
        epoch: 3_000_000_000,
        msg: DeviceMsg::Ack { id: 1_000_000 },
    };
    let done = DeviceFrame {
        epoch: 3_000_000_000,
        msg: DeviceMsg::Done {
            id: 1_000_000,
            outcome: Outcome::Completed,
            ticks_left: 27_250,
            ticks_right: 27_190,
        },
    };
    println!("Bytes on the wire per frame (COBS + CRC-32 + bincode, delimiter included):");
    println!("  command forward 40 cm   {:>3}", frame_len(&command));
    println!("  command turn 90 deg     {:>3}", frame_len(&turn));
    println!(
        "  heartbeat               {:>3}",
        frame_len(&HostFrame::Heartbeat { seq: 100_000 })
    );
    println!("  ACK                     {:>3}", frame_len(&ack));
    println!("  DONE                    {:>3}", frame_len(&done));
    println!("  sensor report           {:>3}", frame_len(&report));
    let per_command = frame_len(&command) + frame_len(&ack) + frame_len(&done);
    let report_load = frame_len(&report) as f64 * 20.0 / (f64::from(BAUD) / 10.0) * 100.0;
    println!(
        "  one command, ACK and DONE: {per_command} bytes = {:.1} ms at {BAUD} baud",
        per_command as f64 * 10.0 / f64::from(BAUD) * 1000.0
    );
    println!("  reports at 20 Hz use {report_load:.1} % of the line");
    println!();
    println!("Command round trip at {BAUD} baud, 1000 one-centimetre moves (75 ms of motion), simulated ms:");
    println!("  faults              timing      to ACK p50/p99    to DONE p50/p99    retransmits");
    for ((name, drop), measured) in [("none", 0.0), ("drop=0.2 each way", 0.2)]
        .into_iter()
        .flat_map(|case| [(case, true), (case, false)])
    {
        let mut r = run(1000, drop, 42, measured);
        println!(
            "  {:<18} {:<10} {:>6} / {:<6}    {:>6} / {:<6}    {}",
            name,
            if measured { "measured" } else { "fixed" },
            percentile(&mut r.ack_ms, 50),
            percentile(&mut r.ack_ms, 99),
            percentile(&mut r.done_ms, 50),
            percentile(&mut r.done_ms, 99),
            r.retransmits
        );
    }
}
