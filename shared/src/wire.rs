//! Wire types: every frame that crosses a process boundary, as fixed-size `#[repr(C)]` payloads
//! (zero-copy over iceoryx2). Messages are grouped by direction. Every frame starts with a
//! [`Header`] carrying the wire version and the array's name hash; a receiver drops — and
//! counts — frames of another array, of another wire version, with non-finite numbers, or
//! naming a module outside its membership ([`Reject`]).
//!
//! Versioning rule: any change of a field's meaning, type, order or size bumps [`WIRE_VERSION`].

use iceoryx2::prelude::ZeroCopySend;

/// Wire version of every frame in this module.
pub const WIRE_VERSION: u16 = 6;

/// Largest array a frame can describe (the iceoryx2 payloads are fixed-size).
pub const MAX_MODULES: usize = 64;

/// FNV-1a hash of an array (instance) name: what a frame's header carries.
pub fn name_hash(name: &str) -> u32 {
    name.bytes().fold(0x811C_9DC5u32, |h, b| (h ^ b as u32).wrapping_mul(0x0100_0193))
}

/// Epochs are fencing tokens that name their leader: `term << 16 | (0xFFFF − leader)`. Two
/// modules that claim in the same term therefore never share an epoch (S2 holds by
/// construction), and within a term the lower module id has the higher epoch (ties go to the
/// lower id, ARCHITECTURE.md §3).
pub fn epoch_of(term: u64, leader: u16) -> u64 {
    (term << 16) | (0xFFFF - leader as u64)
}

/// The term of an epoch.
pub fn term_of(epoch: u64) -> u64 {
    epoch >> 16
}

/// The leader an epoch names (0 for epoch 0).
pub fn leader_of(epoch: u64) -> u16 {
    if epoch == 0 { 0 } else { 0xFFFF - (epoch & 0xFFFF) as u16 }
}

/// Common frame header.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("mrfa::Header")]
pub struct Header {
    /// [`WIRE_VERSION`] of the sender.
    pub wire_version: u16,
    /// Sending module id (0 for the plant and the CLI).
    pub sender: u16,
    /// [`name_hash`] of the array instance.
    pub array_hash: u32,
    /// Per-sender sequence number.
    pub seq: u64,
}

impl Header {
    /// A header for `array_hash` from `sender`.
    pub fn new(array_hash: u32, sender: u16, seq: u64) -> Self {
        Self { wire_version: WIRE_VERSION, sender, array_hash, seq }
    }
}

/// Why a received frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// It belongs to another array (name hash differs).
    ForeignArray,
    /// Another wire version.
    WireVersion,
    /// A NaN or infinite number.
    NonFinite,
    /// It names a module outside this receiver's membership, or a count beyond MAX_MODULES.
    UnknownModule,
    /// A protocol code outside its range (hold, motor health, handedness, answer, fault).
    OutOfRange,
}

/// Counters of dropped frames, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct RejectCounts {
    /// Another array's name hash.
    pub foreign_array: u64,
    /// Another wire version.
    pub wire_version: u64,
    /// Non-finite numbers.
    pub non_finite: u64,
    /// Unknown module or bad count.
    pub unknown_module: u64,
    /// A protocol code outside its range.
    #[serde(default)]
    pub out_of_range: u64,
}

impl RejectCounts {
    /// Counts one rejection.
    pub fn count(&mut self, r: Reject) {
        match r {
            Reject::ForeignArray => self.foreign_array += 1,
            Reject::WireVersion => self.wire_version += 1,
            Reject::NonFinite => self.non_finite += 1,
            Reject::UnknownModule => self.unknown_module += 1,
            Reject::OutOfRange => self.out_of_range += 1,
        }
    }
    /// Total.
    pub fn total(&self) -> u64 {
        self.foreign_array + self.wire_version + self.non_finite + self.unknown_module + self.out_of_range
    }
}

/// Implemented by every frame: header access and content validation.
pub trait Frame: Copy + core::fmt::Debug + Send + 'static + ZeroCopySend {
    /// The header.
    fn header(&self) -> &Header;
    /// True when every number is finite and counts are in range.
    fn content_valid(&self) -> bool;
    /// True when every protocol code (hold, health, handedness, answer, fault) is one defined.
    fn codes_valid(&self) -> bool {
        true
    }
    /// Header and content checks for a receiver of `array_hash`.
    fn check(&self, array_hash: u32) -> Result<(), Reject> {
        let h = self.header();
        if h.wire_version != WIRE_VERSION {
            return Err(Reject::WireVersion);
        }
        if h.array_hash != array_hash {
            return Err(Reject::ForeignArray);
        }
        if !self.content_valid() {
            return Err(Reject::NonFinite);
        }
        if !self.codes_valid() { Err(Reject::OutOfRange) } else { Ok(()) }
    }
}

