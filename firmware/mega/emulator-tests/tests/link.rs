//! The link protocol on the emulated Mega: the boot epoch, a command run
//! once and its duplicate answered from the cache, a stale NAK, garbled
//! frames refused and the reader back in step after them, the round trip
//! of a command's ACK.

use tankerino_firmware::link::{Command, DeviceFrame, DeviceMsg, HostFrame, NakReason, Outcome};
use tankerino_mega_emulator_tests::frames::{self, answers, collect, Reader};
use tankerino_mega_emulator_tests::{Gateway, Mega};
use tankerino_serial_gateway::host::HostEvent;

/// The board's epoch from the first frame it sends.
fn epoch_of(mega: &mut Mega, reader: &mut Reader) -> u32 {
    let frames = collect(mega, reader, 200);
    let first = frames.first().expect("the board reports from boot");
    assert!(frames.iter().all(|f| f.epoch == first.epoch));
    first.epoch
}

#[test]
fn the_host_learns_the_boards_epoch_and_arms_it() {
    let mut gw = Gateway::new();
    let t = gw
        .run_until(500, |e| matches!(e, HostEvent::Epoch { .. }))
        .expect("an epoch within 500 ms");
    let (_, first) = gw
        .events
        .iter()
        .find(|(_, e)| matches!(e, HostEvent::Epoch { .. }))
        .copied()
        .unwrap();
    // A fresh board (erased EEPROM) counts its first boot as epoch 1.
    assert_eq!(first, HostEvent::Epoch { old: None, new: 1 });
    assert_eq!(gw.host.epoch(), Some(1));
    println!("epoch heard {t} ms after power-on");
    // The host arms the board; its reports say so.
    gw.run_until(1_000, |e| {
        matches!(e, HostEvent::Report { report, .. } if report.flags & tankerino_firmware::link::report_flags::ARMED != 0)
    })
    .expect("the board armed within a second");
    // Every report carries the same epoch: no reset on the way.
    assert!(gw.events.iter().all(|(_, e)| match e {
        HostEvent::Report { epoch, .. } => *epoch == 1,
        HostEvent::Epoch { old, .. } => old.is_none(),
        _ => true,
    }));
    gw.mega.check_ram("epoch");
}

#[test]
fn a_command_runs_once_and_its_duplicate_is_answered_from_the_cache() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    let epoch = epoch_of(&mut mega, &mut reader);
    mega.write(&frames::host(&HostFrame::Arm));
    let forward = frames::command(7, epoch, Command::Forward { ticks: 300 });
    mega.write(&forward);
    mega.wheels = tankerino_mega_emulator_tests::Wheels::Turning(20);
    let got = answers(&collect(&mut mega, &mut reader, 200));
    assert_eq!(got.first(), Some(&DeviceMsg::Ack { id: 7 }), "{got:?}");
    let DeviceMsg::Done {
        id: 7,
        outcome: Outcome::Completed,
        ticks_left,
        ticks_right,
    } = got[1]
    else {
        panic!("{got:?}")
    };
    // It ends where its coasting (the pulses' rate times the motors'
    // time constant) reaches the target, short of 300 at this rate.
    assert!(ticks_left > 0 && ticks_left == ticks_right, "{got:?}");
    assert_eq!(mega.executed(), [7]);
    let pulses = mega.pulses;
    // The same frame again: the cached DONE, the wheels stay still.
    mega.write(&forward);
    let again = answers(&collect(&mut mega, &mut reader, 100));
    assert_eq!(again, [got[1]], "{again:?}");
    assert!(!mega.motor_pins().driving());
    assert_eq!(mega.pulses, pulses, "the wheels turned again");
    assert_eq!(mega.executed(), [7], "run a second time");
    mega.check_ram("duplicate");
}

#[test]
fn an_older_uncached_id_gets_a_stale_nak() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    let epoch = epoch_of(&mut mega, &mut reader);
    mega.write(&frames::host(&HostFrame::Arm));
    mega.write(&frames::command(20, epoch, Command::Blade { on: true }));
    let got = answers(&collect(&mut mega, &mut reader, 50));
    assert_eq!(got[0], DeviceMsg::Ack { id: 20 }, "{got:?}");
    assert!(mega.motor_pins().blade);
    // ID 15 never ran and is older than 20.
    mega.write(&frames::command(15, epoch, Command::Blade { on: false }));
    let got = answers(&collect(&mut mega, &mut reader, 50));
    assert_eq!(
        got,
        [DeviceMsg::Nak {
            id: 15,
            reason: NakReason::Stale
        }]
    );
    assert!(mega.motor_pins().blade, "the stale command ran");
    assert_eq!(mega.executed(), [20]);
    mega.check_ram("stale");
}

