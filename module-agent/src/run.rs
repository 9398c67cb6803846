//! The agent process shell: moves frames between the transport and the [`AgentCore`].

use crate::{
    agent::{AgentConfig, AgentCore, Outbox},
    barrier::LockstepBarrier,
    io::{Motor, Sensors, SimMotor, SimSensors},
    settle::{SETTLE_POLL, Settle, stalled},
    wake::Wake,
};
use anyhow::{Context, Result};
use mrfa_shared::{
    alloc_count::{TickAllocations, allocations},
    channels::{Channel, Inbox},
    cpu_window::{CpuWindow, WARMUP_TICKS},
    transport::{Listener, Notifier, Publisher, Subscriber, Transport},
    wire::{
        agent_to_all::{Event, Presence},
        coordinator_to_agent::ArrayCommand,
        plant_to_agent::{SensorFrame, frame_flags},
        world::{WorldRequest, WorldResponse},
    },
};
use std::{
    io::Write,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// How long an agent waits without hearing of a new peer before electing among whoever it has
/// seen (it elects at once when it has seen every module of the array file). Counted from the
/// last new peer, not from its own start: 61 agents take longer than this to start on two
/// vCPUs, and a fixed timeout had the first ones elect among the first few started (hex-61:
/// #15, then #22, #23 and #31 claimed in turn before the clock started).
const DISCOVERY_TIMEOUT: Duration = Duration::from_secs(2);
/// Wake-up period while no sensor frames arrive (pre-mission presence and election).
const IDLE_PERIOD: Duration = Duration::from_millis(10);
/// Before the mission, an agent announces itself (and elects) every [`IDLE_PERIOD`], but at
/// most every this much per module of the array: presences before the clock starts then cost
/// the machine O(N) receptions a second, not O(N²) (61 agents every 10 ms kept both vCPUs busy,
/// and the agents still starting, not yet real-time, waited seconds to run).
const IDLE_PER_MODULE: Duration = Duration::from_millis(1);
/// Longest wait for a peer's presence in lockstep over a non-causal transport: well under the
/// plant's guard (1 s), so that the plant does not give up on agents that are waiting, and long
/// enough to outlast a scheduling stall of a live peer on a loaded machine.
/// (250 ms ran out under CI's load — hex-19 over three routers in network namespaces, tick
/// p99 281 ms — and the leader, seeing every peer late in mission time, stood down: a spurious
/// election in `partition-split`.)
const BARRIER_GUARD: Duration = Duration::from_millis(600);
/// Poll period of that wait (presences raise no inbox event).
const BARRIER_POLL: Duration = Duration::from_micros(50);
/// A liveness answer slower than this is logged (it is on the tick path).
const LIVENESS_SLOW: Duration = Duration::from_millis(5);
/// A stall this long is logged (whatever the transport; over Zenoh the links are drained too).
const LONG_STALL: Duration = Duration::from_millis(50);

/// Allocations of the process per handled tick, after the warm-up, by the role it had.
#[derive(Debug, Clone, Copy, Default)]
pub struct RoleAllocations {
    /// Ticks it led.
    pub leader: TickAllocations,
    /// Ticks it followed.
    pub follower: TickAllocations,
    /// CPU over all of those ticks.
    pub cpu: CpuWindow,
}

/// The process's ports, opened once.
struct Ports {
    presence_pub: Box<dyn Publisher<Presence>>,
    presence_sub: Box<dyn Subscriber<Presence>>,
    command_pub: Box<dyn Publisher<ArrayCommand>>,
    command_sub: Box<dyn Subscriber<ArrayCommand>>,
    events: Box<dyn Publisher<Event>>,
    wake_agents: Box<dyn Notifier>,
    admin_sub: Box<dyn Subscriber<WorldRequest>>,
    admin_replies: Box<dyn Publisher<WorldResponse>>,
    admin_seen: Box<dyn Subscriber<WorldResponse>>,
    wake_monitor: Box<dyn Notifier>,
    inbox: Box<dyn Listener>,
    motor: SimMotor,
    sensors: SimSensors,
}

impl Ports {
    fn open(transport: &impl Transport) -> Result<Self> {
        Ok(Self {
            presence_pub: transport.publisher(Channel::Presence).context("failed to open presence")?,
            presence_sub: transport.subscriber(Channel::Presence)?,
            command_pub: transport.publisher(Channel::Command)?,
            command_sub: transport.subscriber(Channel::Command)?,
            events: transport.publisher(Channel::Events)?,
            wake_agents: transport.notifier(Inbox::Agents)?,
            admin_sub: transport.subscriber(Channel::Admin)?,
            admin_replies: transport.publisher(Channel::AdminReply)?,
            admin_seen: transport.subscriber(Channel::AdminReply)?,
            wake_monitor: transport.notifier(Inbox::Monitor)?,
            // In this order: the bits of [`crate::wake`]. Which of them wake the agent depends
            // on its standing ([`Wake::next`]).
            inbox: transport.listeners(&[Inbox::Sensors, Inbox::Agents])?,
            motor: SimMotor::open(transport)?,
            sensors: SimSensors::open(transport)?,
        })
    }

    /// Publishes what the core produced: presence, command (waking the agents), setpoints to
    /// the motor, events.
    fn flush(&mut self, out: &mut Outbox) -> Result<()> {
        if let Some(p) = out.presence.take() {
            self.presence_pub.publish(&p)?;
        }
        if let Some(c) = out.command.take() {
            self.command_pub.publish(&c)?;
            self.wake_agents.notify()?;
        }
        for sp in out.setpoints.drain(..) {
            self.motor.apply(&sp)?;
        }
        for e in out.events.drain(..) {
            self.events.publish(&e)?;
        }
        Ok(())
    }
}

/// Before the mission: when this agent last announced itself and last heard of a new module.
struct Discovery {
    known: usize,
    discovered: Instant,
    last_idle: Instant,
    idle_every: Duration,
    mission_running: bool,
}

/// Runs the agent until shutdown or a committed detach; returns its core and its allocations.
/// Prints `ready` on stdout once its ports are open. `lockstep`: the plant runs in lockstep
/// (over a non-causal transport the agent then follows its peers' presences, [`crate::barrier`]).
/// `journal`: keep a coordinator journal ([`crate::journal`]) in this file, each tick's
/// records written before its command is published (a kill loses no published command).
pub fn run(
    cfg: AgentConfig,
    transport: &impl Transport,
    lockstep: bool,
    journal: Option<(crate::journal::Header, std::fs::File)>,
    shutdown: &AtomicBool,
) -> Result<(AgentCore, RoleAllocations)> {
    let mut ports = Ports::open(transport)?;
    // Lockstep over a network: the agent keeps in step with its peers' presences.
    let mut barrier = (lockstep && !transport.causal()).then(LockstepBarrier::default);
    let mut cfg = cfg;
    cfg.tuning.causal_transport = transport.causal();
    let idle_every = IDLE_PERIOD.max(IDLE_PER_MODULE * cfg.array.modules.len() as u32);
    let mut core = AgentCore::new(cfg);
    let mut journal_file = journal.map(|(header, file)| {
        core.keep_journal(&header);
        file
    });
    println!("ready");
    std::io::stdout().flush().ok();
    let mut discovery = Discovery {
        known: core.known_modules(),
        discovered: Instant::now(),
        last_idle: Instant::now() - idle_every,
        idle_every,
        mission_running: false,
    };
    // Reused every wake-up (no allocation per tick on the hot path).
    let mut presences: Vec<Presence> = Vec::new();
    let mut allocs = RoleAllocations::default();
    // One outbox for the life of the process: each flush empties it and it keeps its capacity.
    let mut out = Outbox::default();
    // The allocation count at the wake-up of the last tick handled after the warm-up, and
    // whether it led then.
    let mut span: Option<(u64, bool)> = None;
    while !shutdown.load(Ordering::Relaxed) {
        let wake = Wake::next(core.leader() == core.id(), IDLE_PERIOD);
        let asked = Instant::now();
        ports.inbox.wait_on(wake.mask, wake.timeout)?;
        let woke = Instant::now();
        let allocs_before = allocations();
        // How much longer than asked this agent was away: not running (stopped, starved).
        let overslept = (woke - asked).saturating_sub(wake.timeout);
        if overslept > LONG_STALL {
            eprintln!("module-agent {}: did not run for {:.0} ms (scheduling stall)", core.id(), overslept.as_secs_f64() * 1e3);
        }
        let (frame, taken) = receive(&mut ports, &mut core, barrier.as_mut(), &mut presences, overslept, transport, &mut out)?;
        let handled = frame.as_ref().map(|f| f.tick);
        act(&mut core, frame, taken, lockstep, &mut discovery, &mut out);
        if let Some(file) = &mut journal_file {
            core.write_journal(|bytes| file.write_all(bytes)).context("failed to write the coordinator journal")?;
        }
        exchange(&mut ports, &mut core, &mut out)?;
        if handled.is_some_and(|k| k >= WARMUP_TICKS) {
            // A tick's allocations run from its wake-up to the next tick's: a follower's second
            // wake-up (for the command, where it publishes its setpoint) and the transport's
            // threads count too. Counting the frame's wake-up alone missed those: a follower
            // read 0.67-1.05 a tick where every one of its ticks allocates at least once.
            if let Some((since, led)) = span.replace((allocs_before, core.leader() == core.id())) {
                let role = if led { &mut allocs.leader } else { &mut allocs.follower };
                role.add_span(since, allocs_before);
            }
            allocs.cpu.tick();
        }
        if core.has_left() {
            break; // detach committed: the plant has released this module
        }
    }
    Ok((core, allocs))
}

/// One wake-up's input: the newest sensor frame (its mission clock advanced), the presences
/// (in lockstep over a network after the peers' of the last tick, [`await_peers`]; back from a
/// stall after the links have settled, [`settle`]) and a liveness answer when the core asks.
/// Returns the frame to act on and when it was taken.
fn receive(
    ports: &mut Ports,
    core: &mut AgentCore,
    barrier: Option<&mut LockstepBarrier>,
    presences: &mut Vec<Presence>,
    mut overslept: Duration,
    transport: &impl Transport,
    out: &mut Outbox,
) -> Result<(Option<SensorFrame>, Instant)> {
    let mut frame = ports.sensors.latest()?;
    let mut taken = Instant::now();
    if let Some(f) = &frame {
        core.advance_clock(f);
    }
    presences.clear();
    while let Some(p) = ports.presence_sub.try_recv()? {
        presences.push(p);
    }
    if let Some(barrier) = barrier {
        overslept = overslept.max(await_peers(frame.as_ref(), core, &mut *ports.presence_sub, presences, barrier, transport)?);
    }
    let resumed = stalled(overslept) && !transport.causal();
    if resumed {
        let began = Instant::now();
        settle(&mut frame, &mut ports.sensors, &mut *ports.presence_sub, presences, core)?;
        taken = Instant::now();
        if let Some(f) = &frame {
            core.advance_clock(f);
        }
        let at = frame.as_ref().map_or_else(|| "no frame yet".to_string(), |f| format!("then handles frame {}", f.tick));
        eprintln!(
            "module-agent {}: did not run for {:.0} ms; drained the links for {:.1} ms before acting ({at})",
            core.id(),
            overslept.as_secs_f64() * 1e3,
            began.elapsed().as_secs_f64() * 1e3
        );
    }
    for p in presences.iter() {
        core.on_presence(p, out);
    }
    if resumed && let Some(f) = &frame {
        core.on_stall(f, overslept.as_secs_f64(), out);
    }
    if core.wants_liveness() {
        let asked = Instant::now();
        core.on_liveness(|id| transport.agent_alive(id));
        let took = asked.elapsed();
        if took > LIVENESS_SLOW {
            eprintln!("module-agent {}: the transport's liveness answer took {:.1} ms", core.id(), took.as_secs_f64() * 1e3);
        }
    }
    Ok((frame, taken))
}

/// Acts on the frame taken at `taken` (the tick), or before the mission announces itself and
/// elects.
fn act(core: &mut AgentCore, frame: Option<SensorFrame>, taken: Instant, lockstep: bool, d: &mut Discovery, out: &mut Outbox) {
    if let Some(frame) = frame {
        d.mission_running = true;
        core.on_sensors(&frame, out);
        // From taking the frame, not from handing it to the core: a stall while the presences
        // or the liveness answer were handled makes what is computed from it just as old.
        let took = taken.elapsed();
        if !lockstep && stalled(took) {
            // Stopped between taking the frame and publishing: what it computed is old, and
            // others may have taken over meanwhile (a resumed leader published its old epoch's
            // command; bench failover, STOP). Dropped; the next frame's gap does the rest.
            eprintln!(
                "module-agent {}: did not run for {:.0} ms while handling frame {}: its command and setpoint are dropped",
                core.id(),
                took.as_secs_f64() * 1e3,
                frame.tick
            );
            out.command = None;
            out.setpoints.clear();
        }
    } else if !d.mission_running && d.last_idle.elapsed() >= d.idle_every {
        d.last_idle = Instant::now();
        if core.known_modules() > d.known {
            (d.known, d.discovered) = (core.known_modules(), Instant::now());
        }
        core.on_idle(d.discovered.elapsed() > DISCOVERY_TIMEOUT, out);
    }
}

/// Publishes the tick's output, then takes commands and admin traffic and publishes what they
/// produced (a follower's setpoint from the leader's command of this tick).
fn exchange(ports: &mut Ports, core: &mut AgentCore, out: &mut Outbox) -> Result<()> {
    ports.flush(out)?;
    while let Some(c) = ports.command_sub.try_recv()? {
        core.on_command(&c, out);
    }
    while let Some(r) = ports.admin_seen.try_recv()? {
        core.on_admin_reply(&r);
    }
    while let Some(req) = ports.admin_sub.try_recv()? {
        core.on_admin(&req, out);
    }
    for r in out.replies.drain(..) {
        ports.admin_replies.publish(&r)?;
        ports.wake_monitor.notify()?;
    }
    ports.flush(out)
}

/// Back from a stall on a non-causal transport ([`crate::settle`]): polls the links, handing
/// nothing to the core, until the plant's stream is steady and the presences are as new as
/// the newest frame. `frame` ends as the newest frame; every presence received is kept in
/// `presences`, in order.
fn settle(
    frame: &mut Option<SensorFrame>,
    sensors: &mut impl Sensors,
    presence_sub: &mut dyn Subscriber<Presence>,
    presences: &mut Vec<Presence>,
    core: &AgentCore,
) -> Result<()> {
    let newest = |f: &Option<SensorFrame>| f.as_ref().filter(|f| core.accepts(*f)).map(|f| (f.tick, f.t_s));
    let newest_presence = |ps: &[Presence]| ps.iter().filter(|p| core.accepts(*p) && p.id != core.id()).map(|p| p.t_s).reduce(f64::max);
    let mut s = Settle::new(newest(frame).map(|n| n.0));
    let began = Instant::now();
    loop {
        std::thread::sleep(SETTLE_POLL);
        if let Some(f) = sensors.latest()? {
            *frame = Some(f);
        }
        while let Some(p) = presence_sub.try_recv()? {
            presences.push(p);
        }
        if s.poll(began.elapsed(), newest(frame), newest_presence(presences), core.presence_period_s()) {
            return Ok(());
        }
    }
}

/// Lockstep over a non-causal transport ([`crate::barrier`]): before frame k is handled,
/// every fresh docked peer whose process is alive has been heard from with the presence it
/// sent while handling k − 1 (or the one before, by its cadence). Every presence in
/// `presences` is noted; those received while waiting are added to it. No wait when this
/// agent did not handle k − 1 itself (it just started, or was stopped): it cannot be in step
/// then anyway.
fn await_peers(
    frame: Option<&SensorFrame>,
    core: &AgentCore,
    presence_sub: &mut dyn Subscriber<Presence>,
    presences: &mut Vec<Presence>,
    barrier: &mut LockstepBarrier,
    transport: &impl Transport,
) -> Result<Duration> {
    let Some(f) =
        frame.filter(|f| f.flags & frame_flags::LOCKSTEP != 0 && f.tick > 0 && core.last_tick() == Some(f.tick - 1) && core.accepts(*f))
    else {
        // No frame to keep in step for: only note the presences.
        presences.iter().filter(|p| core.accepts(*p)).for_each(|p| barrier.on_presence(p.id, p.t_s));
        return Ok(Duration::ZERO);
    };
    let period_s = core.presence_period_s();
    let deadline = Instant::now() + BARRIER_GUARD;
    let mut from = 0;
    let mut overslept = Duration::ZERO;
    loop {
        for p in &presences[from..] {
            if core.accepts(p) {
                barrier.on_presence(p.id, p.t_s);
            }
        }
        from = presences.len();
        // Peers already stale are not waited for: the membership drops them anyway, and a
        // network that delays their presences must not also stall the mission clock.
        let expected = core.fresh_peers().into_iter().filter(|id| transport.agent_alive(*id) != Some(false));
        let missing = barrier.missing(f.t_s, period_s, expected);
        if missing.is_empty() {
            return Ok(overslept);
        }
        if Instant::now() >= deadline {
            eprintln!(
                "module-agent {}: no presence of {missing:?} for frame {} within {} ms: not waited for until they speak again",
                core.id(),
                f.tick,
                BARRIER_GUARD.as_millis()
            );
            barrier.give_up(&missing);
            return Ok(overslept);
        }
        // Presences wake nobody (they are not per tick): poll.
        let asked = Instant::now();
        std::thread::sleep(BARRIER_POLL);
        overslept = overslept.max(asked.elapsed().saturating_sub(BARRIER_POLL));
        while let Some(p) = presence_sub.try_recv()? {
            presences.push(p);
        }
    }
}
