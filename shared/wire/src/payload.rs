//! Robot-link payloads: what travels in the RF data of the XBee frames.
//!
//! Layout: `[LINK_VERSION, kind, postcard(body)]`. The kind byte ([`PayloadKind`]) lets a
//! receiver dispatch, and reject a payload sent the wrong way, before decoding the body.
//!
//! Postcard writes `u32` as a varint (1–5 bytes), `f32` as 4 little-endian bytes, `bool` as one
//! byte and a `heapless::Vec` as a varint length then its items. The per-module fields are
//! written as fixed 2-byte little-endian integers (not varints) so that the worst case — which
//! must fit [`MAX_RF_PAYLOAD`] for 8 modules — stays small and does not depend on the values.
//!
//! Quantisation (helpers in this module):
//! * duty: `u16` in 1/10000 ([`DUTY_SCALE`]), 0..=10000 → 0.0..=1.0, step 0.01 %;
//! * bending angle: `i16` milliradians, ±32.767 rad, step 1 mrad (0.057°);
//! * gait phase: `u16` fraction of a turn, 0..65536 ↔ [0, 2π), step 96 µrad;
//! * frequency, phase delay, φ: `f32` (must be finite).
//!
//! | payload | fixed bytes | per module | 4 modules | 8 modules |
//! |---|---|---|---|---|
//! | command   | 2 + 5 + 12 + 1 + 1 = 21        | 4 | 37 | 53 |
//! | telemetry | 2 + 15 + 2 + 1 + 1 = 21        | 8 | 53 | 85 |
//!
//! (maxima: sequence numbers and times near `u32::MAX` take 5 varint bytes each). With the
//! XBee framing (0x10 adds 14 + 4 bytes, 0x90 adds 12 + 4) a 4-module telemetry frame is at
//! most 71 bytes unescaped on the wire — see [`crate::budget`].

use core::f32::consts::TAU;
use core::fmt;

use heapless::Vec;
use serde::{Deserialize, Serialize};

pub use crate::xbee::MAX_RF_PAYLOAD;

/// First byte of every payload; bumped on any incompatible change of the layout.
pub const LINK_VERSION: u8 = 1;
/// Most modules a payload carries (as `srs-msgs`' `MAX_MODULES`).
pub const MAX_MODULES: usize = 8;
/// Duty fixed-point scale: `q = round(duty · DUTY_SCALE)`.
pub const DUTY_SCALE: u16 = 10_000;

/// Version and kind bytes.
pub const HEADER_LEN: usize = 2;
/// Worst-case payload length of a command for `modules` modules.
pub const fn command_max_len(modules: usize) -> usize {
    // seq (≤5), three f32, enable, vec length (1 byte up to 127), pos + neg
    (HEADER_LEN + 5 + 12 + 1 + 1).saturating_add(modules.saturating_mul(4))
}
/// Worst-case payload length of a telemetry sample for `modules` modules.
pub const fn telemetry_max_len(modules: usize) -> usize {
    // seq, cmd_seq, robot_time_ms (≤5 each), phase (2), vented, vec length, 4 × 2 per module
    (HEADER_LEN + 15 + 2 + 1 + 1).saturating_add(modules.saturating_mul(8))
}

/// Which payload follows the version byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum PayloadKind {
    /// [`CommandPayload`], base → robot.
    Command = 1,
    /// [`TelemetryPayload`], robot → base.
    Telemetry = 2,
}

impl PayloadKind {
    /// The kind for its byte.
    pub const fn from_u8(b: u8) -> Option<Self> {
        match b {
            1 => Some(Self::Command),
            2 => Some(Self::Telemetry),
            _ => None,
        }
    }
}

