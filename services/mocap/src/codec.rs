//! NatNet datagrams: decoding with a clear error per bad datagram, on top of the `natnet` crate
//! (which has the FrameOfData, MODELDEF and SERVERINFO layouts of NatNet 3.0, 3.1, 4.0 and 4.1),
//! plus the one piece it leaves raw: the marker description of a rigid body in MODELDEF.
//!
//! Message framing (NatNet SDK `NatNetTypes.h`): `u16 id, u16 payload size, payload`, little
//! endian. Ids: 0 NAT_CONNECT, 1 NAT_SERVERINFO, 2 NAT_REQUEST, 3 NAT_RESPONSE, 4
//! NAT_REQUEST_MODELDEF, 5 NAT_MODELDEF, 7 NAT_FRAMEOFDATA, 8 NAT_MESSAGESTRING, 9
//! NAT_DISCONNECT, 10 NAT_KEEPALIVE, 100 NAT_UNRECOGNIZED_REQUEST.

pub use natnet::{
    DataSet, FrameOfData, LabeledMarker, MarkerSet, MarkerSetDef, ModelDef, ParsePolicy, RigidBody,
    RigidBodyDef, ServerInfo, Version,
};

/// The bitstream versions this service decodes (the `natnet` crate's layouts).
pub const SUPPORTED: [Version; 4] = [
    Version::new(3, 0, 0, 0),
    Version::new(3, 1, 0, 0),
    Version::new(4, 0, 0, 0),
    Version::new(4, 1, 0, 0),
];

pub const HEADER_LEN: usize = natnet::HEADER_LEN;

/// Whether frames of `v` can be decoded (major.minor decides the layout).
pub fn supported(v: Version) -> bool {
    v.validate().is_ok()
}

/// A NatNet version as written (`--natnet-version`, `server.bitstream`) that is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VersionError {
    #[error("{0:?}: expected MAJOR.MINOR, e.g. \"4.1\"")]
    Form(String),
    #[error("{text:?}: {part:?} is not a number 0..=255")]
    Number { text: String, part: String },
    #[error(
        "{text:?}: NatNet {major}.{minor} is not supported; supported: {list}",
        list = supported_list()
    )]
    Unsupported { text: String, major: u8, minor: u8 },
}

/// `"4.1"` or `"3.1.0.0"` → a supported version.
pub fn parse_version(s: &str) -> Result<Version, VersionError> {
    let parts: Vec<&str> = s.trim().split('.').collect();
    if parts.len() < 2 || parts.len() > 4 {
        return Err(VersionError::Form(s.to_owned()));
    }
    let mut b = [0u8; 4];
    for (i, p) in parts.iter().enumerate() {
        b[i] = p.parse().map_err(|_| VersionError::Number {
            text: s.to_owned(),
            part: (*p).to_owned(),
        })?;
    }
    let v = Version::from_bytes(b);
    if !supported(v) {
        return Err(VersionError::Unsupported {
            text: s.to_owned(),
            major: v.major,
            minor: v.minor,
        });
    }
    Ok(v)
}

pub fn supported_list() -> String {
    SUPPORTED
        .iter()
        .map(|v| format!("{}.{}", v.major, v.minor))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A message id with its NatNet name, for errors and logs.
pub fn message_name(id: u16) -> &'static str {
    match id {
        natnet::NAT_CONNECT => "NAT_CONNECT",
        natnet::NAT_SERVERINFO => "NAT_SERVERINFO",
        natnet::NAT_REQUEST => "NAT_REQUEST",
        natnet::NAT_RESPONSE => "NAT_RESPONSE",
        natnet::NAT_REQUEST_MODELDEF => "NAT_REQUEST_MODELDEF",
        natnet::NAT_MODELDEF => "NAT_MODELDEF",
        natnet::NAT_REQUEST_FRAMEOFDATA => "NAT_REQUEST_FRAMEOFDATA",
        natnet::NAT_FRAMEOFDATA => "NAT_FRAMEOFDATA",
        natnet::NAT_MESSAGESTRING => "NAT_MESSAGESTRING",
        natnet::NAT_DISCONNECT => "NAT_DISCONNECT",
        natnet::NAT_KEEPALIVE => "NAT_KEEPALIVE",
        natnet::NAT_UNRECOGNIZED_REQUEST => "NAT_UNRECOGNIZED_REQUEST",
        _ => "unknown message",
    }
}

