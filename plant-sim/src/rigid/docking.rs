//! The body changing in flight: modules docking and leaving, motor faults, payloads.

use super::*;

/// Why an attach or detach is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DockError {
    /// Id already docked.
    #[error("module id {0} is already part of the array")]
    DuplicateId(ModuleId),
    /// Cell taken.
    #[error("cell {0} is already taken")]
    CellTaken(Cell),
    /// Cell not adjacent to the array.
    #[error("cell {0} is not edge-adjacent to the array")]
    NotAdjacent(Cell),
    /// Unknown module.
    #[error("module {0} is not part of the array")]
    UnknownModule(ModuleId),
    /// Detaching would split the array or leave nothing.
    #[error("detaching module {0} would split the array")]
    WouldSplit(ModuleId),
    /// A payload's mass is not a positive number.
    #[error("payload mass {0} kg must be finite and > 0")]
    PayloadMass(f64),
    /// A payload must hang under a module.
    #[error("payload at ({0:.3}, {1:.3}) m is not under any module (farther than one hexagon side from every centre)")]
    PayloadOutside(f64, f64),
    /// The array carries a payload already.
    #[error("the array already carries a payload ({0} kg): drop it first")]
    PayloadCarried(f64),
    /// Nothing to drop.
    #[error("the array carries no payload")]
    NoPayload,
}

/// A rigid mass fixed to the array that its modules know nothing of (MATH.md §14): a point
/// mass in the plane of the module centres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Mass [kg].
    pub mass_kg: f64,
    /// Where it is fixed, lattice frame [m].
    pub pos_in_lattice_m: Vector3<f64>,
}

impl RigidPlant {
    /// The payload carried, if any.
    pub fn payload(&self) -> Option<Payload> {
        self.payload
    }

    /// Fixes a payload to the array from now on (its momentum: at rest relative to the body,
    /// picked up without a jolt). It must hang under a module.
    pub fn carry(&mut self, payload: Payload) -> Result<(), DockError> {
        if let Some(p) = self.payload {
            return Err(DockError::PayloadCarried(p.mass_kg));
        }
        if !(payload.mass_kg.is_finite() && payload.mass_kg > 0.0) {
            return Err(DockError::PayloadMass(payload.mass_kg));
        }
        let at = payload.pos_in_lattice_m;
        if !self.motors.iter().any(|m| (m.centre_lattice_m - at).norm() <= self.params.side_m + 1e-9) {
            return Err(DockError::PayloadOutside(at.x, at.y));
        }
        self.payload = Some(payload);
        self.rebuild_mass_properties();
        Ok(())
    }

    /// Releases the payload; the array keeps its motion.
    pub fn drop_payload(&mut self) -> Result<Payload, DockError> {
        let p = self.payload.take().ok_or(DockError::NoPayload)?;
        self.rebuild_mass_properties();
        Ok(p)
    }

    /// Injects a motor fault.
    pub fn set_fault(&mut self, id: ModuleId, fault: MotorFault) -> Result<(), DockError> {
        let m = self.motors.iter_mut().find(|m| m.spec.id == id).ok_or(DockError::UnknownModule(id))?;
        m.fault = fault;
        if fault == MotorFault::Off {
            m.output = 0.0;
        }
        self.effects = (0..self.motors.len()).map(|i| self.per_unit_effect(i)).collect();
        Ok(())
    }

    /// Freezes a motor's output at `u` (a stuck ESC or a jammed throttle).
    pub fn stick(&mut self, id: ModuleId, u: f64) -> Result<(), DockError> {
        let m = self.motors.iter_mut().find(|m| m.spec.id == id).ok_or(DockError::UnknownModule(id))?;
        m.output = u.clamp(0.0, 1.0);
        self.set_fault(id, MotorFault::Stuck)
    }

    /// Docks a module at a free cell adjacent to the array; it moves with the array.
    pub fn attach(&mut self, spec: ModuleSpec) -> Result<(), DockError> {
        if self.motors.iter().any(|m| m.spec.id == spec.id) {
            return Err(DockError::DuplicateId(spec.id));
        }
        if self.motors.iter().any(|m| m.spec.cell == spec.cell) {
            return Err(DockError::CellTaken(spec.cell));
        }
        if !self.motors.iter().any(|m| m.spec.cell.is_adjacent(spec.cell)) {
            return Err(DockError::NotAdjacent(spec.cell));
        }
        let motor = Motor::new(spec, self.params.side_m, self.seed);
        let at = self.motors.partition_point(|m| m.spec.id < spec.id);
        self.motors.insert(at, motor);
        self.rebuild_mass_properties();
        Ok(())
    }

    /// Releases a module; it leaves with its share of momentum, the rest keeps its motion.
    pub fn detach(&mut self, id: ModuleId) -> Result<(), DockError> {
        let idx = self.motors.iter().position(|m| m.spec.id == id).ok_or(DockError::UnknownModule(id))?;
        let rest: Vec<Cell> = self.motors.iter().filter(|m| m.spec.id != id).map(|m| m.spec.cell).collect();
        if rest.is_empty() || !mrfa_shared::lattice::disconnected_cells(&rest).is_empty() {
            return Err(DockError::WouldSplit(id));
        }
        self.motors.remove(idx);
        self.rebuild_mass_properties();
        Ok(())
    }
}
