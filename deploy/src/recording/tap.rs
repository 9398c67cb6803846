//! The tap: a recorder on the array's public channels (sensors, commands, setpoints, presences,
//! events), as a ground station would subscribe to them. Each frame goes to its JSON channel
//! at its own mission time; the scene (modules coloured by health, the leader, thrust arrows),
//! the leader's sensed attitude and the motors' ESC values are derived from them.

use super::{Sink, foxglove};
use crate::echo;
use anyhow::Result;
use mrfa_shared::{
    Cell, ModuleId,
    channels::{Channel, Inbox},
    transport::{Listener, Subscriber, Transport, any::AnyTransport},
    wire::{
        agent_to_all::{Event, EventKind, HealthCode, Presence},
        agent_to_plant::MotorSetpoint,
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::SensorFrame,
    },
};
use nalgebra::UnitQuaternion;
use serde_json::json;
use std::{
    collections::BTreeMap,
    time::{Duration, Instant},
};

/// No frame for this long after some: the array has stopped.
pub const ARRAY_GONE: Duration = Duration::from_secs(5);
/// A module is drawn as lost when its presence is older than this (mission time) [s].
const LOST_AFTER_S: f64 = 0.05;
/// Scene and estimate every this many ticks (20 Hz and 100 Hz at 1 kHz).
const SCENE_EVERY: u64 = 50;
const ESTIMATE_EVERY: u64 = 10;
/// Prism height [m] and thrust arrow length at full PWM [m].
const PRISM_HEIGHT_M: f64 = 0.04;
const ARROW_AT_FULL_M: f64 = 0.3;

#[derive(Debug, Clone, Copy)]
struct Module {
    cell: Cell,
    health: HealthCode,
    seen_s: f64,
    u: f64,
}

/// What the tap has recorded, for its summary.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TapStats {
    /// Sensor frames recorded.
    pub sensor_frames: u64,
    /// Ticks between the first and last frame recorded that it never saw (the transport
    /// dropped them: an observer's buffer overflowed, or it joined late).
    pub sensor_frames_missed: u64,
    /// Newest mission time [s].
    pub t_s: f64,
}

/// The ports and the derived state.
pub struct Tap {
    hash: u32,
    side_m: f64,
    sensors: Box<dyn Subscriber<SensorFrame>>,
    commands: Box<dyn Subscriber<ArrayCommand>>,
    setpoints: Box<dyn Subscriber<MotorSetpoint>>,
    presence: Box<dyn Subscriber<Presence>>,
    events: Box<dyn Subscriber<Event>>,
    wake: Box<dyn Listener>,
    modules: BTreeMap<ModuleId, Module>,
    leader: ModuleId,
    dt_s: f64,
    last_tick: Option<u64>,
    /// What it has recorded.
    pub stats: TapStats,
}

impl Tap {
    /// Subscribes on `t` to the public channels of `array` (hexagons of side `side_m`).
    pub fn open(t: &impl Transport, array: &str, side_m: f64) -> Result<Self> {
        Ok(Self {
            hash: name_hash(array),
            side_m,
            // Observers: every frame is recorded, so the transport buffers what it can.
            sensors: t.observer(Channel::Sensors)?,
            commands: t.observer(Channel::Command)?,
            setpoints: t.observer(Channel::Motor)?,
            presence: t.observer(Channel::Presence)?,
            events: t.observer(Channel::Events)?,
            // Not woken with the agents (one more listener per tick costs the plant's notify
            // on the control path: flagship p99 +200 µs, 2-3× the deadline misses, measured):
            // it polls every millisecond (iceoryx2 keeps 4 sensor frames for it, Zenoh a second).
            wake: t.listener(Inbox::Monitor)?,
            modules: BTreeMap::new(),
            leader: 0,
            dt_s: 0.001,
            last_tick: None,
            stats: TapStats::default(),
        })
    }

    /// Waits `d` (or less, when the launcher or the plant wakes observers).
    pub fn wait(&mut self, d: Duration) -> Result<()> {
        self.wake.wait(d)?;
        Ok(())
    }

