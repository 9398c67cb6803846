//! Election of the origin module and epoch fencing (ARCHITECTURE.md §3), as pure functions.

use mrfa_shared::{ModuleId, lattice::most_central};

use crate::membership::Member;

/// The most central live module (ties: lowest id).
pub fn choose_leader(live: &[Member]) -> Option<ModuleId> {
    let cells: Vec<_> = live.iter().map(|m| m.spec.cell).collect();
    let ids: Vec<_> = live.iter().map(|m| m.spec.id).collect();
    most_central(&cells, &ids).map(|i| ids[i])
}

/// Which commands an agent may apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fencing {
    /// Highest accepted epoch.
    pub epoch: u64,
    /// Leader of that epoch.
    pub leader: ModuleId,
}

impl Fencing {
    /// A command of (`epoch`, `leader`) is admissible when its epoch is newer, or equal with a
    /// leader id no higher than the one accepted (two claimants of one epoch: the lower id wins).
    pub fn admits(&self, epoch: u64, leader: ModuleId) -> bool {
        epoch > self.epoch || (epoch == self.epoch && (self.leader == 0 || leader <= self.leader))
    }

    /// Records an accepted command; returns true if the epoch or leader changed.
    pub fn accept(&mut self, epoch: u64, leader: ModuleId) -> bool {
        let changed = (epoch, leader) != (self.epoch, self.leader);
        self.epoch = epoch;
        self.leader = leader;
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fencing_never_goes_back_and_ties_go_to_the_lower_id() {
        let mut f = Fencing::default();
        assert!(f.admits(1, 4));
        f.accept(1, 4);
        assert!(!f.admits(0, 1), "older epoch");
        assert!(f.admits(1, 4) && f.admits(1, 2), "same epoch, same or lower leader");
        assert!(!f.admits(1, 5), "same epoch, higher leader");
        assert!(f.admits(2, 9));
    }
}
