//! Which commands the applied setpoints name that commands.csv does not hold yet.
//!
//! The invariant checker (`mrfa verify`, S3) looks up the command of every applied setpoint in
//! commands.csv. Over Zenoh frames from different senders are not ordered: a module's setpoint
//! can reach the plant before the leader's command it was computed from. During a run the
//! command arrives a moment later and is logged then; when the run stops right after such a
//! setpoint, the plant must go on draining commands until it has logged every command named,
//! or a log that is only cut short reads as a violation.

use std::collections::{BTreeSet, HashSet, VecDeque};

/// A command's identity as applied.csv and commands.csv name it: (epoch, leader, tick).
pub type CommandKey = (u64, u16, u64);

/// How many logged commands are remembered (a setpoint names one of the last few ticks').
const REMEMBERED: usize = 4096;

/// Commands named by applied setpoints, matched against the commands logged. Sized once: the
/// per-tick path does not allocate (but for a setpoint that overtook its command).
#[derive(Debug)]
pub struct CommandAudit {
    logged: HashSet<CommandKey>,
    order: VecDeque<CommandKey>,
    awaited: BTreeSet<CommandKey>,
}

impl Default for CommandAudit {
    fn default() -> Self {
        Self { logged: HashSet::with_capacity(REMEMBERED + 1), order: VecDeque::with_capacity(REMEMBERED + 1), awaited: BTreeSet::new() }
    }
}

impl CommandAudit {
    /// A command was logged.
    pub fn logged(&mut self, key: CommandKey) {
        self.awaited.remove(&key);
        if self.logged.insert(key) {
            self.order.push_back(key);
            if self.order.len() > REMEMBERED
                && let Some(old) = self.order.pop_front()
            {
                self.logged.remove(&old);
            }
        }
    }

    /// A setpoint computed from command `key` was applied (epoch 0: a hold before any command).
    pub fn applied(&mut self, key: CommandKey) {
        if key.0 != 0 && !self.logged.contains(&key) {
            self.awaited.insert(key);
        }
    }

    /// Commands named by applied setpoints and not logged yet.
    pub fn awaited(&self) -> usize {
        self.awaited.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setpoint_ahead_of_its_command_is_awaited_until_the_command_is_logged() {
        let mut a = CommandAudit::default();
        a.logged((7, 4, 10));
        a.applied((7, 4, 10));
        assert_eq!(a.awaited(), 0);
        a.applied((9, 1, 11)); // overtook its command
        a.applied((0, 0, 0)); // a hold before any command names none
        assert_eq!(a.awaited(), 1);
        a.logged((9, 1, 11));
        assert_eq!(a.awaited(), 0);
    }

    #[test]
    fn memory_is_bounded() {
        let mut a = CommandAudit::default();
        for t in 0..3 * REMEMBERED as u64 {
            a.logged((1, 1, t));
        }
        assert_eq!(a.logged.len(), REMEMBERED);
        assert_eq!(a.order.len(), REMEMBERED);
    }
}
