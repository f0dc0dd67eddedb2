//! I2C register map of the module controllers (robot master = bus controller, one target per
//! module). The module firmware implements it behind a chip-specific target shim
//! (embedded-hal 1.0 has no I2C target trait); the master uses `embedded_hal::i2c::I2c`.
//!
//! * 7-bit address [`ADDRESS_BASE`] + module index (head = 0): 0x20..=0x27, clear of the
//!   reserved 0x00–0x07 and 0x78–0x7F.
//! * Register addresses are one byte. A write is `[reg, data…]`; a read is a write of `[reg]`
//!   then a read (`write_read`). The register pointer auto-increments, so one transaction can
//!   read or write a run of adjacent registers (e.g. [`ANGLE`] then [`RAW`]).
//! * Multi-byte values are little-endian (as the payloads' fixed-point fields).
//! * Units as in [`crate::payload`]: duty 1/10000 ([`crate::payload::DUTY_SCALE`]), angle mrad.
//! * Writes to read-only registers and to unmapped addresses are ignored; reads of unmapped
//!   addresses return 0. A duty above 10000 is clamped to 10000.
//!
//! | addr | name | len | access | meaning |
//! |---|---|---|---|---|
//! | 0x00 | WHO_AM_I | 1 | R | [`WHO_AM_I_VALUE`] |
//! | 0x01 | MAP_VERSION | 1 | R | [`MAP_VERSION_VALUE`] |
//! | 0x02 | STATUS | 1 | R | [`status`] bits |
//! | 0x03 | CONTROL | 1 | RW | [`control`] bits |
//! | 0x04 | WATCHDOG_MS | 2 | RW | vent when no duty write for this long, 0 = off (default 250) |
//! | 0x10 | DUTY_A | 2 | RW | left chamber duty |
//! | 0x12 | DUTY_B | 2 | RW | right chamber duty |
//! | 0x14 | ANGLE | 2 | R | calibrated bending angle, i16 mrad, positive left |
//! | 0x16 | RAW | 2 | R | raw Hall reading, ADC counts |
//! | 0x18 | SAMPLE_COUNT | 2 | R | +1 per sensor sample (wraps): freshness check |
//! | 0x20 | CAL_ZERO | 2 | RW | raw reading at 0 rad |
//! | 0x22 | CAL_GAIN_POS | 2 | RW | i16 µrad per count above zero (bending left) |
//! | 0x24 | CAL_GAIN_NEG | 2 | RW | i16 µrad per count below zero (bending right) |
//! | 0x26 | CAL_COMMIT | 1 | W | write [`CAL_COMMIT_KEY`] to store calibration in flash |
//! | 0x30 | ILC_ENABLE | 1 | RW | 1 = local ILC adjusts the duties, 0 = duties as written |
//! | 0x32 | ILC_GAIN | 2 | RW | learning gain k, 1/10000 |
//! | 0x34 | ILC_DESIRED_POS | 2 | RW | desired positive amplitude, i16 mrad |
//! | 0x36 | ILC_DESIRED_NEG | 2 | RW | desired negative amplitude, i16 mrad |

/// Address of module 0; module `i` answers at `ADDRESS_BASE + i`.
pub const ADDRESS_BASE: u8 = 0x20;
/// Modules addressable (the payloads' [`crate::payload::MAX_MODULES`]).
pub const MAX_MODULES: u8 = 8;

/// 7-bit address of module `index`, or `None` past [`MAX_MODULES`].
pub const fn module_address(index: u8) -> Option<u8> {
    if index < MAX_MODULES {
        Some(ADDRESS_BASE + index)
    } else {
        None
    }
}

/// Module index of a 7-bit address, or `None` when it is not a module.
pub const fn module_index(address: u8) -> Option<u8> {
    if address >= ADDRESS_BASE && address < ADDRESS_BASE + MAX_MODULES {
        Some(address - ADDRESS_BASE)
    } else {
        None
    }
}

/// Who may access a register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Read,
    /// Write only (reads return 0).
    Write,
    /// Read and write.
    ReadWrite,
}

/// One register: address, width in bytes, access.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Register {
    /// Register address.
    pub addr: u8,
    /// Width, bytes (little-endian).
    pub len: u8,
    /// Access.
    pub access: Access,
    /// Name, for logs.
    pub name: &'static str,
}

const fn reg(addr: u8, len: u8, access: Access, name: &'static str) -> Register {
    Register {
        addr,
        len,
        access,
        name,
    }
}

/// Fixed identification byte ('S').
pub const WHO_AM_I_VALUE: u8 = 0x53;
/// Version of this map; bumped on any incompatible change.
pub const MAP_VERSION_VALUE: u8 = 1;
/// Key that must be written to [`CAL_COMMIT`] (a stray write cannot wear the flash).
pub const CAL_COMMIT_KEY: u8 = 0xA5;
/// Default of [`WATCHDOG_MS`], ms: the same 250 ms as the master's dead man, as a backstop.
pub const WATCHDOG_DEFAULT_MS: u16 = 250;

