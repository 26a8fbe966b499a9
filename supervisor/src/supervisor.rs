//! The supervisor proper: children, their restart state, heartbeat
//! deadlines, recovery times and the service table.

use std::process::{Child, Command};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use nix::sys::signal::Signal;
use tankerino_ipc_types::{FixedText, ServiceEntry, ServiceRunState, ServiceTable};

use crate::policy::{restarted_with, Decision, RestartPolicy, RestartState, RestartType, Strategy};
use crate::process::{describe_exit, remove_dead_nodes, signal, spawn_child, wait_for_exit};

/// The last exit of a child killed for missing its heartbeat deadline.
const HUNG: &str = "missed heartbeat deadline";

/// How to run one child.
pub struct ChildSpec {
    /// Service name.
    pub name: String,
    /// Builds the command that starts it (called for every start).
    pub command: Box<dyn Fn() -> Command>,
    /// Its restart policy.
    pub policy: RestartPolicy,
    /// Whether it is restarted after a normal exit too.
    pub restart: RestartType,
    /// Whether it depends on the child before it (restarted with it under
    /// [`Strategy::RestForOne`]).
    pub depends_on_previous: bool,
}

/// Something the supervisor did or saw.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SupervisorEvent {
    /// A child started.
    Started {
        /// Service name.
        name: String,
        /// Its process ID.
        pid: u32,
        /// Whether this is a restart.
        restart: bool,
    },
    /// A child died.
    Exited {
        /// Service name.
        name: String,
        /// How, e.g. "killed by SIGKILL".
        how: String,
    },
    /// A child missed its heartbeat deadline and was killed.
    Hung {
        /// Service name.
        name: String,
    },
    /// A child died too often and counts as failing.
    Failing {
        /// Service name.
        name: String,
    },
    /// A restarted child sent its first heartbeat.
    Recovered {
        /// Service name.
        name: String,
        /// Time from its death to that heartbeat.
        after: Duration,
    },
    /// A child could not be started.
    SpawnFailed {
        /// Service name.
        name: String,
        /// What the operating system said.
        error: String,
    },
}

/// Heartbeat supervision settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Deadlines {
    /// A running child that sent no heartbeat for this long is hung.
    pub heartbeat: Duration,
    /// Time a freshly started child gets before its first heartbeat counts.
    pub startup_grace: Duration,
}

impl Default for Deadlines {
    fn default() -> Self {
        Self {
            heartbeat: Duration::from_millis(1_500),
            startup_grace: Duration::from_secs(5),
        }
    }
}

struct Slot {
    spec: ChildSpec,
    child: Option<Child>,
    started: Option<Instant>,
    last_beat: Option<Instant>,
    died_at: Option<Instant>,
    restart_at: Option<u64>,
    restarts: u32,
    failing: bool,
    last_exit: String,
    /// Killed because the child before it died (rest_for_one): its own
    /// death is not its failure.
    taken_down: bool,
    history: RestartState,
    /// Silence not held against it: how late the supervisor itself ran
    /// since the child's last beat (at most one heartbeat deadline).
    forgiven: Duration,
}

/// Starts, watches and restarts a group of children.
pub struct Supervisor {
    slots: Vec<Slot>,
    strategy: Strategy,
    deadlines: Deadlines,
    iox: Config,
    epoch: Instant,
    recoveries: Vec<Duration>,
    /// When the last [`Supervisor::poll`] said it would next be due.
    expected: Option<Instant>,
}

/// A poll later than this after the deadline it was due for means the
/// supervisor itself was kept from running (the machine stalled): the
/// children's silence for that long is not theirs, and is forgiven.
pub const LATE_POLL: Duration = Duration::from_millis(250);

impl Supervisor {
    /// A supervisor of `specs`, in start order, under `strategy`; `iox` is
    /// the iceoryx2 configuration whose dead nodes it cleans up.
    pub fn new(
        specs: Vec<ChildSpec>,
        strategy: Strategy,
        deadlines: Deadlines,
        iox: Config,
    ) -> Self {
        let slots = specs
            .into_iter()
            .map(|spec| Slot {
                spec,
                child: None,
                started: None,
                last_beat: None,
                died_at: None,
                restart_at: Some(0),
                restarts: 0,
                failing: false,
                last_exit: String::new(),
                taken_down: false,
                forgiven: Duration::ZERO,
                history: RestartState::default(),
            })
            .collect();
        Self {
            slots,
            strategy,
            deadlines,
            iox,
            epoch: Instant::now(),
            recoveries: Vec::new(),
            expected: None,
        }
    }

