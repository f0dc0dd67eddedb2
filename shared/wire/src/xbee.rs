//! XBee API frames (Digi "API operation", AP = 1 and AP = 2).
//!
//! On the wire: `0x7E | length (u16 big-endian) | frame type | frame fields | checksum`. The
//! length counts the frame type and fields ("frame data"); the checksum is
//! `0xFF − (sum of the frame data & 0xFF)`, so frame data plus checksum sums to `0xFF`.
//! In [`Mode::Escaped`] every byte after the start delimiter that is `0x7E`, `0x7D`, `0x11` or
//! `0x13` is sent as `0x7D, b ^ 0x20` — length bytes and checksum included; length and checksum
//! are computed over the unescaped bytes.
//!
//! Multi-byte addresses are big-endian on the wire and plain integers here.

mod at;
mod decoder;

pub use at::{
    AtCommand, AtResponse, REMOTE_APPLY_CHANGES, RemoteAtRequest, RemoteAtResponse, at_status,
    at_status_code, at_status_name, at_value_u64,
};
pub use decoder::{Decoder, DecoderStats};

use core::fmt;

/// Start delimiter of every frame.
pub const START: u8 = 0x7E;
/// Escape marker in mode 2.
pub const ESCAPE: u8 = 0x7D;
/// Software flow control XON, escaped in mode 2.
pub const XON: u8 = 0x11;
/// Software flow control XOFF, escaped in mode 2.
pub const XOFF: u8 = 0x13;
/// An escaped byte is sent XOR this.
pub const ESCAPE_XOR: u8 = 0x20;

/// Largest frame data (type byte + fields + RF data) encoded or accepted. A 0x10 Transmit
/// Request with the 802.15.4 maximum of [`MAX_RF_PAYLOAD`] bytes is 114; the rest is room for
/// the radio's own local frames (AT responses). Longer length fields are treated as line noise.
pub const MAX_FRAME_DATA: usize = 128;
/// RF payload limit of the XBee 802.15.4 radios (less with encryption enabled).
pub const MAX_RF_PAYLOAD: usize = 100;
/// Start delimiter, two length bytes and the checksum around the frame data.
pub const FRAME_OVERHEAD: usize = 4;

/// 64-bit broadcast address.
pub const BROADCAST64: u64 = 0x0000_0000_0000_FFFF;
/// 16-bit address "unknown / use the 64-bit address".
pub const UNKNOWN16: u16 = 0xFFFE;

/// Frame type bytes.
pub mod frame_type {
    /// 0x10 Transmit Request (host → radio).
    pub const TRANSMIT_REQUEST: u8 = 0x10;
    /// 0x90 Receive Packet (radio → host).
    pub const RECEIVE_PACKET: u8 = 0x90;
    /// 0x8B Transmit Status (radio → host), answers a 0x10 with a non-zero frame id.
    pub const TRANSMIT_STATUS: u8 = 0x8B;
    /// 0x01 legacy 802.15.4 TX Request with 16-bit address.
    pub const TX16: u8 = 0x01;
    /// 0x89 legacy 802.15.4 TX Status (radio → host), answers a 0x01 with a non-zero frame id.
    pub const TX16_STATUS: u8 = 0x89;
    /// 0x81 legacy 802.15.4 RX Packet with 16-bit address.
    pub const RX16: u8 = 0x81;
    /// 0x08 AT Command (host → local radio).
    pub const AT_COMMAND: u8 = 0x08;
    /// 0x88 AT Command Response (local radio → host).
    pub const AT_RESPONSE: u8 = 0x88;
    /// 0x17 Remote AT Command Request (host → a remote radio, over the air).
    pub const REMOTE_AT_REQUEST: u8 = 0x17;
    /// 0x97 Remote AT Command Response.
    pub const REMOTE_AT_RESPONSE: u8 = 0x97;
}

/// API operation mode of the radio (its `AP` setting).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// AP = 1: no escaping; a `0x7E` may appear inside a frame.
    Unescaped,
    /// AP = 2: escaped; a raw `0x7E` always starts a frame, which makes resynchronisation exact.
    Escaped,
}

/// True when `b` must be escaped in [`Mode::Escaped`].
pub const fn needs_escape(b: u8) -> bool {
    matches!(b, START | ESCAPE | XON | XOFF)
}

