//! Fault injection and reconfiguration actions: what `mrfa kill | fault | attach | detach`
//! request and what a scenario's `[[events]]` schedule (ARCHITECTURE.md §4, §6), plus the
//! seeded random `[soak]` schedule. Pure: parsing, validation and generation only.

use crate::{Cell, Hand, ModuleId, ModuleSpec, rng::Rng, wire::codes::FaultCode};
use serde::{Deserialize, Serialize};

/// A signal sent to an agent process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Signal {
    /// SIGKILL: the process dies.
    Kill,
    /// SIGSTOP: the process hangs.
    Stop,
    /// SIGCONT: a hung process resumes.
    Cont,
}

impl Signal {
    /// Parses `KILL`, `STOP`, `CONT` (any case).
    pub fn parse(s: &str) -> Result<Self, String> {
        match s.to_ascii_uppercase().as_str() {
            "KILL" => Ok(Self::Kill),
            "STOP" => Ok(Self::Stop),
            "CONT" => Ok(Self::Cont),
            _ => Err(format!("unknown signal {s:?} (expected KILL, STOP or CONT)")),
        }
    }
    /// Wire code.
    pub fn code(self) -> u8 {
        match self {
            Self::Kill => 0,
            Self::Stop => 1,
            Self::Cont => 2,
        }
    }
    /// From the wire code.
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::Kill, Self::Stop, Self::Cont].into_iter().find(|s| s.code() == c)
    }
}

/// A motor fault to inject in the plant (MATH.md §14).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "lowercase", tag = "fault", content = "value")]
pub enum FaultSpec {
    /// Output goes to 0.
    Off,
    /// Output frozen at this PWM.
    Stuck(f64),
    /// Thrust scaled by this factor η ∈ (0, 1].
    Degrade(f64),
    /// Back to normal.
    Clear,
}

impl FaultSpec {
    /// Parses `off`, `stuck=U`, `degrade=ETA`, `clear`, naming what is wrong.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (name, value) = match s.split_once('=') {
            Some((n, v)) => (n, Some(v)),
            None => (s, None),
        };
        let number = |what: &str, lo_open: bool| -> Result<f64, String> {
            let v = value.ok_or_else(|| format!("fault {name:?} needs a value: {name}={what}"))?;
            let x: f64 = v.trim().parse().map_err(|_| format!("fault {name}: {v:?} is not a number"))?;
            let ok = x.is_finite() && x <= 1.0 && if lo_open { x > 0.0 } else { x >= 0.0 };
            if ok { Ok(x) } else { Err(format!("fault {name}={x}: must be in {}, 1]", if lo_open { "(0" } else { "[0" })) }
        };
        match name.trim() {
            "off" if value.is_none() => Ok(Self::Off),
            "clear" if value.is_none() => Ok(Self::Clear),
            "stuck" => Ok(Self::Stuck(number("U", false)?)),
            "degrade" => Ok(Self::Degrade(number("ETA", true)?)),
            other => Err(format!("unknown fault {other:?} (expected off, stuck=U, degrade=ETA or clear)")),
        }
    }
    /// (wire code, value).
    pub fn code(self) -> (FaultCode, f64) {
        match self {
            Self::Clear => (FaultCode::Clear, 0.0),
            Self::Off => (FaultCode::Off, 0.0),
            Self::Stuck(u) => (FaultCode::Stuck, u),
            Self::Degrade(eta) => (FaultCode::Degraded, eta),
        }
    }
    /// The fault a wire code and value name (the value unchecked: the plant bounds it).
    pub fn of_code(code: FaultCode, value: f64) -> Self {
        match code {
            FaultCode::Clear => Self::Clear,
            FaultCode::Off => Self::Off,
            FaultCode::Stuck => Self::Stuck(value),
            FaultCode::Degraded => Self::Degrade(value),
        }
    }
}

