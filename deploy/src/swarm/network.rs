//! The harness's network between agents, in the manner of raft-rs's `harness::Network`: it
//! decides the fate of every agent-to-agent frame (presences, commands) — lost, or delivered
//! after a latency — from one seeded random source. Links are directed; a cut, a drop
//! probability or an extra delay applies to one direction, and the helpers set both.
//!
//! Each directed link is FIFO, as a Zenoh session over TCP is: a delayed frame holds back the
//! ones behind it, and frames of different senders interleave in any order.
//!
//! What is not a network link is never faulted here: a module's own IMU and ESC (the plant's
//! frames and the module's setpoints) are wired on board, and an agent hears its own frames.

use mrfa_shared::{ModuleId, rng::Rng};
use std::collections::{BTreeMap, BTreeSet};

/// Faults of the agent-to-agent links and the latency of every frame.
#[derive(Debug, Clone)]
pub struct Network {
    rng: Rng,
    /// Latency of every frame [µs]: uniform in this range (unequal latencies reorder frames).
    latency_us: (u64, u64),
    cut: BTreeSet<(ModuleId, ModuleId)>,
    drop: BTreeMap<(ModuleId, ModuleId), f64>,
    extra_delay_us: BTreeMap<(ModuleId, ModuleId), u64>,
    /// Arrival time of the last frame on each link [µs] (FIFO).
    last_arrival_us: BTreeMap<(ModuleId, ModuleId), u64>,
}

impl Network {
    /// A healthy network whose frames take `latency_us` (a range) to arrive.
    pub fn new(seed: u64, latency_us: (u64, u64)) -> Self {
        Self {
            rng: Rng::new(seed, 0x4e37),
            latency_us: (latency_us.0, latency_us.1.max(latency_us.0)),
            cut: BTreeSet::new(),
            drop: BTreeMap::new(),
            extra_delay_us: BTreeMap::new(),
            last_arrival_us: BTreeMap::new(),
        }
    }

    /// Cuts the link between `a` and `b` (both directions).
    pub fn cut(&mut self, a: ModuleId, b: ModuleId) {
        self.cut.insert((a, b));
        self.cut.insert((b, a));
    }

    /// Restores the link between `a` and `b` (both directions).
    pub fn heal(&mut self, a: ModuleId, b: ModuleId) {
        self.cut.remove(&(a, b));
        self.cut.remove(&(b, a));
    }

    /// Cuts every link between `side` and the rest of `all`.
    pub fn partition(&mut self, side: &[ModuleId], all: &[ModuleId]) {
        for &a in side {
            for &b in all.iter().filter(|b| !side.contains(b)) {
                self.cut(a, b);
            }
        }
    }

    /// Restores every link between `side` and the rest of `all`.
    pub fn heal_partition(&mut self, side: &[ModuleId], all: &[ModuleId]) {
        for &a in side {
            for &b in all.iter().filter(|b| !side.contains(b)) {
                self.heal(a, b);
            }
        }
    }

    /// Cuts `id` off from every other module of `all`.
    pub fn isolate(&mut self, id: ModuleId, all: &[ModuleId]) {
        self.partition(&[id], all);
    }

    /// Loses frames from `from` to `to` with probability `p` (0 restores the link).
    pub fn drop(&mut self, from: ModuleId, to: ModuleId, p: f64) {
        if p > 0.0 {
            self.drop.insert((from, to), p.min(1.0));
        } else {
            self.drop.remove(&(from, to));
        }
    }

    /// Delays frames from `from` to `to` by up to `max_us` more (uniform; 0 restores the link).
    pub fn delay(&mut self, from: ModuleId, to: ModuleId, max_us: u64) {
        if max_us > 0 {
            self.extra_delay_us.insert((from, to), max_us);
        } else {
            self.extra_delay_us.remove(&(from, to));
        }
    }

    /// Loses frames to and from `id` (every other module of `all`) with probability `p`.
    pub fn drop_around(&mut self, id: ModuleId, all: &[ModuleId], p: f64) {
        for &b in all.iter().filter(|&&b| b != id) {
            self.drop(id, b, p);
            self.drop(b, id, p);
        }
    }

    /// Delays frames to and from `id` (every other module of `all`) by up to `max_us` more.
    pub fn delay_around(&mut self, id: ModuleId, all: &[ModuleId], max_us: u64) {
        for &b in all.iter().filter(|&&b| b != id) {
            self.delay(id, b, max_us);
            self.delay(b, id, max_us);
        }
    }

    /// Heals every cut, drop and delay.
    pub fn recover(&mut self) {
        self.cut.clear();
        self.drop.clear();
        self.extra_delay_us.clear();
    }

    /// Whether any link is faulted.
    pub fn is_faulted(&self) -> bool {
        !(self.cut.is_empty() && self.drop.is_empty() && self.extra_delay_us.is_empty())
    }

