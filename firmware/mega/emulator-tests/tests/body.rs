//! The body's sensors in the emulated Mega: the lift switch stopping the
//! wheels and the blade at once, the pack's voltage and the charging
//! current on the ADC, the rain sensor and the dock's contacts in the
//! reports, a forward move ending on the contacts, the MPU-6050's pitch
//! and roll (a tilt stopping the mower, a failed read keeping the last
//! attitude, a missing IMU reading level).

use tankerino_firmware::link::{report_flags, Command, DeviceMsg, NakReason, Outcome, Report};
use tankerino_mega_emulator_tests::frames::{self, answers, collect, reports, Reader};
use tankerino_mega_emulator_tests::{I2cRegisters, Mega, Wheels, CYCLES_PER_US};

/// The pack's divider: A0 sees 1/11 of the pack (100 k over 10 k).
const PACK_DIVIDER: u32 = 11;
/// The current sensor (ACS712-05B): its output at 0 A, mV, and mV an
/// ampere.
const SENSOR_ZERO_MV: u32 = 2_500;
const SENSOR_MV_PER_A: u32 = 185;
/// One count of the 10-bit converter on the pack, mV (5 V / 1023 * 11),
/// and on the current, mA (5 V / 1023 / 185 mV/A).
const PACK_COUNT_MV: u16 = 54;
const CHARGE_COUNT_MA: u16 = 27;
/// The MPU-6050's registers and its counts a g at ±2 g.
const PWR_MGMT_1: usize = 0x6B;
const CONFIG: usize = 0x1A;
const ACCEL_XOUT_H: usize = 0x3B;
const COUNTS_PER_G: f64 = 16_384.0;

/// The last report among the frames of the next `ms` milliseconds.
fn last_report(mega: &mut Mega, reader: &mut Reader, ms: u64) -> Report {
    *reports(&collect(mega, reader, ms)).last().expect("reports")
}

/// The MPU-6050's accelerometer registers for the body at `pitch_deg`
/// (nose up) and `roll_deg` (left side up), at rest.
fn set_accel(regs: &std::cell::RefCell<[u8; 128]>, pitch_deg: f64, roll_deg: f64) {
    let (p, r) = (pitch_deg.to_radians(), roll_deg.to_radians());
    let x = p.sin();
    let y = p.cos() * r.sin();
    let z = p.cos() * r.cos();
    let mut regs = regs.borrow_mut();
    for (i, g) in [x, y, z].into_iter().enumerate() {
        let counts = (g * COUNTS_PER_G).round() as i16;
        regs[ACCEL_XOUT_H + 2 * i..ACCEL_XOUT_H + 2 * i + 2].copy_from_slice(&counts.to_be_bytes());
    }
}

#[test]
fn lifting_the_body_stops_the_wheels_and_the_blade_within_100_ms() {
    let mut mega = Mega::boot();
    let (mut reader, epoch) = frames::arm(&mut mega);
    mega.wheels = Wheels::Turning(20);
    mega.write(&frames::command(1, epoch, Command::Blade { on: true }));
    mega.write(&frames::command(
        2,
        epoch,
        Command::Forward { ticks: 10_000_000 },
    ));
    let got = answers(&collect(&mut mega, &mut reader, 50));
    assert!(got.contains(&DeviceMsg::Ack { id: 2 }), "{got:?}");
    let pins = mega.motor_pins();
    assert!(pins.driving() && pins.blade, "mowing: {pins:?}");
    assert!(mega.pwm_seen_high, "no PWM while driving");
    // The shell comes off the chassis: the hall switch pulls PG2 low.
    mega.set_lifted(true);
    let lifted_at = mega.cycles();
    let mut off_at = None;
    while mega.cycles() < lifted_at + 100 * 1000 * CYCLES_PER_US {
        mega.run_us(50);
        let pins = mega.motor_pins();
        if !pins.driving() && !pins.pwm[0] && !pins.pwm[1] && !pins.blade {
            off_at = Some(mega.cycles());
            break;
        }
    }
    let off_at = off_at.unwrap_or_else(|| {
        panic!(
            "still running 100 ms after the lift: {:?}",
            mega.motor_pins()
        )
    });
    let after_ms = (off_at - lifted_at) as f64 / (1000 * CYCLES_PER_US) as f64;
    println!("lift: wheels and blade off {after_ms:.2} ms (emulated) after the lift");
    // The safety rule runs every 10 ms control period.
    assert!(after_ms <= 11.0, "off {after_ms:.2} ms after the lift");
    // Off for good while lifted; the DONE says why, the reports say
    // lifted, the blade off, nothing moving.
    mega.wheels = Wheels::Still;
    mega.pwm_seen_high = false;
    let frames = collect(&mut mega, &mut reader, 100);
    let pins = mega.motor_pins();
    assert!(
        !pins.driving() && !pins.blade && !mega.pwm_seen_high,
        "{pins:?}"
    );
    let done = answers(&frames);
    assert!(
        matches!(
            done.as_slice(),
            [DeviceMsg::Done {
                id: 2,
                outcome: Outcome::Lifted,
                ..
            }]
        ),
        "{done:?}"
    );
    let r = *reports(&frames).last().expect("reports");
    assert_ne!(r.flags & report_flags::LIFTED, 0, "{:#x}", r.flags);
    assert_eq!(r.flags & (report_flags::BLADE | report_flags::MOVING), 0);
    // Meanwhile neither a move nor the blade runs.
    for (id, command) in [
        (3, Command::Forward { ticks: 100 }),
        (4, Command::Blade { on: true }),
    ] {
        mega.write(&frames::command(id, epoch, command));
        let got = answers(&collect(&mut mega, &mut reader, 20));
        assert_eq!(
            got,
            [DeviceMsg::Nak {
                id,
                reason: NakReason::Lifted
            }],
            "{command:?}"
        );
        let pins = mega.motor_pins();
        assert!(!pins.driving() && !pins.blade, "{pins:?}");
    }
    // Set down again: the blade runs when asked.
    mega.set_lifted(false);
    let r = last_report(&mut mega, &mut reader, 100);
    assert_eq!(r.flags & report_flags::LIFTED, 0);
    mega.write(&frames::command(5, epoch, Command::Blade { on: true }));
    let got = answers(&collect(&mut mega, &mut reader, 20));
    assert!(got.contains(&DeviceMsg::Ack { id: 5 }), "{got:?}");
    assert!(mega.motor_pins().blade);
    mega.check_ram("lift");
}

