//! Deterministic replay of one agent's coordinator role from its journal ([`crate::journal`]):
//! a fresh [`LeaderRole`] is given the recorded inputs of every tick the agent led — its own
//! sensor reading, the roster (membership and health), the epoch, the state it inherited, each
//! reset — and its commands are compared with the recorded ones. Unchanged, the replay is
//! bit-identical; with other gains or another control law it says where and by how much the
//! commands differ. Pure: records in, a comparison out.

use crate::{
    journal::{Commanded, Entry, FORMAT, Header, RosterSnapshot, health_of},
    leader_role::{LeaderRole, RoleSetup, Roster},
    membership::Member,
};
use array_coordinator::control::gains::GainSet;
use mrfa_shared::{
    ModuleId, ModuleSpec,
    array::ArrayConfig,
    codec::{decode_record, split_records},
    scenario::{ControllerKind, Scenario},
    wire::coordinator_to_agent::ArrayCommand,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// What a replay may change.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Gains in place of the recorded ones.
    pub gains: Option<GainSet>,
    /// Control law in place of the scenario's.
    pub controller: Option<ControllerKind>,
}

/// A journal as read from a file.
#[derive(Debug, Clone)]
pub struct Journal {
    /// Its header.
    pub header: Header,
    /// Every record after the header.
    pub entries: Vec<Entry<'static>>,
    /// Bytes at the end that do not make a whole record (the agent was killed mid-write).
    pub cut_bytes: usize,
}

/// Reads a journal; `file` names it in errors (a record that does not decode is an error
/// naming its byte offset; an incomplete last record is not, it is counted).
pub fn read(bytes: &[u8], file: &str) -> Result<Journal, String> {
    let (records, cut_bytes) = split_records(bytes);
    let mut entries = Vec::with_capacity(records.len());
    for (offset, record) in records {
        let entry: Entry = decode_record("journal record", record).map_err(|e| format!("{file}: byte {offset}: {e}"))?;
        entries.push(entry.into_owned());
    }
    let header = match entries.first() {
        Some(Entry::Header(h)) => h.clone(),
        Some(_) => return Err(format!("{file}: the first record is not a header")),
        None => return Err(format!("{file}: no header (empty or cut within its first record)")),
    };
    if header.format != FORMAT {
        return Err(format!("{file}: journal format {} (this build reads {FORMAT})", header.format));
    }
    entries.remove(0);
    Ok(Journal { header, entries, cut_bytes })
}

impl Entry<'_> {
    fn into_owned(self) -> Entry<'static> {
        match self {
            Entry::Header(h) => Entry::Header(h),
            Entry::Reset { forget_members } => Entry::Reset { forget_members },
            Entry::Tick(t) => Entry::Tick(crate::journal::Tick {
                roster: t.roster.map(|r| std::borrow::Cow::Owned(r.into_owned())),
                command: t.command.map(Commanded::into_owned),
                ..t
            }),
        }
    }
}

impl Commanded<'_> {
    fn into_owned(self) -> Commanded<'static> {
        Commanded { ids: self.ids.into_owned().into(), u: self.u.into_owned().into(), ..self }
    }
}

/// The outcome of replaying one journal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Replayed {
    /// The module whose agent wrote it.
    pub module_id: ModuleId,
    /// Ticks replayed.
    pub ticks: u64,
    /// Commands recorded.
    pub commands: u64,
    /// Every replayed command equals the recorded one, bit for bit.
    pub identical: bool,
    /// The first tick whose commands differ.
    pub first_difference_tick: Option<u64>,
    /// Largest |u_replayed − u_recorded| over the members both name.
    pub max_abs_u_difference: f64,
    /// Ticks whose commands differ.
    pub differing_ticks: u64,
    /// (tick, epoch) of every recorded command (checked against what the plant saw).
    #[serde(skip)]
    pub recorded: Vec<(u64, u64)>,
}

/// The role's roster, rebuilt from a snapshot.
#[derive(Debug, Default)]
struct Inputs {
    docked: BTreeMap<ModuleId, ModuleSpec>,
    live: Vec<Member>,
    leaving: BTreeSet<ModuleId>,
    last_u: BTreeMap<ModuleId, (f64, f64)>,
}

impl Inputs {
    fn set(&mut self, s: &RosterSnapshot) -> Result<(), String> {
        self.docked = s.docked.iter().map(|r| r.spec().map(|spec| (spec.id, spec))).collect::<Result<_, _>>()?;
        self.live = s
            .live
            .iter()
            .map(|r| {
                Ok(Member {
                    spec: r.spec.spec()?,
                    health: health_of(r.health, r.health_value)?,
                    last_seen_s: 0.0,
                    epoch_seen: 0,
                    leader_seen: 0,
                    leaving: r.leaving,
                })
            })
            .collect::<Result<_, String>>()?;
        self.leaving = s.leaving.iter().copied().collect();
        self.last_u = s.last_u.iter().map(|&(id, t, u)| (id, (t, u))).collect();
        Ok(())
    }
}

