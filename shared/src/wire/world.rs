//! CLI → plant (world requests) and back; the admin channel (launcher → agents) uses the
//! same frames.

pub use super::codes::{AdminKind, Answer, FaultCode, RequestKind};
use super::{codes::UnknownCode, *};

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
    /// Kind: a [`RequestKind`] on the world channel, an [`AdminKind`] on the admin channel.
    pub kind: u8,
    /// Handedness κ for attach.
    pub kappa: u8,
    /// Module id.
    pub id: u16,
    /// Cell q (attach).
    pub cell_q: i32,
    /// Cell r (attach).
    pub cell_r: i32,
    /// A [`FaultCode`] (`RequestKind::Fault`) or a signal code (`RequestKind::Kill`).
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
        // One frame type serves the world and the admin channel, so the kind is checked against
        // both tables; each receiver then converts to its own and refuses the other's. A fault
        // request names a fault (a kill a signal, whose codes 0-2 are a part of the same range);
        // an attach names a handedness.
        let attach = self.kind == RequestKind::Attach as u8;
        (RequestKind::try_from(self.kind).is_ok() || AdminKind::try_from(self.kind).is_ok())
            && FaultCode::try_from(self.fault).is_ok()
            && (!attach || crate::Hand::from_kappa(self.kappa).is_some())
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
    /// How it was answered ([`Answer`]).
    pub ok: u8,
    /// Padding.
    pub _pad: u8,
    /// Length of `message`.
    pub message_len: u16,
    /// Padding.
    pub _pad2: u32,
    /// The answerer's mission time when it answered [s]: the plant's clock (what the
    /// launcher reads the mission time from, [`RequestKind::Clock`]); 0 from an answerer
    /// without one.
    pub t_s: f64,
    /// Why, when refused (UTF-8).
    pub message: [u8; 120],
}

impl WorldResponse {
    /// A response (at mission time 0: [`Self::at`] sets it).
    pub fn new(header: Header, request_id: u64, answer: Answer, message: &str) -> Self {
        let (message, message_len) = fixed_text(message);
        Self { header, request_id, ok: answer.into(), _pad: 0, message_len, _pad2: 0, t_s: 0.0, message }
    }
    /// The same response answered at mission time `t_s`.
    pub fn at(self, t_s: f64) -> Self {
        Self { t_s, ..self }
    }
    /// How it was answered (a checked frame's answer is always defined).
    pub fn answer(&self) -> Result<Answer, UnknownCode> {
        Answer::try_from(self.ok)
    }
    /// True when the request was done.
    pub fn done(&self) -> bool {
        self.ok == Answer::Done as u8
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
        self.t_s.is_finite()
    }
    fn codes_valid(&self) -> bool {
        self.answer().is_ok()
    }
}

impl From<bool> for Answer {
    /// Done or refused.
    fn from(done: bool) -> Self {
        if done { Answer::Done } else { Answer::Refused }
    }
}
