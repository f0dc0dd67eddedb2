//! The envelope: what travels with every bridged sample as its Zenoh attachment, so that the far
//! side can refuse a payload whose layout is not the one it was built with.
//!
//! The payload itself is the message's fixed-layout bytes exactly as they lie in iceoryx2 shared
//! memory (header included, so seq and origin stamps survive), and the envelope says what they
//! are. Little-endian, 32 bytes plus two names:
//!
//! | offset | bytes | field |
//! | --- | --- | --- |
//! | 0 | 4 | magic `SRSB` |
//! | 4 | 1 | envelope version (1) |
//! | 5 | 1 | length S of the station name |
//! | 6 | 1 | length L of the type name |
//! | 7 | 1 | flags: bit 0 = the payload is big-endian |
//! | 8 | 4 | payload size, bytes |
//! | 12 | 4 | payload alignment, bytes |
//! | 16 | 16 | iceoryx2 id of the publisher that sent the sample at its station |
//! | 32 | S | station the sample was published at |
//! | 32+S | L | iceoryx2 type name, e.g. `srs::SnakeState/v1-f2dd947313f4bb02` |

use srs_msgs::Header;

pub const MAGIC: [u8; 4] = *b"SRSB";
pub const VERSION: u8 = 1;
const FIXED: usize = 32;
const BIG_ENDIAN: u8 = 1;
/// Longest type name carried (iceoryx2's own limit is larger, ours are short).
pub const MAX_TYPE_NAME: usize = 64;

/// What a payload is: its iceoryx2 type name, size and alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout<'a> {
    pub type_name: &'a str,
    pub size: u32,
    pub align: u32,
}

impl Layout<'static> {
    pub fn of<M: srs_msgs::ZeroCopySend>() -> Self {
        Self {
            type_name: srs_msgs::type_name_of::<M>(),
            size: core::mem::size_of::<M>() as u32,
            align: core::mem::align_of::<M>() as u32,
        }
    }
}

impl core::fmt::Display for Layout<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} ({} B, align {})",
            self.type_name, self.size, self.align
        )
    }
}

/// A decoded envelope, borrowing its names from the attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope<'a> {
    pub station: &'a str,
    pub layout: Layout<'a>,
    pub publisher: u128,
    pub big_endian: bool,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvelopeError {
    #[error("no envelope (attachment): not sent by an SRS bridge")]
    Missing,
    #[error("envelope of {0} bytes is shorter than its {FIXED}-byte fixed part")]
    Short(usize),
    #[error("envelope magic {0:02x?} is not SRSB: not sent by an SRS bridge")]
    Magic([u8; 4]),
    #[error("envelope version {0}: this bridge reads version {VERSION}")]
    Version(u8),
    #[error("envelope of {got} bytes: its names need {need}")]
    Truncated { got: usize, need: usize },
    #[error("envelope names are not UTF-8")]
    NotUtf8,
    #[error("station name of {0} bytes or type name of {1} bytes in the envelope is too long")]
    TooLong(usize, usize),
}

impl<'a> Envelope<'a> {
    pub fn new(station: &'a str, layout: Layout<'a>, publisher: u128) -> Self {
        Self {
            station,
            layout,
            publisher,
            big_endian: cfg!(target_endian = "big"),
        }
    }

    pub fn encode(&self) -> Result<Vec<u8>, EnvelopeError> {
        let (s, t) = (self.station.as_bytes(), self.layout.type_name.as_bytes());
        if s.len() > crate::keys::MAX_STATION_LEN || t.len() > MAX_TYPE_NAME {
            return Err(EnvelopeError::TooLong(s.len(), t.len()));
        }
        let mut v = Vec::with_capacity(FIXED + s.len() + t.len());
        v.extend_from_slice(&MAGIC);
        v.push(VERSION);
        v.push(s.len() as u8);
        v.push(t.len() as u8);
        v.push(if self.big_endian { BIG_ENDIAN } else { 0 });
        v.extend_from_slice(&self.layout.size.to_le_bytes());
        v.extend_from_slice(&self.layout.align.to_le_bytes());
        v.extend_from_slice(&self.publisher.to_le_bytes());
        v.extend_from_slice(s);
        v.extend_from_slice(t);
        Ok(v)
    }