/// Why a payload could not be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PayloadError {
    /// No bytes at all.
    Empty,
    /// The version byte is not [`LINK_VERSION`].
    WrongVersion {
        /// Version byte received.
        got: u8,
    },
    /// The kind byte is not a [`PayloadKind`].
    UnknownKind {
        /// Kind byte received.
        got: u8,
    },
    /// A valid payload of another kind than the one asked for.
    WrongKind {
        /// Kind received.
        got: PayloadKind,
        /// Kind asked for.
        expected: PayloadKind,
    },
    /// The bytes end before the payload does.
    Truncated,
    /// The body is not a valid encoding (bad varint, bool, or more than [`MAX_MODULES`]).
    Malformed,
    /// Bytes left after a complete payload.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A field outside its documented range (duty above [`DUTY_SCALE`], non-finite float).
    OutOfRange {
        /// Which field.
        field: &'static str,
    },
    /// The output buffer is too short for the encoded payload.
    BufferTooSmall {
        /// Bytes the buffer has.
        available: usize,
    },
}

impl fmt::Display for PayloadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "robot-link payload is empty"),
            Self::WrongVersion { got } => write!(
                f,
                "robot-link payload version {got}, this build speaks version {LINK_VERSION}"
            ),
            Self::UnknownKind { got } => write!(f, "robot-link payload kind {got} is unknown"),
            Self::WrongKind { got, expected } => write!(
                f,
                "robot-link payload is a {got:?}, expected a {expected:?}"
            ),
            Self::Truncated => write!(f, "robot-link payload is truncated"),
            Self::Malformed => write!(f, "robot-link payload body is malformed"),
            Self::TrailingBytes { count } => write!(
                f,
                "robot-link payload has {count} trailing bytes after its end"
            ),
            Self::OutOfRange { field } => {
                write!(f, "robot-link payload field {field} is out of range")
            }
            Self::BufferTooSmall { available } => write!(
                f,
                "robot-link payload does not fit the {available}-byte output buffer"
            ),
        }
    }
}

impl core::error::Error for PayloadError {}

/// Per-module fields as fixed 2-byte little-endian integers (see the module docs).
mod fixed {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub mod u16le {
        use super::*;
        pub fn serialize<S: Serializer>(v: &u16, s: S) -> Result<S::Ok, S::Error> {
            v.to_le_bytes().serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
            <[u8; 2]>::deserialize(d).map(u16::from_le_bytes)
        }
    }

    pub mod i16le {
        use super::*;
        pub fn serialize<S: Serializer>(v: &i16, s: S) -> Result<S::Ok, S::Error> {
            v.to_le_bytes().serialize(s)
        }
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<i16, D::Error> {
            <[u8; 2]>::deserialize(d).map(i16::from_le_bytes)
        }
    }
}

/// Duties of one module for the two half-periods of the gait (docs/algorithms.md#eq-1-gait).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModuleDuty {
    /// u⁺ in its positive half-period, 1/[`DUTY_SCALE`].
    #[serde(with = "fixed::u16le")]
    pub pos: u16,
    /// u⁻ in its negative half-period, 1/[`DUTY_SCALE`].
    #[serde(with = "fixed::u16le")]
    pub neg: u16,
}

/// Gait command, base → robot. The robot applies it, echoes `seq` in its telemetry and vents
/// every chamber when no valid command arrived for 250 ms.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandPayload {
    /// +1 per command; the robot ignores one not newer than the last applied.
    pub seq: u32,
    /// Gait frequency ω/2π, Hz.
    pub frequency: f32,
    /// Phase delay Δβ between neighbouring modules, rad.
    pub phase_delay: f32,
    /// Steering offset φ of Eq. 1.
    pub phi: f32,
    /// False stops the gait: every chamber vents.
    pub enable: bool,
    /// One entry per module, head (0) to tail; its length is the module count.
    pub modules: Vec<ModuleDuty, MAX_MODULES>,
}

/// One module's state in a telemetry sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModuleTelemetry {
    /// Bending angle from the robot's sensor calibration, mrad; positive bends left.
    #[serde(with = "fixed::i16le")]
    pub angle_mrad: i16,
    /// Raw Hall-effect reading, ADC counts.
    #[serde(with = "fixed::u16le")]
    pub raw: u16,
    /// Duty applied to the left (A) chamber, 1/[`DUTY_SCALE`].
    #[serde(with = "fixed::u16le")]
    pub duty_a: u16,
    /// Duty applied to the right (B) chamber, 1/[`DUTY_SCALE`].
    #[serde(with = "fixed::u16le")]
    pub duty_b: u16,
}

