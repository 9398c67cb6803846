//! The one encoding of frames on the network: postcard (serde, varint integers, fixed
//! little-endian floats, a frozen format). iceoryx2 moves the `#[repr(C)]` frames of
//! [`crate::wire`] as they are; anything that leaves shared memory (the Zenoh transport of
//! issue 5, recordings, a ground station) goes through [`encode`] and [`decode`] here.
//!
//! Frames with fixed 64-entry or text arrays travel as their valid part only (`count` entries,
//! `text_len` bytes): a sensor frame of MRFA-1 is ≈ 0.5 kB instead of 5 kB. The golden-byte
//! tests below pin the encoding of every frame type; changing it is a `WIRE_VERSION` bump.

use crate::wire::{
    Frame, Header, MAX_MODULES,
    agent_to_all::{Event, EventKind, Presence},
    agent_to_plant::MotorSetpoint,
    coordinator_to_agent::{ArrayCommand, MAX_RAMPS, RampEntry},
    plant_to_agent::{ModuleReading, SensorFrame},
    world::{WorldRequest, WorldResponse},
};
use serde::{Deserialize, Serialize};

/// Why bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// Not a valid postcard encoding of the frame type.
    #[error("malformed {frame}: {reason}")]
    Malformed {
        /// Frame type.
        frame: &'static str,
        /// postcard's reason.
        reason: String,
    },
    /// More entries than a frame can hold.
    #[error("{frame}: {len} entries > {max}")]
    TooLong {
        /// Frame type.
        frame: &'static str,
        /// Entries received.
        len: usize,
        /// Capacity.
        max: usize,
    },
}

/// A frame type with a network encoding.
pub trait Codec: Frame + Sized {
    /// Name in errors.
    const NAME: &'static str;
    /// postcard bytes.
    fn encode(&self) -> Vec<u8>;
    /// From postcard bytes.
    fn decode(bytes: &[u8]) -> Result<Self, CodecError>;
    /// The module a per-module stream's frame comes from (its key is `…/{segment}/{id}`).
    fn source_module(&self) -> Option<u16> {
        None
    }
}

fn to_vec<T: Serialize>(v: &T) -> Vec<u8> {
    postcard::to_stdvec(v).expect("frames always serialize")
}

fn fits(frame: &'static str, len: usize) -> Result<(), CodecError> {
    if len > MAX_MODULES { Err(CodecError::TooLong { frame, len, max: MAX_MODULES }) } else { Ok(()) }
}

/// Decodes one whole frame: bytes left over after it are malformed too (postcard's
/// `from_bytes` would ignore them, so a frame glued to garbage passed).
fn from<'a, T: Deserialize<'a>>(frame: &'static str, bytes: &'a [u8]) -> Result<T, CodecError> {
    let (value, rest) = postcard::take_from_bytes(bytes).map_err(|e| CodecError::Malformed { frame, reason: e.to_string() })?;
    if rest.is_empty() { Ok(value) } else { Err(CodecError::Malformed { frame, reason: format!("{} bytes after the frame", rest.len()) }) }
}

macro_rules! plain {
    ($ty:ty, $name:literal $(, $source:ident)?) => {
        impl Codec for $ty {
            const NAME: &'static str = $name;
            fn encode(&self) -> Vec<u8> {
                to_vec(self)
            }
            fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
                from(Self::NAME, bytes)
            }
            $(fn source_module(&self) -> Option<u16> {
                Some(self.$source)
            })?
        }
    };
}
plain!(Presence, "Presence", id);
plain!(MotorSetpoint, "MotorSetpoint", id);
plain!(WorldRequest, "WorldRequest");

#[derive(Serialize, Deserialize)]
struct SensorMsg {
    header: Header,
    tick: u64,
    t_s: f64,
    flags: u32,
    modules: Vec<ModuleReading>,
}