/// How two commands differ: None if bit-identical, else the largest |Δu| over shared members.
fn difference(replayed: Option<&ArrayCommand>, recorded: Option<&Commanded>) -> Option<f64> {
    match (replayed, recorded) {
        (None, None) => None,
        (Some(_), None) | (None, Some(_)) => Some(0.0),
        (Some(a), Some(b)) => {
            let a = Commanded::of(a);
            let bits = |x: &[f64], y: &[f64]| x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits());
            let same = a.epoch == b.epoch
                && a.membership_version == b.membership_version
                && a.tick == b.tick
                && a.t_s.to_bits() == b.t_s.to_bits()
                && a.leader_id == b.leader_id
                && a.ids == b.ids
                && bits(&a.u, &b.u)
                && bits(&a.payload, &b.payload)
                && a.landing == b.landing
                && bits(&a.landing_plan, &b.landing_plan)
                && a.ramps.iter().zip(&b.ramps).all(|(x, y)| x.id == y.id && x.out == y.out && x.since_s.to_bits() == y.since_s.to_bits());
            if same {
                return None;
            }
            let du = a
                .ids
                .iter()
                .zip(a.u.iter())
                .filter_map(|(id, u)| b.ids.iter().position(|m| m == id).map(|i| (u - b.u[i]).abs()))
                .fold(0.0, f64::max);
            Some(du)
        }
    }
}

