//! The coordinator journal: everything the coordinator role of one agent process consumed and
//! produced, tick by tick, so that `mrfa replay` can run the role again and compare
//! ([`crate::replay`]). Pure: the core appends records to a buffer; the shell writes the buffer
//! to `logs/agent-N[.K].journal` before it publishes the tick's command.
//!
//! A journal is a file of records (`mrfa_shared::codec::append_record`: a length and postcard
//! bytes): first a [`Header`] with the texts of the array, scenario and gains files the agent
//! read, then per led tick a [`Tick`] (the frame's time, the leader's own reading, the epoch,
//! the roster when it changed, the command), and a [`Entry::Reset`] whenever leadership began or
//! ended. The roster is recorded in full only when it changed, so a leader of MRFA-1 writes
//! ≈ 280 bytes a tick.

use crate::leader_role::Roster;
use array_coordinator::alloc::MotorHealth;
use mrfa_shared::{
    Cell, Hand, ModuleId, ModuleSpec,
    codec::append_record,
    wire::{
        codes::HealthCode,
        coordinator_to_agent::{ArrayCommand, MAX_RAMPS, RampEntry},
        plant_to_agent::ModuleReading,
    },
};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Version of the journal's records (a change of any record type is a bump).
pub const FORMAT: u32 = 1;

/// The first record: who wrote the journal, and the files its role was set up from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`FORMAT`].
    pub format: u32,
    /// The module whose agent wrote it.
    pub module_id: ModuleId,
    /// Array instance name.
    pub instance: String,
    /// Build id of the agent binary.
    pub build_id: String,
    /// The array file as the agent read it.
    pub array_toml: String,
    /// The scenario file as the agent read it.
    pub scenario_toml: String,
    /// The gains file as the agent read it.
    pub gains_toml: String,
}

/// One module's identity as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpecRow {
    /// Id.
    pub id: ModuleId,
    /// Lattice cell (axial q, r).
    pub cell: [i32; 2],
    /// κ (1 ccw, 2 cw).
    pub kappa: u8,
}

impl SpecRow {
    fn of(s: &ModuleSpec) -> Self {
        Self { id: s.id, cell: [s.cell.q, s.cell.r], kappa: s.hand.kappa() }
    }
    /// The module spec (an unknown κ is an error naming it).
    pub fn spec(&self) -> Result<ModuleSpec, String> {
        let hand = Hand::from_kappa(self.kappa).ok_or_else(|| format!("module {}: kappa {} is neither 1 nor 2", self.id, self.kappa))?;
        Ok(ModuleSpec { id: self.id, cell: Cell::new(self.cell[0], self.cell[1]), hand })
    }
}

/// A live member as the role sees it: identity, motor health, leaving flag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LiveRow {
    /// Identity.
    pub spec: SpecRow,
    /// Health code (`wire::codes::HealthCode`).
    pub health: u8,
    /// The health's value (stuck output, degradation factor; 0 otherwise).
    pub health_value: f64,
    /// Its presence says it is leaving.
    pub leaving: bool,
}

/// Health as recorded: code and value, exactly (no clamping).
pub fn health_code(h: MotorHealth) -> (u8, f64) {
    let (code, value) = h.to_wire();
    (code.into(), value)
}

/// The health a recorded code and value stand for.
pub fn health_of(code: u8, value: f64) -> Result<MotorHealth, String> {
    HealthCode::try_from(code).map(|c| MotorHealth::from_wire(c, value)).map_err(|e| e.to_string())
}

/// The role's roster ([`Roster`]), as recorded: the docked modules, the live members, the
/// accepted detaches and the last commanded PWM of each docked module that is not live (what
/// a lost motor's predicted output is computed from).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RosterSnapshot {
    /// Docked, ascending id.
    pub docked: Vec<SpecRow>,
    /// Live members, in the agent's order.
    pub live: Vec<LiveRow>,
    /// Accepted detaches, ascending.
    pub leaving: Vec<ModuleId>,
    /// (id, commanded at [s], PWM) of the docked modules not live.
    pub last_u: Vec<(ModuleId, f64, f64)>,
}

impl RosterSnapshot {
    /// Refills from `roster` (reusing its vectors).
    fn fill(&mut self, roster: &Roster) {
        self.docked.clear();
        self.docked.extend(roster.docked.values().map(SpecRow::of));
        self.live.clear();
        self.live.extend(roster.live.iter().map(|m| {
            let (health, health_value) = health_code(m.health);
            LiveRow { spec: SpecRow::of(&m.spec), health, health_value, leaving: m.leaving }
        }));
        self.leaving.clear();
        self.leaving.extend(roster.leaving.iter().copied());
        self.last_u.clear();
        let live = &roster.live;
        self.last_u.extend(
            roster
                .docked
                .keys()
                .filter(|id| !live.iter().any(|m| m.spec.id == **id))
                .filter_map(|id| roster.last_u.get(id).map(|&(t, u)| (*id, t, u))),
        );
    }
}