impl Codec for SensorFrame {
    const NAME: &'static str = "SensorFrame";
    fn encode(&self) -> Vec<u8> {
        to_vec(&SensorMsg { header: self.header, tick: self.tick, t_s: self.t_s, flags: self.flags, modules: self.readings().to_vec() })
    }
    fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
        let m: SensorMsg = from(Self::NAME, bytes)?;
        fits(Self::NAME, m.modules.len())?;
        let mut f =
            SensorFrame { header: m.header, tick: m.tick, t_s: m.t_s, count: m.modules.len() as u32, flags: m.flags, ..Default::default() };
        f.modules[..m.modules.len()].copy_from_slice(&m.modules);
        Ok(f)
    }
}

#[derive(Serialize, Deserialize)]
struct CommandMsg {
    header: Header,
    epoch: u64,
    membership_version: u64,
    tick: u64,
    t_s: f64,
    leader_id: u16,
    members: Vec<(u16, f64)>,
    payload: [f64; 3],
    landing: u16,
    landing_plan: [f64; 3],
    /// The used ramp entries: (id, out, since_s).
    ramps: Vec<(u16, u8, f64)>,
}

impl Codec for ArrayCommand {
    const NAME: &'static str = "ArrayCommand";
    fn encode(&self) -> Vec<u8> {
        let members = self.members().iter().zip(self.u.iter()).map(|(&id, &u)| (id, u)).collect();
        to_vec(&CommandMsg {
            header: self.header,
            epoch: self.epoch,
            membership_version: self.membership_version,
            tick: self.tick,
            t_s: self.t_s,
            leader_id: self.leader_id,
            members,
            payload: self.payload,
            landing: self.landing,
            landing_plan: self.landing_plan,
            ramps: self.ramps.iter().filter(|r| r.id != 0).map(|r| (r.id, r.out, r.since_s)).collect(),
        })
    }
    fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
        let m: CommandMsg = from(Self::NAME, bytes)?;
        fits(Self::NAME, m.members.len())?;
        let mut c = ArrayCommand {
            header: m.header,
            epoch: m.epoch,
            membership_version: m.membership_version,
            tick: m.tick,
            t_s: m.t_s,
            leader_id: m.leader_id,
            count: m.members.len() as u32,
            payload: m.payload,
            landing: m.landing,
            landing_plan: m.landing_plan,
            ..Default::default()
        };
        for (i, (id, u)) in m.members.into_iter().enumerate() {
            c.ids[i] = id;
            c.u[i] = u;
        }
        if m.ramps.len() > MAX_RAMPS {
            return Err(CodecError::TooLong { frame: Self::NAME, len: m.ramps.len(), max: MAX_RAMPS });
        }
        for (slot, (id, out, since_s)) in c.ramps.iter_mut().zip(m.ramps) {
            *slot = RampEntry { since_s, id, out, _pad: [0; 5] };
        }
        Ok(c)
    }
}

#[derive(Serialize, Deserialize)]
struct EventMsg<'a> {
    header: Header,
    t_s: f64,
    kind: u16,
    id: u16,
    leader: u16,
    epoch: u64,
    value: f64,
    text: &'a str,
}

impl Codec for Event {
    const NAME: &'static str = "Event";
    fn encode(&self) -> Vec<u8> {
        to_vec(&EventMsg {
            header: self.header,
            t_s: self.t_s,
            kind: self.kind,
            id: self.id,
            leader: self.leader,
            epoch: self.epoch,
            value: self.value,
            text: self.text(),
        })
    }
    fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
        let m: EventMsg = from(Self::NAME, bytes)?;
        let mut e = Event::new(m.header, m.t_s, EventKind::Ready, m.id, m.leader, m.epoch, m.value, m.text);
        e.kind = m.kind; // as received: `Frame::check` judges it, as for a zero-copy frame
        Ok(e)
    }
}

#[derive(Serialize, Deserialize)]
struct ResponseMsg<'a> {
    header: Header,
    request_id: u64,
    ok: u8,
    t_s: f64,
    message: &'a str,
}