#[test]
fn the_pack_voltage_the_charging_current_rain_and_the_dock_contacts_reach_the_reports() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    // A full pack, off the dock: the current sensor at its zero.
    mega.set_adc_mv(0, 25_200 / PACK_DIVIDER);
    mega.set_adc_mv(1, SENSOR_ZERO_MV);
    let r = last_report(&mut mega, &mut reader, 200);
    println!("adc: pack {} mV, charging {} mA", r.battery_mv, r.charge_ma);
    assert!(
        r.battery_mv.abs_diff(25_200) <= PACK_COUNT_MV,
        "{}",
        r.battery_mv
    );
    assert_eq!(r.charge_ma, 0);
    let body = report_flags::DOCKED | report_flags::CHARGING | report_flags::RAIN;
    assert_eq!(r.flags & body, 0, "{:#x}", r.flags);
    // The pack runs down to 21 V; on the dock, 2 A flow in.
    mega.set_adc_mv(0, 21_000 / PACK_DIVIDER);
    mega.set_adc_mv(1, SENSOR_ZERO_MV + 2 * SENSOR_MV_PER_A);
    mega.set_on_contacts(true);
    let r = last_report(&mut mega, &mut reader, 200);
    println!("adc: pack {} mV, charging {} mA", r.battery_mv, r.charge_ma);
    assert!(
        r.battery_mv.abs_diff(21_000) <= PACK_COUNT_MV,
        "{}",
        r.battery_mv
    );
    assert!(
        r.charge_ma.abs_diff(2_000) <= CHARGE_COUNT_MA,
        "{}",
        r.charge_ma
    );
    assert_eq!(
        r.flags & body,
        report_flags::DOCKED | report_flags::CHARGING,
        "{:#x}",
        r.flags
    );
    // A trickle under the threshold (50 mA) is not charging.
    mega.set_adc_mv(1, SENSOR_ZERO_MV + SENSOR_MV_PER_A / 20);
    let r = last_report(&mut mega, &mut reader, 200);
    assert_eq!(r.charge_ma, 0);
    assert_eq!(r.flags & body, report_flags::DOCKED, "{:#x}", r.flags);
    // Rain: the module's DO low sets the flag, dry again clears it.
    mega.set_on_contacts(false);
    mega.set_wet(true);
    let r = last_report(&mut mega, &mut reader, 100);
    assert_eq!(r.flags & body, report_flags::RAIN, "{:#x}", r.flags);
    mega.set_wet(false);
    let r = last_report(&mut mega, &mut reader, 100);
    assert_eq!(r.flags & body, 0, "{:#x}", r.flags);
    mega.check_ram("adc");
}

