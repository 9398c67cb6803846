//! `mrfa bench failover`: failover on the wall clock. MRFA-1 hovers in real time (`mrfa up`, a
//! child process); K times the bench asks the launcher to signal the current leader (KILL or
//! STOP) and times, from that request, (a) the first claim of a new leader (the agents' first
//! word that the old one is lost), (b) the new leader's first command and (c) the setpoint of
//! the new epoch from every live module, each as the bench receives it on the same transport.
//! It then restarts (KILL) or resumes (STOP) the module, lets 2.5 s pass, and goes on. The
//! excursions come from the flight's own summary (the 2 s after each signal, mission time).
//!
//! Times include the request's hop to the launcher and the hop to the bench, so they are upper
//! bounds of what the plant saw. The bench itself runs at SCHED_FIFO 30 when permitted (below
//! the roles), so that reading the channels does not wait behind a CPU hog.

use crate::requests::request_of;
use anyhow::{Context, Result, bail};
use mrfa_shared::{
    ModuleId,
    channels::{Channel, Inbox},
    events::{Action, Signal},
    realtime::RealtimeMode,
    transport::{
        Listener, Notifier, Publisher, Subscriber, Transport,
        any::{AnyTransport, TransportArgs, TransportKind},
    },
    wire::{
        Header,
        agent_to_all::{Event, EventKind},
        agent_to_plant::{Hold, MotorSetpoint},
        coordinator_to_agent::ArrayCommand,
        name_hash,
        world::{WorldRequest, WorldResponse},
    },
};
use serde::Serialize;
use std::{
    collections::BTreeSet,
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

/// SCHED_FIFO priority of the bench itself (below the plant's 50 and the agents' 40).
const BENCH_PRIORITY: i32 = 30;
/// Longest a failover may take before the kill counts as failed [s].
const FAILOVER_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a STOPped leader stays hung.
const HANG: Duration = Duration::from_millis(300);
/// Time between kills (the summary's excursion window is 2 s).
const BETWEEN: Duration = Duration::from_millis(2500);

/// What to run.
#[derive(Debug, Clone)]
pub struct FailoverOptions {
    /// Transport of the array.
    pub transport: TransportArgs,
    /// KILL or STOP.
    pub signal: Signal,
    /// How many times the leader gets the signal.
    pub kills: usize,
    /// Real-time scheduling of the array's processes.
    pub realtime: RealtimeMode,
}

/// Percentiles [ms] (null when no sample).
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile (nearest rank).
    pub p99: Option<f64>,
    /// Largest.
    pub max: Option<f64>,
}

impl Stats {
    fn of(mut xs: Vec<f64>) -> Self {
        xs.sort_by(f64::total_cmp);
        let rank = |q: f64| (!xs.is_empty()).then(|| xs[((q * xs.len() as f64).ceil() as usize).clamp(1, xs.len()) - 1]);
        Self { p50: rank(0.5), p99: rank(0.99), max: xs.last().copied() }
    }
}

/// `mrfa bench failover --json`.
#[derive(Debug, Clone, Serialize)]
pub struct FailoverReport {
    /// iceoryx2 or zenoh.
    pub transport: &'static str,
    /// KILL or STOP.
    pub signal: &'static str,
    /// Signals sent.
    pub kills: usize,
    /// Request → first claim of a new leader [ms, wall clock].
    pub detection_ms: Stats,
    /// Request → the new leader's first command.
    pub first_command_ms: Stats,
    /// Request → a setpoint of the new epoch from every live module.
    pub applied_ms: Stats,
    /// Failovers not complete within 3 s.
    pub timeouts: usize,
    /// Worst altitude excursion in the 2 s after any signal [m] (mission time, summary.json).
    pub max_altitude_excursion_m: f64,
    /// Worst attitude excursion in the same windows [deg].
    pub max_attitude_excursion_deg: f64,
    /// 1 when the flight crashed.
    pub crashes: u64,
    /// Elections no injected action explains.
    pub spurious_elections: u64,
    /// S1-S4 held over the whole flight (`mrfa verify` on its folder).
    pub invariants_hold: bool,
    /// How many violations `mrfa verify` lists.
    pub invariant_violations: usize,
    /// What the array's processes were granted.
    pub realtime: Vec<String>,
    /// Run folder.
    pub out: PathBuf,
}

/// The array under test, seen from the bench.
struct Probe {
    _transport: AnyTransport,
    hash: u32,
    events: Box<dyn Subscriber<Event>>,
    commands: Box<dyn Subscriber<ArrayCommand>>,
    setpoints: Box<dyn Subscriber<MotorSetpoint>>,
    requests: Box<dyn Publisher<WorldRequest>>,
    replies: Box<dyn Subscriber<WorldResponse>>,
    wake_monitor: Box<dyn Notifier>,
    inbox: Box<dyn Listener>,
    /// The newest command seen.
    last_command: Option<ArrayCommand>,
    next_request: u64,
}

