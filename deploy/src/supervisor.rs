//! The launcher's supervisor: executes fault-injection and reconfiguration actions
//! (ARCHITECTURE.md §4) — scheduled ones while plant-sim holds the mission clock at the
//! event's tick, live ones (`mrfa kill | fault | attach | detach`) as they come.
//!
//! Every action goes through the components that own the decision: the leader validates
//! attaches and detaches (admin channel), the plant docks and releases bodies and injects motor
//! faults (world channel), and the supervisor only starts and signals processes.

use crate::launcher::{FlightTransport, Launch, Ready, Running, Slot, role_command, spawn};
use anyhow::{Result, anyhow, bail};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    array::ArrayConfig,
    channels::{Channel, Inbox},
    events::{Action, FaultSpec, HostRef, Signal},
    lattice::disconnected_cells,
    transport::{Listener, Notifier, Publisher, Subscriber, Transport},
    wire::{
        Header,
        agent_to_all::{Event, Presence, event_kind},
        plant_to_agent::SensorFrame,
        world::{WorldRequest, WorldResponse, admin, kind},
    },
};
use serde::Serialize;
use std::{
    path::{Path, PathBuf},
    sync::mpsc,
    time::{Duration, Instant},
};

/// How long the supervisor waits for an answer of the plant or the leader (wall time).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a (re)started agent may take to open its ports.
const READY_TIMEOUT: Duration = Duration::from_secs(20);
/// Mission time after a leaving module's ramp before the plant releases it (2.5 motor time
/// constants: its thrust has settled at its own weight).
const RELEASE_MARGIN_S: f64 = 0.05;

/// One executed action (summary.json and events.jsonl).
#[derive(Debug, Clone, Serialize)]
pub struct ActionRecord {
    /// Mission time it took effect [s].
    pub t_s: f64,
    /// Kind (`kill`, `hang`, `resume`, `restart`, `fault`, `attach`, `detach`, `gust`, `cut`,
    /// `heal`).
    pub kind: String,
    /// Module.
    pub id: ModuleId,
    /// Done (false: refused, with the reason in `message`).
    pub ok: bool,
    /// What happened.
    pub message: String,
    /// Scheduled by the scenario (false: a live CLI request).
    pub scheduled: bool,
    /// The fault injected (fault actions only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault: Option<FaultSpec>,
    /// The host cut or healed (`h1` …) and the modules it carries (cut and heal only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host: Option<(String, Vec<ModuleId>)>,
}

/// The ports the supervisor uses.
pub struct Ports {
    /// World requests to the plant.
    pub requests: Box<dyn Publisher<WorldRequest>>,
    /// The plant's answers.
    pub responses: Box<dyn Subscriber<WorldResponse>>,
    /// Admin requests to the agents.
    pub admin: Box<dyn Publisher<WorldRequest>>,
    /// The leader's answers.
    pub admin_replies: Box<dyn Subscriber<WorldResponse>>,
    /// Sensor frames (mission time).
    pub sensors: Box<dyn Subscriber<SensorFrame>>,
    /// Presences.
    pub presence: Box<dyn Subscriber<Presence>>,
    /// Events.
    pub events: Box<dyn Subscriber<Event>>,
    /// Wakes the plant.
    pub wake_plant: Box<dyn Notifier>,
    /// Wakes the agents.
    pub wake_agents: Box<dyn Notifier>,
    /// Our inbox.
    pub inbox: Box<dyn Listener>,
}

impl Ports {
    /// Opens every port on `t`.
    pub fn open(t: &impl Transport) -> Result<Self> {
        Ok(Self {
            requests: t.publisher(Channel::WorldRequest)?,
            responses: t.subscriber(Channel::WorldResponse)?,
            admin: t.publisher(Channel::Admin)?,
            admin_replies: t.subscriber(Channel::AdminReply)?,
            sensors: t.subscriber(Channel::Sensors)?,
            presence: t.subscriber(Channel::Presence)?,
            events: t.subscriber(Channel::Events)?,
            wake_plant: t.notifier(Inbox::Plant)?,
            wake_agents: t.notifier(Inbox::Agents)?,
            inbox: t.listener(Inbox::Monitor)?,
        })
    }
}

