//! Coordinator → agents.

use super::*;

/// The motor commands of one tick for the whole array.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("mrfa::ArrayCommand")]
pub struct ArrayCommand {
    /// Header (sender = leader id).
    pub header: Header,
    /// Leader's epoch.
    pub epoch: u64,
    /// Version of the membership the command was computed for.
    pub membership_version: u64,
    /// Control tick k the command answers.
    pub tick: u64,
    /// Mission time t_k [s].
    pub t_s: f64,
    /// Leader id.
    pub leader_id: u16,
    /// 1 while the array flies an emergency landing ([`Self::landing_plan`] holds it), else 0.
    pub landing: u16,
    /// Number of valid entries.
    pub count: u32,
    /// Module ids of the membership, ascending.
    pub ids: [u16; MAX_MODULES],
    /// PWM per module.
    pub u: [f64; MAX_MODULES],
    /// The leader's payload estimate (issue 16): extra mass [kg] and its first moment about
    /// the lattice origin [kg m] (x, y); zeros without the estimator. Every agent keeps the
    /// last it accepted, so that a new leader starts its estimator where the old one was.
    pub payload: [f64; 3],
    /// The emergency landing being flown (issue 16), zeros unless `landing` is 1: mission
    /// time the descent began [s], its start height [m], the yaw held [rad]. A new leader
    /// flies the same descent.
    pub landing_plan: [f64; 3],
    /// Columns ramping into or out of the allocation (issue 16), so that a new leader goes
    /// on with them; entries with `id` 0 are empty. More ramps at once than fit are not
    /// handed over (those columns take their full share at a takeover).
    pub ramps: [RampEntry; MAX_RAMPS],
}

/// How many column ramps a command hands over.
pub const MAX_RAMPS: usize = 4;

/// One column ramp of [`ArrayCommand::ramps`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("mrfa::RampEntry")]
pub struct RampEntry {
    /// Mission time the ramp began [s].
    pub since_s: f64,
    /// Module ramping (0: no entry).
    pub id: u16,
    /// 0 ramping in (0 → its share), 1 ramping out (its share → its own weight).
    pub out: u8,
    /// Padding.
    pub _pad: [u8; 5],
}

impl Default for ArrayCommand {
    fn default() -> Self {
        Self {
            header: Header::default(),
            epoch: 0,
            membership_version: 0,
            tick: 0,
            t_s: 0.0,
            leader_id: 0,
            landing: 0,
            count: 0,
            ids: [0; MAX_MODULES],
            u: [0.0; MAX_MODULES],
            payload: [0.0; 3],
            landing_plan: [0.0; 3],
            ramps: [RampEntry::default(); MAX_RAMPS],
        }
    }
}

impl ArrayCommand {
    /// The command for module `id`, if the membership names it.
    pub fn slot(&self, id: u16) -> Option<f64> {
        let n = (self.count as usize).min(MAX_MODULES);
        self.ids[..n].iter().position(|&m| m == id).map(|i| self.u[i])
    }
    /// The membership.
    pub fn members(&self) -> &[u16] {
        &self.ids[..(self.count as usize).min(MAX_MODULES)]
    }
}

impl Frame for ArrayCommand {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        self.count as usize <= MAX_MODULES
            && self.t_s.is_finite()
            && finite(&self.u[..self.count as usize])
            && finite(&self.payload)
            && finite(&self.landing_plan)
            && self.ramps.iter().all(|r| r.since_s.is_finite())
    }
    fn codes_valid(&self) -> bool {
        self.landing <= 1 && self.ramps.iter().all(|r| r.out <= 1)
    }
}
