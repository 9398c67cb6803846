//! What an agent believes is physically docked, and the checks a join must pass
//! (ARCHITECTURE.md §4: a free cell, adjacent to the array, and an id nobody has). Pure.

use mrfa_shared::{ModuleId, ModuleSpec};
use std::collections::BTreeMap;

/// Why a module may not join.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JoinError {
    /// The id is taken by a docked module.
    #[error("module id {id} is already docked at cell ({q}, {r})")]
    DuplicateId {
        /// Id.
        id: ModuleId,
        /// Its cell q.
        q: i32,
        /// Its cell r.
        r: i32,
    },
    /// The cell is taken.
    #[error("cell ({q}, {r}) is taken by module {by}")]
    CellTaken {
        /// Cell q.
        q: i32,
        /// Cell r.
        r: i32,
        /// Occupant.
        by: ModuleId,
    },
    /// Not next to any docked module.
    #[error("cell ({q}, {r}) is not adjacent to the array")]
    NotAdjacent {
        /// Cell q.
        q: i32,
        /// Cell r.
        r: i32,
    },
    /// Id 0 or beyond the wire's capacity.
    #[error("module id {0} is not allowed (1..=65535) or the array is full (64 modules)")]
    BadId(ModuleId),
}

/// Checks that `new` may dock next to `docked`.
pub fn check_join(docked: &BTreeMap<ModuleId, ModuleSpec>, new: &ModuleSpec) -> Result<(), JoinError> {
    let (q, r) = (new.cell.q, new.cell.r);
    if new.id == 0 || docked.len() >= mrfa_shared::wire::MAX_MODULES {
        return Err(JoinError::BadId(new.id));
    }
    if let Some(m) = docked.get(&new.id) {
        return Err(JoinError::DuplicateId { id: new.id, q: m.cell.q, r: m.cell.r });
    }
    if let Some(m) = docked.values().find(|m| m.cell == new.cell) {
        return Err(JoinError::CellTaken { q, r, by: m.id });
    }
    if !docked.values().any(|m| m.cell.distance(new.cell) == 1) {
        return Err(JoinError::NotAdjacent { q, r });
    }
    Ok(())
}

/// PWM a lost module's motor is predicted to deliver at `t_s` when it was last commanded
/// `u` at `t_last_s`: its ESC holds the setpoint until `esc_timeout_s`, then the output decays
/// with the motor lag `tau_s` (MATH.md §15: modelling this halves the transient when
/// detection is faster than the ESC timeout). Below 0.5 % it counts as stopped (None).
pub fn predicted_output(u: f64, t_last_s: f64, t_s: f64, esc_timeout_s: f64, tau_s: f64) -> Option<f64> {
    let age = t_s - t_last_s;
    let out = if age < esc_timeout_s {
        u
    } else if tau_s > 0.0 {
        u * (-(age - esc_timeout_s) / tau_s).exp()
    } else {
        0.0
    };
    (out >= 0.005).then_some(out.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrfa_shared::{Cell, Hand};

    fn spec(id: ModuleId, q: i32, r: i32) -> ModuleSpec {
        ModuleSpec { id, cell: Cell::new(q, r), hand: Hand::Cw }
    }

    #[test]
    fn joins_are_checked_for_id_cell_and_adjacency() {
        let docked: BTreeMap<_, _> = [spec(1, 0, 0), spec(2, 1, 0)].into_iter().map(|s| (s.id, s)).collect();
        assert_eq!(check_join(&docked, &spec(3, 0, 1)), Ok(()));
        assert!(matches!(check_join(&docked, &spec(2, 0, 1)), Err(JoinError::DuplicateId { id: 2, .. })));
        assert!(matches!(check_join(&docked, &spec(3, 1, 0)), Err(JoinError::CellTaken { by: 2, .. })));
        assert!(matches!(check_join(&docked, &spec(3, 5, 5)), Err(JoinError::NotAdjacent { .. })));
        assert!(check_join(&docked, &spec(3, 5, 5)).unwrap_err().to_string().contains("(5, 5)"));
    }

    #[test]
    fn a_lost_motor_holds_then_decays() {
        assert_eq!(predicted_output(0.3, 1.0, 1.04, 0.05, 0.02), Some(0.3));
        let later = predicted_output(0.3, 1.0, 1.07, 0.05, 0.02).unwrap();
        approx::assert_abs_diff_eq!(later, 0.3 * (-1.0f64).exp(), epsilon = 1e-12);
        assert_eq!(predicted_output(0.3, 1.0, 1.3, 0.05, 0.02), None);
    }
}
