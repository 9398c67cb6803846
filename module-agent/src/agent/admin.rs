//! The docking protocol as an agent plays it (ARCHITECTURE.md §4): the leader answers attach
//! checks and detach requests (refusing a detach that would leave no control margin); every
//! agent applies a committed detach.

use super::{AgentCore, Outbox};
use crate::{docking::check_join, leader_role::Slot};
use array_coordinator::{acai::acai, alloc::MotorHealth};
use mrfa_shared::{
    Cell, Hand, ModuleId, ModuleSpec,
    model::ArrayModel,
    wire::{
        Frame,
        agent_to_all::EventKind,
        world::{AdminKind, Answer, WorldRequest, WorldResponse},
    },
};

impl AgentCore {
    pub(super) fn reply(&mut self, req: &WorldRequest, answer: Answer, text: &str, out: &mut Outbox) {
        out.replies.push(WorldResponse::new(self.header(), req.request_id, answer, text));
        if answer == Answer::Refused {
            let e = self.event(EventKind::Refused, req.request_id as f64, text);
            out.events.push(e);
        }
    }

    /// ACAI of the array without module `gone` (its mass and its column removed), with the
    /// current health of the others; the refusal text when it is not > 0.
    pub(super) fn acai_without(&self, gone: ModuleId) -> Result<f64, String> {
        // The members the leader allocates to (believed within the suspicion timeout), not
        // the stricter member-timeout set: a follower the loaded machine did not schedule for
        // 12 ms is flown as live, and a detach check that counted it lost refused (ACAI −0.05).
        let live = self.believed_members();
        let roster = self.roster(&live);
        let env = &self.cfg.scenario.environment;
        let slots: Vec<(ModuleSpec, Slot)> = roster.slots().into_iter().filter(|(s, _)| s.id != gone).collect();
        let specs: Vec<ModuleSpec> = slots.iter().map(|(s, _)| *s).collect();
        let health: Vec<MotorHealth> =
            slots.iter().map(|(s, slot)| roster.slot_health(s.id, *slot, env.esc_timeout_s, env.motor_tau_s)).collect();
        let origin = if gone == self.cfg.me.id { specs.first().map_or(0, |s| s.id) } else { self.cfg.me.id };
        let model = ArrayModel::new(&specs, &self.cfg.array.params, origin, self.cfg.scenario.control.model)
            .map_err(|e| format!("without module {gone} the array is not valid: {e}"))?;
        match acai(&model, &health) {
            Some(a) if a > 0.0 => Ok(a),
            Some(a) => Err(format!("refused: without module {gone} the ACAI would be {a:.4} <= 0 (hover not attainable with margin)")),
            None => Err(format!("refused: without module {gone} fewer than three motors are left")),
        }
    }

    /// Handles an admin request (ARCHITECTURE.md §4). Only the leader answers; every agent
    /// applies a committed detach.
    ///
    /// One function (~90 lines): one match arm per admin kind, each a step of the docking
    /// protocol read best side by side.
    pub fn on_admin(&mut self, req: &WorldRequest, out: &mut Outbox) {
        if let Err(r) = req.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        let me = self.cfg.me.id;
        let leading = self.election.claimed().is_some();
        match AdminKind::try_from(req.kind) {
            Ok(AdminKind::CheckAttach) if leading => {
                let Some(hand) = Hand::from_kappa(req.kappa) else {
                    return self.reply(
                        req,
                        Answer::Refused,
                        &format!("attach refused: handedness code {} is neither 1 (ccw) nor 2 (cw)", req.kappa),
                        out,
                    );
                };
                let spec = ModuleSpec { id: req.id, cell: Cell::new(req.cell_q, req.cell_r), hand };
                match check_join(&self.docked, &spec) {
                    Ok(()) => {
                        self.departed.remove(&req.id);
                        self.reply(
                            req,
                            Answer::Done,
                            &format!("module {} may dock at ({}, {}) {hand}", req.id, req.cell_q, req.cell_r),
                            out,
                        )
                    }
                    Err(e) => self.reply(req, Answer::Refused, &format!("attach refused: {e}"), out),
                }
            }
            Ok(AdminKind::PrepareDetach) => {
                self.pending_detach.insert(req.request_id, req.id);
                if !leading {
                    return;
                }
                let id = req.id;
                if !self.docked.contains_key(&id) {
                    return self.reply(req, Answer::Refused, &format!("detach refused: module {id} is not docked"), out);
                }
                if !self.believed_members().iter().any(|m| m.spec.id == id) {
                    return self.reply(
                        req,
                        Answer::Refused,
                        &format!("detach refused: module {id} is not live (a lost module cannot leave gracefully)"),
                        out,
                    );
                }
                let margin = match self.acai_without(id) {
                    Ok(a) => a,
                    Err(why) => return self.reply(req, Answer::Refused, &format!("detach {why}"), out),
                };
                if id == me {
                    // The leader leaves: hand over first. Marked leaving, it is no candidate;
                    // the next most central module claims a higher epoch and this one stands
                    // down when it sees it. The requester asks again, of the new leader.
                    self.me_leaving = true;
                    self.election.invalidate();
                    let text = format!("module {id} leads: handing over before it leaves (ACAI without it {margin:.4}); ask again");
                    return self.reply(req, Answer::HandedOver, &text, out);
                }
                self.leaving.insert(id);
                self.reply(
                    req,
                    Answer::Done,
                    &format!("module {id} may leave: ACAI without it {margin:.4}; its share ramps out to its own weight"),
                    out,
                );
            }
            Ok(AdminKind::CommitDetach) => {
                let id = req.id;
                self.docked.remove(&id);
                self.membership.forget(id);
                self.leaving.remove(&id);
                self.transport_dead.remove(&id);
                self.departed.insert(id, self.now_s);
                self.election.invalidate();
                if id == me {
                    self.left = true;
                }
                if leading && id != me {
                    self.reply(req, Answer::Done, &format!("module {id} has left the model"), out);
                }
            }
            // A follower leaves attach checks to the leader; a world-channel kind is no
            // admin request (Frame::check accepts both tables).
            Ok(AdminKind::CheckAttach) | Err(_) => {}
        }
    }

    /// Sees the leader's answers: an accepted detach marks the module as leaving everywhere
    /// (so a later leader keeps it ramped out), and the module itself announces it.
    pub fn on_admin_reply(&mut self, r: &WorldResponse) {
        if r.check(self.hash).is_err() {
            return;
        }
        let Some(id) = self.pending_detach.remove(&r.request_id) else { return };
        if r.done() {
            self.leaving.insert(id);
            if id == self.cfg.me.id {
                self.me_leaving = true;
            }
        }
    }
}
