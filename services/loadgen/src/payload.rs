//! What the load generator sends on the telemetry topic: the real `Telemetry` message, or a
//! sized load sample of one of a few fixed classes (64 B … 1 MiB) for the payload series.
//!
//! The runtime's ports carry fixed-size `Copy` messages, so each size is its own type with its own
//! versioned iceoryx2 type name; a receiver opened for another class is refused at connect time.
//! The last 8 bytes of a load sample repeat its origin stamp, so a receiver can tell that the
//! whole sample arrived.

use serde_json::json;
pub use srs_msgs::Telemetry;
use srs_msgs::ZeroCopySend;
use srs_msgs::{CapacityError, Header, MAX_MODULES, Message, Plain, Topic};

/// Size of the real telemetry message, the default payload.
pub const TELEMETRY_BYTES: usize = core::mem::size_of::<Telemetry>();

/// Sizes of the load sample classes, bytes.
pub const CLASSES: [usize; 8] = [
    64,
    256,
    1 << 10,
    4 << 10,
    16 << 10,
    64 << 10,
    256 << 10,
    1 << 20,
];

/// A payload size that has no message type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    #[error(
        "payload of {0} bytes: the pipeline carries {TELEMETRY_BYTES} (Telemetry) or one of {classes} bytes",
        classes = class_list()
    )]
    NoClass(usize),
    #[error("payload size {0:?}: expected bytes such as 64, 4K, 1M or `telemetry`")]
    Malformed(String),
}

fn class_list() -> String {
    CLASSES
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parses a size as typed: `64`, `4K`/`4KiB`, `1M`/`1MiB` (powers of 1024), or `telemetry`.
pub fn parse_size(s: &str) -> Result<usize, PayloadError> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("telemetry") {
        return Ok(TELEMETRY_BYTES);
    }
    let lower = t.to_ascii_lowercase();
    let (digits, mult) = [
        ("kib", 1 << 10),
        ("k", 1 << 10),
        ("mib", 1 << 20),
        ("m", 1 << 20),
    ]
    .iter()
    .find_map(|(suffix, m)| lower.strip_suffix(suffix).map(|d| (d.to_owned(), *m)))
    .unwrap_or((lower.trim_end_matches('b').to_owned(), 1));
    digits
        .trim()
        .parse::<usize>()
        .ok()
        .and_then(|n| n.checked_mul(mult))
        .filter(|&n| n > 0)
        .ok_or_else(|| PayloadError::Malformed(s.to_owned()))
}

/// Checks that `bytes` has a message type (see [`with_payload!`](crate::with_payload)).
pub fn check(bytes: usize) -> Result<usize, PayloadError> {
    if bytes == TELEMETRY_BYTES || CLASSES.contains(&bytes) {
        Ok(bytes)
    } else {
        Err(PayloadError::NoClass(bytes))
    }
}

/// A message the load generator can send as telemetry.
pub trait LoadPayload: Plain {
    /// A message for `modules` modules, everything else zero.
    fn template(snake: u16, modules: usize) -> Result<Self, CapacityError>;
    /// Makes the message in a loaned sample (holding an older one) a copy of `template` stamped
    /// `due_ns`, touching only what a receiver reads: the header, the counts and the tail, not
    /// the filler (a zero-copy send of a megabyte writes a few words).
    fn fill(&mut self, template: &Self, due_ns: u64);
    /// Marks the message with its intended send time.
    fn stamp(&mut self, due_ns: u64);
    /// Whether the whole message arrived (the tail repeats the origin stamp).
    fn intact(&self) -> bool;
    fn modules(&self) -> usize;
    /// Whether the message carries a gait clock and bending angles (`--gait`).
    const HAS_GAIT: bool = false;
    /// Sets the gait clock ωt and the bending angles, where the message has them.
    fn follow_gait(&mut self, _gait_phase: f64, _angle: &[f64; MAX_MODULES]) {}
}

impl LoadPayload for Telemetry {
    fn template(snake: u16, modules: usize) -> Result<Self, CapacityError> {
        let mut t = Telemetry::new(snake, modules)?;
        t.link_up = 1;
        Ok(t)
    }
    fn fill(&mut self, template: &Self, due_ns: u64) {
        *self = *template;
        self.stamp(due_ns);
    }
    fn stamp(&mut self, due_ns: u64) {
        self.header.origin_ns = due_ns;
        self.robot_time_ns = due_ns;
    }
    fn intact(&self) -> bool {
        self.robot_time_ns == self.header.origin_ns
    }
    fn modules(&self) -> usize {
        self.n_modules as usize
    }
    const HAS_GAIT: bool = true;
    fn follow_gait(&mut self, gait_phase: f64, angle: &[f64; MAX_MODULES]) {
        self.gait_phase = gait_phase;
        self.angle = *angle;
    }
}

