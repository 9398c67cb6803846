//! Membership view from everyone's presence, on the mission clock (pure).

use array_coordinator::alloc::MotorHealth;
use mrfa_shared::{
    Cell, Hand, ModuleId, ModuleSpec,
    wire::agent_to_all::{HealthCode, Presence, presence_flags},
};
use std::collections::BTreeMap;

/// What this agent knows of one module.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Member {
    /// Identity.
    pub spec: ModuleSpec,
    /// Motor health it reports.
    pub health: MotorHealth,
    /// Mission time its newest presence was sent (its stamp, no later than the receiver's
    /// clock) [s]. The stamp, not the arrival: a presence delayed in the network arrives but was
    /// sent long ago, and a leader behind 14 ms links looked live forever while its commands
    /// came too late to use (the swarm harness, `mrfa sim --swarm --seed 6590`).
    pub last_seen_s: f64,
    /// Highest epoch it has seen.
    pub epoch_seen: u64,
    /// Leader it follows.
    pub leader_seen: ModuleId,
    /// Leaving (graceful detach accepted): not a leader candidate.
    pub leaving: bool,
}

/// The identity a presence announces (a checked presence: its κ is 1 or 2).
pub fn spec_of(p: &Presence) -> ModuleSpec {
    let hand = Hand::from_kappa(p.kappa).unwrap_or(Hand::Ccw);
    ModuleSpec { id: p.id, cell: Cell::new(p.cell_q, p.cell_r), hand }
}

/// Decodes a presence's health fields.
pub fn health_of(p: &Presence) -> MotorHealth {
    // A checked presence's code is defined; its value is bounded here (a stuck PWM into
    // [0, 1]; an η outside (0, 1] is no degradation the allocator can use).
    match HealthCode::try_from(p.motor_health).map(|c| MotorHealth::from_wire(c, p.health_value)) {
        Ok(MotorHealth::Stuck(u)) => MotorHealth::Stuck(u.clamp(0.0, 1.0)),
        Ok(MotorHealth::Degraded(eta)) if !(eta > 0.0 && eta <= 1.0) => MotorHealth::Healthy,
        Ok(h) => h,
        Err(_) => MotorHealth::Healthy,
    }
}

/// The membership view.
#[derive(Debug, Clone, Default)]
pub struct Membership {
    members: BTreeMap<ModuleId, Member>,
}

impl Membership {
    /// Records a presence received at mission time `now_s` (an older one than the newest
    /// recorded, overtaken on another route, changes nothing). Returns the gap between its
    /// previous stamp and this newer one: how long the member did not send (did not run, or
    /// its presences were lost). Not the time since the previous arrival: a backlog drained
    /// after this agent's own absence comes at one instant with regular stamps.
    pub fn observe(&mut self, p: &Presence, now_s: f64) -> Option<f64> {
        let previous_s = self.members.get(&p.id).map(|m| m.last_seen_s);
        if previous_s.is_some_and(|s| s > p.t_s) {
            return None;
        }
        let spec = spec_of(p);
        let leaving = p.flags & presence_flags::LEAVING != 0;
        self.members.insert(
            p.id,
            Member {
                spec,
                health: health_of(p),
                last_seen_s: p.t_s.min(now_s),
                epoch_seen: p.epoch_seen,
                leader_seen: p.leader_seen,
                leaving,
            },
        );
        previous_s.filter(|&s| p.t_s > s).map(|s| p.t_s - s)
    }

    /// Records this agent itself (always live to itself).
    pub fn observe_self(&mut self, me: Member) {
        self.members.insert(me.spec.id, me);
    }

    /// The member `id`, if known.
    pub fn get(&self, id: ModuleId) -> Option<&Member> {
        self.members.get(&id)
    }

    /// Members whose presence is fresher than `timeout_s` at `now_s`, ascending id.
    pub fn live(&self, now_s: f64, timeout_s: f64) -> Vec<Member> {
        self.live_iter(now_s, timeout_s).copied().collect()
    }

    /// [`Self::live`] without a vector (the tick path allocates nothing).
    pub fn live_iter(&self, now_s: f64, timeout_s: f64) -> impl Iterator<Item = &Member> + '_ {
        self.members.values().filter(move |m| now_s - m.last_seen_s <= timeout_s)
    }

    /// Everyone ever seen.
    pub fn all(&self) -> impl Iterator<Item = &Member> {
        self.members.values()
    }

    /// Forgets a module (it left).
    pub fn forget(&mut self, id: ModuleId) {
        self.members.remove(&id);
    }

    /// Whether `id` is known.
    pub fn knows(&self, id: ModuleId) -> bool {
        self.members.contains_key(&id)
    }
}
