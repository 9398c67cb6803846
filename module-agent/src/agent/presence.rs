//! Membership and liveness of one agent: the presence it announces, the presences it admits
//! (joins, refusals), and the transport's word on members whose presence is late.

use super::{AgentCore, Outbox};
use crate::{
    docking::check_join,
    membership::{Member, spec_of},
};
use mrfa_shared::{
    ModuleId,
    wire::{
        Frame, Reject,
        agent_to_all::{EventKind, Presence, presence_flags},
    },
};

impl AgentCore {
    /// The presence this agent announces now.
    pub fn presence(&mut self) -> Presence {
        let (code, value) = self.own_health.to_wire();
        let me = self.cfg.me;
        Presence {
            header: self.header(),
            id: me.id,
            kappa: me.hand.kappa(),
            motor_health: code.into(),
            cell_q: me.cell.q,
            cell_r: me.cell.r,
            leader_seen: self.leader(),
            flags: if self.me_leaving { presence_flags::LEAVING } else { 0 },
            health_value: value,
            mass_kg: self.cfg.array.params.mass_kg,
            epoch_seen: self.election.highest_epoch(),
            t_s: self.now_s,
        }
    }

    /// Handles a received presence (validated here; drops are counted). A module not docked
    /// yet joins only if its id is new and its cell free and adjacent (ARCHITECTURE.md §4); a
    /// presence contradicting a docked module's cell or handedness is refused.
    pub fn on_presence(&mut self, p: &Presence, out: &mut Outbox) {
        if let Err(r) = p.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if p.id == self.cfg.me.id {
            return;
        }
        self.peers_clock_s = self.peers_clock_s.max(p.t_s);
        if let Some(&gone) = self.departed.get(&p.id) {
            // A late presence of a module that has left (clocks of agents differ by a few
            // ticks in real time): ignored unless it is clearly newer than the departure.
            if p.t_s <= gone + 2.0 * self.cfg.tuning.member_timeout_s {
                return;
            }
            self.departed.remove(&p.id);
        }
        let spec = spec_of(p);
        let refusal = match self.docked.get(&p.id) {
            Some(known) if *known != spec => Some(format!(
                "presence of module {} at cell ({}, {}) {} contradicts the docked module {} at ({}, {}) {}: duplicate id",
                p.id, spec.cell.q, spec.cell.r, spec.hand, known.id, known.cell.q, known.cell.r, known.hand
            )),
            Some(_) => None,
            None => match check_join(&self.docked, &spec) {
                Ok(()) => {
                    self.docked.insert(spec.id, spec);
                    self.refused.remove(&spec.id);
                    None
                }
                Err(e) => Some(format!("module {} refused: {e}", p.id)),
            },
        };
        if let Some(why) = refusal {
            self.rejects.count(Reject::UnknownModule);
            if self.election.claimed().is_some() && self.refused.insert(p.id) {
                let e = self.event(EventKind::Refused, p.id as f64, &why);
                out.events.push(e);
            }
            return;
        }
        self.transport_dead.remove(&p.id);
        self.election.observe_epoch(p.epoch_seen);
        self.election.note_presence(p.id, p.epoch_seen, p.t_s);
        if let Some(gap_s) = self.membership.observe(p, self.now_s) {
            self.suspicion.observe(self.now_s, p.id, gap_s, self.suspicion_cap_s());
        }
    }

    /// The most a suspicion timeout may stretch to [s].
    fn suspicion_cap_s(&self) -> f64 {
        let t = &self.cfg.tuning;
        t.suspicion_cap_timeouts.max(1.0) * t.member_timeout_s
    }

    /// How long a silent member is still believed alive now ([`crate::suspicion`]) [s].
    pub fn suspect_s(&self) -> f64 {
        self.suspicion.timeout_s(self.now_s, self.cfg.tuning.member_timeout_s, self.suspicion_cap_s())
    }