    pub fn decode(b: &'a [u8]) -> Result<Self, EnvelopeError> {
        if b.len() < FIXED {
            return Err(EnvelopeError::Short(b.len()));
        }
        let magic: [u8; 4] = b[0..4].try_into().expect("4 bytes");
        if magic != MAGIC {
            return Err(EnvelopeError::Magic(magic));
        }
        if b[4] != VERSION {
            return Err(EnvelopeError::Version(b[4]));
        }
        let (sl, tl) = (b[5] as usize, b[6] as usize);
        let need = FIXED + sl + tl;
        if b.len() < need {
            return Err(EnvelopeError::Truncated { got: b.len(), need });
        }
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().expect("4 bytes"));
        let station =
            core::str::from_utf8(&b[FIXED..FIXED + sl]).map_err(|_| EnvelopeError::NotUtf8)?;
        let type_name =
            core::str::from_utf8(&b[FIXED + sl..need]).map_err(|_| EnvelopeError::NotUtf8)?;
        Ok(Self {
            station,
            layout: Layout {
                type_name,
                size: u32_at(8),
                align: u32_at(12),
            },
            publisher: u128::from_le_bytes(b[16..32].try_into().expect("16 bytes")),
            big_endian: b[7] & BIG_ENDIAN != 0,
        })
    }
}

/// Why a received sample is not published locally.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("{0}")]
    Envelope(#[from] EnvelopeError),
    #[error("{got} is not the local {want}")]
    Type { got: String, want: String },
    #[error("the sender is {} and this station {}: fixed layouts are native-endian",
        if *.sender_big { "big-endian" } else { "little-endian" },
        if *.sender_big { "little-endian" } else { "big-endian" })]
    Endian { sender_big: bool },
    #[error("payload of {got} bytes, but its envelope declares {declared}")]
    Size { got: usize, declared: u32 },
    #[error("sent under station {key:?} but its envelope says {envelope:?}")]
    Station { key: String, envelope: String },
    #[error("sent as snake {key} but its header says snake {header}")]
    Snake { key: u16, header: u16 },
}

/// The header fields of a payload, read from its bytes (every message starts with [`Header`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamps {
    pub snake: u16,
    pub seq: u64,
    pub stamp_ns: u64,
    pub origin_ns: u64,
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    u64::from_ne_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Reads the header of a payload of at least `size_of::<Header>()` bytes.
pub fn stamps(payload: &[u8]) -> Option<Stamps> {
    use core::mem::offset_of;
    if payload.len() < core::mem::size_of::<Header>() {
        return None;
    }
    let s = offset_of!(Header, snake);
    Some(Stamps {
        snake: u16::from_ne_bytes(payload[s..s + 2].try_into().expect("2 bytes")),
        seq: read_u64(payload, offset_of!(Header, seq)),
        stamp_ns: read_u64(payload, offset_of!(Header, stamp_ns)),
        origin_ns: read_u64(payload, offset_of!(Header, origin_ns)),
    })
}

/// A sample that may be published locally: who sent it and its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admitted<'a> {
    pub station: &'a str,
    pub publisher: u128,
    pub stamps: Stamps,
}