    fn ms_at(&self, now: Instant) -> u64 {
        now.saturating_duration_since(self.epoch).as_millis() as u64
    }

    /// Records a heartbeat, at `now`, of the child named `name` from
    /// process `pid`.
    pub fn heartbeat(&mut self, name: &str, pid: u32, now: Instant) -> Option<SupervisorEvent> {
        let slot = self.slots.iter_mut().find(|s| s.spec.name == name)?;
        if slot.child.as_ref().map(std::process::Child::id) != Some(pid) {
            return None; // a beat from a process that is gone
        }
        slot.last_beat = Some(now);
        slot.forgiven = Duration::ZERO;
        self.expected = self.next_deadline();
        let slot = self.slots.iter_mut().find(|s| s.spec.name == name)?;
        let died = slot.died_at.take()?;
        let after = now.saturating_duration_since(died);
        self.recoveries.push(after);
        Some(SupervisorEvent::Recovered {
            name: slot.spec.name.clone(),
            after,
        })
    }

    /// Times from a death to the restarted child's first heartbeat.
    pub fn recoveries(&self) -> &[Duration] {
        &self.recoveries
    }

    /// The next time [`Supervisor::poll`] has something to do by itself: a
    /// restart that is due, a heartbeat deadline, a failing child's
    /// healthy time. `None` when only a child's exit or heartbeat can
    /// change anything. A child's exit is not in it: the shell wakes for
    /// that (SIGCHLD) and polls.
    pub fn next_deadline(&self) -> Option<Instant> {
        let at = |ms: u64| self.epoch + Duration::from_millis(ms);
        self.slots
            .iter()
            .filter_map(|s| match (&s.child, s.started) {
                (None, _) => s.restart_at.map(at),
                (Some(_), Some(started)) => {
                    let hung = (s.last_exit != HUNG).then(|| {
                        let silent_since = s.last_beat.unwrap_or(started) + s.forgiven;
                        (started + s.forgiven + self.deadlines.startup_grace)
                            .max(silent_since + self.deadlines.heartbeat)
                    });
                    let healthy = s
                        .failing
                        .then(|| started + Duration::from_millis(s.spec.policy.healthy_after_ms));
                    hung.into_iter().chain(healthy).min()
                }
                (Some(_), None) => None,
            })
            .min()
    }

