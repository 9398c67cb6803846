//! One control tick of an agent: the election round, the coordinator role when it leads
//! ([`crate::leader_role`]), the commands it follows (fencing, S3) and the hold / fail-safe
//! policy when none arrives.

use super::{AgentCore, Outbox};
use crate::{
    election::{Transition, View},
    fault_detect::probe,
    hold::HoldTuning,
    leader_role::{RoleSetup, Roster},
    membership::Member,
};
use mrfa_shared::wire::{
    Frame, Reject,
    agent_to_all::EventKind,
    agent_to_plant::{Hold, MotorSetpoint},
    coordinator_to_agent::ArrayCommand,
    plant_to_agent::{SensorFrame, frame_flags},
};

impl AgentCore {
    /// One election round ([`crate::election`]) over this agent's membership view.
    pub(super) fn elect(&mut self, out: &mut Outbox) {
        if !self.discovery_done {
            return;
        }
        let live_count = self.live_members().count();
        let timeout = self.cfg.tuning.member_timeout_s;
        let suspect = self.suspect_s();
        // Reused round after round (the tick path allocates nothing).
        let mut eligible = std::mem::take(&mut self.eligible_buf);
        eligible.clear();
        eligible.extend(
            self.membership
                .live_iter(self.now_s, (2.0 * timeout).max(suspect))
                .filter(|m| self.docked.contains_key(&m.spec.id) && !self.transport_dead.contains(&m.spec.id) && !self.is_leaving(m))
                .copied(),
        );
        let followed = self.election.fencing().leader;
        let view = View {
            now_s: self.now_s,
            me: self.cfg.me.id,
            timeout_s: timeout,
            suspect_s: suspect,
            live_count,
            docked_count: self.docked.len(),
            predecessor_dead: self.transport_dead.contains(&followed),
            predecessor_last_s: self.membership.get(followed).map_or(f64::NEG_INFINITY, |m| m.last_seen_s).max(self.hold.last_command_s()),
            causal: self.cfg.tuning.causal_transport,
            rule: self.cfg.scenario.election.rule,
            eligible: &eligible,
            followed_is_live: self.membership.get(followed).is_some_and(|m| self.believed(m, suspect) && !self.is_leaving(m)),
            last_command_s: self.hold.last_command_s(),
            reported_leader: self
                .live_members()
                .filter(|m| m.spec.id != self.cfg.me.id && m.leader_seen != 0)
                .max_by_key(|m| m.epoch_seen)
                .map_or(0, |m| m.leader_seen),
        };
        let transition = self.election.decide(&view);
        self.eligible_buf = eligible;
        self.on_transition(transition, out);
    }

    /// Acts on a change of own leadership: the coordinator role starts afresh or ends.
    pub(super) fn on_transition(&mut self, t: Option<Transition>, out: &mut Outbox) {
        let me = self.cfg.me.id;
        match t {
            None => {}
            Some(Transition::Claimed { term, epoch }) => {
                self.reset_role(true);
                let e = self.event(EventKind::Elected, term as f64, &format!("module {me} leads in term {term} (epoch {epoch})"));
                out.events.push(e);
            }
            Some(Transition::StoodDown { epoch, why }) => {
                self.reset_role(false);
                let text = format!("module {me} stands down from epoch {epoch}: {why}");
                let e = self.event(EventKind::StoodDown, epoch as f64, &text);
                out.events.push(e);
            }
        }
    }

    /// Leadership began or ended: the coordinator role starts afresh, and the journal says so.
    fn reset_role(&mut self, forget_members: bool) {
        self.leader_role.reset(forget_members);
        if let Some(j) = &mut self.journal {
            j.reset(forget_members);
        }
    }

    /// Advances the mission clock to a valid sensor frame's time before its tick is handled, so
    /// that presences drained in the same wake-up are stamped with the current time (an agent
    /// that was descheduled must not see everyone as stale).
    pub fn advance_clock(&mut self, f: &SensorFrame) {
        if f.check(self.hash).is_ok() && f.t_s > self.now_s {
            self.now_s = f.t_s;
        }
    }

    /// The shell saw this agent not run for `away_s` of wall time (its waits overran:
    /// [`crate::settle`]) and now holds frame `f`. If frames were published meanwhile, it is
    /// back from a gap whatever their mission-time distance (a backlog drained after a stop can
    /// resume 4 ms after the last frame handled): it yields, listens before commanding, and
    /// stands down if a newer epoch has been seen. A starved agent the plant waited for
    /// (lockstep: nothing published meanwhile) is unaffected.
    pub fn on_stall(&mut self, f: &SensorFrame, away_s: f64, out: &mut Outbox) {
        if f.check(self.hash).is_err() || self.last_tick.is_none_or(|k| f.tick <= k + 1) {
            return;
        }
        let back = format!("did not run for {:.0} ms", away_s * 1e3);
        let t = self.election.back_from_gap(self.now_s, self.cfg.tuning.member_timeout_s, &back);
        self.on_transition(t, out);
    }

