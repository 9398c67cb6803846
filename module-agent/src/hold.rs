//! Hold and fail-safe (ARCHITECTURE.md §5), as a pure policy: while commands arrive, remember
//! the recent ones; when none has come for longer than the grace, hold their average, and after
//! the hold timeout ramp down to zero.

use std::collections::VecDeque;

/// What the motor gets on a tick without a valid command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldStep {
    /// PWM to apply.
    pub u: f64,
    /// Past the hold timeout: ramping down.
    pub failsafe: bool,
    /// The tick of the last command applied.
    pub command_tick: u64,
    /// The first tick of this hold episode (announce it once).
    pub started: bool,
}

/// The hold policy's tunables (see `AgentTuning`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldTuning {
    /// How late a command may be before holding [s].
    pub grace_s: f64,
    /// Window of recent setpoints averaged while holding [s].
    pub window_s: f64,
    /// How long a hold lasts before failing safe [s].
    pub timeout_s: f64,
    /// Fail-safe ramp-down rate [PWM/s].
    pub ramp_per_s: f64,
}

/// One agent's hold state.
#[derive(Debug, Clone, Default)]
pub struct Hold {
    recent: VecDeque<(f64, f64)>,
    since_s: Option<f64>,
    last_command_tick: Option<u64>,
    last_command_s: f64,
}

impl Hold {
    /// A command for tick `tick` at mission time `t_s` gave this motor `u`.
    pub fn on_command(&mut self, tick: u64, t_s: f64, u: f64, window_s: f64) {
        self.last_command_tick = Some(self.last_command_tick.map_or(tick, |t| t.max(tick)));
        self.last_command_s = self.last_command_s.max(t_s);
        self.since_s = None;
        self.recent.push_back((t_s, u));
        while self.recent.front().is_some_and(|&(t, _)| t_s - t > window_s) {
            self.recent.pop_front();
        }
    }

    /// The tick of the newest command applied.
    pub fn last_command_tick(&self) -> Option<u64> {
        self.last_command_tick
    }

    /// Mission time of the newest command applied [s].
    pub fn last_command_s(&self) -> f64 {
        self.last_command_s
    }

    /// The ESC has timed out (the agent did not run for longer than the ESC timeout): holding
    /// the old setpoints would be a surprise, so forget them.
    pub fn forget(&mut self) {
        self.recent.clear();
        self.last_command_tick = None;
        self.since_s = None;
    }

    /// At `now_s`: what to apply if the last command is older than the grace (None: a command
    /// is recent enough, or none was ever applied).
    pub fn step(&mut self, now_s: f64, t: &HoldTuning) -> Option<HoldStep> {
        let command_tick = self.last_command_tick?;
        if now_s - self.last_command_s <= t.grace_s + 1e-9 {
            return None;
        }
        let since = *self.since_s.get_or_insert(now_s);
        let avg = if self.recent.is_empty() { 0.0 } else { self.recent.iter().map(|r| r.1).sum::<f64>() / self.recent.len() as f64 };
        let overdue = now_s - since - t.timeout_s;
        let (u, failsafe) = if overdue > 0.0 { ((avg - t.ramp_per_s * overdue).max(0.0), true) } else { (avg, false) };
        Some(HoldStep { u, failsafe, command_tick, started: since == now_s })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const T: HoldTuning = HoldTuning { grace_s: 0.003, window_s: 0.02, timeout_s: 0.3, ramp_per_s: 1.0 };

    fn commanded(until_s: f64) -> Hold {
        let mut h = Hold::default();
        let mut t = 0.0;
        let mut k = 0;
        while t <= until_s + 1e-12 {
            h.on_command(k, t, if k % 2 == 0 { 0.4 } else { 0.6 }, T.window_s);
            t += 0.001;
            k += 1;
        }
        h
    }

    #[test]
    fn nothing_to_hold_before_the_first_command_or_within_the_grace() {
        assert_eq!(Hold::default().step(1.0, &T), None);
        let mut h = commanded(1.0);
        assert_eq!(h.step(1.002, &T), None);
        assert_eq!(h.step(1.003, &T), None, "exactly the grace");
    }

    #[test]
    fn a_hold_averages_the_recent_window_and_is_announced_once() {
        let mut h = commanded(1.0);
        let first = h.step(1.004, &T).unwrap();
        assert!(first.started && !first.failsafe);
        assert_relative_eq!(first.u, 0.5, epsilon = 0.02);
        assert_eq!(first.command_tick, 1000);
        let next = h.step(1.005, &T).unwrap();
        assert!(!next.started, "one announcement per episode");
        // A command ends the episode; the next hold is a new one.
        h.on_command(1005, 1.005, 0.5, T.window_s);
        assert!(h.step(1.010, &T).unwrap().started);
    }

    #[test]
    fn past_the_hold_timeout_it_ramps_down_to_zero() {
        let mut h = commanded(1.0);
        let start = h.step(1.004, &T).unwrap().u;
        let later = h.step(1.004 + T.timeout_s + 0.1, &T).unwrap();
        assert!(later.failsafe);
        assert_relative_eq!(later.u, start - 0.1 * T.ramp_per_s, epsilon = 1e-9);
        assert_eq!(h.step(1.004 + T.timeout_s + 10.0, &T).unwrap().u, 0.0);
    }

    #[test]
    fn after_an_esc_timeout_the_old_setpoints_are_forgotten() {
        let mut h = commanded(1.0);
        h.forget();
        assert_eq!(h.step(2.0, &T), None);
        assert_eq!(h.last_command_tick(), None);
    }
}