impl Codec for WorldResponse {
    const NAME: &'static str = "WorldResponse";
    fn encode(&self) -> Vec<u8> {
        to_vec(&ResponseMsg { header: self.header, request_id: self.request_id, ok: self.ok, t_s: self.t_s, message: self.message() })
    }
    fn decode(bytes: &[u8]) -> Result<Self, CodecError> {
        let m: ResponseMsg = from(Self::NAME, bytes)?;
        // The byte as sent, defined or not: Frame::check judges it, as for a zero-copy frame.
        let mut r = WorldResponse::new(m.header, m.request_id, crate::wire::codes::Answer::Refused, m.message).at(m.t_s);
        r.ok = m.ok;
        Ok(r)
    }
}

/// Files of records (the coordinator journal, `module-agent/src/journal.rs`): each record a
/// little-endian `u32` length and the postcard bytes of one value, so that a file cut short
/// by a kill ends in one incomplete record that the reader can tell from a corrupt one.
/// Appends to a reused buffer: no allocation once it has grown.
pub fn append_record<T: Serialize>(buf: &mut Vec<u8>, value: &T) {
    let at = buf.len();
    buf.extend_from_slice(&[0; 4]);
    let mut bytes = postcard::to_extend(value, std::mem::take(buf)).expect("records always serialize");
    let len = u32::try_from(bytes.len() - at - 4).expect("a record is under 4 GiB");
    bytes[at..at + 4].copy_from_slice(&len.to_le_bytes());
    *buf = bytes;
}

/// The records of a file: each with its byte offset, and how many bytes at the end do not
/// make a whole record (a writer killed mid-record).
pub fn split_records(bytes: &[u8]) -> (Vec<(usize, &[u8])>, usize) {
    let mut records = Vec::new();
    let mut at = 0;
    while let Some(len) = bytes.get(at..at + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize) {
        let Some(record) = bytes.get(at + 4..at + 4 + len) else { break };
        records.push((at, record));
        at += 4 + len;
    }
    (records, bytes.len() - at)
}