macro_rules! load_sample {
    ($name:ident, $bytes:expr, $type_name:literal) => {
        #[doc = concat!("A load sample of ", stringify!($bytes), " bytes on the telemetry topic.")]
        #[derive(Debug, Clone, Copy, ZeroCopySend)]
        #[repr(C)]
        #[type_name($type_name)]
        pub struct $name {
            pub header: Header,
            pub n_modules: u8,
            _reserved: [u8; 7],
            /// Filler; the last 8 bytes hold the origin stamp again.
            pub data: [u8; $bytes - 40],
        }

        impl Message for $name {
            const TOPIC: Topic = Topic::Telemetry;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn to_json(&self) -> serde_json::Value {
                let h = &self.header;
                json!({"header": {"snake": h.snake, "seq": h.seq, "stamp_ns": h.stamp_ns,
                       "origin_ns": h.origin_ns}, "n_modules": self.n_modules, "bytes": $bytes})
            }
            fn zeroed() -> Self {
                // SAFETY: integers and arrays of them: all-zero is a valid value.
                unsafe { core::mem::zeroed() }
            }
        }

        impl LoadPayload for $name {
            fn template(snake: u16, modules: usize) -> Result<Self, CapacityError> {
                CapacityError::check("load sample n_modules", modules, MAX_MODULES)?;
                let mut s = Self::zeroed();
                s.header = Header::new(snake);
                s.n_modules = modules as u8;
                Ok(s)
            }
            fn fill(&mut self, template: &Self, due_ns: u64) {
                self.header = template.header;
                self.n_modules = template.n_modules;
                self.stamp(due_ns);
            }
            fn stamp(&mut self, due_ns: u64) {
                self.header.origin_ns = due_ns;
                let n = self.data.len();
                self.data[n - 8..].copy_from_slice(&due_ns.to_le_bytes());
            }
            fn intact(&self) -> bool {
                let n = self.data.len();
                self.data[n - 8..] == self.header.origin_ns.to_le_bytes()
            }
            fn modules(&self) -> usize {
                self.n_modules as usize
            }
        }

        // SAFETY: a header, u8 counts and a byte array: any bits are a valid value.
        unsafe impl Plain for $name {}

        const _: () = assert!(core::mem::size_of::<$name>() == $bytes);
    };
}

load_sample!(Load64, 64, "srs::loadgen::Load64/v1");
load_sample!(Load256, 256, "srs::loadgen::Load256/v1");
load_sample!(Load1K, 1024, "srs::loadgen::Load1K/v1");
load_sample!(Load4K, 4096, "srs::loadgen::Load4K/v1");
load_sample!(Load16K, 16384, "srs::loadgen::Load16K/v1");
load_sample!(Load64K, 65536, "srs::loadgen::Load64K/v1");
load_sample!(Load256K, 262144, "srs::loadgen::Load256K/v1");
load_sample!(Load1M, 1048576, "srs::loadgen::Load1M/v1");

/// Calls the generic function `$f::<M>(args…)` with the message type `M` of a payload size
/// (checked with [`check`]; any other size is an error, as the macro's value).
#[macro_export]
macro_rules! with_payload {
    ($bytes:expr, $f:ident ( $($arg:expr),* $(,)? )) => {{
        use $crate::payload::*;
        match check($bytes) {
            Err(e) => Err(e.into()),
            Ok(TELEMETRY_BYTES) => $f::<$crate::payload::Telemetry>($($arg),*),
            Ok(64) => $f::<Load64>($($arg),*),
            Ok(256) => $f::<Load256>($($arg),*),
            Ok(1024) => $f::<Load1K>($($arg),*),
            Ok(4096) => $f::<Load4K>($($arg),*),
            Ok(16384) => $f::<Load16K>($($arg),*),
            Ok(65536) => $f::<Load64K>($($arg),*),
            Ok(262144) => $f::<Load256K>($($arg),*),
            Ok(1048576) => $f::<Load1M>($($arg),*),
            Ok(other) => Err(PayloadError::NoClass(other).into()),
        }
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_as_typed() {
        assert_eq!(parse_size("64"), Ok(64));
        assert_eq!(parse_size("64B"), Ok(64));
        assert_eq!(parse_size("4K"), Ok(4096));
        assert_eq!(parse_size("4kib"), Ok(4096));
        assert_eq!(parse_size(" 1M "), Ok(1 << 20));
        assert_eq!(parse_size("telemetry"), Ok(TELEMETRY_BYTES));
        for bad in ["", "0", "k", "1.5M", "-4", "lots"] {
            assert!(
                matches!(parse_size(bad), Err(PayloadError::Malformed(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn only_classes_have_types() {
        assert_eq!(TELEMETRY_BYTES, 224);
        assert_eq!(check(224), Ok(224));
        assert_eq!(check(1 << 20), Ok(1 << 20));
        let e = check(100).unwrap_err().to_string();
        assert!(e.contains("100 bytes") && e.contains("1048576"), "{e}");
    }

    fn size_of_class<M: LoadPayload>() -> anyhow::Result<usize> {
        Ok(core::mem::size_of::<M>())
    }

    #[test]
    fn every_class_maps_to_a_type_of_its_size() -> anyhow::Result<()> {
        for c in CLASSES.into_iter().chain([TELEMETRY_BYTES]) {
            assert_eq!(with_payload!(c, size_of_class())?, c);
        }
        assert!(with_payload!(65, size_of_class()).is_err());
        Ok(())
    }

    #[test]
    fn stamp_marks_the_tail() {
        let mut s = Load256::template(3, 4).unwrap();
        assert!(s.intact(), "zero origin, zero tail");
        s.stamp(0x0102_0304_0506_0708);
        assert!(s.intact());
        s.data[s.data.len() - 1] ^= 1;
        assert!(!s.intact());
        let mut t = Telemetry::template(0, 4).unwrap();
        t.stamp(42);
        assert!(t.intact() && t.modules() == 4 && t.link_up == 1);
        assert!(Load64::template(0, MAX_MODULES + 1).is_err());
        // Filling a sample that holds an older message leaves no trace of it where it is read.
        let mut old = Load1K::template(7, 2).unwrap();
        old.stamp(5);
        old.data[0] = 0xAA;
        let template = Load1K::template(3, 4).unwrap();
        old.fill(&template, 99);
        assert!(old.intact() && old.modules() == 4 && old.header.snake == 3);
        assert_eq!(old.header.origin_ns, 99);
    }
}