/// A computer of a multi-host flight, as scenario events name it: `h1` … `hK` (the hosts
/// file's `[[hosts]]` in order), or `leader` (whichever carries the leader when it happens).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostRef {
    /// The host of the module leading at that moment.
    Leader,
    /// `h{n}`, n ≥ 1.
    Index(u8),
}

impl HostRef {
    /// Parses `leader` or `h1` … `h255`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if s == "leader" {
            return Ok(Self::Leader);
        }
        match s.strip_prefix('h').and_then(|n| n.parse::<u8>().ok()) {
            Some(n) if n >= 1 => Ok(Self::Index(n)),
            _ => Err(format!("host = {s:?}: expected \"leader\" or h1, h2, … (the hosts in order)")),
        }
    }
}

impl std::fmt::Display for HostRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Leader => f.write_str("leader"),
            Self::Index(n) => write!(f, "h{n}"),
        }
    }
}

impl Serialize for HostRef {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One reconfiguration or fault-injection action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum Action {
    /// Signal an agent process.
    Kill {
        /// Module.
        id: ModuleId,
        /// Signal.
        signal: Signal,
    },
    /// Start a (killed) module's agent again, same id and cell.
    Restart {
        /// Module.
        id: ModuleId,
    },
    /// Motor fault in the plant.
    Fault {
        /// Module.
        id: ModuleId,
        /// Fault.
        fault: FaultSpec,
    },
    /// Dock a new module and start its agent.
    Attach {
        /// The new module.
        spec: ModuleSpec,
    },
    /// Graceful leave.
    Detach {
        /// Module.
        id: ModuleId,
    },
    /// A push along x for 0.1 s.
    Gust {
        /// Force [N].
        force_n: f64,
    },
    /// Cut a computer off the network (multi-host flights): its modules lose every link,
    /// their motors included (the plant hears nothing from them: known ESC decay).
    Cut {
        /// Which computer.
        host: HostRef,
    },
    /// Bring a cut computer back.
    Heal {
        /// Which computer.
        host: HostRef,
    },
    /// The array picks up a rigid payload the coordinator is not told of (plant only).
    Payload {
        /// Mass [kg].
        mass_kg: f64,
        /// Where it is fixed, lattice frame (the plane of the module centres) [m].
        pos_m: [f64; 2],
    },
    /// The array drops the payload it carries.
    PayloadDrop,
}

impl Action {
    /// Short kind name (as in scenario files and summary.json).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Kill { signal: Signal::Kill, .. } => "kill",
            Self::Kill { signal: Signal::Stop, .. } => "hang",
            Self::Kill { signal: Signal::Cont, .. } => "resume",
            Self::Restart { .. } => "restart",
            Self::Fault { .. } => "fault",
            Self::Attach { .. } => "attach",
            Self::Detach { .. } => "detach",
            Self::Gust { .. } => "gust",
            Self::Cut { .. } => "cut",
            Self::Heal { .. } => "heal",
            Self::Payload { .. } => "payload",
            Self::PayloadDrop => "payload_drop",
        }
    }
    /// The module it concerns (0 for a gust, a cut, a heal or a payload).
    pub fn id(&self) -> ModuleId {
        match *self {
            Self::Kill { id, .. } | Self::Restart { id } | Self::Fault { id, .. } | Self::Detach { id } => id,
            Self::Attach { spec } => spec.id,
            Self::Gust { .. } | Self::Cut { .. } | Self::Heal { .. } | Self::Payload { .. } | Self::PayloadDrop => 0,
        }
    }
}

/// True for the kinds only the plant hears of (gust, payload, payload_drop): no module is
/// told, so no reallocation or election follows from them.
pub fn plant_only(kind: &str) -> bool {
    matches!(kind, "gust" | "payload" | "payload_drop")
}

/// An action at a mission time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedEvent {
    /// Mission time [s].
    pub t_s: f64,
    /// What happens.
    #[serde(flatten)]
    pub action: Action,
}

