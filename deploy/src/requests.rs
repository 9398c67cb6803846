//! The supervisor's requests on the wire: the [`Action`] a `WorldRequest` asks for and the
//! request for an action (what `mrfa kill | fault | attach | detach` send and the supervisor
//! serves).

use mrfa_shared::{
    Cell, Hand, ModuleSpec,
    events::{Action, FaultSpec, HostRef, Signal},
    wire::{
        Header,
        world::{FaultCode, RequestKind, WorldRequest},
    },
};

/// The action a supervisor request asks for.
pub fn action_of(req: &WorldRequest) -> Result<Action, String> {
    let id = req.id;
    let kind = RequestKind::try_from(req.kind).map_err(|e| e.to_string())?;
    Ok(match kind {
        RequestKind::Kill => Action::Kill { id, signal: Signal::from_code(req.fault).ok_or(format!("unknown signal code {}", req.fault))? },
        RequestKind::Restart => Action::Restart { id },
        RequestKind::Fault => {
            let code = FaultCode::try_from(req.fault).map_err(|e| e.to_string())?;
            Action::Fault { id, fault: FaultSpec::of_code(code, req.value) }
        }
        RequestKind::Attach => Action::Attach {
            spec: ModuleSpec {
                id,
                cell: Cell::new(req.cell_q, req.cell_r),
                hand: Hand::from_kappa(req.kappa).ok_or_else(|| format!("handedness code {} is neither 1 (ccw) nor 2 (cw)", req.kappa))?,
            },
        },
        RequestKind::Detach => Action::Detach { id },
        RequestKind::Gust => Action::Gust { force_n: req.value },
        RequestKind::Payload => Action::Payload { mass_kg: req.value, pos_m: [req.x_m, req.y_m] },
        RequestKind::PayloadDrop => Action::PayloadDrop,
        RequestKind::Cut | RequestKind::Heal => {
            let host = match id {
                0 => HostRef::Leader,
                n => HostRef::Index(u8::try_from(n).map_err(|_| format!("host index {n} is not h1 … h255"))?),
            };
            if kind == RequestKind::Cut { Action::Cut { host } } else { Action::Heal { host } }
        }
        RequestKind::Start | RequestKind::Pause | RequestKind::Resume | RequestKind::Stop | RequestKind::Clock => {
            return Err(format!("{kind:?} is the plant's to serve, not the supervisor's"));
        }
    })
}

/// The request for `action` (what `mrfa kill | fault | attach | detach` send).
pub fn request_of(action: &Action, header: Header, request_id: u64) -> WorldRequest {
    let mut r = WorldRequest { header, request_id, id: action.id(), ..Default::default() };
    match *action {
        Action::Kill { signal, .. } => (r.kind, r.fault) = (RequestKind::Kill.into(), signal.code()),
        Action::Restart { .. } => r.kind = RequestKind::Restart.into(),
        Action::Fault { fault, .. } => {
            let (code, value) = fault.code();
            (r.kind, r.fault, r.value) = (RequestKind::Fault.into(), code.into(), value);
        }
        Action::Attach { spec } => {
            r.kind = RequestKind::Attach.into();
            (r.cell_q, r.cell_r, r.kappa) = (spec.cell.q, spec.cell.r, spec.hand.kappa());
        }
        Action::Detach { .. } => r.kind = RequestKind::Detach.into(),
        Action::Gust { force_n } => (r.kind, r.value) = (RequestKind::Gust.into(), force_n),
        Action::Payload { mass_kg, pos_m: [x, y] } => (r.kind, r.value, r.x_m, r.y_m) = (RequestKind::Payload.into(), mass_kg, x, y),
        Action::PayloadDrop => r.kind = RequestKind::PayloadDrop.into(),
        Action::Cut { host } | Action::Heal { host } => {
            r.kind = if matches!(action, Action::Cut { .. }) { RequestKind::Cut } else { RequestKind::Heal }.into();
            r.id = match host {
                HostRef::Leader => 0,
                HostRef::Index(n) => n as u16,
            };
        }
    }
    r
}
