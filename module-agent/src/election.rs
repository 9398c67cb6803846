//! Election of the origin module and epoch fencing (ARCHITECTURE.md §3): the whole state
//! machine of one agent, as plain functions of what it has seen and the mission time.
//!
//! * **Claim**: the most central candidate claims term + 1 of the highest epoch seen, once
//!   discovery is done, at least four modules are live, it is not yielding, and no live,
//!   commanding incumbent leads.
//! * **Sticky**: a live leader that commanded within a member timeout is not pre-empted by a
//!   more central module that comes back (a restarted or resumed agent rejoins as a follower).
//! * **Late candidate**: a member that is merely late (up to two member timeouts, not reported
//!   dead) stays a candidate, so a scheduling hiccup of the most central module does not hand
//!   the array to the next one; the leader being replaced is judged by the plain timeout.
//! * **Stand down**: on seeing a higher epoch, or a command of the same epoch from a lower id.
//! * **Lease** (quorum rule): a leader commands only while a quorum has sent it a presence
//!   within a member timeout, and a new leader waits out its predecessor's lease unless the
//!   transport reports that one dead ([`Takeover`], [`Election::may_command`]).
//! * **Fencing**: a command older than the accepted (epoch, leader), or than any epoch seen, is
//!   never applied.
//! * **Back from a gap**: an agent that did not run for longer than a member timeout yields a
//!   timeout before claiming, listens a timeout before commanding, and stands down if a newer
//!   epoch was claimed meanwhile — it never commands with an old epoch after a takeover.

use mrfa_shared::{
    ModuleId,
    lattice::most_central,
    scenario::ElectionRule,
    wire::{epoch_of, term_of},
};

use crate::membership::Member;

/// The most central live module (ties: lowest id).
pub fn choose_leader(live: &[Member]) -> Option<ModuleId> {
    let cells: Vec<_> = live.iter().map(|m| m.spec.cell).collect();
    let ids: Vec<_> = live.iter().map(|m| m.spec.id).collect();
    most_central(&cells, &ids).map(|i| ids[i])
}

/// Fewest live modules that control thrust, roll, pitch and yaw: below it nobody new claims.
pub const MIN_LIVE_TO_CLAIM: usize = 4;

/// Under [`ElectionRule::Quorum`], a leader that has seen less than a quorum for this many
/// member timeouts stands down (24 ms: a minority behind a cut stops leading ≈ 36 ms after
/// it, while the majority has claimed ≈ 12–20 ms after it; a scheduling stall does not count,
/// the presences drained after it are fresh).
pub const QUORUM_LOSS_TIMEOUTS: f64 = 2.0;

/// Whether `live` of `docked` modules may lead under `rule`: a strict majority, or exactly
/// half when the leader in office is among them (`with_leader`).
pub fn has_quorum(rule: ElectionRule, live: usize, docked: usize, with_leader: bool) -> bool {
    match rule {
        ElectionRule::Live4 => true,
        ElectionRule::Quorum => 2 * live > docked || (2 * live == docked && with_leader),
    }
}

/// For how many member timeouts a newcomer, or a leader that stood down for an epoch it only
/// heard of, believes the leader the others report without hearing it (8 × 12 ms: Zenoh links
/// of a restarted process came up within 16 ms here; a dead reported leader delays a claim by
/// at most this).
pub const TRUST_REPORTS_TIMEOUTS: f64 = 8.0;

/// Which commands an agent may apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fencing {
    /// Highest accepted epoch.
    pub epoch: u64,
    /// Leader of that epoch.
    pub leader: ModuleId,
}

impl Fencing {
    /// A command of (`epoch`, `leader`) is admissible when its epoch is newer, or equal with a
    /// leader id no higher than the one accepted (two claimants of one epoch: the lower id wins).
    pub fn admits(&self, epoch: u64, leader: ModuleId) -> bool {
        epoch > self.epoch || (epoch == self.epoch && (self.leader == 0 || leader <= self.leader))
    }

    /// Records an accepted command; returns true if the epoch or leader changed.
    pub fn accept(&mut self, epoch: u64, leader: ModuleId) -> bool {
        let changed = (epoch, leader) != (self.epoch, self.leader);
        self.epoch = epoch;
        self.leader = leader;
        changed
    }
}

