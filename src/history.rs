//! The history check, as Jepsen does it: the commands the planner requested
//! and heard the end of (its command log) against what the firmware
//! executed (the simulator's execution log).

use std::collections::{HashMap, HashSet};

/// The result of the check.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct History {
    /// Distinct commands requested.
    pub requested: u64,
    /// Requested commands the planner heard a final state for.
    pub resolved: u64,
    /// Requested commands with no final state heard while the mission
    /// went on (a command requested after it has a final state): lost.
    pub lost: u64,
    /// Requested commands with no final state when the mission was cut
    /// off: no command requested after them ended either, so they were
    /// still in flight, not lost.
    pub in_flight_at_end: u64,
    /// Commands reported done.
    pub done: u64,
    /// Commands reported done that the firmware never executed.
    pub done_not_executed: u64,
    /// Commands made indeterminate.
    pub indeterminate: u64,
    /// Executions logged.
    pub executions: u64,
    /// IDs executed more than once.
    pub executed_twice: u64,
}

/// Checks `commands_log` (lines `req ID KIND VALUE` and `fin ID STATE`)
/// against `executions_log` (lines `EPOCH ID SIM_MS`). Malformed lines are
/// skipped (a line cut short by a kill).
pub fn check(
    commands_log: &str,
    executions_log: &str,
    done_code: u8,
    indeterminate_code: u8,
) -> History {
    let mut requested = HashSet::new();
    // Each ID's place in the order of first requests.
    let mut order: HashMap<u64, usize> = HashMap::new();
    let mut finals: HashMap<u64, u8> = HashMap::new();
    for line in commands_log.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.as_slice() {
            ["req", id, _, _] => {
                if let Ok(id) = id.parse::<u64>() {
                    if requested.insert(id) {
                        order.insert(id, order.len());
                    }
                }
            }
            ["fin", id, state] => {
                if let (Ok(id), Ok(s)) = (id.parse::<u64>(), state.parse::<u8>()) {
                    finals.insert(id, s);
                }
            }
            _ => {}
        }
    }
    let mut executed: HashMap<u64, u32> = HashMap::new();
    let mut executions = 0;
    for line in executions_log.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if let [_, id, _] = f.as_slice() {
            if let Ok(id) = id.parse::<u64>() {
                *executed.entry(id).or_insert(0) += 1;
                executions += 1;
            }
        }
    }
    let mut h = History {
        requested: requested.len() as u64,
        executions,
        executed_twice: executed.values().filter(|&&n| n > 1).count() as u64,
        ..Default::default()
    };
    // The latest request, in request order, that has a final state.
    let last_resolved = requested
        .iter()
        .filter(|id| finals.contains_key(id))
        .filter_map(|id| order.get(id).copied())
        .max();
    for id in &requested {
        match finals.get(id) {
            Some(&s) => {
                h.resolved += 1;
                if s == done_code {
                    h.done += 1;
                    if !executed.contains_key(id) {
                        h.done_not_executed += 1;
                    }
                } else if s == indeterminate_code {
                    h.indeterminate += 1;
                }
            }
            None if last_resolved.is_some_and(|last| order[id] < last) => h.lost += 1,
            None => h.in_flight_at_end += 1,
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_lost_and_double_executions() {
        let cmds = "req 1 1 400\nreq 2 3 9000\nfin 1 3\nreq 3 1 100\nfin 3 4\nreq 4 1 1";
        let execs = "7 1 10\n7 2 20\n7 2 30\n9 3 40\ngarbage\n";
        let h = check(cmds, execs, 3, 4);
        assert_eq!(h.requested, 4);
        assert_eq!(h.resolved, 2);
        // 2 went unanswered while 3 ended; 4 was still in flight.
        assert_eq!(h.lost, 1);
        assert_eq!(h.in_flight_at_end, 1);
        assert_eq!(h.done, 1);
        assert_eq!(h.indeterminate, 1);
        assert_eq!(h.executed_twice, 1);
        assert_eq!(h.executions, 4);
        assert_eq!(h.done_not_executed, 0);
    }

    #[test]
    fn requests_after_the_last_answer_were_in_flight_not_lost() {
        // 5 and 6 were asked for again (the same ID twice) and never ended.
        let cmds = "req 5 1 400\nfin 5 3\nreq 6 1 100\nreq 7 7 1\nreq 6 1 100\n";
        let h = check(cmds, "", 3, 4);
        assert_eq!((h.requested, h.lost, h.in_flight_at_end), (3, 0, 2));
        // Nothing ended at all: nothing can be called lost.
        let h = check("req 1 1 1\nreq 2 1 1\n", "", 3, 4);
        assert_eq!((h.lost, h.in_flight_at_end), (0, 2));
    }
}