/// `[[events]]` as written in a scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEvent {
    /// Mission time [s].
    pub t_s: f64,
    /// kill | restart | fault | attach | detach | gust | cut | heal | payload | payload_drop.
    pub kind: String,
    /// Module.
    #[serde(default)]
    pub id: Option<ModuleId>,
    /// kill: KILL (default), STOP or CONT.
    #[serde(default)]
    pub signal: Option<String>,
    /// fault: off | stuck=U | degrade=ETA | clear.
    #[serde(default)]
    pub fault: Option<String>,
    /// attach: [q, r].
    #[serde(default)]
    pub cell: Option<[i32; 2]>,
    /// attach: cw | ccw.
    #[serde(default)]
    pub hand: Option<String>,
    /// gust: force [N].
    #[serde(default)]
    pub force_n: Option<f64>,
    /// cut, heal: `h1` … `hK` or `leader`.
    #[serde(default)]
    pub host: Option<String>,
    /// payload: mass [kg].
    #[serde(default)]
    pub mass_kg: Option<f64>,
    /// payload: [x, y] in the lattice frame [m] (a cell's centre: `mrfa_shared::Cell::centre_m`).
    #[serde(default)]
    pub pos_m: Option<[f64; 2]>,
}

impl RawEvent {
    /// Validates one event; the error names the field and value (the caller adds file and index).
    pub fn parse(&self) -> Result<TimedEvent, String> {
        if !(self.t_s.is_finite() && self.t_s >= 0.0) {
            return Err(format!("t_s = {} must be finite and >= 0", self.t_s));
        }
        let id = || self.id.filter(|&i| i > 0).ok_or_else(|| format!("kind = {:?} needs `id` (a module id > 0)", self.kind));
        let action = match self.kind.as_str() {
            "kill" => Action::Kill { id: id()?, signal: Signal::parse(self.signal.as_deref().unwrap_or("KILL"))? },
            "restart" => Action::Restart { id: id()? },
            "fault" => {
                let f = self.fault.as_deref().ok_or("kind = \"fault\" needs `fault` (off, stuck=U, degrade=ETA or clear)")?;
                Action::Fault { id: id()?, fault: FaultSpec::parse(f)? }
            }
            "attach" => {
                let [q, r] = self.cell.ok_or("kind = \"attach\" needs `cell` = [q, r]")?;
                let h = self.hand.as_deref().ok_or("kind = \"attach\" needs `hand` (cw or ccw)")?;
                let hand = Hand::parse(h).ok_or_else(|| format!("hand = {h:?}: expected cw or ccw"))?;
                Action::Attach { spec: ModuleSpec { id: id()?, cell: Cell::new(q, r), hand } }
            }
            "detach" => Action::Detach { id: id()? },
            "gust" => {
                let f = self.force_n.ok_or("kind = \"gust\" needs `force_n`")?;
                if !f.is_finite() {
                    return Err(format!("force_n = {f} must be finite"));
                }
                Action::Gust { force_n: f }
            }
            "cut" | "heal" => {
                let h = self.host.as_deref().ok_or_else(|| format!("kind = {:?} needs `host` (\"leader\" or h1, h2, …)", self.kind))?;
                let host = HostRef::parse(h)?;
                if self.kind == "cut" { Action::Cut { host } } else { Action::Heal { host } }
            }
            "payload" => {
                let m = self.mass_kg.ok_or("kind = \"payload\" needs `mass_kg`")?;
                if !(m.is_finite() && m > 0.0) {
                    return Err(format!("mass_kg = {m} must be finite and > 0"));
                }
                let pos = self.pos_m.ok_or("kind = \"payload\" needs `pos_m` = [x, y] (lattice frame, metres)")?;
                if !pos.iter().all(|v| v.is_finite()) {
                    return Err(format!("pos_m = {pos:?} must be finite"));
                }
                Action::Payload { mass_kg: m, pos_m: pos }
            }
            "payload_drop" => Action::PayloadDrop,
            other => {
                return Err(format!(
                    "kind = {other:?}: expected kill, restart, fault, attach, detach, gust, cut, heal, payload or payload_drop"
                ));
            }
        };
        Ok(TimedEvent { t_s: self.t_s, action })
    }
}

