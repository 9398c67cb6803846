//! Seeded fault schedules for the swarm harness: from one seed, which transport the array flies
//! on (a causal one like iceoryx2 on one host, or a network like Zenoh across computers) and
//! which kills, restarts, hangs, partitions, drops and delays strike it when.
//!
//! Every schedule leaves the array flyable by construction: at every instant the modules that
//! are neither killed, hung nor cut off form a strict majority of the docked ones and at least
//! four (so one side may lead, ARCHITECTURE.md §3), and at most one partition is open at a time.
//! What breaks beyond that is a finding, not bad luck.

use mrfa_shared::{ModuleId, rng::Rng};
use serde::Serialize;
use std::fmt;

/// Whom a fault strikes: a module, or whichever module leads when it strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Target {
    /// The module that leads at that moment (highest claimed epoch).
    Leader,
    /// A module by id.
    Module(ModuleId),
}

/// One fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Fault {
    /// SIGKILL of the agent; restarted as a fresh process after `restart_after_ms`, if any.
    Kill {
        /// Whose agent.
        target: Target,
        /// Restart delay [ms].
        restart_after_ms: Option<u64>,
    },
    /// SIGSTOP of the agent for `ms`: frames and presences queue, its motor's ESC times out.
    Hang {
        /// Whose agent.
        target: Target,
        /// How long [ms].
        ms: u64,
    },
    /// The links between `side` and the other modules are cut for `ms`.
    Partition {
        /// One side (the smaller).
        side: Vec<Target>,
        /// How long [ms].
        ms: u64,
    },
    /// Frames to and from `target` are lost with probability `p` for `ms`.
    Drop {
        /// Whose links.
        target: Target,
        /// Loss probability.
        p: f64,
        /// How long [ms].
        ms: u64,
    },
    /// Frames to and from `target` take up to `max_us` longer for `ms` (they reorder).
    Delay {
        /// Whose links.
        target: Target,
        /// Extra delay bound [µs].
        max_us: u64,
        /// How long [ms].
        ms: u64,
    },
}

/// A fault at a mission time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// Mission time [ms].
    pub at_ms: u64,
    /// What.
    pub fault: Fault,
}

/// The links the agents talk over.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Links {
    /// One host, shared memory: every frame arrives at once and in order; no link faults.
    Causal,
    /// A network: each frame takes a latency in this range [µs] (so frames reorder) and the
    /// schedule may cut, drop and delay.
    Network {
        /// Least latency [µs].
        min_us: u64,
        /// Largest latency [µs].
        max_us: u64,
    },
}

/// Everything one seed decides.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Schedule {
    /// The seed.
    pub seed: u64,
    /// The links.
    pub links: Links,
    /// The faults, by time.
    pub steps: Vec<Step>,
}

/// Faults start in this window of mission time [ms]...
const FIRST_MS: u64 = 100;
const LAST_MS: u64 = 900;
/// ...and last at most this long [ms] (so every link heals and every agent resumes by 1.3 s).
const LONGEST_MS: u64 = 400;

impl Schedule {
    /// The schedule of `seed` for an array of `ids` (ascending).
    pub fn generate(seed: u64, ids: &[ModuleId]) -> Self {
        let mut rng = Rng::new(seed, 0x5c4e);
        let links = if rng.uniform() < 0.3 {
            Links::Causal
        } else {
            let min_us = 20 + below(&mut rng, 200);
            Links::Network { min_us, max_us: min_us + below(&mut rng, 800) }
        };
        let n = ids.len();
        let wanted = 1 + below(&mut rng, 4) as usize;
        let mut steps: Vec<Step> = Vec::new();
        let mut tries = 0;
        while steps.len() < wanted && tries < 50 {
            tries += 1;
            let at_ms = FIRST_MS + below(&mut rng, LAST_MS - FIRST_MS + 1);
            let pick =
                |rng: &mut Rng| if rng.uniform() < 0.4 { Target::Leader } else { Target::Module(ids[below(rng, n as u64) as usize]) };
            let ms = 5 + below(&mut rng, LONGEST_MS - 4);
            let target = pick(&mut rng);
            let roll = rng.uniform();
            let fault = match links {
                Links::Causal if roll < 0.4 => kill(&mut rng, target),
                Links::Causal => Fault::Hang { target, ms },
                Links::Network { .. } if roll < 0.2 => kill(&mut rng, target),
                Links::Network { .. } if roll < 0.4 => Fault::Hang { target, ms },
                Links::Network { .. } if roll < 0.65 => {
                    // A minority side: at most (n − 1) / 2 modules, the leader among them or not.
                    let size = 1 + below(&mut rng, ((n - 1) / 2) as u64) as usize;
                    let mut side = if rng.uniform() < 0.5 { vec![Target::Leader] } else { Vec::new() };
                    while side.len() < size {
                        let t = Target::Module(ids[below(&mut rng, n as u64) as usize]);
                        if !side.contains(&t) {
                            side.push(t);
                        }
                    }
                    Fault::Partition { side, ms }
                }
                Links::Network { .. } if roll < 0.85 => Fault::Drop { target, p: 0.2 + 0.8 * rng.uniform(), ms },
                Links::Network { .. } => Fault::Delay { target, max_us: 1_000 + below(&mut rng, 14_000), ms },
            };
            let step = Step { at_ms, fault };
            if flyable(&steps, &step, n) {
                steps.push(step);
            }
        }
        steps.sort_by_key(|s| s.at_ms);
        Self { seed, links, steps }
    }
}

fn kill(rng: &mut Rng, target: Target) -> Fault {
    let restart_after_ms = (rng.uniform() < 0.5).then(|| 20 + below(rng, 300));
    Fault::Kill { target, restart_after_ms }
}