/// A change of this agent's own leadership.
#[derive(Debug, Clone, PartialEq)]
pub enum Transition {
    /// It now leads with `epoch` (term `term`).
    Claimed {
        /// Term.
        term: u64,
        /// Epoch (term and leader id).
        epoch: u64,
    },
    /// It no longer leads `epoch`, for `why`.
    StoodDown {
        /// The epoch it led.
        epoch: u64,
        /// Why (for the event).
        why: String,
    },
}

/// What one election round looks at (the agent's membership view at `now_s`).
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// Mission time [s].
    pub now_s: f64,
    /// This module.
    pub me: ModuleId,
    /// Member timeout [s].
    pub timeout_s: f64,
    /// How long the leader this agent follows is believed while silent (≥ `timeout_s`:
    /// [`crate::suspicion`]) [s].
    pub suspect_s: f64,
    /// How many docked members are live (fresh, not reported dead), this agent included.
    pub live_count: usize,
    /// How many modules are docked (live or not), this agent included.
    pub docked_count: usize,
    /// Which rule decides who may lead.
    pub rule: ElectionRule,
    /// The transport reports the leader this agent followed dead (a killed process commands
    /// nothing: a successor need not wait out its lease).
    pub predecessor_dead: bool,
    /// Newest stamp heard from that leader (presence or command) [s].
    pub predecessor_last_s: f64,
    /// The transport is causal (shared memory): no takeover wait
    /// ([`crate::agent::AgentTuning::causal_transport`]).
    pub causal: bool,
    /// Docked members seen within two member timeouts, not reported dead, not leaving.
    pub eligible: &'a [Member],
    /// The leader this agent follows is live and not leaving.
    pub followed_is_live: bool,
    /// Mission time of the newest command accepted [s].
    pub last_command_s: f64,
    /// The leader the other live members' presences name (with the newest epoch), 0 if none.
    pub reported_leader: ModuleId,
}

/// What a received command means for the election.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandVerdict {
    /// This agent stood down because of it.
    pub stood_down: Option<Transition>,
    /// Fencing admits it (it may be applied if its membership names this module).
    pub admitted: bool,
}

/// One agent's election state.
#[derive(Debug, Clone)]
pub struct Election {
    fencing: Fencing,
    claimed: Option<u64>,
    highest_epoch: u64,
    /// It may not claim before this time (mission clock): it listens for the leader first.
    yield_until_s: f64,
    /// A leader back from a gap commands again only from this time on: presences showing a
    /// newer epoch may still be on their way.
    command_after_s: f64,
    /// Until then (mission clock) it believes the leader the others report even unheard: it
    /// has just joined mid-flight or stood down for an epoch it only heard of, and its links
    /// to that leader may not be up yet.
    trust_reports_until_s: f64,
    /// The last command fencing admitted from another leader (leader, mission time), whether
    /// or not it named this module: who is commanding the array now.
    last_rival_command: (ModuleId, f64),
    /// Whom its own view elects (before any command arrives, that is whom it follows).
    candidate: ModuleId,
    /// The O(n²) centrality is recomputed only when the candidates change.
    cache: Option<(Vec<ModuleId>, Option<ModuleId>)>,
    /// The last round's candidates (a buffer: its capacity is kept).
    candidates: Vec<Member>,
    /// Since when (mission clock) this leader has seen less than a quorum.
    minority_since_s: Option<f64>,
    /// A new leader waiting out its predecessor's lease before it commands.
    takeover: Option<Takeover>,
    /// The lease a supporting presence gives (the member timeout of the last round) [s].
    lease_s: f64,
}

/// Slack for the agents' mission clocks, which follow the plant's frames a tick or so apart.
pub const LEASE_MARGIN_S: f64 = 0.002;