/// `text` in a fixed buffer, cut on a char boundary; returns the buffer and the length used.
fn fixed_text<const N: usize>(text: &str) -> ([u8; N], u16) {
    let mut buf = [0u8; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    buf[..end].copy_from_slice(&text.as_bytes()[..end]);
    (buf, end as u16)
}

/// The UTF-8 text of a fixed buffer.
fn text_of(buf: &[u8], len: u16) -> &str {
    core::str::from_utf8(&buf[..(len as usize).min(buf.len())]).unwrap_or("")
}

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

/// Plant → agents.
pub mod plant_to_agent {
    use super::*;

    /// What one module's IMU, altimeter and ESC report.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
    #[type_name("mrfa::ModuleReading")]
    pub struct ModuleReading {
        /// Module id.
        pub id: u16,
        /// 1 when the ESC timed out and commands 0.
        pub esc_failsafe: u8,
        /// Padding.
        #[serde(skip)]
        pub _pad: [u8; 5],
        /// Height of the module's centre [m].
        pub z_m: f64,
        /// Its vertical speed [m/s].
        pub vz_m_s: f64,
        /// ZYX Euler angles [rad].
        pub euler_rad: [f64; 3],
        /// Body rates [rad/s].
        pub body_rate_rad_s: [f64; 3],
        /// ESC telemetry: actual output w ∈ [0, 1].
        pub esc_output: f64,
        /// The setpoint the ESC followed over the last step, 0 in fail-safe (the agent's own
        /// wire to its ESC: what reached the motor, late setpoints included).
        pub esc_input: f64,
    }

    /// One control tick of the world: every docked module's sensors.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("mrfa::SensorFrame")]
    pub struct SensorFrame {
        /// Header.
        pub header: Header,
        /// Control tick k.
        pub tick: u64,
        /// Mission time t_k [s].
        pub t_s: f64,
        /// Number of valid entries in `modules`.
        pub count: u32,
        /// Flags ([`frame_flags`]).
        pub flags: u32,
        /// Readings, ascending id.
        pub modules: [ModuleReading; MAX_MODULES],
    }

    impl Default for SensorFrame {
        fn default() -> Self {
            Self { header: Header::default(), tick: 0, t_s: 0.0, count: 0, flags: 0, modules: [ModuleReading::default(); MAX_MODULES] }
        }
    }

    /// Sensor-frame flags.
    pub mod frame_flags {
        /// The plant runs in lockstep: every agent acknowledges each frame (a setpoint with
        /// `hold` = `agent_to_plant::hold::ACK`) after it has published what the frame caused.
        pub const LOCKSTEP: u32 = 1;
    }

    impl SensorFrame {
        /// The valid readings.
        pub fn readings(&self) -> &[ModuleReading] {
            &self.modules[..(self.count as usize).min(MAX_MODULES)]
        }
        /// The reading of module `id`.
        pub fn reading(&self, id: u16) -> Option<&ModuleReading> {
            self.readings().iter().find(|m| m.id == id)
        }
    }

    impl Frame for SensorFrame {
        fn header(&self) -> &Header {
            &self.header
        }
        fn content_valid(&self) -> bool {
            self.count as usize <= MAX_MODULES
                && self.t_s.is_finite()
                && self
                    .readings()
                    .iter()
                    .all(|m| finite(&[m.z_m, m.vz_m_s, m.esc_output, m.esc_input]) && finite(&m.euler_rad) && finite(&m.body_rate_rad_s))
        }
    }
}

/// Agent → all agents (and monitors).
pub mod agent_to_all {
    use super::*;

    /// Motor health as the module's own agent sees it (code, value).
    pub mod health {
        /// Works.
        pub const HEALTHY: u8 = 0;
        /// No output.
        pub const DEAD: u8 = 1;
        /// Frozen at `value`.
        pub const STUCK: u8 = 2;
        /// Thrust scaled by `value`.
        pub const DEGRADED: u8 = 3;
    }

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
        /// Motor health code ([`health`]).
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
            crate::Hand::from_kappa(self.kappa).is_some() && self.motor_health <= health::DEGRADED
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
}

/// Coordinator → agents.
pub mod coordinator_to_agent {
    use super::*;

    /// The motor commands of one tick for the whole array.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("mrfa::ArrayCommand")]
    pub struct ArrayCommand {
        /// Header (sender = leader id).
        pub header: Header,
        /// Leader's epoch.
        pub epoch: u64,
        /// Version of the membership the command was computed for.
        pub membership_version: u64,
        /// Control tick k the command answers.
        pub tick: u64,
        /// Mission time t_k [s].
        pub t_s: f64,
        /// Leader id.
        pub leader_id: u16,
        /// 1 while the array flies an emergency landing ([`Self::landing_plan`] holds it), else 0.
        pub landing: u16,
        /// Number of valid entries.
        pub count: u32,
        /// Module ids of the membership, ascending.
        pub ids: [u16; MAX_MODULES],
        /// PWM per module.
        pub u: [f64; MAX_MODULES],
        /// The leader's payload estimate (issue 16): extra mass [kg] and its first moment about
        /// the lattice origin [kg m] (x, y); zeros without the estimator. Every agent keeps the
        /// last it accepted, so that a new leader starts its estimator where the old one was.
        pub payload: [f64; 3],
        /// The emergency landing being flown (issue 16), zeros unless `landing` is 1: mission
        /// time the descent began [s], its start height [m], the yaw held [rad]. A new leader
        /// flies the same descent.
        pub landing_plan: [f64; 3],
        /// Columns ramping into or out of the allocation (issue 16), so that a new leader goes
        /// on with them; entries with `id` 0 are empty. More ramps at once than fit are not
        /// handed over (those columns take their full share at a takeover).
        pub ramps: [RampEntry; MAX_RAMPS],
    }

    /// How many column ramps a command hands over.
    pub const MAX_RAMPS: usize = 4;

    /// One column ramp of [`ArrayCommand::ramps`].
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
    #[type_name("mrfa::RampEntry")]
    pub struct RampEntry {
        /// Mission time the ramp began [s].
        pub since_s: f64,
        /// Module ramping (0: no entry).
        pub id: u16,
        /// 0 ramping in (0 → its share), 1 ramping out (its share → its own weight).
        pub out: u8,
        /// Padding.
        pub _pad: [u8; 5],
    }

    impl Default for ArrayCommand {
        fn default() -> Self {
            Self {
                header: Header::default(),
                epoch: 0,
                membership_version: 0,
                tick: 0,
                t_s: 0.0,
                leader_id: 0,
                landing: 0,
                count: 0,
                ids: [0; MAX_MODULES],
                u: [0.0; MAX_MODULES],
                payload: [0.0; 3],
                landing_plan: [0.0; 3],
                ramps: [RampEntry::default(); MAX_RAMPS],
            }
        }
    }

    impl ArrayCommand {
        /// The command for module `id`, if the membership names it.
        pub fn slot(&self, id: u16) -> Option<f64> {
            let n = (self.count as usize).min(MAX_MODULES);
            self.ids[..n].iter().position(|&m| m == id).map(|i| self.u[i])
        }
        /// The membership.
        pub fn members(&self) -> &[u16] {
            &self.ids[..(self.count as usize).min(MAX_MODULES)]
        }
    }

    impl Frame for ArrayCommand {
        fn header(&self) -> &Header {
            &self.header
        }
        fn content_valid(&self) -> bool {
            self.count as usize <= MAX_MODULES
                && self.t_s.is_finite()
                && finite(&self.u[..self.count as usize])
                && finite(&self.payload)
                && finite(&self.landing_plan)
                && self.ramps.iter().all(|r| r.since_s.is_finite())
        }
        fn codes_valid(&self) -> bool {
            self.landing <= 1 && self.ramps.iter().all(|r| r.out <= 1)
        }
    }
}

/// Agent → plant.
pub mod agent_to_plant {
    use super::*;

    /// `MotorSetpoint::hold` codes.
    pub mod hold {
        /// From a command of the leader.
        pub const COMMAND: u8 = 0;
        /// No valid command: the agent holds the average of its recent setpoints.
        pub const HOLD: u8 = 1;
        /// Hold timed out: failing safe (ramp down).
        pub const FAILSAFE: u8 = 2;
        /// Lockstep acknowledgement of a sensor frame; not a setpoint (the ESC ignores it).
        pub const ACK: u8 = 3;
    }

    /// One motor's setpoint.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
    #[type_name("mrfa::MotorSetpoint")]
    pub struct MotorSetpoint {
        /// Header (sender = module id).
        pub header: Header,
        /// Epoch of the command this came from (0: a hold or failsafe value).
        pub epoch: u64,
        /// Tick it is for.
        pub tick: u64,
        /// Tick of the command it derives from (a hold derives from the last accepted command).
        pub command_tick: u64,
        /// Membership version of that command: with (epoch, leader) it names the membership
        /// the module acted under, even when that one command is missing from a log (a killed
        /// leader's last commands can be lost with its sockets).
        pub membership_version: u64,
        /// PWM.
        pub u: f64,
        /// Module id.
        pub id: u16,
        /// Leader of that epoch.
        pub leader_id: u16,
        /// What this is ([`hold`]).
        pub hold: u8,
        /// Padding.
        #[serde(skip)]
        pub _pad: [u8; 3],
    }

    impl Frame for MotorSetpoint {
        fn header(&self) -> &Header {
            &self.header
        }
        fn content_valid(&self) -> bool {
            self.u.is_finite() && self.id != 0
        }
        fn codes_valid(&self) -> bool {
            self.hold <= hold::ACK
        }
    }
}

/// CLI → plant (world requests) and back.
pub mod world {
    use super::*;

    /// Request kinds.
    pub mod kind {
        /// Start the mission clock.
        pub const START: u8 = 1;
        /// Pause the mission clock.
        pub const PAUSE: u8 = 2;
        /// Resume it.
        pub const RESUME: u8 = 3;
        /// Stop the plant (it writes its logs and exits).
        pub const STOP: u8 = 4;
        /// Dock a module.
        pub const ATTACH: u8 = 5;
        /// Release a module.
        pub const DETACH: u8 = 6;
        /// Inject a motor fault (`fault` code, `value`).
        pub const FAULT: u8 = 7;
        /// Apply a gust (`value` = force N along x for 0.1 s).
        pub const GUST: u8 = 8;
        /// Supervisor only: signal an agent (`fault` = signal code of `events::Signal`).
        pub const KILL: u8 = 9;
        /// Supervisor only: start a killed agent again.
        pub const RESTART: u8 = 10;
        /// Supervisor only: cut a computer off the network (`id` = n for host hn, 0 for the
        /// leader's host).
        pub const CUT: u8 = 11;
        /// Supervisor only: bring a cut computer back (`id` as for CUT).
        pub const HEAL: u8 = 12;
        /// The array picks up a payload: `value` = mass [kg] at (`x_m`, `y_m`), lattice frame.
        pub const PAYLOAD: u8 = 13;
        /// The array drops its payload.
        pub const PAYLOAD_DROP: u8 = 14;
    }

    /// Request kinds on the admin channel (launcher → agents; the leader answers).
    pub mod admin {
        /// May module `id` dock at (`cell_q`, `cell_r`) with `kappa`? (The leader validates.)
        pub const CHECK_ATTACH: u8 = 1;
        /// Graceful detach of `id`, phase 1: check ACAI without it, drop its column.
        pub const PREPARE_DETACH: u8 = 2;
        /// Phase 2: the plant released the body; everyone forgets the module.
        pub const COMMIT_DETACH: u8 = 3;
    }

    /// A request to the world.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
    #[type_name("mrfa::WorldRequest")]
    pub struct WorldRequest {
        /// Header.
        pub header: Header,
        /// Request id (echoed in the response).
        pub request_id: u64,
        /// Value (fault value, gust force).
        pub value: f64,
        /// Kind ([`kind`]).
        pub kind: u8,
        /// Handedness κ for attach.
        pub kappa: u8,
        /// Module id.
        pub id: u16,
        /// Cell q (attach).
        pub cell_q: i32,
        /// Cell r (attach).
        pub cell_r: i32,
        /// Fault code: 0 clear, 1 off, 2 stuck, 3 degraded.
        pub fault: u8,
        /// Padding.
        #[serde(skip)]
        pub _pad: [u8; 3],
        /// Payload position x, lattice frame [m].
        pub x_m: f64,
        /// Payload position y, lattice frame [m].
        pub y_m: f64,
    }

    impl Frame for WorldRequest {
        fn header(&self) -> &Header {
            &self.header
        }
        fn content_valid(&self) -> bool {
            self.value.is_finite() && self.x_m.is_finite() && self.y_m.is_finite()
        }
        fn codes_valid(&self) -> bool {
            // An attach names a handedness; a fault request names a fault (KILL: a signal 0-2).
            self.fault <= 3 && (self.kind != kind::ATTACH || crate::Hand::from_kappa(self.kappa).is_some())
        }
    }

    /// The plant's answer.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("mrfa::WorldResponse")]
    pub struct WorldResponse {
        /// Header.
        pub header: Header,
        /// Request answered.
        pub request_id: u64,
        /// 1 = done, 0 = refused.
        pub ok: u8,
        /// Padding.
        pub _pad: u8,
        /// Length of `message`.
        pub message_len: u16,
        /// Padding.
        pub _pad2: u32,
        /// Why, when refused (UTF-8).
        pub message: [u8; 120],
    }

    impl WorldResponse {
        /// A response.
        pub fn new(header: Header, request_id: u64, ok: bool, message: &str) -> Self {
            let (message, message_len) = fixed_text(message);
            Self { header, request_id, ok: ok as u8, _pad: 0, message_len, _pad2: 0, message }
        }
        /// The message.
        pub fn message(&self) -> &str {
            text_of(&self.message, self.message_len)
        }
    }

    impl Frame for WorldResponse {
        fn header(&self) -> &Header {
            &self.header
        }
        fn content_valid(&self) -> bool {
            true
        }
        fn codes_valid(&self) -> bool {
            self.ok <= 2 // 0 refused, 1 done, 2 handed over (ask the new leader)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epochs_order_by_term_then_lower_leader_id() {
        assert!(epoch_of(2, 9) > epoch_of(1, 1));
        assert!(epoch_of(1, 2) > epoch_of(1, 4));
        assert_eq!((term_of(epoch_of(7, 4)), leader_of(epoch_of(7, 4))), (7, 4));
    }

    #[test]
    fn iceoryx2_type_names_are_the_documented_stable_ones() {
        // docs/wire.md: a subscriber in another language opens each service with these.
        // SAFETY: type_name only returns the derive's string.
        let names = unsafe {
            [
                <plant_to_agent::SensorFrame as ZeroCopySend>::type_name(),
                <agent_to_all::Presence as ZeroCopySend>::type_name(),
                <agent_to_all::Event as ZeroCopySend>::type_name(),
                <coordinator_to_agent::ArrayCommand as ZeroCopySend>::type_name(),
                <agent_to_plant::MotorSetpoint as ZeroCopySend>::type_name(),
                <world::WorldRequest as ZeroCopySend>::type_name(),
                <world::WorldResponse as ZeroCopySend>::type_name(),
            ]
        };
        let expected = [
            "mrfa::SensorFrame",
            "mrfa::Presence",
            "mrfa::Event",
            "mrfa::ArrayCommand",
            "mrfa::MotorSetpoint",
            "mrfa::WorldRequest",
            "mrfa::WorldResponse",
        ];
        assert_eq!(names, expected);
        let doc = include_str!("../../docs/wire.md");
        for n in expected {
            assert!(doc.contains(&format!("`{n}`")), "docs/wire.md does not name {n}");
        }
    }

    #[test]
    fn payload_sizes_are_fixed() {
        assert_eq!(core::mem::size_of::<plant_to_agent::ModuleReading>(), 88);
        assert_eq!(core::mem::size_of::<plant_to_agent::SensorFrame>(), 16 + 24 + 64 * 88);
        assert_eq!(core::mem::size_of::<agent_to_plant::MotorSetpoint>(), 64);
        // docs/wire.md states these sizes and offsets.
        assert_eq!(core::mem::size_of::<Header>(), 16);
        assert_eq!(core::mem::size_of::<agent_to_all::Presence>(), 64);
        assert_eq!(core::mem::size_of::<agent_to_all::Event>(), 144);
        assert_eq!(core::mem::size_of::<coordinator_to_agent::ArrayCommand>(), 720 + 24 + 4 * 16);
        assert_eq!(core::mem::size_of::<world::WorldRequest>(), 64);
        assert_eq!(core::mem::size_of::<world::WorldResponse>(), 152);
    }

    #[test]
    fn foreign_and_old_frames_are_rejected() {
        let h = name_hash("a");
        let mut sp = agent_to_plant::MotorSetpoint { header: Header::new(h, 1, 0), id: 1, u: 0.3, ..Default::default() };
        assert_eq!(sp.check(h), Ok(()));
        assert_eq!(sp.check(name_hash("b")), Err(Reject::ForeignArray));
        sp.u = f64::NAN;
        assert_eq!(sp.check(h), Err(Reject::NonFinite));
        sp.header.wire_version = 0;
        assert_eq!(sp.check(h), Err(Reject::WireVersion));
    }
}
