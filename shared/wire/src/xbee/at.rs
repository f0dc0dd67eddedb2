//! AT command frames: configuring the local radio (0x08 → 0x88) and the robot's radio over the
//! air (0x17 → 0x97), as `srs radio check` does. Digi's user guides (XBee 802.15.4, S2C, SX)
//! give the layouts; the golden tests use their example frames.

/// Status of an AT command response (0x88, 0x97): the low nibble. Some firmware sets flags in
/// the high nibble of 0x97's status (0x40 RSSI invalid, 0x80 remote); [`at_status_code`] drops
/// them.
pub mod at_status {
    /// The command was carried out.
    pub const OK: u8 = 0;
    /// The radio could not carry it out.
    pub const ERROR: u8 = 1;
    /// No such command.
    pub const INVALID_COMMAND: u8 = 2;
    /// The value is out of range or malformed.
    pub const INVALID_PARAMETER: u8 = 3;
    /// Remote only: the request never reached the remote radio (or its answer never came back).
    pub const TX_FAILURE: u8 = 4;
}

/// The status code without the flag nibble.
pub const fn at_status_code(status: u8) -> u8 {
    status & 0x0F
}

/// Digi's name of a status, for messages.
pub const fn at_status_name(status: u8) -> &'static str {
    match at_status_code(status) {
        at_status::OK => "OK",
        at_status::ERROR => "ERROR",
        at_status::INVALID_COMMAND => "invalid command",
        at_status::INVALID_PARAMETER => "invalid parameter",
        at_status::TX_FAILURE => "transmission failure",
        _ => "other status",
    }
}

/// Remote command option: apply the change at once (else it waits for an `AC`).
pub const REMOTE_APPLY_CHANGES: u8 = 0x02;

/// 0x08 AT Command: query (no parameter) or set (a parameter) one setting of the local radio.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AtCommand<'a> {
    /// Non-zero asks for a 0x88 response with this id.
    pub frame_id: u8,
    /// Two ASCII characters, e.g. `*b"BD"`.
    pub command: [u8; 2],
    /// Empty to query; the new value (binary, big-endian for numbers; text for `NI`) to set.
    pub parameter: &'a [u8],
}

/// 0x88 AT Command Response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AtResponse<'a> {
    /// Frame id of the request (0: the radio sends no response).
    pub frame_id: u8,
    /// The two ASCII characters of the command, e.g. `*b"BD"`.
    pub command: [u8; 2],
    /// [`at_status`].
    pub status: u8,
    /// The value queried; empty after a set.
    pub data: &'a [u8],
}

/// 0x17 Remote AT Command Request: the same for the radio at `dest64` / `dest16`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RemoteAtRequest<'a> {
    /// Frame id of the request (0: the radio sends no response).
    pub frame_id: u8,
    /// Destination 64-bit address.
    pub dest64: u64,
    /// 0xFFFE to address by `dest64`.
    pub dest16: u16,
    /// [`REMOTE_APPLY_CHANGES`] or 0.
    pub options: u8,
    /// The two ASCII characters of the command, e.g. `*b"BD"`.
    pub command: [u8; 2],
    /// Empty to query; the new value to set.
    pub parameter: &'a [u8],
}

/// 0x97 Remote AT Command Response, from the radio at `src64` / `src16`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RemoteAtResponse<'a> {
    /// Frame id of the request (0: the radio sends no response).
    pub frame_id: u8,
    /// Sender 64-bit address.
    pub src64: u64,
    /// Sender 16-bit address (0xFFFE: unknown).
    pub src16: u16,
    /// The two ASCII characters of the command, e.g. `*b"BD"`.
    pub command: [u8; 2],
    /// [`at_status`], possibly with flags in the high nibble.
    pub status: u8,
    /// The value queried; empty after a set.
    pub data: &'a [u8],
}

impl AtResponse<'_> {
    /// Status OK.
    pub const fn ok(&self) -> bool {
        at_status_code(self.status) == at_status::OK
    }
}

impl RemoteAtResponse<'_> {
    /// Status OK (flags ignored).
    pub const fn ok(&self) -> bool {
        at_status_code(self.status) == at_status::OK
    }
}

/// A numeric AT value (big-endian, 1 to 8 bytes, leading zeros allowed) as an integer; `None`
/// for an empty or longer value.
pub fn at_value_u64(data: &[u8]) -> Option<u64> {
    if data.is_empty() || data.len() > 8 {
        return None;
    }
    Some(data.iter().fold(0u64, |v, &b| (v << 8) | u64::from(b)))
}
