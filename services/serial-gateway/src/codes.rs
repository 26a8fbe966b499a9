//! The firmware's answer codes as the codes `tankerino-ipc-types` defines
//! for [`CommandStatus::reason`](tankerino_ipc_types::CommandStatus): the
//! one place where the serial line's enumerations (`link::Outcome`,
//! `link::NakReason`) meet the ones that cross a process boundary
//! ([`CommandOutcome`], [`RefusalReason`]). The matches are exhaustive, so
//! a code added on one side does not compile until it is mapped here. The
//! report's flag bits meet there too ([`report_flags`]).

use tankerino_firmware::link::{report_flags as wire, NakReason, Outcome};
use tankerino_ipc_types::{report_flags as ipc, CommandOutcome, RefusalReason};

/// Each flag of the firmware's report with the flag of a sensor report
/// that says the same.
const FLAGS: [(u32, u32); 9] = [
    (wire::ARMED, ipc::ARMED),
    (wire::MOVING, ipc::MOVING),
    (wire::OBSTACLE_STOP, ipc::OBSTACLE_STOP),
    (wire::BLADE, ipc::BLADE),
    (wire::DOCKED, ipc::DOCKED),
    (wire::CHARGING, ipc::CHARGING),
    (wire::RAIN, ipc::RAIN),
    (wire::LIFTED, ipc::LIFTED),
    (wire::TILTED, ipc::TILTED),
];

/// The flags of a firmware report (`link::Report::flags`) as a sensor
/// report carries them ([`SensorReport::flags`](tankerino_ipc_types::SensorReport)).
/// A bit the firmware sets that is not mapped here is not passed on.
pub fn report_flags(flags: u32) -> u32 {
    FLAGS
        .iter()
        .filter(|(w, _)| flags & w != 0)
        .fold(0, |out, (_, i)| out | i)
}

/// How a command ended, as a done status carries it.
pub fn outcome(o: Outcome) -> CommandOutcome {
    match o {
        Outcome::Completed => CommandOutcome::Completed,
        Outcome::Obstructed => CommandOutcome::Obstructed,
        Outcome::Stopped => CommandOutcome::Stopped,
        Outcome::DeadMan => CommandOutcome::DeadMan,
        Outcome::Lifted => CommandOutcome::Lifted,
        Outcome::Docked => CommandOutcome::Docked,
    }
}

/// Why the firmware refused a command, as a refused status carries it.
pub fn refusal(r: NakReason) -> RefusalReason {
    match r {
        NakReason::Garbled => RefusalReason::Garbled,
        NakReason::Busy => RefusalReason::Busy,
        NakReason::Stale => RefusalReason::Stale,
        NakReason::UnknownCommand => RefusalReason::UnknownCommand,
        NakReason::NotArmed => RefusalReason::NotArmed,
        NakReason::OtherBoard => RefusalReason::OtherBoard,
        NakReason::Lifted => RefusalReason::Lifted,
        NakReason::Dropped => RefusalReason::Dropped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_keeps_its_number_across_the_boundary() {
        for o in [
            Outcome::Completed,
            Outcome::Obstructed,
            Outcome::Stopped,
            Outcome::DeadMan,
            Outcome::Lifted,
            Outcome::Docked,
        ] {
            assert_eq!(outcome(o) as u8, o as u8, "{o:?}");
            assert_eq!(CommandOutcome::from_u8(o as u8), Some(outcome(o)));
        }
        for r in [
            NakReason::Garbled,
            NakReason::Busy,
            NakReason::Stale,
            NakReason::UnknownCommand,
            NakReason::NotArmed,
            NakReason::OtherBoard,
            NakReason::Lifted,
            NakReason::Dropped,
        ] {
            assert_eq!(refusal(r) as u8, r as u8, "{r:?}");
            assert_eq!(RefusalReason::from_u8(r as u8), Some(refusal(r)));
        }
    }

    #[test]
    fn each_report_flag_is_passed_on_as_its_own_sensor_report_flag() {
        let pairs = [
            (wire::ARMED, ipc::ARMED),
            (wire::MOVING, ipc::MOVING),
            (wire::OBSTACLE_STOP, ipc::OBSTACLE_STOP),
            (wire::BLADE, ipc::BLADE),
            (wire::DOCKED, ipc::DOCKED),
            (wire::CHARGING, ipc::CHARGING),
            (wire::RAIN, ipc::RAIN),
            (wire::LIFTED, ipc::LIFTED),
            (wire::TILTED, ipc::TILTED),
        ];
        for (w, i) in pairs {
            assert_eq!(report_flags(w), i);
        }
        assert_eq!(ipc::BLADE, 8);
        let all = wire::ARMED | wire::MOVING | wire::OBSTACLE_STOP | wire::BLADE;
        assert_eq!(
            report_flags(all),
            ipc::ARMED | ipc::MOVING | ipc::OBSTACLE_STOP | ipc::BLADE
        );
        assert_eq!(report_flags(0), 0);
        // A bit nobody defined goes nowhere.
        assert_eq!(report_flags(1 << 31), 0);
    }
}