    /// Feeds `sink` while `go()` holds and the array runs: it has ended when no frame came for
    /// [`ARRAY_GONE`] after some, or (iceoryx2, checked once a second) no process of it is left
    /// but this tap's (`role`, as [`crate::live::open_running`] named it).
    pub fn follow(&mut self, t: &AnyTransport, array: &str, role: &str, sink: &mut impl Sink, mut go: impl FnMut() -> bool) -> Result<()> {
        let me = mrfa_shared::channels::node_name(&format!("{role}{}", std::process::id()), 0);
        let iox = matches!(t, AnyTransport::Iceoryx(_));
        let (mut checked, mut heard) = (Instant::now(), Instant::now());
        while go() {
            self.wait(Duration::from_millis(1))?;
            if self.drain(sink)? > 0 {
                heard = Instant::now();
            }
            if self.stats.sensor_frames > 0 && heard.elapsed() > ARRAY_GONE {
                break;
            }
            if iox && checked.elapsed() > Duration::from_secs(1) {
                checked = Instant::now();
                if t.live_nodes(array)?.iter().all(|n| *n == me) {
                    break;
                }
            }
        }
        self.drain(sink)?;
        Ok(())
    }

    /// Hands everything pending to `rec` (a recording, the live view); returns how many frames.
    pub fn drain(&mut self, rec: &mut impl Sink) -> Result<usize> {
        let mut n = 0;
        while let Some(p) = self.presence.try_recv()? {
            if p.header.array_hash == self.hash {
                let m = self.modules.entry(p.id).or_insert(Module {
                    cell: Cell::new(p.cell_q, p.cell_r),
                    health: HealthCode::Healthy,
                    seen_s: 0.0,
                    u: 0.0,
                });
                // A code the tap cannot read is drawn healthy (the recording keeps the raw presence).
                let health = HealthCode::try_from(p.motor_health).unwrap_or(HealthCode::Healthy);
                (m.cell, m.health, m.seen_s) = (Cell::new(p.cell_q, p.cell_r), health, p.t_s);
                rec.log(&super::PRESENCE, p.t_s, &echo::presence_json(&p))?;
                n += 1;
            }
        }
        while let Some(c) = self.commands.try_recv()? {
            if c.header.array_hash == self.hash {
                self.leader = c.leader_id;
                rec.log(&super::COMMANDS, c.t_s, &echo::command_json(&c))?;
                n += 1;
            }
        }
        while let Some(s) = self.setpoints.try_recv()? {
            if s.header.array_hash == self.hash {
                if let Some(m) = self.modules.get_mut(&s.id) {
                    m.u = s.u;
                }
                rec.log(&super::SETPOINTS, s.tick as f64 * self.dt_s, &echo::setpoint_json(&s))?;
                n += 1;
            }
        }
        while let Some(e) = self.events.try_recv()? {
            if e.header.array_hash == self.hash {
                if e.is(EventKind::Elected) {
                    self.leader = e.id;
                }
                rec.log(&super::EVENTS, e.t_s, &echo::event_json(&e))?;
                let name = if e.header.sender == 0 { "launcher/plant".to_string() } else { format!("module-{}", e.header.sender) };
                let text = format!("{}: {}", crate::event_log::event_kind_name(e.kind), e.text());
                rec.log(&super::LOG, e.t_s, &foxglove::log(e.t_s, level_of(e.kind), &name, &text))?;
                n += 1;
            }
        }
        while let Some(f) = self.sensors.try_recv()? {
            if f.header.array_hash == self.hash {
                self.sensor_frame(&f, rec)?;
                n += 1;
            }
        }
        Ok(n)
    }

    fn sensor_frame(&mut self, f: &SensorFrame, rec: &mut impl Sink) -> Result<()> {
        if f.tick > 0 && f.t_s > 0.0 {
            self.dt_s = f.t_s / f.tick as f64;
        }
        if let Some(k) = self.last_tick
            && f.tick > k + 1
        {
            self.stats.sensor_frames_missed += f.tick - k - 1;
        }
        self.last_tick = Some(self.last_tick.map_or(f.tick, |k| k.max(f.tick)));
        self.stats.sensor_frames += 1;
        self.stats.t_s = self.stats.t_s.max(f.t_s);
        rec.log(&super::SENSORS, f.t_s, &echo::sensors_json(f))?;
        let r = f.readings();
        let motors = json!({
            "tick": f.tick, "t_s": f.t_s, "ids": r.iter().map(|m| m.id).collect::<Vec<_>>(),
            "esc_input": r.iter().map(|m| m.esc_input).collect::<Vec<_>>(),
            "esc_output": r.iter().map(|m| m.esc_output).collect::<Vec<_>>(),
            "esc_failsafe": r.iter().map(|m| m.esc_failsafe).collect::<Vec<_>>(),
        });
        rec.log(&super::MOTORS, f.t_s, &motors)?;
        if f.tick.is_multiple_of(ESTIMATE_EVERY)
            && let Some(m) = r.iter().find(|m| m.id == self.leader)
        {
            let q = UnitQuaternion::from_euler_angles(m.euler_rad[0], m.euler_rad[1], m.euler_rad[2]);
            let tf = foxglove::frame_transform(f.t_s, "world", "leader_estimate", [0.0, 0.0, m.z_m], [q.w, q.i, q.j, q.k]);
            rec.log(&super::ESTIMATE, f.t_s, &tf)?;
        }
        if f.tick.is_multiple_of(SCENE_EVERY) {
            rec.log(&super::SCENE, f.t_s, &self.scene(f.t_s))?;
        }
        Ok(())
    }

