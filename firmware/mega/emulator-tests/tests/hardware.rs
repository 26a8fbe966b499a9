//! The board's hardware side in the emulated Mega: the dead-man switch on
//! its hardware timer cutting the motors' PWM, encoder pulses on the
//! interrupt pins counted into a DONE's ticks, an ultrasonic echo pulse
//! turned into its range.

use tankerino_firmware::link::{report_flags, Command, DeviceMsg, HostFrame, Outcome};
use tankerino_mega_emulator_tests::frames::{self, answers, collect, reports, Reader};
use tankerino_mega_emulator_tests::{I2cRegisters, Mega, Wheels, CYCLES_PER_US};

/// Cycles the emulated UART takes for a byte: simavr counts 11 bits
/// (start, 8 data, parity, stop) of 8 * (UBRR + 1) cycles each.
const CYCLES_PER_BYTE: u64 = 11 * 8 * 17;

/// Boots, learns the epoch and arms the board.
fn armed_board() -> (Mega, Reader, u32) {
    let mut mega = Mega::boot();
    let (reader, epoch) = frames::arm(&mut mega);
    (mega, reader, epoch)
}

#[test]
fn the_deadman_switch_cuts_the_motor_pwm_500_ms_after_the_last_valid_frame() {
    let (mut mega, mut reader, epoch) = armed_board();
    mega.wheels = Wheels::Turning(20);
    mega.write(&frames::command(
        1,
        epoch,
        Command::Forward { ticks: 10_000_000 },
    ));
    let got = answers(&collect(&mut mega, &mut reader, 20));
    assert_eq!(got, [DeviceMsg::Ack { id: 1 }]);
    assert!(mega.motor_pins().driving());
    // Heartbeats every 100 ms for a second keep it driving.
    let mut last_frame_end = 0;
    for seq in 0..10 {
        let hb = frames::host(&HostFrame::Heartbeat { seq });
        last_frame_end = mega.cycles() + hb.len() as u64 * CYCLES_PER_BYTE;
        mega.write(&hb);
        collect(&mut mega, &mut reader, 100);
        assert!(
            mega.motor_pins().driving(),
            "stopped with heartbeats coming"
        );
    }
    // The PWM outputs were running.
    assert!(mega.pwm_seen_high, "no PWM on OC4A or OC4B while driving");
    // Silence: the motors stop 500 ms after the last heartbeat's last byte
    // (the 1 kHz guard trips in the millisecond after; the device core's
    // own switch would take up to a 10 ms control period more).
    let mut off_at = None;
    while mega.cycles() < last_frame_end + 700 * 1000 * CYCLES_PER_US {
        mega.run_us(50);
        let pins = mega.motor_pins();
        if !pins.driving() && !pins.pwm[0] && !pins.pwm[1] {
            off_at = Some(mega.cycles());
            break;
        }
    }
    let off_at = off_at.unwrap_or_else(|| {
        let frames = collect(&mut mega, &mut reader, 100);
        panic!(
            "the motors never stopped: {:?} {:?}",
            mega.motor_pins(),
            frames.iter().map(|f| f.msg).collect::<Vec<_>>()
        )
    });
    let after_ms = (off_at - last_frame_end) as f64 / (1000 * CYCLES_PER_US) as f64;
    println!("deadman: motors cut {after_ms:.2} ms (emulated) after the last valid frame");
    assert!(
        (500.0..=502.0).contains(&after_ms),
        "cut {after_ms:.2} ms after the last frame"
    );
    // Cut for good: no PWM, no direction pin, the DONE says why, the
    // reports say disarmed.
    mega.pwm_seen_high = false;
    let frames = collect(&mut mega, &mut reader, 200);
    let pins = mega.motor_pins();
    assert!(!pins.driving() && !mega.pwm_seen_high, "{pins:?}");
    let done = answers(&frames);
    assert!(
        matches!(
            done.as_slice(),
            [DeviceMsg::Done {
                id: 1,
                outcome: Outcome::DeadMan,
                ..
            }]
        ),
        "{done:?}"
    );
    assert!(reports(&frames)
        .last()
        .is_some_and(|r| r.flags & report_flags::ARMED == 0));
    // A valid frame again does not restart them: motion needs re-arming.
    mega.write(&frames::host(&HostFrame::Heartbeat { seq: 99 }));
    collect(&mut mega, &mut reader, 100);
    assert!(!mega.motor_pins().driving());
    mega.check_ram("deadman");
}

