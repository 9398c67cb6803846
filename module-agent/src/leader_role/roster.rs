//! What the leader knows of the array at one moment ([`Roster`]) and how each docked module
//! enters its model ([`Slot`]).

use crate::{docking::predicted_output, membership::Member};
use array_coordinator::alloc::MotorHealth;
use mrfa_shared::{ModuleId, ModuleSpec};
use std::collections::{BTreeMap, BTreeSet};

/// How a docked module enters the leader's model (its key decides when to rebuild).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Slot {
    /// Live, reporting this motor health.
    Live(MotorHealth),
    /// Graceful detach accepted: mass kept, its share ramped out to its own weight (at this
    /// motor health: a degraded motor needs more PWM for it).
    Leaving(MotorHealth),
    /// Agent lost: mass kept, column replaced by the predicted output of its ESC.
    Lost,
}

/// What the agent knows of the array at one moment, as the role needs it.
#[derive(Debug, Clone, Copy)]
pub struct Roster<'a> {
    /// Mission time [s].
    pub now_s: f64,
    /// What this agent believes is docked.
    pub docked: &'a BTreeMap<ModuleId, ModuleSpec>,
    /// Docked members whose presence is fresh and whom the transport does not report dead.
    pub live: &'a [Member],
    /// Detaches accepted by the leader (share ramped out to the own weight).
    pub leaving: &'a BTreeSet<ModuleId>,
    /// Last commanded PWM per module and when it was commanded (t_s, u).
    pub last_u: &'a BTreeMap<ModuleId, (f64, f64)>,
}

impl Roster<'_> {
    fn is_leaving(&self, m: &Member) -> bool {
        m.leaving || self.leaving.contains(&m.spec.id)
    }

    /// The model slot of each docked module, ascending id.
    pub fn slots(&self) -> Vec<(ModuleSpec, Slot)> {
        let mut v = Vec::new();
        self.slots_into(&mut v);
        v
    }

    /// [`Self::slots`] into a kept buffer (the tick path allocates nothing).
    pub fn slots_into(&self, out: &mut Vec<(ModuleSpec, Slot)>) {
        out.clear();
        out.extend(self.docked.values().map(|spec| {
            let slot = match self.live.iter().find(|m| m.spec.id == spec.id) {
                Some(m) if self.is_leaving(m) => Slot::Leaving(m.health),
                Some(m) => Slot::Live(m.health),
                None if self.leaving.contains(&spec.id) => Slot::Leaving(MotorHealth::Healthy),
                None => Slot::Lost,
            };
            (*spec, slot)
        }));
    }

    /// Motor health of a slot as the allocator sees it now: a lost motor is stuck at the output
    /// its ESC is predicted to hold ([`predicted_output`]), dead once that has timed out.
    pub fn slot_health(&self, id: ModuleId, slot: Slot, esc_timeout_s: f64, motor_tau_s: f64) -> MotorHealth {
        match slot {
            Slot::Live(h) => h,
            // Driven: the allocation's share is where its out-ramp starts.
            Slot::Leaving(MotorHealth::Degraded(eta)) => MotorHealth::Degraded(eta),
            Slot::Leaving(_) => MotorHealth::Healthy,
            Slot::Lost => self
                .last_u
                .get(&id)
                .and_then(|&(t, u)| predicted_output(u, t, self.now_s, esc_timeout_s, motor_tau_s))
                .map_or(MotorHealth::Dead, MotorHealth::Stuck),
        }
    }
}
