//! Lockstep over a transport that is not causal (Zenoh: one link per pair of processes).
//!
//! In lockstep the plant publishes frame k+1 once every live agent has acknowledged frame k.
//! Over shared memory that also means every agent can already read whatever its peers
//! published while handling k (their presences, the leader's command): one publish is visible
//! to all at once. Over a mesh of links it is not: the plant's frame may overtake a peer's
//! presence on another link, an agent then sees that peer ticks late in mission time, and the
//! run is no longer the in-process simulation (elections at random in a loaded lockstep flight).
//! (The leader's command needs nothing more: the plant waits for the setpoint of every member a
//! command names, so they all hold it before frame k+1.)
//!
//! An agent publishes its presence (when one is due, every
//! `presence_period`) before it acknowledges a frame. A peer that handled frame k − 1 has
//! therefore sent a presence stamped no earlier than t(k) − period before the plant could
//! publish frame k. Before handling k an agent waits until it holds such a presence of every
//! docked peer whose process is alive and whose presence is fresh (a stale one is being
//! dropped from the membership anyway) ([`LockstepBarrier::missing`]): then it sees its peers
//! as an agent on shared memory does (a peer's presence at most one cadence old, never late in
//! mission time). No frame is added: the barrier reads the presences the agent receives anyway.
//! A peer that stays silent for the guard (hung) is not waited for again until a newer presence
//! of its arrives, so a hung agent costs the others one guard, as at the plant.

use mrfa_shared::ModuleId;
use std::collections::{BTreeMap, BTreeSet};

/// Slack on mission-time comparisons (far below a tick).
const EPS_S: f64 = 1e-6;

/// The newest presence heard from each peer.
#[derive(Debug, Default)]
pub struct LockstepBarrier {
    heard_s: BTreeMap<ModuleId, f64>,
    silent: BTreeSet<ModuleId>,
}

impl LockstepBarrier {
    /// A presence of `id` stamped `t_s` (its sender's mission time) arrived.
    pub fn on_presence(&mut self, id: ModuleId, t_s: f64) {
        let heard = self.heard_s.entry(id).or_insert(t_s);
        if t_s > *heard {
            *heard = t_s;
            self.silent.remove(&id);
        }
    }

    /// The peers among `expected` whose presence of frame `t_s`'s predecessor is missing: none
    /// heard stamped at or after `t_s − period_s` (and not given up on).
    pub fn missing(&self, t_s: f64, period_s: f64, expected: impl IntoIterator<Item = ModuleId>) -> Vec<ModuleId> {
        let need_s = t_s - period_s - EPS_S;
        expected.into_iter().filter(|id| !self.silent.contains(id) && self.heard_s.get(id).is_none_or(|&h| h < need_s)).collect()
    }

    /// The guard ran out on `ids`: they are not waited for until a newer presence of theirs.
    pub fn give_up(&mut self, ids: &[ModuleId]) {
        self.silent.extend(ids.iter().copied());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: f64 = 0.002;

    #[test]
    fn waits_until_every_expected_peer_has_sent_the_presence_due_before_the_frame() {
        let mut b = LockstepBarrier::default();
        assert_eq!(b.missing(0.010, PERIOD, [1, 2, 3]), vec![1, 2, 3]);
        b.on_presence(1, 0.008); // at t(k) − period: the latest one a 2-tick cadence owes
        b.on_presence(2, 0.009);
        b.on_presence(3, 0.007); // one cadence too old
        assert_eq!(b.missing(0.010, PERIOD, [1, 2, 3]), vec![3]);
        // An older presence arriving late does not move a peer back.
        b.on_presence(2, 0.001);
        assert!(b.missing(0.010, PERIOD, [2]).is_empty());
        // Only the expected peers count (a dead process is not expected).
        assert!(b.missing(0.010, PERIOD, [1, 2]).is_empty());
    }

    #[test]
    fn a_silent_peer_is_given_up_on_until_a_newer_presence_arrives() {
        let mut b = LockstepBarrier::default();
        b.on_presence(4, 0.100);
        assert_eq!(b.missing(0.105, PERIOD, [4]), vec![4]);
        b.give_up(&[4]);
        assert!(b.missing(0.106, PERIOD, [4]).is_empty());
        assert!(b.missing(0.500, PERIOD, [4]).is_empty());
        b.on_presence(4, 0.100); // the same one again: still silent
        assert!(b.missing(0.500, PERIOD, [4]).is_empty());
        b.on_presence(4, 0.600);
        assert!(b.missing(0.601, PERIOD, [4]).is_empty());
        assert_eq!(b.missing(0.610, PERIOD, [4]), vec![4]);
    }
}