    /// Every module known, in the array frame.
    fn scene(&self, t_s: f64) -> serde_json::Value {
        let entities: Vec<serde_json::Value> = self
            .modules
            .iter()
            .map(|(&id, m)| {
                let c = m.cell.centre_m(self.side_m);
                let (state, color) = appearance(m, t_s);
                let top = [c.x, c.y, PRISM_HEIGHT_M / 2.0];
                let arrow = foxglove::up_arrow(top, m.u.clamp(0.0, 1.0) * ARROW_AT_FULL_M, foxglove::color(0.3, 0.6, 1.0, 0.9));
                let leader = if id == self.leader {
                    vec![foxglove::sphere([c.x, c.y, PRISM_HEIGHT_M + 0.05], 0.06, foxglove::color(1.0, 0.85, 0.0, 1.0))]
                } else {
                    vec![]
                };
                let label = if id == self.leader { format!("#{id} leader ({state})") } else { format!("#{id} ({state})") };
                let mut e = foxglove::entity(
                    t_s,
                    "array",
                    &format!("module-{id}"),
                    vec![foxglove::hexagonal_prism([c.x, c.y, 0.0], self.side_m * 0.97, PRISM_HEIGHT_M, color)],
                    vec![arrow],
                    leader,
                    vec![foxglove::text([c.x, c.y, PRISM_HEIGHT_M + 0.12], &label)],
                );
                e["metadata"] = json!([{ "key": "health", "value": state }, { "key": "u", "value": format!("{:.3}", m.u) }]);
                e
            })
            .collect();
        json!({ "deletions": [], "entities": entities })
    }
}

/// Health name and colour: healthy, degraded, stuck, off (motor dead), lost (silent).
fn appearance(m: &Module, t_s: f64) -> (&'static str, serde_json::Value) {
    if t_s - m.seen_s > LOST_AFTER_S {
        return ("lost", foxglove::color(0.85, 0.1, 0.1, 1.0));
    }
    match m.health {
        HealthCode::Degraded => ("degraded", foxglove::color(0.95, 0.8, 0.1, 1.0)),
        HealthCode::Stuck => ("stuck", foxglove::color(1.0, 0.5, 0.0, 1.0)),
        HealthCode::Dead => ("off", foxglove::color(0.45, 0.45, 0.45, 1.0)),
        HealthCode::Healthy => ("healthy", foxglove::color(0.2, 0.75, 0.3, 1.0)),
    }
}

/// Log level of an event kind.
fn level_of(kind: u16) -> u8 {
    match EventKind::try_from(kind) {
        Ok(EventKind::Holding | EventKind::MemberLost | EventKind::StoodDown | EventKind::Refused | EventKind::Rejected) => {
            foxglove::level::WARNING
        }
        _ => foxglove::level::INFO,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modules_are_coloured_by_health_and_silence() {
        let m = Module { cell: Cell::new(0, 0), health: HealthCode::Healthy, seen_s: 1.0, u: 0.4 };
        assert_eq!(appearance(&m, 1.01).0, "healthy");
        assert_eq!(appearance(&m, 1.2).0, "lost");
        assert_eq!(appearance(&Module { health: HealthCode::Stuck, ..m }, 1.0).0, "stuck");
        assert_eq!(appearance(&Module { health: HealthCode::Dead, ..m }, 1.0).0, "off");
        assert_eq!(appearance(&Module { health: HealthCode::Degraded, ..m }, 1.0).0, "degraded");
    }
}