/// The supervisor of one flight.
pub struct Supervisor {
    /// Ports.
    pub ports: Ports,
    hash: u32,
    instance: String,
    out: PathBuf,
    base: ArrayConfig,
    /// Modules docked now, ascending id.
    pub docked: Vec<ModuleSpec>,
    agent_launch: Launch,
    transport: FlightTransport,
    hosts: crate::hosts::Hosts,
    lockstep: bool,
    journal: bool,
    realtime: mrfa_shared::realtime::RealtimeMode,
    scenario_file: PathBuf,
    gains_file: PathBuf,
    /// Child processes (plant first).
    pub children: Vec<Running>,
    ready_tx: mpsc::Sender<Ready>,
    ready_rx: mpsc::Receiver<Ready>,
    request_id: u64,
    /// Every event received so far.
    pub events: Vec<Event>,
    /// Newest mission time seen [s].
    pub t_s: f64,
    /// Newest presence per module.
    pub presence: std::collections::BTreeMap<ModuleId, Presence>,
    /// The mission clock is held by a scheduled event.
    pub paused: bool,
    /// Actions executed.
    pub log: Vec<ActionRecord>,
    array_files: usize,
    /// The host the last `cut` of `leader` cut off (what a `heal` of `leader` brings back).
    cut_leader_host: Option<u8>,
    /// The host the last cut or heal acted on, and its modules (for its record).
    last_partition: Option<(String, Vec<ModuleId>)>,
    /// The scenario's column ramp [s].
    ramp_s: f64,
}

/// What the supervisor is started with.
pub struct SupervisorSetup {
    /// Instance name.
    pub instance: String,
    /// Run folder.
    pub out: PathBuf,
    /// The array at start.
    pub array: ArrayConfig,
    /// How agents are started.
    pub agent_launch: Launch,
    /// Scenario file in the run folder.
    pub scenario_file: PathBuf,
    /// Gains file in the run folder.
    pub gains_file: PathBuf,
    /// The flight's transport (each agent's arguments).
    pub transport: FlightTransport,
    /// Where agents run.
    pub hosts: crate::hosts::Hosts,
    /// The plant runs in lockstep (agents are told, see `module-agent --lockstep`).
    pub lockstep: bool,
    /// Each agent keeps a coordinator journal next to its log (`agent-N[.K].journal`, for
    /// `mrfa replay`).
    pub journal: bool,
    /// Real-time scheduling asked of the agents.
    pub realtime: mrfa_shared::realtime::RealtimeMode,
    /// The scenario's column ramp [s] (`control.ramp_s`): a leaving module is ramped out to
    /// its own weight before the plant releases it.
    pub ramp_s: f64,
}

impl Supervisor {
    /// A supervisor over `ports`.
    pub fn new(setup: SupervisorSetup, ports: Ports, ready: (mpsc::Sender<Ready>, mpsc::Receiver<Ready>)) -> Self {
        let hash = mrfa_shared::wire::name_hash(&setup.instance);
        Self {
            ports,
            hash,
            docked: setup.array.modules.clone(),
            instance: setup.instance,
            out: setup.out,
            base: setup.array,
            agent_launch: setup.agent_launch,
            transport: setup.transport,
            hosts: setup.hosts,
            lockstep: setup.lockstep,
            journal: setup.journal,
            realtime: setup.realtime,
            ramp_s: setup.ramp_s,
            scenario_file: setup.scenario_file,
            gains_file: setup.gains_file,
            children: Vec::new(),
            ready_tx: ready.0,
            ready_rx: ready.1,
            request_id: 0,
            events: Vec::new(),
            t_s: 0.0,
            presence: Default::default(),
            paused: false,
            log: Vec::new(),
            array_files: 0,
            cut_leader_host: None,
            last_partition: None,
        }
    }

