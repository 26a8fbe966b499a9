//! Several hundred commands from the gateway's `HostLink` to the emulated
//! Mega through the faulty line of the host-side link property test
//! (`tankerino_model::line_faults`: drop, duplicate, reorder, corrupt,
//! split, delay and stray bytes, both ways), the wheels turning while the
//! motors are driven. The link's invariants, as the property test checks
//! them on the firmware's test board:
//!
//! - every command gets exactly one final outcome, none is refused;
//! - no command runs twice (the board's execution log on its diagnostics
//!   line);
//! - a command reported DONE ran exactly once, one undelivered did not run;
//! - nothing ran that was not asked for.

use std::collections::HashMap;

use tankerino_firmware::link::Command;
use tankerino_mega_emulator_tests::{Gateway, Wheels};
use tankerino_model::line_faults::LineFaults;
use tankerino_serial_gateway::host::{HostEvent, Resolution};

/// Commands sent, one after the other.
const COMMANDS: usize = 300;

/// The property test's faults, at fixed rates from within its ranges.
fn faults() -> LineFaults {
    LineFaults {
        drop: 0.1,
        dup: 0.1,
        reorder: 0.1,
        corrupt: 0.03,
        split: 0.1,
        delay_ms: (0, 20),
        stray: 0.01,
    }
}

/// A small deterministic generator (xorshift64*) for the command mix.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// The property test's command mix; turns of up to 20 degrees (its go to
/// 90) and a scan now and then keep the emulated time short.
fn command(rng: &mut Rng) -> Command {
    match rng.below(12) {
        0..=2 => Command::Forward {
            ticks: 100 + rng.below(2_900) as u32,
        },
        3..=4 => Command::Backward {
            ticks: 100 + rng.below(2_900) as u32,
        },
        5..=6 => Command::Turn {
            left: rng.below(2) == 0,
            mdeg: 1_000 + rng.below(19_000) as u32,
        },
        7 => Command::Scan,
        8 => Command::Stop,
        _ => Command::Blade {
            on: rng.below(2) == 0,
        },
    }
}

#[test]
fn hundreds_of_commands_through_a_faulty_line_run_at_most_once_and_none_is_lost() {
    let mut gw = Gateway::with_faults(faults(), faults(), 0x5EED);
    gw.mega.wheels = Wheels::Turning(20);
    let mut rng = Rng(0x7A4E_E12F_0000_0001);
    let mut finals: HashMap<u64, Vec<Resolution>> = HashMap::new();
    let mut submitted = Vec::new();
    let mut waiting: Option<u64> = None;
    let mut kinds: HashMap<&'static str, u32> = HashMap::new();
    while gw.mega.now_ms() < 900_000 {
        if waiting.is_none() && submitted.len() < COMMANDS && gw.mega.now_ms() >= 200 {
            let id = 1_000 + submitted.len() as u64;
            let c = command(&mut rng);
            *kinds
                .entry(match c {
                    Command::Forward { .. } => "forward",
                    Command::Backward { .. } => "backward",
                    Command::Turn { .. } => "turn",
                    Command::Scan => "scan",
                    Command::Stop => "stop",
                    Command::Blade { .. } => "blade",
                })
                .or_insert(0) += 1;
            gw.host.submit(id, c, gw.mega.now_ms());
            submitted.push(id);
            waiting = Some(id);
        }
        for ev in gw.step_ms() {
            if let HostEvent::Command { id, resolution } = ev {
                if resolution.is_final() {
                    finals.entry(id).or_default().push(resolution);
                    if waiting == Some(id) {
                        waiting = None;
                    }
                }
            }
        }
        if submitted.len() == COMMANDS && waiting.is_none() && gw.host.outstanding() == 0 {
            break;
        }
    }
    // Whatever the board still logs of its last command.
    gw.mega.run_ms(50);
    let mut executions: HashMap<u64, u32> = HashMap::new();
    for id in gw.mega.executed() {
        *executions.entry(id).or_insert(0) += 1;
    }
    assert_eq!(
        submitted.len(),
        COMMANDS,
        "not all commands were sent in time"
    );
    let mut outcomes: HashMap<String, u32> = HashMap::new();
    for id in &submitted {
        let f = finals.get(id).cloned().unwrap_or_default();
        assert_eq!(f.len(), 1, "command {id} ended {f:?}");
        let executed = executions.get(id).copied().unwrap_or(0);
        assert!(executed <= 1, "command {id} executed {executed} times");
        let name = match f[0] {
            Resolution::Done { outcome, .. } => {
                assert_eq!(
                    executed, 1,
                    "command {id} done but executed {executed} times"
                );
                format!("done {outcome:?}")
            }
            Resolution::Undelivered => {
                assert_eq!(executed, 0, "undelivered {id} but executed");
                "undelivered".to_string()
            }
            Resolution::Indeterminate { .. } => {
                panic!("command {id} indeterminate without a reset")
            }
            Resolution::Refused(r) => panic!("command {id} refused: {r:?}"),
            Resolution::Accepted => unreachable!("not final"),
        };
        *outcomes.entry(name).or_insert(0) += 1;
    }
    for id in executions.keys() {
        assert!(submitted.contains(id), "{id} ran unasked");
    }
    // The line did what the script says, both ways.
    let (to_board, to_host) = gw.line_stats();
    for s in [to_board, to_host] {
        assert!(
            s.dropped > 0 && s.duplicated > 0 && s.reordered > 0 && s.corrupted > 0,
            "{s:?}"
        );
    }
    println!(
        "faults: {COMMANDS} commands in {:.1} s emulated, {kinds:?}, outcomes {outcomes:?}; \
         line to the board {to_board:?}, to the host {to_host:?}; host link {:?}",
        gw.mega.now_ms() as f64 / 1000.0,
        gw.host.stats()
    );
    gw.mega.check_ram("faults");
}
