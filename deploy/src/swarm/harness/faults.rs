//! The schedule's faults as the harness strikes and restores them: kills, hangs, restarts,
//! partitions, drops and delays, aimed at a module or at whoever leads.

use super::*;

impl Harness<'_> {
    /// The module that leads now: the live one with the highest claimed epoch.
    fn leader_now(&self) -> Option<ModuleId> {
        self.nodes.iter().filter_map(|(&id, n)| n.core.as_ref().and_then(|c| c.claimed_epoch()).map(|e| (e, id))).max().map(|(_, id)| id)
    }

    fn resolve(&self, t: Target) -> Option<ModuleId> {
        match t {
            Target::Leader => self.leader_now(),
            Target::Module(id) => Some(id),
        }
    }

    pub(super) fn strike(&mut self, i: usize) {
        let step = self.schedule.steps[i].clone();
        let all = self.ids.clone();
        let mut hit = Vec::new();
        match &step.fault {
            Fault::Kill { target, restart_after_ms } => {
                if let Some(id) = self.resolve(*target).filter(|id| self.nodes[id].core.is_some()) {
                    let n = self.nodes.get_mut(&id).expect("node");
                    *n = Node { killed_at_us: Some(self.now_us), ..Node::default() };
                    if let Some(r) = restart_after_ms {
                        self.push(self.now_us + r * 1_000, Ev::Restart(id));
                    }
                    hit.push(id);
                }
            }
            Fault::Hang { target, ms } => {
                if let Some(id) = self.resolve(*target).filter(|id| self.nodes[id].core.is_some()) {
                    let until = self.now_us.max(self.nodes[&id].hung_until_us) + ms * 1_000;
                    let n = self.nodes.get_mut(&id).expect("node");
                    n.hung_until_us = until;
                    n.wake_queued = true;
                    self.push(until, Ev::Wake(id));
                    hit.push(id);
                }
            }
            Fault::Partition { side, ms } => {
                let mut ids: Vec<ModuleId> = side.iter().filter_map(|t| self.resolve(*t)).collect();
                ids.sort_unstable();
                ids.dedup();
                self.network.partition(&ids, &all);
                self.push(self.now_us + ms * 1_000, Ev::Restore(i));
                hit = ids;
            }
            Fault::Drop { target, p, ms } => {
                if let Some(id) = self.resolve(*target) {
                    self.network.drop_around(id, &all, *p);
                    self.push(self.now_us + ms * 1_000, Ev::Restore(i));
                    hit.push(id);
                }
            }
            Fault::Delay { target, max_us, ms } => {
                if let Some(id) = self.resolve(*target) {
                    self.network.delay_around(id, &all, *max_us);
                    self.push(self.now_us + ms * 1_000, Ev::Restore(i));
                    hit.push(id);
                }
            }
        }
        let text = format!("{step} -> {hit:?}");
        self.note(0, text);
        self.resolved.insert(i, hit);
    }

    pub(super) fn restore(&mut self, i: usize) {
        let all = self.ids.clone();
        let hit = self.resolved.get(&i).cloned().unwrap_or_default();
        match &self.schedule.steps[i].fault {
            Fault::Partition { .. } => self.network.heal_partition(&hit, &all),
            Fault::Drop { .. } => hit.iter().for_each(|&id| self.network.drop_around(id, &all, 0.0)),
            Fault::Delay { .. } => hit.iter().for_each(|&id| self.network.delay_around(id, &all, 0)),
            Fault::Kill { .. } | Fault::Hang { .. } => {}
        }
        self.note(0, format!("step {i} over, {hit:?} restored"));
    }
}