    /// Reaps children that died, kills hung ones, decides restarts and
    /// starts those that are due, at `now`. Call it when a child exited
    /// (SIGCHLD), when a heartbeat came, and at [`Supervisor::next_deadline`].
    pub fn poll(&mut self, at: Instant) -> Vec<SupervisorEvent> {
        let mut events = Vec::new();
        let now = self.ms_at(at);
        self.forgive_own_lateness(at);
        self.kill_hung(at, &mut events);
        let mut deaths = Vec::new();
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let Some(child) = slot.child.as_mut() else {
                continue;
            };
            match child.try_wait() {
                Ok(Some(status)) => {
                    let how = if slot.last_exit == HUNG {
                        format!("{}, {}", slot.last_exit, describe_exit(status))
                    } else {
                        describe_exit(status)
                    };
                    slot.child = None;
                    slot.started = None;
                    slot.last_beat = None;
                    slot.died_at.get_or_insert(at);
                    slot.last_exit = how.clone();
                    events.push(SupervisorEvent::Exited {
                        name: slot.spec.name.clone(),
                        how,
                    });
                    deaths.push((i, !status.success()));
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(service = %slot.spec.name, "cannot wait for child: {e}"),
            }
        }
        if !deaths.is_empty() {
            // A dead process leaves its iceoryx2 node behind; clean it up
            // before the service starts again.
            remove_dead_nodes(&self.iox);
        }
        let depends: Vec<bool> = self
            .slots
            .iter()
            .map(|s| s.spec.depends_on_previous)
            .collect();
        for (i, abnormal) in deaths {
            if std::mem::take(&mut self.slots[i].taken_down) {
                // Restarted along with the child it depends on.
                continue;
            }
            let slot = &mut self.slots[i];
            let decision = slot
                .history
                .ended(&slot.spec.policy, slot.spec.restart, abnormal, now);
            let at = match decision {
                Decision::Stay => None,
                Decision::RestartAt(t) => Some(t),
                Decision::Failing(t) => {
                    if !slot.failing {
                        slot.failing = true;
                        events.push(SupervisorEvent::Failing {
                            name: slot.spec.name.clone(),
                        });
                    }
                    Some(t)
                }
            };
            slot.restart_at = at;
            for j in restarted_with(self.strategy, i, &depends)
                .into_iter()
                .skip(1)
            {
                let dep = &mut self.slots[j];
                dep.restart_at = at.map(|t| t.max(dep.restart_at.unwrap_or(0)));
                if let Some(c) = &dep.child {
                    dep.taken_down = true;
                    let _ = signal(c.id(), Signal::SIGKILL);
                }
            }
        }
        self.start_due(now, at, &mut events);
        // A failing child that has run healthy for a while is no longer failing.
        for slot in &mut self.slots {
            if slot.failing
                && slot.started.is_some_and(|s| {
                    at.saturating_duration_since(s)
                        >= Duration::from_millis(slot.spec.policy.healthy_after_ms)
                })
            {
                slot.failing = false;
            }
        }
        self.expected = self.next_deadline();
        events
    }

    /// When this poll comes more than [`LATE_POLL`] after the deadline the
    /// last one was due for, forgives every child that much silence and
    /// half a deadline more to beat again (up to one heartbeat deadline in
    /// all until its next beat): a supervisor that could not run cannot
    /// tell a hung child from one whose beats could not run either, and a
    /// child that is really hung is still killed, one deadline later at
    /// most.
    fn forgive_own_lateness(&mut self, at: Instant) {
        let Some(expected) = self.expected else {
            return;
        };
        let late = at.saturating_duration_since(expected);
        if late <= LATE_POLL {
            return;
        }
        tracing::warn!(
            late_ms = late.as_millis() as u64,
            "supervisor ran late; heartbeat deadlines moved on"
        );
        // The lateness, and half a deadline more for the children, which
        // could not run either, to beat again.
        let most = self.deadlines.heartbeat;
        let forgive = late + most / 2;
        for slot in self.slots.iter_mut().filter(|s| s.child.is_some()) {
            slot.forgiven = (slot.forgiven + forgive).min(most);
        }
    }

    fn kill_hung(&mut self, now: Instant, events: &mut Vec<SupervisorEvent>) {
        let depends: Vec<bool> = self
            .slots
            .iter()
            .map(|s| s.spec.depends_on_previous)
            .collect();
        for i in 0..self.slots.len() {
            let slot = &mut self.slots[i];
            let (Some(child), Some(started)) = (&slot.child, slot.started) else {
                continue;
            };
            let silent_since = slot.last_beat.unwrap_or(started) + slot.forgiven;
            let past_grace = now.saturating_duration_since(started + slot.forgiven)
                >= self.deadlines.startup_grace;
            if past_grace
                && now.saturating_duration_since(silent_since) >= self.deadlines.heartbeat
                && slot.last_exit != HUNG
            {
                let _ = signal(child.id(), Signal::SIGKILL);
                slot.last_exit = HUNG.into();
                events.push(SupervisorEvent::Hung {
                    name: slot.spec.name.clone(),
                });
                // What restarts with it is taken down now, as its death
                // would take it down: whichever exit is reaped first, a
                // dependent starts once, after what it depends on.
                for j in restarted_with(self.strategy, i, &depends)
                    .into_iter()
                    .skip(1)
                {
                    let dep = &mut self.slots[j];
                    if let Some(c) = &dep.child {
                        dep.taken_down = true;
                        let _ = signal(c.id(), Signal::SIGKILL);
                    }
                }
            }
        }
    }

