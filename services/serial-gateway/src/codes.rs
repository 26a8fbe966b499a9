//! The firmware's answer codes as the codes `tankerino-ipc-types` defines
//! for [`CommandStatus::reason`](tankerino_ipc_types::CommandStatus): the
//! one place where the serial line's enumerations (`link::Outcome`,
//! `link::NakReason`) meet the ones that cross a process boundary
//! ([`CommandOutcome`], [`RefusalReason`]). The matches are exhaustive, so
//! a code added on one side does not compile until it is mapped here.

use tankerino_firmware::link::{NakReason, Outcome};
use tankerino_ipc_types::{CommandOutcome, RefusalReason};

/// How a command ended, as a done status carries it.
pub fn outcome(o: Outcome) -> CommandOutcome {
    match o {
        Outcome::Completed => CommandOutcome::Completed,
        Outcome::Obstructed => CommandOutcome::Obstructed,
        Outcome::Stopped => CommandOutcome::Stopped,
        Outcome::DeadMan => CommandOutcome::DeadMan,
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
        ] {
            assert_eq!(refusal(r) as u8, r as u8, "{r:?}");
            assert_eq!(RefusalReason::from_u8(r as u8), Some(refusal(r)));
        }
    }
}