/// Checks a received sample against the local layout `want`, the key's station and snake.
pub fn admit<'a>(
    key_station: &str,
    key_snake: u16,
    attachment: Option<&'a [u8]>,
    payload: &[u8],
    want: &Layout<'_>,
) -> Result<Admitted<'a>, Refusal> {
    let env = Envelope::decode(attachment.ok_or(EnvelopeError::Missing)?)?;
    if env.layout != *want {
        return Err(Refusal::Type {
            got: env.layout.to_string(),
            want: want.to_string(),
        });
    }
    if env.big_endian != cfg!(target_endian = "big") {
        return Err(Refusal::Endian {
            sender_big: env.big_endian,
        });
    }
    if payload.len() != env.layout.size as usize {
        return Err(Refusal::Size {
            got: payload.len(),
            declared: env.layout.size,
        });
    }
    if env.station != key_station {
        return Err(Refusal::Station {
            key: key_station.to_owned(),
            envelope: env.station.to_owned(),
        });
    }
    // The size matched a layout that starts with the header, so it is there.
    let stamps = stamps(payload).ok_or(Refusal::Size {
        got: payload.len(),
        declared: env.layout.size,
    })?;
    if stamps.snake != key_snake {
        return Err(Refusal::Snake {
            key: key_snake,
            header: stamps.snake,
        });
    }
    Ok(Admitted {
        station: env.station,
        publisher: env.publisher,
        stamps,
    })
}

/// The bytes of a plain-data message (what iceoryx2 holds in shared memory).
pub fn bytes_of<M: Copy>(m: &M) -> &[u8] {
    // SAFETY: every SRS payload is #[repr(C)] plain data whose padding is spelled out as
    // `_reserved` fields (sizes pinned in srs-msgs' tests), so all its bytes are initialised.
    unsafe { core::slice::from_raw_parts((m as *const M).cast::<u8>(), core::mem::size_of::<M>()) }
}