#[test]
fn a_forward_move_ends_docked_where_the_contacts_close() {
    let mut mega = Mega::boot();
    let (mut reader, epoch) = frames::arm(&mut mega);
    mega.wheels = Wheels::Turning(20);
    mega.write(&frames::command(
        1,
        epoch,
        Command::Forward { ticks: 10_000_000 },
    ));
    collect(&mut mega, &mut reader, 50);
    assert!(mega.motor_pins().driving());
    mega.set_on_contacts(true);
    let frames = collect(&mut mega, &mut reader, 30);
    assert!(!mega.motor_pins().driving());
    let done = answers(&frames);
    assert!(
        matches!(
            done.as_slice(),
            [DeviceMsg::Done {
                id: 1,
                outcome: Outcome::Docked,
                ..
            }]
        ),
        "{done:?}"
    );
    // Backing off the dock is not stopped by the contacts.
    mega.write(&frames::command(2, epoch, Command::Backward { ticks: 100 }));
    collect(&mut mega, &mut reader, 10);
    assert_eq!(mega.motor_pins().dir, [false, true, false, true]);
    mega.check_ram("dock");
}

#[test]
fn the_imu_is_woken_its_pitch_and_roll_reach_the_reports_and_a_tilt_stops_the_mower() {
    let mut mega = Mega::boot();
    let imu = I2cRegisters::new(0x68);
    let (regs, answering) = (imu.registers(), imu.answering());
    // The chip comes out of reset asleep.
    regs.borrow_mut()[PWR_MGMT_1] = 0x40;
    set_accel(&regs, 20.0, -10.0);
    mega.attach_i2c(imu);
    let (mut reader, epoch) = frames::arm(&mut mega);
    assert_eq!(regs.borrow()[PWR_MGMT_1], 0, "woken");
    assert_eq!(regs.borrow()[CONFIG], 4, "the 21 Hz low-pass filter");
    let r = last_report(&mut mega, &mut reader, 60);
    println!(
        "imu: pitch {} mdeg, roll {} mdeg",
        r.pitch_mdeg, r.roll_mdeg
    );
    assert!(r.pitch_mdeg.abs_diff(20_000) <= 500, "{}", r.pitch_mdeg);
    assert!(r.roll_mdeg.abs_diff(-10_000) <= 500, "{}", r.roll_mdeg);
    assert_eq!(r.flags & report_flags::TILTED, 0);
    // Rolled 40 degrees, left side up, during a move: it stops.
    mega.wheels = Wheels::Turning(20);
    mega.write(&frames::command(
        1,
        epoch,
        Command::Forward { ticks: 10_000_000 },
    ));
    collect(&mut mega, &mut reader, 30);
    assert!(mega.motor_pins().driving());
    set_accel(&regs, 0.0, 40.0);
    let frames = collect(&mut mega, &mut reader, 30);
    assert!(!mega.motor_pins().driving());
    assert!(
        answers(&frames).iter().any(|m| matches!(
            m,
            DeviceMsg::Done {
                id: 1,
                outcome: Outcome::Lifted,
                ..
            }
        )),
        "{:?}",
        answers(&frames)
    );
    let r = last_report(&mut mega, &mut reader, 60);
    assert!(r.roll_mdeg.abs_diff(40_000) <= 500, "{}", r.roll_mdeg);
    assert_ne!(r.flags & report_flags::TILTED, 0, "{:#x}", r.flags);
    // The IMU stops answering: the last attitude holds, the failures are
    // counted on the diagnostics line; back, it is woken again.
    assert_eq!(mega.imu_failures(), 0);
    answering.set(false);
    let r = last_report(&mut mega, &mut reader, 1_100);
    assert!(r.roll_mdeg.abs_diff(40_000) <= 500, "{}", r.roll_mdeg);
    let failures = mega.imu_failures();
    assert!(failures > 0, "no imufail on the diagnostics line");
    regs.borrow_mut()[PWR_MGMT_1] = 0x40;
    set_accel(&regs, 0.0, 0.0);
    answering.set(true);
    let r = last_report(&mut mega, &mut reader, 60);
    assert_eq!(regs.borrow()[PWR_MGMT_1], 0, "woken again");
    assert!(
        r.roll_mdeg.abs() <= 500 && r.pitch_mdeg.abs() <= 500,
        "{r:?}"
    );
    assert_eq!(r.flags & report_flags::TILTED, 0);
    mega.check_ram("imu");
}

#[test]
fn without_an_imu_the_body_reads_level_and_the_failures_are_counted() {
    let mut mega = Mega::boot();
    let mut reader = Reader::new();
    let r = last_report(&mut mega, &mut reader, 1_100);
    assert_eq!((r.pitch_mdeg, r.roll_mdeg), (0, 0));
    assert_eq!(r.flags & (report_flags::TILTED | report_flags::LIFTED), 0);
    let failures = mega.imu_failures();
    println!("imu: {failures} failed reads in the first second without one");
    assert!(failures > 0);
    mega.check_ram("no imu");
}