impl Probe {
    /// Ports on `t`, a tool's transport on the running array `array`.
    fn new(array: &str, t: AnyTransport) -> Result<Self> {
        Ok(Self {
            hash: name_hash(array),
            events: t.subscriber(Channel::Events)?,
            commands: t.subscriber(Channel::Command)?,
            setpoints: t.subscriber(Channel::Motor)?,
            requests: t.publisher(Channel::Supervisor)?,
            replies: t.subscriber(Channel::SupervisorReply)?,
            wake_monitor: t.notifier(Inbox::Monitor)?,
            // Woken by commands (agents' inbox) and setpoints (the plant's), like the roles.
            inbox: t.listeners(&[Inbox::Agents, Inbox::Plant, Inbox::Monitor])?,
            _transport: t,
            last_command: None,
            next_request: (std::process::id() as u64) << 32,
        })
    }

    /// Sends `action` to the launcher; returns the request id.
    fn request(&mut self, action: &Action) -> Result<u64> {
        self.next_request += 1;
        self.requests.publish(&request_of(action, Header::new(self.hash, 0, self.next_request), self.next_request))?;
        self.wake_monitor.notify()?;
        Ok(self.next_request)
    }

    /// Waits for the answer to request `id`.
    fn answer(&mut self, id: u64) -> Result<String> {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            while let Some(r) = self.replies.try_recv()? {
                if r.request_id == id && r.header.array_hash == self.hash {
                    return if r.done() { Ok(r.message().to_string()) } else { bail!("{}", r.message()) };
                }
            }
            if Instant::now() >= deadline {
                bail!("the launcher did not answer request {id}");
            }
            self.inbox.wait(Duration::from_millis(5))?;
        }
    }

    /// Drains the commands; the newest stays in `last_command`.
    fn drain_commands(&mut self, mut each: impl FnMut(&ArrayCommand)) -> Result<()> {
        while let Some(c) = self.commands.try_recv()? {
            if c.header.array_hash == self.hash {
                each(&c);
                self.last_command = Some(c);
            }
        }
        Ok(())
    }
}

/// One failover's times [ms] from the request: claim, first command, every live setpoint.
struct Timing {
    claim: Option<f64>,
    command: Option<f64>,
    applied: Option<f64>,
}

fn time_one(p: &mut Probe, leader: ModuleId, old_epoch: u64, live: &BTreeSet<ModuleId>, t0: Instant) -> Result<Timing> {
    let ms = |at: Instant| (at - t0).as_secs_f64() * 1e3;
    let mut t = Timing { claim: None, command: None, applied: None };
    let mut new_epoch: Option<u64> = None;
    let mut answered: BTreeSet<ModuleId> = BTreeSet::new();
    let need: BTreeSet<ModuleId> = live.iter().copied().filter(|&id| id != leader).collect();
    while t0.elapsed() < FAILOVER_TIMEOUT && (t.claim.is_none() || t.command.is_none() || t.applied.is_none()) {
        p.inbox.wait(Duration::from_millis(1))?;
        let now = Instant::now();
        while let Some(e) = p.events.try_recv()? {
            if e.header.array_hash == p.hash && e.is(EventKind::Elected) && e.epoch > old_epoch && t.claim.is_none() {
                t.claim = Some(ms(now));
            }
        }
        let mut first = None;
        p.drain_commands(|c| {
            if c.epoch > old_epoch && first.is_none() {
                first = Some(c.epoch);
            }
        })?;
        if let Some(e) = first.filter(|_| t.command.is_none()) {
            t.command = Some(ms(now));
            new_epoch = Some(e);
            t.claim.get_or_insert(ms(now));
        }
        while let Some(sp) = p.setpoints.try_recv()? {
            if sp.header.array_hash == p.hash && sp.hold == Hold::Command as u8 && new_epoch.is_some_and(|e| sp.epoch >= e) {
                answered.insert(sp.id);
            }
        }
        if t.applied.is_none() && new_epoch.is_some() && need.is_subset(&answered) {
            t.applied = Some(ms(now));
        }
    }
    Ok(t)
}

/// Waits until the array commands with every module of `want` a member again.
fn wait_for_members(p: &mut Probe, want: &BTreeSet<ModuleId>, limit: Duration) -> Result<()> {
    let deadline = Instant::now() + limit;
    loop {
        p.drain_commands(|_| {})?;
        if let Some(c) = &p.last_command
            && want.iter().all(|id| c.members().contains(id))
        {
            return Ok(());
        }
        if Instant::now() >= deadline {
            bail!("the array did not command {want:?} within {limit:?}");
        }
        p.inbox.wait(Duration::from_millis(5))?;
    }
}

