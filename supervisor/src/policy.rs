//! When to restart a child that died, as Erlang/OTP decides it: a restart
//! type per child (permanent, transient), a group strategy (one_for_one,
//! or rest_for_one for a child that depends on the one before it),
//! exponential backoff with a cap, and a restart intensity (at most
//! `max_restarts` in `window_ms`). Decided from timestamps given as values.

use std::collections::VecDeque;

/// Restart settings of one child.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RestartPolicy {
    /// Delay before the first restart after a death, ms.
    pub base_backoff_ms: u64,
    /// Largest delay, ms.
    pub max_backoff_ms: u64,
    /// Restarts allowed within `window_ms` before the child counts as failing.
    pub max_restarts: u32,
    /// The intensity window, ms.
    pub window_ms: u64,
    /// A child that ran this long is healthy again: its backoff resets, ms.
    pub healthy_after_ms: u64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            base_backoff_ms: 100,
            max_backoff_ms: 5_000,
            max_restarts: 5,
            window_ms: 30_000,
            healthy_after_ms: 10_000,
        }
    }
}

/// Whether a child is restarted after it ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestartType {
    /// Always restarted.
    Permanent,
    /// Restarted only when it ended abnormally (a signal or a non-zero code).
    Transient,
}

/// How the death of one child affects the others.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Strategy {
    /// Only the child that died is restarted.
    OneForOne,
    /// The child that died and every later child that depends on it are
    /// restarted, in start order.
    RestForOne,
}

/// The children restarted together when child `died` of `depends_on_previous.len()`
/// children dies: itself, and under [`Strategy::RestForOne`] the unbroken
/// run of later children that each depend on the one before.
pub fn restarted_with(strategy: Strategy, died: usize, depends_on_previous: &[bool]) -> Vec<usize> {
    let mut out = vec![died];
    if strategy == Strategy::RestForOne {
        let mut i = died + 1;
        while i < depends_on_previous.len() && depends_on_previous[i] {
            out.push(i);
            i += 1;
        }
    }
    out
}

/// What to do about a child that died.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Leave it stopped (a transient child that ended normally).
    Stay,
    /// Start it again at this time (ms).
    RestartAt(u64),
    /// It died too often: it is failing. It is still retried at the capped
    /// backoff, at this time (ms), while the robot is kept stopped.
    Failing(u64),
}

/// The restart history of one child.
#[derive(Clone, Debug, Default)]
pub struct RestartState {
    deaths: VecDeque<u64>,
    consecutive: u32,
    started_at: Option<u64>,
}

impl RestartState {
    /// Records that the child started at `now`.
    pub fn started(&mut self, now: u64) {
        self.started_at = Some(now);
    }

    /// Records that the child ended at `now` (`abnormal` when by a signal
    /// or a non-zero code) and decides what follows.
    pub fn ended(
        &mut self,
        policy: &RestartPolicy,
        restart: RestartType,
        abnormal: bool,
        now: u64,
    ) -> Decision {
        if restart == RestartType::Transient && !abnormal {
            self.started_at = None;
            return Decision::Stay;
        }
        self.died(policy, now)
    }

    /// Records that the child died at `now` and decides what follows.
    pub fn died(&mut self, policy: &RestartPolicy, now: u64) -> Decision {
        if self
            .started_at
            .is_some_and(|s| now.saturating_sub(s) >= policy.healthy_after_ms)
        {
            self.consecutive = 0;
        }
        self.started_at = None;
        self.deaths.push_back(now);
        while self
            .deaths
            .front()
            .is_some_and(|&t| t + policy.window_ms < now)
        {
            self.deaths.pop_front();
        }
        // The first restart is immediate (a single crash costs only the
        // start-up time); after that the delay doubles from the base.
        let delay = match self.consecutive {
            0 => 0,
            n => (policy.base_backoff_ms << (n - 1).min(20)).min(policy.max_backoff_ms),
        };
        self.consecutive += 1;
        if self.deaths.len() as u32 > policy.max_restarts {
            Decision::Failing(now + policy.max_backoff_ms)
        } else {
            Decision::RestartAt(now + delay)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_cap_and_resets_when_healthy() {
        let p = RestartPolicy {
            max_restarts: 100,
            ..Default::default()
        };
        let mut s = RestartState::default();
        let mut t = 0;
        let mut delays = vec![];
        for _ in 0..8 {
            s.started(t);
            t += 10;
            match s.died(&p, t) {
                Decision::RestartAt(at) => delays.push(at - t),
                d => panic!("{d:?}"),
            }
        }
        assert_eq!(delays, [0, 100, 200, 400, 800, 1600, 3200, 5000]);
        s.started(t);
        t += 20_000;
        assert_eq!(s.died(&p, t), Decision::RestartAt(t));
    }

    #[test]
    fn transient_children_stay_down_after_a_normal_exit() {
        let p = RestartPolicy::default();
        let mut s = RestartState::default();
        s.started(0);
        assert_eq!(
            s.ended(&p, RestartType::Transient, false, 10),
            Decision::Stay
        );
        s.started(20);
        assert_eq!(
            s.ended(&p, RestartType::Transient, true, 30),
            Decision::RestartAt(30)
        );
        s.started(200);
        assert!(matches!(
            s.ended(&p, RestartType::Permanent, false, 210),
            Decision::RestartAt(_)
        ));
    }

    #[test]
    fn rest_for_one_takes_the_dependent_chain_along() {
        let deps = [false, true, true, false, true];
        assert_eq!(restarted_with(Strategy::OneForOne, 0, &deps), [0]);
        assert_eq!(restarted_with(Strategy::RestForOne, 0, &deps), [0, 1, 2]);
        assert_eq!(restarted_with(Strategy::RestForOne, 1, &deps), [1, 2]);
        assert_eq!(restarted_with(Strategy::RestForOne, 2, &deps), [2]);
        assert_eq!(restarted_with(Strategy::RestForOne, 3, &deps), [3, 4]);
    }

    #[test]
    fn intensity_past_the_limit_is_failing() {
        let p = RestartPolicy::default();
        let mut s = RestartState::default();
        for i in 0..5 {
            s.started(i * 100);
            assert!(matches!(s.died(&p, i * 100 + 50), Decision::RestartAt(_)));
        }
        s.started(600);
        assert_eq!(s.died(&p, 650), Decision::Failing(650 + p.max_backoff_ms));
        // Long after the window, restarts are allowed again.
        s.started(100_000);
        assert!(matches!(s.died(&p, 100_050), Decision::RestartAt(_)));
    }
}