/// The flight state a role with no model yet takes over from the last accepted command
/// (`LeaderRole::inherit`): payload estimate, landing, column ramps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Inheritance {
    /// `ArrayCommand::payload`.
    pub payload: [f64; 3],
    /// `ArrayCommand::landing`.
    pub landing: u16,
    /// `ArrayCommand::landing_plan`.
    pub landing_plan: [f64; 3],
    /// `ArrayCommand::ramps`.
    pub ramps: [RampEntry; MAX_RAMPS],
}

impl Inheritance {
    /// A command carrying it (for `LeaderRole::inherit`).
    pub fn command(&self) -> ArrayCommand {
        ArrayCommand {
            payload: self.payload,
            landing: self.landing,
            landing_plan: self.landing_plan,
            ramps: self.ramps,
            ..Default::default()
        }
    }
}

/// A command's content (no header: sequence numbers are the shell's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commanded<'a> {
    /// Epoch.
    pub epoch: u64,
    /// Membership version.
    pub membership_version: u64,
    /// Tick.
    pub tick: u64,
    /// Mission time [s].
    pub t_s: f64,
    /// Leader.
    pub leader_id: ModuleId,
    /// Members.
    pub ids: Cow<'a, [ModuleId]>,
    /// PWM per member.
    pub u: Cow<'a, [f64]>,
    /// Payload estimate.
    pub payload: [f64; 3],
    /// Landing flag and plan.
    pub landing: u16,
    /// Landing plan.
    pub landing_plan: [f64; 3],
    /// Ramps.
    pub ramps: [RampEntry; MAX_RAMPS],
}

impl<'a> Commanded<'a> {
    /// A view of `c`.
    pub fn of(c: &'a ArrayCommand) -> Self {
        let n = c.members().len();
        Self {
            epoch: c.epoch,
            membership_version: c.membership_version,
            tick: c.tick,
            t_s: c.t_s,
            leader_id: c.leader_id,
            ids: Cow::Borrowed(&c.ids[..n]),
            u: Cow::Borrowed(&c.u[..n]),
            payload: c.payload,
            landing: c.landing,
            landing_plan: c.landing_plan,
            ramps: c.ramps,
        }
    }
}

/// One tick the role ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tick<'a> {
    /// The agent's mission time [s].
    pub now_s: f64,
    /// The claimed epoch.
    pub epoch: u64,
    /// The frame's tick.
    pub tick: u64,
    /// The frame's mission time [s].
    pub t_s: f64,
    /// The leader's own reading in the frame (None: the frame had none).
    pub reading: Option<ModuleReading>,
    /// Present when the role had no model before this tick: what it inherited.
    pub inherited: Option<Inheritance>,
    /// Present when the roster changed since the previous tick recorded (and at the first).
    pub roster: Option<Cow<'a, RosterSnapshot>>,
    /// What the role returned.
    pub command: Option<Commanded<'a>>,
}

/// A record of the journal.
// A tick is built on the stack to be serialized at once; boxing it would allocate each tick.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry<'a> {
    /// The first record.
    Header(Header),
    /// Leadership began or ended: the role starts afresh (`LeaderRole::reset`).
    Reset {
        /// As `LeaderRole::reset`.
        forget_members: bool,
    },
    /// A tick of the role.
    Tick(Tick<'a>),
}

/// The core's journal writer: records go to a buffer the shell empties ([`Self::take`]).
#[derive(Debug)]
pub struct RoleJournal {
    buf: Vec<u8>,
    last: Option<RosterSnapshot>,
    scratch: RosterSnapshot,
}

impl RoleJournal {
    /// A journal that starts with `header`.
    pub fn new(header: &Header) -> Self {
        let mut buf = Vec::with_capacity(16 * 1024);
        append_record(&mut buf, &Entry::Header(header.clone()));
        Self { buf, last: None, scratch: RosterSnapshot::default() }
    }

    /// Leadership began or ended.
    pub fn reset(&mut self, forget_members: bool) {
        append_record(&mut self.buf, &Entry::Reset { forget_members });
    }

    /// A tick of the role: its inputs (`inherited`: when it had no model yet) and its command.
    pub fn tick(
        &mut self,
        roster: &Roster,
        inherited: Option<Inheritance>,
        epoch: u64,
        frame: (u64, f64, Option<&ModuleReading>),
        command: Option<&ArrayCommand>,
    ) {
        self.scratch.fill(roster);
        let changed = self.last.as_ref() != Some(&self.scratch);
        if changed {
            match self.last.as_mut() {
                Some(last) => std::mem::swap(last, &mut self.scratch),
                None => self.last = Some(self.scratch.clone()),
            }
        }
        let entry = Entry::Tick(Tick {
            now_s: roster.now_s,
            epoch,
            tick: frame.0,
            t_s: frame.1,
            reading: frame.2.copied(),
            inherited,
            roster: changed.then(|| Cow::Borrowed(self.last.as_ref().expect("set above"))),
            command: command.map(Commanded::of),
        });
        append_record(&mut self.buf, &entry);
    }

    /// The records written since the last call (the shell writes them out), leaving the buffer
    /// empty with its capacity.
    pub fn take(&mut self, write: impl FnOnce(&[u8]) -> std::io::Result<()>) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let r = write(&self.buf);
        self.buf.clear();
        r
    }
}