/// Why a datagram was not understood. Every variant names the message and the place.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram of {len} bytes is shorter than the 4-byte NatNet header")]
    Short { len: usize },
    #[error("{name} (id {id}) of {len} bytes, NatNet {version}: {reason}")]
    Malformed {
        name: &'static str,
        id: u16,
        len: usize,
        version: String,
        reason: String,
    },
    #[error(
        "{name} (id {id}) of {len} bytes before the server said which NatNet version it speaks"
    )]
    NoVersion {
        name: &'static str,
        id: u16,
        len: usize,
    },
    #[error("rigid body {body:?}: marker description: {reason}")]
    RigidBodyMarkers { body: String, reason: String },
}

/// A decoded datagram from a server.
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    ServerInfo(ServerInfo),
    ModelDef(ModelDef),
    Frame(Box<FrameOfData>),
    /// NAT_MESSAGESTRING: text from the server (Motive's log messages).
    Message(String),
    /// NAT_RESPONSE, NAT_UNRECOGNIZED_REQUEST or an id we do not use.
    Other {
        id: u16,
        len: usize,
    },
}

/// The message id of a datagram.
pub fn message_id(datagram: &[u8]) -> Result<u16, DecodeError> {
    natnet::MessageHeader::parse(datagram)
        .map(|h| h.message_id)
        .map_err(|_| DecodeError::Short {
            len: datagram.len(),
        })
}

/// Decodes one datagram. `version` is the stream's bitstream version (from SERVERINFO, or the
/// one requested in NAT_CONNECT); MODELDEF and frames cannot be read without it.
pub fn decode(
    datagram: &[u8],
    version: Option<Version>,
    policy: ParsePolicy,
) -> Result<Inbound, DecodeError> {
    let id = message_id(datagram)?;
    let len = datagram.len();
    let name = message_name(id);
    let malformed = |version: String, e: natnet::Error| DecodeError::Malformed {
        name,
        id,
        len,
        version,
        reason: e.to_string(),
    };
    let payload = &datagram[HEADER_LEN..];
    match id {
        natnet::NAT_SERVERINFO => ServerInfo::parse_payload_with_policy(payload, policy)
            .map(Inbound::ServerInfo)
            .map_err(|e| malformed("(any)".into(), e)),
        natnet::NAT_MODELDEF | natnet::NAT_FRAMEOFDATA => {
            let Some(v) = version else {
                return Err(DecodeError::NoVersion { name, id, len });
            };
            let decoder = natnet::Decoder::new(v)
                .map_err(|e| malformed(v.to_string(), e))?
                .with_policy(policy);
            let decoded = decoder
                .parse(datagram)
                .map_err(|e| malformed(v.to_string(), e))?;
            Ok(match decoded.into_message() {
                natnet::Message::ModelDef(m) => Inbound::ModelDef(m),
                natnet::Message::FrameOfData(f) => Inbound::Frame(f),
                _ => Inbound::Other { id, len },
            })
        }
        natnet::NAT_MESSAGESTRING => natnet::parse_message_string(datagram)
            .map(Inbound::Message)
            .map_err(|e| malformed("(any)".into(), e)),
        _ => Ok(Inbound::Other { id, len }),
    }
}

/// A 4-byte header and payload.
pub fn datagram(id: u16, payload: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(HEADER_LEN + payload.len());
    v.extend_from_slice(&id.to_le_bytes());
    v.extend_from_slice(&(payload.len().min(u16::MAX as usize) as u16).to_le_bytes());
    v.extend_from_slice(payload);
    v
}

/// NAT_CONNECT, asking for `bitstream` when given (the SDK's 270-byte connect block).
pub fn connect_request(bitstream: Option<Version>) -> Vec<u8> {
    let options = natnet::command::ConnectOptions {
        subscribed_data_only: false,
        bitstream_version: bitstream,
    };
    natnet::command::connect_request_with(options)
        .map(|r| r.as_bytes().to_vec())
        .unwrap_or_else(|_| datagram(natnet::NAT_CONNECT, &[]))
}

pub fn modeldef_request() -> Vec<u8> {
    datagram(natnet::NAT_REQUEST_MODELDEF, &[])
}

pub fn keepalive() -> Vec<u8> {
    datagram(natnet::NAT_KEEPALIVE, &[])
}

pub fn disconnect() -> Vec<u8> {
    datagram(natnet::NAT_DISCONNECT, &[])
}