/// A new leader's wait before it commands, on a transport that can delay frames
/// (ARCHITECTURE.md §3; none on shared memory, where a replaced leader reads the new epoch
/// before it can command again and nothing is in flight).
///
/// * The predecessor may be alive (not reported dead): its **lease** must run out. A leader
///   commands only while a quorum of docked modules has sent it a presence within a member
///   timeout, none of them showing a newer epoch (which makes it stand down). Once a module has
///   heard of the new epoch every presence it sends says so (the highest epoch seen never
///   decreases). So when a quorum has announced the new epoch, the one that announced it last
///   at `s`, no quorum can support the old leader after `s` + a member timeout: any two quorums
///   share a module. Whatever the network's delays: the stamps are on the one mission clock.
/// * The predecessor is reported dead: its last commands may still be in flight, and a module
///   applies a command up to a member timeout old. The new leader commands from the newest stamp
///   it heard from the predecessor + a member timeout (a follower behind 13 ms links applied
///   the dead leader's last commands 4 ticks after the takeover: `mrfa sim --swarm --seed 2592`).
#[derive(Debug, Clone)]
struct Takeover {
    /// The epoch claimed.
    epoch: u64,
    /// Wait for a quorum's announcements of the epoch (the predecessor may be alive).
    needs_quorum: bool,
    /// Per module: the stamp of its first presence that announced the epoch (this agent: the
    /// claim).
    announced_s: std::collections::BTreeMap<ModuleId, f64>,
    /// Not before this mission time [s].
    not_before_s: f64,
}

impl Default for Election {
    fn default() -> Self {
        Self {
            fencing: Fencing::default(),
            claimed: None,
            highest_epoch: 0,
            yield_until_s: f64::NEG_INFINITY,
            command_after_s: f64::NEG_INFINITY,
            trust_reports_until_s: f64::NEG_INFINITY,
            last_rival_command: (0, f64::NEG_INFINITY),
            candidate: 0,
            cache: None,
            candidates: Vec::new(),
            minority_since_s: None,
            takeover: None,
            lease_s: 0.0,
        }
    }
}

impl Election {
    /// The leader this agent follows or is (0: none yet).
    pub fn leader(&self, me: ModuleId) -> ModuleId {
        if self.claimed.is_some() {
            me
        } else if self.fencing.leader != 0 {
            self.fencing.leader
        } else {
            self.candidate
        }
    }
    /// The epoch this agent leads with, if it leads.
    pub fn claimed(&self) -> Option<u64> {
        self.claimed
    }
    /// Highest epoch seen.
    pub fn highest_epoch(&self) -> u64 {
        self.highest_epoch
    }
    /// The accepted (epoch, leader).
    pub fn fencing(&self) -> Fencing {
        self.fencing
    }
    /// The epoch this agent acts in: its own claim, else the accepted one.
    pub fn epoch(&self) -> u64 {
        self.claimed.unwrap_or(self.fencing.epoch)
    }
    /// Whether a leader may command at `now_s`: not listening after a gap, and (quorum rule)
    /// holding a lease: `supporters` of the `docked` modules (itself included) sent a
    /// presence within a member timeout, and its predecessor's lease has run out
    /// ([`Takeover`]). A leader cut off with a minority stops commanding at once (its side
    /// holds) and stands down [`QUORUM_LOSS_TIMEOUTS`] later; had it kept commanding its side
    /// until then, two controllers would have driven one body for ≈ 24 ms, and a new leader
    /// commanding as soon as it claimed did so while a leader behind slow links still
    /// commanded its own motor (S4; `mrfa sim --swarm --seed 1`, `--seed 483`).
    pub fn may_command(&mut self, now_s: f64, supporters: usize, docked: usize, rule: ElectionRule) -> bool {
        if self.claimed.is_none() || now_s < self.command_after_s {
            return false;
        }
        if rule == ElectionRule::Live4 {
            return true;
        }
        if !has_quorum(rule, supporters, docked, true) {
            return false;
        }
        if let Some(t) = &self.takeover {
            let mut ready_s = t.not_before_s;
            if t.needs_quorum {
                let mut stamps: Vec<f64> = t.announced_s.values().copied().collect();
                stamps.sort_by(f64::total_cmp);
                let Some(&last) = stamps.get(docked / 2) else { return false };
                ready_s = ready_s.max(last + self.lease_s + LEASE_MARGIN_S);
            }
            if now_s < ready_s {
                return false;
            }
            self.takeover = None;
        }
        true
    }

    /// A presence of `id` stamped `t_s` showing `epoch_seen`: it counts toward a takeover.
    pub fn note_presence(&mut self, id: ModuleId, epoch_seen: u64, t_s: f64) {
        if let Some(t) = &mut self.takeover
            && epoch_seen >= t.epoch
        {
            t.announced_s.entry(id).or_insert(t_s);
        }
    }