fn start_up(name: &str, out: &Path, opts: &FailoverOptions, listen: Option<u16>) -> Result<Child> {
    let exe = std::env::current_exe().context("cannot find the mrfa executable")?;
    std::fs::create_dir_all(out)?;
    let mut c = Command::new(exe);
    c.args(["up", "mrfa-1", "--name", name, "--realtime", &opts.realtime.to_string(), "--out"]).arg(out);
    c.args(["--transport", opts.transport.transport.as_str()]);
    if let Some(port) = listen {
        c.args(["--zenoh-listen", &format!("tcp/127.0.0.1:{port}")]);
    }
    let log = std::fs::File::create(out.join("launcher.log"))?;
    c.stdin(Stdio::null()).stdout(Stdio::null()).stderr(log).spawn().context("failed to start mrfa up")
}

/// Runs the benchmark; prints the table or the JSON report.
pub fn bench_failover(opts: &FailoverOptions, json: bool) -> Result<FailoverReport> {
    if opts.kills == 0 {
        bail!("--kills must be at least 1");
    }
    if opts.signal == Signal::Cont {
        bail!("--signal CONT resumes; the leader gets KILL or STOP");
    }
    let zenoh = opts.transport.transport == TransportKind::Zenoh;
    let own = mrfa_shared::realtime::apply(RealtimeMode::Auto, BENCH_PRIORITY, mrfa_shared::realtime::veto_for_zenoh(zenoh))?;
    let name = format!("failover{}", std::process::id());
    let out = PathBuf::from(format!("runs/bench-failover-{}", std::process::id()));
    let reserved = match opts.transport.transport {
        TransportKind::Zenoh => Some(mrfa_shared::transport::ports::reserve_loopback_range(mrfa_shared::transport::ports::MESH_PORTS)?),
        TransportKind::Iceoryx2 => None,
    };
    let mut tool = opts.transport.clone();
    if let Some(r) = &reserved {
        tool.zenoh_connect = vec![format!("tcp/127.0.0.1:{}", r.base)];
    }
    if !json {
        eprintln!(
            "bench failover: MRFA-1 hovering in real time over {}; the leader gets SIG{} {} times (bench: {own})",
            opts.transport.transport.as_str(),
            if opts.signal == Signal::Kill { "KILL" } else { "STOP" },
            opts.kills
        );
    }
    let mut up = start_up(&name, &out, opts, reserved.as_ref().map(|r| r.base))?;
    let result = run_kills(&name, &out, opts, &tool, &mut up);
    // Stop the flight: SIGINT makes the launcher stop its children and write summary.json.
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(up.id() as i32), nix::sys::signal::Signal::SIGINT);
    let _ = up.wait();
    let (claims, commands, applied, timeouts) = result?;
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.json")).with_context(|| format!("{}: no summary.json", out.display()))?,
    )?;
    let kills: Vec<&serde_json::Value> =
        summary["events"].as_array().map(|e| e.iter().filter(|e| e["kind"] == "kill" || e["kind"] == "hang").collect()).unwrap_or_default();
    let worst = |k: &str| kills.iter().filter_map(|e| e[k].as_f64()).fold(0.0, f64::max);
    let mut realtime: Vec<String> = summary["processes"]
        .as_array()
        .map(|ps| ps.iter().filter_map(|p| p["realtime"].as_str().map(str::to_string)).collect())
        .unwrap_or_default();
    realtime.sort();
    realtime.dedup();
    let report = FailoverReport {
        transport: opts.transport.transport.as_str(),
        signal: if opts.signal == Signal::Kill { "KILL" } else { "STOP" },
        kills: opts.kills,
        detection_ms: Stats::of(claims),
        first_command_ms: Stats::of(commands),
        applied_ms: Stats::of(applied),
        timeouts,
        max_altitude_excursion_m: worst("max_altitude_excursion_m"),
        max_attitude_excursion_deg: worst("max_attitude_excursion_deg"),
        crashes: u64::from(summary["crashed"] == true),
        spurious_elections: summary["spurious_elections"].as_u64().unwrap_or(0),
        invariants_hold: ["S1", "S2", "S3", "S4"].iter().all(|k| summary["invariants"][k] == true),
        invariant_violations: summary["invariants"]["violations"].as_array().map_or(0, Vec::len),
        realtime,
        out,
    };
    std::fs::write(report.out.join("bench.json"), serde_json::to_string_pretty(&report)?)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", describe(&report));
    }
    Ok(report)
}

