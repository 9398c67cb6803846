//! World requests as the plant answers them: the mission clock, docking, faults, gusts and
//! payloads.

use crate::{
    World,
    rigid::{MotorFault, RigidPlant},
};
use mrfa_shared::{
    Cell, Hand, ModuleSpec,
    events::Action,
    wire::world::{FaultCode, RequestKind, WorldRequest},
};
use std::time::{Duration, Instant};

/// The mission clock's state as world requests change it.
pub(super) struct Clock {
    pub(super) started: bool,
    pub(super) paused: bool,
    pub(super) stop: bool,
    /// Wall time of tick 0 (real-time pacing).
    pub(super) wall0: Instant,
}

/// Answers one checked request: (done, what happened or why not).
pub(super) fn handle_request(req: &WorldRequest, plant: &mut RigidPlant, clock: &mut Clock, k: u64, dt: f64) -> (bool, String) {
    let Ok(kind) = RequestKind::try_from(req.kind) else {
        return (false, format!("request kind {} is not one the world serves", req.kind));
    };
    match kind {
        RequestKind::Start => {
            if !clock.started {
                clock.started = true;
                clock.wall0 = Instant::now();
            }
            (true, "started".into())
        }
        RequestKind::Pause => {
            clock.paused = true;
            (true, format!("paused at tick {k}"))
        }
        RequestKind::Resume => {
            clock.paused = false;
            // Real-time pacing resumes from now, not from the original start.
            clock.wall0 = Instant::now() - Duration::from_secs_f64(k as f64 * dt);
            (true, "resumed".into())
        }
        RequestKind::Stop => {
            clock.stop = true;
            (true, "stopping".into())
        }
        RequestKind::Clock => (true, format!("t = {:.6} s", k as f64 * dt)),
        RequestKind::Fault => match FaultCode::try_from(req.fault) {
            Err(e) => (false, e.to_string()),
            Ok(FaultCode::Stuck) if !(0.0..=1.0).contains(&req.value) => (false, format!("stuck value {} must be in [0, 1]", req.value)),
            Ok(FaultCode::Stuck) => match plant.stick(req.id, req.value) {
                Ok(()) => (true, format!("module {}: motor stuck at {}", req.id, req.value)),
                Err(e) => (false, e.to_string()),
            },
            Ok(FaultCode::Degraded) if !(req.value > 0.0 && req.value <= 1.0) => {
                (false, format!("degradation factor {} must be in (0, 1]", req.value))
            }
            Ok(FaultCode::Clear) => set_fault(plant, req.id, MotorFault::None),
            Ok(FaultCode::Off) => set_fault(plant, req.id, MotorFault::Off),
            Ok(FaultCode::Degraded) => set_fault(plant, req.id, MotorFault::Degraded(req.value)),
        },
        RequestKind::Attach => {
            // A checked request: an attach's κ is 1 or 2 (Frame::check).
            let hand = Hand::from_kappa(req.kappa).unwrap_or(Hand::Ccw);
            let spec = ModuleSpec { id: req.id, cell: Cell::new(req.cell_q, req.cell_r), hand };
            match plant.attach(spec) {
                Ok(()) => (true, format!("module {} docked at ({}, {}) {hand}", req.id, req.cell_q, req.cell_r)),
                Err(e) => (false, format!("attach refused: {e}")),
            }
        }
        // What only the world hears of: one code path with the in-process simulator.
        RequestKind::Gust | RequestKind::Payload | RequestKind::PayloadDrop => {
            let action = match kind {
                RequestKind::Gust => Action::Gust { force_n: req.value },
                RequestKind::Payload => Action::Payload { mass_kg: req.value, pos_m: [req.x_m, req.y_m] },
                _ => Action::PayloadDrop,
            };
            match plant.apply(&action) {
                Ok(done) => (true, done),
                Err(why) => (false, format!("{} refused: {why}", action.kind())),
            }
        }
        RequestKind::Detach => match plant.detach(req.id) {
            Ok(()) => (true, format!("module {} released", req.id)),
            Err(e) => (false, format!("detach refused: {e}")),
        },
        RequestKind::Kill | RequestKind::Restart | RequestKind::Cut | RequestKind::Heal => {
            (false, format!("{kind:?} is the supervisor's to serve, not the world's"))
        }
    }
}

fn set_fault(plant: &mut RigidPlant, id: u16, fault: MotorFault) -> (bool, String) {
    match plant.set_fault(id, fault) {
        Ok(()) => (true, format!("module {id}: {fault:?}")),
        Err(e) => (false, e.to_string()),
    }
}