    /// Handles the sensor frame of a control tick. One function (~85 lines): the tick path in
    /// its order (check, membership, election, role, own setpoint, events), each step a call.
    pub fn on_sensors(&mut self, f: &SensorFrame, out: &mut Outbox) {
        if let Err(r) = f.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if self.last_tick.is_some_and(|k| f.tick <= k) {
            return; // already handled
        }
        let first = self.last_tick.is_none();
        let gap = f.t_s - self.last_frame_s;
        self.now_s = f.t_s;
        self.last_frame_s = f.t_s;
        self.last_tick = Some(f.tick);
        self.discovery_done = true;
        // Over a network a stopped agent gets, when it resumes, everything that queued up on
        // each link, each at its own pace: frames more than a member timeout behind its peers'
        // presences are a backlog. It does not act on them (no election, no command: what it
        // sees is old), and once caught up it is treated as back from a gap (below).
        let timeout = self.cfg.tuning.member_timeout_s;
        let behind = self.peers_clock_s - f.t_s > timeout;
        let caught_up = self.lagging && !behind;
        self.lagging = behind;
        if first && f.t_s > self.cfg.tuning.member_timeout_s {
            // Started mid-flight (attached, restarted): listen for one member timeout before
            // it may claim, so that it finds the leader instead of competing with it.
            self.election.joined_mid_flight(self.now_s, self.cfg.tuning.member_timeout_s);
        } else if gap > timeout || caught_up {
            // This agent was not running (hung, stopped, descheduled) for longer than the
            // member timeout: the others may have moved on. It waits one timeout before it
            // may claim again; if it led and anyone has seen a newer epoch (the presences
            // drained before this frame say so), it stands down before commanding — never
            // with its old epoch. If nobody took over, it goes on (fencing keeps that safe).
            // The presences that would show a newer epoch need not arrive before the first
            // frame (after a network partition heals they come by another route): it listens
            // for one member timeout before it commands again, so that its old epoch is
            // never applied after a takeover (a healed partition in tests/multihost.rs); and it
            // commands only under a lease, a quorum of presences sent within a member timeout
            // (none naming a newer epoch, or it stands down: `Election::may_command`).
            if gap > self.cfg.scenario.environment.esc_timeout_s {
                // Its ESC has timed out: holding its old setpoints would be a surprise.
                self.hold.forget();
            }
            let back = if caught_up {
                "caught up with its peers".to_string()
            } else {
                format!("resumed after {:.0} ms without frames", gap * 1e3)
            };
            let t = self.election.back_from_gap(self.now_s, timeout, &back);
            self.on_transition(t, out);
        }
        self.detect_fault(f, out);
        self.refresh_self();
        if !behind {
            self.elect(out);
            // The lease: live members are those whose presence was *sent* within a timeout.
            let (supporters, docked) = (self.live_members().count(), self.docked.len());
            if self.election.may_command(self.now_s, supporters, docked, self.cfg.scenario.election.rule) {
                self.lead(f, out);
            }
        }
        if out.presence.is_none() && self.now_s - self.last_presence_s >= self.cfg.tuning.presence_period_s - 1e-9 {
            self.last_presence_s = self.now_s;
            out.presence = Some(self.presence());
        }
        self.maybe_hold(f.tick, out);
        if f.flags & frame_flags::LOCKSTEP != 0 {
            // Published after this frame's command (if leading) and hold: the plant steps once
            // every live agent has acknowledged and every commanded member has answered.
            let header = self.header();
            let fencing = self.election.fencing();
            out.setpoints.push(MotorSetpoint {
                header,
                epoch: fencing.epoch,
                tick: f.tick,
                command_tick: self.hold.last_command_tick().unwrap_or(0),
                membership_version: self.accepted_membership_version,
                u: 0.0,
                id: self.cfg.me.id,
                leader_id: fencing.leader,
                hold: Hold::Ack.into(),
                _pad: [0; 3],
            });
        }
    }

    /// ESC telemetry against what reached the ESC (see [`crate::fault_detect`]).
    pub(super) fn detect_fault(&mut self, f: &SensorFrame, out: &mut Outbox) {
        let Some(reading) = f.reading(self.cfg.me.id) else { return };
        // What acted over the last tick is what the ESC reports it followed, not the agent's
        // last setpoint: on a loaded machine that one can reach the plant a tick late, and the
        // older setpoint held meanwhile read as a weak motor (false Degraded verdicts, issue 12).
        let commanded = (reading.esc_failsafe == 0).then_some(reading.esc_input);
        if let Some(h) = self.detector.update(f.tick, reading.esc_output, commanded) {
            self.own_health = h;
            let text = format!("module {}: motor {h:?} (from ESC telemetry)", self.cfg.me.id);
            let e = self.event(EventKind::Health, h.to_wire().0 as u8 as f64, &text);
            out.events.push(e);
            // Announce at once: the leader reallocates on the tick it hears of it.
            self.last_presence_s = self.now_s;
            out.presence = Some(self.presence());
        }
    }

