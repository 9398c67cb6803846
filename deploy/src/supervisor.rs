//! The launcher's supervisor: executes fault-injection and reconfiguration actions
//! (ARCHITECTURE.md §4) — scheduled ones while plant-sim holds the mission clock at the
//! event's tick, live ones (`mrfa kill | fault | attach | detach`) as they come.
//!
//! Every action goes through the components that own the decision: the leader validates
//! attaches and detaches (admin channel), the plant docks and releases bodies and injects motor
//! faults (world channel), and the supervisor only starts and signals processes.

use crate::{
    mesh::{FlightTransport, Slot},
    process::{Launch, Ready, Running, role_command, spawn},
    requests::action_of,
};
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
        agent_to_all::{Event, EventKind, Presence},
        world::{AdminKind, Answer, RequestKind, WorldRequest, WorldResponse},
    },
};
use serde::Serialize;
use std::{
    path::{Path, PathBuf},
    sync::mpsc,
    time::{Duration, Instant},
};

/// How long the supervisor waits for an answer of the plant or the leader (wall time).
mod actions;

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
    /// Presences, until the array has agreed on a leader ([`Supervisor::stop_watching_presences`]).
    pub presence: Option<Box<dyn Subscriber<Presence>>>,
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
            presence: Some(t.subscriber(Channel::Presence)?),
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
    /// Newest mission time the plant answered with [s] ([`Supervisor::clock`]: the launcher
    /// does not take the sensor frames, 1 a tick, to know it).
    pub t_s: f64,
    /// Newest presence per module, until the presences stop being watched.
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

    /// Closes the presence subscription: the launcher reads presences only to see the array
    /// agree on a leader at start. The agents send them all-to-all every 2 ms; over Zenoh each
    /// one also sent to the launcher is a TCP write in the agent and a callback here (3 a tick
    /// at N = 6), and on iceoryx2 a queue more per sample. [`Supervisor::presence`] keeps the
    /// last ones seen.
    pub fn stop_watching_presences(&mut self) {
        self.ports.presence = None;
    }

    /// Drains presences (while watched) and events.
    pub fn poll(&mut self) -> Result<()> {
        if let Some(sub) = &mut self.ports.presence {
            while let Some(p) = sub.try_recv()? {
                if p.header.array_hash == self.hash {
                    self.presence.insert(p.id, p);
                }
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
                self.note_response(&r);
                if r.request_id == req.request_id && r.header.array_hash == self.hash {
                    return Ok((r.done(), r.message().to_string()));
                }
            }
            self.poll()?;
            if Instant::now() >= deadline {
                bail!("plant-sim did not answer request {} (kind {}) within {ANSWER_TIMEOUT:?}", req.request_id, req.kind);
            }
            self.ports.inbox.wait(Duration::from_millis(5))?;
        }
    }

    /// Notes the mission time a plant's answer carries.
    pub fn note_response(&mut self, r: &WorldResponse) {
        if r.header.array_hash == self.hash {
            self.t_s = self.t_s.max(r.t_s);
        }
    }

    /// The plant's mission time now: asks it ([`RequestKind::Clock`]) and waits for the
    /// answer (within a tick while the clock runs) [s].
    pub fn clock(&mut self) -> Result<f64> {
        let req = self.next_request(RequestKind::Clock.into(), 0);
        self.plant(req)?;
        Ok(self.t_s)
    }

    /// Sends a fire-and-forget request to the plant (pause, resume, start, stop, clock).
    pub fn send(&mut self, kind: RequestKind, id: ModuleId) -> Result<u64> {
        let req = self.next_request(kind.into(), id);
        self.ports.requests.publish(&req)?;
        self.ports.wake_plant.notify()?;
        Ok(req.request_id)
    }

    /// Sends an admin request and waits for the leader's answer and its text.
    fn leader(&mut self, req: WorldRequest) -> Result<(Answer, String)> {
        self.ports.admin.publish(&req)?;
        self.ports.wake_agents.notify()?;
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            while let Some(r) = self.ports.admin_replies.try_recv()? {
                if r.request_id == req.request_id && r.header.array_hash == self.hash {
                    let answer = r.answer().map_err(|e| anyhow!("leader's answer to request {}: {e}", req.request_id))?;
                    return Ok((answer, r.message().to_string()));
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
            self.send(RequestKind::Resume, silent)?;
        }
        Ok(())
    }

    /// Waits until the mission clock reaches `t_s` (bounded by `timeout` wall time).
    fn wait_mission(&mut self, t_s: f64, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while self.clock()? < t_s {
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

    /// Executes an action and records it. Scheduled actions run with the clock held; it is
    /// resumed afterwards.
    pub fn execute(&mut self, action: &Action, scheduled_at: Option<f64>) -> ActionRecord {
        self.poll().ok();
        let scheduled = scheduled_at.is_some();
        // A live request is stamped with the plant's clock now (its last answer if it does
        // not answer: the action is still carried out and recorded).
        let t_s = match scheduled_at {
            Some(t) => t,
            None => self.clock().unwrap_or(self.t_s),
        };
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
            EventKind::Action,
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
                replies.publish(&WorldResponse::new(Header::new(self.hash, 0, 0), req.request_id, Answer::Refused, &why))?;
                return Ok(());
            }
        };
        let rec = self.execute(&action, None);
        replies.publish(&WorldResponse::new(Header::new(self.hash, 0, 0), req.request_id, rec.ok.into(), &rec.message))?;
        Ok(())
    }
}