/// 0x10 Transmit Request: send `data` to a remote radio.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransmitRequest<'a> {
    /// Non-zero asks the radio for a 0x8B Transmit Status with this id.
    pub frame_id: u8,
    /// Destination 64-bit address ([`BROADCAST64`] for broadcast).
    pub dest64: u64,
    /// Destination 16-bit address ([`UNKNOWN16`] when unknown).
    pub dest16: u16,
    /// Maximum hops of a broadcast (0 = radio default).
    pub radius: u8,
    /// Transmit options bit field.
    pub options: u8,
    /// RF data.
    pub data: &'a [u8],
}

/// 0x90 Receive Packet: `data` arrived from a remote radio.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReceivePacket<'a> {
    /// Sender 64-bit address.
    pub src64: u64,
    /// Sender 16-bit address.
    pub src16: u16,
    /// Receive options bit field (0x01 acknowledged, 0x02 broadcast).
    pub options: u8,
    /// RF data.
    pub data: &'a [u8],
}

/// 0x8B Transmit Status: the outcome of a 0x10 with a non-zero frame id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransmitStatus {
    /// Frame id of the request this answers.
    pub frame_id: u8,
    /// 16-bit address the frame went to.
    pub dest16: u16,
    /// Transmit retries used.
    pub retries: u8,
    /// Delivery status, 0 = success.
    pub delivery: u8,
    /// Discovery status.
    pub discovery: u8,
}

impl TransmitStatus {
    /// Delivery status 0: the remote radio acknowledged the frame.
    pub const fn delivered(&self) -> bool {
        self.delivery == 0
    }
}

/// 0x01 legacy 802.15.4 TX Request to a 16-bit address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tx16<'a> {
    /// Non-zero asks the radio for a 0x89 TX Status with this id.
    pub frame_id: u8,
    /// Destination 16-bit address (0xFFFF broadcast).
    pub dest16: u16,
    /// Options (0x01 disable ACK).
    pub options: u8,
    /// RF data.
    pub data: &'a [u8],
}

/// 0x89 legacy 802.15.4 TX Status: the outcome of a 0x01 TX16 (or 0x00 TX64) request with a
/// non-zero frame id. Unlike 0x8B it carries no address, retries or discovery: only the status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tx16Status {
    /// Frame id of the request this answers.
    pub frame_id: u8,
    /// Status: [`Tx16Status::SUCCESS`], [`Tx16Status::NO_ACK`], [`Tx16Status::CCA_FAILURE`],
    /// [`Tx16Status::PURGED`]; newer firmware reports other codes too, kept as they came.
    pub status: u8,
}

impl Tx16Status {
    /// The remote radio acknowledged the frame (a broadcast always reports this).
    pub const SUCCESS: u8 = 0x00;
    /// Every MAC retry expired without an acknowledgement.
    pub const NO_ACK: u8 = 0x01;
    /// Clear channel assessment failed: the channel stayed busy.
    pub const CCA_FAILURE: u8 = 0x02;
    /// Purged: an indirect message the remote never polled for (coordinator with CE = 1).
    pub const PURGED: u8 = 0x03;

    /// Status 0: the remote radio acknowledged the frame.
    pub const fn delivered(&self) -> bool {
        self.status == Self::SUCCESS
    }

    /// Digi's name of the status, for logs.
    pub const fn status_name(&self) -> &'static str {
        match self.status {
            Self::SUCCESS => "success",
            Self::NO_ACK => "no ACK received",
            Self::CCA_FAILURE => "CCA failure",
            Self::PURGED => "purged",
            _ => "other status",
        }
    }
}

/// 0x81 legacy 802.15.4 RX Packet from a 16-bit address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rx16<'a> {
    /// Sender 16-bit address.
    pub src16: u16,
    /// Received signal strength as −dBm (0x28 = −40 dBm).
    pub rssi: u8,
    /// Options (0x02 address broadcast, 0x04 PAN broadcast).
    pub options: u8,
    /// RF data.
    pub data: &'a [u8],
}

impl Rx16<'_> {
    /// Received signal strength, dBm.
    pub const fn rssi_dbm(&self) -> i16 {
        -(self.rssi as i16)
    }
}