/// Identification.
pub const WHO_AM_I: Register = reg(0x00, 1, Access::Read, "WHO_AM_I");
/// Map version.
pub const MAP_VERSION: Register = reg(0x01, 1, Access::Read, "MAP_VERSION");
/// [`status`] bits.
pub const STATUS: Register = reg(0x02, 1, Access::Read, "STATUS");
/// [`control`] bits.
pub const CONTROL: Register = reg(0x03, 1, Access::ReadWrite, "CONTROL");
/// Module-level dead man, ms.
pub const WATCHDOG_MS: Register = reg(0x04, 2, Access::ReadWrite, "WATCHDOG_MS");
/// Left (A) chamber duty, u16 1/10000.
pub const DUTY_A: Register = reg(0x10, 2, Access::ReadWrite, "DUTY_A");
/// Right (B) chamber duty, u16 1/10000.
pub const DUTY_B: Register = reg(0x12, 2, Access::ReadWrite, "DUTY_B");
/// Calibrated bending angle, i16 mrad.
pub const ANGLE: Register = reg(0x14, 2, Access::Read, "ANGLE");
/// Raw Hall reading, u16 ADC counts.
pub const RAW: Register = reg(0x16, 2, Access::Read, "RAW");
/// Sensor sample counter, u16, wraps.
pub const SAMPLE_COUNT: Register = reg(0x18, 2, Access::Read, "SAMPLE_COUNT");
/// Calibration: raw reading at 0 rad, u16.
pub const CAL_ZERO: Register = reg(0x20, 2, Access::ReadWrite, "CAL_ZERO");
/// Calibration: i16 µrad per count above [`CAL_ZERO`].
pub const CAL_GAIN_POS: Register = reg(0x22, 2, Access::ReadWrite, "CAL_GAIN_POS");
/// Calibration: i16 µrad per count below [`CAL_ZERO`].
pub const CAL_GAIN_NEG: Register = reg(0x24, 2, Access::ReadWrite, "CAL_GAIN_NEG");
/// Write [`CAL_COMMIT_KEY`] to store the calibration.
pub const CAL_COMMIT: Register = reg(0x26, 1, Access::Write, "CAL_COMMIT");
/// Local ILC on (1) or off (0).
pub const ILC_ENABLE: Register = reg(0x30, 1, Access::ReadWrite, "ILC_ENABLE");
/// Local ILC gain k, u16 1/10000.
pub const ILC_GAIN: Register = reg(0x32, 2, Access::ReadWrite, "ILC_GAIN");
/// Local ILC desired positive amplitude, i16 mrad.
pub const ILC_DESIRED_POS: Register = reg(0x34, 2, Access::ReadWrite, "ILC_DESIRED_POS");
/// Local ILC desired negative amplitude, i16 mrad.
pub const ILC_DESIRED_NEG: Register = reg(0x36, 2, Access::ReadWrite, "ILC_DESIRED_NEG");

/// Every register, by address.
pub const REGISTERS: [Register; 18] = [
    WHO_AM_I,
    MAP_VERSION,
    STATUS,
    CONTROL,
    WATCHDOG_MS,
    DUTY_A,
    DUTY_B,
    ANGLE,
    RAW,
    SAMPLE_COUNT,
    CAL_ZERO,
    CAL_GAIN_POS,
    CAL_GAIN_NEG,
    CAL_COMMIT,
    ILC_ENABLE,
    ILC_GAIN,
    ILC_DESIRED_POS,
    ILC_DESIRED_NEG,
];

/// The register starting at `addr` (for the target's dispatch), `None` when unmapped.
pub fn register_at(addr: u8) -> Option<Register> {
    REGISTERS.iter().copied().find(|r| r.addr == addr)
}

/// Bits of [`STATUS`].
pub mod status {
    /// Both chambers vented (watchdog, [`super::control::VENT`], or not enabled).
    pub const VENTED: u8 = 1 << 0;
    /// The local ILC is adjusting the duties.
    pub const ILC_ACTIVE: u8 = 1 << 1;
    /// A calibration is loaded (else [`super::ANGLE`] reads 0).
    pub const CAL_VALID: u8 = 1 << 2;
    /// The Hall sensor reads out of range (disconnected or saturated).
    pub const SENSOR_FAULT: u8 = 1 << 3;
    /// The watchdog expired since the last [`super::control::CLEAR_FAULTS`].
    pub const WATCHDOG_TRIPPED: u8 = 1 << 4;
}

/// Bits of [`CONTROL`].
pub mod control {
    /// Valves may open; clear vents both chambers.
    pub const ENABLE: u8 = 1 << 0;
    /// Vent now, whatever the duties (wins over `ENABLE`).
    pub const VENT: u8 = 1 << 1;
    /// Self-clearing: clears latched [`super::status::WATCHDOG_TRIPPED`].
    pub const CLEAR_FAULTS: u8 = 1 << 7;
}

/// The calibration the module applies to produce [`ANGLE`] from [`RAW`]: two linear gains
/// either side of [`CAL_ZERO`], µrad per count, result in mrad saturated to i16.
pub fn calibrated_angle_mrad(raw: u16, zero: u16, gain_pos_urad: i16, gain_neg_urad: i16) -> i16 {
    let d = i64::from(raw) - i64::from(zero);
    let gain = if d >= 0 { gain_pos_urad } else { gain_neg_urad };
    let urad = d * i64::from(gain);
    (urad / 1000).clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i16
}
