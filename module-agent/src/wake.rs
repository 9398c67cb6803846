//! Which of its inboxes wake an agent: only what it must act on.
//!
//! An agent listens on two inboxes (in this order, [`crate::run`]): the plant's sensor frames and
//! the agents' inbox (commands, admin requests).
//! - The leader wakes on sensor frames only. Its own command lands in the agents' inbox too, and
//!   woke it once more every tick for nothing: it reads commands and admin requests on every
//!   wake-up anyway, so they wait at most one control period (before the mission, with no
//!   frames, the idle period).
//! - A follower wakes on both. Waking a commanded follower on commands only (and handling the
//!   newest frame then) was tried: 10.2-10.7 wake-ups a tick for MRFA-1 against 11.9-12.9, but
//!   p50 285-335 µs against 231-246 µs and more CPU (`mrfa bench loop`, 3 interleaved runs):
//!   a follower woken by the frame does its share of the tick while the leader computes, on the
//!   other vCPU, instead of after the command, on the critical path.

use std::time::Duration;

/// The sensor-frame inbox's bit in the wait mask.
pub const SENSORS: u32 = 1 << 0;
/// The agents' inbox's bit (commands, admin requests).
pub const AGENTS: u32 = 1 << 1;

/// One wait: the inboxes that end it (the others are drained, not waited on) and its longest
/// duration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Bits of the inboxes that wake the agent.
    pub mask: u32,
    /// Longest sleep.
    pub timeout: Duration,
}

impl Wake {
    /// The leader's mask.
    pub const LEADER: u32 = SENSORS;
    /// Every other agent's mask.
    pub const FOLLOWER: u32 = SENSORS | AGENTS;

    /// The next wait of an agent that `leads` (it has claimed) or not; `idle` is the wait when
    /// nothing arrives.
    pub fn next(leads: bool, idle: Duration) -> Self {
        Wake { mask: if leads { Self::LEADER } else { Self::FOLLOWER }, timeout: idle }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_leader_is_not_woken_by_commands_and_a_follower_is() {
        let idle = Duration::from_millis(10);
        assert_eq!(Wake::next(true, idle), Wake { mask: SENSORS, timeout: idle });
        assert_eq!(Wake::next(false, idle), Wake { mask: SENSORS | AGENTS, timeout: idle });
    }
}
