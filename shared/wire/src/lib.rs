//! Bytes on the robot's wires, shared by the base station radio service and the firmware
//! (docs/architecture.md#radio-link-and-firmware).
//!
//! * [`xbee`]: XBee API frames in API mode 1 (unescaped) and mode 2 (escaped): an encoder into a
//!   caller's buffer and a streaming [`Decoder`] that resynchronises after line noise and counts
//!   what it dropped in [`DecoderStats`].
//! * [`payload`]: the robot-link payloads carried in the RF data of those frames — a version
//!   byte, a kind byte, then postcard — [`CommandPayload`] (base → robot) and
//!   [`TelemetryPayload`] (robot → base), with their fixed-point quantisation.
//! * [`budget`]: [`link_budget`], whether a telemetry/command rate fits a serial baud rate.
//! * [`i2c`]: the register map of the module controllers on the robot's I2C bus.
//!
//! Everything is `no_std`, allocation free and never panics on any input.

#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod budget;
pub mod i2c;
pub mod payload;
pub mod xbee;

/// Re-exported so users build payload vectors with the same heapless version.
pub use heapless;

pub use budget::{Budget, link_budget};
pub use payload::{
    CommandPayload, LinkPayload, ModuleDuty, ModuleTelemetry, PayloadError, PayloadKind,
    TelemetryPayload,
};
pub use xbee::{
    AtCommand, AtResponse, Decoder, DecoderStats, EncodeError, Frame, Mode, ParseError,
    ReceivePacket, RemoteAtRequest, RemoteAtResponse, Rx16, TransmitRequest, TransmitStatus, Tx16,
    Tx16Status, at_status, at_status_code, at_status_name, at_value_u64,
};