/// Telemetry sample, robot → base, at the robot's telemetry rate.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TelemetryPayload {
    /// +1 per sample; a gap is a lost frame.
    pub seq: u32,
    /// `seq` of the last command the robot applied.
    pub cmd_seq: u32,
    /// Robot clock, ms; wraps after 49.7 days.
    pub robot_time_ms: u32,
    /// Gait clock ωt as a fraction of a turn ([`phase_to_q16`]).
    #[serde(with = "fixed::u16le")]
    pub gait_phase: u16,
    /// The dead man has vented the valves (no valid command for 250 ms).
    pub vented: bool,
    /// One entry per module, head (0) to tail; its length is the module count.
    pub modules: Vec<ModuleTelemetry, MAX_MODULES>,
}

fn check_duty(q: u16, field: &'static str) -> Result<(), PayloadError> {
    if q > DUTY_SCALE {
        Err(PayloadError::OutOfRange { field })
    } else {
        Ok(())
    }
}

fn check_finite(v: f32, field: &'static str) -> Result<(), PayloadError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(PayloadError::OutOfRange { field })
    }
}

/// Common encode path: header, then postcard.
fn encode_body<T: Serialize>(
    kind: PayloadKind,
    body: &T,
    out: &mut [u8],
) -> Result<usize, PayloadError> {
    let too_small = PayloadError::BufferTooSmall {
        available: out.len(),
    };
    let Some((header, rest)) = out.split_at_mut_checked(HEADER_LEN) else {
        return Err(too_small);
    };
    header.copy_from_slice(&[LINK_VERSION, kind as u8]);
    let used = postcard::to_slice(body, rest)
        .map_err(|e| match e {
            postcard::Error::SerializeBufferFull => too_small,
            _ => PayloadError::Malformed,
        })?
        .len();
    Ok(HEADER_LEN + used)
}

/// The kind of a payload, after checking its version byte.
pub fn peek_kind(bytes: &[u8]) -> Result<PayloadKind, PayloadError> {
    let (&version, rest) = bytes.split_first().ok_or(PayloadError::Empty)?;
    if version != LINK_VERSION {
        return Err(PayloadError::WrongVersion { got: version });
    }
    let &kind = rest.first().ok_or(PayloadError::Truncated)?;
    PayloadKind::from_u8(kind).ok_or(PayloadError::UnknownKind { got: kind })
}

fn decode_body<'de, T: Deserialize<'de>>(
    expected: PayloadKind,
    bytes: &'de [u8],
) -> Result<T, PayloadError> {
    let got = peek_kind(bytes)?;
    if got != expected {
        return Err(PayloadError::WrongKind { got, expected });
    }
    let (body, rest) = postcard::take_from_bytes(&bytes[HEADER_LEN..]).map_err(|e| match e {
        postcard::Error::DeserializeUnexpectedEnd => PayloadError::Truncated,
        _ => PayloadError::Malformed,
    })?;
    if !rest.is_empty() {
        return Err(PayloadError::TrailingBytes { count: rest.len() });
    }
    Ok(body)
}

impl CommandPayload {
    /// Modules commanded.
    pub fn n_modules(&self) -> usize {
        self.modules.len()
    }

    /// Range checks shared by encode and decode.
    pub fn validate(&self) -> Result<(), PayloadError> {
        check_finite(self.frequency, "command.frequency")?;
        check_finite(self.phase_delay, "command.phase_delay")?;
        check_finite(self.phi, "command.phi")?;
        for m in &self.modules {
            check_duty(m.pos, "command.duty_pos")?;
            check_duty(m.neg, "command.duty_neg")?;
        }
        Ok(())
    }

    /// Writes the payload into `out`, returns its length (≤ [`command_max_len`]).
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, PayloadError> {
        self.validate()?;
        encode_body(PayloadKind::Command, self, out)
    }