    /// The fate of one frame sent at `now_us` from `from` to `to`: when it arrives [µs], or
    /// `None` when it is lost. A frame to oneself arrives at once.
    pub fn route(&mut self, from: ModuleId, to: ModuleId, now_us: u64) -> Option<u64> {
        if from == to {
            return Some(now_us);
        }
        if self.cut.contains(&(from, to)) {
            return None;
        }
        if let Some(&p) = self.drop.get(&(from, to))
            && self.rng.uniform() < p
        {
            return None;
        }
        let (lo, hi) = self.latency_us;
        let mut latency = lo + self.below(hi - lo + 1);
        if let Some(&max) = self.extra_delay_us.get(&(from, to)) {
            latency += self.below(max + 1);
        }
        let last = self.last_arrival_us.entry((from, to)).or_insert(0);
        *last = (*last).max(now_us + latency);
        Some(*last)
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: u64) -> u64 {
        if n <= 1 { 0 } else { self.rng.next_u64() % n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [ModuleId; 6] = [1, 2, 3, 4, 5, 6];

    #[test]
    fn a_healthy_network_delivers_within_its_latency() {
        let mut n = Network::new(1, (50, 300));
        for t in 0..1000 {
            let l = n.route(1, 2, t * 1_000).expect("delivered") - t * 1_000;
            assert!((50..=300).contains(&l), "{l}");
        }
        assert_eq!(n.route(3, 3, 7), Some(7), "a frame to oneself is immediate");
        assert!(!n.is_faulted());
    }

    #[test]
    fn a_partition_cuts_across_and_only_across_until_healed() {
        let mut n = Network::new(1, (0, 0));
        n.partition(&[1, 2], &ALL);
        assert_eq!(n.route(1, 2, 0), Some(0), "inside one side");
        assert_eq!(n.route(5, 6, 0), Some(0), "inside the other");
        for (a, b) in [(1, 3), (3, 1), (2, 6), (6, 2)] {
            assert_eq!(n.route(a, b, 0), None, "{a} -> {b}");
        }
        n.heal_partition(&[1, 2], &ALL);
        assert_eq!(n.route(1, 3, 0), Some(0));
        assert!(!n.is_faulted());
        n.isolate(4, &ALL);
        assert!((1..=6).filter(|&b| b != 4).all(|b| n.route(4, b, 0).is_none() && n.route(b, 4, 0).is_none()));
        n.recover();
        assert_eq!(n.route(4, 1, 0), Some(0));
    }

    #[test]
    fn drops_follow_their_probability_in_one_direction() {
        let mut n = Network::new(7, (0, 0));
        n.drop(1, 2, 0.3);
        let lost = (0..10_000).filter(|_| n.route(1, 2, 0).is_none()).count();
        assert!((2_700..3_300).contains(&lost), "{lost} of 10 000 lost at p = 0.3");
        assert!((0..100).all(|_| n.route(2, 1, 0).is_some()), "the other direction is intact");
        n.drop(1, 2, 0.0);
        assert!(!n.is_faulted());
        n.drop_around(3, &ALL, 1.0);
        assert!(ALL.iter().filter(|&&b| b != 3).all(|&b| n.route(3, b, 0).is_none() && n.route(b, 3, 0).is_none()));
        assert_eq!(n.route(1, 2, 0), Some(0), "other links intact");
        n.drop_around(3, &ALL, 0.0);
        assert!(!n.is_faulted());
    }

    #[test]
    fn a_delay_holds_back_its_link_and_lets_other_senders_overtake() {
        let mut n = Network::new(3, (100, 100));
        n.delay(1, 2, 5_000);
        let arrivals: Vec<u64> = (0..1000).map(|t| n.route(1, 2, t * 100).unwrap()).collect();
        assert!(arrivals.windows(2).all(|w| w[0] <= w[1]), "one link is FIFO");
        assert!(arrivals.iter().enumerate().all(|(t, &a)| a >= t as u64 * 100 + 100));
        assert!(arrivals.iter().enumerate().any(|(t, &a)| a > t as u64 * 100 + 2_000), "delayed");
        let slow = n.route(1, 2, 100_000).unwrap();
        let fast = n.route(3, 2, 100_000).unwrap();
        assert!(fast < slow, "another sender's frame overtakes the delayed one: {fast} < {slow}");
    }

    #[test]
    fn the_same_seed_gives_the_same_fates() {
        let fates = |seed| {
            let mut n = Network::new(seed, (10, 900));
            n.drop(1, 2, 0.5);
            (0..100).map(|t| n.route(1, 2, t)).collect::<Vec<_>>()
        };
        assert_eq!(fates(42), fates(42));
        assert_ne!(fates(42), fates(43));
    }
}