/// Uniform in 0..n.
fn below(rng: &mut Rng, n: u64) -> u64 {
    if n <= 1 { 0 } else { rng.next_u64() % n }
}

/// How many modules `s` takes out of the leading side from `at_ms` to when, at most (a target
/// counted as a distinct module: the worst case), and whether it is a partition.
fn footprint(s: &Step) -> (usize, u64, bool) {
    match &s.fault {
        Fault::Kill { restart_after_ms, .. } => (1, restart_after_ms.map_or(u64::MAX, |r| s.at_ms + r + LONGEST_MS), false),
        Fault::Hang { ms, .. } => (1, s.at_ms + ms + LONGEST_MS, false),
        Fault::Partition { side, ms } => (side.len(), s.at_ms + ms + LONGEST_MS, true),
        // A lossy or slow module may drop out of the membership like a cut one.
        Fault::Drop { ms, .. } | Fault::Delay { ms, .. } => (1, s.at_ms + ms + LONGEST_MS, false),
    }
}

/// `next` keeps at least a strict majority of `n` (and four) on the leading side at every
/// instant, and no two partitions overlap. Windows are widened by the longest fault so that a
/// restarted or resumed agent has time to rejoin before it counts as back.
fn flyable(steps: &[Step], next: &Step, n: usize) -> bool {
    let (out, until, partition) = footprint(next);
    let overlapping: Vec<_> =
        steps.iter().map(footprint_at).filter(|&(at, (_, end, _))| at < until && next.at_ms < end).map(|(_, f)| f).collect();
    if partition && overlapping.iter().any(|f| f.2) {
        return false;
    }
    let down = out + overlapping.iter().map(|f| f.0).sum::<usize>();
    let up = n.saturating_sub(down);
    2 * up > n && up >= 4
}

fn footprint_at(s: &Step) -> (u64, (usize, u64, bool)) {
    (s.at_ms, footprint(s))
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Target::Leader => write!(f, "leader"),
            Target::Module(id) => write!(f, "#{id}"),
        }
    }
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "t = {:4} ms: ", self.at_ms)?;
        match &self.fault {
            Fault::Kill { target, restart_after_ms: Some(r) } => write!(f, "kill {target}, restart {r} ms later"),
            Fault::Kill { target, restart_after_ms: None } => write!(f, "kill {target}"),
            Fault::Hang { target, ms } => write!(f, "hang {target} for {ms} ms"),
            Fault::Partition { side, ms } => {
                let side: Vec<String> = side.iter().map(|t| t.to_string()).collect();
                write!(f, "cut {{{}}} off for {ms} ms", side.join(", "))
            }
            Fault::Drop { target, p, ms } => write!(f, "lose {:.0} % of {target}'s frames for {ms} ms", p * 100.0),
            Fault::Delay { target, max_us, ms } => write!(f, "delay {target}'s frames by up to {:.1} ms for {ms} ms", *max_us as f64 / 1e3),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_always_gives_the_same_schedule() {
        let ids: Vec<ModuleId> = (1..=6).collect();
        for seed in 0..50 {
            assert_eq!(Schedule::generate(seed, &ids), Schedule::generate(seed, &ids));
        }
        assert_ne!(Schedule::generate(1, &ids), Schedule::generate(2, &ids));
    }

    #[test]
    fn schedules_keep_a_leading_majority_and_cover_every_fault() {
        let ids: Vec<ModuleId> = (1..=6).collect();
        let mut kinds = std::collections::HashSet::new();
        for seed in 0..500 {
            let s = Schedule::generate(seed, &ids);
            assert!(!s.steps.is_empty(), "seed {seed}: no fault");
            assert!(s.steps.windows(2).all(|w| w[0].at_ms <= w[1].at_ms));
            for step in &s.steps {
                if s.links == Links::Causal {
                    assert!(matches!(step.fault, Fault::Kill { .. } | Fault::Hang { .. }), "seed {seed}: {step} on shared memory");
                }
                kinds.insert(std::mem::discriminant(&step.fault));
            }
            for t in 0..2_000 {
                let active: Vec<_> =
                    s.steps.iter().map(footprint_at).filter(|&(at, (_, end, _))| at <= t && t < end).map(|(_, f)| f).collect();
                let up = 6 - active.iter().map(|f| f.0).sum::<usize>().min(6);
                assert!(2 * up > 6 && up >= 4, "seed {seed}: {up} of 6 up at {t} ms");
                assert!(active.iter().filter(|f| f.2).count() <= 1, "seed {seed}: two partitions at {t} ms");
            }
            let kills = s.steps.iter().filter(|s| matches!(s.fault, Fault::Kill { restart_after_ms: None, .. })).count();
            assert!(kills <= 2, "seed {seed}: {kills} permanent kills of 6");
        }
        assert_eq!(kinds.len(), 5, "every kind of fault occurs");
    }

    #[test]
    fn a_second_partition_or_a_lost_majority_is_refused() {
        let cut = |at_ms, k: u16| Step { at_ms, fault: Fault::Partition { side: (1..=k).map(Target::Module).collect(), ms: 100 } };
        assert!(flyable(&[], &cut(100, 2), 6));
        assert!(!flyable(&[], &cut(100, 3), 6), "3 | 3 leaves no majority");
        assert!(!flyable(&[cut(100, 1)], &cut(150, 1), 6), "two partitions at once");
        let hang = Step { at_ms: 120, fault: Fault::Hang { target: Target::Leader, ms: 50 } };
        assert!(!flyable(&[cut(100, 2)], &hang, 6), "2 cut off and 1 hung leave 3 of 6");
        assert!(flyable(&[cut(100, 2)], &hang, 19));
    }
}
