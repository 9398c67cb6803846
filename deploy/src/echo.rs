//! `mrfa echo ARRAY CHANNEL`: prints the decoded frames of a running array as JSON lines (the
//! analogue of `ros2 topic echo`), for humans and for ground-station tools.

use anyhow::{Result, bail};
use mrfa_shared::{
    channels::{Channel, Inbox},
    transport::{Subscriber, Transport, any::TransportArgs},
    wire::{
        Header,
        agent_to_all::{Event, Presence},
        agent_to_plant::MotorSetpoint,
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::SensorFrame,
        world::{WorldRequest, WorldResponse},
    },
};
use serde_json::{Value, json};
use std::{
    io::Write,
    time::{Duration, Instant},
};

fn header(h: &Header) -> Value {
    json!({ "wire_version": h.wire_version, "sender": h.sender, "array_hash": h.array_hash, "seq": h.seq })
}

/// A sensor frame as JSON (valid readings only).
pub fn sensors_json(f: &SensorFrame) -> Value {
    let modules: Vec<Value> = f
        .readings()
        .iter()
        .map(|m| {
            json!({ "id": m.id, "esc_failsafe": m.esc_failsafe, "z_m": m.z_m, "vz_m_s": m.vz_m_s, "euler_rad": m.euler_rad,
                    "body_rate_rad_s": m.body_rate_rad_s, "esc_output": m.esc_output, "esc_input": m.esc_input })
        })
        .collect();
    json!({ "header": header(&f.header), "tick": f.tick, "t_s": f.t_s, "count": f.count, "flags": f.flags, "modules": modules })
}

/// A presence as JSON.
pub fn presence_json(p: &Presence) -> Value {
    json!({ "header": header(&p.header), "id": p.id, "kappa": p.kappa, "motor_health": p.motor_health, "cell": [p.cell_q, p.cell_r],
            "leader_seen": p.leader_seen, "flags": p.flags, "health_value": p.health_value, "mass_kg": p.mass_kg,
            "epoch_seen": p.epoch_seen, "t_s": p.t_s })
}

/// A command as JSON (its membership only).
pub fn command_json(c: &ArrayCommand) -> Value {
    let n = c.members().len();
    json!({ "header": header(&c.header), "epoch": c.epoch, "membership_version": c.membership_version, "tick": c.tick, "t_s": c.t_s,
            "leader_id": c.leader_id, "count": c.count, "ids": c.members(), "u": &c.u[..n], "payload": c.payload,
            "landing": c.landing, "landing_plan": c.landing_plan,
            "ramps": c.ramps.iter().filter(|r| r.id != 0).map(|r| json!({ "id": r.id, "out": r.out, "since_s": r.since_s })).collect::<Vec<_>>() })
}

/// A motor setpoint as JSON.
pub fn setpoint_json(s: &MotorSetpoint) -> Value {
    json!({ "header": header(&s.header), "epoch": s.epoch, "tick": s.tick, "command_tick": s.command_tick, "u": s.u, "id": s.id,
            "leader_id": s.leader_id, "hold": s.hold })
}

/// An event as JSON.
pub fn event_json(e: &Event) -> Value {
    json!({ "header": header(&e.header), "t_s": e.t_s, "kind": e.kind, "id": e.id, "leader": e.leader, "epoch": e.epoch,
            "value": e.value, "text": e.text() })
}

/// A world or admin request as JSON.
pub fn request_json(r: &WorldRequest) -> Value {
    json!({ "header": header(&r.header), "request_id": r.request_id, "value": r.value, "kind": r.kind, "kappa": r.kappa, "id": r.id,
            "cell": [r.cell_q, r.cell_r], "fault": r.fault })
}

/// A response as JSON.
pub fn response_json(r: &WorldResponse) -> Value {
    json!({ "header": header(&r.header), "request_id": r.request_id, "ok": r.ok, "t_s": r.t_s, "message": r.message() })
}

fn drain<T: mrfa_shared::codec::Codec>(
    sub: &mut dyn Subscriber<T>,
    hash: u32,
    to_json: fn(&T) -> Value,
    out: &mut impl Write,
    limit: usize,
) -> Result<usize> {
    let mut n = 0;
    while n < limit
        && let Some(f) = sub.try_recv()?
    {
        if f.header().array_hash == hash {
            writeln!(out, "{}", to_json(&f))?;
            n += 1;
        }
    }
    Ok(n)
}

/// Prints frames of `channel` (a segment: sensors, presence, command, motor, events, …) of the
/// running array `array` as JSON lines until `count` frames or `duration_s` have passed.
pub fn echo(array: &str, channel: &str, count: Option<usize>, duration_s: f64, targs: &TransportArgs) -> Result<()> {
    let Some(ch) = Channel::parse(channel) else {
        let names: Vec<&str> = Channel::ALL.iter().map(|c| c.segment()).collect();
        bail!("unknown channel {channel:?}; channels: {}", names.join(", "));
    };
    let (t, _) = crate::live::open_running(array, "echo", targs)?;
    let hash = name_hash(array);
    let mut inbox = t.listener(Inbox::Monitor)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let until = Instant::now() + Duration::from_secs_f64(duration_s.max(0.0));
    let mut printed = 0;
    macro_rules! run {
        ($ty:ty, $f:expr) => {{
            let mut sub = t.observer::<$ty>(ch)?;
            while Instant::now() < until && count.is_none_or(|c| printed < c) {
                printed += drain(&mut *sub, hash, $f, &mut out, count.map_or(usize::MAX, |c| c - printed))?;
                out.flush()?;
                inbox.wait(Duration::from_millis(2))?; // an observer: never on a control path
            }
        }};
    }
    match ch {
        Channel::Sensors => run!(SensorFrame, sensors_json),
        Channel::Presence => run!(Presence, presence_json),
        Channel::Command => run!(ArrayCommand, command_json),
        Channel::Motor => run!(MotorSetpoint, setpoint_json),
        Channel::Events => run!(Event, event_json),
        Channel::WorldRequest | Channel::Admin | Channel::Supervisor => run!(WorldRequest, request_json),
        Channel::WorldResponse | Channel::AdminReply | Channel::SupervisorReply => run!(WorldResponse, response_json),
    }
    Ok(())
}