    /// The roster the coordinator role works on now.
    pub(super) fn roster<'a>(&'a self, live: &'a [Member]) -> Roster<'a> {
        Roster { now_s: self.now_s, docked: &self.docked, live, leaving: &self.leaving, last_u: &self.last_u }
    }

    /// The coordinator role's tick ([`crate::leader_role`]): its notes become events.
    pub(super) fn lead(&mut self, f: &SensorFrame, out: &mut Outbox) {
        let mut live = std::mem::take(&mut self.believed_buf);
        self.believed_into(&mut live);
        let setup = RoleSetup { me: self.cfg.me.id, params: &self.cfg.array.params, scenario: &self.cfg.scenario, gains: &self.cfg.gains };
        let roster = Roster { now_s: self.now_s, docked: &self.docked, live: &live, leaving: &self.leaving, last_u: &self.last_u };
        let epoch = self.election.claimed().unwrap_or(0);
        let mut notes = Vec::new();
        let inherited = self.journal.as_ref().and_then(|_| self.leader_role.pending_inheritance());
        let frame = (f.tick, f.t_s, f.reading(self.cfg.me.id));
        let command = self.leader_role.tick(&setup, &roster, &self.transport_dead, epoch, frame, &mut notes);
        if let Some(j) = &mut self.journal {
            j.tick(&roster, inherited, epoch, frame, command.as_ref());
        }
        for n in notes {
            let mut e = self.event(n.kind, n.value, &n.text);
            if n.about != 0 {
                e.id = n.about;
            }
            out.events.push(e);
        }
        if let Some(mut cmd) = command {
            cmd.header = self.header();
            out.command = Some(cmd);
        }
        self.believed_buf = live;
    }

    /// Handles a received command.
    pub fn on_command(&mut self, c: &ArrayCommand, out: &mut Outbox) {
        if let Err(r) = c.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if c.header.sender != c.leader_id || c.leader_id == 0 {
            self.rejects.count(Reject::UnknownModule);
            return;
        }
        let me = self.cfg.me.id;
        let verdict = self.election.on_command(self.now_s, me, self.cfg.tuning.member_timeout_s, c.epoch, c.leader_id);
        self.on_transition(verdict.stood_down, out);
        // A command computed more than a member timeout ago (queued while this agent was
        // stopped, or behind a slow link) is no control output for now, whatever its epoch —
        // its leader would not count as live either. This bounds how long a dead leader's
        // in-flight commands can drive a motor ([`crate::election::Takeover`]).
        if !verdict.admitted || c.t_s < self.now_s - self.cfg.tuning.member_timeout_s - 1e-9 {
            self.stale_commands += 1;
            return;
        }
        for (&id, &u) in c.members().iter().zip(c.u.iter()) {
            self.last_u.insert(id, (c.t_s, u));
        }
        let Some(u) = c.slot(me) else { return }; // S3: never act on a membership without me
        self.election.accept(c.epoch, c.leader_id);
        self.accepted_membership_version = c.membership_version;
        self.leader_role.inherit(c);
        self.hold.on_command(c.tick, c.t_s, u, self.cfg.tuning.hold_window_s);
        if let Some((ms, text)) = self.hold_log.on_command(self.now_s) {
            let e = self.event(EventKind::Holding, ms, &text);
            out.events.push(e);
        }
        let u = probe(self.own_health, u, c.t_s);
        let header = self.header();
        out.setpoints.push(MotorSetpoint {
            header,
            epoch: c.epoch,
            tick: c.tick,
            command_tick: c.tick,
            membership_version: c.membership_version,
            u,
            id: me,
            leader_id: c.leader_id,
            hold: 0,
            _pad: [0; 3],
        });
    }

    /// No valid command for the previous tick: hold the recent average, then ramp down
    /// ([`crate::hold`]).
    pub(super) fn maybe_hold(&mut self, tick: u64, out: &mut Outbox) {
        let t = &self.cfg.tuning;
        let tuning =
            HoldTuning { grace_s: t.hold_grace_s, window_s: t.hold_window_s, timeout_s: t.hold_timeout_s, ramp_per_s: t.ramp_per_s };
        let Some(step) = self.hold.step(self.now_s, &tuning) else { return };
        let last = step.command_tick;
        if let Some((ms, text)) = self.hold_log.on_hold(self.now_s, &step) {
            let e = self.event(EventKind::Holding, ms, &text);
            out.events.push(e);
        }
        let header = self.header();
        let fencing = self.election.fencing();
        out.setpoints.push(MotorSetpoint {
            header,
            epoch: fencing.epoch,
            tick,
            command_tick: last,
            membership_version: self.accepted_membership_version,
            u: step.u,
            id: self.cfg.me.id,
            leader_id: fencing.leader,
            hold: if step.failsafe { Hold::Failsafe } else { Hold::Hold }.into(),
            _pad: [0; 3],
        });
    }
}