    fn start_due(&mut self, now: u64, at: Instant, events: &mut Vec<SupervisorEvent>) {
        for i in 0..self.slots.len() {
            let slot = &self.slots[i];
            if slot.child.is_some() || slot.restart_at.is_none_or(|t| t > now) {
                continue;
            }
            // Under rest_for_one a dependent starts only after what it depends on.
            if slot.spec.depends_on_previous && i > 0 && self.slots[i - 1].child.is_none() {
                continue;
            }
            let slot = &mut self.slots[i];
            let restart = !slot.last_exit.is_empty();
            match spawn_child((slot.spec.command)()) {
                Ok(child) => {
                    let pid = child.id();
                    slot.child = Some(child);
                    slot.started = Some(at);
                    slot.last_beat = None;
                    slot.forgiven = Duration::ZERO;
                    slot.restart_at = None;
                    slot.history.started(now);
                    if restart {
                        slot.restarts += 1;
                    }
                    events.push(SupervisorEvent::Started {
                        name: slot.spec.name.clone(),
                        pid,
                        restart,
                    });
                }
                Err(e) => {
                    slot.restart_at = Some(now + slot.spec.policy.max_backoff_ms);
                    events.push(SupervisorEvent::SpawnFailed {
                        name: slot.spec.name.clone(),
                        error: e.to_string(),
                    });
                }
            }
        }
    }

    /// The process ID of a running child.
    pub fn pid_of(&self, name: &str) -> Option<u32> {
        self.slots
            .iter()
            .find(|s| s.spec.name == name)
            .and_then(|s| s.child.as_ref().map(std::process::Child::id))
    }

    /// Sends `sig` to a running child; false when it is not running.
    pub fn signal(&self, name: &str, sig: Signal) -> bool {
        self.pid_of(name)
            .is_some_and(|pid| signal(pid, sig).is_ok())
    }

    /// Whether any child counts as failing.
    pub fn any_failing(&self) -> bool {
        self.slots.iter().any(|s| s.failing)
    }

    /// Restarts per child, in start order.
    pub fn restarts(&self) -> Vec<(String, u32)> {
        self.slots
            .iter()
            .map(|s| (s.spec.name.clone(), s.restarts))
            .collect()
    }

    /// The service table, as published for the web gateway and `tankerino status`.
    pub fn table(&self, safe_stopped: bool) -> ServiceTable {
        let mut t = ServiceTable::default();
        for (e, s) in t.entries.iter_mut().zip(&self.slots) {
            let state = if s.child.is_some() {
                ServiceRunState::Running
            } else if s.failing {
                ServiceRunState::Failed
            } else if s.restart_at.is_some() && !s.last_exit.is_empty() {
                ServiceRunState::Restarting
            } else {
                ServiceRunState::Stopped
            };
            *e = ServiceEntry {
                name: FixedText::new(&s.spec.name),
                state: state as u8,
                pid: s.child.as_ref().map_or(0, std::process::Child::id),
                uptime_ms: s.started.map_or(0, |t| t.elapsed().as_millis() as u64),
                restarts: s.restarts,
                last_exit: FixedText::new(&s.last_exit),
            };
        }
        t.count = self.slots.len().min(t.entries.len()) as u32;
        t.safe_stopped = safe_stopped;
        t
    }

