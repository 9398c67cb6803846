//! The agent process shell: moves frames between the transport and the [`AgentCore`].

use crate::{
    agent::{AgentConfig, AgentCore, Outbox},
    io::{Motor, Sensors, SimMotor, SimSensors},
};
use anyhow::{Context, Result};
use mrfa_shared::{
    channels::{Channel, Inbox},
    transport::Transport,
    wire::{
        agent_to_all::{Event, Presence},
        coordinator_to_agent::ArrayCommand,
        world::{WorldRequest, WorldResponse},
    },
};
use std::{
    io::Write,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// How long an agent waits for its peers before electing among whoever it has seen.
const DISCOVERY_TIMEOUT: Duration = Duration::from_secs(2);
/// Wake-up period while no sensor frames arrive (pre-mission presence and election).
const IDLE_PERIOD: Duration = Duration::from_millis(10);

/// Runs an agent until `shutdown` is set. Prints `ready` on stdout once its ports are open.
pub fn run(cfg: AgentConfig, transport: &impl Transport, shutdown: &AtomicBool) -> Result<AgentCore> {
    let mut presence_pub = transport.publisher::<Presence>(Channel::Presence).context("failed to open presence")?;
    let mut presence_sub = transport.subscriber::<Presence>(Channel::Presence)?;
    let mut command_pub = transport.publisher::<ArrayCommand>(Channel::Command)?;
    let mut command_sub = transport.subscriber::<ArrayCommand>(Channel::Command)?;
    let mut events = transport.publisher::<Event>(Channel::Events)?;
    let mut wake_agents = transport.notifier(Inbox::Agents)?;
    let mut admin_sub = transport.subscriber::<WorldRequest>(Channel::Admin)?;
    let mut admin_replies = transport.publisher::<WorldResponse>(Channel::AdminReply)?;
    let mut admin_seen = transport.subscriber::<WorldResponse>(Channel::AdminReply)?;
    let mut wake_monitor = transport.notifier(Inbox::Monitor)?;
    // Every agent wakes on sensor frames and on commands. Waking followers on commands only
    // halves their wake-ups but was measured slower (p50 124 → 223 µs on the bare floor, N = 6):
    // a follower woken by the sensor frame is usually still running when the command lands.
    let mut inbox = transport.listeners(&[Inbox::Sensors, Inbox::Agents])?;
    let mut motor = SimMotor::open(transport)?;
    let mut sensors = SimSensors::open(transport)?;
    let mut core = AgentCore::new(cfg);
    println!("ready");
    std::io::stdout().flush().ok();
    let started = Instant::now();
    let mut last_idle = Instant::now() - IDLE_PERIOD;
    let mut mission_running = false;
    while !shutdown.load(Ordering::Relaxed) {
        inbox.wait(IDLE_PERIOD)?;
        let mut out = Outbox::default();
        let frame = sensors.latest()?;
        if let Some(f) = &frame {
            core.advance_clock(f);
        }
        while let Some(p) = presence_sub.try_recv()? {
            core.on_presence(&p, &mut out);
        }
        if core.wants_liveness() {
            let alive = transport.live_agents();
            core.on_liveness(alive.as_deref());
        }
        if let Some(frame) = frame {
            mission_running = true;
            core.on_sensors(&frame, &mut out);
        } else if !mission_running && last_idle.elapsed() >= IDLE_PERIOD {
            last_idle = Instant::now();
            core.on_idle(started.elapsed() > DISCOVERY_TIMEOUT, &mut out);
        }
        flush(&mut out, &mut *presence_pub, &mut *command_pub, &mut *events, &mut *wake_agents, &mut motor)?;
        while let Some(c) = command_sub.try_recv()? {
            core.on_command(&c, &mut out);
        }
        while let Some(r) = admin_seen.try_recv()? {
            core.on_admin_reply(&r);
        }
        while let Some(req) = admin_sub.try_recv()? {
            core.on_admin(&req, &mut out);
        }
        for r in out.replies.drain(..) {
            admin_replies.publish(&r)?;
            wake_monitor.notify()?;
        }
        flush(&mut out, &mut *presence_pub, &mut *command_pub, &mut *events, &mut *wake_agents, &mut motor)?;
        if core.has_left() {
            break; // detach committed: the plant has released this module
        }
    }
    Ok(core)
}

fn flush(
    out: &mut Outbox,
    presence: &mut dyn mrfa_shared::transport::Publisher<Presence>,
    command: &mut dyn mrfa_shared::transport::Publisher<ArrayCommand>,
    events: &mut dyn mrfa_shared::transport::Publisher<Event>,
    wake_agents: &mut dyn mrfa_shared::transport::Notifier,
    motor: &mut impl Motor,
) -> Result<()> {
    if let Some(p) = out.presence.take() {
        presence.publish(&p)?;
    }
    if let Some(c) = out.command.take() {
        command.publish(&c)?;
        wake_agents.notify()?;
    }
    for sp in out.setpoints.drain(..) {
        motor.apply(&sp)?;
    }
    for e in out.events.drain(..) {
        events.publish(&e)?;
    }
    Ok(())
}