/// Replays `journal` with `overrides`.
pub fn replay(journal: &Journal, overrides: &Overrides) -> Result<Replayed, String> {
    let h = &journal.header;
    let array = ArrayConfig::from_str(&h.array_toml, "the journal's array file").map_err(|e| e.to_string())?;
    let mut scenario = Scenario::from_str(&h.scenario_toml, "the journal's scenario file").map_err(|e| e.to_string())?;
    if let Some(c) = overrides.controller {
        scenario.control.controller = c;
    }
    let gains = match &overrides.gains {
        Some(g) => g.clone(),
        None => GainSet::from_str(&h.gains_toml, "the journal's gains file").map_err(|e| e.to_string())?,
    };
    let setup = RoleSetup { me: h.module_id, params: &array.params, scenario: &scenario, gains: &gains };
    let mut role = LeaderRole::default();
    let mut inputs = Inputs::default();
    let no_dead = BTreeSet::new();
    let mut notes = Vec::new();
    let mut out = Replayed {
        module_id: h.module_id,
        ticks: 0,
        commands: 0,
        identical: true,
        first_difference_tick: None,
        max_abs_u_difference: 0.0,
        differing_ticks: 0,
        recorded: Vec::new(),
    };
    for entry in &journal.entries {
        let t = match entry {
            Entry::Header(_) => return Err("a second header inside the journal".into()),
            Entry::Reset { forget_members } => {
                role.reset(*forget_members);
                continue;
            }
            Entry::Tick(t) => t,
        };
        if let Some(r) = &t.roster {
            inputs.set(r).map_err(|e| format!("tick {}: {e}", t.tick))?;
        }
        if let Some(i) = &t.inherited {
            role.inherit(&i.command());
        }
        let roster =
            Roster { now_s: t.now_s, docked: &inputs.docked, live: &inputs.live, leaving: &inputs.leaving, last_u: &inputs.last_u };
        notes.clear();
        let cmd = role.tick(&setup, &roster, &no_dead, t.epoch, (t.tick, t.t_s, t.reading.as_ref()), &mut notes);
        out.ticks += 1;
        if let Some(c) = &t.command {
            out.commands += 1;
            out.recorded.push((c.tick, c.epoch));
        }
        if let Some(du) = difference(cmd.as_ref(), t.command.as_ref()) {
            out.identical = false;
            out.differing_ticks += 1;
            out.first_difference_tick.get_or_insert(t.tick);
            out.max_abs_u_difference = out.max_abs_u_difference.max(du);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::journal::{Header, RoleJournal};
    use array_coordinator::alloc::MotorHealth;
    use mrfa_shared::wire::plant_to_agent::ModuleReading;

    const ARRAY: &str = include_str!("../../deploy/arrays/mrfa-1.toml");
    const SCENARIO: &str = include_str!("../../deploy/scenarios/flyable.toml");
    const GAINS: &str = include_str!("../../deploy/params/fly.toml");

    /// Leads MRFA-1 as module 4 for 2 s, journaled: #2 is lost at 1.2 s (its motor predicted
    /// from its last command), #5 reports a degraded motor at 1.5 s, and at 1.7 s the leader
    /// stands down and claims again (a fresh model that inherits the last command's state).
    fn journal() -> Journal {
        let array = ArrayConfig::from_str(ARRAY, "mrfa-1").unwrap();
        let scenario = Scenario::from_str(SCENARIO, "flyable").unwrap();
        let gains = GainSet::from_str(GAINS, "fly").unwrap();
        let header = Header {
            format: FORMAT,
            module_id: 4,
            instance: "t".into(),
            build_id: "test".into(),
            array_toml: ARRAY.into(),
            scenario_toml: SCENARIO.into(),
            gains_toml: GAINS.into(),
        };
        let setup = RoleSetup { me: 4, params: &array.params, scenario: &scenario, gains: &gains };
        let docked: BTreeMap<ModuleId, ModuleSpec> = array.modules.iter().map(|m| (m.id, *m)).collect();
        let (leaving, dead) = (BTreeSet::new(), BTreeSet::new());
        let mut last_u = BTreeMap::new();
        let (mut role, mut j, mut bytes) = (LeaderRole::default(), RoleJournal::new(&header), Vec::new());
        for k in 0..2000u64 {
            let t_s = k as f64 * 1e-3;
            let live: Vec<Member> = docked
                .values()
                .filter(|s| !(s.id == 2 && t_s >= 1.2))
                .map(|s| Member {
                    spec: *s,
                    health: if s.id == 5 && t_s >= 1.5 { MotorHealth::Degraded(0.7) } else { MotorHealth::Healthy },
                    last_seen_s: t_s,
                    epoch_seen: 7,
                    leader_seen: 4,
                    leaving: false,
                })
                .collect();
            if k == 1700 {
                role.reset(false);
                j.reset(false);
            }
            let z = scenario.profile.at(t_s)[0];
            let reading = ModuleReading { id: 4, z_m: z.value + 0.001 * (k as f64 * 0.37).sin(), vz_m_s: z.d1, ..Default::default() };
            let roster = Roster { now_s: t_s, docked: &docked, live: &live, leaving: &leaving, last_u: &last_u };
            let inherited = role.pending_inheritance();
            let mut notes = Vec::new();
            let c = role.tick(&setup, &roster, &dead, 7, (k, t_s, Some(&reading)), &mut notes);
            j.tick(&roster, inherited, 7, (k, t_s, Some(&reading)), c.as_ref());
            if let Some(c) = &c {
                for (&id, &u) in c.members().iter().zip(c.u.iter()) {
                    last_u.insert(id, (t_s, u));
                }
                role.inherit(c);
            }
            j.take(|b| {
                bytes.extend_from_slice(b);
                Ok(())
            })
            .unwrap();
        }
        read(&bytes, "test.journal").unwrap()
    }

    #[test]
    fn an_unchanged_replay_is_bit_identical() {
        let r = replay(&journal(), &Overrides::default()).unwrap();
        assert!(r.identical, "{r:?}");
        assert_eq!((r.ticks, r.commands, r.first_difference_tick, r.max_abs_u_difference), (2000, 2000, None, 0.0));
    }

    #[test]
    fn other_gains_or_law_differ_from_the_first_armed_tick() {
        let j = journal();
        let gains = GainSet::from_str(include_str!("../../deploy/params/table-iii.toml"), "table-iii").unwrap();
        let r = replay(&j, &Overrides { gains: Some(gains), controller: None }).unwrap();
        assert!(!r.identical);
        let arm_tick = (Scenario::from_str(SCENARIO, "flyable").unwrap().control.arm_s * 1e3).round() as u64;
        assert_eq!(r.first_difference_tick, Some(arm_tick), "{r:?}");
        assert!(r.max_abs_u_difference > 0.0);
        let r = replay(&j, &Overrides { gains: None, controller: Some(ControllerKind::Ref29) }).unwrap();
        assert!(!r.identical && r.differing_ticks > 100, "{r:?}");
    }

    #[test]
    fn a_recorded_command_that_was_not_computed_so_is_found() {
        let mut j = journal();
        let Some(Entry::Tick(t)) = j.entries.iter_mut().find(|e| matches!(e, Entry::Tick(t) if t.tick == 1234)) else { panic!() };
        let c = t.command.as_mut().unwrap();
        c.u.to_mut()[0] += 1e-12;
        let r = replay(&j, &Overrides::default()).unwrap();
        assert_eq!((r.identical, r.first_difference_tick, r.differing_ticks), (false, Some(1234), 1));
        approx::assert_abs_diff_eq!(r.max_abs_u_difference, 1e-12, epsilon = 1e-15);
    }

    #[test]
    fn a_journal_cut_mid_record_reads_up_to_the_cut_and_garbage_names_the_byte() {
        let mut buf = Vec::new();
        let header = Header {
            format: FORMAT,
            module_id: 4,
            instance: "t".into(),
            build_id: String::new(),
            array_toml: String::new(),
            scenario_toml: String::new(),
            gains_toml: String::new(),
        };
        mrfa_shared::codec::append_record(&mut buf, &Entry::Header(header.clone()));
        mrfa_shared::codec::append_record(&mut buf, &Entry::Reset { forget_members: true });
        let whole = buf.len();
        mrfa_shared::codec::append_record(&mut buf, &Entry::Reset { forget_members: false });
        let j = read(&buf[..buf.len() - 1], "a.journal").unwrap();
        assert_eq!((j.header, j.entries.len(), j.cut_bytes), (header, 1, buf.len() - 1 - whole));
        let mut bad = buf.clone();
        bad[whole + 4] = 0x7f; // no such record kind
        let e = read(&bad, "a.journal").unwrap_err();
        assert!(e.starts_with(&format!("a.journal: byte {whole}: ")), "{e}");
        assert!(read(&buf[..3], "a.journal").unwrap_err().contains("no header"));
    }
}
