//! The battery pack and what the mower draws from it: one model for the
//! simulator, which drains and charges its pack by it, and for the
//! mission, which reads the state of charge off the pack's voltage and
//! reckons the energy a way home takes with the same figures.
//!
//! The pack is seven lithium-ion cells in series (29.4 V full, 21.0 V
//! empty). Its open-circuit voltage follows the state of charge along
//! [`CELL_OCV`]; under load it sags by the current times the pack's
//! internal resistance. The dock charges at constant current up to
//! [`TAPER_SOC`], then tapering to nothing at full.

/// Cells in series.
pub const CELLS: f64 = 7.0;
/// The open-circuit voltage of one cell against its state of charge,
/// `(soc, volts)`, ascending.
pub const CELL_OCV: [(f64, f64); 8] = [
    (0.00, 3.00),
    (0.05, 3.30),
    (0.10, 3.45),
    (0.25, 3.60),
    (0.50, 3.72),
    (0.75, 3.90),
    (0.90, 4.05),
    (1.00, 4.20),
];
/// The pack's internal resistance, ohms.
pub const INTERNAL_OHMS: f64 = 0.10;
/// The Pi, the Mega and the sensors, watts, whatever the mower does.
pub const ELECTRONICS_W: f64 = 4.0;
/// Both drive motors at full duty, watts.
pub const WHEELS_FULL_W: f64 = 16.0;
/// The cutting motor, watts.
pub const BLADE_W: f64 = 30.0;
/// The dock's charger at constant current, watts into the pack.
pub const CHARGE_W: f64 = 60.0;
/// Above this state of charge the charging current tapers.
pub const TAPER_SOC: f64 = 0.90;
/// A pack charged to this counts as full.
pub const FULL_SOC: f64 = 0.98;
/// The pack's usable energy when the mission names none, watt-hours.
pub const DEFAULT_CAPACITY_WH: f64 = 50.0;

/// The open-circuit voltage of the pack at state of charge `soc` (0..1).
pub fn pack_ocv(soc: f64) -> f64 {
    let soc = soc.clamp(0.0, 1.0);
    let i = CELL_OCV
        .windows(2)
        .position(|w| soc <= w[1].0)
        .unwrap_or(CELL_OCV.len() - 2);
    let ((s0, v0), (s1, v1)) = (CELL_OCV[i], CELL_OCV[i + 1]);
    CELLS * (v0 + (v1 - v0) * (soc - s0) / (s1 - s0))
}

/// The state of charge whose open-circuit voltage is `volts`, clamped to
/// 0..1: the inverse of [`pack_ocv`].
pub fn soc_of_ocv(volts: f64) -> f64 {
    let v = volts / CELLS;
    if v <= CELL_OCV[0].1 {
        return 0.0;
    }
    for w in CELL_OCV.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if v <= v1 {
            return s0 + (s1 - s0) * (v - v0) / (v1 - v0);
        }
    }
    1.0
}

/// The state of charge of a pack that reads `volts` while it delivers
/// `load_w` (positive) or takes in `charge_w` from the dock: the sag or
/// the rise of its internal resistance taken off first.
pub fn soc_of_terminal(volts: f64, load_w: f64, charge_w: f64) -> f64 {
    let amps = (load_w - charge_w) / volts.max(1.0);
    soc_of_ocv(volts + amps * INTERNAL_OHMS)
}

/// The terminal voltage of a pack at `soc` delivering `net_w` (negative
/// while charging).
pub fn terminal_volts(soc: f64, net_w: f64) -> f64 {
    let ocv = pack_ocv(soc);
    ocv - net_w / ocv * INTERNAL_OHMS
}

/// What the mower draws with its wheels at `duty` (the mean of the two
/// wheels' absolute duties over 255, 0..1) and the blade on or off, watts.
pub fn load_w(duty: f64, blade: bool) -> f64 {
    ELECTRONICS_W + WHEELS_FULL_W * duty.clamp(0.0, 1.0) + if blade { BLADE_W } else { 0.0 }
}

/// The charger stops once the taper's power falls under this share of
/// [`CHARGE_W`]: the pack is full.
pub const TERMINATE_FRAC: f64 = 0.05;

/// The power the dock puts into a pack at `soc`, watts: constant up to
/// [`TAPER_SOC`], then tapering, and none once the taper falls under
/// [`TERMINATE_FRAC`] of it.
pub fn charge_w(soc: f64) -> f64 {
    if soc < TAPER_SOC {
        return CHARGE_W;
    }
    let w = CHARGE_W * (1.0 - soc) / (1.0 - TAPER_SOC);
    if w < CHARGE_W * TERMINATE_FRAC {
        0.0
    } else {
        w
    }
}

/// The energy a drive of `metres` with the blade off at `speed_mps` and
/// cruise `duty` takes, watt-hours.
pub fn drive_wh(metres: f64, speed_mps: f64, duty: f64) -> f64 {
    let hours = metres / speed_mps.max(1e-3) / 3600.0;
    load_w(duty, false) * hours
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voltage_and_charge_are_inverse_and_rise_together() {
        assert!((pack_ocv(1.0) - 29.4).abs() < 1e-9);
        assert!((pack_ocv(0.0) - 21.0).abs() < 1e-9);
        let mut last = 0.0;
        for i in 0..=100 {
            let soc = f64::from(i) / 100.0;
            let v = pack_ocv(soc);
            assert!(v > last, "rises at {soc}");
            last = v;
            assert!((soc_of_ocv(v) - soc).abs() < 1e-9, "{soc}");
        }
        assert_eq!(soc_of_ocv(10.0), 0.0);
        assert_eq!(soc_of_ocv(40.0), 1.0);
    }

    #[test]
    fn the_sag_under_load_is_taken_off_before_the_charge_is_read() {
        for soc in [0.2, 0.5, 0.8] {
            let load = load_w(0.8, true);
            let v = terminal_volts(soc, load);
            assert!(v < pack_ocv(soc));
            assert!((soc_of_terminal(v, load, 0.0) - soc).abs() < 0.01, "{soc}");
            let c = charge_w(soc);
            let v = terminal_volts(soc, ELECTRONICS_W - c);
            assert!(v > pack_ocv(soc));
            assert!((soc_of_terminal(v, ELECTRONICS_W, c) - soc).abs() < 0.01);
        }
    }

    #[test]
    fn charging_tapers_to_nothing_at_full() {
        assert_eq!(charge_w(0.5), CHARGE_W);
        assert!(charge_w(0.95) < CHARGE_W && charge_w(0.95) > 0.0);
        assert_eq!(charge_w(1.0), 0.0);
        assert_eq!(charge_w(0.996), 0.0, "full: the charger stops");
        assert!(drive_wh(100.0, 0.2, 0.8) > drive_wh(50.0, 0.2, 0.8));
    }
}
