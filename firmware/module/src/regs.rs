//! The module's side of the I2C register map (`srs_wire::i2c`), as a byte image.
//!
//! embedded-hal 1.0 has no I2C target trait, so the chip shim calls [`RegisterFile::write`]
//! with the bytes of a master write (first byte = register address, split off by the shim)
//! and [`RegisterFile::read`] to fill a master read. Both auto-increment byte by byte, as the
//! map specifies; unmapped and read-only bytes ignore writes, unmapped and write-only bytes
//! read 0. The module logic ([`crate::Module`]) consumes the change flags.

use srs_wire::i2c::{self as map, Access, Register, control};
use srs_wire::payload::DUTY_SCALE;

/// Bytes of the image: every register lies below 0x38.
pub const IMAGE_LEN: usize = 0x40;

/// Register bytes plus what the master changed since the module logic last looked.
#[derive(Debug, Clone)]
pub struct RegisterFile {
    image: [u8; IMAGE_LEN],
    /// DUTY_A or DUTY_B written (feeds the watchdog).
    pub(crate) duty_written: bool,
    /// A CAL_ZERO/CAL_GAIN_* byte written.
    pub(crate) cal_written: bool,
    /// An ILC_* register written.
    pub(crate) ilc_written: bool,
    /// [`map::CAL_COMMIT_KEY`] written to CAL_COMMIT.
    pub(crate) commit_requested: bool,
    /// CONTROL written with CLEAR_FAULTS.
    pub(crate) clear_faults: bool,
}

/// The register that holds byte `addr`.
fn register_of(addr: u8) -> Option<Register> {
    map::REGISTERS
        .iter()
        .copied()
        .find(|r| addr >= r.addr && addr < r.addr.saturating_add(r.len))
}

impl Default for RegisterFile {
    fn default() -> Self {
        Self::new()
    }
}

impl RegisterFile {
    /// Power-on values: identification, watchdog 250 ms, CONTROL = 0 (valves disabled until
    /// the master enables them), duties 0, STATUS vented.
    pub fn new() -> Self {
        let mut r = Self {
            image: [0; IMAGE_LEN],
            duty_written: false,
            cal_written: false,
            ilc_written: false,
            commit_requested: false,
            clear_faults: false,
        };
        r.set_u8(map::WHO_AM_I, map::WHO_AM_I_VALUE);
        r.set_u8(map::MAP_VERSION, map::MAP_VERSION_VALUE);
        r.set_u16(map::WATCHDOG_MS, map::WATCHDOG_DEFAULT_MS);
        r.set_u8(map::STATUS, map::status::VENTED);
        r
    }

    /// A master write of `bytes` starting at register address `reg`.
    pub fn write(&mut self, reg: u8, bytes: &[u8]) {
        let mut addr = reg;
        for &b in bytes {
            if let Some(r) = register_of(addr)
                && r.access != Access::Read
            {
                self.store(r, addr, b);
            }
            addr = addr.wrapping_add(1);
        }
        // Clamp after the whole write: the two bytes of a duty arrive one at a time.
        for d in [map::DUTY_A, map::DUTY_B] {
            if self.u16(d) > DUTY_SCALE {
                self.set_u16(d, DUTY_SCALE);
            }
        }
    }

    fn store(&mut self, r: Register, addr: u8, b: u8) {
        match r.addr {
            a if a == map::CAL_COMMIT.addr => {
                // Write-only trigger: never stored, so it reads 0.
                self.commit_requested |= b == map::CAL_COMMIT_KEY;
                return;
            }
            a if a == map::CONTROL.addr => {
                self.clear_faults |= b & control::CLEAR_FAULTS != 0;
                // Self-clearing bit: not stored.
                self.image[usize::from(addr)] = b & !control::CLEAR_FAULTS;
                return;
            }
            a if a == map::DUTY_A.addr || a == map::DUTY_B.addr => self.duty_written = true,
            a if a == map::CAL_ZERO.addr
                || a == map::CAL_GAIN_POS.addr
                || a == map::CAL_GAIN_NEG.addr =>
            {
                self.cal_written = true
            }
            a if a == map::ILC_ENABLE.addr
                || a == map::ILC_GAIN.addr
                || a == map::ILC_DESIRED_POS.addr
                || a == map::ILC_DESIRED_NEG.addr =>
            {
                self.ilc_written = true
            }
            _ => {}
        }
        if let Some(slot) = self.image.get_mut(usize::from(addr)) {
            *slot = b;
        }
    }

    /// A master read starting at register address `reg`, filling `buf`.
    pub fn read(&self, reg: u8, buf: &mut [u8]) {
        let mut addr = reg;
        for out in buf.iter_mut() {
            *out = match register_of(addr) {
                Some(r) if r.access != Access::Write => {
                    self.image.get(usize::from(addr)).copied().unwrap_or(0)
                }
                _ => 0,
            };
            addr = addr.wrapping_add(1);
        }
    }

    /// A one-byte register's value.
    pub fn u8(&self, r: Register) -> u8 {
        self.image.get(usize::from(r.addr)).copied().unwrap_or(0)
    }

    /// A two-byte register's value (little-endian).
    pub fn u16(&self, r: Register) -> u16 {
        let a = usize::from(r.addr);
        match self.image.get(a..a + 2) {
            Some(&[lo, hi]) => u16::from_le_bytes([lo, hi]),
            _ => 0,
        }
    }

    /// A two-byte signed register's value.
    pub fn i16(&self, r: Register) -> i16 {
        self.u16(r) as i16
    }

    /// Module-side store (read-only registers included; no change flags).
    pub(crate) fn set_u8(&mut self, r: Register, v: u8) {
        if let Some(slot) = self.image.get_mut(usize::from(r.addr)) {
            *slot = v;
        }
    }

    /// Module-side store of a two-byte register.
    pub(crate) fn set_u16(&mut self, r: Register, v: u16) {
        let a = usize::from(r.addr);
        if let Some(dst) = self.image.get_mut(a..a + 2) {
            dst.copy_from_slice(&v.to_le_bytes());
        }
    }
}