    /// Whether the shell should ask the transport which agents are alive now: a member's
    /// presence is late (see [`AgentTuning::liveness_after_s`]).
    pub fn wants_liveness(&self) -> bool {
        let t = &self.cfg.tuning;
        if self.now_s - self.liveness_checked_s < t.liveness_every_s {
            return false;
        }
        self.late_members().next().is_some()
    }

    /// Members whose presence is late enough to ask the transport about: any member for the
    /// leader (it reallocates), only the leader for a follower (it would elect) — so one
    /// look-up per late member, not one per agent.
    pub(super) fn late_members(&self) -> impl Iterator<Item = ModuleId> + '_ {
        let me = self.cfg.me.id;
        let leading = self.election.claimed().is_some();
        let followed = self.election.fencing().leader;
        let after = self.cfg.tuning.liveness_after_s;
        self.live_members()
            .filter(move |m| m.spec.id != me && (leading || m.spec.id == followed) && self.now_s - m.last_seen_s >= after)
            .map(|m| m.spec.id)
    }

    /// The transport's answers: `alive(id)` for each late member (None: the transport cannot
    /// tell). A late member the transport reports dead is dropped at once.
    pub fn on_liveness(&mut self, alive: impl Fn(ModuleId) -> Option<bool>) {
        self.liveness_checked_s = self.now_s;
        let mut late = std::mem::take(&mut self.late_scratch);
        late.clear();
        late.extend(self.late_members());
        for &id in &late {
            if alive(id) == Some(false) {
                self.transport_dead.insert(id);
            }
        }
        self.late_scratch = late;
    }

    /// Before the mission clock runs: elect once every module of the array file has been seen
    /// (or, after `discovery_timed_out`, with whoever has been seen), and announce presence.
    pub fn on_idle(&mut self, discovery_timed_out: bool, out: &mut Outbox) {
        self.refresh_self();
        if !self.discovery_done {
            let all_seen = self.cfg.array.modules.iter().all(|m| m.id == self.cfg.me.id || self.membership.knows(m.id));
            self.discovery_done = all_seen || discovery_timed_out;
        }
        self.elect(out);
        out.presence = Some(self.presence());
    }

    pub(super) fn refresh_self(&mut self) {
        let me = Member {
            spec: self.cfg.me,
            health: self.own_health,
            last_seen_s: self.now_s,
            epoch_seen: self.election.highest_epoch(),
            leader_seen: self.leader(),
            leaving: self.me_leaving,
        };
        self.membership.observe_self(me);
    }

    /// Docked members whose presence is fresh and whom the transport does not report dead.
    pub(super) fn live_members(&self) -> impl Iterator<Item = &Member> + '_ {
        self.membership
            .live_iter(self.now_s, self.cfg.tuning.member_timeout_s)
            .filter(|m| self.docked.contains_key(&m.spec.id) && !self.transport_dead.contains(&m.spec.id))
    }

    /// Docked members believed alive: heard within the suspicion timeout, not reported dead
    /// (whom the leader allocates to; a module the machine did not schedule for 15 ms is not
    /// dropped and re-admitted, a hung one is dropped once the suspicion runs out).
    pub(super) fn believed_members(&self) -> Vec<Member> {
        let mut v = Vec::new();
        self.believed_into(&mut v);
        v
    }

    /// [`Self::believed_members`] into a kept buffer.
    pub(super) fn believed_into(&self, out: &mut Vec<Member>) {
        let suspect_s = self.suspect_s();
        out.clear();
        out.extend(self.membership.all().filter(|m| self.believed(m, suspect_s)).copied());
    }

    /// Whether `m` is docked, heard within `suspect_s` and not reported dead.
    pub(super) fn believed(&self, m: &Member, suspect_s: f64) -> bool {
        self.now_s - m.last_seen_s <= suspect_s && self.docked.contains_key(&m.spec.id) && !self.transport_dead.contains(&m.spec.id)
    }

    pub(super) fn is_leaving(&self, m: &Member) -> bool {
        m.leaving || self.leaving.contains(&m.spec.id)
    }
}