    /// An epoch seen in a presence or command.
    pub fn observe_epoch(&mut self, epoch: u64) {
        self.highest_epoch = self.highest_epoch.max(epoch);
    }
    /// The candidates must be recomputed (a member started or stopped leaving, or left).
    pub fn invalidate(&mut self) {
        self.cache = None;
    }
    /// Started mid-flight (attached, restarted) at `now_s`: it listens one timeout before it
    /// may claim, so that it finds the leader instead of competing with it, and for
    /// [`TRUST_REPORTS_TIMEOUTS`] it defers to the leader the others report even before it
    /// hears that leader itself (its links come up one by one).
    pub fn joined_mid_flight(&mut self, now_s: f64, timeout_s: f64) {
        self.yield_until_s = now_s + timeout_s;
        self.trust_reports_until_s = now_s + TRUST_REPORTS_TIMEOUTS * timeout_s;
    }

    /// One election round; returns the change of own leadership, if any. One function (~80
    /// lines): the round's rules in their order of precedence, read as one decision.
    pub fn decide(&mut self, v: &View) -> Option<Transition> {
        self.lease_s = v.timeout_s;
        let followed = self.fencing.leader;
        // The candidates in a buffer kept from round to round (the tick path allocates nothing).
        let mut candidates = std::mem::take(&mut self.candidates);
        candidates.clear();
        candidates.extend(v.eligible.iter().filter(|m| v.now_s - m.last_seen_s <= v.suspect_s || m.spec.id != followed).copied());
        let central = match &self.cache {
            Some((cached, best)) if cached.iter().copied().eq(candidates.iter().map(|m| m.spec.id)) => *best,
            _ => {
                let best = choose_leader(&candidates);
                self.cache = Some((candidates.iter().map(|m| m.spec.id).collect(), best));
                best
            }
        };
        self.candidates = candidates;
        // A claim needs four live modules and, under the quorum rule, a strict majority of the
        // docked ones (exactly half is not enough: the other half may hold the leader in office).
        let may_claim = v.live_count >= MIN_LIVE_TO_CLAIM && has_quorum(v.rule, v.live_count, v.docked_count, false);
        let best = if may_claim { central } else { None };
        self.candidate = best.unwrap_or(0);
        let incumbent = followed != 0 && followed != v.me && v.now_s - v.last_command_s <= v.suspect_s && v.followed_is_live;
        // A newcomer (a restarted or attached agent that has accepted no command yet) defers to
        // the live leader the others follow: it has not heard that leader's commands, but they
        // have. Without this a restarted #4, the most central, claimed 70 ms after coming back
        // with a membership of only the three presences it had heard (bench failover).
        let reported = v.reported_leader;
        let heard = |id: ModuleId| v.eligible.iter().any(|m| m.spec.id == id && v.now_s - m.last_seen_s <= v.timeout_s);
        let rival = self.last_rival_command;
        let deferring = reported != 0
            && reported != v.me
            && ((followed == 0 && heard(reported))
                // It hears the reported leader and that leader's commands, which leave it out (a
                // resumed agent is not in the membership yet): it is commanding the array. A
                // resumed ex-leader claimed over it 22 ms after SIGCONT (bench failover, STOP).
                || (heard(reported) && rival.0 == reported && v.now_s - rival.1 <= v.timeout_s)
                // Just joined, or just stood down: links to the reported leader may not be up.
                // A restarted #1 and the leader #4 it could not hear yet claimed six epochs in
                // turn within 16 ms over Zenoh (bench failover, KILL).
                || v.now_s < self.trust_reports_until_s);
        let incumbent = incumbent || deferring;
        // Fewer than four live modules only keep a new leader from claiming: an incumbent with
        // a quorum keeps leading whatever the live count (holding would be worse). Without a
        // quorum (a partition cut it off with a minority) it stands down and its side holds:
        // the majority elects, and one body keeps one controller.
        if let Some(mine) = self.claimed {
            if self.highest_epoch > mine {
                // Heard of, maybe not heard from: it trusts the others' reports for a while
                // rather than claim straight back over a leader its links do not reach yet.
                self.yield_until_s = v.now_s + v.timeout_s;
                self.trust_reports_until_s = v.now_s + TRUST_REPORTS_TIMEOUTS * v.timeout_s;
                let why = format!("epoch {} > {mine} has been claimed", self.highest_epoch);
                return self.stand_down(why);
            }
            if has_quorum(v.rule, v.live_count, v.docked_count, true) {
                self.minority_since_s = None;
            } else {
                let since = *self.minority_since_s.get_or_insert(v.now_s);
                if v.now_s - since >= QUORUM_LOSS_TIMEOUTS * v.timeout_s {
                    self.minority_since_s = None;
                    self.yield_until_s = v.now_s + v.timeout_s;
                    let why = format!("it sees {} of {} docked modules: a minority does not lead", v.live_count, v.docked_count);
                    return self.stand_down(why);
                }
            }
        } else if best == Some(v.me) && !incumbent && v.now_s >= self.yield_until_s {
            let term = term_of(self.highest_epoch) + 1;
            let epoch = epoch_of(term, v.me);
            // Over a network a predecessor's lease or its last commands must run out first.
            let dead = v.predecessor_dead && self.highest_epoch == self.fencing.epoch;
            self.takeover = (v.rule == ElectionRule::Quorum && self.highest_epoch > 0 && !v.causal).then(|| Takeover {
                epoch,
                needs_quorum: !dead,
                announced_s: [(v.me, v.now_s)].into_iter().collect(),
                not_before_s: if dead { v.predecessor_last_s + v.timeout_s + LEASE_MARGIN_S } else { f64::NEG_INFINITY },
            });
            self.claimed = Some(epoch);
            self.highest_epoch = epoch;
            return Some(Transition::Claimed { term, epoch });
        }
        None
    }

