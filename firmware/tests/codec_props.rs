//! Property tests of the frame codec: round trips of arbitrary messages,
//! and arbitrary byte streams that never make the decoder panic or accept
//! a damaged frame.

use proptest::prelude::*;
use tankerino_firmware::link::*;

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        any::<u32>().prop_map(|ticks| Command::Forward { ticks }),
        any::<u32>().prop_map(|ticks| Command::Backward { ticks }),
        (any::<bool>(), any::<u32>()).prop_map(|(left, mdeg)| Command::Turn { left, mdeg }),
        Just(Command::Stop),
        Just(Command::Scan),
        any::<bool>().prop_map(|on| Command::Blade { on }),
    ]
}

fn host_frame() -> impl Strategy<Value = HostFrame> {
    prop_oneof![
        (any::<u64>(), any::<u32>(), command()).prop_map(|(id, board, command)| {
            HostFrame::Command {
                id,
                board,
                after: id.saturating_sub(1),
                command,
            }
        }),
        any::<u32>().prop_map(|seq| HostFrame::Heartbeat { seq }),
        Just(HostFrame::Arm),
    ]
}

fn nak_reason() -> impl Strategy<Value = NakReason> {
    prop_oneof![
        Just(NakReason::Garbled),
        Just(NakReason::Busy),
        Just(NakReason::Stale),
        Just(NakReason::UnknownCommand),
        Just(NakReason::NotArmed),
        Just(NakReason::OtherBoard),
        Just(NakReason::Lifted),
    ]
}

fn outcome() -> impl Strategy<Value = Outcome> {
    prop_oneof![
        Just(Outcome::Completed),
        Just(Outcome::Obstructed),
        Just(Outcome::Stopped),
        Just(Outcome::DeadMan),
        Just(Outcome::Lifted),
        Just(Outcome::Docked),
    ]
}

fn report() -> impl Strategy<Value = Report> {
    (
        any::<u32>(),
        any::<u64>(),
        any::<i64>(),
        any::<i64>(),
        any::<[u16; 5]>(),
        any::<u16>(),
        any::<i32>(),
        any::<i32>(),
        any::<u64>(),
        any::<u32>(),
        (any::<u16>(), any::<u16>(), any::<i32>(), any::<i32>()),
    )
        .prop_map(
            |(seq, time_ms, tl, tr, us, lidar_mm, la, h, active_id, flags, body)| Report {
                seq,
                time_ms,
                ticks_left: tl,
                ticks_right: tr,
                ultrasonic_mm: us,
                lidar_mm,
                lidar_angle_mdeg: la,
                heading_mdeg: h,
                active_id,
                flags,
                battery_mv: body.0,
                charge_ma: body.1,
                pitch_mdeg: body.2,
                roll_mdeg: body.3,
            },
        )
}

fn device_frame() -> impl Strategy<Value = DeviceFrame> {
    let msg = prop_oneof![
        any::<u64>().prop_map(|id| DeviceMsg::Ack { id }),
        (any::<u64>(), nak_reason()).prop_map(|(id, reason)| DeviceMsg::Nak { id, reason }),
        (any::<u64>(), outcome(), any::<i32>(), any::<i32>()).prop_map(|(id, outcome, l, r)| {
            DeviceMsg::Done {
                id,
                outcome,
                ticks_left: l,
                ticks_right: r,
            }
        }),
        report().prop_map(DeviceMsg::Report),
    ];
    (any::<u32>(), msg).prop_map(|(epoch, msg)| DeviceFrame { epoch, msg })
}

fn decode_all<T: bincode::Decode<()>>(bytes: &[u8]) -> Vec<Result<T, FrameError>> {
    let mut dec = FrameDecoder::new();
    bytes.iter().filter_map(|&b| dec.push::<T>(b)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn host_frames_round_trip(frames in proptest::collection::vec(host_frame(), 1..20)) {
        let mut wire = Vec::new();
        for f in &frames {
            let mut buf = [0u8; MAX_FRAME];
            let n = encode_frame(f, &mut buf).expect("every host frame fits");
            prop_assert!(!buf[..n - 1].contains(&0));
            wire.extend_from_slice(&buf[..n]);
        }
        let got: Vec<HostFrame> = decode_all::<HostFrame>(&wire).into_iter().map(|r| r.unwrap()).collect();
        prop_assert_eq!(got, frames);
    }

    #[test]
    fn device_frames_round_trip(f in device_frame()) {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_frame(&f, &mut buf).expect("every device frame fits");
        prop_assert_eq!(decode_all::<DeviceFrame>(&buf[..n]), vec![Ok(f)]);
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_decode_only_valid_frames(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        // Whatever comes out must re-encode to exactly the bytes that made it.
        let mut dec = FrameDecoder::new();
        let mut start = 0;
        for (i, &b) in bytes.iter().enumerate() {
            if let Some(Ok(f)) = dec.push::<HostFrame>(b) {
                let mut buf = [0u8; MAX_FRAME];
                let n = encode_frame(&f, &mut buf).unwrap();
                prop_assert_eq!(&buf[..n], &bytes[start..=i]);
            }
            if b == 0 {
                start = i + 1;
            }
        }
    }

    #[test]
    fn damaged_frames_are_refused(f in device_frame(), flips in proptest::collection::vec((any::<usize>(), 0u8..8), 1..4)) {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_frame(&f, &mut buf).unwrap();
        let mut bad = buf[..n - 1].to_vec();
        for (i, bit) in flips {
            let i = i % bad.len();
            bad[i] ^= 1 << bit;
        }
        if bad != buf[..n - 1] {
            bad.push(0);
            for r in decode_all::<DeviceFrame>(&bad) {
                // A flip may make a zero (cutting the frame in two); no
                // piece may decode to a frame.
                prop_assert!(r.is_err(), "accepted a damaged frame: {:?}", r);
            }
        }
    }
}
