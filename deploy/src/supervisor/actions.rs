//! What each action does, step by step: kill, restart, fault, attach, the two-phase detach,
//! partitions. Every step goes through the component that owns the decision.

use super::*;
use crate::requests::request_of;

impl Supervisor {
    /// Executes `action`; returns the module the plant should stop waiting for and the text.
    pub(super) fn run_action(&mut self, action: &Action) -> Result<(ModuleId, String)> {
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
                let mut req = self.next_request(RequestKind::Fault.into(), id);
                req.fault = code.into();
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
                let mut req = self.next_request(AdminKind::CheckAttach.into(), spec.id);
                (req.cell_q, req.cell_r, req.kappa) = (spec.cell.q, spec.cell.r, spec.hand.kappa());
                let (answer, msg) = self.leader(req)?;
                if answer != Answer::Done {
                    bail!("{msg}");
                }
                let mut dock = self.next_request(RequestKind::Attach.into(), spec.id);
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
        self.events.iter().rev().find(|e| e.is(EventKind::Elected)).map_or(0, |e| e.id)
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
            let req = self.next_request(AdminKind::PrepareDetach.into(), id);
            let (answer, msg) = self.leader(req)?;
            match answer {
                Answer::Done => break msg,
                Answer::HandedOver if !handed_over => {
                    // The leader leaves: let the clock run until another module leads.
                    handed_over = true;
                    self.resume(0)?;
                    let t0 = self.clock()?;
                    self.wait_mission(t0 + 0.05, ANSWER_TIMEOUT)?;
                }
                Answer::HandedOver => bail!("detach of the leader {id}: no other module took over"),
                Answer::Refused => bail!("{msg}"),
            }
        };
        // The leader ramps the module's share out to its own weight (docs/control.md): once
        // it carries only itself, the plant releases the body and the rest feel nothing.
        self.resume(0)?;
        let t0 = self.clock()?;
        self.wait_mission(t0 + self.ramp_s + RELEASE_MARGIN_S, ANSWER_TIMEOUT)?;
        let release = self.next_request(RequestKind::Detach.into(), id);
        let (ok, plant_msg) = self.plant(release)?;
        if !ok {
            bail!("{plant_msg}");
        }
        let commit = self.next_request(AdminKind::CommitDetach.into(), id);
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
}