    /// Gives up its own leadership (if it leads).
    pub fn stand_down(&mut self, why: String) -> Option<Transition> {
        self.takeover = None;
        self.claimed.take().map(|epoch| Transition::StoodDown { epoch, why })
    }

    /// A command of (`epoch`, `leader`) arrived at `now_s`: a rival claim of a newer epoch (or
    /// of the same epoch from a lower id) makes this leader stand down and yield a timeout;
    /// fencing decides whether it may be applied. Call [`Election::accept`] once applied.
    pub fn on_command(&mut self, now_s: f64, me: ModuleId, timeout_s: f64, epoch: u64, leader: ModuleId) -> CommandVerdict {
        self.observe_epoch(epoch);
        // Once a newer epoch is known, the older one's commands are stale even if it was the one
        // accepted: its leader stands down on hearing of it too. A follower that resumed from a
        // hang applied its dead leader's queued commands after the new leader's presences had
        // told it of the takeover (S4, `mrfa sim --swarm --seed 879`).
        let admitted = self.fencing.admits(epoch, leader) && epoch >= self.highest_epoch;
        if admitted && leader != me {
            self.last_rival_command = (leader, now_s);
        }
        let mut stood_down = None;
        if let Some(mine) = self.claimed
            && leader != me
            && (epoch > mine || (epoch == mine && leader < me))
        {
            self.yield_until_s = now_s + timeout_s;
            stood_down = self.stand_down(format!("module {leader} claims epoch {epoch}"));
        }
        CommandVerdict { stood_down, admitted }
    }

    /// Records an applied command's (epoch, leader).
    pub fn accept(&mut self, epoch: u64, leader: ModuleId) {
        self.fencing.accept(epoch, leader);
    }

    /// This agent did not run for longer than a member timeout (hung, stopped, descheduled,
    /// partitioned) or has just caught up with a backlog; `back` says which, for the event.
    /// It yields a timeout before it may claim and listens a timeout before it commands; if it
    /// led and a newer epoch has been seen, it stands down before commanding.
    pub fn back_from_gap(&mut self, now_s: f64, timeout_s: f64, back: &str) -> Option<Transition> {
        self.yield_until_s = now_s + timeout_s;
        // Its view is old: a resumed #4 that did not hear the new leader #1 yet claimed over it
        // 10 ms after SIGCONT (bench failover, STOP, Zenoh).
        self.trust_reports_until_s = now_s + TRUST_REPORTS_TIMEOUTS * timeout_s;
        self.command_after_s = now_s + timeout_s;
        match self.claimed {
            Some(mine) if self.highest_epoch > mine => {
                let why = format!("{back}; epoch {} was claimed meanwhile", self.highest_epoch);
                self.stand_down(why)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests;