/// `[soak]`: seeded random incidents (kill + restart, hang + resume, motor fault + clear),
/// one at a time so that at most one module is out at any moment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Soak {
    /// First incident not before [s].
    pub start_s: f64,
    /// No incident after [s].
    pub end_s: f64,
    /// Mean quiet time between incidents [s].
    pub mean_gap_s: f64,
}

impl Default for Soak {
    fn default() -> Self {
        Self { start_s: 5.0, end_s: 110.0, mean_gap_s: 3.0 }
    }
}

impl Soak {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.start_s.is_finite() && self.start_s >= 0.0 && self.end_s.is_finite() && self.end_s > self.start_s) {
            return Err(format!("soak: start_s = {} and end_s = {} must satisfy 0 <= start_s < end_s", self.start_s, self.end_s));
        }
        if !(self.mean_gap_s.is_finite() && self.mean_gap_s > 0.0) {
            return Err(format!("soak.mean_gap_s = {} must be finite and > 0", self.mean_gap_s));
        }
        Ok(())
    }

    /// The incidents for `seed` over modules `ids`, sorted by time.
    pub fn generate(&self, seed: u64, ids: &[ModuleId]) -> Vec<TimedEvent> {
        let mut rng = Rng::new(seed, 0x50a4);
        let mut out = Vec::new();
        if ids.is_empty() {
            return out;
        }
        let mut t = self.start_s;
        let between = |rng: &mut Rng, lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
        loop {
            t += between(&mut rng, 0.5, 1.5) * self.mean_gap_s;
            if t > self.end_s {
                break;
            }
            let id = ids[(rng.next_u64() % ids.len() as u64) as usize];
            let t0 = (t * 1000.0).round() / 1000.0; // on a 1 ms tick
            let (first, second, dur) = match rng.next_u64() % 5 {
                0 => (Action::Kill { id, signal: Signal::Kill }, Action::Restart { id }, between(&mut rng, 0.5, 2.0)),
                1 => (Action::Kill { id, signal: Signal::Stop }, Action::Kill { id, signal: Signal::Cont }, between(&mut rng, 0.05, 0.4)),
                2 => (
                    Action::Fault { id, fault: FaultSpec::Off },
                    Action::Fault { id, fault: FaultSpec::Clear },
                    between(&mut rng, 1.0, 3.0),
                ),
                3 => {
                    let u = (between(&mut rng, 0.25, 0.35) * 1000.0).round() / 1000.0;
                    (
                        Action::Fault { id, fault: FaultSpec::Stuck(u) },
                        Action::Fault { id, fault: FaultSpec::Clear },
                        between(&mut rng, 1.0, 3.0),
                    )
                }
                _ => {
                    let eta = (between(&mut rng, 0.5, 0.85) * 100.0).round() / 100.0;
                    (
                        Action::Fault { id, fault: FaultSpec::Degrade(eta) },
                        Action::Fault { id, fault: FaultSpec::Clear },
                        between(&mut rng, 1.0, 3.0),
                    )
                }
            };
            let t1 = ((t0 + dur) * 1000.0).round() / 1000.0;
            out.push(TimedEvent { t_s: t0, action: first });
            out.push(TimedEvent { t_s: t1, action: second });
            t = t1;
        }
        out
    }
}