/// A message from its bytes; `None` unless exactly `size_of::<M>()` bytes.
pub fn from_bytes<M: srs_msgs::Message>(b: &[u8]) -> Option<M> {
    if b.len() != core::mem::size_of::<M>() {
        return None;
    }
    // SAFETY: the length is checked; SRS payloads are integers, floats and arrays of them
    // (enums travel as u8, strings as length + bytes read defensively), so every bit pattern is
    // a valid value, the same fact `Message::zeroed` rests on. read_unaligned: Zenoh's buffer
    // need not be aligned for M.
    Some(unsafe { core::ptr::read_unaligned(b.as_ptr().cast::<M>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_msgs::{Message, SnakeState, Telemetry};

    fn state_bytes(snake: u16, seq: u64) -> Vec<u8> {
        let mut s = SnakeState::new(snake, 4).unwrap();
        s.header.seq = seq;
        s.header.stamp_ns = 111;
        s.header.origin_ns = 99;
        s.speed = 0.125;
        bytes_of(&s).to_vec()
    }

    #[test]
    fn envelope_round_trips() {
        let l = Layout::of::<SnakeState>();
        assert!(
            l.type_name.starts_with("srs::SnakeState/v1-"),
            "{}",
            l.type_name
        );
        let e = Envelope::new("lab-a", l, 0x0123_4567_89ab_cdef_0011_2233_4455_6677);
        let b = e.encode().unwrap();
        assert_eq!(&b[..4], b"SRSB");
        assert_eq!(b.len(), 32 + 5 + l.type_name.len());
        assert_eq!(Envelope::decode(&b).unwrap(), e);
    }

    #[test]
    fn broken_envelopes_are_named() {
        let l = Layout::of::<SnakeState>();
        let b = Envelope::new("a", l, 7).encode().unwrap();
        assert_eq!(Envelope::decode(&b[..10]), Err(EnvelopeError::Short(10)));
        let mut m = b.clone();
        m[0] = b'X';
        assert!(matches!(Envelope::decode(&m), Err(EnvelopeError::Magic(_))));
        let mut v = b.clone();
        v[4] = 9;
        assert_eq!(Envelope::decode(&v), Err(EnvelopeError::Version(9)));
        assert!(matches!(
            Envelope::decode(&b[..b.len() - 1]),
            Err(EnvelopeError::Truncated { .. })
        ));
        let mut u = b.clone();
        let n = u.len();
        u[n - 1] = 0xff;
        assert_eq!(Envelope::decode(&u), Err(EnvelopeError::NotUtf8));
        let long = "x".repeat(MAX_TYPE_NAME + 1);
        let l2 = Layout {
            type_name: &long,
            ..l
        };
        assert!(Envelope::new("a", l2, 1).encode().is_err());
        for junk in [&[][..], &[0u8; 31][..], &[0xffu8; 200][..]] {
            assert!(Envelope::decode(junk).is_err());
        }
    }

    #[test]
    fn admits_a_matching_sample_and_keeps_its_header() {
        let l = Layout::of::<SnakeState>();
        let env = Envelope::new("a", l, 42).encode().unwrap();
        let p = state_bytes(3, 17);
        let a = admit("a", 3, Some(&env), &p, &l).unwrap();
        assert_eq!((a.station, a.publisher), ("a", 42));
        assert_eq!(
            a.stamps,
            Stamps {
                snake: 3,
                seq: 17,
                stamp_ns: 111,
                origin_ns: 99
            }
        );
        let back: SnakeState = from_bytes(&p).unwrap();
        assert_eq!(back.header().seq, 17);
        assert_eq!(back.speed, 0.125);
        assert!(from_bytes::<SnakeState>(&p[1..]).is_none());
    }

    #[test]
    fn refuses_what_does_not_match() {
        let l = Layout::of::<SnakeState>();
        let p = state_bytes(3, 1);
        let env = |layout: Layout<'_>| Envelope::new("a", layout, 1).encode().unwrap();
        // Another version of the type, another type, another size: refused with both names.
        let v2 = Layout {
            type_name: "srs::SnakeState/v2",
            ..l
        };
        let e = admit("a", 3, Some(&env(v2)), &p, &l)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("srs::SnakeState/v2") && e.contains("srs::SnakeState/v1"),
            "{e}"
        );
        let t = Layout::of::<Telemetry>();
        assert!(matches!(
            admit("a", 3, Some(&env(t)), &p, &l),
            Err(Refusal::Type { .. })
        ));
        let bigger = Layout {
            size: l.size + 8,
            ..l
        };
        assert!(matches!(
            admit("a", 3, Some(&env(bigger)), &p, &l),
            Err(Refusal::Type { .. })
        ));
        // Right type, wrong bytes.
        assert_eq!(
            admit("a", 3, Some(&env(l)), &p[..p.len() - 8], &l),
            Err(Refusal::Size {
                got: p.len() - 8,
                declared: l.size
            })
        );
        assert!(matches!(
            admit("b", 3, Some(&env(l)), &p, &l),
            Err(Refusal::Station { .. })
        ));
        assert_eq!(
            admit("a", 4, Some(&env(l)), &p, &l),
            Err(Refusal::Snake { key: 4, header: 3 })
        );
        assert_eq!(
            admit("a", 3, None, &p, &l),
            Err(Refusal::Envelope(EnvelopeError::Missing))
        );
        let mut other_endian = Envelope::new("a", l, 1);
        other_endian.big_endian = !other_endian.big_endian;
        assert!(matches!(
            admit("a", 3, Some(&other_endian.encode().unwrap()), &p, &l),
            Err(Refusal::Endian { .. })
        ));
    }

    #[test]
    fn every_payload_starts_with_its_header() {
        crate::for_each_topic!(M => {
            let m = M::zeroed();
            let at = (m.header() as *const Header as usize) - (&m as *const M as usize);
            assert_eq!(at, 0, "{}", srs_msgs::type_name_of::<M>());
            let mut m = m;
            m.header_mut().seq = 5;
            m.header_mut().snake = 9;
            let s = stamps(bytes_of(&m)).unwrap();
            assert_eq!((s.snake, s.seq), (9, 5));
        });
    }
}
