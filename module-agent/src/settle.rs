//! Back from a stall on a transport that is not causal (Zenoh: one link per pair of processes):
//! let the links drain before acting.
//!
//! An agent that did not run for a while (SIGSTOP, a long scheduling stall) finds on each link
//! what queued up there, delivered at that link's own pace. Acting on the first frames that
//! happen to arrive means acting on the past without knowing it: the resumed leader of
//! `hang-leader` handled the plant's frame 5004 before the presences and commands of its
//! successor had come in, saw no gap (5004 follows 5000 by 4 ms) and commanded once with its
//! old epoch (1 of 7 CI runs; 1 of the first 2 runs under two CPU hogs here). Over shared
//! memory this cannot happen: what was published is all visible at once.
//!
//! So after a stall the shell keeps polling, without handing anything to the core, until the
//! links look drained: the plant's stream advances by at most one tick per poll (no burst of
//! backlog), and the presences are as new as the newest frame. Then the core sees the newest
//! frame together with its peers' newest presences; its own gap rule (`Election::back_from_gap`)
//! does the rest.
//!
//! A stall is judged on the wall clock by how much longer than asked the agent's waits and
//! sleeps took (its own wake-up lateness), not by the time between wake-ups: the lockstep
//! barrier and liveliness look-ups block on purpose. A starved agent in lockstep — the plant
//! waits for it, nothing piles up — is held back only for [`SETTLE_MIN`] and its flight is
//! unchanged. A stop that lands while the agent computes rather than waits is seen when it
//! publishes: in real time, a command and setpoint whose computation took longer than
//! [`STALL_AFTER`] on the wall clock are dropped (`run.rs`), and the gap rule on the mission
//! clock applies at the next frame. Only a stop inside the publish call itself gets through
//! (the plant refuses setpoints older than the ESC timeout; fencing refuses old epochs).

use std::time::Duration;

/// A wait or sleep that overran what was asked by more than this means the process did not
/// run (a member timeout on the wall clock).
pub const STALL_AFTER: Duration = Duration::from_millis(12);
/// Poll period while settling.
pub const SETTLE_POLL: Duration = Duration::from_millis(1);
/// Shortest settle: the link threads, runnable again with the agent, must get to run.
pub const SETTLE_MIN: Duration = Duration::from_millis(5);
/// Longest settle (peers silent: nothing will come).
pub const SETTLE_MAX: Duration = Duration::from_millis(50);

/// Whether waits and sleeps that overran what they asked by `overslept` mean the process did
/// not run.
pub fn stalled(overslept: Duration) -> bool {
    overslept > STALL_AFTER
}

/// The drain after a stall.
#[derive(Debug, Clone)]
pub struct Settle {
    newest_tick: Option<u64>,
    polls: u32,
}

impl Settle {
    /// Starts with the newest frame tick in hand at the wake-up.
    pub fn new(newest_tick: Option<u64>) -> Self {
        Self { newest_tick, polls: 0 }
    }

    /// After a poll `elapsed` since the wake-up, holding the newest frame (tick, mission time)
    /// and the newest peer presence (mission time): whether the links look drained.
    pub fn poll(&mut self, elapsed: Duration, newest: Option<(u64, f64)>, newest_presence_s: Option<f64>, period_s: f64) -> bool {
        self.polls += 1;
        let advanced = match (self.newest_tick, newest) {
            (Some(before), Some((now, _))) => now.saturating_sub(before),
            (None, Some(_)) => u64::MAX, // the first frame arrived only now
            (_, None) => 0,
        };
        self.newest_tick = newest.map(|n| n.0).or(self.newest_tick);
        if elapsed >= SETTLE_MAX {
            return true;
        }
        let steady = advanced <= 1;
        let peers_level = match (newest, newest_presence_s) {
            (Some((_, frame_s)), Some(p)) => p >= frame_s - 2.0 * period_s,
            (Some(_), None) => false, // wait for a peer (or SETTLE_MAX)
            (None, _) => true,
        };
        elapsed >= SETTLE_MIN && steady && peers_level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);
    const P: f64 = 0.002;

    #[test]
    fn a_late_wake_up_is_a_stall_an_ordinary_one_is_not() {
        assert!(!stalled(Duration::ZERO), "woke when asked");
        assert!(!stalled(11 * MS), "scheduling jitter");
        assert!(stalled(13 * MS));
        assert!(stalled(290 * MS), "SIGSTOP for 300 ms during a 10 ms wait");
    }

    #[test]
    fn a_backlog_is_drained_before_the_agent_acts() {
        // Frame 5004 in hand after a 300 ms stop; the link delivers the backlog in bursts.
        let mut s = Settle::new(Some(5004));
        assert!(!s.poll(MS, Some((5150, 5.150)), Some(5.100), P), "burst");
        assert!(!s.poll(2 * MS, Some((5300, 5.300)), Some(5.290), P), "burst");
        assert!(!s.poll(3 * MS, Some((5300, 5.300)), Some(5.299), P), "steady and level, but before SETTLE_MIN");
        assert!(!s.poll(5 * MS, Some((5302, 5.302)), Some(5.301), P), "two ticks in one poll: still draining");
        assert!(s.poll(6 * MS, Some((5303, 5.303)), Some(5.302), P));
    }

    #[test]
    fn presences_behind_the_frames_keep_it_waiting_until_the_cap() {
        let mut s = Settle::new(Some(5004));
        assert!(!s.poll(10 * MS, Some((5300, 5.300)), Some(5.004), P), "the plant's link drained first");
        assert!(!s.poll(20 * MS, Some((5300, 5.300)), None, P));
        assert!(s.poll(SETTLE_MAX, Some((5300, 5.300)), Some(5.004), P), "peers silent: it goes on");
    }

    #[test]
    fn a_starved_lockstep_agent_nothing_piled_up_for_goes_on_after_the_minimum() {
        // The plant waits for its acknowledgement: no new frame, peers level with frame k.
        let mut s = Settle::new(Some(700));
        assert!(!s.poll(MS, Some((700, 0.700)), Some(0.699), P));
        assert!(s.poll(SETTLE_MIN, Some((700, 0.700)), Some(0.699), P));
    }
}