#[test]
fn encoder_pulses_on_the_interrupt_pins_are_the_done_ticks() {
    let (mut mega, mut reader, epoch) = armed_board();
    mega.write(&frames::command(1, epoch, Command::Forward { ticks: 500 }));
    let got = answers(&collect(&mut mega, &mut reader, 10));
    assert_eq!(got, [DeviceMsg::Ack { id: 1 }]);
    assert_eq!(mega.motor_pins().dir, [true, false, true, false]);
    for _ in 0..500 {
        mega.pulse(1, 1, 50);
    }
    let frames = collect(&mut mega, &mut reader, 30);
    // The move ends where its coasting (the pulses' rate times the
    // motors' time constant) reaches the target: its DONE counts the
    // pulses up to then, the reports every pulse.
    let got = answers(&frames);
    assert!(
        matches!(
            got[..],
            [DeviceMsg::Done {
                id: 1,
                outcome: Outcome::Completed,
                ticks_left,
                ticks_right,
            }] if ticks_left == ticks_right && (100..=500).contains(&ticks_left)
        ),
        "{got:?}"
    );
    let last = *reports(&frames).last().expect("reports");
    assert_eq!((last.ticks_left, last.ticks_right), (500, 500));
    assert!(!mega.motor_pins().driving());
    // Backward: channel B high at each edge counts down.
    mega.write(&frames::command(2, epoch, Command::Backward { ticks: 300 }));
    let got = answers(&collect(&mut mega, &mut reader, 10));
    assert_eq!(got, [DeviceMsg::Ack { id: 2 }]);
    assert_eq!(mega.motor_pins().dir, [false, true, false, true]);
    for _ in 0..300 {
        mega.pulse(-1, -1, 50);
    }
    let frames = collect(&mut mega, &mut reader, 100);
    let got = answers(&frames);
    assert!(
        matches!(
            got[..],
            [DeviceMsg::Done {
                id: 2,
                outcome: Outcome::Completed,
                ticks_left,
                ticks_right,
            }] if ticks_left == ticks_right && (-300..=-60).contains(&ticks_left)
        ),
        "{got:?}"
    );
    // The reports' cumulative counts: 500 forward, 300 back.
    let last = *reports(&frames).last().expect("reports");
    assert_eq!((last.ticks_left, last.ticks_right), (200, 200));
    // One wheel alone: only its count moves.
    for _ in 0..7 {
        mega.pulse(0, 1, 50);
    }
    let last = *reports(&collect(&mut mega, &mut reader, 600))
        .last()
        .expect("reports");
    assert_eq!((last.ticks_left, last.ticks_right), (200, 207));
    mega.check_ram("encoders");
}

/// Waits (in 2 us slices, at most 300 ms) for sensor `i`'s trigger pulse
/// and returns its width, us.
fn await_trigger(mega: &mut Mega, i: u8) -> u64 {
    for _ in 0..150_000 {
        mega.run_cycles(2 * CYCLES_PER_US);
        if mega.sonar_trigger(i) {
            let start = mega.now_us();
            while mega.sonar_trigger(i) {
                mega.run_cycles(CYCLES_PER_US);
            }
            return mega.now_us() - start;
        }
    }
    panic!("sensor {i} was never triggered");
}

/// Echo pulse of sensor `i` for a target `mm` away: 200 us after the
/// trigger, high for the sound's time there and back at 343 m/s.
fn echo(mega: &mut Mega, i: u8, mm: u64) {
    mega.run_cycles(200 * CYCLES_PER_US);
    mega.set_sonar_echo(i, true);
    mega.run_cycles(mm * 2 * 1_000_000 / 343 * CYCLES_PER_US / 1000);
    mega.set_sonar_echo(i, false);
}

#[test]
fn an_ultrasonic_echo_pulse_becomes_its_range() {
    let (mut mega, mut reader, _) = armed_board();
    // The front sensor sees 1 m, the left one 250 mm, the others nothing.
    let width = await_trigger(&mut mega, 2);
    assert!((10..=14).contains(&width), "trigger pulse {width} us");
    echo(&mut mega, 2, 1_000);
    await_trigger(&mut mega, 4);
    echo(&mut mega, 4, 250);
    // The next sensor's slot (25 ms on) ends the left one's; reports
    // after it and before the front sensor is measured again (75 ms on).
    let frames = collect(&mut mega, &mut reader, 95);
    let r = *reports(&frames)
        .iter()
        .find(|r| r.ultrasonic_mm[4] != 0)
        .expect("a report with the left sensor's range");
    println!("ultrasonic: {:?} mm", r.ultrasonic_mm);
    let [right, front_right, front, front_left, left] = r.ultrasonic_mm;
    assert_eq!((right, front_right, front_left), (0, 0, 0));
    assert!(front.abs_diff(1_000) <= 1, "front {front} mm");
    assert!(left.abs_diff(250) <= 1, "left {left} mm");
    // The next round without echoes reads nothing again.
    let frames = collect(&mut mega, &mut reader, 200);
    assert_eq!(
        reports(&frames).last().expect("reports").ultrasonic_mm,
        [0; 5]
    );
    mega.check_ram("ultrasonic");
}