/// Decodes one record's bytes (all of them: a record with bytes left over is malformed).
pub fn decode_record<'a, T: Deserialize<'a>>(what: &'static str, bytes: &'a [u8]) -> Result<T, CodecError> {
    from(what, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::name_hash;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    fn header() -> Header {
        Header::new(name_hash("mrfa-1"), 4, 7)
    }

    /// Encodes `frame`, compares with the pinned bytes, decodes and re-encodes to the same bytes
    /// (the decoded frame carries every encoded field).
    fn round_trip<T: Codec>(frame: T, golden: &str) {
        let bytes = frame.encode();
        assert_eq!(hex(&bytes), golden, "{}: the encoding changed (that is a WIRE_VERSION bump)", T::NAME);
        let back = T::decode(&bytes).unwrap();
        assert_eq!(back.encode(), bytes, "{}", T::NAME);
        assert_eq!(back.header(), frame.header());
    }

    #[test]
    fn every_frame_type_has_a_pinned_encoding() {
        let mut sensors = SensorFrame { header: header(), tick: 5000, t_s: 5.0, count: 1, flags: 1, ..Default::default() };
        sensors.modules[0] = ModuleReading {
            id: 4,
            esc_failsafe: 0,
            _pad: [0; 5],
            z_m: 2.0,
            vz_m_s: -0.5,
            euler_rad: [0.1, -0.2, 0.3],
            body_rate_rad_s: [0.0; 3],
            esc_output: 0.25,
            esc_input: 0.3,
        };
        round_trip(sensors, GOLDEN[0]);
        let presence = Presence {
            header: header(),
            id: 4,
            kappa: 2,
            motor_health: 3,
            cell_q: 0,
            cell_r: -1,
            leader_seen: 4,
            flags: 1,
            health_value: 0.5,
            mass_kg: 0.235,
            epoch_seen: 131067,
            t_s: 5.0,
        };
        round_trip(presence, GOLDEN[1]);
        let mut command = ArrayCommand {
            header: header(),
            epoch: 131067,
            membership_version: 2,
            tick: 5000,
            t_s: 5.0,
            leader_id: 4,
            count: 2,
            ..Default::default()
        };
        command.ids[..2].copy_from_slice(&[1, 4]);
        command.u[..2].copy_from_slice(&[0.25, 0.5]);
        command.landing = 1;
        command.landing_plan = [4.5, 2.0, 0.25];
        command.ramps[0] = RampEntry { since_s: 4.75, id: 1, out: 1, _pad: [0; 5] };
        round_trip(command, GOLDEN[2]);
        let setpoint = MotorSetpoint {
            header: header(),
            epoch: 131067,
            tick: 5000,
            command_tick: 5000,
            membership_version: 2,
            u: 0.25,
            id: 4,
            leader_id: 4,
            hold: 0,
            _pad: [0; 3],
        };
        round_trip(setpoint, GOLDEN[3]);
        round_trip(Event::new(header(), 5.0, EventKind::Elected, 4, 4, 131067, 1.0, "module 4 leads"), GOLDEN[4]);
        let request = WorldRequest {
            header: header(),
            request_id: 9,
            value: 0.35,
            kind: 7,
            kappa: 0,
            id: 6,
            cell_q: 0,
            cell_r: 0,
            fault: 2,
            _pad: [0; 3],
            x_m: 0.0,
            y_m: 0.0,
        };
        round_trip(request, GOLDEN[5]);
        round_trip(WorldResponse::new(header(), 9, crate::wire::codes::Answer::Done, "ok").at(2.5), GOLDEN[6]);
    }

    #[test]
    fn bad_bytes_are_an_error_naming_the_frame() {
        let e = SensorFrame::decode(&[1, 2, 3]).unwrap_err();
        assert!(e.to_string().contains("SensorFrame"), "{e}");
        assert!(Presence::decode(&[]).unwrap_err().to_string().contains("Presence"));
    }

    #[test]
    fn more_entries_than_a_frame_holds_is_an_error_naming_the_limit() {
        let msg = CommandMsg {
            header: header(),
            epoch: 1,
            membership_version: 1,
            tick: 1,
            t_s: 0.0,
            leader_id: 1,
            members: vec![(1, 0.5); MAX_MODULES + 1],
            payload: [0.0; 3],
            landing: 0,
            landing_plan: [0.0; 3],
            ramps: Vec::new(),
        };
        let e = ArrayCommand::decode(&to_vec(&msg)).unwrap_err();
        assert_eq!(e.to_string(), format!("ArrayCommand: {} entries > {MAX_MODULES}", MAX_MODULES + 1));
    }

    /// postcard bytes of the frames above (hex), in that order.
    const GOLDEN: [&str; 7] = [
        "070499eb93d8090788270000000000001440010104000000000000000040000000000000e0bf9a9999999999b93f9a9999999999c9bf333333333333d33f000000000000000000000000000000000000000000000000000000000000d03f333333333333d33f",
        "070499eb93d8090704020300010401000000000000e03f14ae47e17a14ce3ffbff070000000000001440",
        "070499eb93d80907fbff070288270000000000001440040201000000000000d03f04000000000000e03f0000000000000000000000000000000000000000000000000100000000000012400000000000000040000000000000d03f0101010000000000001340",
        "070499eb93d80907fbff078827882702000000000000d03f040400",
        "070499eb93d809070000000000001440010404fbff07000000000000f03f0e6d6f64756c652034206c65616473",
        "070499eb93d8090709666666666666d63f07000600000200000000000000000000000000000000",
        "070499eb93d8090709010000000000000440026f6b",
    ];

    #[test]
    fn records_split_whole_and_leave_a_cut_tail() {
        let mut buf = Vec::new();
        append_record(&mut buf, &(1u16, 0.5f64));
        append_record(&mut buf, &"second");
        let whole = buf.len();
        append_record(&mut buf, &[7u8; 9]);
        buf.truncate(buf.len() - 3); // killed mid-record
        let (records, cut) = split_records(&buf);
        assert_eq!(records.len(), 2);
        assert_eq!(cut, buf.len() - whole);
        assert_eq!(records[1].0, 4 + records[0].1.len());
        assert_eq!(decode_record::<(u16, f64)>("pair", records[0].1).unwrap(), (1, 0.5));
        assert_eq!(decode_record::<&str>("text", records[1].1).unwrap(), "second");
        assert!(matches!(decode_record::<(u16, f64)>("pair", records[1].1), Err(CodecError::Malformed { frame: "pair", .. })));
    }
}