type Samples = (Vec<f64>, Vec<f64>, Vec<f64>, usize);

fn run_kills(name: &str, out: &Path, opts: &FailoverOptions, tool: &TransportArgs, up: &mut Child) -> Result<Samples> {
    // Up and commanding, then airborne (the hover climbs to 1.5 m by 3 s).
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut probe = loop {
        if let Some(status) = up.try_wait()? {
            bail!("mrfa up exited during start-up ({status}); see {}/launcher.log", out.display());
        }
        match crate::live::open_running(name, "bench", tool) {
            Ok((t, nodes)) if nodes.iter().any(|n| n == "launcher") && nodes.iter().filter(|n| n.starts_with("agent")).count() >= 6 => {
                break Probe::new(name, t)?;
            }
            _ if Instant::now() >= deadline => bail!("mrfa up {name} did not come up within 30 s; see {}/launcher.log", out.display()),
            _ => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    let all: BTreeSet<ModuleId> = (1..=6).collect();
    wait_for_members(&mut probe, &all, Duration::from_secs(20))?;
    std::thread::sleep(Duration::from_secs(4));
    let (mut claims, mut commands, mut applied, mut timeouts) = (Vec::new(), Vec::new(), Vec::new(), 0);
    for _ in 0..opts.kills {
        if up.try_wait()?.is_some() {
            bail!("the flight ended (crash or launcher exit); see {}", out.display());
        }
        probe.drain_commands(|_| {})?;
        let Some(c) = probe.last_command else { bail!("no command seen") };
        let (leader, old_epoch) = (c.leader_id, c.epoch);
        let live: BTreeSet<ModuleId> = c.members().iter().copied().collect();
        while probe.setpoints.try_recv()?.is_some() {}
        while probe.events.try_recv()?.is_some() {}
        let t0 = Instant::now();
        let req = probe.request(&Action::Kill { id: leader, signal: opts.signal })?;
        let t = time_one(&mut probe, leader, old_epoch, &live, t0)?;
        probe.answer(req)?;
        match (t.claim, t.command, t.applied) {
            (Some(a), Some(b), Some(c)) => {
                claims.push(a);
                commands.push(b);
                applied.push(c);
            }
            _ => timeouts += 1,
        }
        // Bring the module back as a follower.
        let back = match opts.signal {
            Signal::Stop => {
                std::thread::sleep(HANG);
                Action::Kill { id: leader, signal: Signal::Cont }
            }
            _ => Action::Restart { id: leader },
        };
        let req = probe.request(&back)?;
        probe.answer(req)?;
        wait_for_members(&mut probe, &live, Duration::from_secs(10))?;
        std::thread::sleep(BETWEEN);
    }
    Ok((claims, commands, applied, timeouts))
}

/// The human-readable table.
pub fn describe(r: &FailoverReport) -> String {
    let f = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |x| format!("{x:.1}"));
    let row = |what: &str, s: &Stats| format!("| {what} | {} | {} | {} |\n", f(s.p50), f(s.p99), f(s.max));
    let mut t = format!(
        "| SIG{} of the leader, {} times, {} (wall clock, ms) | p50 | p99 | max |\n|---|---|---|---|\n",
        r.signal, r.kills, r.transport
    );
    t += &row("request → first claim of a new leader", &r.detection_ms);
    t += &row("request → the new leader's first command", &r.first_command_ms);
    t += &row("request → new-epoch setpoint from every live module", &r.applied_ms);
    t += &format!(
        "{} failovers not complete within 3 s; worst 2 s after a signal: {:.2} cm, {:.2}° (mission time); {} crash(es); {} spurious elections; S1-S4 {}; realtime {}; folder {}\n",
        r.timeouts,
        r.max_altitude_excursion_m * 100.0,
        r.max_attitude_excursion_deg,
        r.crashes,
        r.spurious_elections,
        if r.invariants_hold {
            "hold".to_string()
        } else {
            format!("BROKEN ({} violations: mrfa verify {})", r.invariant_violations, r.out.display())
        },
        r.realtime.join(" / "),
        r.out.display()
    );
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_use_the_nearest_rank_and_are_null_without_samples() {
        let s = Stats::of((1..=100).map(f64::from).collect());
        assert_eq!((s.p50, s.p99, s.max), (Some(50.0), Some(99.0), Some(100.0)));
        let one = Stats::of(vec![7.0]);
        assert_eq!((one.p50, one.p99, one.max), (Some(7.0), Some(7.0), Some(7.0)));
        let none = Stats::of(Vec::new());
        assert_eq!((none.p50, none.p99, none.max), (None, None, None));
    }
}