#[test]
fn the_lidar_and_the_compass_on_i2c_reach_the_reports_and_a_scan_steps_the_stepper() {
    let mut mega = Mega::boot();
    let lidar = I2cRegisters::new(0x10);
    let compass = I2cRegisters::new(0x1E);
    let (lidar_regs, compass_regs) = (lidar.registers(), compass.registers());
    mega.attach_i2c(lidar);
    mega.attach_i2c(compass);
    // The lidar sees 123 cm; the field points along the robot's x axis:
    // it faces north (X, Z, Y big-endian from register 3).
    lidar_regs.borrow_mut()[..2].copy_from_slice(&123u16.to_le_bytes());
    compass_regs.borrow_mut()[3..9].copy_from_slice(&[0, 200, 0, 0, 0, 0]);
    let mut reader = Reader::new();
    let frames = collect(&mut mega, &mut reader, 120);
    let epoch = frames[0].epoch;
    // The compass was set to measure continuously (8 samples, 15 Hz).
    assert_eq!(compass_regs.borrow()[..3], [0x70, 0x20, 0x00]);
    let r = *reports(&frames).last().expect("reports");
    assert_eq!(r.lidar_mm, 1_230);
    assert!(r.heading_mdeg.abs_diff(90_000) <= 300, "{}", r.heading_mdeg);
    // Field 135 degrees to the robot's left: north is there, the robot
    // faces 45 degrees clockwise of east.
    compass_regs.borrow_mut()[3..9].copy_from_slice(&[0xFF, 0x38, 0, 0, 0, 200]);
    let r = *reports(&collect(&mut mega, &mut reader, 60))
        .last()
        .expect("reports");
    assert!(
        r.heading_mdeg.abs_diff(-45_000) <= 300,
        "{}",
        r.heading_mdeg
    );
    // A scan: the stepper goes to -90 degrees, sweeps to +90 and back to 0
    // (half steps of 0.9 degrees: 100 + 200 + 100 steps), a reading of the
    // lidar at every 15 degrees.
    mega.write(&frames::host(&HostFrame::Arm));
    mega.write(&frames::command(5, epoch, Command::Scan));
    let (mut steps, mut last_step, mut dir_changes, mut last_dir) = (0, false, 0, false);
    let mut got = Vec::new();
    for us in 0..1_200_000u64 {
        mega.run_cycles(CYCLES_PER_US);
        let (step, dir) = mega.stepper_pins();
        if step && !last_step {
            steps += 1;
        }
        if dir != last_dir {
            dir_changes += 1;
        }
        (last_step, last_dir) = (step, dir);
        if us % 1000 == 0 {
            let bytes = mega.read();
            got.extend(
                reader
                    .frames(&bytes)
                    .into_iter()
                    .map(|f| f.expect("frames")),
            );
        }
    }
    let bytes = mega.read();
    got.extend(
        reader
            .frames(&bytes)
            .into_iter()
            .map(|f| f.expect("frames")),
    );
    assert!(
        answers(&got).contains(&DeviceMsg::Done {
            id: 5,
            outcome: Outcome::Completed,
            ticks_left: 0,
            ticks_right: 0
        }),
        "{:?}",
        answers(&got)
    );
    // The last reading's report comes as the scan ends (no active ID).
    let readings: Vec<(i32, u16)> = reports(&got)
        .iter()
        .map(|r| (r.lidar_angle_mdeg, r.lidar_mm))
        .collect();
    let angles: Vec<i32> = (-6..=6).map(|i| i * 15_000).collect();
    for a in &angles {
        assert!(
            readings.contains(&(*a, 1_230)),
            "no reading at {a}: {readings:?}"
        );
    }
    println!(
        "lidar scan: {} stepper steps, direction changed {dir_changes} times",
        steps
    );
    assert_eq!(steps, 400);
    assert_eq!(dir_changes, 2, "down, up, down");
    let r = *reports(&collect(&mut mega, &mut reader, 60))
        .last()
        .expect("reports");
    assert_eq!(r.lidar_angle_mdeg, 0);
    mega.check_ram("i2c");
}
