//! What the harness's network and on-board links do with an agent's outbox: presences and
//! commands routed through the [`Network`] (faults, delays), setpoints to the plant in order.

use super::*;

impl Harness<'_> {
    /// Modules whose process the transport reports alive at `now`.
    pub(super) fn alive_at(&self, now: u64) -> Vec<ModuleId> {
        self.nodes
            .iter()
            .filter(|(_, n)| n.killed_at_us.is_none_or(|k| now < k + LIVELINESS_US) && (n.core.is_some() || n.killed_at_us.is_some()))
            .map(|(&id, _)| id)
            .collect()
    }

    /// Sends what a core produced: presences and commands over the network (to itself at
    /// once), setpoints on board to the plant.
    pub(super) fn flush(&mut self, from: ModuleId, at: u64, mut out: Outbox) {
        if let Some(p) = out.presence.take() {
            for to in self.ids.clone() {
                if to == from {
                    self.nodes.get_mut(&to).expect("node").presences.push(p);
                } else if let Some(arrive) = self.network.route(from, to, at) {
                    self.push(arrive, Ev::Presence(to, p));
                }
            }
        }
        if let Some(c) = out.command.take() {
            self.rec.commands.push(CommandRow {
                line: self.rec.commands.len() + 2,
                tick: c.tick,
                epoch: c.epoch,
                leader: c.leader_id,
                version: c.membership_version,
                members: c.members().to_vec(),
            });
            let c = Rc::new(c);
            for to in self.ids.clone() {
                if to == from {
                    self.nodes.get_mut(&to).expect("node").commands.push(c.clone());
                } else if let Some(arrive) = self.network.route(from, to, at) {
                    self.push(arrive, Ev::Command(to, c.clone()));
                }
            }
        }
        for sp in out.setpoints.drain(..) {
            // On board, in order: the ESC link is FIFO.
            let l = self.jitter(5, 40);
            let n = self.nodes.get_mut(&from).expect("node");
            n.last_setpoint_us = n.last_setpoint_us.max(at + l);
            let arrive = n.last_setpoint_us;
            self.push(arrive, Ev::Setpoint(sp));
        }
        for e in out.events.drain(..) {
            if e.is(EventKind::Elected) {
                self.rec.elections += 1;
            }
            if self.trace_on {
                let text = format!("[epoch {}] {}", e.epoch, e.text());
                self.note(from, text);
            }
        }
    }
}