#[test]
fn garbled_frames_are_refused_and_the_reader_resynchronizes() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    let epoch = epoch_of(&mut mega, &mut reader);
    mega.write(&frames::host(&HostFrame::Arm));
    // A frame with a flipped bit, line noise, an over-long run of bytes
    // without a delimiter, then a good command.
    let mut flipped = frames::command(30, epoch, Command::Blade { on: true });
    flipped[3] ^= 0x04;
    if flipped[3] == 0 {
        flipped[3] = 0x55;
    }
    mega.write(&flipped);
    mega.write(&[0x13, 0x37, 0xFF, 0x00]);
    mega.write(&[0x42; 300]);
    mega.write(&[0x00]);
    mega.write(&frames::command(31, epoch, Command::Blade { on: true }));
    let got = answers(&collect(&mut mega, &mut reader, 120));
    let garbled = DeviceMsg::Nak {
        id: 0,
        reason: NakReason::Garbled,
    };
    assert_eq!(
        got,
        [
            garbled,
            garbled,
            garbled,
            DeviceMsg::Ack { id: 31 },
            DeviceMsg::Done {
                id: 31,
                outcome: Outcome::Completed,
                ticks_left: 0,
                ticks_right: 0
            }
        ],
        "{got:?}"
    );
    assert_eq!(mega.executed(), [31]);
    assert!(mega.motor_pins().blade);
    mega.check_ram("garbled");
}

/// Sends `frame` (a command with `id`) and returns the emulated time from
/// its first byte on the line to the last byte of its ACK, ms.
fn ack_round_trip(mega: &mut Mega, reader: &mut Reader, frame: &[u8], id: u64) -> f64 {
    let start = mega.cycles();
    mega.write(frame);
    // In 10 us slices of emulated time.
    for _ in 0..2_000 {
        mega.run_us(10);
        let bytes = mega.read();
        if reader.frames(&bytes).iter().any(
            |f| matches!(f, Ok(DeviceFrame { msg: DeviceMsg::Ack { id: got }, .. }) if *got == id),
        ) {
            return (mega.cycles() - start) as f64 / 16_000.0;
        }
    }
    panic!("no ACK for {id} within 20 ms");
}

/// Min, median and max of `v`.
fn spread(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

#[test]
fn a_commands_ack_comes_back_within_a_few_milliseconds() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    let epoch = epoch_of(&mut mega, &mut reader);
    mega.write(&frames::host(&HostFrame::Arm));
    collect(&mut mega, &mut reader, 20);
    // A 40 cm move (as the host-side link benchmark sends), then the stop
    // that ends it; the wheels stand, the move would stall in 500 ms.
    let forward = Command::Forward { ticks: 27_200 };
    let (mut moves, mut stops) = (Vec::new(), Vec::new());
    for i in 0..25u64 {
        let id = 100 + 2 * i;
        moves.push(ack_round_trip(
            &mut mega,
            &mut reader,
            &frames::command(id, epoch, forward),
            id,
        ));
        collect(&mut mega, &mut reader, 7);
        let stop = frames::command(id + 1, epoch, Command::Stop);
        stops.push(ack_round_trip(&mut mega, &mut reader, &stop, id + 1));
        collect(&mut mega, &mut reader, 7);
    }
    assert_eq!(mega.executed(), (100..150).collect::<Vec<u64>>());
    for (name, v, frame) in [
        (
            "forward 40 cm",
            &mut moves,
            frames::command(100, epoch, forward),
        ),
        (
            "stop",
            &mut stops,
            frames::command(101, epoch, Command::Stop),
        ),
    ] {
        let (min, p50, max) = spread(v);
        println!(
            "ack round trip (emulated, {name}, {}-byte command frame, 25 commands): \
             min {min:.2} ms, p50 {p50:.2} ms, max {max:.2} ms",
            frame.len()
        );
        assert!(max < 20.0, "{v:?}");
    }
    mega.check_ram("ack");
}