    /// Stops every child: SIGTERM in reverse start order, SIGKILL for any
    /// still running after `grace`, then reaps them all and removes their
    /// iceoryx2 leftovers. Returns the children that had to be killed.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<String> {
        for slot in self.slots.iter_mut().rev() {
            slot.restart_at = None;
            if let Some(c) = &slot.child {
                let _ = signal(c.id(), Signal::SIGTERM);
            }
        }
        let deadline = Instant::now() + grace;
        let mut killed = Vec::new();
        loop {
            let mut running = Vec::new();
            for slot in &mut self.slots {
                if let Some(c) = slot.child.as_mut() {
                    match c.try_wait() {
                        Ok(Some(status)) => {
                            slot.last_exit = describe_exit(status);
                            slot.child = None;
                        }
                        _ => running.push(c.id()),
                    }
                }
            }
            if running.is_empty() {
                break;
            }
            if Instant::now() >= deadline {
                for slot in &mut self.slots {
                    if let Some(mut c) = slot.child.take() {
                        let _ = c.kill();
                        let _ = c.wait();
                        killed.push(slot.spec.name.clone());
                    }
                }
                break;
            }
            wait_for_exit(&running, deadline.saturating_duration_since(Instant::now()));
        }
        remove_dead_nodes(&self.iox);
        killed
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        for slot in &mut self.slots {
            if let Some(mut c) = slot.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, script: &'static str, depends_on_previous: bool) -> ChildSpec {
        ChildSpec {
            name: name.into(),
            command: Box::new(move || {
                let mut c = Command::new("sh");
                c.arg("-c").arg(script);
                c
            }),
            policy: RestartPolicy {
                base_backoff_ms: 10,
                max_backoff_ms: 50,
                ..Default::default()
            },
            restart: RestartType::Permanent,
            depends_on_previous,
        }
    }

    /// Polls at the test's clock, moving it on by `step` after each poll,
    /// until `done` holds for the events so far. The children are real
    /// processes: when nothing is due on the test's clock within the step
    /// and no restart is pending, only a child's exit can move things on,
    /// and that is waited for on the children's pidfds (bounded); every
    /// deadline is judged by the test's clock alone.
    fn poll_until(
        s: &mut Supervisor,
        clock: &mut Instant,
        step: Duration,
        done: impl Fn(&Supervisor, &[SupervisorEvent]) -> bool,
    ) -> Vec<SupervisorEvent> {
        let give_up = Instant::now() + Duration::from_secs(60);
        let mut all = Vec::new();
        loop {
            all.extend(s.poll(*clock));
            if done(s, &all) {
                return all;
            }
            assert!(Instant::now() < give_up, "gave up waiting: {all:?}");
            let due = s.next_deadline().is_some_and(|d| d <= *clock + step);
            let pids: Vec<u32> = s
                .slots
                .iter()
                .filter_map(|slot| slot.child.as_ref().map(Child::id))
                .collect();
            if !due && pids.len() == s.slots.len() {
                wait_for_exit(&pids, give_up.saturating_duration_since(Instant::now()));
            }
            *clock += step;
        }
    }

    fn iox(tag: &str) -> Config {
        tankerino_ipc_types::config_for_instance(Some(&format!("svt{tag}{}", std::process::id())))
            .unwrap()
    }

    #[test]
    fn a_child_that_exits_is_restarted_and_one_that_crashes_at_start_fails() {
        let mut s = Supervisor::new(
            vec![
                spec("steady", "sleep 30", false),
                spec("crasher", "exit 3", false),
            ],
            Strategy::OneForOne,
            Deadlines {
                heartbeat: Duration::from_secs(60),
                startup_grace: Duration::from_secs(60),
            },
            iox("a"),
        );
        let mut clock = Instant::now();
        let failing = SupervisorEvent::Failing {
            name: "crasher".into(),
        };
        poll_until(&mut s, &mut clock, Duration::from_millis(20), |_, e| {
            e.contains(&failing)
        });
        assert!(s.any_failing());
        let t = s.table(true);
        assert_eq!(
            ServiceRunState::from_u8(t.entries[0].state),
            ServiceRunState::Running
        );
        assert_eq!(t.entries[0].restarts, 0);
        assert!(t.entries[1].restarts >= 5);
        assert_eq!(t.entries[1].last_exit.as_str(), "exited with code 3");
        assert!(s.shutdown(Duration::from_secs(2)).is_empty());
    }

    /// A supervisor of one child (300 ms deadline, 200 ms grace) that
    /// beat once past its grace; the deadline that beat sets.
    fn one_child_that_beat(tag: &str) -> (Supervisor, Instant) {
        let mut s = Supervisor::new(
            vec![spec("child", "sleep 30", false)],
            Strategy::OneForOne,
            Deadlines {
                heartbeat: Duration::from_millis(300),
                startup_grace: Duration::from_millis(200),
            },
            iox(tag),
        );
        let mut clock = Instant::now();
        poll_until(&mut s, &mut clock, Duration::ZERO, |s, _| {
            s.pid_of("child").is_some()
        });
        let pid = s.pid_of("child").unwrap();
        clock += Duration::from_millis(250);
        assert_eq!(s.heartbeat("child", pid, clock), None);
        let due = s.next_deadline().unwrap();
        assert_eq!(due, clock + Duration::from_millis(300));
        (s, due)
    }

