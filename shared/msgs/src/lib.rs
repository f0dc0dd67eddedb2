//! Message contracts of the SRS base station (docs/architecture.md#topics-and-message-contracts).
//!
//! Every payload is `#[repr(C)]`, fixed size, `Copy`, pointer-free and derives iceoryx2's
//! `ZeroCopySend` with an explicit, versioned type name: a process built from another revision
//! (or written in C or Python against the same layout) either matches or is refused when it opens
//! the service. Sizes and alignments are pinned in the tests below, so a layout change has to come
//! with a version bump of the type name.
//!
//! Units are SI everywhere (m, s, rad, Hz); angles lie in (−π, π]; poses are (x, y, θ) of the
//! centroid in the world frame, θ counter-clockwise from +x.

// The derives name `srs_msgs::…` paths, which must also resolve inside this crate.
extern crate self as srs_msgs;

mod control;
pub mod files;
mod fixed;
pub mod layout;
mod payloads;
mod topic;

pub use control::{CONTROL_SERVICE, ControlOp, ControlRequest, ControlResponse};
pub use fixed::{FixedStr, FixedStrError};
pub use payloads::*;
/// `#[derive(Layout)]` (a payload's field list and fingerprinted type name) and
/// `#[derive(WireEnum)]` (the codes of a `u8` field): see [`layout`].
pub use srs_msgs_derive::{Layout, WireEnum};
pub use topic::{Qos, Topic, TopicError, TopicName};

/// iceoryx2's `ZeroCopySend`, trait and derive (the one `iceoryx2::prelude` re-exports), so a
/// library declares payloads without depending on the IPC crate. The derive expands to an
/// unqualified `ZeroCopySend`: `use srs_msgs::ZeroCopySend;` brings both into scope.
pub use iceoryx2_bb_derive_macros::ZeroCopySend;
pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Most modules a snake can have (the SRS-4 has 4).
pub const MAX_MODULES: usize = 8;
/// Most motion-capture markers in one frame (two per module plus head and tail caps, with room).
pub const MAX_MARKERS: usize = 24;
/// Most circular obstacles in a world or plan request.
pub const MAX_OBSTACLES: usize = 64;
/// Most nodes in a planned path.
pub const MAX_PATH_NODES: usize = 256;
/// Most rows in a steering calibration table (paper Table 3 has 7).
pub const MAX_CALIBRATION_ROWS: usize = 16;

/// A capacity of the fixed layout was exceeded; never truncated silently.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {got} exceeds the capacity of {capacity}")]
pub struct CapacityError {
    pub what: &'static str,
    pub got: usize,
    pub capacity: usize,
}

impl CapacityError {
    pub fn check(what: &'static str, got: usize, capacity: usize) -> Result<(), CapacityError> {
        if got > capacity {
            Err(CapacityError {
                what,
                got,
                capacity,
            })
        } else {
            Ok(())
        }
    }
}

/// Calls `$body` with `$m` bound to the payload type of `$topic`, for code generic over
/// [`Message`] that starts from a topic known only at run time (a discovered service, a recorded
/// channel).
#[macro_export]
macro_rules! with_payload {
    ($topic:expr, $m:ident => $body:expr) => {
        match $topic {
            $crate::Topic::Telemetry => {
                type $m = $crate::Telemetry;
                $body
            }
            $crate::Topic::Mocap => {
                type $m = $crate::MocapFrame;
                $body
            }
            $crate::Topic::State => {
                type $m = $crate::SnakeState;
                $body
            }
            $crate::Topic::World => {
                type $m = $crate::World;
                $body
            }
            $crate::Topic::PlanRequest => {
                type $m = $crate::PlanRequest;
                $body
            }
            $crate::Topic::Path => {
                type $m = $crate::Path;
                $body
            }
            $crate::Topic::Steering => {
                type $m = $crate::Steering;
                $body
            }
            $crate::Topic::Command => {
                type $m = $crate::GaitCommand;
                $body
            }
            $crate::Topic::Heartbeat => {
                type $m = $crate::Heartbeat;
                $body
            }
        }
    };
}

/// What every payload shares: its header, its topic, and a readable form for `srs echo`.
pub trait Message: Copy + core::fmt::Debug + ZeroCopySend + Send + Sync + 'static {
    const TOPIC: Topic;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
    /// The used part only (arrays cut to their counts), with units in the key names where useful.
    fn to_json(&self) -> serde_json::Value;
    /// An all-zero message: every payload is plain data for which zero is valid.
    fn zeroed() -> Self;
}

/// A payload of which every bit pattern is a valid value: integers, floats and arrays of them,
/// no `bool`, `char`, enum or reference. A publisher may then fill a loaned shared-memory sample
/// in place, touching only the fields it sets (the zero-copy send of large payloads), because
/// whatever bytes the sample held before already form a valid message.
///
/// # Safety
/// Implement only for `#[repr(C)]` types whose every field, recursively, accepts any bits.
pub unsafe trait Plain: Message {}

// SAFETY: `Header`, u8/u16/u32/u64, f32/f64 and arrays of them (see the layouts pinned below).
unsafe impl Plain for Telemetry {}
// SAFETY: as above; `enable` and `controller` are u8 codes, not Rust enums.
unsafe impl Plain for GaitCommand {}

/// The iceoryx2 type name of a payload, as other processes must declare it.
pub fn type_name_of<M: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe only because a wrong override breaks cross-process identity;
    // reading it is harmless.
    unsafe { <M as ZeroCopySend>::type_name() }
}

/// Wraps an angle into (−π, π], the range of every angle in these messages: srs-geom's, the one
/// wrap of the system.
pub use srs_geom::wrap_angle;

#[cfg(test)]
mod tests;