/// One API frame, borrowing its RF data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame<'a> {
    /// 0x10
    TransmitRequest(TransmitRequest<'a>),
    /// 0x90
    ReceivePacket(ReceivePacket<'a>),
    /// 0x8B
    TransmitStatus(TransmitStatus),
    /// 0x01
    Tx16(Tx16<'a>),
    /// 0x89
    Tx16Status(Tx16Status),
    /// 0x81
    Rx16(Rx16<'a>),
    /// 0x08
    AtCommand(AtCommand<'a>),
    /// 0x88
    AtResponse(AtResponse<'a>),
    /// 0x17
    RemoteAtRequest(RemoteAtRequest<'a>),
    /// 0x97
    RemoteAtResponse(RemoteAtResponse<'a>),
    /// Any other frame type (modem status, queued AT command, …), fields unparsed.
    /// The decoder yields it so the caller can see the radio's local frames, and counts it in
    /// [`DecoderStats::unknown_type`]. Encoding one with a known type byte produces that frame.
    Other {
        /// Frame type byte.
        frame_type: u8,
        /// Everything after the type byte.
        data: &'a [u8],
    },
}

/// Why frame data could not be parsed as the frame its type byte names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParseError {
    /// Length 0: not even a frame type byte.
    Empty,
    /// Frame data shorter than the fixed fields of its type (or, for the fixed-size 0x8B and
    /// 0x89, not exactly their size).
    BadLength {
        /// Frame type byte.
        frame_type: u8,
        /// Frame data length received, type byte included.
        len: usize,
        /// Length the type requires (minimum, or exact for 0x8B and 0x89).
        expected: usize,
    },
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "XBee frame with length 0 has no frame type"),
            Self::BadLength {
                frame_type,
                len,
                expected,
            } => write!(
                f,
                "XBee frame type {frame_type:#04x} has {len} bytes of frame data, needs {expected}"
            ),
        }
    }
}

impl core::error::Error for ParseError {}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is shorter than the encoded frame.
    BufferTooSmall {
        /// Bytes the encoded frame takes.
        needed: usize,
        /// Bytes the buffer has.
        available: usize,
    },
    /// The frame data is longer than [`MAX_FRAME_DATA`], which no decoder here would accept.
    FrameTooLong {
        /// Frame data length, type byte included.
        len: usize,
        /// [`MAX_FRAME_DATA`]
        max: usize,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall { needed, available } => write!(
                f,
                "XBee frame needs {needed} bytes but the output buffer has {available}"
            ),
            Self::FrameTooLong { len, max } => write!(
                f,
                "XBee frame data of {len} bytes exceeds the maximum of {max}"
            ),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Fixed fields (type byte included) before the RF data, at most 15 (0x17, 0x97).
struct Head {
    bytes: [u8; 16],
    len: usize,
}

impl Head {
    fn new(frame_type: u8) -> Self {
        let mut bytes = [0; 16];
        bytes[0] = frame_type;
        Self { bytes, len: 1 }
    }
    fn put(mut self, src: &[u8]) -> Self {
        // Every caller below writes at most 15 bytes in total; `get_mut` keeps this panic free.
        if let Some(dst) = self.bytes.get_mut(self.len..self.len + src.len()) {
            dst.copy_from_slice(src);
            self.len += src.len();
        }
        self
    }
    fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

fn be16(b: &[u8]) -> u16 {
    u16::from_be_bytes([b[0], b[1]])
}

fn be64(b: &[u8]) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_be_bytes(a)
}

/// Checksum of frame data: `0xFF − (sum & 0xFF)`.
pub fn checksum(frame_data: &[u8]) -> u8 {
    0xFF - frame_data.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

impl<'a> Frame<'a> {
    /// Parses frame data (type byte and fields, i.e. the `length` bytes between the length
    /// field and the checksum). The checksum is the caller's business.
    pub fn parse(frame_data: &'a [u8]) -> Result<Self, ParseError> {
        let (&ty, f) = frame_data.split_first().ok_or(ParseError::Empty)?;
        let need = |expected: usize, exact: bool| {
            let len = frame_data.len();
            if len < expected || (exact && len != expected) {
                Err(ParseError::BadLength {
                    frame_type: ty,
                    len,
                    expected,
                })
            } else {
                Ok(())
            }
        };
        Ok(match ty {
            frame_type::TRANSMIT_REQUEST => {
                need(14, false)?;
                Frame::TransmitRequest(TransmitRequest {
                    frame_id: f[0],
                    dest64: be64(&f[1..9]),
                    dest16: be16(&f[9..11]),
                    radius: f[11],
                    options: f[12],
                    data: &f[13..],
                })
            }
            frame_type::RECEIVE_PACKET => {
                need(12, false)?;
                Frame::ReceivePacket(ReceivePacket {
                    src64: be64(&f[0..8]),
                    src16: be16(&f[8..10]),
                    options: f[10],
                    data: &f[11..],
                })
            }
            frame_type::TRANSMIT_STATUS => {
                need(7, true)?;
                Frame::TransmitStatus(TransmitStatus {
                    frame_id: f[0],
                    dest16: be16(&f[1..3]),
                    retries: f[3],
                    delivery: f[4],
                    discovery: f[5],
                })
            }
            frame_type::TX16 => {
                need(5, false)?;
                Frame::Tx16(Tx16 {
                    frame_id: f[0],
                    dest16: be16(&f[1..3]),
                    options: f[3],
                    data: &f[4..],
                })
            }
            frame_type::TX16_STATUS => {
                need(3, true)?;
                Frame::Tx16Status(Tx16Status {
                    frame_id: f[0],
                    status: f[1],
                })
            }
            frame_type::RX16 => {
                need(5, false)?;
                Frame::Rx16(Rx16 {
                    src16: be16(&f[0..2]),
                    rssi: f[2],
                    options: f[3],
                    data: &f[4..],
                })
            }
            frame_type::AT_COMMAND => {
                need(4, false)?;
                Frame::AtCommand(AtCommand {
                    frame_id: f[0],
                    command: [f[1], f[2]],
                    parameter: &f[3..],
                })
            }
            frame_type::AT_RESPONSE => {
                need(5, false)?;
                Frame::AtResponse(AtResponse {
                    frame_id: f[0],
                    command: [f[1], f[2]],
                    status: f[3],
                    data: &f[4..],
                })
            }
            frame_type::REMOTE_AT_REQUEST => {
                need(15, false)?;
                Frame::RemoteAtRequest(RemoteAtRequest {
                    frame_id: f[0],
                    dest64: be64(&f[1..9]),
                    dest16: be16(&f[9..11]),
                    options: f[11],
                    command: [f[12], f[13]],
                    parameter: &f[14..],
                })
            }
            frame_type::REMOTE_AT_RESPONSE => {
                need(15, false)?;
                Frame::RemoteAtResponse(RemoteAtResponse {
                    frame_id: f[0],
                    src64: be64(&f[1..9]),
                    src16: be16(&f[9..11]),
                    command: [f[11], f[12]],
                    status: f[13],
                    data: &f[14..],
                })
            }
            _ => Frame::Other {
                frame_type: ty,
                data: f,
            },
        })
    }

    /// The frame type byte.
    pub fn frame_type(&self) -> u8 {
        match self {
            Frame::TransmitRequest(_) => frame_type::TRANSMIT_REQUEST,
            Frame::ReceivePacket(_) => frame_type::RECEIVE_PACKET,
            Frame::TransmitStatus(_) => frame_type::TRANSMIT_STATUS,
            Frame::Tx16(_) => frame_type::TX16,
            Frame::Tx16Status(_) => frame_type::TX16_STATUS,
            Frame::Rx16(_) => frame_type::RX16,
            Frame::AtCommand(_) => frame_type::AT_COMMAND,
            Frame::AtResponse(_) => frame_type::AT_RESPONSE,
            Frame::RemoteAtRequest(_) => frame_type::REMOTE_AT_REQUEST,
            Frame::RemoteAtResponse(_) => frame_type::REMOTE_AT_RESPONSE,
            Frame::Other { frame_type, .. } => *frame_type,
        }
    }

    /// The RF data of a frame that carries some (0x10, 0x90, 0x01, 0x81).
    pub fn rf_data(&self) -> Option<&'a [u8]> {
        match self {
            Frame::TransmitRequest(t) => Some(t.data),
            Frame::ReceivePacket(r) => Some(r.data),
            Frame::Tx16(t) => Some(t.data),
            Frame::Rx16(r) => Some(r.data),
            Frame::TransmitStatus(_)
            | Frame::Tx16Status(_)
            | Frame::AtCommand(_)
            | Frame::AtResponse(_)
            | Frame::RemoteAtRequest(_)
            | Frame::RemoteAtResponse(_)
            | Frame::Other { .. } => None,
        }
    }

    /// Fixed fields and the variable tail.
    fn parts(&self) -> (Head, &'a [u8]) {
        match *self {
            Frame::TransmitRequest(t) => (
                Head::new(frame_type::TRANSMIT_REQUEST)
                    .put(&[t.frame_id])
                    .put(&t.dest64.to_be_bytes())
                    .put(&t.dest16.to_be_bytes())
                    .put(&[t.radius, t.options]),
                t.data,
            ),
            Frame::ReceivePacket(r) => (
                Head::new(frame_type::RECEIVE_PACKET)
                    .put(&r.src64.to_be_bytes())
                    .put(&r.src16.to_be_bytes())
                    .put(&[r.options]),
                r.data,
            ),
            Frame::TransmitStatus(s) => (
                Head::new(frame_type::TRANSMIT_STATUS)
                    .put(&[s.frame_id])
                    .put(&s.dest16.to_be_bytes())
                    .put(&[s.retries, s.delivery, s.discovery]),
                &[],
            ),
            Frame::Tx16(t) => (
                Head::new(frame_type::TX16)
                    .put(&[t.frame_id])
                    .put(&t.dest16.to_be_bytes())
                    .put(&[t.options]),
                t.data,
            ),
            Frame::Tx16Status(s) => (
                Head::new(frame_type::TX16_STATUS).put(&[s.frame_id, s.status]),
                &[],
            ),
            Frame::Rx16(r) => (
                Head::new(frame_type::RX16)
                    .put(&r.src16.to_be_bytes())
                    .put(&[r.rssi, r.options]),
                r.data,
            ),
            Frame::AtCommand(a) => (
                Head::new(frame_type::AT_COMMAND)
                    .put(&[a.frame_id])
                    .put(&a.command),
                a.parameter,
            ),
            Frame::AtResponse(a) => (
                Head::new(frame_type::AT_RESPONSE)
                    .put(&[a.frame_id])
                    .put(&a.command)
                    .put(&[a.status]),
                a.data,
            ),
            Frame::RemoteAtRequest(r) => (
                Head::new(frame_type::REMOTE_AT_REQUEST)
                    .put(&[r.frame_id])
                    .put(&r.dest64.to_be_bytes())
                    .put(&r.dest16.to_be_bytes())
                    .put(&[r.options])
                    .put(&r.command),
                r.parameter,
            ),
            Frame::RemoteAtResponse(r) => (
                Head::new(frame_type::REMOTE_AT_RESPONSE)
                    .put(&[r.frame_id])
                    .put(&r.src64.to_be_bytes())
                    .put(&r.src16.to_be_bytes())
                    .put(&r.command)
                    .put(&[r.status]),
                r.data,
            ),
            Frame::Other { frame_type, data } => (Head::new(frame_type), data),
        }
    }

    /// Frame data length (the value of the length field).
    pub fn frame_data_len(&self) -> usize {
        let (head, tail) = self.parts();
        head.len + tail.len()
    }

    /// Bytes [`Frame::encode`] writes in `mode`: start delimiter and escapes included.
    pub fn encoded_len(&self, mode: Mode) -> usize {
        let mut n = 1;
        self.emit(mode, |_| n += 1);
        n
    }

    /// Feeds every wire byte of the frame to `out`. Frame data must fit the u16 length field,
    /// which [`Frame::encode`] guarantees before calling.
    fn emit(&self, mode: Mode, mut out: impl FnMut(u8)) {
        let (head, tail) = self.parts();
        let len = (head.len + tail.len()) as u16;
        let mut put = |b: u8| {
            if mode == Mode::Escaped && needs_escape(b) {
                out(ESCAPE);
                out(b ^ ESCAPE_XOR);
            } else {
                out(b);
            }
        };
        let mut sum = 0u8;
        let [hi, lo] = len.to_be_bytes();
        put(hi);
        put(lo);
        for &b in head.as_slice().iter().chain(tail) {
            sum = sum.wrapping_add(b);
            put(b);
        }
        put(0xFF - sum);
    }

    /// Encodes the frame into `out` (start delimiter first) and returns the bytes written.
    pub fn encode(&self, mode: Mode, out: &mut [u8]) -> Result<usize, EncodeError> {
        let len = self.frame_data_len();
        if len > MAX_FRAME_DATA {
            return Err(EncodeError::FrameTooLong {
                len,
                max: MAX_FRAME_DATA,
            });
        }
        let needed = self.encoded_len(mode);
        if out.len() < needed {
            return Err(EncodeError::BufferTooSmall {
                needed,
                available: out.len(),
            });
        }
        out[0] = START;
        let mut i = 1;
        self.emit(mode, |b| {
            out[i] = b;
            i += 1;
        });
        Ok(i)
    }
}

impl Frame<'_> {
    /// Worst-case wire length of a frame with `frame_data_len` bytes of frame data: in mode 2
    /// every byte after the start delimiter might be escaped.
    pub const fn max_wire_len(frame_data_len: usize, mode: Mode) -> usize {
        match mode {
            Mode::Unescaped => FRAME_OVERHEAD + frame_data_len,
            Mode::Escaped => 1 + 2 * (FRAME_OVERHEAD - 1 + frame_data_len),
        }
    }
}