    /// A sender for readiness lines of new children.
    pub fn ready_sender(&self) -> mpsc::Sender<Ready> {
        self.ready_tx.clone()
    }

    /// Waits for `n` readiness lines.
    pub fn wait_ready(&mut self, n: usize, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        let mut ready = 0;
        while ready < n {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.ready_rx.recv_timeout(left.min(Duration::from_millis(100))) {
                Ok((pid, realtime)) => {
                    if let Some(c) = self.children.iter_mut().find(|c| c.info.pid == pid) {
                        c.info.realtime = realtime;
                    }
                    ready += 1;
                }
                Err(_) if Instant::now() >= deadline => {
                    bail!("only {ready} of {n} processes became ready within {timeout:?} (logs in {}/logs)", self.out.display())
                }
                Err(_) => {
                    for c in self.children.iter_mut() {
                        if let Ok(Some(status)) = c.child.try_wait()
                            && !c.exited
                        {
                            c.exited = true;
                            bail!(
                                "{} {:?} exited during start-up ({status}); see {}/logs",
                                c.info.role,
                                c.info.module_id,
                                self.out.display()
                            );
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Drains sensor frames, presences and events.
    pub fn poll(&mut self) -> Result<()> {
        while let Some(f) = self.ports.sensors.try_recv()? {
            if f.header.array_hash == self.hash {
                self.t_s = self.t_s.max(f.t_s);
            }
        }
        while let Some(p) = self.ports.presence.try_recv()? {
            if p.header.array_hash == self.hash {
                self.presence.insert(p.id, p);
            }
        }
        while let Some(e) = self.ports.events.try_recv()? {
            if e.header.array_hash == self.hash {
                self.events.push(e);
            }
        }
        Ok(())
    }

    fn next_request(&mut self, kind: u8, id: ModuleId) -> WorldRequest {
        self.request_id += 1;
        WorldRequest { header: Header::new(self.hash, 0, self.request_id), request_id: self.request_id, kind, id, ..Default::default() }
    }

    /// Sends a request to the plant and waits for its answer.
    pub fn plant(&mut self, req: WorldRequest) -> Result<(bool, String)> {
        self.ports.requests.publish(&req)?;
        self.ports.wake_plant.notify()?;
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            while let Some(r) = self.ports.responses.try_recv()? {
                if r.request_id == req.request_id && r.header.array_hash == self.hash {
                    return Ok((r.ok == 1, r.message().to_string()));
                }
            }
            self.poll()?;
            if Instant::now() >= deadline {
                bail!("plant-sim did not answer request {} (kind {}) within {ANSWER_TIMEOUT:?}", req.request_id, req.kind);
            }
            self.ports.inbox.wait(Duration::from_millis(5))?;
        }
    }

    /// Sends a fire-and-forget request to the plant (pause, resume, start, stop).
    pub fn send(&mut self, kind: u8, id: ModuleId) -> Result<u64> {
        let req = self.next_request(kind, id);
        self.ports.requests.publish(&req)?;
        self.ports.wake_plant.notify()?;
        Ok(req.request_id)
    }

    /// Sends an admin request and waits for the leader's answer: (code, text) with code 1
    /// done, 0 refused, 2 ask again (hand-over).
    fn leader(&mut self, req: WorldRequest) -> Result<(u8, String)> {
        self.ports.admin.publish(&req)?;
        self.ports.wake_agents.notify()?;
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            while let Some(r) = self.ports.admin_replies.try_recv()? {
                if r.request_id == req.request_id && r.header.array_hash == self.hash {
                    return Ok((r.ok, r.message().to_string()));
                }
            }
            self.poll()?;
            if Instant::now() >= deadline {
                bail!("no leader answered within {ANSWER_TIMEOUT:?} (is a leader elected?)");
            }
            self.ports.inbox.wait(Duration::from_millis(5))?;
        }
    }

    /// Resumes a clock held by a scheduled event; `silent` is a module the plant should not
    /// wait for in lockstep (it was just killed or stopped).
    pub fn resume(&mut self, silent: ModuleId) -> Result<()> {
        if self.paused {
            self.paused = false;
            self.send(kind::RESUME, silent)?;
        }
        Ok(())
    }

    /// Waits until the mission clock reaches `t_s` (bounded by `timeout` wall time).
    fn wait_mission(&mut self, t_s: f64, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while self.t_s < t_s {
            if Instant::now() >= deadline {
                bail!("the mission clock did not reach t = {t_s:.3} s within {timeout:?}");
            }
            self.ports.inbox.wait(Duration::from_millis(2))?;
            self.poll()?;
        }
        Ok(())
    }

    fn child_of(&mut self, id: ModuleId) -> Option<&mut Running> {
        self.children.iter_mut().rev().find(|c| c.info.module_id == Some(id) && !c.exited)
    }

    /// Writes the array as docked now; returns its path (for agents started from now on).
    fn array_file(&mut self) -> Result<PathBuf> {
        self.array_files += 1;
        let p = self.out.join(format!("config/array-{}.toml", self.array_files));
        std::fs::write(&p, self.base.with_modules_toml(&self.docked))?;
        Ok(p)
    }

    /// `initial`: started with the array (dials only the processes started before it, so no
    /// two peers dial each other at once); later (restart, attach): dials everyone.
    /// It writes its drop report next to `log` (`agent-N[.K].json`), and its journal.
    fn agent_command(&self, array_file: &Path, id: ModuleId, initial: bool, log: &Path) -> std::process::Command {
        let mut agent = role_command(&self.agent_launch, "module-agent");
        agent
            .arg("--array")
            .arg(array_file)
            .args(["--id", &id.to_string()])
            .arg("--scenario")
            .arg(&self.scenario_file)
            .arg("--gains")
            .arg(&self.gains_file)
            .args(["--instance", &self.instance])
            .args(["--realtime", &self.realtime.to_string()])
            .arg("--report")
            .arg(log.with_extension("json"));
        if self.lockstep {
            agent.arg("--lockstep");
        }
        if self.journal {
            agent.arg("--journal").arg(log.with_extension("journal"));
        }
        // Peers: the launcher, the plant and the docked modules' agents.
        let mut peers = vec![Slot::Launcher, Slot::Plant];
        peers.extend(self.docked.iter().filter(|m| !initial || m.id < id).map(|m| Slot::Agent(m.id)));
        let transport = self.transport.args_for(Slot::Agent(id), &peers).to_args();
        self.hosts.of_module(id).cloned().unwrap_or_default().command(&agent, &transport, Some(id))
    }

    fn start_agent(&mut self, id: ModuleId) -> Result<()> {
        let array_file = self.array_file()?;
        let n = self.children.iter().filter(|c| c.info.module_id == Some(id)).count();
        let log = self.out.join(format!("logs/agent-{id}{}.log", if n == 0 { String::new() } else { format!(".{n}") }));
        let agent = self.agent_command(&array_file, id, false, &log);
        let running = spawn(agent, "module-agent", Some(id), &log, self.ready_sender())?;
        self.children.push(running);
        self.wait_ready(1, READY_TIMEOUT)
    }

    /// Starts the agents of the modules docked at start.
    pub fn start_agents(&mut self, array_file: &Path) -> Result<()> {
        for m in self.docked.clone() {
            let log = self.out.join(format!("logs/agent-{}.log", m.id));
            let agent = self.agent_command(array_file, m.id, true, &log);
            let running = spawn(agent, "module-agent", Some(m.id), &log, self.ready_sender())?;
            self.children.push(running);
        }
        Ok(())
    }

    /// Executes `action`; returns the module the plant should stop waiting for and the text.
    fn run_action(&mut self, action: &Action) -> Result<(ModuleId, String)> {
        use nix::sys::signal::Signal as Sig;
        match *action {
            Action::Kill { id, signal } => {
                let child = self.child_of(id).ok_or_else(|| anyhow!("module {id} has no running agent"))?;
                let pid = nix::unistd::Pid::from_raw(child.info.pid as i32);
                let sig = match signal {
                    Signal::Kill => Sig::SIGKILL,
                    Signal::Stop => Sig::SIGSTOP,
                    Signal::Cont => Sig::SIGCONT,
                };
                nix::sys::signal::kill(pid, sig).map_err(|e| anyhow!("kill {sig} of module {id} (pid {pid}): {e}"))?;
                if signal == Signal::Kill {
                    let _ = child.child.wait(); // reaped: the transport sees it dead at once
                    child.exited = true;
                }
                let silent = if signal == Signal::Cont { 0 } else { id };
                Ok((silent, format!("module {id}: {sig} sent to pid {pid}")))
            }
            Action::Restart { id } => {
                if !self.docked.iter().any(|m| m.id == id) {
                    bail!("module {id} is not docked");
                }
                if self.child_of(id).is_some_and(|c| !matches!(c.child.try_wait(), Ok(Some(_)))) {
                    bail!("module {id}'s agent is still running (kill it first)");
                }
                self.start_agent(id)?;
                Ok((0, format!("module {id}: agent restarted")))
            }
            Action::Fault { id, fault } => {
                let (code, value) = fault.code();
                let mut req = self.next_request(kind::FAULT, id);
                req.fault = code;
                req.value = value;
                let (ok, msg) = self.plant(req)?;
                if !ok {
                    bail!("{msg}");
                }
                Ok((0, msg))
            }
            Action::Gust { .. } | Action::Payload { .. } | Action::PayloadDrop => {
                // Plant-only: the request carries everything (the modules are not told).
                let next = self.next_request(0, 0);
                let (ok, msg) = self.plant(request_of(action, next.header, next.request_id))?;
                if !ok {
                    bail!("{msg}");
                }
                Ok((0, msg))
            }
            Action::Attach { spec } => {
                let mut req = self.next_request(admin::CHECK_ATTACH, spec.id);
                (req.cell_q, req.cell_r, req.kappa) = (spec.cell.q, spec.cell.r, spec.hand.kappa());
                let (code, msg) = self.leader(req)?;
                if code != 1 {
                    bail!("{msg}");
                }
                let mut dock = self.next_request(kind::ATTACH, spec.id);
                (dock.cell_q, dock.cell_r, dock.kappa) = (spec.cell.q, spec.cell.r, spec.hand.kappa());
                let (ok, plant_msg) = self.plant(dock)?;
                if !ok {
                    bail!("{plant_msg}");
                }
                let at = self.docked.partition_point(|m| m.id < spec.id);
                self.docked.insert(at, spec);
                self.start_agent(spec.id)?;
                Ok((0, format!("{msg}; {plant_msg}; agent started")))
            }
            Action::Detach { id } => self.detach(id),
            Action::Cut { host } | Action::Heal { host } => self.partition(action, host),
        }
    }

    /// The module leading now, as the newest election says (0: none yet).
    fn current_leader(&self) -> ModuleId {
        self.events.iter().rev().find(|e| e.kind == event_kind::ELECTED).map_or(0, |e| e.id)
    }

    /// Cuts or heals a host with the hosts file's commands.
    fn partition(&mut self, action: &Action, host: HostRef) -> Result<(ModuleId, String)> {
        let cut = matches!(action, Action::Cut { .. });
        let n = match (host, cut) {
            (HostRef::Index(n), _) => n,
            (HostRef::Leader, true) => {
                let leader = self.current_leader();
                let n = self.hosts.index_of_module(leader).ok_or_else(|| anyhow!("no host carries the leader (module {leader})"))?;
                self.cut_leader_host = Some(n);
                n
            }
            (HostRef::Leader, false) => self.cut_leader_host.take().ok_or_else(|| anyhow!("heal of leader: no leader's host was cut"))?,
        };
        let place = self.hosts.hosts.get(n as usize - 1).ok_or_else(|| anyhow!("no host h{n} ({} hosts)", self.hosts.hosts.len()))?;
        let what = format!("{} h{n}", action.kind());
        crate::hosts::run_command(&what, if cut { &place.cut } else { &place.heal })?;
        self.last_partition = Some((format!("h{n}"), place.modules.clone()));
        let leader = match (host, cut) {
            (HostRef::Leader, true) => format!(" (the leader's host, module {})", self.current_leader()),
            (HostRef::Leader, false) => " (the cut leader's host)".to_string(),
            _ => String::new(),
        };
        Ok((0, format!("host h{n}{leader} with modules {:?} {}", place.modules, if cut { "cut off" } else { "back" })))
    }

    fn detach(&mut self, id: ModuleId) -> Result<(ModuleId, String)> {
        if !self.docked.iter().any(|m| m.id == id) {
            bail!("detach refused: module {id} is not docked");
        }
        let rest: Vec<_> = self.docked.iter().filter(|m| m.id != id).map(|m| m.cell).collect();
        if !disconnected_cells(&rest).is_empty() {
            bail!("detach refused: without module {id} the array would split in two");
        }
        let mut handed_over = false;
        let msg = loop {
            let req = self.next_request(admin::PREPARE_DETACH, id);
            let (code, msg) = self.leader(req)?;
            match code {
                1 => break msg,
                2 if !handed_over => {
                    // The leader leaves: let the clock run until another module leads.
                    handed_over = true;
                    self.resume(0)?;
                    let t0 = self.t_s;
                    self.wait_mission(t0 + 0.05, ANSWER_TIMEOUT)?;
                }
                2 => bail!("detach of the leader {id}: no other module took over"),
                _ => bail!("{msg}"),
            }
        };
        // The leader ramps the module's share out to its own weight (docs/control.md): once
        // it carries only itself, the plant releases the body and the rest feel nothing.
        self.resume(0)?;
        let t0 = self.t_s;
        self.wait_mission(t0 + self.ramp_s + RELEASE_MARGIN_S, ANSWER_TIMEOUT)?;
        let release = self.next_request(kind::DETACH, id);
        let (ok, plant_msg) = self.plant(release)?;
        if !ok {
            bail!("{plant_msg}");
        }
        let commit = self.next_request(admin::COMMIT_DETACH, id);
        let _ = self.leader(commit);
        self.docked.retain(|m| m.id != id);
        // The agent exits by itself on the commit; make sure.
        let deadline = Instant::now() + Duration::from_secs(3);
        if let Some(c) = self.child_of(id) {
            while !matches!(c.child.try_wait(), Ok(Some(_))) {
                if Instant::now() >= deadline {
                    let _ = c.child.kill();
                    let _ = c.child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(2)); // reaping a child, not a control path
            }
            c.exited = true;
        }
        Ok((0, format!("{msg}; {plant_msg}; agent exited")))
    }

    /// Executes an action and records it. Scheduled actions run with the clock held; it is
    /// resumed afterwards.
    pub fn execute(&mut self, action: &Action, scheduled_at: Option<f64>) -> ActionRecord {
        self.poll().ok();
        let scheduled = scheduled_at.is_some();
        let t_s = scheduled_at.unwrap_or(self.t_s);
        let (ok, message, silent) = match self.run_action(action) {
            Ok((silent, m)) => (true, m, silent),
            Err(e) => (false, format!("{e:#}"), 0),
        };
        if scheduled {
            let _ = self.resume(silent);
        }
        let fault = match *action {
            Action::Fault { fault, .. } => Some(fault),
            _ => None,
        };
        let host = if ok { self.last_partition.take() } else { None };
        let rec = ActionRecord { t_s, kind: action.kind().into(), id: action.id(), ok, message, scheduled, fault, host };
        self.log.push(rec.clone());
        let ev = Event::new(
            Header::new(self.hash, 0, 0),
            t_s,
            event_kind::ACTION,
            action.id(),
            0,
            0,
            if ok { 1.0 } else { 0.0 },
            &format!("{}: {}", action.kind(), rec.message),
        );
        self.events.push(ev);
        rec
    }

    /// Answers a `mrfa kill | fault | attach | detach` request.
    pub fn serve(&mut self, req: &WorldRequest, replies: &mut dyn Publisher<WorldResponse>) -> Result<()> {
        let action = match action_of(req) {
            Ok(a) => a,
            Err(why) => {
                replies.publish(&WorldResponse::new(Header::new(self.hash, 0, 0), req.request_id, false, &why))?;
                return Ok(());
            }
        };
        let rec = self.execute(&action, None);
        replies.publish(&WorldResponse::new(Header::new(self.hash, 0, 0), req.request_id, rec.ok, &rec.message))?;
        Ok(())
    }
}

/// The action a supervisor request asks for.
pub fn action_of(req: &WorldRequest) -> Result<Action, String> {
    use mrfa_shared::{Cell, Hand};
    let id = req.id;
    Ok(match req.kind {
        kind::KILL => Action::Kill { id, signal: Signal::from_code(req.fault).ok_or(format!("unknown signal code {}", req.fault))? },
        kind::RESTART => Action::Restart { id },
        kind::FAULT => Action::Fault {
            id,
            fault: match req.fault {
                0 => FaultSpec::Clear,
                1 => FaultSpec::Off,
                2 => FaultSpec::Stuck(req.value),
                3 => FaultSpec::Degrade(req.value),
                c => return Err(format!("unknown fault code {c}")),
            },
        },
        kind::ATTACH => Action::Attach {
            spec: ModuleSpec {
                id,
                cell: Cell::new(req.cell_q, req.cell_r),
                hand: Hand::from_kappa(req.kappa).ok_or_else(|| format!("handedness code {} is neither 1 (ccw) nor 2 (cw)", req.kappa))?,
            },
        },
        kind::DETACH => Action::Detach { id },
        kind::GUST => Action::Gust { force_n: req.value },
        kind::PAYLOAD => Action::Payload { mass_kg: req.value, pos_m: [req.x_m, req.y_m] },
        kind::PAYLOAD_DROP => Action::PayloadDrop,
        kind::CUT | kind::HEAL => {
            let host = match id {
                0 => HostRef::Leader,
                n => HostRef::Index(u8::try_from(n).map_err(|_| format!("host index {n} is not h1 … h255"))?),
            };
            if req.kind == kind::CUT { Action::Cut { host } } else { Action::Heal { host } }
        }
        k => return Err(format!("unknown supervisor request kind {k}")),
    })
}

/// The request for `action` (what `mrfa kill | fault | attach | detach` send).
pub fn request_of(action: &Action, header: Header, request_id: u64) -> WorldRequest {
    let mut r = WorldRequest { header, request_id, id: action.id(), ..Default::default() };
    match *action {
        Action::Kill { signal, .. } => (r.kind, r.fault) = (kind::KILL, signal.code()),
        Action::Restart { .. } => r.kind = kind::RESTART,
        Action::Fault { fault, .. } => {
            r.kind = kind::FAULT;
            (r.fault, r.value) = fault.code();
        }
        Action::Attach { spec } => {
            r.kind = kind::ATTACH;
            (r.cell_q, r.cell_r, r.kappa) = (spec.cell.q, spec.cell.r, spec.hand.kappa());
        }
        Action::Detach { .. } => r.kind = kind::DETACH,
        Action::Gust { force_n } => (r.kind, r.value) = (kind::GUST, force_n),
        Action::Payload { mass_kg, pos_m: [x, y] } => (r.kind, r.value, r.x_m, r.y_m) = (kind::PAYLOAD, mass_kg, x, y),
        Action::PayloadDrop => r.kind = kind::PAYLOAD_DROP,
        Action::Cut { host } | Action::Heal { host } => {
            r.kind = if matches!(action, Action::Cut { .. }) { kind::CUT } else { kind::HEAL };
            r.id = match host {
                HostRef::Leader => 0,
                HostRef::Index(n) => n as u16,
            };
        }
    }
    r
}
