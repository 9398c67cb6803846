//! Agent → all agents (and monitors).

pub use super::codes::{EventKind, HealthCode};
use super::*;

/// A module announcing itself (≥ 100 Hz).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("mrfa::Presence")]
pub struct Presence {
    /// Header (sender = module id).
    pub header: Header,
    /// Module id.
    pub id: u16,
    /// Handedness: 1 = CCW, 2 = CW (κ).
    pub kappa: u8,
    /// Motor health ([`HealthCode`]).
    pub motor_health: u8,
    /// Lattice cell q.
    pub cell_q: i32,
    /// Lattice cell r.
    pub cell_r: i32,
    /// Leader this module currently follows (0: none yet).
    pub leader_seen: u16,
    /// Flags ([`presence_flags`]).
    pub flags: u16,
    /// Health value (stuck u or degradation η).
    pub health_value: f64,
    /// Module mass [kg].
    pub mass_kg: f64,
    /// Highest epoch this module has seen.
    pub epoch_seen: u64,
    /// Mission time of sending [s] (0 before the mission clock starts).
    pub t_s: f64,
}

impl Frame for Presence {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        finite(&[self.health_value, self.mass_kg, self.t_s]) && self.id != 0
    }
    fn codes_valid(&self) -> bool {
        crate::Hand::from_kappa(self.kappa).is_some() && HealthCode::try_from(self.motor_health).is_ok()
    }
}

/// Presence flags.
pub mod presence_flags {
    /// The module is leaving (graceful detach accepted): not a leader candidate, its column
    /// is dropped while its mass stays until the plant releases it.
    pub const LEAVING: u16 = 1;
}

/// Something worth logging.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("mrfa::Event")]
pub struct Event {
    /// Header (sender = module id).
    pub header: Header,
    /// Mission time [s].
    pub t_s: f64,
    /// Kind ([`EventKind`]).
    pub kind: u16,
    /// Module concerned.
    pub id: u16,
    /// Leader at the time.
    pub leader: u16,
    /// Length of `text`.
    pub text_len: u16,
    /// Epoch at the time.
    pub epoch: u64,
    /// A number (kind-dependent).
    pub value: f64,
    /// Free text (UTF-8).
    pub text: [u8; 96],
}

impl Event {
    /// An event with `text` (cut at 96 bytes on a char boundary).
    #[allow(clippy::too_many_arguments)] // one argument per field of a flat wire frame
    pub fn new(header: Header, t_s: f64, kind: EventKind, id: u16, leader: u16, epoch: u64, value: f64, text: &str) -> Self {
        let (text, text_len) = fixed_text(text);
        Self { header, t_s, kind: kind.into(), id, leader, text_len, epoch, value, text }
    }
    /// The text.
    pub fn text(&self) -> &str {
        text_of(&self.text, self.text_len)
    }
    /// Whether this event is of `kind`.
    pub fn is(&self, kind: EventKind) -> bool {
        self.kind == u16::from(kind)
    }
}

impl Frame for Event {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        finite(&[self.t_s, self.value])
    }
    fn codes_valid(&self) -> bool {
        EventKind::try_from(self.kind).is_ok()
    }
}
