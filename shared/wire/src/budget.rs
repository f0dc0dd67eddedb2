//! Serial link budget: does a telemetry and command rate fit the radio's UART?
//!
//! The UART runs 8N1: 10 bit times per byte, so `baud / 10` bytes per second in each direction.
//! The serial lines are full duplex, so each direction is budgeted on its own and the busier
//! one decides. Per direction the line carries the data frames plus a 0x8B Transmit Status
//! (11 bytes) for every frame the other side's host transmits with a frame id — on the base's
//! receive line, one per command; on the robot's, one per telemetry sample. Data frames are
//! counted as 0x10 Transmit Requests (14 bytes of fields, the larger of 0x10 on the sending side
//! and 0x90 on the receiving side), worst-case payload ([`telemetry_max_len`],
//! [`command_max_len`]), plus 1/8 for mode 2 escapes (random bytes escape at 4/256; the margin
//! covers unlucky values, the true worst case doubles a frame).
//!
//! Numbers (commands at the telemetry rate, status frames requested both ways):
//!
//! | modules | telemetry frame | command frame | 60 Hz up / down | 115 200 baud | 9600 baud |
//! |---|---|---|---|---|---|
//! | 4 | 71 B, 80 budgeted | 55 B, 62 budgeted | 5460 / 4380 B/s = 54 600 bit/s | 47 % | 569 % |
//! | 8 | 103 B, 116 budgeted | 71 B, 80 budgeted | 7620 / 5460 B/s = 76 200 bit/s | 66 % | 794 % |
//!
//! 9600 baud carries 960 B/s: 4 modules at 10 Hz each way already fill 95 % of it (one 80-byte
//! frame alone takes 83 ms), so 60 Hz telemetry needs 115 200 baud.

use crate::payload::{MAX_RF_PAYLOAD, command_max_len, telemetry_max_len};
use crate::xbee::FRAME_OVERHEAD;

/// UART bit times per byte (start, 8 data, stop).
pub const BITS_PER_BYTE: u32 = 10;
/// Frame data of a 0x10 Transmit Request before the RF data.
const TX_REQUEST_FIELDS: usize = 14;
/// Wire bytes of a 0x8B Transmit Status (7 bytes of frame data, framing; no escapes budgeted).
const TX_STATUS_WIRE: u32 = 7 + FRAME_OVERHEAD as u32;

/// The verdict of [`link_budget`]. Rates are line rates in bit/s, 10 bits per byte, directly
/// comparable with the baud rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// The busier direction, bit/s.
    pub required_bps: u32,
    /// The baud rate, bit/s per direction.
    pub available_bps: u32,
    /// Both directions fit the line and both payloads fit [`MAX_RF_PAYLOAD`].
    pub fits: bool,
    /// Robot → base: telemetry plus the status frames of commands, bit/s.
    pub uplink_bps: u32,
    /// Base → robot: commands plus the status frames of telemetry, bit/s.
    pub downlink_bps: u32,
    /// Budgeted wire bytes of one telemetry frame (escape allowance included).
    pub telemetry_frame_bytes: u32,
    /// Budgeted wire bytes of one command frame (escape allowance included).
    pub command_frame_bytes: u32,
    /// `required_bps / available_bps`; above 1 does not fit, above ~0.7 queues build up.
    pub utilisation: f32,
}

/// Wire bytes of a data frame with `payload` bytes of RF data, with the mode 2 allowance.
fn frame_bytes(payload: usize) -> u32 {
    let unescaped = u32::try_from(FRAME_OVERHEAD + TX_REQUEST_FIELDS)
        .unwrap_or(u32::MAX)
        .saturating_add(u32::try_from(payload).unwrap_or(u32::MAX));
    // Everything after the start delimiter may be escaped; allow one in eight.
    unescaped.saturating_add((unescaped - 1).div_ceil(8))
}

fn rate(hz: f32) -> f32 {
    if hz.is_finite() && hz > 0.0 { hz } else { 0.0 }
}

fn bps(bytes_per_s: f32) -> u32 {
    // Saturating cast; rounded up, a budget should not flatter.
    let b = bytes_per_s * BITS_PER_BYTE as f32;
    let t = b as u32;
    if (t as f32) < b {
        t.saturating_add(1)
    } else {
        t
    }
}

/// Line rate needed for `telemetry_hz` samples and `command_hz` commands of `modules` modules
/// over a UART at `baud`, in API mode 2. Pure; the radio service refuses or warns on it.
/// Non-finite or negative rates count as 0.
pub fn link_budget(baud: u32, telemetry_hz: f32, command_hz: f32, modules: usize) -> Budget {
    let t_payload = telemetry_max_len(modules);
    let c_payload = command_max_len(modules);
    let t_frame = frame_bytes(t_payload);
    let c_frame = frame_bytes(c_payload);
    let (t_hz, c_hz) = (rate(telemetry_hz), rate(command_hz));
    let status = TX_STATUS_WIRE as f32;
    let uplink_bps = bps(t_hz * t_frame as f32 + c_hz * status);
    let downlink_bps = bps(c_hz * c_frame as f32 + t_hz * status);
    let required_bps = uplink_bps.max(downlink_bps);
    let payloads_fit = t_payload <= MAX_RF_PAYLOAD && c_payload <= MAX_RF_PAYLOAD;
    Budget {
        required_bps,
        available_bps: baud,
        fits: payloads_fit && required_bps <= baud,
        uplink_bps,
        downlink_bps,
        telemetry_frame_bytes: t_frame,
        command_frame_bytes: c_frame,
        utilisation: if baud == 0 {
            f32::INFINITY
        } else {
            required_bps as f32 / baud as f32
        },
    }
}