/// The full schedule of a scenario: its `[[events]]` and, with a `[soak]`, the incidents for
/// `seed` over `ids`; sorted by time (stable: file order for equal times).
pub fn schedule(events: &[TimedEvent], soak: Option<&Soak>, seed: u64, ids: &[ModuleId]) -> Vec<TimedEvent> {
    let mut all = events.to_vec();
    if let Some(s) = soak {
        all.extend(s.generate(seed, ids));
    }
    all.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_name_bad_values() {
        assert_eq!(FaultSpec::parse("off"), Ok(FaultSpec::Off));
        assert_eq!(FaultSpec::parse("stuck=0.4"), Ok(FaultSpec::Stuck(0.4)));
        assert_eq!(FaultSpec::parse("degrade=0.5"), Ok(FaultSpec::Degrade(0.5)));
        assert!(FaultSpec::parse("degrade=0").unwrap_err().contains("(0, 1]"));
        assert!(FaultSpec::parse("stuck=1.5").unwrap_err().contains("stuck=1.5"));
        assert!(FaultSpec::parse("stuck").unwrap_err().contains("needs a value"));
        assert!(FaultSpec::parse("melt").unwrap_err().contains("melt"));
    }

    #[test]
    fn soak_is_seeded_sequential_and_pairs_every_incident() {
        let s = Soak::default();
        let a = s.generate(1, &[1, 2, 3, 4, 5, 6]);
        assert_eq!(a, s.generate(1, &[1, 2, 3, 4, 5, 6]));
        assert_ne!(a, s.generate(2, &[1, 2, 3, 4, 5, 6]));
        assert!(a.len() >= 20 && a.len() % 2 == 0);
        for pair in a.chunks(2) {
            assert_eq!(pair[0].action.id(), pair[1].action.id());
            assert!(pair[1].t_s > pair[0].t_s);
        }
        assert!(a.windows(2).all(|w| w[1].t_s >= w[0].t_s), "one incident at a time");
    }

    #[test]
    fn raw_events_name_missing_fields() {
        let e = RawEvent {
            t_s: 1.0,
            kind: "attach".into(),
            id: Some(7),
            signal: None,
            fault: None,
            cell: None,
            hand: None,
            force_n: None,
            host: None,
            mass_kg: None,
            pos_m: None,
        };
        assert!(e.parse().unwrap_err().contains("cell"));
        let e = RawEvent { kind: "kill".into(), signal: Some("HUP".into()), cell: None, ..e };
        assert!(e.parse().unwrap_err().contains("HUP"));
        let cut = RawEvent { kind: "cut".into(), signal: None, ..e.clone() };
        assert!(cut.parse().unwrap_err().contains("needs `host`"));
        let cut = RawEvent { host: Some("h0".into()), ..cut };
        assert!(cut.parse().unwrap_err().contains("\"h0\""));
        let cut = RawEvent { host: Some("leader".into()), ..cut };
        assert_eq!(cut.parse().unwrap().action, Action::Cut { host: HostRef::Leader });
        let heal = RawEvent { kind: "heal".into(), host: Some("h2".into()), ..cut };
        assert_eq!(heal.parse().unwrap().action, Action::Heal { host: HostRef::Index(2) });
        assert_eq!(HostRef::Index(2).to_string(), "h2");
        let payload = RawEvent { kind: "payload".into(), host: None, ..heal };
        assert!(payload.parse().unwrap_err().contains("needs `mass_kg`"));
        let payload = RawEvent { mass_kg: Some(-0.4), ..payload };
        assert!(payload.parse().unwrap_err().contains("mass_kg = -0.4"));
        let payload = RawEvent { mass_kg: Some(0.4), ..payload };
        assert!(payload.parse().unwrap_err().contains("needs `pos_m`"));
        let payload = RawEvent { pos_m: Some([0.3, f64::NAN]), ..payload };
        assert!(payload.parse().unwrap_err().contains("pos_m"));
        let payload = RawEvent { pos_m: Some([0.3, -0.2]), ..payload };
        assert_eq!(payload.parse().unwrap().action, Action::Payload { mass_kg: 0.4, pos_m: [0.3, -0.2] });
        let drop = RawEvent { kind: "payload_drop".into(), ..payload };
        assert_eq!(drop.parse().unwrap().action, Action::PayloadDrop);
    }
}
