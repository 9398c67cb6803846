//! Wire types: every frame that crosses a process boundary, as fixed-size `#[repr(C)]` payloads
//! (zero-copy over iceoryx2). Messages are grouped by direction. Every frame starts with a
//! [`Header`] carrying the wire version and the array's name hash; a receiver drops — and
//! counts — frames of another array, of another wire version, with non-finite numbers, or
//! naming a module outside its membership ([`Reject`]).
//!
//! Versioning rule: any change of a field's meaning, type, order or size bumps [`WIRE_VERSION`].

use iceoryx2::prelude::ZeroCopySend;

pub mod codes;

/// Wire version of every frame in this module.
pub const WIRE_VERSION: u16 = 7;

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

pub mod agent_to_all;
pub mod agent_to_plant;
pub mod coordinator_to_agent;
pub mod plant_to_agent;
pub mod world;

#[cfg(test)]
mod tests;
