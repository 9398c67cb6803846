//! Agent → all agents (and monitors).

pub use super::codes::HealthCode;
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

/// Event kinds on the events channel.
pub mod event_kind {
    /// A module claimed leadership (value = epoch).
    pub const ELECTED: u16 = 1;
    /// A leader stood down.
    pub const STOOD_DOWN: u16 = 2;
    /// The coordinator rebuilt its model and allocation.
    pub const REALLOCATED: u16 = 3;
    /// Frames were dropped (value = count so far).
    pub const REJECTED: u16 = 4;
    /// A module became ready.
    pub const READY: u16 = 5;
    /// An agent held its setpoint (no valid command): an episode's end with the ticks it
    /// held (value; rate-limited, later short holds folded in) or the start of a fail-safe.
    pub const HOLDING: u16 = 6;
    /// The leader's membership lost module `id` (value: 1 = transport says dead, 0 = stale).
    pub const MEMBER_LOST: u16 = 7;
    /// The leader's membership (re)gained module `id`.
    pub const MEMBER_JOINED: u16 = 8;
    /// A module's own agent changed its motor health (value: health code).
    pub const HEALTH: u16 = 9;
    /// What the live motors can still do after a reallocation (value: ACAI; text says
    /// "full control", "yaw lost, landing" or "uncontrollable …").
    pub const CONTROL: u16 = 10;
    /// Plant: a scheduled scenario event is due; the mission clock is paused (value: index).
    pub const EVENT_DUE: u16 = 11;
    /// Launcher: an action was executed (value: 1 done, 0 refused; text: what).
    pub const ACTION: u16 = 12;
    /// A request was refused by the leader (value: request id; text: why).
    pub const REFUSED: u16 = 13;
    /// The leader's online estimate of the array's mass and centre of mass moved (value:
    /// mass [kg]; text: mass, payload and CoM about the reference point).
    pub const ESTIMATE: u16 = 14;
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
    /// Kind ([`event_kind`]).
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
    pub fn new(header: Header, t_s: f64, kind: u16, id: u16, leader: u16, epoch: u64, value: f64, text: &str) -> Self {
        let (text, text_len) = fixed_text(text);
        Self { header, t_s, kind, id, leader, text_len, epoch, value, text }
    }
    /// The text.
    pub fn text(&self) -> &str {
        text_of(&self.text, self.text_len)
    }
}

impl Frame for Event {
    fn header(&self) -> &Header {
        &self.header
    }
    fn content_valid(&self) -> bool {
        finite(&[self.t_s, self.value])
    }
}