    fn hung(events: &[SupervisorEvent]) -> bool {
        events
            .iter()
            .any(|e| matches!(e, SupervisorEvent::Hung { .. }))
    }

    #[test]
    fn a_supervisor_that_ran_late_forgives_the_silence_once_and_then_kills() {
        let (mut s, due) = one_child_that_beat("c");
        // The supervisor itself ran 280 ms late (the machine stalled): the
        // child's silence is forgiven, with time to beat again.
        let late = due + Duration::from_millis(280);
        assert!(!hung(&s.poll(late)), "killed for the supervisor's stall");
        let moved = s.next_deadline().unwrap();
        assert_eq!(moved, due + Duration::from_millis(300));
        // On time at the moved deadline, the silence is the child's own.
        assert!(hung(&s.poll(moved)), "a silent child is still killed");
        s.shutdown(Duration::from_secs(2));
    }

    #[test]
    fn a_supervisor_on_time_kills_at_the_deadline() {
        let (mut s, due) = one_child_that_beat("d");
        // 200 ms late is within LATE_POLL: no forgiveness.
        let events = s.poll(due + Duration::from_millis(200));
        assert!(hung(&events), "{events:?}");
        s.shutdown(Duration::from_secs(2));
    }

    #[test]
    fn rest_for_one_restarts_the_dependent_and_a_silent_child_is_killed() {
        let mut s = Supervisor::new(
            vec![
                spec("base", "sleep 30", false),
                spec("dependent", "sleep 30", true),
            ],
            Strategy::RestForOne,
            Deadlines {
                heartbeat: Duration::from_millis(300),
                startup_grace: Duration::from_millis(200),
            },
            iox("b"),
        );
        // The clock stands still while the children start and die: no
        // deadline passes.
        let mut clock = Instant::now();
        let still = Duration::ZERO;
        let both_up = |s: &Supervisor, _: &[SupervisorEvent]| {
            s.pid_of("base").is_some() && s.pid_of("dependent").is_some()
        };
        poll_until(&mut s, &mut clock, still, both_up);
        assert_eq!(s.next_deadline(), Some(clock + Duration::from_millis(300)));
        let dependent = s.pid_of("dependent").unwrap();
        assert!(s.signal("base", Signal::SIGKILL));
        poll_until(&mut s, &mut clock, still, |s, _| {
            s.restarts()[1].1 == 1 && both_up(s, &[])
        });
        assert_ne!(
            s.pid_of("dependent"),
            Some(dependent),
            "dependent restarted with base"
        );
        assert_eq!(s.restarts()[0].1, 1);
        // Nobody beats: past the grace and the deadline both are killed as
        // hung, and started again after their backoff (the clock moves on
        // by the base backoff a poll; they are up the poll their restart
        // is due, long before another deadline).
        clock += Duration::from_millis(1_000);
        let events = poll_until(&mut s, &mut clock, Duration::from_millis(10), |s, e| {
            e.iter()
                .filter(|e| matches!(e, SupervisorEvent::Hung { .. }))
                .count()
                == 2
                && s.restarts().iter().all(|(_, n)| *n == 2)
                && both_up(s, e)
        });
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, SupervisorEvent::Failing { .. })),
            "{events:?}"
        );
        // A child that beats is left alone, and its first beat after a
        // restart is a recovery.
        let pid = s.pid_of("base").unwrap();
        assert!(matches!(
            s.heartbeat("base", pid, clock),
            Some(SupervisorEvent::Recovered { .. })
        ));
        assert_eq!(s.heartbeat("base", pid, clock), None);
        assert_eq!(s.heartbeat("base", pid + 100_000, clock), None);
        s.shutdown(Duration::from_secs(2));
    }
}