    /// Reads a payload; every malformed input is an error, never a panic.
    pub fn decode(bytes: &[u8]) -> Result<Self, PayloadError> {
        let c: Self = decode_body(PayloadKind::Command, bytes)?;
        c.validate()?;
        Ok(c)
    }
}

impl TelemetryPayload {
    /// Modules reported.
    pub fn n_modules(&self) -> usize {
        self.modules.len()
    }

    /// Range checks shared by encode and decode.
    pub fn validate(&self) -> Result<(), PayloadError> {
        for m in &self.modules {
            check_duty(m.duty_a, "telemetry.duty_a")?;
            check_duty(m.duty_b, "telemetry.duty_b")?;
        }
        Ok(())
    }

    /// Writes the payload into `out`, returns its length (≤ [`telemetry_max_len`]).
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, PayloadError> {
        self.validate()?;
        encode_body(PayloadKind::Telemetry, self, out)
    }

    /// Reads a payload; every malformed input is an error, never a panic.
    pub fn decode(bytes: &[u8]) -> Result<Self, PayloadError> {
        let t: Self = decode_body(PayloadKind::Telemetry, bytes)?;
        t.validate()?;
        Ok(t)
    }
}

/// Either payload, for a receiver that takes both (the simulator's loopback, a sniffer).
#[derive(Debug, Clone, PartialEq)]
pub enum LinkPayload {
    /// A command.
    Command(CommandPayload),
    /// A telemetry sample.
    Telemetry(TelemetryPayload),
}

impl LinkPayload {
    /// Decodes whichever kind `bytes` holds.
    pub fn decode(bytes: &[u8]) -> Result<Self, PayloadError> {
        Ok(match peek_kind(bytes)? {
            PayloadKind::Command => Self::Command(CommandPayload::decode(bytes)?),
            PayloadKind::Telemetry => Self::Telemetry(TelemetryPayload::decode(bytes)?),
        })
    }

    /// Encodes it.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, PayloadError> {
        match self {
            Self::Command(c) => c.encode(out),
            Self::Telemetry(t) => t.encode(out),
        }
    }
}

/// Round-half-away-from-zero without `libm` (`f32::round` is std-only).
fn round(x: f32) -> f32 {
    if x >= 0.0 {
        // Casts saturate, so huge values end at the integer's limit.
        (x + 0.5) as i64 as f32
    } else {
        (x - 0.5) as i64 as f32
    }
}

/// Duty 0..=1 to fixed point; clamps, NaN gives 0.
pub fn duty_to_q(duty: f32) -> u16 {
    if duty.is_nan() {
        return 0;
    }
    round(duty.clamp(0.0, 1.0) * f32::from(DUTY_SCALE)) as u16
}

/// Fixed-point duty to 0..=1 (values above [`DUTY_SCALE`] clamp to 1).
pub fn q_to_duty(q: u16) -> f32 {
    f32::from(q.min(DUTY_SCALE)) / f32::from(DUTY_SCALE)
}

/// Angle, rad, to milliradians; saturates at ±32.767 rad, NaN gives 0.
pub fn angle_to_mrad(rad: f32) -> i16 {
    if rad.is_nan() {
        return 0;
    }
    round(rad * 1000.0).clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16
}

/// Milliradians to rad.
pub fn mrad_to_angle(mrad: i16) -> f32 {
    f32::from(mrad) / 1000.0
}

/// Gait phase, rad (any value, wrapped into [0, 2π)), to a fraction of a turn in 1/65536;
/// non-finite gives 0.
pub fn phase_to_q16(rad: f32) -> u16 {
    if !rad.is_finite() {
        return 0;
    }
    let turns = rad / TAU;
    let mut frac = turns - (turns as i64) as f32;
    if frac < 0.0 {
        frac += 1.0;
    }
    // 1.0 − ε can round to 65536, which wraps to 0 = the same phase.
    (round(frac * 65536.0) as u32 & 0xFFFF) as u16
}

/// Fraction of a turn in 1/65536 to rad in [0, 2π).
pub fn q16_to_phase(q: u16) -> f32 {
    f32::from(q) / 65536.0 * TAU
}