/// The text of a NAT_REQUEST command (`Bitstream,4.1`, `TimelinePlay`): the payload up to its
/// first NUL, invalid UTF-8 replaced.
pub fn command_text(request: &[u8]) -> String {
    let payload = request.get(HEADER_LEN..).unwrap_or(&[]);
    let end = payload
        .iter()
        .position(|&b| b == 0)
        .unwrap_or(payload.len());
    String::from_utf8_lossy(&payload[..end]).into_owned()
}

/// NAT_REQUEST with a command, as the SDK sends it (NUL-terminated text).
pub fn command_request(text: &str) -> Vec<u8> {
    let mut payload = text.replace('\0', "").into_bytes();
    payload.push(0);
    datagram(natnet::NAT_REQUEST, &payload)
}

/// The bitstream version a NAT_CONNECT asks for, if any (NatNet 3+ clients may ask).
pub fn requested_version(connect: &[u8]) -> Option<Version> {
    natnet::command::ConnectOptions::parse(connect.get(HEADER_LEN..)?)
        .and_then(|o| o.bitstream_version)
}

/// The markers of a rigid body as MODELDEF describes them (NatNet 3.0+): count, offsets from
/// the pivot, required active labels, and from 4.0 on their names. The `natnet` crate keeps
/// these bytes raw in [`RigidBodyDef::tail`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RigidBodyMarkers {
    pub offsets: Vec<[f32; 3]>,
    pub labels: Vec<i32>,
    /// Empty before NatNet 4.0.
    pub names: Vec<String>,
}

fn has_marker_names(v: Version) -> bool {
    v.at_least(4, 0)
}

/// Reads [`RigidBodyMarkers`] from a MODELDEF rigid body's tail.
pub fn rigid_body_markers(def: &RigidBodyDef, v: Version) -> Result<RigidBodyMarkers, DecodeError> {
    let err = |reason: String| DecodeError::RigidBodyMarkers {
        body: def.name.clone(),
        reason,
    };
    let mut r = Le::new(&def.tail);
    let n = r.i32().map_err(&err)?;
    let per_marker = if has_marker_names(v) { 17 } else { 16 };
    let n = usize::try_from(n)
        .ok()
        .filter(|&n| n.saturating_mul(per_marker) <= r.remaining())
        .ok_or_else(|| {
            err(format!(
                "marker count {n} does not fit the {} bytes left",
                r.remaining()
            ))
        })?;
    let mut m = RigidBodyMarkers::default();
    for _ in 0..n {
        m.offsets.push([
            r.f32().map_err(&err)?,
            r.f32().map_err(&err)?,
            r.f32().map_err(&err)?,
        ]);
    }
    for _ in 0..n {
        m.labels.push(r.i32().map_err(&err)?);
    }
    if has_marker_names(v) {
        for _ in 0..n {
            m.names.push(r.cstr().map_err(&err)?);
        }
    }
    Ok(m)
}

/// The tail bytes of a rigid body description with these markers, for version `v`.
pub fn rigid_body_tail(m: &RigidBodyMarkers, v: Version) -> Vec<u8> {
    let mut w = Vec::new();
    w.extend_from_slice(&(m.offsets.len() as i32).to_le_bytes());
    for o in &m.offsets {
        for c in o {
            w.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in 0..m.offsets.len() {
        w.extend_from_slice(&m.labels.get(i).copied().unwrap_or(0).to_le_bytes());
    }
    if has_marker_names(v) {
        for i in 0..m.offsets.len() {
            if let Some(n) = m.names.get(i) {
                w.extend_from_slice(n.replace('\0', "").as_bytes());
            }
            w.push(0);
        }
    }
    w
}

/// A little-endian reader that reports where it ran out.
struct Le<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Le<'a> {
    fn new(b: &'a [u8]) -> Self {
        Self { b, at: 0 }
    }
    fn remaining(&self) -> usize {
        self.b.len() - self.at
    }
    fn take<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let s = self
            .b
            .get(self.at..self.at + N)
            .ok_or_else(|| format!("ends at byte {} where {N} more were needed", self.b.len()))?;
        self.at += N;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn i32(&mut self) -> Result<i32, String> {
        self.take::<4>().map(i32::from_le_bytes)
    }
    fn f32(&mut self) -> Result<f32, String> {
        self.take::<4>().map(f32::from_le_bytes)
    }
    fn cstr(&mut self) -> Result<String, String> {
        let rest = &self.b[self.at..];
        let end = rest
            .iter()
            .position(|&c| c == 0)
            .ok_or_else(|| format!("unterminated name at byte {}", self.at))?;
        let s = String::from_utf8_lossy(&rest[..end]).into_owned();
        self.at += end + 1;
        Ok(s)
    }
}
